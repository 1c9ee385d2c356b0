//! The mission as the daemon's types: the vehicle machine's configuration and the initial
//! HP_* settings. Inherent impls here, beside the run that needs them, because the types live
//! in `vehicle` and `daemon`, which know nothing of missions.

use crate::daemon::Settings;
use crate::mission::Mission;
use crate::vehicle::{GuardConfig, SafetyLimits, SystemId, VehicleConfig};

/// How long the tracking error may exceed its bound before the vehicle holds (vehicle s).
/// Not a mission field: long enough to ride out a gust, short enough to stop a runaway.
pub const TRACKING_GRACE_S: f64 = 2.0;

impl From<&Mission> for Settings {
    /// The initial HP_* settings of a mission.
    fn from(m: &Mission) -> Self {
        Settings {
            scale: m.map.scale,
            speed: m.timing.limits.cruise_speed,
            rate_hz: m.stream.rate_hz,
            yaw_mode: m.stream.yaw,
            start_tow: None,
            feedforward: true,
        }
    }
}

impl VehicleConfig {
    /// The vehicle machine's configuration for vehicle `i` of the mission (`None` past the
    /// last vehicle).
    pub fn from_mission(m: &Mission, i: usize) -> Option<Self> {
        let v = m.vehicles.get(i)?;
        let s = &m.safety;
        Some(VehicleConfig {
            sysid: SystemId(v.id.0),
            home_enu: v.home.unwrap_or_else(nalgebra::Vector3::zeros),
            origin: m.origin,
            safety: SafetyLimits {
                max_radius: s.max_radius,
                min_alt: s.min_alt,
                max_alt: s.max_alt,
                max_tracking_error: s.max_tracking_error,
                tracking_grace: TRACKING_GRACE_S,
                link_timeout: s.link_timeout,
                end_action: s.end_action,
                takeoff_alt: s.takeoff.then_some(s.takeoff_alt),
            },
            rate_hz: m.stream.rate_hz,
            cruise_speed: m.timing.limits.cruise_speed,
            max_speed: m.timing.limits.max_speed,
            max_acc: m.timing.limits.max_accel,
            guard: GuardConfig {
                min_separation: s.min_separation,
                priority: v.priority,
                ..GuardConfig::default()
            },
        })
    }
}
