//! Cascade flight controller: position -> velocity -> acceleration/thrust -> attitude -> rates
//! -> mixer.
//!
//! CONTRACT (owned by the physics/control engineer; extend, don't rename).
//!
//! The structure follows PX4/ArduPilot multicopter control: a square-root position controller
//! (linear near the target, constant deceleration far away, as ArduPilot's `sqrt_controller`)
//! feeding a velocity PID with anti-windup, an acceleration -> thrust-vector step with a
//! vertical-priority tilt limit, a quaternion attitude P controller that corrects tilt before
//! yaw (PX4's reduced-attitude weighting), a body-rate PID in angular-acceleration units (so
//! the same gains fly any inertia) and a mixer that keeps roll/pitch authority when a motor
//! saturates and sacrifices yaw first. Nothing in `update` allocates.

use std::f64::consts::PI;

use nalgebra::{Matrix3, Matrix4, Quaternion, Rotation3, UnitQuaternion, Vector3, Vector4};

use crate::model::{QuadModel, GRAVITY};
use crate::physics::BodyState;

mod px4;
mod shaped;

pub use px4::Px4Gains;

/// Which position law turns a position/velocity target into an acceleration.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum PositionLaw {
    /// Square-root position controller with setpoint ramps (ArduPilot-like; `shaped.rs`).
    #[default]
    Shaped,
    /// PX4's `PositionControl`: linear P on position, PID on velocity with the D term on the
    /// measured acceleration, targets used as they come (`px4.rs`).
    Px4,
}

/// The finite parts of a setpoint that the translational loops control.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Target {
    pos: Option<Vector3<f64>>,
    vel: Option<Vector3<f64>>,
    acc: Option<Vector3<f64>>,
}

/// What the autopilot asks the controller to do. `None` fields are not controlled
/// (that is how type_mask "ignore" bits arrive here). All NED, metres from home.
///
/// * `pos` Some: position control, `vel`/`acc` (when Some) are feed-forward.
/// * `pos` None, `vel` Some: velocity control, `acc` is feed-forward.
/// * only `acc` Some: acceleration control.
/// * none of the three: hold the position where the vehicle was when this began.
/// * `yaw` Some: yaw control (`yaw_rate` is feed-forward); `yaw_rate` only: integrate it;
///   neither: hold the current yaw.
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

impl Default for ControlLimits {
    /// 12 m/s horizontal, 5 up, 3 down, 8 m/s^2, 35 deg tilt, 200 deg/s yaw.
    fn default() -> Self {
        ControlLimits {
            max_speed_xy: 12.0,
            max_speed_up: 5.0,
            max_speed_down: 3.0,
            max_accel_xy: 8.0,
            max_tilt: 35f64.to_radians(),
            max_yaw_rate: 200f64.to_radians(),
        }
    }
}

