//! The separation guard: keeps this vehicle clear of its neighbours in flight, without a
//! coordinator.
//!
//! Each neighbour is known by its own reported position and velocity (GLOBAL_POSITION_INT,
//! tracked by the fleet) and, for the mission's other vehicles, by its plan. Over a short
//! horizon the guard predicts the closest approach between this vehicle — following its own
//! trajectory at a candidate speed — and every neighbour: from its reported state (constant
//! velocity) and, where the neighbour's position matches a point of its plan, along that plan;
//! the closer of the two counts. If it falls below `min_separation` plus a margin for the
//! reported positions' error (larger for a stale track), the vehicle that gives way slows
//! along its own trajectory, down to a hold on it, and speeds up again once clear: the plan
//! clock only ever runs slower, so nothing jumps.
//!
//! Who gives way: the vehicle of lower priority (the higher rank number; the system id by
//! default), and any vehicle facing a neighbour that cannot move out of the way (one that
//! is not moving, or one that is not of the mission).

use super::frames::{self, GeoPoint};
use super::traj::{self, SharedTrajectory};
use super::{Origin, Severity, SystemId, VehicleMachine};
use nalgebra::Vector3;

/// Prediction step over the horizon (s).
const STEP_S: f64 = 0.1;
/// Candidate speeds along the own trajectory, fastest first (share of the plan's pace).
const SCALES: [f64; 6] = [1.0, 0.75, 0.5, 0.3, 0.15, 0.0];
/// A neighbour slower than this is treated as unable to give way (m/s).
const STILL_MPS: f64 = 0.3;
/// A neighbour whose plan point is farther than this from its reported position is not
/// following its plan: only its reported state predicts it (m).
const ON_PLAN_M: f64 = 2.0;
/// Extra clearance before speeding up again (hysteresis, m).
const RESUME_HYSTERESIS_M: f64 = 0.5;
/// How fast the guard may slow the plan clock, and speed it up again (per vehicle second).
/// 0.5/s stops a vehicle from full pace in 2 s; the added deceleration is 0.5 × speed.
const SLOW_SLEW: f64 = 0.5;
const RESUME_SLEW: f64 = 0.25;
/// Assumed worst speed of a neighbour whose track has gone stale (m/s): its uncertainty
/// grows with this times the extra age.
const STALE_SPEED_MPS: f64 = 5.0;
/// Cap on the stale margin (m): beyond it the neighbour is anywhere nearby anyway.
const STALE_MARGIN_MAX_M: f64 = 20.0;

/// The guard's settings (mission `[safety]` and the daemon's flags).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GuardConfig {
    /// Whether the guard acts (off: it still predicts, but never slows the vehicle).
    pub enabled: bool,
    /// Prediction horizon (s).
    pub horizon_s: f64,
    /// The mission's `min_separation` (m).
    pub min_separation: f64,
    /// Margin for the error of reported positions (m).
    pub margin: f64,
    /// A track older than this (vehicle s) is stale: its margin grows.
    pub stale_s: f64,
    /// This vehicle's rank: the higher rank gives way; equal ranks (the default, 0): the
    /// higher system id.
    pub rank: u32,
}

impl Default for GuardConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            horizon_s: 3.0,
            min_separation: 2.0,
            margin: 0.5,
            stale_s: 1.0,
            rank: 0,
        }
    }
}

/// What the fleet knows of one neighbour.
#[derive(Debug, Clone)]
pub struct Neighbour {
    /// Its system id.
    pub sysid: SystemId,
    /// Reported position, mission ENU (m).
    pub pos: Vector3<f64>,
    /// Reported velocity, ENU (m/s).
    pub vel: Vector3<f64>,
    /// Age of the report (vehicle s of the observing vehicle).
    pub age_s: f64,
    /// Its rank (as [`GuardConfig::rank`]), `None` for a system that is not of the mission.
    pub rank: Option<u32>,
    /// Its plan, for a vehicle of the mission.
    pub plan: Option<SharedTrajectory>,
}

