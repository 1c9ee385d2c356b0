//! What the page is sent: one JSON snapshot of the fleet a few times a second, built on the
//! web thread from the run's [`LiveFrame`] and the history the web thread keeps itself (the
//! flown tracks and error sparklines), so the fleet loop only ever hands over a copy.

use std::collections::{BTreeMap, VecDeque};
use std::sync::Arc;

use nalgebra::Vector3;
use serde::Serialize;

use crate::daemon::FleetView;
use crate::keepout::{Keepout, Shape};
use crate::vehicle::VehicleView;
use crate::vehicle::{SharedTrajectory, SystemId};

/// What the run hands the web thread, at most every [`super::FRAME_EVERY`].
#[derive(Debug, Clone, Default)]
pub struct LiveFrame {
    /// The fleet loop's view.
    pub view: FleetView,
    /// What the recorder knows of each vehicle (station, plan length, error), by id.
    pub vehicles: BTreeMap<SystemId, RecordedVehicle>,
    /// How the fleet ended, once it has ("Done", "Failed", "Abandoned").
    pub finished: Option<String>,
}

/// A vehicle as the recorder's status board has it.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RecordedVehicle {
    /// The station (0-based) of the current waypoint, while patrolling.
    pub station: Option<usize>,
    /// Stations on the contour.
    pub stations: usize,
    /// Length of the plan (s); infinite for an endless patrol.
    pub duration: f64,
    /// Latest tracking error (m).
    pub error: Option<f64>,
    /// The autopilot's last STATUSTEXT.
    pub text: Option<String>,
}

/// A vehicle's plan now (`None`: no plan for it); the plans change with re-plans.
pub type PlanLookup = Arc<dyn Fn(SystemId) -> Option<SharedTrajectory> + Send + Sync>;

/// The mission's fixed geometry, drawn under the vehicles.
#[derive(Debug, Clone, Serialize, Default)]
pub struct Scene {
    /// Mission name.
    pub mission: String,
    /// The mission's `min_separation` (m).
    pub min_separation: f64,
    /// The contour as a polyline, mission ENU (m).
    pub contour: Vec<[f64; 3]>,
    /// The contour's stations.
    pub stations: Vec<[f64; 3]>,
    /// The mission's keep-outs.
    pub keepouts: Vec<KeepoutOutline>,
}

/// A keep-out as the top view draws it: a polygon and its vertical extent.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct KeepoutOutline {
    /// Name.
    pub name: String,
    /// Top-view outline, mission ENU x, y (m).
    pub outline: Vec<[f64; 2]>,
    /// Bottom and top (m).
    pub z_lo: f64,
    /// Top (m).
    pub z_hi: f64,
    /// Distance to keep (m).
    pub margin: f64,
}

/// Sides of the polygon a round keep-out is drawn as.
const ROUND_SIDES: usize = 32;

impl KeepoutOutline {
    /// The outline of `k`.
    pub fn of(k: &Keepout) -> Self {
        let circle = |c: nalgebra::Vector2<f64>, r: f64| -> Vec<[f64; 2]> {
            (0..ROUND_SIDES)
                .map(|i| {
                    let a = std::f64::consts::TAU * i as f64 / ROUND_SIDES as f64;
                    [c.x + r * a.cos(), c.y + r * a.sin()]
                })
                .collect()
        };
        let (outline, z_lo, z_hi) = match &k.shape {
            Shape::Cylinder {
                centre,
                radius,
                z_lo,
                z_hi,
            } => (circle(*centre, *radius), *z_lo, *z_hi),
            Shape::Sphere { centre, radius } => (
                circle(centre.xy(), *radius),
                centre.z - radius,
                centre.z + radius,
            ),
            Shape::Box { centre, half, yaw } => {
                let (s, c) = yaw.sin_cos();
                let corners = [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)];
                let outline = corners
                    .iter()
                    .map(|(sx, sy)| {
                        let (dx, dy) = (sx * half.x, sy * half.y);
                        [centre.x + c * dx - s * dy, centre.y + s * dx + c * dy]
                    })
                    .collect();
                (outline, centre.z - half.z, centre.z + half.z)
            }
            Shape::Prism {
                vertices,
                z_lo,
                z_hi,
            } => (vertices.iter().map(|v| [v.x, v.y]).collect(), *z_lo, *z_hi),
        };
        Self {
            name: k.name.clone(),
            outline,
            z_lo,
            z_hi,
            margin: k.margin,
        }
    }
}

