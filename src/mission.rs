//! Mission files: the TOML schema, its defaults, and validation.
//!
//! A mission is parsed in two stages. Serde reads the file into `Raw*` structs (every table
//! `deny_unknown_fields`, so a typo is an error, never silently ignored); then [`parse`] checks
//! every value against its allowed range, collecting *all* problems as [`MissionIssue`]s with a
//! field path (`contour.r0`, `vehicle[2].id`), and builds the typed [`Mission`]. What only the
//! plan can show (divergence of the chaotic orbit, the geofence, separation) is checked by
//! [`crate::preflight`], which plans the mission.
//! The schema is documented, field by field, in `docs/mission.md`.

mod build;
mod geometry;
mod issues;
mod keepouts;
pub mod key;
mod raw;

use std::fmt;

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::chaos::{MapKind, State};
use crate::contour::{Contour, Station};
use crate::geo::GeoPoint;
use crate::timing::Limits;

pub(crate) use issues::Issues;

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
/// The vehicle machine uses this type as is (`vehicle::Origin`): local setpoints go out in
/// MAV_FRAME_LOCAL_NED from the vehicle's home, global ones in
/// MAV_FRAME_GLOBAL_RELATIVE_ALT_INT anchored at the point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Origin {
    /// Placed relative to each vehicle's home by that vehicle's `home` (ENU metres).
    Local,
    /// Geodetic position of the axis base; the daemon uses the vehicles' reported homes.
    Global(GeoPoint),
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
    /// The pace at which the fleet reads its plans (issue 19 §3).
    pub schedule: Schedule,
}

/// `timing.schedule`: the bounce at the plan's own pace, or a chaotic pace read by every
/// vehicle alike ([`crate::timing::warp`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Schedule {
    /// The plan's own pace (the paper's).
    Bounce,
    /// A chaotic pace between `min_pace` (below 0: the fleet turns back) and `max_pace`,
    /// through knots `period` schedule seconds apart.
    Chaotic {
        min_pace: f64,
        max_pace: f64,
        period: f64,
    },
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

impl YawMode {
    /// The HP_YAW_MODE parameter value of this mode (0 face axis, 1 along track, 2 fixed).
    pub fn param_index(self) -> u8 {
        match self {
            Self::FaceAxis => 0,
            Self::AlongTrack => 1,
            Self::Fixed(_) => 2,
        }
    }

    /// The mode an HP_YAW_MODE value selects. The parameter carries no heading: `2` gives
    /// `Fixed(0.0)`, and a re-plan takes the mission's own heading when it has one.
    pub fn from_param_index(i: u8) -> Option<Self> {
        match i {
            0 => Some(Self::FaceAxis),
            1 => Some(Self::AlongTrack),
            2 => Some(Self::Fixed(0.0)),
            _ => None,
        }
    }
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

/// What a vehicle does when its patrol ends or is stopped (the vehicle machine's
/// `vehicle::EndAction` too). `Display` writes the mission file's word, which the flight
/// log's `Ending(…)` state names use.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EndAction {
    /// Switch to the flavour's hold mode (PX4 AUTO.LOITER, ArduPilot BRAKE).
    Hold,
    /// Land where the vehicle is (MAV_CMD_NAV_LAND).
    Land,
    /// Return to launch.
    Rtl,
}

impl fmt::Display for EndAction {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::Hold => "hold",
            Self::Land => "land",
            Self::Rtl => "rtl",
        })
    }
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
    /// Waypoints per vehicle; with `cycles`, those of one cycle (its length + 1).
    pub waypoints: usize,
    /// |state| beyond this (map units) is divergence.
    pub bound: f64,
    /// How many bounce cycles the patrol flies, each planned and checked on its own.
    pub cycles: Cycles,
    /// Patrol time after which the end action runs (s); `None`: none.
    pub max_duration: Option<f64>,
    /// Seed of the per-cycle candidate search (`plan::cycles`), when there is no key.
    pub search_seed: u64,
    /// The plan key (`--plan-key`, `map.key_file`): with it, the search's candidates come
    /// from the key and the mission's own orbit is never flown (`mission::key`).
    pub key: Option<key::PlanKey>,
    /// Which cycles a key decides.
    pub rekey: Rekey,
}

/// `map.rekey`: which cycles of a keyed patrol get map states of their own from the key.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Rekey {
    /// The first: later cycles continue its orbit (searched as without a key when they must).
    #[default]
    Start,
    /// Every bounce cycle: an observer who worked out one cycle's states learns nothing of
    /// the next.
    Cycle,
}

/// The length of a patrol in cycles (`map.cycles`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Cycles {
    /// No `cycles`: one plan of `map.waypoints` waypoints, as before cycles existed.
    Single,
    /// `cycles = N`: N bounce cycles, each searched and checked before it is flown.
    Count(usize),
    /// `cycles = "endless"`: until `max_duration`, a GCS end or a failed search.
    Endless,
}

