//! Motion (hold, transit, follow with blends) and the SET_POSITION_TARGET_* stream.

use super::feedforward::{Applied, Estimate, Gate, Observation, DRAG_ACC_MAX};
use super::frames;
use super::machine::Phase;
use super::traj::{self, SharedTrajectory, TrajSample, Transit};
use super::{
    EndAction, FeedForwardRow, Flavour, HoldReason, MavMessage, Origin, Output, Severity, TrackRow,
    VehicleMachine, AUTOPILOT_COMPONENT,
};
use mavlink::dialects::ardupilotmega as mav;
use nalgebra::Vector3;

/// Rejoins farther than this from the trajectory fly a transit instead of a blend.
pub(super) const BLEND_MAX_DISTANCE_M: f64 = 3.0;
/// Shortest blend, and the share of cruise speed a blend may add.
const BLEND_MIN_S: f64 = 2.0;
const BLEND_SPEED_SHARE: f64 = 0.5;
/// The share of the mission's max acceleration a blend may demand: a vehicle rejoining from a
/// hover has to pick up the trajectory's speed, and a hard blend is flown metres behind.
const BLEND_ACC_SHARE: f64 = 0.8;
/// Window searched for the nearest trajectory time when rejoining (trajectory seconds).
pub(super) const REJOIN_WINDOW_S: f64 = 60.0;
/// The feed-forward learns from reports at most this old (vehicle s) …
const FF_FIX_AGE_S: f64 = 0.3;
/// … and takes the thrust axis of an attitude report this close to the position's.
const FF_ATTITUDE_AGE_S: f64 = 0.2;

/// Where a blend starts from.
#[derive(Debug, Clone)]
pub(super) enum Anchor {
    Point(TrajSample),
    Plan { traj: SharedTrajectory, t: f64 },
}

#[derive(Debug, Clone)]
pub(super) struct Blend {
    pub from: Anchor,
    pub start_v: f64,
    pub dur: f64,
}

impl Blend {
    /// The blended sample `elapsed` blend seconds in, towards `target` (the plan's sample,
    /// `ahead` plan seconds past the present plan time; `scale` applies the plan clock's pace
    /// to an anchor on a plan). `dur` is the blend's length on the clock the derivatives are
    /// taken on. The setpoint stream and the separation guard's prediction both sample here,
    /// so the guard predicts the path the vehicle is sent along.
    pub(super) fn sample(
        &self,
        target: &TrajSample,
        elapsed: f64,
        ahead: f64,
        scale: impl Fn(TrajSample) -> TrajSample,
        dur: f64,
    ) -> TrajSample {
        let from = match &self.from {
            Anchor::Point(p) => *p,
            Anchor::Plan { traj, t } => scale(traj.sample(t + ahead)),
        };
        traj::mix(&from, target, elapsed / self.dur, dur)
    }
}

/// What the setpoints describe.
#[derive(Debug, Clone)]
pub(super) enum Motion {
    Idle,
    Hold(TrajSample),
    Transit { tr: Transit, start_v: f64 },
    Follow { blend: Option<Blend> },
}

impl VehicleMachine {
    /// Changes the setpoint rate (HP_RATE_HZ), clamped to 2..100 Hz.
    pub fn set_rate_hz(&mut self, hz: f64) {
        if hz.is_finite() {
            self.cfg.rate_hz = hz.clamp(2.0, 100.0);
        }
    }

    /// Changes the cruise speed (HP_SPEED): the trajectory is re-timed smoothly (its time
    /// scale slews at a bounded rate) and transits use the new speed.
    pub fn set_cruise_speed(&mut self, speed: f64) {
        if !(speed.is_finite() && speed > 0.0) {
            return;
        }
        self.cruise = speed.min(self.cfg.max_speed);
        self.time_scale_target = self.retime_target();
    }

    fn retime_target(&self) -> f64 {
        let max = self.cfg.max_speed / self.plan_speed.max(1e-3);
        (self.cruise / self.plan_speed.max(1e-3)).clamp(0.1, max.max(0.1))
    }

