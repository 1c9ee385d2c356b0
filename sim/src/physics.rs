//! 6-DoF rigid-body quadrotor physics.
//!
//! CONTRACT (owned by the physics/control engineer; extend, don't rename). Frames: world NED
//! relative to home (metres), body FRD; attitude rotates body vectors into NED.

use nalgebra::{UnitQuaternion, Vector3};

use crate::model::QuadModel;

/// The full physical state of one vehicle.
#[derive(Debug, Clone, PartialEq)]
pub struct BodyState {
    /// Position, NED metres from home.
    pub pos: Vector3<f64>,
    /// Velocity, NED m/s.
    pub vel: Vector3<f64>,
    /// Attitude: body FRD -> NED.
    pub att: UnitQuaternion<f64>,
    /// Body angular rates (p, q, r), rad/s.
    pub rates: Vector3<f64>,
    /// Actual rotor thrust levels after motor lag, 0..1 of max thrust.
    pub motors: [f64; 4],
    /// True while resting on the ground.
    pub landed: bool,
}

/// Wind and sensor-noise settings, all seeded.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Environment {
    /// Steady wind, NED m/s.
    pub wind: Vector3<f64>,
    /// Gust standard deviation, m/s (0 = calm).
    pub gust_std: f64,
    /// GPS horizontal noise standard deviation, m (0 = perfect).
    pub gps_noise_std: f64,
}

/// One simulated airframe.
#[derive(Debug, Clone)]
pub struct Quad {
    pub model: QuadModel,
    pub state: BodyState,
    pub env: Environment,
}

impl Quad {
    /// A vehicle resting on the ground at home, deterministic for a given seed.
    pub fn new(model: QuadModel, env: Environment, seed: u64) -> Quad {
        let _ = (model, env, seed);
        todo!("physics engineer")
    }

    /// Advance by `dt` seconds with normalised motor commands (0..1 of max thrust).
    pub fn step(&mut self, motor_cmd: [f64; 4], dt: f64) {
        let _ = (motor_cmd, dt);
        todo!("physics engineer")
    }

    /// Roll, pitch, yaw (rad) in the Rz*Ry*Rx convention.
    pub fn euler(&self) -> (f64, f64, f64) {
        todo!("physics engineer")
    }

    /// Position as the GPS reports it (with seeded noise), NED metres from home.
    pub fn gps_position(&mut self) -> Vector3<f64> {
        todo!("physics engineer")
    }
}
