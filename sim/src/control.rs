//! Cascade flight controller: position -> velocity -> acceleration/thrust -> attitude -> rates
//! -> mixer.
//!
//! CONTRACT (owned by the physics/control engineer; extend, don't rename).

use nalgebra::Vector3;

use crate::model::QuadModel;
use crate::physics::BodyState;

/// What the autopilot asks the controller to do. `None` fields are not controlled
/// (that is how type_mask "ignore" bits arrive here). All NED, metres from home.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Setpoint {
    pub pos: Option<Vector3<f64>>,
    pub vel: Option<Vector3<f64>>,
    /// Acceleration feed-forward (or the acceleration target when pos/vel are None).
    pub acc: Option<Vector3<f64>>,
    /// Yaw angle, rad (NED: 0 north, clockwise positive).
    pub yaw: Option<f64>,
    pub yaw_rate: Option<f64>,
}

/// Limits the controller honours; the autopilot sets them from its parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlLimits {
    pub max_speed_xy: f64,
    pub max_speed_up: f64,
    pub max_speed_down: f64,
    pub max_accel_xy: f64,
    /// Maximum tilt from vertical, rad.
    pub max_tilt: f64,
    pub max_yaw_rate: f64,
}

/// The cascade controller state (integrators, filters).
#[derive(Debug, Clone)]
pub struct Controller {
    pub limits: ControlLimits,
}

impl Controller {
    pub fn new(model: &QuadModel) -> Controller {
        let _ = model;
        todo!("physics engineer")
    }

    /// One control step: normalised motor commands (0..1) for the current state.
    pub fn update(&mut self, sp: &Setpoint, state: &BodyState, dt: f64) -> [f64; 4] {
        let _ = (sp, state, dt);
        todo!("physics engineer")
    }

    /// Forget integrators (on arming, mode changes).
    pub fn reset(&mut self) {
        todo!("physics engineer")
    }
}