/// Controller gains. Rate-loop gains are in angular-acceleration units (rad/s^2 per rad/s), so
/// they are independent of inertia; the motor lag sets how fast the rate loop may be.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gains {
    /// Position P, 1/s (horizontal, vertical).
    pub pos_p_xy: f64,
    pub pos_p_z: f64,
    /// Deceleration the square-root position controller plans with, m/s^2. The horizontal
    /// one is capped at a fraction of `ControlLimits::max_accel_xy` at run time.
    pub pos_decel_xy: f64,
    pub pos_decel_z: f64,
    /// Velocity PID (acceleration per m/s error).
    pub vel_p_xy: f64,
    pub vel_i_xy: f64,
    pub vel_p_z: f64,
    pub vel_i_z: f64,
    /// Velocity-integrator limits, m/s^2.
    pub vel_i_max_xy: f64,
    pub vel_i_max_z: f64,
    /// Vertical slew limit of the velocity setpoint, m/s^2 (horizontal uses
    /// `ControlLimits::max_accel_xy`). Shaping the setpoint keeps the velocity loop from
    /// overshooting after steps.
    pub vel_slew_z: f64,
    /// Jerk with which a setpoint ramp tapers off, m/s^3 (horizontal, vertical).
    pub vel_jerk_xy: f64,
    pub vel_jerk_z: f64,
    /// Attitude P, 1/s (roll/pitch, yaw).
    pub att_p_rp: f64,
    pub att_p_yaw: f64,
    /// Maximum roll/pitch rate setpoint, rad/s.
    pub max_rate_rp: f64,
    /// Body-rate PID (p, q, r).
    pub rate_p: Vector3<f64>,
    pub rate_i: Vector3<f64>,
    pub rate_d: Vector3<f64>,
    /// Rate-integrator limit, rad/s^2.
    pub rate_i_max: Vector3<f64>,
    /// Cut-off of the rate-derivative low-pass, Hz.
    pub rate_d_cutoff_hz: f64,
    /// Position law.
    pub law: PositionLaw,
    /// Velocity D gains on the measured acceleration (PX4 law only), s.
    pub vel_d_xy: f64,
    pub vel_d_z: f64,
    /// Cut-off of the measured-acceleration low-pass, Hz (PX4's MPC_VELD_LP).
    pub vel_dot_lp_hz: f64,
}

impl Gains {
    /// Gains tuned for a model: the rate loop is placed relative to the motor time constant
    /// (damping ~0.7 against the motor lag), the outer loops are model independent.
    pub fn for_model(model: &QuadModel) -> Gains {
        let tau = model.motor_time_constant.max(0.005);
        // Rate loop against the motor lag: tau s^2 + (1 + D) s + K = 0 with D = 0.5 and
        // K = 1.1 / tau gives damping ~0.7 at ~1/tau rad/s.
        let k_rate = 1.1 / tau;
        Gains {
            pos_p_xy: 2.2,
            pos_p_z: 1.5,
            pos_decel_xy: 4.0,
            pos_decel_z: 2.5,
            vel_p_xy: 3.0,
            vel_i_xy: 0.6,
            vel_p_z: 4.0,
            vel_i_z: 2.0,
            vel_i_max_xy: 3.0,
            vel_i_max_z: 4.0,
            vel_slew_z: 4.0,
            vel_jerk_xy: 5.0,
            vel_jerk_z: 10.0,
            att_p_rp: k_rate / 4.0,
            att_p_yaw: 2.8,
            max_rate_rp: 220f64.to_radians(),
            rate_p: Vector3::new(k_rate, k_rate, 0.25 * k_rate),
            rate_i: Vector3::new(0.3 * k_rate, 0.3 * k_rate, 0.1 * k_rate),
            rate_d: Vector3::new(0.5, 0.5, 0.0),
            rate_i_max: Vector3::new(30.0, 30.0, 10.0),
            rate_d_cutoff_hz: 30.0,
            law: PositionLaw::Shaped,
            vel_d_xy: 0.0,
            vel_d_z: 0.0,
            vel_dot_lp_hz: 5.0,
        }
    }
}

/// The cascade controller state (integrators, filters).
#[derive(Debug, Clone)]
pub struct Controller {
    pub limits: ControlLimits,
    pub gains: Gains,
    mass: f64,
    inertia: Matrix3<f64>,
    max_total_thrust: f64,
    /// Per motor: normalised level per unit of (collective N, roll N m, pitch N m, yaw N m).
    mix: [Vector4<f64>; 4],
    vel_int: Vector3<f64>,
    rate_int: Vector3<f64>,
    rate_d_state: Vector3<f64>,
    prev_rates: Option<Vector3<f64>>,
    yaw_target: Option<f64>,
    hold_pos: Option<Vector3<f64>>,
    vel_sp_prev: Option<Vector3<f64>>,
    /// Previous velocity and the filtered measured acceleration.
    vel_prev: Option<Vector3<f64>>,
    vel_dot: Vector3<f64>,
    /// Direction of the active setpoint ramp (zero when not ramping).
    ramp_dir_xy: nalgebra::Vector2<f64>,
    ramp_dir_z: f64,
    accel_saturated: [bool; 3],
    mixer_saturated_rp: bool,
    mixer_saturated_yaw: bool,
    out: [f64; 4],
}