    pub(super) fn swap_plan(&mut self, v: Option<f64>, plan: SharedTrajectory, plan_speed: f64) {
        let old = std::mem::replace(&mut self.plan, plan);
        let old_t = self.plan_t;
        // Where the old plan time falls in the new plan, if it is timed differently; an
        // endless patrol's plans last for ever (∞ / ∞), and are timed alike.
        let ratio = self.plan.duration() / old.duration();
        let ratio = if ratio.is_finite() && ratio > 0.0 {
            ratio
        } else {
            1.0
        };
        let here = old.sample(old_t).pos;
        let guess = old_t * ratio;
        let new_t = traj::nearest_time(self.plan.as_ref(), &here, guess, 30.0, 0.0);
        self.plan_t = if matches!(self.phase, Phase::Ready | Phase::Discovering) {
            self.sched_t = 0.0;
            0.0
        } else {
            new_t
        };
        self.plan_speed = plan_speed.max(1e-3);
        self.time_scale_target = self.retime_target();
        self.time_scale = self.time_scale.min(self.time_scale_target.max(0.1));
        if let (Phase::Patrol, Some(v)) = (self.phase, v) {
            let new = self.plan.sample(self.plan_t);
            let d = (new.pos - here).norm();
            let dvel = (new.vel - old.sample(old_t).vel).norm();
            self.motion = Motion::Follow {
                blend: Some(Blend {
                    from: Anchor::Plan {
                        traj: old,
                        t: old_t,
                    },
                    start_v: v,
                    dur: self.blend_duration(d, dvel).max(3.0),
                }),
            };
            self.notice(
                Severity::Info,
                format!("V{} plan replaced: blending {d:.1} m", self.cfg.sysid.0),
            );
        }
    }

    /// Long enough that closing `distance` adds at most a share of cruise speed, and that the
    /// blend's acceleration stays within a share of max_acc. Peaks of the quintic blend over T
    /// (`traj::mix`): 1.875·d/T on speed; 3.75·dvel/T from the change of velocity plus
    /// 5.77·d/T² from the distance on acceleration (the second bounded at half the share).
    pub(super) fn blend_duration(&self, distance: f64, dvel: f64) -> f64 {
        let extra = BLEND_SPEED_SHARE * self.cruise.max(0.1);
        let acc = BLEND_ACC_SHARE * self.cfg.max_acc.max(0.1);
        let by_speed = 1.875 * distance / extra;
        let by_acc = 3.75 * dvel / acc + (2.0 * 5.77 * distance / acc).sqrt();
        by_speed.max(by_acc).max(BLEND_MIN_S)
    }

    fn desired(&self, v: f64) -> Option<TrajSample> {
        self.desired_ahead(v, 0.0)
    }

    /// The setpoint `tau` vehicle seconds ahead of now on the plan (a blend included), the
    /// feed-forward's time advance; holds and transits are not advanced.
    pub(super) fn desired_ahead(&self, v: f64, tau: f64) -> Option<TrajSample> {
        match &self.motion {
            Motion::Idle => None,
            Motion::Hold(h) => Some(*h),
            Motion::Transit { tr, start_v } => {
                // At the guard's pace k (1 unless it slows the transit), as the patrol's.
                let (k, dk) = (self.guard.scale, self.guard.rate);
                let mut s = tr.sample(v - start_v);
                s.acc = s.acc * (k * k) + s.vel * dk;
                s.vel *= k;
                Some(s)
            }
            Motion::Follow { blend } => {
                // The plan clock runs at k = time scale c × guard pace q × the schedule's
                // pace g(σ), σ running at c·q; k's change (the guard's slew, g along the
                // schedule) adds dk/dt · v to the acceleration: dk/dt = c·(q̇·g + q·g'·c·q).
                let (g, dg) = self.warp_pace();
                let (c, q) = (self.time_scale, self.guard.scale);
                let k = c * q * g;
                let dk = c * (self.guard.rate * g + q * dg * c * q);
                let scale = |mut s: TrajSample| {
                    s.acc = s.acc * (k * k) + s.vel * dk;
                    s.vel *= k;
                    s
                };
                let ahead = k * tau;
                let target = scale(self.plan.sample(self.plan_t + ahead));
                Some(match blend {
                    None => target,
                    // On the guard's clock: its motion runs at k of the blend's.
                    Some(b) => b.sample(
                        &target,
                        v - b.start_v + self.guard.scale * tau,
                        ahead,
                        scale,
                        b.dur / self.guard.scale.max(1e-6),
                    ),
                })
            }
        }
    }

    /// The setpoint to send now, after the fence check on it (a setpoint outside is never
    /// sent: the vehicle holds instead).
    fn fenced_setpoint(&mut self, v: f64) -> Option<TrajSample> {
        let sp = self.desired(v)?;
        let barred = self.barred(&sp.pos);
        if barred.is_none() && sp.vel.iter().chain(sp.acc.iter()).all(|c| c.is_finite()) {
            return Some(sp);
        }
        let why = barred.unwrap_or_else(|| "outside geofence".into());
        let text = format!(
            "V{} refused setpoint {why} ({:.1}, {:.1}, {:.1})",
            self.cfg.sysid.0, sp.pos.x, sp.pos.y, sp.pos.z
        );
        self.notice(Severity::Warning, text);
        if matches!(self.motion, Motion::Hold(_)) {
            // A hold point is checked when chosen; this is the vehicle outside the fence.
            self.begin_ending(v, EndAction::Hold, &format!("hold point {why}"));
            return None;
        }
        let hold = self.hold_point(false);
        self.enter_hold(
            v,
            HoldReason::Geofence,
            hold,
            &format!("next setpoint {why}"),
        );
        self.desired(v).filter(|h| self.allowed(&h.pos))
    }

