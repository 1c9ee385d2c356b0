//! The PX4 flavour's position law, after PX4's multicopter position controller
//! (src/modules/mc_pos_control: `PositionControl::_positionControl` and `_velocityControl`,
//! `MulticopterPositionControl::Run`).
//!
//! What matters for tracking, and what this imitates:
//! * In OFFBOARD the trajectory setpoint from SET_POSITION_TARGET_* goes to the controller as it
//!   is: no smoothing, no jerk or acceleration limit (MPC_ACC_HOR, MPC_JERK_* shape only PX4's own
//!   flight tasks and goto setpoints).
//! * Position: a plain P loop (MPC_XY_P 0.95, MPC_Z_P 1.0 1/s) added to the velocity
//!   feed-forward; the horizontal speed limit keeps the position part first (`constrain_xy`).
//! * Velocity: PID in acceleration units (MPC_XY_VEL_P_ACC 1.8, _I_ACC 0.4, _D_ACC 0.2;
//!   MPC_Z_VEL_P_ACC 4, _I_ACC 2, _D_ACC 0), the D term acting on the measured acceleration
//!   (the velocity derivative through a MPC_VELD_LP low-pass), plus the acceleration
//!   feed-forward.
//!
//! These gains are soft: a disturbance the feed-forward does not carry (airframe drag above
//! all — PX4 SITL's SIH airframe has 1 N per m/s on 1 kg) leaves a lag that only the slow
//! velocity integrator removes.

use nalgebra::{Vector2, Vector3};

use super::{BodyState, ControlDebug, Controller, Gains, PositionLaw, Target};
use crate::model::QuadModel;

/// PX4's position-controller parameters (defaults of v1.15, mc_pos_control gain params) and
/// the roll/pitch attitude gain MC_ROLL_P / MC_PITCH_P.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Px4Gains {
    pub xy_p: f64,
    pub z_p: f64,
    pub xy_vel_p: f64,
    pub xy_vel_i: f64,
    pub xy_vel_d: f64,
    pub z_vel_p: f64,
    pub z_vel_i: f64,
    pub z_vel_d: f64,
    /// MPC_VELD_LP, Hz.
    pub veld_lp_hz: f64,
    /// MC_ROLL_P (= MC_PITCH_P), 1/s.
    pub att_p: f64,
}

impl Default for Px4Gains {
    fn default() -> Self {
        Px4Gains {
            xy_p: 0.95,
            z_p: 1.0,
            xy_vel_p: 1.8,
            xy_vel_i: 0.4,
            xy_vel_d: 0.2,
            z_vel_p: 4.0,
            z_vel_i: 2.0,
            z_vel_d: 0.0,
            veld_lp_hz: 5.0,
            att_p: 6.5,
        }
    }
}

impl Gains {
    /// The model's inner loops with PX4's position law and gains.
    pub fn px4(model: &QuadModel, p: &Px4Gains) -> Gains {
        Gains {
            law: PositionLaw::Px4,
            pos_p_xy: p.xy_p,
            pos_p_z: p.z_p,
            vel_p_xy: p.xy_vel_p,
            vel_i_xy: p.xy_vel_i,
            vel_d_xy: p.xy_vel_d,
            vel_p_z: p.z_vel_p,
            vel_i_z: p.z_vel_i,
            vel_d_z: p.z_vel_d,
            vel_dot_lp_hz: p.veld_lp_hz,
            att_p_rp: p.att_p,
            ..Gains::for_model(model)
        }
    }
}