/// Intermediate values of the last `update`, for telemetry and tests.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ControlDebug {
    pub vel_sp: Vector3<f64>,
    pub acc_sp: Vector3<f64>,
    pub thrust: f64,
    pub rate_sp: Vector3<f64>,
}

impl Controller {
    pub fn new(model: &QuadModel) -> Controller {
        Controller::with_gains(model, Gains::for_model(model), ControlLimits::default())
    }

    /// A controller with explicit gains and limits.
    pub fn with_gains(model: &QuadModel, gains: Gains, limits: ControlLimits) -> Controller {
        // Allocation: [T, tx, ty, tz] = A * thrusts; the mixer is its inverse in units of
        // the motor's full thrust.
        let pos = model.rotor_positions();
        let dirs = model.spin_directions();
        let mut a = Matrix4::zeros();
        for i in 0..4 {
            a[(0, i)] = 1.0;
            a[(1, i)] = -pos[i].y;
            a[(2, i)] = pos[i].x;
            a[(3, i)] = dirs[i] * model.torque_per_thrust;
        }
        let inv = a.try_inverse().unwrap_or_else(Matrix4::zeros) / model.max_thrust_per_motor;
        let mix = [0, 1, 2, 3].map(|i| inv.row(i).transpose());
        Controller {
            limits,
            gains,
            mass: model.mass,
            inertia: model.inertia,
            max_total_thrust: model.max_total_thrust(),
            mix,
            vel_int: Vector3::zeros(),
            rate_int: Vector3::zeros(),
            rate_d_state: Vector3::zeros(),
            prev_rates: None,
            yaw_target: None,
            hold_pos: None,
            vel_sp_prev: None,
            vel_prev: None,
            vel_dot: Vector3::zeros(),
            ramp_dir_xy: nalgebra::Vector2::zeros(),
            ramp_dir_z: 0.0,
            accel_saturated: [false; 3],
            mixer_saturated_rp: false,
            mixer_saturated_yaw: false,
            out: [0.0; 4],
        }
    }

    /// One control step: normalised motor commands (0..1) for the current state.
    pub fn update(&mut self, sp: &Setpoint, state: &BodyState, dt: f64) -> [f64; 4] {
        self.update_debug(sp, state, dt).0
    }

    /// `update`, also returning the intermediate setpoints.
    pub fn update_debug(
        &mut self,
        sp: &Setpoint,
        state: &BodyState,
        dt: f64,
    ) -> ([f64; 4], ControlDebug) {
        let dt = if dt.is_finite() && dt > 0.0 { dt } else { 0.0 };
        let mut dbg = ControlDebug::default();

        if state.landed {
            // Nothing to integrate against while the ground holds the airframe.
            self.vel_int = Vector3::zeros();
            self.rate_int = Vector3::zeros();
        }
        self.update_vel_dot(state, dt);

        let acc_sp = self.translational(sp, state, dt, &mut dbg);

        // --- Acceleration -> thrust vector (vertical priority, tilt and thrust limits) ---
        let (f, sat) = self.thrust_vector(acc_sp);
        self.accel_saturated = sat;
        dbg.acc_sp = acc_sp;
        let fnorm = f.norm();
        let z_des = if fnorm > 1e-9 {
            -f / fnorm
        } else {
            Vector3::z()
        };
        let body_z = state.att * Vector3::z();
        // Thrust along the body axis actually available: less when still tilting the wrong way.
        let collective = (-f.dot(&body_z)).clamp(0.0, self.max_total_thrust);
        dbg.thrust = collective;

        let rate_sp = self.rate_setpoint(sp, state, &body_z, &z_des, dt);
        dbg.rate_sp = rate_sp;
        let torque = self.rate_pid(&rate_sp, state, dt);

        // --- Mixer ---
        self.out = self.mix(collective, &torque);
        (self.out, dbg)
    }

