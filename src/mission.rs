//! Mission files: the TOML schema, its defaults, and validation.
//!
//! A mission is parsed in two stages. Serde reads the file into `Raw*` structs (every table
//! `deny_unknown_fields`, so a typo is an error, never silently ignored); then [`parse`] checks
//! every value against its allowed range, collecting *all* problems as [`MissionIssue`]s with a
//! field path (`contour.r0`, `vehicle[2].id`), and builds the typed [`Mission`]. What only the
//! plan can show (divergence of the chaotic orbit, the geofence, separation) is checked by
//! [`crate::preflight`], which plans the mission.
//! The schema is documented, field by field, in `docs/mission.md`.

use std::collections::HashMap;
use std::fmt;

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::chaos::{Henon, Lozi, MapKind, Ndmh, State};
use crate::contour::{Contour, Station};
use crate::timing::Limits;

/// A MAVLink system id of a vehicle (1..=255). A newtype so it is never confused with an index.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct VehicleId(pub u8);

impl fmt::Display for VehicleId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.0)
    }
}

/// One problem found in a mission file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MissionIssue {
    /// Dotted field path, e.g. `contour.r0` or `vehicle[1].id` (0-based list index).
    pub path: String,
    pub message: String,
}

impl fmt::Display for MissionIssue {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.path, self.message)
    }
}

/// Every problem found in a mission (never empty).
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub struct MissionErrors {
    pub issues: Vec<MissionIssue>,
}

impl fmt::Display for MissionErrors {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, issue) in self.issues.iter().enumerate() {
            if i > 0 {
                writeln!(f)?;
            }
            write!(f, "{issue}")?;
        }
        Ok(())
    }
}

/// Where the mission's ENU frame (origin at the base of the structure's axis) sits in the world.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Origin {
    /// Placed relative to each vehicle's home by that vehicle's `home` (ENU metres).
    Local,
    /// Geodetic position of the axis base; the daemon uses the vehicles' reported homes.
    Global {
        lat_deg: f64,
        lon_deg: f64,
        alt_m: f64,
    },
}

/// How waypoints are joined in time.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TimingMode {
    /// C2 curve through every waypoint, durations from the vehicle limits (default).
    Smooth,
    /// Quintic rest-to-rest segments of fixed duration T_P, as in the paper.
    Paper,
}

/// Timing parameters (SPEC §2.6).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TimingSpec {
    pub mode: TimingMode,
    /// Paper T_P, seconds per segment (only used in `paper` mode).
    pub segment_duration: f64,
    pub limits: Limits,
}

/// Which way the vehicle's nose (camera) points.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum YawMode {
    /// Towards the axis point at the vehicle's height (default).
    FaceAxis,
    /// Along the horizontal velocity; the last heading is held when nearly stopped.
    AlongTrack,
    /// A fixed ENU yaw in radians (0 = east, anticlockwise).
    Fixed(f64),
}

/// Setpoint streaming parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StreamSpec {
    pub rate_hz: f64,
    pub yaw: YawMode,
}

/// What to do if two vehicles come closer than `min_separation`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SeparationPolicy {
    Refuse,
    Warn,
}

/// What a vehicle does when its patrol ends or is stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EndAction {
    Hold,
    Land,
    Rtl,
}

/// Safety limits, enforced by the planner (check) and by the daemon in flight.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Safety {
    pub min_separation: f64,
    pub separation_policy: SeparationPolicy,
    /// Δt, s: `check` also reports the closest approach when any vehicle's plan clock runs up
    /// to ±Δt from the others' (the slip margin, [`crate::plan::slip_margin`]).
    pub timing_slip: f64,
    /// Horizontal distance from the axis, m.
    pub max_radius: f64,
    /// Mission ENU z, m.
    pub min_alt: f64,
    pub max_alt: f64,
    pub max_tracking_error: f64,
    pub link_timeout: f64,
    pub end_action: EndAction,
    pub takeoff: bool,
    pub takeoff_alt: f64,
}

/// The chaotic source and its embedding (SPEC §2.1, §2.4).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MapSpec {
    pub kind: MapKind,
    /// S, metres per map unit.
    pub scale: f64,
    /// N0: waypoint j uses iterate N0 + j (iterates count from 1).
    pub transient: u64,
    /// Waypoints per vehicle.
    pub waypoints: usize,
    /// |state| beyond this (map units) is divergence.
    pub bound: f64,
}

/// One vehicle of the fleet.
#[derive(Clone, Debug, PartialEq)]
pub struct VehicleSpec {
    pub id: VehicleId,
    /// Initial map state (iterate 1).
    pub initial: State,
    /// Station offset along the bounce cycle (or lap, for closed contours).
    pub phase: usize,
    /// The vehicle's home (EKF origin) in mission ENU metres; `None` with a global origin.
    pub home: Option<Vector3<f64>>,
    /// Daemon endpoint for this vehicle, e.g. `udpin:127.0.0.1:14550` (parsed by `link`).
    pub link: Option<String>,
}

/// A validated mission.
#[derive(Clone, Debug, PartialEq)]
pub struct Mission {
    pub name: String,
    pub description: Option<String>,
    pub origin: Origin,
    pub contour: Contour,
    /// Number of stations along the contour.
    pub steps: usize,
    pub map: MapSpec,
    pub timing: TimingSpec,
    pub stream: StreamSpec,
    pub safety: Safety,
    pub vehicles: Vec<VehicleSpec>,
}

impl Mission {
    /// Parses a mission and checks its fields ([`parse`]; the plan-level checks are
    /// [`crate::preflight::validate`]'s).
    pub fn from_toml_str(s: &str) -> Result<Mission, MissionErrors> {
        parse(s)
    }

    /// Stations of the mission's contour.
    pub fn stations(&self) -> Result<Vec<Station>, crate::contour::ContourError> {
        self.contour.stations(self.steps)
    }

    /// Length of the station cycle: the bounce cycle 2·(steps−1) for open contours, the lap
    /// `steps` for closed ones.
    pub fn cycle_len(&self) -> usize {
        cycle_len(self.steps, self.contour.is_closed())
    }
}

