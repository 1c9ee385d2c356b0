//! Live keep-out zones over MAVLink's own fence protocol: the mission protocol with
//! `mission_type = MAV_MISSION_TYPE_FENCE`, addressed to the daemon's component, so that any
//! GCS or pymavlink script that can upload a fence to an autopilot can upload keep-outs to the
//! daemon. Sans-IO: [`FenceServer::handle`] and [`FenceServer::poll`] take the time and return
//! the replies and the new keep-out set as [`ComponentAction`]s.
//!
//! Accepted items: exclusion circles (→ [`Shape::Cylinder`]) and exclusion polygons (runs of
//! vertices → [`Shape::Prism`]); param3/param4 are the height range in mission-frame metres
//! (both unset: [`WHOLE_HEIGHT`]). Anything else refuses the whole upload with the matching
//! `MAV_MISSION_RESULT` and keeps the set in force, as an autopilot does: a fence half
//! understood is worse than the old one.
//!
//! Protocol details follow ArduPilot's `MissionItemProtocol` where the MAVLink docs leave a
//! choice: an upload from a second requester while one is under way is DENIED, a download
//! during an upload is DENIED, an abandoned upload is ACKed with
//! MAV_MISSION_OPERATION_CANCELLED. The deprecated MISSION_REQUEST is answered with
//! MISSION_ITEM_INT, as the current MAVLink spec says (ArduPilot still sends MISSION_ITEM).

use super::component::{ComponentAction, Requester};
use super::statustext;
use crate::geo::{GeoPoint, LocalLevelFrame};
use crate::keepout::{Keepout, Shape, DEFAULT_MARGIN, WHOLE_HEIGHT};
use crate::mission::Origin;
use crate::vehicle::MavMessage;
use mav::{MavCmd, MavFrame, MavMissionResult as Res, MavMissionType as Type};
use mavlink::dialects::ardupilotmega as mav;
use nalgebra::Vector2;

/// Most fence items one upload may carry (ArduPilot's fence storage is of this order; a
/// keep-out set of more items is a mistake, and every one costs the planner).
pub const MAX_ITEMS: u16 = 64;
/// Seconds without the requested item before it is requested again.
pub const RETRY_S: f64 = 1.5;
/// Re-requests of one item before the upload is abandoned.
pub const MAX_RETRIES: u8 = 5;
/// Largest circle radius accepted (m): beyond it the number is a typo (the mission file's
/// keep-outs have the same bound).
const MAX_RADIUS: f64 = 10_000.0;
/// MISSION_ITEM_INT scale of local x/y (m × 1e4, MAVLink spec for local frames).
const LOCAL_SCALE: f64 = 1e-4;
/// MISSION_ITEM_INT scale of global x/y (deg × 1e7).
const GLOBAL_SCALE: f64 = 1e-7;

/// One stored fence item, as the GCS sent it (downloads return it unchanged).
pub type Item = mav::MISSION_ITEM_INT_DATA;

/// Why a fence upload was refused. The text goes into a STATUSTEXT (50 bytes): short, the
/// item first.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FenceError {
    /// More items than [`MAX_ITEMS`].
    #[error("fence: {count} items, at most {MAX_ITEMS}")]
    TooMany { count: u16 },
    /// An inclusion, return point or any other command.
    #[error("fence {seq}: cmd {command} unsupported, exclusions only")]
    Unsupported { seq: u16, command: u32 },
    /// A frame other than LOCAL_ENU, LOCAL_NED and the global ones.
    #[error("fence {seq}: frame {frame} unsupported")]
    Frame { seq: u16, frame: u32 },
    /// A global frame on a mission whose origin is local: no conversion exists.
    #[error("fence {seq}: mission origin is local, no lat/lon")]
    GlobalOnLocal { seq: u16 },
    /// A circle radius that is not in (0, 10 km].
    #[error("fence {seq}: radius {radius} m, need 0..10000")]
    Radius { seq: u16, radius: f32 },
    /// A vertex count that is not an integer in 3..=64, or runs past the upload's end.
    #[error("fence {seq}: vertex count {count} invalid")]
    VertexCount { seq: u16, count: f32 },
    /// A polygon cut short by another item, or a vertex with another count.
    #[error("fence {seq}: polygon of {expected} vertices broken")]
    PolygonBroken { seq: u16, expected: usize },
    /// A height range (param3, param4) that is neither unset nor finite with lo < hi; `param`
    /// is the one at fault (3 or 4), or 3 when a vertex's range differs from its polygon's.
    #[error("fence {seq}: heights {lo}..{hi} m invalid")]
    Height {
        seq: u16,
        param: u8,
        lo: f32,
        hi: f32,
    },
    /// Latitude (`param` 5) or longitude (6) out of range.
    #[error("fence {seq}: lat/lon out of range")]
    LatLon { seq: u16, param: u8 },
    /// A polygon whose edges cross or fold back.
    #[error("fence {seq}: polygon not simple")]
    NotSimple { seq: u16 },
}