impl Cycles {
    /// True when the plan is made of searched cycles (not the single legacy plan).
    pub fn searched(self) -> bool {
        !matches!(self, Cycles::Single)
    }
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
    /// Right of way in the separation guard, 0–255: the lower priority gives way (equal:
    /// the higher id). Default 0.
    pub priority: u8,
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
    /// `map.key_file` as written (relative to the mission file's directory).
    pub key_file: Option<String>,
    /// `[[keepout]]` volumes, in file order.
    pub keepouts: Vec<crate::keepout::Keepout>,
    /// Per-station factor of `map.scale` (S_n = reach[n]·S, in [0, 1]) adapted around the
    /// keep-outs by [`crate::plan::keepout::adapt`]; empty means 1 everywhere.
    pub reach: Vec<f64>,
}

impl Mission {
    /// Parses a mission and checks its fields ([`parse`]; the plan-level checks are
    /// [`crate::preflight::validate`]'s).
    pub fn from_toml_str(s: &str) -> Result<Mission, MissionErrors> {
        parse(s)
    }

    /// The mission with plan key `key` (`None`: keyless). A key needs `map.cycles` (the keyed
    /// states are chosen by the per-cycle search), and `map.rekey = "cycle"` needs a key.
    pub fn with_plan_key(mut self, key: Option<key::PlanKey>) -> Result<Mission, MissionErrors> {
        let problem = match (key.is_some(), self.map.rekey) {
            (true, _) if !self.map.cycles.searched() => Some((
                "map.key_file",
                "a plan key needs map.cycles (a count or \"endless\"): the keyed states are chosen cycle by cycle",
            )),
            (false, Rekey::Cycle) => Some((
                "map.rekey",
                "\"cycle\" needs a plan key (--plan-key FILE or map.key_file)",
            )),
            _ => None,
        };
        if let Some((path, message)) = problem {
            return Err(MissionErrors {
                issues: vec![MissionIssue {
                    path: path.into(),
                    message: message.into(),
                }],
            });
        }
        self.map.key = key;
        Ok(self)
    }

