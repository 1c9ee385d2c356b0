//! The raw serde schema of a mission file: what the TOML may contain, before any range check.
//! Every table is `deny_unknown_fields`, so a typo is an error, never silently ignored.

use serde::Deserialize;

use super::{EndAction, SeparationPolicy, TimingMode};

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawMission {
    pub(super) name: String,
    pub(super) description: Option<String>,
    #[serde(default)]
    pub(super) origin: RawOrigin,
    pub(super) contour: RawContour,
    #[serde(default)]
    pub(super) map: RawMap,
    #[serde(default)]
    pub(super) timing: RawTiming,
    #[serde(default)]
    pub(super) stream: RawStream,
    #[serde(default)]
    pub(super) safety: RawSafety,
    #[serde(default)]
    pub(super) vehicle: Vec<RawVehicle>,
    #[serde(default)]
    pub(super) keepout: Vec<RawKeepout>,
}

#[derive(Deserialize, Clone, Copy, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub(super) enum KeepoutKind {
    Cylinder,
    Box,
    Sphere,
}

/// One `[[keepout]]`: one flat table for every kind, like the contour's.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawKeepout {
    pub(super) name: Option<String>,
    pub(super) kind: KeepoutKind,
    pub(super) centre: Option<Vec<f64>>,
    pub(super) radius: Option<f64>,
    pub(super) z: Option<Vec<f64>>,
    pub(super) min: Option<Vec<f64>>,
    pub(super) max: Option<Vec<f64>>,
    pub(super) yaw_deg: Option<f64>,
    pub(super) margin: Option<f64>,
}

#[derive(Deserialize, Clone, Copy, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub(super) enum Frame {
    #[default]
    Local,
    Global,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub(super) struct RawOrigin {
    #[serde(default)]
    pub(super) frame: Frame,
    pub(super) lat: Option<f64>,
    pub(super) lon: Option<f64>,
    pub(super) alt: Option<f64>,
}

#[derive(Deserialize, Clone, Copy, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub(super) enum ContourKind {
    Helix,
    Circle,
    Ellipse,
    Polyline,
}

/// One flat table for every contour kind, so `deny_unknown_fields` still catches typos; the
/// fields that do not belong to the chosen kind are reported by validation.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawContour {
    pub(super) kind: ContourKind,
    pub(super) steps: Option<i64>,
    pub(super) r0: Option<f64>,
    pub(super) growth: Option<f64>,
    pub(super) pitch: Option<f64>,
    pub(super) turns: Option<f64>,
    pub(super) z0: Option<f64>,
    pub(super) radius: Option<f64>,
    pub(super) z: Option<f64>,
    pub(super) a: Option<f64>,
    pub(super) b: Option<f64>,
    pub(super) points: Option<Vec<Vec<f64>>>,
    pub(super) closed: Option<bool>,
}

#[derive(Deserialize, Clone, Copy, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub(super) enum RawMapKind {
    #[default]
    Ndmh,
    Henon,
    Lozi,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub(super) struct RawMap {
    #[serde(default)]
    pub(super) kind: RawMapKind,
    pub(super) c: Option<f64>,
    pub(super) u: Option<f64>,
    pub(super) k: Option<f64>,
    pub(super) r: Option<f64>,
    pub(super) d: Option<f64>,
    pub(super) a: Option<f64>,
    pub(super) b: Option<f64>,
    pub(super) initial: Option<Vec<f64>>,
    pub(super) scale: Option<f64>,
    pub(super) transient: Option<i64>,
    pub(super) waypoints: Option<i64>,
    pub(super) cycles: Option<RawCycles>,
    pub(super) max_duration: Option<f64>,
    pub(super) search_seed: Option<i64>,
    pub(super) key_file: Option<String>,
    pub(super) rekey: Option<super::Rekey>,
    pub(super) bound: Option<f64>,
}

/// `map.cycles`: a count, or the word "endless".
#[derive(Deserialize, Clone, Debug, PartialEq)]
#[serde(untagged)]
pub(super) enum RawCycles {
    Count(i64),
    Word(String),
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub(super) struct RawTiming {
    pub(super) mode: Option<TimingMode>,
    pub(super) segment_duration: Option<f64>,
    pub(super) cruise_speed: Option<f64>,
    pub(super) max_speed: Option<f64>,
    pub(super) max_accel: Option<f64>,
    pub(super) schedule: Option<RawSchedule>,
    pub(super) schedule_min_pace: Option<f64>,
    pub(super) schedule_max_pace: Option<f64>,
    pub(super) schedule_period: Option<f64>,
}

/// `timing.schedule`.
#[derive(Deserialize, Clone, Copy, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub(super) enum RawSchedule {
    #[default]
    Bounce,
    Chaotic,
}

#[derive(Deserialize, Clone, Copy, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub(super) enum RawYaw {
    #[default]
    FaceAxis,
    AlongTrack,
    Fixed,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub(super) struct RawStream {
    pub(super) rate_hz: Option<f64>,
    pub(super) yaw: Option<RawYaw>,
    pub(super) fixed_yaw_deg: Option<f64>,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub(super) struct RawSafety {
    pub(super) min_separation: Option<f64>,
    pub(super) separation_policy: Option<SeparationPolicy>,
    pub(super) timing_slip: Option<f64>,
    pub(super) max_radius: Option<f64>,
    pub(super) min_alt: Option<f64>,
    pub(super) max_alt: Option<f64>,
    pub(super) max_tracking_error: Option<f64>,
    pub(super) link_timeout: Option<f64>,
    pub(super) end_action: Option<EndAction>,
    pub(super) takeoff: Option<bool>,
    pub(super) takeoff_alt: Option<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawVehicle {
    pub(super) id: i64,
    pub(super) initial: Option<Vec<f64>>,
    pub(super) phase: Option<i64>,
    pub(super) home: Option<Vec<f64>>,
    pub(super) link: Option<String>,
    pub(super) priority: Option<i64>,
}

// ---------------------------------------------------------------------------------------------
// Issue collection helpers.