impl FenceError {
    /// The MAV_MISSION_RESULT of the refusal.
    pub fn result(&self) -> Res {
        match self {
            FenceError::TooMany { .. } => Res::MAV_MISSION_NO_SPACE,
            FenceError::Unsupported { .. } => Res::MAV_MISSION_UNSUPPORTED,
            FenceError::Frame { .. } | FenceError::GlobalOnLocal { .. } => {
                Res::MAV_MISSION_UNSUPPORTED_FRAME
            }
            FenceError::Radius { .. }
            | FenceError::VertexCount { .. }
            | FenceError::PolygonBroken { .. } => Res::MAV_MISSION_INVALID_PARAM1,
            FenceError::Height { param: 4, .. } => Res::MAV_MISSION_INVALID_PARAM4,
            FenceError::Height { .. } => Res::MAV_MISSION_INVALID_PARAM3,
            FenceError::LatLon { param: 6, .. } => Res::MAV_MISSION_INVALID_PARAM6_Y,
            FenceError::LatLon { .. } => Res::MAV_MISSION_INVALID_PARAM5_X,
            FenceError::NotSimple { .. } => Res::MAV_MISSION_INVALID,
        }
    }
}

/// The target fields of a mission-protocol message, `None` for any other message: the
/// component answers only those addressed to it.
#[allow(deprecated)] // MISSION_REQUEST: still sent by older GCSs
pub fn mission_target(msg: &MavMessage) -> Option<(u8, u8)> {
    match msg {
        MavMessage::MISSION_COUNT(m) => Some((m.target_system, m.target_component)),
        MavMessage::MISSION_ITEM_INT(m) => Some((m.target_system, m.target_component)),
        MavMessage::MISSION_REQUEST_INT(m) => Some((m.target_system, m.target_component)),
        MavMessage::MISSION_REQUEST(m) => Some((m.target_system, m.target_component)),
        MavMessage::MISSION_REQUEST_LIST(m) => Some((m.target_system, m.target_component)),
        MavMessage::MISSION_CLEAR_ALL(m) => Some((m.target_system, m.target_component)),
        MavMessage::MISSION_ACK(m) => Some((m.target_system, m.target_component)),
        _ => None,
    }
}

/// A MISSION_ACK to `to`.
fn ack(to: Requester, result: Res, mission_type: Type) -> ComponentAction {
    ComponentAction::Reply(MavMessage::MISSION_ACK(mav::MISSION_ACK_DATA {
        target_system: to.0 .0,
        target_component: to.1 .0,
        mavtype: result,
        mission_type,
        ..Default::default()
    }))
}

/// The refusal of an upload: the ACK, and the reason in words for the operator.
fn refuse(to: Requester, e: &FenceError) -> Vec<ComponentAction> {
    tracing::warn!(error = %e, "fence upload refused");
    vec![
        ack(to, e.result(), Type::MAV_MISSION_TYPE_FENCE),
        ComponentAction::Reply(statustext(
            mav::MavSeverity::MAV_SEVERITY_WARNING,
            &e.to_string(),
        )),
    ]
}

fn request(to: Requester, seq: u16) -> ComponentAction {
    ComponentAction::Reply(MavMessage::MISSION_REQUEST_INT(
        mav::MISSION_REQUEST_INT_DATA {
            seq,
            target_system: to.0 .0,
            target_component: to.1 .0,
            mission_type: Type::MAV_MISSION_TYPE_FENCE,
        },
    ))
}

#[allow(deprecated)] // GLOBAL_INT and GLOBAL_RELATIVE_ALT_INT: still what GCSs send
fn is_global(frame: MavFrame) -> bool {
    matches!(
        frame,
        MavFrame::MAV_FRAME_GLOBAL
            | MavFrame::MAV_FRAME_GLOBAL_INT
            | MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT
            | MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    )
}