/// Flown track kept per vehicle (s) and its spacing (s): every snapshot carries it whole,
/// so its points are what a 100-vehicle feed costs (at 0.2 s spacing 280 KB a snapshot, and
/// 5 µs more CPU per setpoint in the streaming bench).
const TRACK_S: f64 = 60.0;
const TRACK_EVERY_S: f64 = 0.5;
/// Error sparkline: one value a second for this many seconds.
const ERRORS_KEPT: usize = 60;
/// Planned path drawn ahead of each vehicle (s) and its spacing (s).
const AHEAD_S: f64 = 30.0;
const AHEAD_EVERY_S: f64 = 1.0;

/// The history the web thread keeps of each vehicle.
#[derive(Debug, Default)]
struct History {
    track: VecDeque<(f64, [f64; 3])>,
    errors: VecDeque<f64>,
    last_error_t: Option<f64>,
    /// (t, received, lost) once a second, the last [`LOSS_WINDOW`] + 1.
    counts: VecDeque<(f64, u64, u64)>,
}

impl History {
    /// One snapshot of the vehicle at its time `t`: its position into the track, its error
    /// into the sparkline (once a second).
    fn record(&mut self, t: f64, position: Option<[f64; 3]>, error: Option<f64>) {
        self.restart_if_behind(t);
        if let Some(p) = position {
            // A snapshot a little early (the timer's jitter) still counts as the next.
            if self
                .track
                .back()
                .is_none_or(|(last, _)| t - last >= 0.75 * TRACK_EVERY_S)
            {
                self.track.push_back((t, p));
            }
        }
        while self.track.front().is_some_and(|(at, _)| t - at > TRACK_S) {
            self.track.pop_front();
        }
        if let Some(e) = error {
            if self.last_error_t.is_none_or(|last| t - last >= 0.95) {
                self.errors.push_back(e);
                self.last_error_t = Some(t);
                if self.errors.len() > ERRORS_KEPT {
                    self.errors.pop_front();
                }
            }
        }
    }

    /// A clock that went back (the vehicle rebooted, or its clock became known): the history
    /// starts again.
    fn restart_if_behind(&mut self, t: f64) {
        let last = self.track.back().map(|(at, _)| *at).or(self.last_error_t);
        if last.is_some_and(|last| t < last - 1.0) {
            *self = Self::default();
        }
    }

    /// Frames lost of those sent over the last [`LOSS_WINDOW`] s (%), once two samples span
    /// some frames.
    fn loss(&mut self, t: f64, (received, lost): (u64, u64)) -> Option<f64> {
        if self.counts.back().is_none_or(|(at, _, _)| t - at >= 0.95) {
            self.counts.push_back((t, received, lost));
            if self.counts.len() > LOSS_WINDOW + 1 {
                self.counts.pop_front();
            }
        }
        let (_, r0, l0) = *self.counts.front()?;
        let (dr, dl) = (received.saturating_sub(r0), lost.saturating_sub(l0));
        let sent = dr + dl;
        (sent > 0).then(|| 100.0 * dl as f64 / sent as f64)
    }
}

/// A vehicle's frames received and lost on the way so far (from the hub's sequence counts).
pub type SequenceLookup = Arc<dyn Fn(SystemId) -> (u64, u64) + Send + Sync>;

/// Loss is shown over this many seconds of counts (one sample a second).
const LOSS_WINDOW: usize = 10;

/// A link as the page lists it: its name and its live counters.
pub type LinkCounters = (String, Arc<crate::link::LinkStats>);

/// Builds the snapshots, keeping the history between them.
pub struct Snapshots {
    scene: Scene,
    plans: PlanLookup,
    links: Vec<LinkCounters>,
    sequences: SequenceLookup,
    history: BTreeMap<SystemId, History>,
    controls: bool,
}

