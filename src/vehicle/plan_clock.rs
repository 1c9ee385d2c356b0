//! The plan clock: how plan time runs while the vehicle patrols (at the operator's time
//! scale, the separation guard's pace and the fleet's schedule, `timing::warp`), and how a
//! transit's clock runs.

use std::sync::Arc;

use super::machine::Phase;
use super::setpoint::{Anchor, Blend, Motion};
use super::VehicleMachine;
use crate::timing::warp::Warp;

/// How fast the trajectory time scale may change (per vehicle second).
const TIME_SCALE_SLEW: f64 = 0.2;

impl VehicleMachine {
    /// Reads the plan at the fleet's chaotic pace (every vehicle of the fleet is given the
    /// same; `None`: the plan's own pace).
    pub fn set_warp(&mut self, warp: Option<Arc<Warp>>) {
        self.warp = warp;
    }

    /// The schedule's pace g = dW/dσ at the present schedule time and its derivative d g / d σ.
    pub(super) fn warp_pace(&self) -> (f64, f64) {
        self.warp
            .as_ref()
            .map_or((1.0, 0.0), |w| w.pace(self.sched_t))
    }

    /// Schedule time σ of the patrol (plan time on the bounce).
    pub fn schedule_time(&self) -> f64 {
        self.sched_t
    }

    /// Advances the trajectory clock while following it, and ends transits that arrived.
    pub(super) fn advance_plan(&mut self, v: f64, dv: f64) {
        if self.phase == Phase::Patrol {
            if let Motion::Follow { blend } = &mut self.motion {
                let step = TIME_SCALE_SLEW * dv;
                self.time_scale += (self.time_scale_target - self.time_scale).clamp(-step, step);
                self.guard.step(dv);
                // The schedule clock runs at the operator's and the guard's pace; the plan
                // time by W's change over that step (the step itself on the bounce).
                let pace = self.time_scale;
                let step = dv * pace * self.guard.scale;
                let adv = match &self.warp {
                    Some(w) => w.plan_time(self.sched_t + step) - w.plan_time(self.sched_t),
                    None => step,
                };
                self.sched_t += step;
                self.plan_t += adv;
                // What the guard's pace lost against the schedule (or made up, above 1).
                let lost = dv * pace * (1.0 - self.guard.scale);
                self.guard.behind = (self.guard.behind + lost).max(0.0);
                if let Some(Blend {
                    from: Anchor::Plan { t, .. },
                    ..
                }) = blend
                {
                    *t += adv;
                }
                if let Some(b) = blend {
                    // The blend runs at the guard's pace too: a held vehicle stays held.
                    b.start_v += dv * (1.0 - self.guard.scale);
                    if v - b.start_v >= b.dur {
                        *blend = None;
                    }
                }
            }
            if matches!(self.motion, Motion::Follow { blend: None }) {
                if let Some((p, speed)) = self.pending_plan.take() {
                    self.swap_plan(Some(v), p, speed);
                }
            }
            if self.plan_t >= self.plan.duration() {
                let action = self.cfg.safety.end_action;
                self.begin_ending(v, action, "end of plan");
            }
        }
        let Phase::Transit { to_start } = self.phase else {
            return;
        };
        if to_start != Some(true) && matches!(self.motion, Motion::Transit { .. }) {
            // The separation guard slows a transit as it slows the patrol: its clock runs
            // at the guard's pace.
            self.guard.step(dv);
            let k = self.guard.scale;
            if let Motion::Transit { start_v, .. } = &mut self.motion {
                *start_v += dv * (1.0 - k);
            }
        }
        let Motion::Transit { tr, start_v } = &self.motion else {
            return;
        };
        if v - start_v < tr.dur {
            return;
        }
        if to_start.is_some() {
            // Hold the plan's first point (the transit's clamped end) until released.
            self.phase = Phase::Transit {
                to_start: Some(true),
            };
            // Checked after the plan clock's advance above: it starts counting from here.
            self.common_start(v);
        } else {
            let t = self.plan_t;
            self.begin_patrol(v, t, "reached the trajectory");
        }
    }
}