/// Only exclusion circles and polygon vertices are fence items the daemon understands.
fn supported(it: &Item) -> Result<(), FenceError> {
    match it.command {
        MavCmd::MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION
        | MavCmd::MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION => Ok(()),
        c => Err(FenceError::Unsupported {
            seq: it.seq,
            command: c as u32,
        }),
    }
}

/// An item's horizontal position in the mission frame. Global items are taken at the
/// origin's altitude: a fence item's altitude means nothing (the heights are param3/param4).
fn position(geo: Option<&LocalLevelFrame>, it: &Item) -> Result<Vector2<f64>, FenceError> {
    let (x, y) = (f64::from(it.x), f64::from(it.y));
    let seq = it.seq;
    match it.frame {
        MavFrame::MAV_FRAME_LOCAL_ENU => Ok(Vector2::new(x, y) * LOCAL_SCALE),
        MavFrame::MAV_FRAME_LOCAL_NED => Ok(Vector2::new(y, x) * LOCAL_SCALE),
        f if is_global(f) => {
            let geo = geo.ok_or(FenceError::GlobalOnLocal { seq })?;
            let (lat, lon) = (x * GLOBAL_SCALE, y * GLOBAL_SCALE);
            if lat.abs() > 90.0 {
                return Err(FenceError::LatLon { seq, param: 5 });
            }
            if lon.abs() > 180.0 {
                return Err(FenceError::LatLon { seq, param: 6 });
            }
            let p = GeoPoint::new(lat, lon, geo.origin().alt_m);
            Ok(geo.geodetic_to_enu(p).xy())
        }
        f => Err(FenceError::Frame {
            seq,
            frame: f as u32,
        }),
    }
}

/// The height range of param3/param4: both unset (0 or NaN) is the whole height.
fn heights(seq: u16, lo: f32, hi: f32) -> Result<[f64; 2], FenceError> {
    let unset = |p: f32| p == 0.0 || p.is_nan();
    if unset(lo) && unset(hi) {
        return Ok(WHOLE_HEIGHT);
    }
    let param = if !lo.is_finite() {
        3
    } else if !hi.is_finite() || hi <= lo {
        4
    } else {
        return Ok([f64::from(lo), f64::from(hi)]);
    };
    Err(FenceError::Height { seq, param, lo, hi })
}

/// Cross product of `b - a` and `c - a`: the orientation of the turn a → b → c.
fn orient(a: Vector2<f64>, b: Vector2<f64>, c: Vector2<f64>) -> f64 {
    (b - a).perp(&(c - a))
}

/// Whether segments `p1 p2` and `q1 q2` meet (touching counts).
fn segments_meet(p1: Vector2<f64>, p2: Vector2<f64>, q1: Vector2<f64>, q2: Vector2<f64>) -> bool {
    let on = |a: Vector2<f64>, b: Vector2<f64>, c: Vector2<f64>| {
        c.x >= a.x.min(b.x) && c.x <= a.x.max(b.x) && c.y >= a.y.min(b.y) && c.y <= a.y.max(b.y)
    };
    let (d1, d2) = (orient(q1, q2, p1), orient(q1, q2, p2));
    let (d3, d4) = (orient(p1, p2, q1), orient(p1, p2, q2));
    if ((d1 > 0.0 && d2 < 0.0) || (d1 < 0.0 && d2 > 0.0))
        && ((d3 > 0.0 && d4 < 0.0) || (d3 < 0.0 && d4 > 0.0))
    {
        return true;
    }
    (d1 == 0.0 && on(q1, q2, p1))
        || (d2 == 0.0 && on(q1, q2, p2))
        || (d3 == 0.0 && on(p1, p2, q1))
        || (d4 == 0.0 && on(p1, p2, q2))
}

/// Whether a polygon is simple: no repeated consecutive vertex, no edge meeting a
/// non-adjacent one, no edge folding back onto the next. O(n²), n ≤ 64.
pub fn is_simple(v: &[Vector2<f64>]) -> bool {
    let n = v.len();
    if n < 3 {
        return false;
    }
    let edge = |i: usize| (v[i], v[(i + 1) % n]);
    for i in 0..n {
        let (a, b) = edge(i);
        let (_, c) = edge((i + 1) % n);
        if a == b {
            return false;
        }
        // Adjacent edges share b: collinear and turning back means they overlap.
        if orient(a, b, c) == 0.0 && (b - a).dot(&(c - b)) < 0.0 {
            return false;
        }
        for j in i + 2..n {
            if i == 0 && j == n - 1 {
                continue; // adjacent through the closing edge
            }
            let (p, q) = edge(j);
            if segments_meet(a, b, p, q) {
                return false;
            }
        }
    }
    true
}

