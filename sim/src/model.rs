//! Vehicle parameter table: the airframes the simulator can fly.
//!
//! CONTRACT (owned by the physics/control engineer; fields may be added, not renamed):

use nalgebra::{Matrix3, Vector2};

/// Standard gravity, m/s^2 (the value autopilots use).
pub const GRAVITY: f64 = 9.80665;

/// Rotor arrangement. Motor numbering follows ArduPilot/PX4 so SERVO_OUTPUT_RAW reads the same
/// as on SITL.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Frame {
    /// Quad X: 1 front-right (CCW), 2 rear-left (CCW), 3 front-left (CW), 4 rear-right (CW).
    #[default]
    X,
    /// Quad +: 1 right (CCW), 2 left (CCW), 3 front (CW), 4 back (CW).
    Plus,
}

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
    /// Rotor arrangement.
    pub frame: Frame,
    /// Aerodynamic rotational damping, N m per rad/s. Rotor drag damps body rates; without it
    /// a yaw imbalance (e.g. a weak motor) would spin the airframe up without bound.
    pub rate_damping: f64,
}

/// Every table name, in a stable order (for `--model` help and validation).
const NAMES: &[&str] = &["default", "paper", "sih"];

impl QuadModel {
    /// Look a model up by its table name.
    pub fn by_name(name: &str) -> Option<QuadModel> {
        match name {
            "default" => Some(Self::default_quad()),
            "paper" => Some(Self::paper_quad()),
            "sih" => Some(Self::sih_quad()),
            _ => None,
        }
    }

    /// The table names `by_name` accepts.
    pub fn names() -> &'static [&'static str] {
        NAMES
    }

    /// A 1.5 kg, 500 mm-class X quad with thrust-to-weight 2 (a typical survey airframe).
    pub fn default_quad() -> QuadModel {
        let mass = 1.5;
        QuadModel {
            name: "default",
            mass,
            inertia: Matrix3::from_diagonal(&nalgebra::Vector3::new(0.029, 0.029, 0.055)),
            arm_length: 0.25,
            max_thrust_per_motor: 2.0 * mass * GRAVITY / 4.0,
            torque_per_thrust: 0.016,
            motor_time_constant: 0.03,
            drag_linear: 0.05,
            drag_quadratic: 0.02,
            frame: Frame::X,
            rate_damping: 0.005,
        }
    }

    /// The paper's 200 g quad (PythonRobotics: m = 0.2 kg, size 0.25 m so rotors at 0.125 m in
    /// a plus layout). PythonRobotics uses unit inertia (1 kg m^2), which for this airframe leaves
    /// about 0.12 rad/s^2 of roll authority: controllable on paper, but far too sluggish to
    /// track anything. We use a physically plausible inertia for a 200 g, 250 mm quad instead.
    pub fn paper_quad() -> QuadModel {
        let mass = 0.2;
        QuadModel {
            name: "paper",
            mass,
            inertia: Matrix3::from_diagonal(&nalgebra::Vector3::new(8.0e-4, 8.0e-4, 1.4e-3)),
            arm_length: 0.125,
            max_thrust_per_motor: 2.0 * mass * GRAVITY / 4.0,
            torque_per_thrust: 0.012,
            motor_time_constant: 0.02,
            drag_linear: 0.01,
            drag_quadratic: 0.004,
            frame: Frame::Plus,
            rate_damping: 1.0e-4,
        }
    }

    /// PX4 SITL's SIH quadrotor with its default parameters (simulator_sih, sih_params):
    /// SIH_MASS 1 kg, SIH_IXX/IYY/IZZ 0.025/0.025/0.03, SIH_T_MAX 5 N and SIH_Q_MAX 0.1 N m per
    /// rotor, SIH_L_ROLL/L_PITCH 0.2 m, SIH_T_TAU 0.05 s, SIH_KDW 0.025 N m per rad/s and a
    /// linear drag SIH_KDV of 1 N per m/s: 5 m/s^2 of drag at 5 m/s, which is what PX4 SITL
    /// patrols fight (issue 9 item 5).
    pub fn sih_quad() -> QuadModel {
        QuadModel {
            name: "sih",
            mass: 1.0,
            inertia: Matrix3::from_diagonal(&nalgebra::Vector3::new(0.025, 0.025, 0.03)),
            // Quad X with 0.2 m from the roll and the pitch axis to each rotor.
            arm_length: 0.2 * std::f64::consts::SQRT_2,
            max_thrust_per_motor: 5.0,
            torque_per_thrust: 0.1 / 5.0,
            motor_time_constant: 0.05,
            drag_linear: 1.0,
            drag_quadratic: 0.0,
            frame: Frame::X,
            rate_damping: 0.025,
        }
    }

    /// Rotor positions in the body FRD plane (x forward, y right), metres, in motor order.
    pub fn rotor_positions(&self) -> [Vector2<f64>; 4] {
        let l = self.arm_length;
        match self.frame {
            Frame::X => {
                let d = l * std::f64::consts::FRAC_1_SQRT_2;
                [
                    Vector2::new(d, d),
                    Vector2::new(-d, -d),
                    Vector2::new(d, -d),
                    Vector2::new(-d, d),
                ]
            }
            Frame::Plus => [
                Vector2::new(0.0, l),
                Vector2::new(0.0, -l),
                Vector2::new(l, 0.0),
                Vector2::new(-l, 0.0),
            ],
        }
    }

    /// Spin direction of each rotor: +1 counter-clockwise seen from above (its reaction torque
    /// yaws the body clockwise, i.e. positive yaw in FRD), -1 clockwise.
    pub fn spin_directions(&self) -> [f64; 4] {
        [1.0, 1.0, -1.0, -1.0]
    }

    /// Total thrust with every motor at full command, N.
    pub fn max_total_thrust(&self) -> f64 {
        4.0 * self.max_thrust_per_motor
    }

    /// Normalised motor level (0..1) that hovers the vehicle.
    pub fn hover_level(&self) -> f64 {
        self.mass * GRAVITY / self.max_total_thrust()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_listed_name_resolves_and_unknown_does_not() {
        for name in QuadModel::names() {
            let m = QuadModel::by_name(name).unwrap();
            assert_eq!(&m.name, name);
            assert!(m.mass > 0.0 && m.inertia.try_inverse().is_some());
            assert!(m.hover_level() > 0.3 && m.hover_level() < 0.7);
        }
        assert!(QuadModel::by_name("nope").is_none());
    }

    #[test]
    fn rotor_layouts_are_balanced() {
        for name in QuadModel::names() {
            let m = QuadModel::by_name(name).unwrap();
            let pos = m.rotor_positions();
            let dirs = m.spin_directions();
            let sum: Vector2<f64> = pos.iter().sum();
            assert!(sum.norm() < 1e-12);
            assert!(dirs.iter().sum::<f64>().abs() < 1e-12);
            for p in pos {
                assert!((p.norm() - m.arm_length).abs() < 1e-12);
            }
        }
    }
}