    /// The measured acceleration (derivative of the velocity through a low-pass of
    /// `Gains::vel_dot_lp_hz`): PX4's velocity D term acts on it.
    fn update_vel_dot(&mut self, state: &BodyState, dt: f64) {
        if let (Some(prev), true) = (self.vel_prev, dt > 0.0) {
            let raw = (state.vel - prev) / dt;
            let a = 1.0 - (-2.0 * PI * self.gains.vel_dot_lp_hz.max(0.1) * dt).exp();
            self.vel_dot += (raw - self.vel_dot) * a;
        }
        self.vel_prev = Some(state.vel);
    }

    /// Translational loops: the desired acceleration (NED) for the setpoint.
    fn translational(
        &mut self,
        sp: &Setpoint,
        state: &BodyState,
        dt: f64,
        dbg: &mut ControlDebug,
    ) -> Vector3<f64> {
        let finite = |v: &Option<Vector3<f64>>| v.filter(|v| v.iter().all(|c| c.is_finite()));
        let (sp_pos, sp_vel, sp_acc) = (finite(&sp.pos), finite(&sp.vel), finite(&sp.acc));
        let hold = sp_pos.is_none() && sp_vel.is_none() && sp_acc.is_none();
        if hold {
            if self.hold_pos.is_none() {
                self.hold_pos = Some(state.pos);
            }
        } else {
            self.hold_pos = None;
        }
        let pos_target = sp_pos.or(self.hold_pos);
        if pos_target.is_none() && sp_vel.is_none() {
            self.vel_int = Vector3::zeros();
            self.vel_sp_prev = None;
            return sp_acc.unwrap_or_else(Vector3::zeros);
        }
        let target = Target {
            pos: pos_target,
            vel: sp_vel,
            acc: sp_acc,
        };
        match self.gains.law {
            PositionLaw::Shaped => self.shaped_acc(&target, state, dt, dbg),
            PositionLaw::Px4 => self.px4_acc(&target, state, dt, dbg),
        }
    }

    /// Yaw target, then the attitude error (tilt before yaw) as a body-rate setpoint.
    fn rate_setpoint(
        &mut self,
        sp: &Setpoint,
        state: &BodyState,
        body_z: &Vector3<f64>,
        z_des: &Vector3<f64>,
        dt: f64,
    ) -> Vector3<f64> {
        let g = self.gains;
        let lim = self.limits;
        let (_, _, yaw_now) = state.euler();
        let yaw_rate_ff = sp
            .yaw_rate
            .filter(|r| r.is_finite())
            .map(|r| r.clamp(-lim.max_yaw_rate, lim.max_yaw_rate));
        let yaw_sp = match (sp.yaw.filter(|y| y.is_finite()), yaw_rate_ff) {
            (Some(y), _) => wrap_pi(y),
            (None, Some(r)) => wrap_pi(self.yaw_target.unwrap_or(yaw_now) + r * dt),
            (None, None) => self.yaw_target.unwrap_or(yaw_now),
        };
        self.yaw_target = Some(yaw_sp);

        let q_des = attitude_from_z_yaw(z_des, yaw_sp);
        let mut rate_sp = self.attitude_rates(&state.att, body_z, z_des, &q_des);
        if let Some(r) = yaw_rate_ff {
            rate_sp += state.att.inverse() * Vector3::new(0.0, 0.0, r);
        }
        rate_sp.x = rate_sp.x.clamp(-g.max_rate_rp, g.max_rate_rp);
        rate_sp.y = rate_sp.y.clamp(-g.max_rate_rp, g.max_rate_rp);
        rate_sp.z = rate_sp.z.clamp(-lim.max_yaw_rate, lim.max_yaw_rate);
        rate_sp
    }