/// A polygon whose vertices are still arriving.
#[derive(Debug, Clone)]
struct Polygon {
    n: usize,
    z: [f64; 2],
    vertices: Vec<Vector2<f64>>,
}

/// Turns the items of one upload, in order, into keep-outs.
#[derive(Debug, Clone, Default)]
struct Builder {
    zones: Vec<Keepout>,
    polygon: Option<Polygon>,
}

impl Builder {
    fn push(&mut self, kind: &str, shape: Shape) {
        self.zones.push(Keepout {
            name: format!("fence {kind} {}", self.zones.len()),
            shape,
            margin: DEFAULT_MARGIN,
        });
    }

    /// Adds item `it` (at `pos` in the mission frame) of an upload of `count` items.
    fn add(&mut self, it: &Item, pos: Vector2<f64>, count: u16) -> Result<(), FenceError> {
        let seq = it.seq;
        let [z_lo, z_hi] = heights(seq, it.param3, it.param4)?;
        match it.command {
            MavCmd::MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION => {
                if let Some(p) = &self.polygon {
                    return Err(FenceError::PolygonBroken { seq, expected: p.n });
                }
                let radius = f64::from(it.param1);
                if !(radius > 0.0 && radius <= MAX_RADIUS) {
                    return Err(FenceError::Radius {
                        seq,
                        radius: it.param1,
                    });
                }
                self.push(
                    "circle",
                    Shape::Cylinder {
                        centre: pos,
                        radius,
                        z_lo,
                        z_hi,
                    },
                );
            }
            MavCmd::MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION => {
                self.vertex(it, pos, [z_lo, z_hi], count)?;
            }
            c => {
                return Err(FenceError::Unsupported {
                    seq,
                    command: c as u32,
                })
            }
        }
        Ok(())
    }

    fn vertex(
        &mut self,
        it: &Item,
        pos: Vector2<f64>,
        z: [f64; 2],
        count: u16,
    ) -> Result<(), FenceError> {
        let seq = it.seq;
        let k = it.param1;
        let bad_count = FenceError::VertexCount { seq, count: k };
        if !(k.is_finite() && k.fract() == 0.0 && (3.0..=f32::from(MAX_ITEMS)).contains(&k)) {
            return Err(bad_count);
        }
        let n = k as usize;
        let p = match &mut self.polygon {
            None => {
                // The first vertex: the whole polygon must fit in the upload.
                if usize::from(seq) + n > usize::from(count) {
                    return Err(bad_count);
                }
                self.polygon.insert(Polygon {
                    n,
                    z,
                    vertices: Vec::with_capacity(n),
                })
            }
            Some(p) if p.n != n => return Err(FenceError::PolygonBroken { seq, expected: p.n }),
            Some(p) if p.z != z => {
                return Err(FenceError::Height {
                    seq,
                    param: 3,
                    lo: it.param3,
                    hi: it.param4,
                })
            }
            Some(p) => p,
        };
        p.vertices.push(pos);
        if p.vertices.len() == n {
            if !is_simple(&p.vertices) {
                return Err(FenceError::NotSimple { seq });
            }
            let (vertices, [z_lo, z_hi]) = (std::mem::take(&mut p.vertices), p.z);
            self.polygon = None;
            self.push(
                "polygon",
                Shape::Prism {
                    vertices,
                    z_lo,
                    z_hi,
                },
            );
        }
        Ok(())
    }

    /// The keep-outs, once the last item is in.
    fn finish(self, seq: u16) -> Result<Vec<Keepout>, FenceError> {
        match self.polygon {
            Some(p) => Err(FenceError::PolygonBroken { seq, expected: p.n }),
            None => Ok(self.zones),
        }
    }
}

/// An upload under way.
#[derive(Debug, Clone)]
struct Upload {
    from: Requester,
    count: u16,
    /// The items accepted so far: the next one expected is `items.len()`.
    items: Vec<Item>,
    builder: Builder,
    /// When the pending item was last requested (s).
    requested_s: f64,
    /// Re-requests of the pending item so far.
    retries: u8,
}