    /// Stations of the mission's contour.
    pub fn stations(&self) -> Result<Vec<Station>, crate::contour::ContourError> {
        let mut st = self.contour.stations(self.steps)?;
        for (s, r) in st.iter_mut().zip(&self.reach) {
            s.reach = *r;
        }
        Ok(st)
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
/// `timing.schedule_min_pace` by default (docs/adversary.md measures it).
pub const DEFAULT_SCHEDULE_MIN_PACE: f64 = -0.3;
/// `timing.schedule_max_pace` by default.
pub const DEFAULT_SCHEDULE_MAX_PACE: f64 = 1.5;
/// `timing.schedule_period` by default, schedule s.
pub const DEFAULT_SCHEDULE_PERIOD: f64 = 10.0;
pub const DEFAULT_RATE_HZ: f64 = 20.0;
const MAX_STEPS: i64 = 1_000_000;
/// Waypoints per vehicle, and over the whole fleet: planning costs ~10 µs and ~90 bytes per
/// waypoint, so `check` of the largest mission stays within seconds (1 M waypoints of one
/// ring-sized vehicle is 28 days of patrol).
const MAX_WAYPOINTS: i64 = 1_000_000;
/// `map.cycles = N` at most (10⁴ tower cycles are 24 days); longer patrols say "endless".
const MAX_CYCLES: i64 = 10_000;
/// `map.max_duration` at most, s (30 days).
const MAX_DURATION_S: f64 = 30.0 * 86_400.0;
const MAX_FLEET_WAYPOINTS: u64 = 1_000_000;
/// Map iterations over the whole fleet (each vehicle iterates its own transient).
const MAX_FLEET_TRANSIENT: u64 = 100_000_000;
const MAX_TRANSIENT: i64 = 100_000_000;
const MAX_SPEED: f64 = 50.0;
const MAX_ACCEL: f64 = 50.0;
const MAX_LENGTH: f64 = 100_000.0;

// ---------------------------------------------------------------------------------------------
// Validation.

/// Parses a mission and checks every field (schema, ranges, consistency); returns every
/// problem found. The checks that need the plan (divergence, geofence, separation) are
/// [`crate::preflight::validate`]'s.
///
/// Problems of the file's syntax or types (toml stops at the first) are one issue; range and
/// consistency problems are all collected.
pub fn parse(src: &str) -> Result<Mission, MissionErrors> {
    let raw: raw::RawMission = serde_path_to_error::deserialize(toml::Deserializer::new(src))
        .map_err(|e| MissionErrors {
            issues: vec![parse_issue(src, &e)],
        })?;
    let mut is = Issues::default();
    let mission = build::build(raw, &mut is);
    match mission {
        Some(m) if is.len() == 0 => Ok(m),
        _ => Err(MissionErrors { issues: is.0 }),
    }
}

/// A syntax or type error as an issue: the field path serde was in (`vehicle[0].speed`), and
/// toml's message with the line and column of its span.
fn parse_issue(src: &str, e: &serde_path_to_error::Error<toml::de::Error>) -> MissionIssue {
    let inner = e.inner();
    let msg = inner.message().trim().replace('\n', "; ");
    let mut path = field_path(e.path());
    // serde reports a missing field at the table that lacks it.
    if let Some(field) = backticked(&msg, "missing field `") {
        if !path.is_empty() {
            path.push('.');
        }
        path.push_str(&field);
    }
    let span = inner.span();
    if path.is_empty() {
        // A syntax error: toml stopped before serde was in any field.
        path = span
            .as_ref()
            .map_or_else(String::new, |s| syntax_path(src, s.start));
    }
    if path.is_empty() {
        path = "toml".into();
    }
    let message = match span {
        Some(span) => {
            let (line, col) = line_col(src, span.start);
            format!("{msg} (line {line}, column {col})")
        }
        None => msg,
    };
    MissionIssue { path, message }
}

/// Where a syntax error is, for its path: the `[table]` header on its line, or the key of its
/// `key = value` line under the header before it.
fn syntax_path(src: &str, offset: usize) -> String {
    let header = |l: &str| {
        let name = l.trim().strip_prefix('[')?.trim_start_matches('[');
        Some(
            name.split(']')
                .next()
                .unwrap_or_default()
                .trim()
                .to_string(),
        )
    };
    let before = src.get(..offset).unwrap_or(src);
    let line_start = before.rfind('\n').map_or(0, |i| i + 1);
    let line = src[line_start..].lines().next().unwrap_or_default();
    if let Some(table) = header(line) {
        return table;
    }
    let table = src[..line_start].lines().rev().find_map(header);
    let key = line
        .split('=')
        .next()
        .unwrap_or_default()
        .trim()
        .to_string();
    [table.unwrap_or_default(), key]
        .into_iter()
        .filter(|s| !s.is_empty())
        .collect::<Vec<_>>()
        .join(".")
}

/// `contour.points[2]`; empty at the document's root.
fn field_path(p: &serde_path_to_error::Path) -> String {
    use serde_path_to_error::Segment;
    let mut out = String::new();
    for seg in p.iter() {
        match seg {
            Segment::Seq { index } => out.push_str(&format!("[{index}]")),
            Segment::Map { key } => {
                if !out.is_empty() {
                    out.push('.');
                }
                out.push_str(key);
            }
            Segment::Enum { .. } | Segment::Unknown => {}
        }
    }
    out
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
    fn type_errors_in_arrays_name_the_index_and_syntax_errors_the_line_key() {
        let src = MINIMAL.to_string() + "[[vehicle]]\nid = 'two'\nhome = [5, -40, 0]\n";
        assert_eq!(issues(&src)[0].path, "vehicle[1].id");
        let src = MINIMAL.replace("[0, -40, 0]", "[0, 'x', 0]");
        assert_eq!(issues(&src)[0].path, "vehicle[0].home[1]");
        let src = MINIMAL.replace("radius = 10.0", "radius = = 10.0");
        let is = issues(&src);
        assert_eq!(is[0].path, "contour.radius", "{is:?}");
        assert!(is[0].message.contains("line 5"), "{}", is[0].message);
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

    #[test]
    fn cycles_are_a_count_or_endless_and_exclusive_with_waypoints() {
        let with = |lines: &str| {
            MINIMAL.replace("transient = 100\n", &format!("transient = 100\n{lines}\n"))
        };
        let m = parse(&with("cycles = 5")).expect("count");
        assert_eq!(m.map.cycles, Cycles::Count(5));
        assert_eq!(m.map.waypoints, m.cycle_len() + 1);
        let m = parse(&with(
            "cycles = \"endless\"\nmax_duration = 600\nsearch_seed = 7",
        ))
        .expect("endless");
        assert_eq!(m.map.cycles, Cycles::Endless);
        assert_eq!(m.map.max_duration, Some(600.0));
        assert_eq!(m.map.search_seed, 7);
        assert_eq!(parse(MINIMAL).expect("none").map.cycles, Cycles::Single);
        for (lines, path, says) in [
            (
                "cycles = 3\nwaypoints = 20",
                "map.waypoints",
                "cannot be given with map.cycles",
            ),
            ("cycles = \"forever\"", "map.cycles", "\"endless\""),
            ("cycles = 0", "map.cycles", ""),
            ("cycles = 100000", "map.cycles", ""),
            ("max_duration = 60", "map.max_duration", "needs map.cycles"),
            (
                "cycles = \"endless\"\nmax_duration = -1",
                "map.max_duration",
                "",
            ),
            ("cycles = 2\nsearch_seed = -3", "map.search_seed", ""),
        ] {
            let is = issues(&with(lines));
            assert!(
                is.iter()
                    .any(|i| i.path == path && i.message.contains(says)),
                "{lines}: {is:?}"
            );
        }
    }
}