    pub(super) fn stream_setpoint(&mut self, v: f64) {
        let Some(mut sp) = self.fenced_setpoint(v) else {
            return;
        };
        // Tracking error above the bound for longer than the grace period: hold.
        let fix = self.ap.fresh_fix(v);
        let err = fix.map(|f| (f.enu - sp.pos).norm());
        if matches!(self.phase, Phase::Transit { .. } | Phase::Patrol) {
            if let Some(e) = self.safety.tracking_exceeded(v, err, &self.cfg.safety) {
                let hold = self.hold_point(true);
                let why = format!("tracking error {e:.1} m");
                self.enter_hold(v, HoldReason::TrackingError, hold, &why);
                match self.desired(v) {
                    Some(h) => sp = h,
                    None => return,
                }
            }
        }
        let (wire, ff) = self.compensated(v, &sp, fix);
        let Some(msg) = self.setpoint_message(&wire, v) else {
            return;
        };
        self.outputs.push(Output::Send(msg));
        if let Phase::PreStream { sent, first_v, .. } = &mut self.phase {
            *sent += 1;
            first_v.get_or_insert(v);
        }
        self.last_sp = Some(sp);
        // Pace on the nominal schedule, not on when this tick happened to run: a wake-up
        // late by the timer's granularity (1 ms wall is 10 ms of vehicle time at 10x)
        // must not lower the rate. The due time advances by whole periods to the latest
        // slot at or before now: missed slots are skipped, never sent in a burst.
        let period = 1.0 / self.cfg.rate_hz;
        self.last_sp_v = Some(match self.last_sp_v {
            Some(last) if v >= last => {
                last + ((v - last) / period + 1e-6).floor().max(1.0) * period
            }
            _ => v,
        });
        self.outputs.push(Output::Row(TrackRow {
            vehicle_time: v,
            plan_time: self.plan_t,
            state: self.state(),
            setpoint: sp,
            position: fix.map(|f| f.enu),
            velocity: fix.and_then(|f| f.vel),
            tracking_error: err,
            feedforward: ff,
        }));
    }

    /// HP_FF: sends the adaptive feed-forward's correction (on) or fades it out (off).
    pub fn set_feedforward(&mut self, on: bool) {
        self.ff.set_enabled(on);
    }

    /// Whether the feed-forward's correction is switched on (HP_FF).
    pub fn feedforward_on(&self) -> bool {
        self.ff.enabled()
    }

    /// What the adaptive feed-forward has learnt of this vehicle so far.
    pub fn feedforward(&self) -> Estimate {
        self.ff.estimate()
    }

    /// Feeds the feed-forward this tick's report and returns what goes on the wire for the
    /// plan's setpoint `sp`: sampled the learnt lag ahead, plus the learnt drag on its
    /// velocity, or `sp` itself when that would leave the geofence.
    ///
    /// It learns only while the vehicle steadily follows its plan (Patrol, no blend, the
    /// guard not slowing it, no re-timing, a fresh report), when its reports are the plan's
    /// tracking and nothing else; the correction stays on through blends and the guard's
    /// slowing (drag is physics, and the plan's velocity there is the one flown) and fades
    /// out in any other state and on stale telemetry.
    fn compensated(
        &mut self,
        v: f64,
        sp: &TrajSample,
        fix: Option<super::telemetry::Fix>,
    ) -> (TrajSample, FeedForwardRow) {
        let following = self.phase == Phase::Patrol && matches!(self.motion, Motion::Follow { .. });
        let steady = following
            && matches!(self.motion, Motion::Follow { blend: None })
            && self.guard.scale >= 1.0 - 1e-9
            && (self.time_scale - self.time_scale_target).abs() < 1e-9;
        let fresh = fix.filter(|f| v - f.vtime <= FF_FIX_AGE_S);
        // A stall of a tenth of a second is no reason to fade the correction; a report as
        // old as the safety monitor's limit is.
        let current = fix.is_some_and(|f| v - f.vtime <= super::telemetry::POSITION_FRESH_S);
        let obs = fresh.and_then(|f| {
            Some(Observation {
                t: f.vtime,
                pos: f.enu,
                vel: f.vel?,
                axis: self
                    .ap
                    .thrust_axis
                    .filter(|(_, t)| (f.vtime - t).abs() <= FF_ATTITUDE_AGE_S)
                    .map(|(a, _)| a),
            })
        });
        let gate = Gate {
            moving: matches!(self.phase, Phase::Transit { .. } | Phase::Patrol) && obs.is_some(),
            learn: steady && obs.is_some(),
            apply: following && current,
            drag: self.ap.flavour == Some(Flavour::Px4),
        };
        self.ff.step(v, gate, sp.vel, sp.pos, obs.as_ref());
        let a = self.ff.applied();
        let est = self.ff.estimate();
        let mut row = FeedForwardRow {
            drag: est.drag,
            lag: est.lag,
            ..FeedForwardRow::default()
        };
        if a == Applied::default() {
            return (*sp, row);
        }
        let mut wire = if a.advance > 0.0 {
            self.desired_ahead(v, a.advance).unwrap_or(*sp)
        } else {
            *sp
        };
        let drag = wire.vel * a.drag;
        wire.acc += drag * (DRAG_ACC_MAX / drag.norm().max(DRAG_ACC_MAX));
        wire.vel -= a.drift;
        let mut parts = wire
            .pos
            .iter()
            .chain(wire.vel.iter())
            .chain(wire.acc.iter());
        if !(self.allowed(&wire.pos) && parts.all(|c| c.is_finite())) {
            return (*sp, row);
        }
        row.advance = a.advance;
        row.acc = wire.acc - sp.acc;
        row.vel = wire.vel - sp.vel;
        (wire, row)
    }