impl std::fmt::Debug for Snapshots {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Snapshots")
            .field("vehicles", &self.history.len())
            .finish()
    }
}

/// A length to the centimetre: the pages need no more, and the feed is half the size.
pub fn cm(x: f64) -> f64 {
    (x * 100.0).round() / 100.0
}

/// A position to the centimetre (see [`cm`]).
pub fn arr(v: &Vector3<f64>) -> [f64; 3] {
    [cm(v.x), cm(v.y), cm(v.z)]
}

/// A finite number, or JSON null (serde_json writes NaN and infinity as null anyway; this
/// says so where it matters, e.g. an endless patrol's duration).
fn finite(x: f64) -> Option<f64> {
    x.is_finite().then_some(x)
}

#[derive(Serialize)]
struct Snapshot<'a> {
    #[serde(flatten)]
    scene: &'a Scene,
    t: f64,
    fleet: FleetJson,
    vehicles: Vec<VehicleJson>,
    neighbours: Vec<NeighbourJson>,
    links: Vec<LinkJson>,
    controls: bool,
}

#[derive(Serialize)]
struct LinkJson {
    name: String,
    peers: u64,
    packets_in: u64,
    packets_out: u64,
    parse_errors: u64,
    signature_rejects: u64,
    drops: u64,
}

#[derive(Serialize)]
struct FleetJson {
    plan_clock: Option<f64>,
    start_in: Option<f64>,
    waiting: Option<String>,
    closest: Option<Closest>,
    finished: Option<String>,
}

/// The closest pair of vehicles now (this daemon's and those heard).
#[derive(Serialize, Debug, Clone, Copy, PartialEq)]
pub struct Closest {
    /// One vehicle's id.
    pub a: u8,
    /// The other's.
    pub b: u8,
    /// Their distance (m).
    pub distance: f64,
}

#[derive(Serialize)]
struct GuardJson {
    pace: f64,
    behind: f64,
    holding: bool,
    yielding_to: Option<u8>,
}

#[derive(Serialize)]
struct VehicleJson {
    id: u8,
    state: String,
    flavour: Option<&'static str>,
    mode: Option<String>,
    armed: bool,
    station: Option<usize>,
    stations: usize,
    plan_time: f64,
    duration: Option<f64>,
    error: Option<f64>,
    error_history: Vec<f64>,
    position: Option<[f64; 3]>,
    setpoint: Option<[f64; 3]>,
    planned: Vec<[f64; 3]>,
    track: Vec<[f64; 3]>,
    last_heard: Option<f64>,
    /// Frames lost on the way over the last 10 s (%).
    loss: Option<f64>,
    guard: GuardJson,
    waits_for: Option<String>,
    text: Option<String>,
}

#[derive(Serialize)]
struct NeighbourJson {
    id: u8,
    position: [f64; 3],
    age: f64,
}

/// The closest pair among `points` (id, position).
pub fn closest_pair(points: &[(u8, Vector3<f64>)]) -> Option<Closest> {
    let mut best: Option<Closest> = None;
    for (i, (a, pa)) in points.iter().enumerate() {
        for (b, pb) in &points[i + 1..] {
            let d = (pa - pb).norm();
            if best.is_none_or(|c| d < c.distance) {
                best = Some(Closest {
                    a: *a,
                    b: *b,
                    distance: d,
                });
            }
        }
    }
    best
}

impl Snapshots {
    /// Snapshots of a mission's `scene`, sampling plans through `plans`; `controls`: whether
    /// the server takes commands.
    pub fn new(scene: Scene, plans: PlanLookup, links: Vec<LinkCounters>, controls: bool) -> Self {
        Self {
            scene,
            plans,
            links,
            sequences: Arc::new(|_| (0, 0)),
            history: BTreeMap::new(),
            controls,
        }
    }

    /// Shows each vehicle's frame loss from these counts.
    pub fn with_sequences(mut self, sequences: SequenceLookup) -> Self {
        self.sequences = sequences;
        self
    }