/// The guard's state inside one machine.
#[derive(Debug, Clone)]
pub(super) struct Guard {
    /// Current pace of the plan clock the guard allows (0..1).
    pub scale: f64,
    /// The pace it slews to.
    pub target: f64,
    /// d scale / dt of the last step (for the acceleration feed-forward).
    pub rate: f64,
    /// The neighbour this vehicle gives way to, while it does.
    pub yielding_to: Option<SystemId>,
    /// Neighbours announced as coming close (the side that does not give way), until clear.
    pub warned: Vec<SystemId>,
}

impl Default for Guard {
    fn default() -> Self {
        Self {
            scale: 1.0,
            target: 1.0,
            rate: 0.0,
            yielding_to: None,
            warned: Vec::new(),
        }
    }
}

impl Guard {
    /// Slews the pace towards its target over `dv` vehicle seconds.
    pub fn step(&mut self, dv: f64) {
        if dv <= 0.0 {
            self.rate = 0.0;
            return;
        }
        let before = self.scale;
        let d = self.target - self.scale;
        let lim = if d < 0.0 { SLOW_SLEW } else { RESUME_SLEW } * dv;
        self.scale = (self.scale + d.clamp(-lim, lim)).clamp(0.0, 1.0);
        self.rate = (self.scale - before) / dv;
    }
}

/// One neighbour's predicted position τ seconds ahead: by its reported state, and along its
/// plan when it is on it (plan time `t_plan`).
struct Prediction<'a> {
    n: &'a Neighbour,
    plan_t: Option<f64>,
    clearance: f64,
}

impl Prediction<'_> {
    fn min_distance_to(&self, own: impl Fn(f64) -> Vector3<f64>, horizon: f64) -> (f64, f64) {
        let mut best = (f64::INFINITY, 0.0);
        let steps = (horizon / STEP_S).ceil().max(1.0) as usize;
        for i in 0..=steps {
            let tau = i as f64 * STEP_S;
            let me = own(tau);
            let cv = self.n.pos + self.n.vel * (self.n.age_s + tau);
            let mut d = (me - cv).norm();
            if let (Some(t), Some(p)) = (self.plan_t, &self.n.plan) {
                d = d.min((me - p.sample(t + self.n.age_s + tau).pos).norm());
            }
            if d < best.0 {
                best = (d, tau);
            }
        }
        best
    }
}

impl VehicleMachine {
    /// A neighbour's reported geodetic position in this vehicle's mission ENU: through the
    /// mission's origin (global missions) or this vehicle's home (local missions; `None`
    /// until HOME_POSITION arrived).
    pub fn place(&self, p: &GeoPoint) -> Option<Vector3<f64>> {
        let enu = match self.cfg.origin {
            Origin::Global(o) => frames::geodetic_to_enu(&o, p),
            Origin::Local => {
                let (home, home_enu) = self.home()?;
                home_enu + frames::geodetic_to_enu(&home, p)
            }
        };
        enu.iter().all(|c| c.is_finite()).then_some(enu)
    }

    /// This vehicle's guard rank (see [`GuardConfig::rank`]).
    pub fn guard_rank(&self) -> u32 {
        self.cfg.guard.rank
    }

    /// The plan the vehicle flies.
    pub fn plan(&self) -> &SharedTrajectory {
        &self.plan
    }