impl Controller {
    /// PX4's position and velocity loops: the desired acceleration (NED).
    pub(super) fn px4_acc(
        &mut self,
        t: &Target,
        state: &BodyState,
        dt: f64,
        dbg: &mut ControlDebug,
    ) -> Vector3<f64> {
        let g = self.gains;
        let lim = self.limits;
        let kp = Vector3::new(g.pos_p_xy, g.pos_p_xy, g.pos_p_z);
        let from_pos = t
            .pos
            .map(|p| (p - state.pos).component_mul(&kp))
            .unwrap_or_else(Vector3::zeros);
        let ff = t.vel.unwrap_or_else(Vector3::zeros);
        let xy = constrain_xy(from_pos.xy(), ff.xy(), lim.max_speed_xy);
        let z = (from_pos.z + ff.z).clamp(-lim.max_speed_up, lim.max_speed_down);
        let vel_sp = Vector3::new(xy.x, xy.y, z);
        dbg.vel_sp = vel_sp;

        let ev = vel_sp - state.vel;
        let kv = Vector3::new(g.vel_p_xy, g.vel_p_xy, g.vel_p_z);
        let ki = Vector3::new(g.vel_i_xy, g.vel_i_xy, g.vel_i_z);
        let kd = Vector3::new(g.vel_d_xy, g.vel_d_xy, g.vel_d_z);
        let imax = Vector3::new(g.vel_i_max_xy, g.vel_i_max_xy, g.vel_i_max_z);
        for k in 0..3 {
            // PX4 stops integrating into a saturated thrust (vertical anti-windup, horizontal
            // tracking anti-windup); conditional integration does the same job here.
            let pushing = self.accel_saturated[k] && ev[k] * self.vel_int[k] > 0.0;
            if !pushing && !state.landed {
                self.vel_int[k] = (self.vel_int[k] + ki[k] * ev[k] * dt).clamp(-imax[k], imax[k]);
            }
        }
        kv.component_mul(&ev) + self.vel_int - kd.component_mul(&self.vel_dot)
            + t.acc.unwrap_or_else(Vector3::zeros)
    }
}

/// PX4's `ControlMath::constrainXY`: `v0 + v1` limited to `max`, keeping `v0` (the position
/// loop's part) whole where it fits and cutting the feed-forward `v1` first.
pub(super) fn constrain_xy(v0: Vector2<f64>, v1: Vector2<f64>, max: f64) -> Vector2<f64> {
    let sum = v0 + v1;
    if sum.norm() <= max {
        return sum;
    }
    if v0.norm() >= max {
        return v0.normalize() * max;
    }
    if v1.norm() < 1e-3 {
        return v0;
    }
    // The s in [0, 1] with |v0 + s v1| = max.
    let u1 = v1.normalize();
    let b = v0.dot(&u1);
    let c = v0.norm_squared() - max * max;
    let s = -b + (b * b - c).max(0.0).sqrt();
    v0 + u1 * s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::Setpoint;
    use crate::physics::{Environment, Quad};

    #[test]
    fn constrain_xy_keeps_the_position_part_first() {
        let v0 = Vector2::new(3.0, 0.0);
        let v1 = Vector2::new(0.0, 10.0);
        let v = constrain_xy(v0, v1, 5.0);
        assert!((v.norm() - 5.0).abs() < 1e-9, "{v:?}");
        assert!(
            (v.x - 3.0).abs() < 1e-9 && (v.y - 4.0).abs() < 1e-9,
            "{v:?}"
        );
        let v = constrain_xy(Vector2::new(8.0, 0.0), v1, 5.0);
        assert!((v - Vector2::new(5.0, 0.0)).norm() < 1e-9, "{v:?}");
        assert_eq!(
            constrain_xy(v0, Vector2::new(1.0, 0.0), 5.0),
            Vector2::new(4.0, 0.0)
        );
    }

    /// The D term opposes the measured acceleration, so a constant-acceleration target with
    /// exact feed-forward is followed with a lag that the shaped law does not have.
    #[test]
    fn d_term_on_measured_acceleration_lags_an_accelerating_target() {
        let m = QuadModel::by_name("default").unwrap();
        let fly = |gains: Gains| {
            let mut c = Controller::with_gains(&m, gains, Default::default());
            let mut q = Quad::new(m.clone(), Environment::default(), 7);
            q.state.pos = Vector3::new(0.0, 0.0, -10.0);
            q.state.landed = false;
            let dt = 1.0 / 400.0;
            let a = 1.0;
            let mut t: f64 = 0.0;
            for _ in 0..(4.0 / dt) as usize {
                let sp = Setpoint {
                    pos: Some(Vector3::new(0.5 * a * t * t, 0.0, -10.0)),
                    vel: Some(Vector3::new(a * t, 0.0, 0.0)),
                    acc: Some(Vector3::new(a, 0.0, 0.0)),
                    yaw: Some(0.0),
                    yaw_rate: None,
                };
                let cmd = c.update(&sp, &q.state, dt);
                q.step(cmd, dt);
                t += dt;
            }
            0.5 * a * t * t - q.state.pos.x
        };
        let lag_px4 = fly(Gains::px4(&m, &Px4Gains::default()));
        let lag_shaped = fly(Gains::for_model(&m));
        assert!(lag_px4 > 0.05, "PX4 law lag {lag_px4}");
        assert!(
            lag_px4 > 2.0 * lag_shaped.abs(),
            "{lag_px4} vs {lag_shaped}"
        );
    }
}
