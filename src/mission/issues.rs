//! Collecting a mission's problems, and the simple numeric fields with their defaults and the
//! ranges they accept.

use super::{
    MissionIssue, DEFAULT_BOUND, DEFAULT_RATE_HZ, MAX_ACCEL, MAX_DURATION_S, MAX_LENGTH, MAX_SPEED,
};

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
    pub(super) fn range(&mut self, path: &str, v: f64, lo: Bound, hi: Bound, unit: &str) -> f64 {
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
    pub(super) fn field(&mut self, f: &Field, v: Option<f64>) -> f64 {
        let Accepts { lo, hi, unit } = f.accepts;
        self.range(f.path, v.unwrap_or(f.default), lo, hi, unit)
    }

    pub(super) fn positive(&mut self, path: &str, v: f64, max: f64, unit: &str) -> f64 {
        self.range(path, v, Bound::Open(0.0), Bound::Closed(max), unit)
    }

    pub(super) fn finite(&mut self, path: &str, v: f64) -> f64 {
        self.range(path, v, Bound::None, Bound::None, "")
    }

    pub(super) fn int(&mut self, path: &str, v: i64, lo: i64, hi: i64) -> i64 {
        if v < lo || v > hi {
            self.push(path, format!("must be in {lo}..={hi}, got {v}"));
        }
        v
    }

    /// A fixed-length array of finite numbers.
    pub(super) fn vector<const N: usize>(&mut self, path: &str, v: &[f64]) -> Option<[f64; N]> {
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
    pub(super) fn unused<T>(&mut self, path: &str, v: &Option<T>, why: &str) {
        if v.is_some() {
            self.push(path, format!("is not used {why}"));
        }
    }
}

#[derive(Clone, Copy)]
pub(crate) enum Bound {
    None,
    Open(f64),
    Closed(f64),
}

/// What an optional numeric field accepts (for [`Issues::field`]): its bounds and unit.
#[derive(Clone, Copy)]
pub(super) struct Accepts {
    lo: Bound,
    hi: Bound,
    unit: &'static str,
}

impl Accepts {
    /// In `(0, max]`.
    pub(super) const fn positive(max: f64, unit: &'static str) -> Self {
        Accepts {
            lo: Bound::Open(0.0),
            hi: Bound::Closed(max),
            unit,
        }
    }

    /// In `[lo, hi]`.
    pub(super) const fn closed(lo: f64, hi: f64, unit: &'static str) -> Self {
        Accepts {
            lo: Bound::Closed(lo),
            hi: Bound::Closed(hi),
            unit,
        }
    }

    /// A coordinate in metres, within ±[`MAX_LENGTH`].
    pub(super) const COORDINATE: Accepts = Accepts::closed(-MAX_LENGTH, MAX_LENGTH, "m");
}

/// An optional numeric field: its path, its default and what it accepts. The fields below are
/// the mission's simple numbers, checked by [`Issues::field`].
pub(super) struct Field {
    path: &'static str,
    default: f64,
    accepts: Accepts,
}

impl Field {
    pub(super) const fn new(path: &'static str, default: f64, accepts: Accepts) -> Self {
        Field {
            path,
            default,
            accepts,
        }
    }
}

pub(super) const CONTOUR_GROWTH: Field = Field::new(
    "contour.growth",
    0.0,
    Accepts::closed(-MAX_LENGTH, MAX_LENGTH, "m/rad"),
);
pub(super) const CONTOUR_Z0: Field = Field::new("contour.z0", 0.0, Accepts::COORDINATE);
pub(super) const CONTOUR_Z: Field = Field::new("contour.z", 0.0, Accepts::COORDINATE);
pub(super) const MAP_SCALE: Field = Field::new(
    "map.scale",
    1.0,
    Accepts::positive(1000.0, "m per map unit"),
);
pub(super) const MAP_BOUND: Field = Field::new(
    "map.bound",
    DEFAULT_BOUND,
    Accepts::positive(1e12, "map units"),
);
pub(super) const MAP_MAX_DURATION: Field = Field::new(
    "map.max_duration",
    0.0,
    Accepts::positive(MAX_DURATION_S, "s"),
);
pub(super) const TIMING_SEGMENT_DURATION: Field = Field::new(
    "timing.segment_duration",
    60.0,
    Accepts::positive(3600.0, "s"),
);
pub(super) const TIMING_SCHEDULE_MIN_PACE: Field = Field::new(
    "timing.schedule_min_pace",
    super::DEFAULT_SCHEDULE_MIN_PACE,
    Accepts::closed(-1.0, 0.95, ""),
);
pub(super) const TIMING_SCHEDULE_MAX_PACE: Field = Field::new(
    "timing.schedule_max_pace",
    super::DEFAULT_SCHEDULE_MAX_PACE,
    Accepts::closed(0.2, 2.0, ""),
);
pub(super) const TIMING_SCHEDULE_PERIOD: Field = Field::new(
    "timing.schedule_period",
    super::DEFAULT_SCHEDULE_PERIOD,
    Accepts::closed(2.0, 600.0, "s"),
);
pub(super) const TIMING_CRUISE_SPEED: Field = Field::new(
    "timing.cruise_speed",
    5.0,
    Accepts::positive(MAX_SPEED, "m/s"),
);
/// Its default, 8 m/s, is raised to `cruise_speed` when that is faster (see [`build_timing`]).
pub(super) const TIMING_MAX_SPEED: Field =
    Field::new("timing.max_speed", 8.0, Accepts::positive(MAX_SPEED, "m/s"));
pub(super) const TIMING_MAX_ACCEL: Field = Field::new(
    "timing.max_accel",
    3.0,
    Accepts::positive(MAX_ACCEL, "m/s²"),
);
pub(super) const STREAM_RATE_HZ: Field = Field::new(
    "stream.rate_hz",
    DEFAULT_RATE_HZ,
    Accepts::closed(2.0, 100.0, "Hz"),
);
pub(super) const STREAM_FIXED_YAW_DEG: Field = Field::new(
    "stream.fixed_yaw_deg",
    0.0,
    Accepts::closed(-360.0, 360.0, "deg"),
);
pub(super) const SAFETY_MIN_SEPARATION: Field = Field::new(
    "safety.min_separation",
    3.0,
    Accepts::closed(0.0, 1000.0, "m"),
);
/// A minute of slip is far beyond any start protocol's error; the bound keeps the margin's
/// search window (4·Δt wide) meaningful.
pub(super) const SAFETY_TIMING_SLIP: Field =
    Field::new("safety.timing_slip", 2.0, Accepts::closed(0.0, 60.0, "s"));
pub(super) const SAFETY_MAX_RADIUS: Field = Field::new(
    "safety.max_radius",
    100.0,
    Accepts::positive(MAX_LENGTH, "m"),
);
pub(super) const SAFETY_MIN_ALT: Field = Field::new("safety.min_alt", 2.0, Accepts::COORDINATE);
pub(super) const SAFETY_MAX_ALT: Field = Field::new("safety.max_alt", 120.0, Accepts::COORDINATE);
pub(super) const SAFETY_MAX_TRACKING_ERROR: Field = Field::new(
    "safety.max_tracking_error",
    5.0,
    Accepts::positive(1000.0, "m"),
);
pub(super) const SAFETY_LINK_TIMEOUT: Field =
    Field::new("safety.link_timeout", 3.0, Accepts::closed(0.1, 600.0, "s"));
pub(super) const SAFETY_TAKEOFF_ALT: Field =
    Field::new("safety.takeoff_alt", 5.0, Accepts::positive(1000.0, "m"));