    /// Body-rate PID in angular-acceleration units -> body torque (N m).
    fn rate_pid(&mut self, rate_sp: &Vector3<f64>, state: &BodyState, dt: f64) -> Vector3<f64> {
        let g = self.gains;
        let er = rate_sp - state.rates;
        let rates_dot = match (self.prev_rates, dt > 0.0) {
            (Some(p), true) => (state.rates - p) / dt,
            _ => Vector3::zeros(),
        };
        self.prev_rates = Some(state.rates);
        if dt > 0.0 {
            let a = 1.0 - (-2.0 * PI * g.rate_d_cutoff_hz * dt).exp();
            self.rate_d_state += (rates_dot - self.rate_d_state) * a;
        }
        for k in 0..3 {
            let sat = if k < 2 {
                self.mixer_saturated_rp
            } else {
                self.mixer_saturated_yaw
            };
            let pushing = sat && er[k] * self.rate_int[k] > 0.0;
            if !pushing && !state.landed {
                self.rate_int[k] = (self.rate_int[k] + g.rate_i[k] * er[k] * dt)
                    .clamp(-g.rate_i_max[k], g.rate_i_max[k]);
            }
        }
        let alpha_sp = g.rate_p.component_mul(&er) + self.rate_int
            - g.rate_d.component_mul(&self.rate_d_state);
        self.inertia * alpha_sp + state.rates.cross(&(self.inertia * state.rates))
    }

    /// Forget integrators (on arming, mode changes).
    pub fn reset(&mut self) {
        self.vel_int = Vector3::zeros();
        self.rate_int = Vector3::zeros();
        self.rate_d_state = Vector3::zeros();
        self.prev_rates = None;
        self.yaw_target = None;
        self.hold_pos = None;
        self.vel_sp_prev = None;
        self.vel_prev = None;
        self.vel_dot = Vector3::zeros();
        self.ramp_dir_xy = nalgebra::Vector2::zeros();
        self.ramp_dir_z = 0.0;
        self.accel_saturated = [false; 3];
        self.mixer_saturated_rp = false;
        self.mixer_saturated_yaw = false;
        self.out = [0.0; 4];
    }

    /// The last motor commands `update` returned.
    pub fn last_output(&self) -> [f64; 4] {
        self.out
    }

    /// Desired force (NED, N) for a desired acceleration, with the vertical component given
    /// priority, then the tilt and total-thrust limits on the horizontal part. Also reports per
    /// axis whether the acceleration was cut (for integrator anti-windup).
    fn thrust_vector(&self, acc: Vector3<f64>) -> (Vector3<f64>, [bool; 3]) {
        let lim = self.limits;
        let m = self.mass;
        let t_max = 0.95 * self.max_total_thrust;
        let t_min = 0.08 * self.max_total_thrust;
        let mut sat = [false; 3];

        let up_wanted = m * (GRAVITY - acc.z);
        let up = up_wanted.clamp(t_min, t_max);
        sat[2] = up != up_wanted;

        let mut axy = acc.xy();
        let n = axy.norm();
        if n > lim.max_accel_xy && n > 0.0 {
            axy *= lim.max_accel_xy / n;
            sat[0] = true;
            sat[1] = true;
        }
        let tilt = lim.max_tilt.clamp(0.0, 89f64.to_radians());
        let max_h = (up * tilt.tan()).min((t_max * t_max - up * up).max(0.0).sqrt());
        let mut fxy = axy * m;
        let nf = fxy.norm();
        if nf > max_h && nf > 0.0 {
            fxy *= max_h / nf;
            sat[0] = true;
            sat[1] = true;
        }
        (Vector3::new(fxy.x, fxy.y, -up), sat)
    }