    /// Adds `frame` to the history and returns the snapshot's JSON.
    pub fn json(&mut self, frame: &LiveFrame) -> String {
        let t = frame.view.t;
        let vehicles = frame
            .view
            .vehicles
            .iter()
            .map(|v| {
                let rec = frame.vehicles.get(&v.id).cloned().unwrap_or_default();
                self.vehicle(v, rec, t)
            })
            .collect();
        self.history
            .retain(|id, _| frame.view.vehicles.iter().any(|v| v.id == *id));
        let mut points: Vec<(u8, Vector3<f64>)> = frame
            .view
            .vehicles
            .iter()
            .filter_map(|v| Some((v.id.0, v.position?)))
            .collect();
        points.extend(frame.view.neighbours.iter().map(|n| (n.id.0, n.position)));
        let snapshot = Snapshot {
            scene: &self.scene,
            t,
            fleet: FleetJson {
                plan_clock: frame.view.plan_clock,
                start_in: frame.view.start_in,
                waiting: frame.view.waiting.clone(),
                closest: closest_pair(&points),
                finished: frame.finished.clone(),
            },
            vehicles,
            neighbours: frame
                .view
                .neighbours
                .iter()
                .map(|n| NeighbourJson {
                    id: n.id.0,
                    position: arr(&n.position),
                    age: n.age,
                })
                .collect(),
            links: self.links_json(),
            controls: self.controls,
        };
        // Serialising plain structs of numbers and strings cannot fail.
        serde_json::to_string(&snapshot).unwrap_or_else(|e| format!("{{\"error\":\"{e}\"}}"))
    }

    /// One vehicle of the snapshot, its history brought up to date.
    fn vehicle(&mut self, v: &VehicleView, rec: RecordedVehicle, t: f64) -> VehicleJson {
        // The track and sparkline run on the vehicle's own clock (simulated time under a
        // simulator's speedup), the daemon's until the vehicle's is known.
        let vt = v.vehicle_time.unwrap_or(t);
        let counts = (self.sequences)(v.id);
        let h = self.history.entry(v.id).or_default();
        h.record(vt, v.position.as_ref().map(arr), rec.error);
        let loss = h.loss(vt, counts);
        let planned = match (rec.station.is_some(), (self.plans)(v.id)) {
            (true, Some(plan)) => {
                let steps = (AHEAD_S / AHEAD_EVERY_S) as usize;
                (0..=steps)
                    .map(|k| arr(&plan.sample(v.plan_time + k as f64 * AHEAD_EVERY_S).pos))
                    .collect()
            }
            _ => Vec::new(),
        };
        VehicleJson {
            id: v.id.0,
            state: v.state.to_string(),
            flavour: v.flavour.map(|f| match f {
                crate::vehicle::Flavour::Px4 => "PX4",
                crate::vehicle::Flavour::ArduPilot => "ArduPilot",
            }),
            mode: v.mode.clone(),
            armed: v.armed,
            station: rec.station,
            stations: rec.stations,
            plan_time: v.plan_time,
            duration: finite(rec.duration),
            error: rec.error,
            error_history: h.errors.iter().copied().collect(),
            position: v.position.as_ref().map(arr),
            setpoint: v.setpoint.as_ref().map(arr),
            planned,
            track: h.track.iter().map(|(_, p)| *p).collect(),
            last_heard: v.last_heard,
            loss: loss.map(|l| (l * 10.0).round() / 10.0),
            guard: GuardJson {
                pace: v.guard_pace,
                behind: v.behind,
                holding: v.yielding_to.is_some(),
                yielding_to: v.yielding_to.map(|id| id.0),
            },
            waits_for: v.waits_for.clone(),
            text: rec.text,
        }
    }