/// Length of the station cycle (see [`Mission::cycle_len`]).
pub fn cycle_len(steps: usize, closed: bool) -> usize {
    if closed {
        steps
    } else {
        2 * (steps.max(2) - 1)
    }
}

// ---------------------------------------------------------------------------------------------
// Defaults and limits (kept here, next to the schema, and mirrored in docs/mission.md).

/// Default base initial condition of the map (the paper's (0.1, 0.1)).
pub const DEFAULT_INITIAL: State = [0.1, 0.1];
/// Per-vehicle increment of the default initial condition (paper: (0.1,0.1), (0.11,0.11)).
pub const INITIAL_STEP: f64 = 0.01;
pub const DEFAULT_TRANSIENT: u64 = 49_000;
pub const DEFAULT_BOUND: f64 = 1e3;
pub const DEFAULT_RATE_HZ: f64 = 20.0;
const MAX_STEPS: i64 = 1_000_000;
/// Waypoints per vehicle, and over the whole fleet: planning costs ~10 µs and ~90 bytes per
/// waypoint, so `check` of the largest mission stays within seconds (1 M waypoints of one
/// ring-sized vehicle is 28 days of patrol).
const MAX_WAYPOINTS: i64 = 1_000_000;
const MAX_FLEET_WAYPOINTS: u64 = 1_000_000;
/// Map iterations over the whole fleet (each vehicle iterates its own transient).
const MAX_FLEET_TRANSIENT: u64 = 100_000_000;
const MAX_TRANSIENT: i64 = 100_000_000;
const MAX_SPEED: f64 = 50.0;
const MAX_ACCEL: f64 = 50.0;
const MAX_LENGTH: f64 = 100_000.0;

// ---------------------------------------------------------------------------------------------
// Raw serde schema.

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawMission {
    name: String,
    description: Option<String>,
    #[serde(default)]
    origin: RawOrigin,
    contour: RawContour,
    #[serde(default)]
    map: RawMap,
    #[serde(default)]
    timing: RawTiming,
    #[serde(default)]
    stream: RawStream,
    #[serde(default)]
    safety: RawSafety,
    #[serde(default)]
    vehicle: Vec<RawVehicle>,
}

#[derive(Deserialize, Clone, Copy, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
enum Frame {
    #[default]
    Local,
    Global,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct RawOrigin {
    #[serde(default)]
    frame: Frame,
    lat: Option<f64>,
    lon: Option<f64>,
    alt: Option<f64>,
}

#[derive(Deserialize, Clone, Copy, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
enum ContourKind {
    Helix,
    Circle,
    Ellipse,
    Polyline,
}

/// One flat table for every contour kind, so `deny_unknown_fields` still catches typos; the
/// fields that do not belong to the chosen kind are reported by validation.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawContour {
    kind: ContourKind,
    steps: Option<i64>,
    r0: Option<f64>,
    growth: Option<f64>,
    pitch: Option<f64>,
    turns: Option<f64>,
    z0: Option<f64>,
    radius: Option<f64>,
    z: Option<f64>,
    a: Option<f64>,
    b: Option<f64>,
    points: Option<Vec<Vec<f64>>>,
    closed: Option<bool>,
}