    /// PX4-style attitude control: rotate the thrust axis first, and let yaw follow with a
    /// lower weight, so large yaw errors never cost tilt authority.
    fn attitude_rates(
        &self,
        q: &UnitQuaternion<f64>,
        body_z: &Vector3<f64>,
        z_des: &Vector3<f64>,
        q_des: &UnitQuaternion<f64>,
    ) -> Vector3<f64> {
        let g = self.gains;
        let yaw_w = if g.att_p_rp > 0.0 {
            (g.att_p_yaw / g.att_p_rp).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let q_red = UnitQuaternion::rotation_between(body_z, z_des)
            .unwrap_or_else(|| UnitQuaternion::from_axis_angle(&Vector3::x_axis(), PI));
        let qd_red = q_red * q;
        let mut q_mix = (qd_red.inverse() * q_des).into_inner();
        if q_mix.w < 0.0 {
            q_mix = -q_mix;
        }
        let w = q_mix.w.clamp(-1.0, 1.0);
        let z = q_mix.k.clamp(-1.0, 1.0);
        let yaw_part = UnitQuaternion::new_normalize(Quaternion::new(
            (yaw_w * w.acos()).cos(),
            0.0,
            0.0,
            (yaw_w * z.asin()).sin(),
        ));
        let qd = qd_red * yaw_part;
        let mut qe = (q.inverse() * qd).into_inner();
        if qe.w < 0.0 {
            qe = -qe;
        }
        let eq = 2.0 * qe.imag();
        let yaw_gain = if yaw_w > 1e-4 {
            g.att_p_yaw / yaw_w
        } else {
            0.0
        };
        Vector3::new(g.att_p_rp * eq.x, g.att_p_rp * eq.y, yaw_gain * eq.z)
    }

    /// Mix collective thrust (N) and body torques (N m) into motor levels 0..1. Roll/pitch are
    /// scaled down only if their spread alone exceeds the motor range, the collective is shifted
    /// to fit them, and yaw gets what headroom is left.
    fn mix(&mut self, collective: f64, torque: &Vector3<f64>) -> [f64; 4] {
        let mut thr = [0.0; 4];
        let mut rp = [0.0; 4];
        let mut yaw = [0.0; 4];
        for i in 0..4 {
            let c = &self.mix[i];
            thr[i] = c[0] * collective;
            rp[i] = c[1] * torque.x + c[2] * torque.y;
            yaw[i] = c[3] * torque.z;
        }
        let mut sat_rp = false;
        let (mut lo, mut hi) = min_max(&rp);
        if hi - lo > 1.0 {
            let k = 1.0 / (hi - lo);
            for v in &mut rp {
                *v *= k;
            }
            lo *= k;
            hi *= k;
            sat_rp = true;
        }
        // Shift the collective (same for all motors in symmetric frames) so roll/pitch fit.
        let base = thr.iter().sum::<f64>() / 4.0;
        let shifted = base.clamp(-lo, 1.0 - hi);
        if (shifted - base).abs() > 1e-12 {
            sat_rp = true;
        }
        let mut out = [0.0; 4];
        for i in 0..4 {
            out[i] = shifted + (thr[i] - base) + rp[i];
        }
        // Yaw: the largest common scale that keeps every motor in range.
        let mut s: f64 = 1.0;
        for i in 0..4 {
            if yaw[i] > 1e-12 {
                s = s.min((1.0 - out[i]) / yaw[i]);
            } else if yaw[i] < -1e-12 {
                s = s.min(-out[i] / yaw[i]);
            }
        }
        let s = s.clamp(0.0, 1.0);
        self.mixer_saturated_rp = sat_rp;
        self.mixer_saturated_yaw = s < 1.0;
        for i in 0..4 {
            out[i] = (out[i] + s * yaw[i]).clamp(0.0, 1.0);
        }
        out
    }
}

fn min_max(v: &[f64; 4]) -> (f64, f64) {
    v.iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &x| {
            (lo.min(x), hi.max(x))
        })
}

/// Wrap an angle to (-pi, pi].
pub fn wrap_pi(a: f64) -> f64 {
    let r = (a + PI).rem_euclid(2.0 * PI) - PI;
    if r <= -PI {
        r + 2.0 * PI
    } else {
        r
    }
}