/// The daemon's fence store and the mission-protocol state machine around it.
#[derive(Debug, Clone)]
pub struct FenceServer {
    /// The mission's geodetic frame; `None` for a local origin (global items refused).
    geo: Option<LocalLevelFrame>,
    /// The accepted items, for downloads.
    items: Vec<Item>,
    /// The keep-outs in force (those of `items`).
    keepouts: Vec<Keepout>,
    upload: Option<Upload>,
}

impl FenceServer {
    /// An empty fence for a mission placed at `origin`.
    pub fn new(origin: Origin) -> Self {
        Self {
            geo: match origin {
                Origin::Local => None,
                Origin::Global(p) => Some(LocalLevelFrame::new(p)),
            },
            items: Vec::new(),
            keepouts: Vec::new(),
            upload: None,
        }
    }

    /// The keep-outs in force (the last accepted upload).
    pub fn keepouts(&self) -> &[Keepout] {
        &self.keepouts
    }

    /// The accepted items, as uploaded.
    pub fn items(&self) -> &[Item] {
        &self.items
    }

    /// Whether an upload is under way.
    pub fn uploading(&self) -> bool {
        self.upload.is_some()
    }

    /// Handles one mission-protocol message already known to be addressed to the daemon
    /// ([`mission_target`]); `now_s` is any monotonic clock in seconds (the one of
    /// [`Self::poll`]). Mission and rally transfers get MAV_MISSION_UNSUPPORTED at once: the
    /// daemon stores neither, and a GCS should not wait for a timeout to learn it.
    #[allow(deprecated)] // MISSION_REQUEST: still sent by older GCSs
    pub fn handle(
        &mut self,
        now_s: f64,
        from: Requester,
        msg: &MavMessage,
    ) -> Vec<ComponentAction> {
        const FENCE: Type = Type::MAV_MISSION_TYPE_FENCE;
        let unsupported = |t: Type| vec![ack(from, Res::MAV_MISSION_UNSUPPORTED, t)];
        match msg {
            MavMessage::MISSION_ACK(a) => {
                // A download's end, or the uploader cancelling: never answered.
                if a.mission_type == FENCE && self.upload.as_ref().is_some_and(|u| u.from == from) {
                    tracing::info!("fence upload cancelled by the GCS");
                    self.upload = None;
                }
                Vec::new()
            }
            MavMessage::MISSION_CLEAR_ALL(c) => match c.mission_type {
                Type::MAV_MISSION_TYPE_FENCE | Type::MAV_MISSION_TYPE_ALL => self.clear(from),
                t => unsupported(t),
            },
            MavMessage::MISSION_COUNT(c) if c.mission_type == FENCE => {
                self.start_upload(now_s, from, c.count)
            }
            MavMessage::MISSION_ITEM_INT(it) if it.mission_type == FENCE => {
                self.item(now_s, from, it)
            }
            MavMessage::MISSION_REQUEST_LIST(r) if r.mission_type == FENCE => {
                if self.upload.is_some() {
                    return vec![ack(from, Res::MAV_MISSION_DENIED, FENCE)];
                }
                vec![ComponentAction::Reply(MavMessage::MISSION_COUNT(
                    mav::MISSION_COUNT_DATA {
                        count: self.items.len() as u16,
                        target_system: from.0 .0,
                        target_component: from.1 .0,
                        mission_type: FENCE,
                        ..Default::default()
                    },
                ))]
            }
            MavMessage::MISSION_REQUEST_INT(r) if r.mission_type == FENCE => {
                self.download(from, r.seq)
            }
            MavMessage::MISSION_REQUEST(r) if r.mission_type == FENCE => self.download(from, r.seq),
            MavMessage::MISSION_COUNT(m) => unsupported(m.mission_type),
            MavMessage::MISSION_ITEM_INT(m) => unsupported(m.mission_type),
            MavMessage::MISSION_REQUEST_LIST(m) => unsupported(m.mission_type),
            MavMessage::MISSION_REQUEST_INT(m) => unsupported(m.mission_type),
            MavMessage::MISSION_REQUEST(m) => unsupported(m.mission_type),
            _ => Vec::new(),
        }
    }