#[derive(Deserialize, Clone, Copy, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
enum RawMapKind {
    #[default]
    Ndmh,
    Henon,
    Lozi,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct RawMap {
    #[serde(default)]
    kind: RawMapKind,
    c: Option<f64>,
    u: Option<f64>,
    k: Option<f64>,
    r: Option<f64>,
    d: Option<f64>,
    a: Option<f64>,
    b: Option<f64>,
    initial: Option<Vec<f64>>,
    scale: Option<f64>,
    transient: Option<i64>,
    waypoints: Option<i64>,
    bound: Option<f64>,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct RawTiming {
    mode: Option<TimingMode>,
    segment_duration: Option<f64>,
    cruise_speed: Option<f64>,
    max_speed: Option<f64>,
    max_accel: Option<f64>,
}

#[derive(Deserialize, Clone, Copy, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
enum RawYaw {
    #[default]
    FaceAxis,
    AlongTrack,
    Fixed,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct RawStream {
    rate_hz: Option<f64>,
    yaw: Option<RawYaw>,
    fixed_yaw_deg: Option<f64>,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct RawSafety {
    min_separation: Option<f64>,
    separation_policy: Option<SeparationPolicy>,
    timing_slip: Option<f64>,
    max_radius: Option<f64>,
    min_alt: Option<f64>,
    max_alt: Option<f64>,
    max_tracking_error: Option<f64>,
    link_timeout: Option<f64>,
    end_action: Option<EndAction>,
    takeoff: Option<bool>,
    takeoff_alt: Option<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawVehicle {
    id: i64,
    initial: Option<Vec<f64>>,
    phase: Option<i64>,
    home: Option<Vec<f64>>,
    link: Option<String>,
}

// ---------------------------------------------------------------------------------------------
// Issue collection helpers.

/// Problems collected while checking a mission (also by [`crate::preflight`]).
#[derive(Default)]
pub(crate) struct Issues(pub(crate) Vec<MissionIssue>);

impl Issues {
    pub(crate) fn push(&mut self, path: impl Into<String>, message: impl Into<String>) {
        self.0.push(MissionIssue {
            path: path.into(),
            message: message.into(),
        });
    }

    pub(crate) fn len(&self) -> usize {
        self.0.len()
    }

    /// `v` finite and `lo <= v <= hi` (bounds given with their meaning for the message).
    fn range(&mut self, path: &str, v: f64, lo: Bound, hi: Bound, unit: &str) -> f64 {
        if !v.is_finite() {
            self.push(path, format!("must be a finite number, got {v}"));
            return v;
        }
        let unit_sp = if unit.is_empty() {
            String::new()
        } else {
            format!(" {unit}")
        };
        match lo {
            Bound::Open(l) if v <= l => self.push(path, format!("must be > {l}{unit_sp}, got {v}")),
            Bound::Closed(l) if v < l => {
                self.push(path, format!("must be >= {l}{unit_sp}, got {v}"))
            }
            _ => match hi {
                Bound::Open(h) if v >= h => {
                    self.push(path, format!("must be < {h}{unit_sp}, got {v}"))
                }
                Bound::Closed(h) if v > h => {
                    self.push(path, format!("must be <= {h}{unit_sp}, got {v}"))
                }
                _ => {}
            },
        }
        v
    }

    /// An optional number: its value, or the field's default when absent, checked against
    /// what the field accepts.
    fn field(&mut self, f: &Field, v: Option<f64>) -> f64 {
        let Accepts { lo, hi, unit } = f.accepts;
        self.range(f.path, v.unwrap_or(f.default), lo, hi, unit)
    }

    fn positive(&mut self, path: &str, v: f64, max: f64, unit: &str) -> f64 {
        self.range(path, v, Bound::Open(0.0), Bound::Closed(max), unit)
    }

    fn finite(&mut self, path: &str, v: f64) -> f64 {
        self.range(path, v, Bound::None, Bound::None, "")
    }

    fn int(&mut self, path: &str, v: i64, lo: i64, hi: i64) -> i64 {
        if v < lo || v > hi {
            self.push(path, format!("must be in {lo}..={hi}, got {v}"));
        }
        v
    }

    /// A fixed-length array of finite numbers.
    fn vector<const N: usize>(&mut self, path: &str, v: &[f64]) -> Option<[f64; N]> {
        if v.len() != N {
            self.push(
                path,
                format!("must be an array of {N} numbers, got {} numbers", v.len()),
            );
            return None;
        }
        let mut out = [0.0; N];
        let mut ok = true;
        for (i, (o, x)) in out.iter_mut().zip(v).enumerate() {
            if !x.is_finite() {
                self.push(
                    format!("{path}[{i}]"),
                    format!("must be a finite number, got {x}"),
                );
                ok = false;
            }
            *o = *x;
        }
        ok.then_some(out)
    }

    /// A field given that the chosen kind does not use.
    fn unused<T>(&mut self, path: &str, v: &Option<T>, why: &str) {
        if v.is_some() {
            self.push(path, format!("is not used {why}"));
        }
    }
}

#[derive(Clone, Copy)]
enum Bound {
    None,
    Open(f64),
    Closed(f64),
}

/// What an optional numeric field accepts (for [`Issues::field`]): its bounds and unit.
#[derive(Clone, Copy)]
struct Accepts {
    lo: Bound,
    hi: Bound,
    unit: &'static str,
}

impl Accepts {
    /// In `(0, max]`.
    const fn positive(max: f64, unit: &'static str) -> Self {
        Accepts {
            lo: Bound::Open(0.0),
            hi: Bound::Closed(max),
            unit,
        }
    }

    /// In `[lo, hi]`.
    const fn closed(lo: f64, hi: f64, unit: &'static str) -> Self {
        Accepts {
            lo: Bound::Closed(lo),
            hi: Bound::Closed(hi),
            unit,
        }
    }

    /// A coordinate in metres, within ±[`MAX_LENGTH`].
    const COORDINATE: Accepts = Accepts::closed(-MAX_LENGTH, MAX_LENGTH, "m");
}

/// An optional numeric field: its path, its default and what it accepts. The fields below are
/// the mission's simple numbers, checked by [`Issues::field`].
struct Field {
    path: &'static str,
    default: f64,
    accepts: Accepts,
}

impl Field {
    const fn new(path: &'static str, default: f64, accepts: Accepts) -> Self {
        Field {
            path,
            default,
            accepts,
        }
    }
}

const CONTOUR_GROWTH: Field = Field::new(
    "contour.growth",
    0.0,
    Accepts::closed(-MAX_LENGTH, MAX_LENGTH, "m/rad"),
);
const CONTOUR_Z0: Field = Field::new("contour.z0", 0.0, Accepts::COORDINATE);
const CONTOUR_Z: Field = Field::new("contour.z", 0.0, Accepts::COORDINATE);
const MAP_SCALE: Field = Field::new(
    "map.scale",
    1.0,
    Accepts::positive(1000.0, "m per map unit"),
);
const MAP_BOUND: Field = Field::new(
    "map.bound",
    DEFAULT_BOUND,
    Accepts::positive(1e12, "map units"),
);
const TIMING_SEGMENT_DURATION: Field = Field::new(
    "timing.segment_duration",
    60.0,
    Accepts::positive(3600.0, "s"),
);
const TIMING_CRUISE_SPEED: Field = Field::new(
    "timing.cruise_speed",
    5.0,
    Accepts::positive(MAX_SPEED, "m/s"),
);
/// Its default, 8 m/s, is raised to `cruise_speed` when that is faster (see [`build_timing`]).
const TIMING_MAX_SPEED: Field =
    Field::new("timing.max_speed", 8.0, Accepts::positive(MAX_SPEED, "m/s"));
const TIMING_MAX_ACCEL: Field = Field::new(
    "timing.max_accel",
    3.0,
    Accepts::positive(MAX_ACCEL, "m/s²"),
);
const STREAM_RATE_HZ: Field = Field::new(
    "stream.rate_hz",
    DEFAULT_RATE_HZ,
    Accepts::closed(2.0, 100.0, "Hz"),
);
const STREAM_FIXED_YAW_DEG: Field = Field::new(
    "stream.fixed_yaw_deg",
    0.0,
    Accepts::closed(-360.0, 360.0, "deg"),
);
const SAFETY_MIN_SEPARATION: Field = Field::new(
    "safety.min_separation",
    3.0,
    Accepts::closed(0.0, 1000.0, "m"),
);
/// A minute of slip is far beyond any start protocol's error; the bound keeps the margin's
/// search window (4·Δt wide) meaningful.
const SAFETY_TIMING_SLIP: Field =
    Field::new("safety.timing_slip", 2.0, Accepts::closed(0.0, 60.0, "s"));
const SAFETY_MAX_RADIUS: Field = Field::new(
    "safety.max_radius",
    100.0,
    Accepts::positive(MAX_LENGTH, "m"),
);
const SAFETY_MIN_ALT: Field = Field::new("safety.min_alt", 2.0, Accepts::COORDINATE);
const SAFETY_MAX_ALT: Field = Field::new("safety.max_alt", 120.0, Accepts::COORDINATE);
const SAFETY_MAX_TRACKING_ERROR: Field = Field::new(
    "safety.max_tracking_error",
    5.0,
    Accepts::positive(1000.0, "m"),
);
const SAFETY_LINK_TIMEOUT: Field =
    Field::new("safety.link_timeout", 3.0, Accepts::closed(0.1, 600.0, "s"));
const SAFETY_TAKEOFF_ALT: Field =
    Field::new("safety.takeoff_alt", 5.0, Accepts::positive(1000.0, "m"));

// ---------------------------------------------------------------------------------------------
// Validation.

/// Parses a mission and checks every field (schema, ranges, consistency); returns every
/// problem found. The checks that need the plan (divergence, geofence, separation) are
/// [`crate::preflight::validate`]'s.
///
/// Problems of the file's syntax or types (toml stops at the first) are one issue; range and
/// consistency problems are all collected.
pub fn parse(src: &str) -> Result<Mission, MissionErrors> {
    let raw: RawMission = toml::from_str(src).map_err(|e| MissionErrors {
        issues: vec![parse_issue(src, &e)],
    })?;
    let mut is = Issues::default();
    let mission = build(raw, &mut is);
    match mission {
        Some(m) if is.len() == 0 => Ok(m),
        _ => Err(MissionErrors { issues: is.0 }),
    }
}

fn build(raw: RawMission, is: &mut Issues) -> Option<Mission> {
    if raw.name.trim().is_empty() {
        is.push("name", "must not be empty");
    }
    let origin = build_origin(&raw.origin, is);
    let contour = build_contour(&raw.contour, is);
    let steps = raw.contour.steps.map_or(Some(60), |s| {
        let before = is.len();
        is.int("contour.steps", s, 2, MAX_STEPS);
        (is.len() == before).then_some(s as usize)
    });
    let closed = contour.as_ref().map(Contour::is_closed);
    let cycle = match (steps, closed) {
        (Some(s), Some(c)) => Some(cycle_len(s, c)),
        _ => None,
    };
    let map = build_map(&raw.map, cycle, is);
    let timing = build_timing(&raw.timing, is);
    let stream = build_stream(&raw.stream, is);
    let safety = build_safety(&raw.safety, is);
    let base = map.as_ref().map_or(DEFAULT_INITIAL, |m| m.1);
    let vehicles = build_vehicles(&raw.vehicle, &origin, base, cycle, closed, is);
    let (map, _) = map?;
    // Bound the work the planner (and so `check`) does for the whole fleet.
    let n = vehicles.len().max(1) as u64;
    if n * map.waypoints as u64 > MAX_FLEET_WAYPOINTS {
        is.push(
            "map.waypoints",
            format!(
                "{} waypoints × {n} vehicles is more than the {MAX_FLEET_WAYPOINTS} a fleet may plan",
                map.waypoints
            ),
        );
    }
    if n * map.transient > MAX_FLEET_TRANSIENT {
        is.push(
            "map.transient",
            format!(
                "{} iterates × {n} vehicles is more than the {MAX_FLEET_TRANSIENT} a fleet may iterate",
                map.transient
            ),
        );
    }
    Some(Mission {
        name: raw.name,
        description: raw.description,
        origin: origin?,
        contour: contour?,
        steps: steps?,
        map,
        timing: timing?,
        stream: stream?,
        safety: safety?,
        vehicles,
    })
}

fn build_origin(o: &RawOrigin, is: &mut Issues) -> Option<Origin> {
    match o.frame {
        Frame::Local => {
            for (name, v) in [("lat", &o.lat), ("lon", &o.lon), ("alt", &o.alt)] {
                is.unused(
                    &format!("origin.{name}"),
                    v,
                    "with origin.frame = \"local\"",
                );
            }
            Some(Origin::Local)
        }
        Frame::Global => {
            let before = is.len();
            let mut get = |name: &str, v: Option<f64>, lo: f64, hi: f64, unit: &str| {
                let path = format!("origin.{name}");
                match v {
                    None => {
                        is.push(path, "is required with origin.frame = \"global\"");
                        0.0
                    }
                    Some(v) => is.range(&path, v, Bound::Closed(lo), Bound::Closed(hi), unit),
                }
            };
            let lat = get("lat", o.lat, -90.0, 90.0, "deg");
            let lon = get("lon", o.lon, -180.0, 180.0, "deg");
            let alt = get("alt", o.alt, -500.0, 10_000.0, "m");
            (is.len() == before).then_some(Origin::Global {
                lat_deg: lat,
                lon_deg: lon,
                alt_m: alt,
            })
        }
    }
}

fn build_contour(c: &RawContour, is: &mut Issues) -> Option<Contour> {
    let before = is.len();
    let kind = match c.kind {
        ContourKind::Helix => "helix",
        ContourKind::Circle => "circle",
        ContourKind::Ellipse => "ellipse",
        ContourKind::Polyline => "polyline",
    };
    check_unused_contour_fields(c, kind, is);
    let contour = match c.kind {
        ContourKind::Helix => build_helix(c, kind, is),
        ContourKind::Circle => {
            let radius = required(kind, "radius", c.radius, is);
            if c.radius.is_some() {
                is.positive("contour.radius", radius, MAX_LENGTH, "m");
            }
            let z = is.field(&CONTOUR_Z, c.z);
            Contour::Circle { radius, z }
        }
        ContourKind::Ellipse => {
            let a = required(kind, "a", c.a, is);
            let b = required(kind, "b", c.b, is);
            if c.a.is_some() {
                is.positive("contour.a", a, MAX_LENGTH, "m");
            }
            if c.b.is_some() {
                is.positive("contour.b", b, MAX_LENGTH, "m");
            }
            let z = is.field(&CONTOUR_Z, c.z);
            Contour::Ellipse { a, b, z }
        }
        ContourKind::Polyline => build_polyline(c, is),
    };
    if is.len() == before {
        // Backstop: the contour module's own checks (e.g. a length that overflows).
        if let Err(e) = contour.validate() {
            is.push("contour", e.to_string());
        }
    }
    (is.len() == before).then_some(contour)
}

/// A number the contour kind needs (NaN, with an issue, when it is missing).
fn required(kind: &str, name: &str, v: Option<f64>, is: &mut Issues) -> f64 {
    match v {
        Some(v) => v,
        None => {
            is.push(
                format!("contour.{name}"),
                format!("is required for contour.kind = \"{kind}\""),
            );
            f64::NAN
        }
    }
}

/// The numbers each contour kind uses; the others must be absent.
fn check_unused_contour_fields(c: &RawContour, kind: &str, is: &mut Issues) {
    let why = format!("by contour.kind = \"{kind}\"");
    let uses: &[&str] = match c.kind {
        ContourKind::Helix => &["r0", "growth", "pitch", "turns", "z0"],
        ContourKind::Circle => &["radius", "z"],
        ContourKind::Ellipse => &["a", "b", "z"],
        ContourKind::Polyline => &[],
    };
    let numbers = [
        ("r0", &c.r0),
        ("growth", &c.growth),
        ("pitch", &c.pitch),
        ("turns", &c.turns),
        ("z0", &c.z0),
        ("radius", &c.radius),
        ("z", &c.z),
        ("a", &c.a),
        ("b", &c.b),
    ];
    for (n, v) in numbers.into_iter().filter(|(n, _)| !uses.contains(n)) {
        is.unused(&format!("contour.{n}"), v, &why);
    }
    if !matches!(c.kind, ContourKind::Polyline) {
        is.unused("contour.points", &c.points, &why);
        is.unused("contour.closed", &c.closed, &why);
    }
}

fn build_helix(c: &RawContour, kind: &str, is: &mut Issues) -> Contour {
    let r0 = required(kind, "r0", c.r0, is);
    let pitch = required(kind, "pitch", c.pitch, is);
    let turns = required(kind, "turns", c.turns, is);
    let n = is.len();
    if c.r0.is_some() {
        is.positive("contour.r0", r0, MAX_LENGTH, "m");
    }
    let growth = is.field(&CONTOUR_GROWTH, c.growth);
    if c.pitch.is_some() {
        is.range(
            "contour.pitch",
            pitch,
            Bound::Closed(-MAX_LENGTH),
            Bound::Closed(MAX_LENGTH),
            "m/turn",
        );
    }
    if c.turns.is_some() {
        is.positive("contour.turns", turns, 1000.0, "turns");
    }
    let z0 = is.field(&CONTOUR_Z0, c.z0);
    if is.len() == n && c.r0.is_some() && c.turns.is_some() {
        let r_end = r0 + growth * std::f64::consts::TAU * turns;
        if r_end <= 0.0 {
            is.push(
                "contour.growth",
                format!("the helix radius must stay > 0 m: r0 + growth·2π·turns = {r_end:.3} m"),
            );
        }
    }
    Contour::Helix {
        r0,
        growth,
        pitch,
        turns,
        z0,
    }
}

fn build_polyline(c: &RawContour, is: &mut Issues) -> Contour {
    let closed = c.closed.unwrap_or(false);
    let mut points: Vec<Vector3<f64>> = Vec::new();
    match &c.points {
        None => is.push(
            "contour.points",
            "is required for contour.kind = \"polyline\"",
        ),
        Some(ps) => {
            let need = if closed { 3 } else { 2 };
            if ps.len() < need {
                is.push(
                    "contour.points",
                    format!(
                        "needs at least {need} points for a{} polyline, got {}",
                        if closed { " closed" } else { "n open" },
                        ps.len()
                    ),
                );
            }
            for (i, p) in ps.iter().enumerate() {
                if let Some(v) = is.vector::<3>(&format!("contour.points[{i}]"), p) {
                    let v = Vector3::from(v);
                    if let Some(prev) = points.last() {
                        if (v - prev).norm() < 1e-6 {
                            is.push(format!("contour.points[{i}]"), "repeats the previous point");
                        }
                    }
                    points.push(v);
                }
            }
        }
    }
    Contour::Polyline { points, closed }
}

/// Returns the map spec and the base initial condition.
fn build_map(m: &RawMap, cycle: Option<usize>, is: &mut Issues) -> Option<(MapSpec, State)> {
    let before = is.len();
    let get = |v: Option<f64>, default: f64, name: &str, is: &mut Issues| -> f64 {
        let v = v.unwrap_or(default);
        is.finite(&format!("map.{name}"), v)
    };
    let kind = match m.kind {
        RawMapKind::Ndmh => {
            let why = "by map.kind = \"ndmh\"";
            is.unused("map.a", &m.a, why);
            is.unused("map.b", &m.b, why);
            let def = Ndmh::default();
            MapKind::Ndmh(Ndmh {
                c: get(m.c, def.c, "c", is),
                u: get(m.u, def.u, "u", is),
                k: get(m.k, def.k, "k", is),
                r: get(m.r, def.r, "r", is),
                d: get(m.d, def.d, "d", is),
            })
        }
        RawMapKind::Henon | RawMapKind::Lozi => {
            let why = if m.kind == RawMapKind::Henon {
                "by map.kind = \"henon\""
            } else {
                "by map.kind = \"lozi\""
            };
            for (n, v) in [
                ("c", &m.c),
                ("u", &m.u),
                ("k", &m.k),
                ("r", &m.r),
                ("d", &m.d),
            ] {
                is.unused(&format!("map.{n}"), v, why);
            }
            if m.kind == RawMapKind::Henon {
                let def = Henon::default();
                MapKind::Henon(Henon {
                    a: get(m.a, def.a, "a", is),
                    b: get(m.b, def.b, "b", is),
                })
            } else {
                let def = Lozi::default();
                MapKind::Lozi(Lozi {
                    a: get(m.a, def.a, "a", is),
                    b: get(m.b, def.b, "b", is),
                })
            }
        }
    };
    let initial = match &m.initial {
        None => Some(DEFAULT_INITIAL),
        Some(v) => is.vector::<2>("map.initial", v),
    };
    let scale = is.field(&MAP_SCALE, m.scale);
    let transient = is.int(
        "map.transient",
        m.transient.unwrap_or(DEFAULT_TRANSIENT as i64),
        1,
        MAX_TRANSIENT,
    );
    let waypoints = match (m.waypoints, cycle) {
        (Some(w), _) => is.int("map.waypoints", w, 2, MAX_WAYPOINTS) as usize,
        // One full cycle, ending where it started.
        (None, Some(c)) => c + 1,
        (None, None) => 2,
    };
    let bound = is.field(&MAP_BOUND, m.bound);
    (is.len() == before).then_some((
        MapSpec {
            kind,
            scale,
            transient: transient as u64,
            waypoints,
            bound,
        },
        initial?,
    ))
}

fn build_timing(t: &RawTiming, is: &mut Issues) -> Option<TimingSpec> {
    let before = is.len();
    let segment_duration = is.field(&TIMING_SEGMENT_DURATION, t.segment_duration);
    let cruise = is.field(&TIMING_CRUISE_SPEED, t.cruise_speed);
    let max_speed = is.field(
        &TIMING_MAX_SPEED,
        Some(t.max_speed.unwrap_or(8.0_f64.max(cruise))),
    );
    let max_accel = is.field(&TIMING_MAX_ACCEL, t.max_accel);
    if is.len() == before && cruise > max_speed {
        is.push(
            "timing.cruise_speed",
            format!("must be <= timing.max_speed ({max_speed} m/s), got {cruise} m/s"),
        );
    }
    (is.len() == before).then_some(TimingSpec {
        mode: t.mode.unwrap_or(TimingMode::Smooth),
        segment_duration,
        limits: Limits {
            cruise_speed: cruise,
            max_speed,
            max_accel,
        },
    })
}

fn build_stream(s: &RawStream, is: &mut Issues) -> Option<StreamSpec> {
    let before = is.len();
    let rate_hz = is.field(&STREAM_RATE_HZ, s.rate_hz);
    let yaw = match s.yaw.unwrap_or_default() {
        RawYaw::FaceAxis | RawYaw::AlongTrack if s.fixed_yaw_deg.is_some() => {
            is.push(
                "stream.fixed_yaw_deg",
                "is only used with stream.yaw = \"fixed\"",
            );
            YawMode::FaceAxis
        }
        RawYaw::FaceAxis => YawMode::FaceAxis,
        RawYaw::AlongTrack => YawMode::AlongTrack,
        RawYaw::Fixed => {
            let deg = is.field(&STREAM_FIXED_YAW_DEG, s.fixed_yaw_deg);
            YawMode::Fixed(deg.to_radians())
        }
    };
    (is.len() == before).then_some(StreamSpec { rate_hz, yaw })
}

fn build_safety(s: &RawSafety, is: &mut Issues) -> Option<Safety> {
    let before = is.len();
    let min_separation = is.field(&SAFETY_MIN_SEPARATION, s.min_separation);
    let timing_slip = is.field(&SAFETY_TIMING_SLIP, s.timing_slip);
    let max_radius = is.field(&SAFETY_MAX_RADIUS, s.max_radius);
    let min_alt = is.field(&SAFETY_MIN_ALT, s.min_alt);
    let max_alt = is.field(&SAFETY_MAX_ALT, s.max_alt);
    let alt_ok = is.len() == before;
    if alt_ok && min_alt >= max_alt {
        is.push(
            "safety.max_alt",
            format!("must be > safety.min_alt ({min_alt} m), got {max_alt} m"),
        );
    }
    let max_tracking_error = is.field(&SAFETY_MAX_TRACKING_ERROR, s.max_tracking_error);
    let link_timeout = is.field(&SAFETY_LINK_TIMEOUT, s.link_timeout);
    let takeoff = s.takeoff.unwrap_or(false);
    let takeoff_alt = is.field(&SAFETY_TAKEOFF_ALT, s.takeoff_alt);
    if alt_ok && takeoff_alt.is_finite() && takeoff_alt > max_alt {
        is.push(
            "safety.takeoff_alt",
            format!("must be <= safety.max_alt ({max_alt} m), got {takeoff_alt} m"),
        );
    }
    (is.len() == before).then_some(Safety {
        min_separation,
        separation_policy: s.separation_policy.unwrap_or(SeparationPolicy::Refuse),
        timing_slip,
        max_radius,
        min_alt,
        max_alt,
        max_tracking_error,
        link_timeout,
        end_action: s.end_action.unwrap_or(EndAction::Hold),
        takeoff,
        takeoff_alt,
    })
}

fn build_vehicles(
    raw: &[RawVehicle],
    origin: &Option<Origin>,
    base: State,
    cycle: Option<usize>,
    closed: Option<bool>,
    is: &mut Issues,
) -> Vec<VehicleSpec> {
    if raw.is_empty() {
        is.push("vehicle", "the mission needs at least one [[vehicle]]");
    }
    let n = raw.len();
    // One id per mission, whatever the links: the daemon drives one machine per system id
    // (and `run` refuses a second one), so vehicles on two links must differ too.
    let mut seen: HashMap<i64, usize> = HashMap::new();
    let mut out = Vec::with_capacity(n);
    for (i, v) in raw.iter().enumerate() {
        let p = |f: &str| format!("vehicle[{i}].{f}");
        let before = is.len();
        is.int(&p("id"), v.id, 1, 255);
        if let Some(first) = seen.insert(v.id, i) {
            let links = if v.link.is_some() {
                " (system ids must differ across links too)"
            } else {
                ""
            };
            is.push(
                p("id"),
                format!(
                    "duplicate vehicle id {} (also vehicle[{first}]){links}",
                    v.id
                ),
            );
        }
        let initial = match &v.initial {
            Some(x) => is.vector::<2>(&p("initial"), x).unwrap_or(base),
            None => [
                base[0] + INITIAL_STEP * i as f64,
                base[1] + INITIAL_STEP * i as f64,
            ],
        };
        let phase = match (v.phase, cycle) {
            (Some(ph), Some(c)) => is.int(&p("phase"), ph, 0, c as i64 - 1) as usize,
            (Some(ph), None) => ph.max(0) as usize,
            // Spread along the contour, all starting in the same direction: on an open
            // contour phases k and cycle−k share a station, so spread over the stations.
            (None, Some(c)) => {
                let span = if closed == Some(true) { c } else { c / 2 };
                (i * span + n / 2) / n.max(1) % c.max(1)
            }
            (None, None) => 0,
        };
        let home = match (origin, &v.home) {
            (Some(Origin::Local), None) => {
                is.push(
                    p("home"),
                    "is required with origin.frame = \"local\" (the vehicle's home in mission ENU metres)",
                );
                None
            }
            (Some(Origin::Global { .. }), Some(_)) => {
                is.push(
                    p("home"),
                    "is not used with origin.frame = \"global\" (the vehicle's reported home is)",
                );
                None
            }
            (_, Some(h)) => is.vector::<3>(&p("home"), h).map(Vector3::from),
            (_, None) => None,
        };
        if let Some(link) = &v.link {
            if link.trim().is_empty() {
                is.push(p("link"), "must not be empty");
            }
        }
        if is.len() == before {
            out.push(VehicleSpec {
                id: VehicleId(v.id as u8),
                initial,
                phase,
                home,
                link: v.link.clone(),
            });
        }
    }
    out
}

// ---------------------------------------------------------------------------------------------
// Parse errors: name the field.

fn parse_issue(src: &str, e: &toml::de::Error) -> MissionIssue {
    let msg = e.message().trim().replace('\n', "; ");
    let Some(span) = e.span() else {
        return MissionIssue {
            path: "toml".into(),
            message: msg,
        };
    };
    let (line, col) = line_col(src, span.start);
    let mut path = key_path_at(src, span.start);
    let on_header = {
        let ls = src[..span.start.min(src.len())]
            .rfind('\n')
            .map_or(0, |i| i + 1);
        src[ls..].trim_start().starts_with('[')
    };
    // "missing field `x`" points at the table that lacks it.
    if let Some(field) = backticked(&msg, "missing field `") {
        path = table_path_at(src, span.start);
        path = if path.is_empty() {
            field
        } else {
            format!("{path}.{field}")
        };
    } else if on_header {
        // An unknown `[table]`: the header names it.
        path = table_path_at(src, span.start);
    } else if let Some(field) = backticked(&msg, "unknown field `") {
        let table = table_path_at(src, span.start);
        let inline = inline_prefix(src, span.start);
        path = [table, inline, field]
            .into_iter()
            .filter(|s| !s.is_empty())
            .collect::<Vec<_>>()
            .join(".");
    }
    if path.is_empty() {
        path = "toml".into();
    }
    MissionIssue {
        path,
        message: format!("{msg} (line {line}, column {col})"),
    }
}

fn backticked(msg: &str, prefix: &str) -> Option<String> {
    let rest = &msg[msg.find(prefix)? + prefix.len()..];
    Some(rest[..rest.find('`')?].to_string())
}

fn line_col(src: &str, offset: usize) -> (usize, usize) {
    let offset = offset.min(src.len());
    let before = src.get(..offset).unwrap_or(src);
    let line = before.matches('\n').count() + 1;
    let col = before
        .rfind('\n')
        .map_or(before.len(), |i| before.len() - i - 1)
        + 1;
    (line, col)
}

/// The path of the table (header) in force at `offset`, with `[[array]]` indices.
fn table_path_at(src: &str, offset: usize) -> String {
    let mut path = String::new();
    let mut counts: HashMap<String, usize> = HashMap::new();
    let mut pos = 0;
    for line in src.split_inclusive('\n') {
        if pos > offset {
            break;
        }
        let t = strip_comment(line).trim();
        // Unclosed headers (a syntax error) still name their table.
        if let Some(name) = t.strip_prefix("[[").map(|r| r.trim_end_matches(']')) {
            let name = normalize_key(name);
            let c = counts.entry(name.clone()).or_insert(0);
            path = format!("{name}[{c}]");
            *c += 1;
        } else if let Some(name) = t.strip_prefix('[').map(|r| r.trim_end_matches(']')) {
            path = normalize_key(name);
        }
        pos += line.len();
    }
    path
}

fn normalize_key(k: &str) -> String {
    k.split('.')
        .map(|p| p.trim().trim_matches('"').trim_matches('\''))
        .collect::<Vec<_>>()
        .join(".")
}

fn strip_comment(line: &str) -> &str {
    // Good enough for key/header lines: '#' inside strings does not occur before the '='.
    match line.find('#') {
        Some(i) if !line[..i].contains('"') && !line[..i].contains('\'') => &line[..i],
        _ => line,
    }
}

/// Keys of the inline tables (`key = { ... `) open at `offset` on its line.
fn inline_prefix(src: &str, offset: usize) -> String {
    let line_start = src[..offset.min(src.len())]
        .rfind('\n')
        .map_or(0, |i| i + 1);
    let before = &src[line_start..offset.min(src.len())];
    let mut stack: Vec<String> = Vec::new();
    let mut last_key = String::new();
    let mut token = String::new();
    for ch in before.chars() {
        match ch {
            '=' => {
                last_key = normalize_key(token.trim());
                token.clear();
            }
            '{' => {
                stack.push(last_key.clone());
                token.clear();
            }
            '}' => {
                stack.pop();
                token.clear();
            }
            ',' => token.clear(),
            _ => token.push(ch),
        }
    }
    stack.join(".")
}

/// Full key path of the key or value at `offset`.
fn key_path_at(src: &str, offset: usize) -> String {
    let table = table_path_at(src, offset);
    let off = offset.min(src.len());
    let line_start = src[..off].rfind('\n').map_or(0, |i| i + 1);
    let line_end = src[off..].find('\n').map_or(src.len(), |i| off + i);
    let line = &src[line_start..line_end];
    let col = off - line_start;
    let before = &line[..col.min(line.len())];
    let inline = inline_prefix(src, offset);
    // The key is the last `name =` before the offset, or the word at the offset.
    let key = match before.rfind('=') {
        Some(eq) => {
            let lhs = &before[..eq];
            let start = lhs.rfind(['{', ',']).map_or(0, |i| i + 1);
            normalize_key(lhs[start..].trim())
        }
        None => {
            let rest = &line[col.min(line.len())..];
            let end = rest.find('=').unwrap_or(rest.len());
            normalize_key(rest[..end].trim())
        }
    };
    // A header line: the path is the header itself.
    if line.trim_start().starts_with('[') {
        return table;
    }
    [table, inline, key]
        .into_iter()
        .filter(|s| !s.is_empty())
        .collect::<Vec<_>>()
        .join(".")
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// The smallest valid mission (also the base of preflight's tests).
    pub(crate) const MINIMAL: &str = r#"
name = "t"
[contour]
kind = "circle"
radius = 10.0
z = 10.0
steps = 12
[map]
scale = 1.0
transient = 100
[[vehicle]]
id = 1
home = [0, -40, 0]
"#;

    fn issues(src: &str) -> Vec<MissionIssue> {
        match parse(src) {
            Ok(_) => Vec::new(),
            Err(e) => e.issues,
        }
    }

    #[test]
    fn minimal_mission_is_valid_with_defaults() {
        let v = parse(MINIMAL).map_err(|e| e.to_string());
        let v = v.as_ref();
        let m = match v {
            Ok(m) => m,
            Err(e) => panic!("{e}"),
        };
        assert_eq!(m.stream.rate_hz, 20.0);
        assert_eq!(m.map.transient, 100);
        assert_eq!(m.map.waypoints, 13);
        assert_eq!(m.vehicles[0].initial, [0.1, 0.1]);
        assert_eq!(m.timing.mode, TimingMode::Smooth);
    }

    #[test]
    fn collects_every_range_problem() {
        let src = MINIMAL
            .replace("radius = 10.0", "radius = -3")
            .replace("scale = 1.0", "scale = 0")
            + "[stream]\nrate_hz = 200\n";
        let paths: Vec<_> = issues(&src).into_iter().map(|i| i.path).collect();
        assert!(paths.contains(&"contour.radius".to_string()), "{paths:?}");
        assert!(paths.contains(&"map.scale".to_string()), "{paths:?}");
        assert!(paths.contains(&"stream.rate_hz".to_string()), "{paths:?}");
        let msg = issues(&src)
            .into_iter()
            .find(|i| i.path == "contour.radius")
            .map(|i| i.message);
        assert_eq!(msg.as_deref(), Some("must be > 0 m, got -3"));
    }

    #[test]
    fn parse_errors_name_the_field_and_line() {
        let src = MINIMAL.replace("radius = 10.0", "radius = \"ten\"");
        let is = issues(&src);
        assert_eq!(is.len(), 1);
        assert_eq!(is[0].path, "contour.radius");
        assert!(is[0].message.contains("line 5"), "{}", is[0].message);

        let src = MINIMAL.replace("id = 1", "id = 1\nspeed = 3");
        let is = issues(&src);
        assert_eq!(is[0].path, "vehicle[0].speed", "{is:?}");

        let src = MINIMAL.replace("[map]", "[mapp]");
        assert_eq!(issues(&src)[0].path, "mapp");

        let src = "name = 'x'\n[[vehicle]]\nid = 1\nhome = [0,0,0]\n";
        assert_eq!(issues(src)[0].path, "contour");
    }

    #[test]
    fn inline_table_paths() {
        let src = format!("map = {{ scale = 'x' }}\n{MINIMAL}").replace("[map]\nscale = 1.0\n", "");
        assert_eq!(issues(&src)[0].path, "map.scale");
        let src = format!("map = {{ scale = 1, sclae = 2 }}\n{MINIMAL}")
            .replace("[map]\nscale = 1.0\n", "");
        assert_eq!(issues(&src)[0].path, "map.sclae");
    }

    #[test]
    fn duplicate_ids_are_reported_with_both_indices() {
        let src = MINIMAL.to_string() + "[[vehicle]]\nid = 1\nhome = [5, -40, 0]\n";
        let is = issues(&src);
        assert_eq!(is[0].path, "vehicle[1].id");
        assert!(is[0].message.contains("vehicle[0]"));
    }

    #[test]
    fn the_same_id_on_two_links_is_refused_as_run_does() {
        let src = MINIMAL.replace(
            "[[vehicle]]\nid = 1\n",
            "[[vehicle]]\nid = 1\nlink = \"tcpout:127.0.0.1:5760\"\n",
        ) + "[[vehicle]]\nid = 1\nlink = \"tcpout:127.0.0.1:5770\"\nhome = [5, -40, 0]\n";
        let is = issues(&src);
        assert!(
            is.iter()
                .any(|i| i.path == "vehicle[1].id" && i.message.contains("across links")),
            "{is:?}"
        );
    }

    #[test]
    fn default_phases_spread_over_the_cycle() {
        let mut src = MINIMAL.to_string();
        for i in 1..4 {
            src += &format!("[[vehicle]]\nid = {}\nhome = [{}, -40, 0]\n", i + 1, 5 * i);
        }
        let src = src + "[safety]\nseparation_policy = \"warn\"\n";
        let m = Mission::from_toml_str(&src).map_err(|e| e.to_string());
        let phases: Vec<_> = m
            .iter()
            .flat_map(|m| m.vehicles.iter().map(|v| v.phase))
            .collect();
        assert_eq!(phases, vec![0, 3, 6, 9]);
    }
}
