//! Vehicle parameter table: the airframes the simulator can fly.
//!
//! CONTRACT (owned by the physics/control engineer; fields may be added, not renamed):

use nalgebra::Matrix3;

/// Physical parameters of a quadrotor airframe (SI units, body frame FRD).
#[derive(Debug, Clone, PartialEq)]
pub struct QuadModel {
    /// Table name (`default`, `paper`).
    pub name: &'static str,
    /// Mass, kg.
    pub mass: f64,
    /// Inertia matrix about the centre of mass, kg m^2 (body frame).
    pub inertia: Matrix3<f64>,
    /// Distance from the centre to each rotor, m.
    pub arm_length: f64,
    /// Maximum thrust of one rotor, N.
    pub max_thrust_per_motor: f64,
    /// Reaction torque per newton of thrust (yaw moment coefficient), m.
    pub torque_per_thrust: f64,
    /// First-order motor time constant, s.
    pub motor_time_constant: f64,
    /// Linear drag coefficient, N/(m/s).
    pub drag_linear: f64,
    /// Quadratic drag coefficient, N/(m/s)^2.
    pub drag_quadratic: f64,
}

impl QuadModel {
    /// Look a model up by its table name.
    pub fn by_name(name: &str) -> Option<QuadModel> {
        let _ = name;
        todo!("physics engineer")
    }
}
