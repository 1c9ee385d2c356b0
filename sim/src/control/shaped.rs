//! The shaped position law (the ArduPilot flavour's, and the default): a square-root
//! position controller, ramps on velocity-setpoint jumps and a velocity PID.

use nalgebra::Vector3;

use super::{BodyState, ControlDebug, Controller, Target};
use crate::model::GRAVITY;

impl Controller {
    /// The shaped law: square-root position controller, setpoint ramps, velocity PID.
    pub(super) fn shaped_acc(
        &mut self,
        t: &Target,
        state: &BodyState,
        dt: f64,
        dbg: &mut ControlDebug,
    ) -> Vector3<f64> {
        let g = self.gains;
        let lim = self.limits;
        let (mut vel_sp, mut pos_ff) = match t.pos {
            Some(p) => self.sqrt_vel_sp(p, t.vel, state),
            None => (t.vel.unwrap_or_else(Vector3::zeros), Vector3::zeros()),
        };
        let vxy = vel_sp.xy().norm();
        if vxy > lim.max_speed_xy && vxy > 0.0 {
            let k = lim.max_speed_xy / vxy;
            vel_sp.x *= k;
            vel_sp.y *= k;
        }
        vel_sp.z = vel_sp.z.clamp(-lim.max_speed_up, lim.max_speed_down);
        let (slew_acc, slewing) = self.ramp_vel_sp(&mut vel_sp, state, dt);
        self.vel_sp_prev = Some(vel_sp);
        dbg.vel_sp = vel_sp;

        let ev = vel_sp - state.vel;
        let kp = Vector3::new(g.vel_p_xy, g.vel_p_xy, g.vel_p_z);
        let ki = Vector3::new(g.vel_i_xy, g.vel_i_xy, g.vel_i_z);
        let imax = Vector3::new(g.vel_i_max_xy, g.vel_i_max_xy, g.vel_i_max_z);
        for k in 0..3 {
            // Conditional integration: never push further into a saturated output.
            let pushing = self.accel_saturated[k] && ev[k] * self.vel_int[k] > 0.0;
            if !pushing && !slewing[k] && !state.landed {
                self.vel_int[k] = (self.vel_int[k] + ki[k] * ev[k] * dt).clamp(-imax[k], imax[k]);
            }
            if slewing[k] {
                pos_ff[k] = 0.0;
            }
        }
        kp.component_mul(&ev)
            + self.vel_int
            + slew_acc
            + pos_ff
            + t.acc.unwrap_or_else(Vector3::zeros)
    }

    /// Square-root position controller: the velocity setpoint for position `p` (with the
    /// velocity feed-forward added), and the acceleration its own curve implies along the
    /// closing speed, fed forward so braking starts on time.
    fn sqrt_vel_sp(
        &self,
        p: Vector3<f64>,
        v_ff: Option<Vector3<f64>>,
        state: &BodyState,
    ) -> (Vector3<f64>, Vector3<f64>) {
        let g = self.gains;
        let lim = self.limits;
        let mut pos_ff = Vector3::zeros();
        let e = p - state.pos;
        let v_ff = v_ff.unwrap_or_else(Vector3::zeros);
        let v_rel = state.vel - v_ff;
        let tilt_acc = GRAVITY * lim.max_tilt.clamp(0.0, 1.4).tan();
        let decel_xy = g
            .pos_decel_xy
            .min(0.6 * lim.max_accel_xy)
            .min(0.6 * tilt_acc)
            .max(0.1);
        let exy = Vector3::new(e.x, e.y, 0.0);
        let nxy = exy.norm();
        let mut v = Vector3::zeros();
        if nxy > 1e-9 {
            let dir = exy / nxy;
            let (speed, slope) = sqrt_controller(nxy, g.pos_p_xy, decel_xy);
            v = dir * speed;
            if speed < lim.max_speed_xy {
                let closing = v_rel.dot(&dir);
                pos_ff = -dir * (slope * closing).clamp(-decel_xy, decel_xy);
            }
        }
        let (vz, slope_z) = sqrt_controller(e.z.abs(), g.pos_p_z, g.pos_decel_z);
        v.z = e.z.signum() * vz;
        let closing_z = v_rel.z * e.z.signum();
        pos_ff.z = -e.z.signum() * (slope_z * closing_z).clamp(-g.pos_decel_z, g.pos_decel_z);
        (v + v_ff, pos_ff)
    }