    // Frame 6 (GLOBAL_RELATIVE_ALT_INT) is deprecated in favour of 3, but it is what
    // PX4/ArduPilot and MAVSDK use for SET_POSITION_TARGET_GLOBAL_INT.
    /// The SET_POSITION_TARGET_* this vehicle is sent for `sp` at vehicle time `v` (public for
    /// the benchmark of the hot path; `None` without a fix of the geographic origin).
    ///
    /// A global mission flies LOCAL_NED relative to the EKF origin on ArduPilot: ArduCopter's
    /// GLOBAL_INT handler keeps position and velocity but drops the acceleration feed-forward
    /// (GCS_MAVLink_Copter.cpp, `handle_message_set_position_target_global_int` →
    /// `set_destination_posvel`), its LOCAL_NED handler keeps all three. PX4 converts both
    /// through the same local reference with all three, so it gets GLOBAL_INT.
    #[allow(deprecated)]
    pub fn setpoint_message(&self, sp: &TrajSample, v: f64) -> Option<MavMessage> {
        let vel = frames::enu_to_ned(&sp.vel);
        let acc = frames::enu_to_ned(&sp.acc);
        let yaw = frames::yaw_enu_to_ned(sp.yaw) as f32;
        let time_boot_ms = (v * 1000.0).clamp(0.0, f64::from(u32::MAX)) as u32;
        let mask = mav::PositionTargetTypemask::POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE;
        let local = |p: Vector3<f64>| {
            MavMessage::SET_POSITION_TARGET_LOCAL_NED(mav::SET_POSITION_TARGET_LOCAL_NED_DATA {
                time_boot_ms,
                x: p.x as f32,
                y: p.y as f32,
                z: p.z as f32,
                vx: vel.x as f32,
                vy: vel.y as f32,
                vz: vel.z as f32,
                afx: acc.x as f32,
                afy: acc.y as f32,
                afz: acc.z as f32,
                yaw,
                yaw_rate: 0.0,
                type_mask: mask,
                target_system: self.cfg.sysid.0,
                target_component: AUTOPILOT_COMPONENT.0,
                coordinate_frame: mav::MavFrame::MAV_FRAME_LOCAL_NED,
            })
        };
        let origin = match self.cfg.origin {
            Origin::Local => return Some(local(frames::enu_to_ned(&(sp.pos - self.cfg.home_enu)))),
            Origin::Global(origin) => origin,
        };
        let home_alt = self.ap.home_alt_amsl?;
        let g = frames::enu_to_geodetic(&origin, &sp.pos);
        if let (Some(Flavour::ArduPilot), Some(ekf)) = (self.ap.flavour, self.ap.ekf_origin) {
            return Some(local(frames::enu_to_ned(&frames::geodetic_to_enu(
                &ekf, &g,
            ))));
        }
        Some(MavMessage::SET_POSITION_TARGET_GLOBAL_INT(
            mav::SET_POSITION_TARGET_GLOBAL_INT_DATA {
                time_boot_ms,
                lat_int: (g.lat_deg * 1e7).round() as i32,
                lon_int: (g.lon_deg * 1e7).round() as i32,
                alt: (g.alt_m - home_alt) as f32,
                vx: vel.x as f32,
                vy: vel.y as f32,
                vz: vel.z as f32,
                afx: acc.x as f32,
                afy: acc.y as f32,
                afz: acc.z as f32,
                yaw,
                yaw_rate: 0.0,
                type_mask: mask,
                target_system: self.cfg.sysid.0,
                target_component: AUTOPILOT_COMPONENT.0,
                coordinate_frame: mav::MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            },
        ))
    }
}