    /// Looks at the neighbours (call before [`VehicleMachine::tick`]): while patrolling,
    /// sets the pace the guard allows and announces encounters. Outside the patrol it
    /// lets the pace recover (a hold or transit has its own rules).
    pub fn observe_neighbours(&mut self, neighbours: &[Neighbour]) {
        if self.phase != super::machine::Phase::Patrol {
            self.guard.target = 1.0;
            self.guard.yielding_to = None;
            self.guard.warned.clear();
            return;
        }
        let g = self.cfg.guard;
        let me = self.cfg.sysid;
        let here = self.plan.sample(self.plan_t).pos;
        let pace = self.time_scale;
        let own_speed = self.plan.sample(self.plan_t).vel.norm() * pace;
        let mut worst: Option<(SystemId, f64, f64, f64)> = None; // (who, dist, tau, scale)
        let mut still_warned = Vec::new();
        let mut allowed = 1.0_f64;
        let (plan, t0, cur_target) = (self.plan.clone(), self.plan_t, self.guard.target);
        let at = |s: f64| {
            let plan = &plan;
            move |tau: f64| plan.sample(t0 + s * pace * tau).pos
        };
        for n in neighbours.iter().filter(|n| n.sysid != me) {
            let stale = (n.age_s - g.stale_s).max(0.0) * STALE_SPEED_MPS;
            let clearance = g.min_separation + g.margin + stale.min(STALE_MARGIN_MAX_M);
            // Broad phase: out of reach within the horizon whatever either does.
            let reach = (own_speed + n.vel.norm() + STALE_SPEED_MPS) * g.horizon_s;
            if (n.pos - here).norm() > reach + clearance + RESUME_HYSTERESIS_M {
                continue;
            }
            let plan_t = n.plan.as_ref().and_then(|p| {
                let t = traj::nearest_time(p.as_ref(), &n.pos, t0, 30.0);
                ((p.sample(t).pos - n.pos).norm() <= ON_PLAN_M).then_some(t)
            });
            let pred = Prediction {
                n,
                plan_t,
                clearance,
            };
            let gives_way = match n.rank {
                None => true,
                // Equal ranks: the higher system id gives way.
                Some(r) => (r, n.sysid) < (g.rank, me) || n.vel.norm() < STILL_MPS,
            };
            let (d1, tau1) = pred.min_distance_to(at(1.0), g.horizon_s);
            if !gives_way {
                if d1 < clearance {
                    still_warned.push(n.sysid);
                    if !self.guard.warned.contains(&n.sysid) {
                        let text = format!(
                            "V{} close to V{}: {d1:.1} m in {tau1:.1} s, V{} gives way",
                            me.0, n.sysid.0, n.sysid.0
                        );
                        self.notice(Severity::Warning, text);
                    }
                }
                continue;
            }
            // Speeding up again needs the hysteresis on top.
            let need = |s: f64| {
                if s > cur_target {
                    pred.clearance + RESUME_HYSTERESIS_M
                } else {
                    pred.clearance
                }
            };
            let mut chosen = 0.0;
            let mut seen = (d1, tau1);
            for s in SCALES {
                let (d, tau) = pred.min_distance_to(at(s), g.horizon_s);
                if s == 1.0 {
                    seen = (d, tau);
                }
                if d >= need(s) {
                    chosen = s;
                    break;
                }
            }
            if chosen < allowed {
                allowed = chosen;
                worst = Some((n.sysid, seen.0, seen.1, chosen));
            }
        }
        self.guard.warned = still_warned;
        self.apply_guard(allowed, worst, g.enabled);
    }

    fn apply_guard(
        &mut self,
        allowed: f64,
        worst: Option<(SystemId, f64, f64, f64)>,
        enabled: bool,
    ) {
        let me = self.cfg.sysid.0;
        match (worst, self.guard.yielding_to) {
            (Some((who, d, tau, s)), prev) if prev != Some(who) => {
                // STATUSTEXT carries 50 characters: terse.
                let act = if !enabled {
                    "guard off".to_string()
                } else if s == 0.0 {
                    "hold".to_string()
                } else {
                    format!("slow {:.0}%", s * 100.0)
                };
                let text = format!(
                    "V{me} gives way to V{}: {d:.1} m in {tau:.1} s, {act}",
                    who.0
                );
                self.notice(Severity::Warning, text);
                self.guard.yielding_to = Some(who);
            }
            (None, Some(who)) => {
                self.notice(
                    Severity::Info,
                    format!("V{me} clear of V{}: resuming", who.0),
                );
                self.guard.yielding_to = None;
            }
            _ => {}
        }
        self.guard.target = if enabled { allowed } else { 1.0 };
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slews_down_fast_and_up_slowly_and_never_jumps() {
        let mut g = Guard {
            target: 0.0,
            ..Guard::default()
        };
        g.step(1.0);
        assert!((g.scale - 0.5).abs() < 1e-12);
        assert!((g.rate + 0.5).abs() < 1e-12);
        g.step(2.0);
        assert_eq!(g.scale, 0.0);
        g.target = 1.0;
        g.step(1.0);
        assert!((g.scale - 0.25).abs() < 1e-12);
        g.step(0.0);
        assert_eq!(g.rate, 0.0);
    }
}
