//! 6-DoF rigid-body quadrotor physics.
//!
//! CONTRACT (owned by the physics/control engineer; extend, don't rename). Frames: world NED
//! relative to home (metres), body FRD; attitude rotates body vectors into NED.
//!
//! Integration is semi-implicit Euler (velocities first, then positions with the new
//! velocities), which is stable for the stiff motor/drag terms at the 400 Hz default rate and
//! costs one force evaluation per step. Nothing here allocates.

use nalgebra::{UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use crate::model::{QuadModel, GRAVITY};

/// Correlation time of the gust process, s (Dryden-like low-altitude turbulence scale over a
/// few m/s of airspeed).
const GUST_CORRELATION_TIME: f64 = 2.0;
/// Vertical gusts are weaker than horizontal ones near the ground.
const GUST_VERTICAL_RATIO: f64 = 0.5;
/// Correlation time of the GPS position error, s. Receivers (and the EKF output autopilots
/// report) wander smoothly rather than jumping independently on every fix.
const GPS_CORRELATION_TIME: f64 = 1.0;
/// Correlation time of the velocity estimate's error, s. PX4 v1.15.4 SIH, measured: the
/// rate of EKF2's position less its velocity, over one second, predicts the next second's to
/// half, over three seconds to 0.64 (a first-order process of ~7 s).
const VEL_BIAS_CORRELATION_TIME: f64 = 7.0;
/// The vertical velocity error against the horizontal (SIH: 0.17 against 0.27 m/s rms).
const VEL_BIAS_VERTICAL_RATIO: f64 = 0.63;

/// Advances a first-order Gauss-Markov process per axis exactly over `dt`: standard
/// deviation `std` horizontally, `vertical` of it in z, correlation time `tau` (zero when
/// `std` is not positive).
fn gauss_markov(
    x: &mut Vector3<f64>,
    rng: &mut ChaCha8Rng,
    std: f64,
    vertical: f64,
    tau: f64,
    dt: f64,
) {
    if std.is_nan() || std <= 0.0 {
        *x = Vector3::zeros();
        return;
    }
    let phi = (-dt / tau).exp();
    let sigma = std * (1.0 - phi * phi).sqrt();
    for (k, ratio) in [1.0, 1.0, vertical].into_iter().enumerate() {
        let n: f64 = rng.sample(StandardNormal);
        x[k] = phi * x[k] + ratio * sigma * n;
    }
}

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

impl BodyState {
    /// At rest on the ground at home, level, facing north.
    pub fn on_ground() -> BodyState {
        BodyState {
            pos: Vector3::zeros(),
            vel: Vector3::zeros(),
            att: UnitQuaternion::identity(),
            rates: Vector3::zeros(),
            motors: [0.0; 4],
            landed: true,
        }
    }

    /// Roll, pitch, yaw (rad) in the Rz*Ry*Rx convention.
    pub fn euler(&self) -> (f64, f64, f64) {
        self.att.euler_angles()
    }

    /// Angle between the body's down axis and the world's down axis, rad.
    pub fn tilt(&self) -> f64 {
        let z = self.att * Vector3::z();
        z.z.clamp(-1.0, 1.0).acos()
    }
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
    /// Standard deviation of the velocity estimate's slow error, horizontal, m/s (0 =
    /// exact; vertical [`VEL_BIAS_VERTICAL_RATIO`] of it). The position estimate stays on
    /// the truth (GNSS holds it), so the reported velocity and the rate of the reported
    /// position disagree by it, as PX4's EKF2 on SIH does.
    pub vel_bias_std: f64,
}

/// One simulated airframe.
#[derive(Debug, Clone)]
pub struct Quad {
    pub model: QuadModel,
    pub state: BodyState,
    pub env: Environment,
    /// Fraction of `max_thrust_per_motor` each rotor can really deliver (1 = healthy).
    /// Fault injection: lower one entry to simulate a weak or failing motor.
    pub motor_health: [f64; 4],
    /// Current gust velocity, NED m/s (added to the steady wind).
    gust: Vector3<f64>,
    /// Acceleration over the last step, NED m/s^2 (for accelerometer telemetry).
    accel: Vector3<f64>,
    /// Simulated time since creation, s.
    time: f64,
    wind_rng: ChaCha8Rng,
    gps_rng: ChaCha8Rng,
    /// Current horizontal GPS error (NED x, y) and the simulated time it was drawn at.
    gps_err: [f64; 2],
    gps_err_time: Option<f64>,
    bias_rng: ChaCha8Rng,
    /// Current error of the velocity estimate, NED m/s.
    vel_bias: Vector3<f64>,
}

impl Quad {
    /// A vehicle resting on the ground at home, deterministic for a given seed.
    pub fn new(model: QuadModel, env: Environment, seed: u64) -> Quad {
        // Separate streams so how often the GPS is read never changes the wind.
        let mut wind_rng = ChaCha8Rng::seed_from_u64(seed);
        wind_rng.set_stream(1);
        let mut gps_rng = ChaCha8Rng::seed_from_u64(seed);
        gps_rng.set_stream(2);
        let mut bias_rng = ChaCha8Rng::seed_from_u64(seed);
        bias_rng.set_stream(3);
        Quad {
            model,
            state: BodyState::on_ground(),
            env,
            motor_health: [1.0; 4],
            gust: Vector3::zeros(),
            accel: Vector3::zeros(),
            time: 0.0,
            wind_rng,
            gps_rng,
            gps_err: [0.0; 2],
            gps_err_time: None,
            bias_rng,
            vel_bias: Vector3::zeros(),
        }
    }

    /// Advance by `dt` seconds with normalised motor commands (0..1 of max thrust).
    ///
    /// Commands outside 0..1 are clamped and NaN counts as 0; a non-positive or non-finite
    /// `dt` does nothing.
    pub fn step(&mut self, motor_cmd: [f64; 4], dt: f64) {
        if !(dt > 0.0 && dt.is_finite()) {
            return;
        }
        self.time += dt;
        let m = &self.model;
        let s = &mut self.state;

        // Motors: exact discretisation of the first-order lag.
        let tau = m.motor_time_constant;
        let alpha = if tau > 0.0 {
            1.0 - (-dt / tau).exp()
        } else {
            1.0
        };
        let pos_xy = m.rotor_positions();
        let dirs = m.spin_directions();
        let mut thrust = 0.0;
        let mut torque = Vector3::zeros();
        for i in 0..4 {
            let cmd = if motor_cmd[i].is_nan() {
                0.0
            } else {
                motor_cmd[i].clamp(0.0, 1.0)
            };
            s.motors[i] += (cmd - s.motors[i]) * alpha;
            let t = s.motors[i] * m.max_thrust_per_motor * self.motor_health[i].clamp(0.0, 1.0);
            thrust += t;
            // r x F with F = (0, 0, -t) in FRD, plus the rotor's reaction torque.
            torque.x -= pos_xy[i].y * t;
            torque.y += pos_xy[i].x * t;
            torque.z += dirs[i] * m.torque_per_thrust * t;
        }

        // Wind: steady plus a first-order Gauss-Markov gust per axis; the velocity
        // estimate's error likewise.
        let env = &self.env;
        let (gust, bias) = (env.gust_std, env.vel_bias_std);
        gauss_markov(
            &mut self.gust,
            &mut self.wind_rng,
            gust,
            GUST_VERTICAL_RATIO,
            GUST_CORRELATION_TIME,
            dt,
        );
        gauss_markov(
            &mut self.vel_bias,
            &mut self.bias_rng,
            bias,
            VEL_BIAS_VERTICAL_RATIO,
            VEL_BIAS_CORRELATION_TIME,
            dt,
        );
        let air = s.vel - self.env.wind - self.gust;
        let drag = -(m.drag_linear + m.drag_quadratic * air.norm()) * air;

        let f_thrust = s.att * Vector3::new(0.0, 0.0, -thrust);
        let acc = Vector3::new(0.0, 0.0, GRAVITY) + (f_thrust + drag) / m.mass;

        // Ground: resting while the net vertical force pushes down (no penetration, no
        // sliding, the legs keep it level).
        if s.pos.z >= 0.0 && acc.z >= 0.0 {
            s.pos.z = 0.0;
            s.vel = Vector3::zeros();
            s.rates = Vector3::zeros();
            let (_, _, yaw) = s.att.euler_angles();
            s.att = UnitQuaternion::from_euler_angles(0.0, 0.0, yaw);
            s.landed = true;
            self.accel = Vector3::zeros();
            return;
        }
        s.landed = false;

        s.vel += acc * dt;
        s.pos += s.vel * dt;
        if s.pos.z > 0.0 {
            // Touchdown inside this step: stop on the surface; `landed` follows next step.
            s.pos.z = 0.0;
            s.vel.z = s.vel.z.min(0.0);
        }
        self.accel = acc;

        // Newton-Euler: I w' = tau - w x I w, with rotor-drag damping.
        let iw = m.inertia * s.rates;
        let net = torque - s.rates.cross(&iw) - m.rate_damping * s.rates;
        let wdot = m
            .inertia
            .try_inverse()
            .map_or_else(Vector3::zeros, |inv| inv * net);
        s.rates += wdot * dt;
        s.att = UnitQuaternion::new_normalize(
            (s.att * UnitQuaternion::from_scaled_axis(s.rates * dt)).into_inner(),
        );
    }

    /// Roll, pitch, yaw (rad) in the Rz*Ry*Rx convention.
    pub fn euler(&self) -> (f64, f64, f64) {
        self.state.euler()
    }

    /// Position as the GPS reports it (with seeded noise), NED metres from home.
    ///
    /// The horizontal error is a first-order Gauss-Markov process with standard deviation
    /// `gps_noise_std`, advanced exactly over the simulated time since the previous read, so
    /// the result depends on the seed and the read times only (never on wall-clock time or on
    /// the physics rate). Altitude comes from the barometer in real autopilots and is exact.
    pub fn gps_position(&mut self) -> Vector3<f64> {
        let mut p = self.state.pos;
        let std = self.env.gps_noise_std;
        if std > 0.0 && std.is_finite() {
            let phi = match self.gps_err_time {
                Some(t0) => (-(self.time - t0).max(0.0) / GPS_CORRELATION_TIME).exp(),
                None => 0.0,
            };
            let k = std * (1.0 - phi * phi).sqrt();
            for e in &mut self.gps_err {
                let n: f64 = self.gps_rng.sample(StandardNormal);
                *e = phi * *e + k * n;
            }
            self.gps_err_time = Some(self.time);
            p.x += self.gps_err[0];
            p.y += self.gps_err[1];
        }
        p
    }

    /// The state as the autopilot's estimator has it: the truth with the velocity estimate's
    /// error added (none while landed: the estimator knows it is at rest).
    pub fn estimate(&self) -> BodyState {
        let mut s = self.state.clone();
        if !s.landed {
            s.vel += self.vel_bias;
        }
        s
    }

    /// Acceleration over the last step, NED m/s^2 (zero while landed).
    pub fn acceleration(&self) -> Vector3<f64> {
        self.accel
    }

    /// What an accelerometer reads: specific force in the body frame, m/s^2 (about
    /// (0, 0, -g) in level hover and on the ground).
    pub fn specific_force_body(&self) -> Vector3<f64> {
        self.state.att.inverse() * (self.accel - Vector3::new(0.0, 0.0, GRAVITY))
    }

    /// Wind currently acting on the vehicle (steady plus gust), NED m/s.
    pub fn wind_now(&self) -> Vector3<f64> {
        self.env.wind + self.gust
    }

    /// Simulated seconds since `new`.
    pub fn time(&self) -> f64 {
        self.time
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn quad() -> Quad {
        Quad::new(
            QuadModel::by_name("default").unwrap(),
            Environment::default(),
            1,
        )
    }

    #[test]
    fn roll_torque_sign_follows_frd() {
        // Front-left and rear-left motors (3 and 2) harder: the left side rises, right wing
        // goes down, which is positive roll in FRD.
        let mut q = quad();
        q.state.pos.z = -10.0;
        q.state.landed = false;
        let h = q.model.hover_level();
        for _ in 0..40 {
            q.step([h - 0.05, h + 0.05, h + 0.05, h - 0.05], 1.0 / 400.0);
        }
        let (roll, pitch, _) = q.euler();
        assert!(roll > 0.01, "roll {roll}");
        assert!(pitch.abs() < 1e-6);
    }

    #[test]
    fn ccw_motors_yaw_clockwise() {
        let mut q = quad();
        q.state.pos.z = -10.0;
        q.state.landed = false;
        let h = q.model.hover_level();
        for _ in 0..100 {
            q.step([h + 0.05, h + 0.05, h - 0.05, h - 0.05], 1.0 / 400.0);
        }
        let (roll, pitch, yaw) = q.euler();
        assert!(yaw > 0.001, "yaw {yaw}");
        assert!(roll.abs() < 1e-9 && pitch.abs() < 1e-9);
    }

    #[test]
    fn gusts_have_the_configured_spread() {
        let env = Environment {
            wind: Vector3::new(2.0, 0.0, 0.0),
            gust_std: 1.5,
            gps_noise_std: 0.0,
            vel_bias_std: 0.0,
        };
        let mut q = Quad::new(QuadModel::by_name("default").unwrap(), env, 4);
        let n = 40_000;
        let mut sq = Vector3::zeros();
        let mut mean = Vector3::zeros();
        for _ in 0..n {
            q.step([0.0; 4], 0.05);
            let g = q.wind_now() - q.env.wind;
            sq += g.component_mul(&g);
            mean += g;
        }
        let std = (sq / n as f64).map(f64::sqrt);
        assert!(
            (std.x - 1.5).abs() < 0.2 && (std.y - 1.5).abs() < 0.2,
            "{std:?}"
        );
        assert!((std.z - 0.75).abs() < 0.1, "{std:?}");
        assert!((mean / n as f64).norm() < 0.2);
        // Resting on the ground, the wind does not slide it.
        assert_eq!(q.state.pos, Vector3::zeros());
    }

    #[test]
    fn bad_inputs_are_harmless() {
        let mut q = quad();
        q.step([f64::NAN, 2.0, -1.0, 0.5], f64::NAN);
        assert_eq!(q.state, BodyState::on_ground());
        q.step([f64::NAN, 2.0, -1.0, 0.5], 0.01);
        assert!(q.state.motors.iter().all(|m| (0.0..=1.0).contains(m)));
    }
}