    /// Every link's counters now.
    fn links_json(&self) -> Vec<LinkJson> {
        self.links
            .iter()
            .map(|(name, stats)| {
                let s = stats.snapshot();
                LinkJson {
                    name: name.clone(),
                    peers: s.peers,
                    packets_in: s.packets_in,
                    packets_out: s.packets_out,
                    parse_errors: s.parse_errors,
                    signature_rejects: s.signature_rejects,
                    drops: s.drops,
                }
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vehicle::{State, VehicleView};

    fn view(id: u8, t: f64, x: f64) -> VehicleView {
        VehicleView {
            id: SystemId(id),
            state: State::Patrol,
            flavour: None,
            mode: Some("GUIDED".into()),
            armed: true,
            position: Some(Vector3::new(x, 0.0, 10.0)),
            setpoint: Some(Vector3::new(x, 0.5, 10.0)),
            plan_time: t,
            vehicle_time: Some(1000.0 + t),
            last_heard: Some(0.1),
            guard_pace: 1.0,
            behind: 0.0,
            yielding_to: None,
            waits_for: None,
        }
    }

    fn frame(t: f64, xs: &[f64]) -> LiveFrame {
        let vehicles: Vec<VehicleView> = xs
            .iter()
            .enumerate()
            .map(|(i, x)| view(i as u8 + 1, t, *x))
            .collect();
        LiveFrame {
            vehicles: vehicles
                .iter()
                .map(|v| {
                    (
                        v.id,
                        RecordedVehicle {
                            station: Some(3),
                            stations: 40,
                            duration: 200.0,
                            error: Some(0.25),
                            text: None,
                        },
                    )
                })
                .collect(),
            view: FleetView {
                t,
                vehicles,
                ..Default::default()
            },
            finished: None,
        }
    }

    /// A plan along x at 1 m/s.
    #[derive(Debug)]
    struct Line;

    impl crate::vehicle::Trajectory for Line {
        fn sample(&self, t: f64) -> crate::vehicle::TrajSample {
            crate::vehicle::TrajSample::hold(Vector3::new(t, 1.0, 2.0), 0.0)
        }
        fn duration(&self) -> f64 {
            f64::INFINITY
        }
    }

    fn snapshots() -> Snapshots {
        let plans: PlanLookup = Arc::new(|_| Some(Arc::new(Line) as SharedTrajectory));
        Snapshots::new(Scene::default(), plans, Vec::new(), true)
    }

    /// The first vehicle's list `key` of a snapshot (empty if missing).
    fn first_vehicle_list(v: &serde_json::Value, key: &str) -> Vec<serde_json::Value> {
        v["vehicles"][0][key]
            .as_array()
            .cloned()
            .unwrap_or_default()
    }

    #[test]
    fn the_track_keeps_sixty_seconds_and_the_plan_thirty_ahead() {
        let mut s = snapshots();
        let mut last = String::new();
        for k in 0..500 {
            let t = k as f64 * 0.2;
            last = s.json(&frame(t, &[t, 50.0]));
        }
        let v: serde_json::Value = serde_json::from_str(&last).unwrap_or_default();
        let track = first_vehicle_list(&v, "track");
        // 99.8 s of snapshots at 5 Hz: the last 60 s, one point every 0.4-0.6 s (every other
        // snapshot, or every third after a late one).
        assert!((100..=152).contains(&track.len()), "{}", track.len());
        let last = track.last().and_then(|p| p[0].as_f64()).unwrap_or(0.0);
        assert!(last >= 99.8 - TRACK_EVERY_S, "{last}");
        let first = track.first().and_then(|p| p[0].as_f64()).unwrap_or(0.0);
        assert!(first >= 99.8 - TRACK_S - 1e-9, "{first}");
        let planned = first_vehicle_list(&v, "planned");
        assert_eq!(planned.len(), 31);
        assert_eq!(planned[30][0].as_f64(), Some(99.8 + 30.0));
        let errors = first_vehicle_list(&v, "error_history");
        assert_eq!(errors.len(), 60);
        let d = v["fleet"]["closest"]["distance"]
            .as_f64()
            .unwrap_or(f64::NAN);
        assert!((d - 49.8).abs() < 1e-6, "{d}");
    }

    #[test]
    fn loss_is_over_the_last_ten_seconds_of_counts() {
        let mut h = History::default();
        // 50 frames a second, none lost for 20 s, then 5 of every 50 lost.
        let mut out = None;
        for k in 0..=30u64 {
            let lost = k.saturating_sub(20) * 5;
            let received = k * 50 - lost;
            out = h.loss(k as f64, (received, lost));
            if k == 20 {
                assert_eq!(out, Some(0.0));
            }
        }
        assert!((out.unwrap_or(0.0) - 10.0).abs() < 1e-9, "{out:?}");
        // Nothing heard since: no frames to say anything of.
        let mut quiet = History::default();
        assert_eq!(quiet.loss(0.0, (0, 0)), None);
        assert_eq!(quiet.loss(1.0, (0, 0)), None);
    }

    /// Under a simulator's speedup the vehicle's clock runs faster than the daemon's: the
    /// track keeps 60 s of the vehicle's time, and a reboot starts it again.
    #[test]
    fn the_track_runs_on_the_vehicles_clock() {
        let mut s = snapshots();
        let mut json = String::new();
        for k in 0..100 {
            let t = k as f64 * 0.2;
            let mut f = frame(t, &[t]);
            f.view.vehicles[0].vehicle_time = Some(5000.0 + 5.0 * t);
            json = s.json(&f);
        }
        let v: serde_json::Value = serde_json::from_str(&json).unwrap_or_default();
        let track = first_vehicle_list(&v, "track");
        // 19.8 s of the daemon's, 99 s of the vehicle's: the last 60 s of it, a point a
        // snapshot (1 s of vehicle time apart).
        assert!((59..=61).contains(&track.len()), "{}", track.len());
        let mut f = frame(20.0, &[20.0]);
        f.view.vehicles[0].vehicle_time = Some(3.0);
        let v: serde_json::Value = serde_json::from_str(&s.json(&f)).unwrap_or_default();
        assert_eq!(v["vehicles"][0]["track"].as_array().map(Vec::len), Some(1));
        assert_eq!(
            v["vehicles"][0]["error_history"].as_array().map(Vec::len),
            Some(1)
        );
    }

    #[test]
    fn a_vehicle_that_leaves_the_fleet_leaves_its_history() {
        let mut s = snapshots();
        s.json(&frame(0.0, &[1.0, 2.0]));
        assert_eq!(s.history.len(), 2);
        s.json(&frame(0.2, &[1.0]));
        assert_eq!(s.history.len(), 1);
    }

    #[test]
    fn an_endless_duration_is_null_not_infinity() {
        let mut s = snapshots();
        let mut f = frame(0.0, &[1.0]);
        if let Some(r) = f.vehicles.get_mut(&SystemId(1)) {
            r.duration = f64::INFINITY;
        }
        let v: serde_json::Value = serde_json::from_str(&s.json(&f)).unwrap_or_default();
        assert!(v["vehicles"][0]["duration"].is_null());
        assert_eq!(v["vehicles"][0]["plan_time"].as_f64(), Some(0.0));
    }

    #[test]
    fn outlines_of_round_and_boxed_keepouts() {
        let c = Keepout {
            name: "mast".into(),
            shape: Shape::Cylinder {
                centre: nalgebra::Vector2::new(10.0, 0.0),
                radius: 2.0,
                z_lo: 0.0,
                z_hi: 30.0,
            },
            margin: 1.0,
        };
        let o = KeepoutOutline::of(&c);
        assert_eq!(o.outline.len(), ROUND_SIDES);
        assert!(o
            .outline
            .iter()
            .all(|p| ((p[0] - 10.0).hypot(p[1]) - 2.0).abs() < 1e-9));
        let b = Keepout {
            name: "crane".into(),
            shape: Shape::Box {
                centre: Vector3::new(0.0, 0.0, 5.0),
                half: Vector3::new(2.0, 1.0, 5.0),
                yaw: std::f64::consts::FRAC_PI_2,
            },
            margin: 0.0,
        };
        let o = KeepoutOutline::of(&b);
        // Turned a quarter: the 4 m side runs north-south.
        assert!((o.outline[0][0] - 1.0).abs() < 1e-9 && (o.outline[0][1] + 2.0).abs() < 1e-9);
        assert_eq!((o.z_lo, o.z_hi), (0.0, 10.0));
    }
}