/// The attitude whose body z axis is `z_des` (unit, NED) and whose heading is `yaw`.
fn attitude_from_z_yaw(z_des: &Vector3<f64>, yaw: f64) -> UnitQuaternion<f64> {
    let x_c = Vector3::new(yaw.cos(), yaw.sin(), 0.0);
    let mut y_b = z_des.cross(&x_c);
    if y_b.norm_squared() < 1e-12 {
        // Thrust axis horizontal along the heading: any perpendicular will do.
        y_b = Vector3::new(-yaw.sin(), yaw.cos(), 0.0);
    }
    let y_b = y_b.normalize();
    let x_b = y_b.cross(z_des);
    let r = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x_b, y_b, *z_des]));
    UnitQuaternion::from_rotation_matrix(&r)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::physics::{Environment, Quad};

    fn fly(model: &str, sp: Setpoint, secs: f64) -> (Quad, Controller) {
        let m = QuadModel::by_name(model).unwrap();
        let mut c = Controller::new(&m);
        let mut q = Quad::new(m, Environment::default(), 7);
        let dt = 1.0 / 400.0;
        for _ in 0..(secs / dt) as usize {
            let cmd = c.update(&sp, &q.state, dt);
            q.step(cmd, dt);
        }
        (q, c)
    }

    #[test]
    fn wrap_pi_range() {
        for a in [-10.0, -PI, -1.0, 0.0, 1.0, PI, 7.0, 100.0] {
            let w = wrap_pi(a);
            assert!(w > -PI - 1e-12 && w <= PI + 1e-12);
            assert!(
                ((a - w) / (2.0 * PI)).fract().abs() < 1e-9
                    || ((a - w) / (2.0 * PI)).fract().abs() > 1.0 - 1e-9
            );
        }
    }

    #[test]
    fn attitude_from_level_z_is_pure_yaw() {
        let q = attitude_from_z_yaw(&Vector3::z(), 0.7);
        let (r, p, y) = q.euler_angles();
        assert!(r.abs() < 1e-12 && p.abs() < 1e-12 && (y - 0.7).abs() < 1e-12);
    }

    #[test]
    fn takes_off_to_a_position_on_both_models() {
        for model in QuadModel::names() {
            let sp = Setpoint {
                pos: Some(Vector3::new(0.0, 0.0, -5.0)),
                ..Default::default()
            };
            let (q, _) = fly(model, sp, 10.0);
            assert!(!q.state.landed);
            assert!(
                (q.state.pos - Vector3::new(0.0, 0.0, -5.0)).norm() < 0.05,
                "{model}: {:?}",
                q.state.pos
            );
        }
    }

    #[test]
    fn mixer_gives_up_yaw_before_thrust() {
        let m = QuadModel::by_name("default").unwrap();
        let mut c = Controller::new(&m);
        let weight = m.mass * GRAVITY;
        // An impossible yaw torque at hover: thrust stays, yaw is scaled to the headroom.
        let out = c.mix(weight, &Vector3::new(0.0, 0.0, 5.0));
        let total: f64 = out.iter().sum::<f64>() * m.max_thrust_per_motor;
        assert!((total - weight).abs() < 1e-9, "{out:?}");
        assert!(
            out[0] > out[2] && out[1] > out[3],
            "CCW motors speed up: {out:?}"
        );
        assert!(out.iter().all(|v| (0.0..=1.0).contains(v)));
        assert!(c.mixer_saturated_yaw && !c.mixer_saturated_rp);
    }

    #[test]
    fn mixer_keeps_roll_when_saturated() {
        let m = QuadModel::by_name("default").unwrap();
        let mut c = Controller::new(&m);
        // Full collective plus a large roll torque: roll must survive, collective gives way.
        let out = c.mix(m.max_total_thrust(), &Vector3::new(2.0, 0.0, 1.0));
        let rolled = (out[1] + out[2]) - (out[0] + out[3]);
        assert!(rolled > 0.5, "{out:?}");
        assert!(out.iter().all(|v| (0.0..=1.0).contains(v)));
    }
}