    /// Re-requests the pending item of an upload after [`RETRY_S`] without it; after
    /// [`MAX_RETRIES`] re-requests the upload is abandoned (the set in force stays) and the
    /// requester told MAV_MISSION_OPERATION_CANCELLED, as ArduPilot does.
    pub fn poll(&mut self, now_s: f64) -> Vec<ComponentAction> {
        let Some(u) = self.upload.as_mut() else {
            return Vec::new();
        };
        let waited = now_s - u.requested_s;
        if waited.is_nan() || waited < RETRY_S {
            return Vec::new();
        }
        let from = u.from;
        if u.retries >= MAX_RETRIES {
            tracing::warn!(
                item = u.items.len(),
                "fence upload abandoned: no answer to {MAX_RETRIES} re-requests"
            );
            self.upload = None;
            return vec![ack(
                from,
                Res::MAV_MISSION_OPERATION_CANCELLED,
                Type::MAV_MISSION_TYPE_FENCE,
            )];
        }
        u.retries += 1;
        u.requested_s = now_s;
        vec![request(from, u.items.len() as u16)]
    }

    fn clear(&mut self, from: Requester) -> Vec<ComponentAction> {
        self.upload = None;
        self.items.clear();
        self.keepouts.clear();
        vec![
            ack(
                from,
                Res::MAV_MISSION_ACCEPTED,
                Type::MAV_MISSION_TYPE_FENCE,
            ),
            ComponentAction::Keepouts(Vec::new()),
        ]
    }

    fn start_upload(&mut self, now_s: f64, from: Requester, count: u16) -> Vec<ComponentAction> {
        if self.upload.as_ref().is_some_and(|u| u.from != from) {
            // Someone else is uploading: they keep the transfer.
            return vec![ack(
                from,
                Res::MAV_MISSION_DENIED,
                Type::MAV_MISSION_TYPE_FENCE,
            )];
        }
        self.upload = None; // a second count from the uploader restarts it
        if count == 0 {
            return self.clear(from);
        }
        if count > MAX_ITEMS {
            return refuse(from, &FenceError::TooMany { count });
        }
        self.upload = Some(Upload {
            from,
            count,
            items: Vec::with_capacity(usize::from(count)),
            builder: Builder::default(),
            requested_s: now_s,
            retries: 0,
        });
        vec![request(from, 0)]
    }

    fn item(&mut self, now_s: f64, from: Requester, it: &Item) -> Vec<ComponentAction> {
        let geo = self.geo.as_ref();
        let Some(u) = self.upload.as_mut() else {
            return Vec::new(); // no upload: a late duplicate, nothing to answer
        };
        if u.from != from {
            return vec![ack(
                from,
                Res::MAV_MISSION_DENIED,
                Type::MAV_MISSION_TYPE_FENCE,
            )];
        }
        let expected = u.items.len() as u16;
        if it.seq != expected {
            u.requested_s = now_s;
            return vec![request(from, expected)];
        }
        // The command is judged before the frame: an inclusion in any frame is unsupported.
        let checked = supported(it)
            .and_then(|()| position(geo, it))
            .and_then(|pos| u.builder.add(it, pos, u.count));
        if let Err(e) = checked {
            self.upload = None;
            return refuse(from, &e);
        }
        u.items.push(it.clone());
        u.requested_s = now_s;
        u.retries = 0;
        if u.items.len() < usize::from(u.count) {
            return vec![request(from, u.items.len() as u16)];
        }
        let Some(u) = self.upload.take() else {
            return Vec::new();
        };
        match u.builder.finish(it.seq) {
            Ok(zones) => {
                self.items = u.items;
                self.keepouts = zones.clone();
                vec![
                    ack(
                        from,
                        Res::MAV_MISSION_ACCEPTED,
                        Type::MAV_MISSION_TYPE_FENCE,
                    ),
                    ComponentAction::Keepouts(zones),
                ]
            }
            Err(e) => refuse(from, &e),
        }
    }

    /// One stored item for a download, as uploaded: MISSION_ITEM_INT, also for the old
    /// MISSION_REQUEST (the current spec says to answer it so).
    fn download(&self, from: Requester, seq: u16) -> Vec<ComponentAction> {
        const FENCE: Type = Type::MAV_MISSION_TYPE_FENCE;
        if self.upload.is_some() {
            return vec![ack(from, Res::MAV_MISSION_DENIED, FENCE)];
        }
        let Some(stored) = self.items.get(usize::from(seq)) else {
            return vec![ack(from, Res::MAV_MISSION_INVALID_SEQUENCE, FENCE)];
        };
        let mut it = stored.clone();
        it.target_system = from.0 .0;
        it.target_component = from.1 .0;
        it.seq = seq;
        it.mission_type = FENCE;
        vec![ComponentAction::Reply(MavMessage::MISSION_ITEM_INT(it))]
    }
}

#[cfg(test)]
mod tests;