    /// Jumps in the velocity setpoint (a new target, a changed speed limit) become a ramp at
    /// the tilt-feasible acceleration that tapers off with a bounded jerk; the ramp's
    /// acceleration is returned for feed-forward, with the axes that ramp (their integrator
    /// rests meanwhile), so the vehicle follows the ramp instead of overshooting its end.
    /// Smooth setpoints (trajectories with their own feed-forward) never trigger it.
    fn ramp_vel_sp(
        &mut self,
        vel_sp: &mut Vector3<f64>,
        state: &BodyState,
        dt: f64,
    ) -> (Vector3<f64>, [bool; 3]) {
        let g = self.gains;
        let lim = self.limits;
        let prev = self.vel_sp_prev.unwrap_or(state.vel);
        let mut slew_acc = Vector3::zeros();
        let mut slewing = [false; 3];
        let tilt_acc = GRAVITY * lim.max_tilt.clamp(0.0, 1.4).tan();
        let acc_xy = lim.max_accel_xy.min(0.8 * tilt_acc).max(0.1);
        let (dv_xy, ramp_xy) = ramp(
            vel_sp.xy() - prev.xy(),
            &mut self.ramp_dir_xy,
            acc_xy,
            g.vel_jerk_xy,
            dt,
        );
        if let Some(a) = ramp_xy {
            vel_sp.x = prev.x + dv_xy.x;
            vel_sp.y = prev.y + dv_xy.y;
            slew_acc.x = a.x;
            slew_acc.y = a.y;
            slewing[0] = true;
            slewing[1] = true;
        }
        let mut dir_z = nalgebra::Vector2::new(self.ramp_dir_z, 0.0);
        let (dv_z, ramp_z) = ramp(
            nalgebra::Vector2::new(vel_sp.z - prev.z, 0.0),
            &mut dir_z,
            g.vel_slew_z,
            g.vel_jerk_z,
            dt,
        );
        self.ramp_dir_z = dir_z.x;
        if let Some(a) = ramp_z {
            vel_sp.z = prev.z + dv_z.x;
            slew_acc.z = a.x;
            slewing[2] = true;
        }
        (slew_acc, slewing)
    }
}

/// ArduPilot's square-root controller for a non-negative error: linear (gain `p`) near zero,
/// and the speed from which `decel` stops exactly at the target further away. Returns the
/// speed and its derivative with respect to the error.
pub(super) fn sqrt_controller(error: f64, p: f64, decel: f64) -> (f64, f64) {
    if p <= 0.0 {
        let v = (2.0 * decel * error).sqrt();
        return (v, if v > 1e-9 { decel / v } else { 0.0 });
    }
    let linear = decel / (p * p);
    if error > linear {
        let v = (2.0 * decel * (error - linear / 2.0)).sqrt();
        (v, decel / v)
    } else {
        (p * error, p)
    }
}

/// One step of a setpoint ramp. `want` is the jump from the ramp's current value to the raw
/// setpoint. A ramp starts when the jump exceeds what `acc` allows in one step, moves at `acc`
/// tapering as sqrt(2 jerk distance), and ends when it arrives or the raw setpoint crosses it.
/// Returns the change to apply and, while ramping, the ramp's acceleration.
pub(super) fn ramp(
    want: nalgebra::Vector2<f64>,
    dir: &mut nalgebra::Vector2<f64>,
    acc: f64,
    jerk: f64,
    dt: f64,
) -> (nalgebra::Vector2<f64>, Option<nalgebra::Vector2<f64>>) {
    let d = want.norm();
    if dt <= 0.0 {
        return (nalgebra::Vector2::zeros(), None);
    }
    let ramping = dir.norm_squared() > 0.0;
    if !ramping && d <= acc * dt {
        return (want, None);
    }
    if ramping && want.dot(dir) <= 0.0 {
        // The raw setpoint came back across the ramp: follow it directly again.
        *dir = nalgebra::Vector2::zeros();
        return (want, None);
    }
    let a = acc.min((2.0 * jerk * d).sqrt());
    if d <= a * dt {
        *dir = nalgebra::Vector2::zeros();
        return (want, None);
    }
    let u = want / d;
    *dir = u;
    (u * (a * dt), Some(u * a))
}
