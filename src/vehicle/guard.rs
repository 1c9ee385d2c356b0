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
//! along its own trajectory, down to a hold on it, and speeds up again once clear: the pace
//! changes, the path never, so nothing jumps.
//!
//! Time lost that way is made up: the plans were checked for separation on one clock, and
//! give-ways that only ever slow a vehicle add up over a long patrol (on the tower, under
//! load, three plan clocks drifted 5 s apart in 690 s and the vehicles then gave way to each
//! other for good). Once clear, a vehicle behind runs its plan clock up to [`CATCH_UP`]
//! faster, within the mission's max_speed and max_accel, until it is back on time; the
//! faster pace is a candidate the guard checks like any other.
//!
//! Who gives way: the vehicle of lower priority (the mission's `priority`, then the higher
//! system id), always — a fixed rule both sides agree on without talking, whatever they
//! measure. And also, as on a road, the vehicle that runs into the other: one whose own
//! motion closes the distance to a neighbour that is not closing in on it (ahead of it on the
//! same way, slower or stopped), whatever the priorities. Every vehicle gives way to a
//! system that is not of the mission (it follows no plan and no rule). "Its own motion" is
//! its present pace, so a vehicle the guard has stopped closes in on nobody moving; towards
//! a neighbour standing still (predicted standing still, not along its plan) it is the
//! plan's pace, so a vehicle slowed for it keeps giving way instead of creeping on. And a
//! vehicle that would come within the clearance of a neighbour even where that one stands
//! gives way too, whatever the priorities: the other, slowing along its path, cannot keep
//! them apart (head-on). The guard acts in a transit as in the patrol. A vehicle already
//! closer than the clearance is not held where moving on does not bring it closer (the
//! encounter is behind it). Announcements are per encounter, not per tick.

use super::frames::{self, GeoPoint};
use super::setpoint::Blend;
use super::traj::{self, SharedTrajectory};
use super::{Origin, Severity, SystemId, VehicleMachine};
use nalgebra::Vector3;
use std::cmp::Reverse;

/// Prediction step over the horizon (s).
const STEP_S: f64 = 0.1;
/// Candidate speeds along the own trajectory, fastest first (share of the plan's pace).
const SCALES: [f64; 6] = [1.0, 0.75, 0.5, 0.3, 0.15, 0.0];
/// Moving on is allowed when it keeps the distance within this of the present one (m).
const NOT_CLOSER_M: f64 = 0.05;
/// A speed towards the other above this is closing in (m/s).
const CLOSING_MPS: f64 = 0.2;
/// A neighbour slower than this is predicted standing still, not along its plan (m/s).
const STILL_MPS: f64 = 0.3;
/// An encounter is over once it has been clear this long (vehicle s): one announcement per
/// encounter, however the decision flickers at its edges.
const ANNOUNCE_CLEAR_S: f64 = 1.0;
/// A neighbour whose plan point is farther than this from its reported position is not
/// following its plan: only its reported state predicts it (m).
const ON_PLAN_M: f64 = 2.0;
/// Extra clearance before speeding up again (hysteresis, m).
const RESUME_HYSTERESIS_M: f64 = 0.5;
/// How fast the guard may slow the plan clock, and speed it up again (per vehicle second).
/// 0.5/s stops a vehicle from full pace in 2 s; the added deceleration is 0.5 × speed.
const SLOW_SLEW: f64 = 0.5;
const RESUME_SLEW: f64 = 0.25;
/// How much faster than its plan a vehicle behind it may run to make the time up.
pub(super) const CATCH_UP: f64 = 0.1;
/// Behind by less than this (plan s) is on time.
const ON_TIME_S: f64 = 0.05;
/// Behind by more than this (plan s) is announced when the catching up begins.
const ANNOUNCE_BEHIND_S: f64 = 1.0;
/// How far ahead along the plan the catch-up pace is checked against the limits (s).
const CATCH_UP_LOOKAHEAD_S: f64 = 3.0;

/// Assumed worst speed of a neighbour whose track has gone stale (m/s): its uncertainty
/// grows with this times the extra age.
const STALE_SPEED_MPS: f64 = 5.0;
/// Cap on the stale margin (m): beyond it the neighbour is anywhere nearby anyway.
const STALE_MARGIN_MAX_M: f64 = 20.0;
/// The fastest change of speed (m/s per s) the fleet's broad phase allows either vehicle of a
/// pair between two of its looks (see [`VehicleMachine::guard_reach`]): twice a multirotor's
/// usual acceleration limit (ArduCopter's WPNAV_ACCEL 2.5 m/s², PX4's MPC_ACC_HOR_MAX 5).
pub const SPEED_CHANGE_MPS2: f64 = 10.0;
/// How long a neighbour's present acceleration is predicted to last (s): a transit's or a
/// blend's speeding up takes a second or two.
const ACC_LASTS_S: f64 = 1.5;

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
    /// This vehicle's priority (mission `[[vehicle]] priority`): the lower priority gives
    /// way; equal priorities (the default, 0): the higher system id.
    pub priority: u8,
}

impl Default for GuardConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            horizon_s: 3.0,
            min_separation: 2.0,
            // GPS-grade positions of two vehicles, each good to ~0.1 m RTK to ~1 m plain:
            // the missions' own planned approaches (check's closest approach, typically
            // min_separation + 0.5 m) must not trip the guard.
            margin: 0.25,
            stale_s: 1.0,
            priority: 0,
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
    /// Its acceleration as estimated from its reports, ENU (m/s²; zero when unknown).
    pub acc: Vector3<f64>,
    /// Age of the report (vehicle s of the observing vehicle).
    pub age_s: f64,
    /// Its priority (as [`GuardConfig::priority`]), `None` for a system that is not of the
    /// mission.
    pub priority: Option<u8>,
    /// Its plan, for a vehicle of the mission.
    pub plan: Option<SharedTrajectory>,
}

/// One vehicle's guard as the fleet's broad phase sees it (from
/// [`VehicleMachine::guard_reach`]).
#[derive(Debug, Clone, Copy)]
pub struct GuardReach {
    guard: GuardConfig,
    own_speed: f64,
    lead_s: f64,
}

impl GuardReach {
    /// How far (m) a neighbour reported at `other_speed`, its report `age_s` old (the
    /// vehicle's s), can be and still come within the guard's look at some moment of the
    /// next `lead_s`: the look's own distance as its report ages meanwhile, plus what the two
    /// can close in that time, if neither changes its speed faster than
    /// [`SPEED_CHANGE_MPS2`]. Farther ones the broad phase leaves out until it looks again.
    pub fn of(&self, other_speed: f64, age_s: f64) -> f64 {
        let g = &self.guard;
        let dv = 2.0 * SPEED_CHANGE_MPS2 * self.lead_s;
        let closing = self.own_speed + other_speed + dv;
        let stale =
            ((age_s + self.lead_s - g.stale_s).max(0.0) * STALE_SPEED_MPS).min(STALE_MARGIN_MAX_M);
        (closing + STALE_SPEED_MPS) * g.horizon_s
            + closing * self.lead_s
            + g.min_separation
            + g.margin
            + stale
            + RESUME_HYSTERESIS_M
    }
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
    /// Since when (vehicle s) nothing needed giving way to, while `yielding_to` is set.
    pub clear_since: Option<f64>,
    /// Neighbours announced as coming close (the side that does not give way), with when
    /// they last were.
    pub warned: Vec<(SystemId, f64)>,
    /// Plan seconds lost to giving way (and to link outages) and not yet made up.
    pub behind: f64,
    /// Whether the catching up has been announced (until back on time).
    pub catching_up: bool,
}

impl Default for Guard {
    fn default() -> Self {
        Self {
            scale: 1.0,
            target: 1.0,
            rate: 0.0,
            yielding_to: None,
            clear_since: None,
            warned: Vec::new(),
            behind: 0.0,
            catching_up: false,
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
        self.scale = (self.scale + d.clamp(-lim, lim)).clamp(0.0, 1.0 + CATCH_UP);
        self.rate = (self.scale - before) / dv;
    }
}

/// One neighbour's predicted position τ seconds ahead: by its reported state (with its
/// acceleration too, when `speeding_up` counts), and along its plan when it is on it (plan
/// time `t_plan`).
struct Prediction<'a> {
    n: &'a Neighbour,
    plan_t: Option<f64>,
    /// Plan seconds per second along the neighbour's plan: the fleet's schedule pace (one
    /// for every vehicle of the mission, `timing::warp`), 1 on the bounce.
    plan_pace: f64,
    clearance: f64,
    speeding_up: bool,
}

impl Prediction<'_> {
    fn min_distance_to(&self, own: impl Fn(f64) -> Vector3<f64>, horizon: f64) -> (f64, f64) {
        let mut best = (f64::INFINITY, 0.0);
        let steps = (horizon / STEP_S).ceil().max(1.0) as usize;
        for i in 0..=steps {
            let tau = i as f64 * STEP_S;
            let me = own(tau);
            let t = self.n.age_s + tau;
            let cv = self.n.pos + self.n.vel * t;
            let mut d = (me - cv).norm();
            // A neighbour speeding up (a transit starting, a rejoin) is farther along than
            // its velocity says; its acceleration is taken to last ACC_LASTS_S.
            if self.speeding_up {
                let ta = t.min(ACC_LASTS_S);
                let ca = cv + self.n.acc * (ta * (0.5 * ta + (t - ta)));
                d = d.min((me - ca).norm());
            }
            if let (Some(t), Some(p)) = (self.plan_t, &self.n.plan) {
                let ahead = (self.n.age_s + tau) * self.plan_pace;
                d = d.min((me - p.sample(t + ahead).pos).norm());
            }
            if d < best.0 {
                best = (d, tau);
            }
        }
        best
    }
}

/// The vehicle's own path ahead, at a share `s` of its pace: what its setpoints will be.
enum OwnPath {
    /// The plan, through a blend while one runs (a rejoin or a replaced plan: the blend
    /// starts from where the vehicle was, and `elapsed` blend seconds of it have gone).
    Plan {
        plan: SharedTrajectory,
        t0: f64,
        pace: f64,
        blend: Option<(Blend, f64)>,
    },
    Transit {
        tr: traj::Transit,
        elapsed: f64,
    },
}

impl OwnPath {
    /// Where the vehicle is sent `tau` s ahead at `s` of its pace (velocity at full pace).
    fn sample(&self, s: f64, tau: f64) -> traj::TrajSample {
        match self {
            Self::Plan {
                plan,
                t0,
                pace,
                blend,
            } => {
                let ahead = s * pace * tau;
                let scale = |mut x: traj::TrajSample| {
                    x.vel *= *pace;
                    x
                };
                let target = scale(plan.sample(t0 + ahead));
                match blend {
                    // A blend runs at the guard's pace too (plan_clock.rs `advance_plan`).
                    Some((b, elapsed)) => b.sample(&target, elapsed + s * tau, ahead, scale, b.dur),
                    None => target,
                }
            }
            Self::Transit { tr, elapsed } => tr.sample(elapsed + s * tau),
        }
    }

    /// Its velocity now at full pace: the plan's, also in a blend (a blend from rest has none
    /// yet, but that is the way it is about to go).
    fn velocity(&self) -> Vector3<f64> {
        match self {
            Self::Plan { plan, t0, pace, .. } => plan.sample(*t0).vel * *pace,
            Self::Transit { tr, elapsed } => tr.sample(*elapsed).vel,
        }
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

    /// This vehicle's guard priority (see [`GuardConfig::priority`]).
    pub fn guard_priority(&self) -> u8 {
        self.cfg.guard.priority
    }

    /// The plan the vehicle flies.
    pub fn plan(&self) -> &SharedTrajectory {
        &self.plan
    }

    /// The speed of the path the guard predicts this vehicle by (m/s; 0 when it has none):
    /// what the fleet's broad phase bounds its reach with.
    pub fn guard_speed(&self) -> f64 {
        let now = self.last_tick_v.unwrap_or(self.state_since_v);
        self.own_path(now).map_or(0.0, |p| p.velocity().norm())
    }

    /// What the fleet's broad phase needs of this guard to bound, for the next `lead_s`
    /// vehicle seconds, which neighbours its look (the distance check that opens
    /// [`Self::observe_neighbours`]'s loop) can let through; `own_speed` is the vehicle's
    /// reported speed (its path's counts too). See [`GuardReach::of`].
    pub fn guard_reach(&self, own_speed: f64, lead_s: f64) -> GuardReach {
        GuardReach {
            guard: self.cfg.guard,
            own_speed: self.guard_speed().max(own_speed),
            lead_s: lead_s.max(0.0),
        }
    }

    /// Whether [`Self::own_path`] is `Some`, without building it (a clone of the plan and
    /// of a running blend). Its match must stay that of `own_path`: `observe_neighbours`
    /// checks that the two agree in debug builds, so every test tick checks it.
    fn has_own_path(&self) -> bool {
        use super::machine::Phase;
        use super::setpoint::Motion;
        match (&self.phase, &self.motion) {
            (Phase::Patrol, _) => true,
            (Phase::Transit { to_start }, Motion::Transit { .. }) => *to_start != Some(true),
            _ => false,
        }
    }

    /// Where the vehicle is going: along its plan while it patrols, along its transit while
    /// it flies one (`None` otherwise: held, or waiting at the plan's start).
    fn own_path(&self, now: f64) -> Option<OwnPath> {
        use super::machine::Phase;
        use super::setpoint::Motion;
        match (&self.phase, &self.motion) {
            (Phase::Patrol, motion) => Some(OwnPath::Plan {
                plan: self.plan.clone(),
                t0: self.plan_t,
                pace: self.time_scale * self.warp_pace().0,
                blend: match motion {
                    Motion::Follow { blend: Some(b) } => {
                        Some((b.clone(), (now - b.start_v).max(0.0)))
                    }
                    _ => None,
                },
            }),
            (Phase::Transit { to_start }, Motion::Transit { tr, start_v })
                if *to_start != Some(true) =>
            {
                Some(OwnPath::Transit {
                    tr: *tr,
                    elapsed: (now - start_v).max(0.0),
                })
            }
            _ => None,
        }
    }

    /// Looks at the neighbours (call before [`VehicleMachine::tick`]): while patrolling or in
    /// transit, sets the pace the guard allows and announces encounters. Otherwise it lets
    /// the pace recover (a hold has its own rules).
    pub fn observe_neighbours(&mut self, neighbours: &[Neighbour]) {
        let now = self.last_tick_v.unwrap_or(self.state_since_v);
        let g = self.cfg.guard;
        let me = self.cfg.sysid;
        if !self.has_own_path() {
            self.guard.target = 1.0;
            self.guard.yielding_to = None;
            self.guard.clear_since = None;
            self.guard.warned.clear();
            return;
        }
        debug_assert!(
            self.own_path(now).is_some(),
            "has_own_path and own_path disagree"
        );
        if neighbours.iter().all(|n| n.sysid == me) {
            // No one to look at (what the loop below makes of none, without building or
            // sampling the own path: most ticks of a fleet flown on one plan clock).
            let catch_up = self.catch_up_pace();
            self.apply_guard(now, catch_up, None, g.enabled);
            return;
        }
        let Some(own) = self.own_path(now) else {
            return;
        };
        // Where the vehicle is, not where it is sent: the tracking lag (tenths of a metre)
        // is of the size of the margin. Its future is its path's motion from there. "Its
        // path" is the blend while one runs: a blend starts from the vehicle at rest while
        // its plan point runs on, metres ahead, and the plan shifted by that lag is not where
        // it goes (on the tower at 50 % loss the prediction missed a held neighbour by 2.5 m
        // that the blend then flew into at 4 m/s, 0.97 m).
        let planned = own.sample(1.0, 0.0).pos;
        let here = self.ap.fresh_fix(now).map_or(planned, |f| f.enu);
        let lag = here - planned;
        let plan_vel = own.velocity();
        let own_vel = plan_vel * self.guard.scale;
        let own_speed = plan_vel.norm();
        let mut worst: Option<(SystemId, f64, f64, f64)> = None; // (who, dist, tau, scale)
        let catch_up = self.catch_up_pace();
        let mut allowed = catch_up;
        let (t0, cur_target) = (self.plan_t, self.guard.target);
        let schedule_pace = self.warp_pace().0;
        let at = |s: f64| {
            let own = &own;
            move |tau: f64| own.sample(s, tau).pos + lag
        };
        for n in neighbours.iter().filter(|n| n.sysid != me) {
            let stale = (n.age_s - g.stale_s).max(0.0) * STALE_SPEED_MPS;
            let clearance = g.min_separation + g.margin + stale.min(STALE_MARGIN_MAX_M);
            // Broad phase: out of reach within the horizon whatever either does.
            let reach = (own_speed + n.vel.norm() + STALE_SPEED_MPS) * g.horizon_s;
            if (n.pos - here).norm() > reach + clearance + RESUME_HYSTERESIS_M {
                continue;
            }
            let moving = n.vel.norm() >= STILL_MPS;
            let plan_t = n.plan.as_ref().filter(|_| moving).and_then(|p| {
                // Its clock is unknown (own plan time is a guess): distance alone.
                let t = traj::nearest_time(p.as_ref(), &n.pos, t0, 30.0, 0.0);
                ((p.sample(t).pos - n.pos).norm() <= ON_PLAN_M).then_some(t)
            });
            // Who gives way by rank: the lower priority, or any vehicle to a system not of the
            // mission (equal priorities: the higher system id).
            let outranked = match n.priority {
                None => true,
                Some(p) => (p, Reverse(n.sysid)) > (g.priority, Reverse(me)),
            };
            // A neighbour's acceleration counts only towards one that outranks this vehicle:
            // carried on for 1.5 s, the accelerations of transits starting together made three
            // vehicles give way to each other and hold in Transit for good. Among ranks one
            // always goes first.
            let pred = Prediction {
                n,
                plan_t,
                plan_pace: schedule_pace,
                clearance,
                speeding_up: outranked,
            };
            let to_n = (n.pos - here)
                .try_normalize(1e-6)
                .unwrap_or_else(Vector3::zeros);
            // Against a neighbour standing still (one that cannot give way: held, landed,
            // hovering) the own motion is the plan's, not the pace the guard has slowed it
            // to: slowed below the closing speed, it would stop giving way and creep on (it
            // drove into such a neighbour).
            let my_motion = if moving { own_vel } else { plan_vel };
            let me_closing = my_motion.dot(&to_n) > CLOSING_MPS;
            let n_closing = -n.vel.dot(&to_n) > CLOSING_MPS;
            // The other can only slow along its own path: if this vehicle would run into it
            // even where it stands now, its giving way cannot keep them apart, and this one
            // gives way too, whatever the priorities (as the stand-on vessel must once the
            // give-way one alone cannot avoid it: COLREGs rule 17 b). Head-on on the tower,
            // the one of higher priority kept its pace into one that had stopped for it.
            // It then gives way to where the other will have stopped.
            let standing = Neighbour {
                sysid: n.sysid,
                pos: n.pos,
                vel: Vector3::zeros(),
                acc: Vector3::zeros(),
                age_s: n.age_s,
                priority: n.priority,
                plan: None,
            };
            let at_rest = Prediction {
                n: &standing,
                plan_t: None,
                plan_pace: 1.0,
                clearance,
                speeding_up: false,
            };
            let blocked = me_closing && at_rest.min_distance_to(at(1.0), g.horizon_s).0 < clearance;
            let gives_way = blocked || outranked || (me_closing && !n_closing);
            let (d1, tau1) = pred.min_distance_to(at(1.0), g.horizon_s);
            tracing::debug!(
                vehicle = me.0,
                t = now,
                plan_t = t0,
                scale = self.guard.scale,
                lag = lag.norm(),
                neighbour = n.sysid.0,
                dist = (n.pos - here).norm(),
                d1,
                tau1,
                age = n.age_s,
                gives_way,
                me_closing,
                n_closing,
                "guard look"
            );
            if !gives_way {
                if d1 < clearance {
                    let known = self.guard.warned.iter_mut().find(|(id, _)| *id == n.sysid);
                    match known {
                        Some((_, last)) => *last = now,
                        None => {
                            self.guard.warned.push((n.sysid, now));
                            let text = format!(
                                "V{} close to V{}: {d1:.1} m in {tau1:.1} s, V{} gives way",
                                me.0, n.sysid.0, n.sysid.0
                            );
                            self.notice(Severity::Warning, text);
                        }
                    }
                }
                continue;
            }
            let pred = if blocked { at_rest } else { pred };
            // Speeding up again needs the hysteresis on top.
            let need = |s: f64| {
                if s > cur_target {
                    pred.clearance + RESUME_HYSTERESIS_M
                } else {
                    pred.clearance
                }
            };
            let d_now = pred.min_distance_to(at(0.0), 0.0).0;
            // The fastest pace that keeps the clearance; failing that, the one that keeps the
            // most (a hold for a vehicle in the way, full pace for one coming from behind).
            let mut chosen = None;
            let mut best = (f64::NEG_INFINITY, 0.0);
            for s in std::iter::once(catch_up).filter(|&s| s > 1.0).chain(SCALES) {
                let (d, _) = pred.min_distance_to(at(s), g.horizon_s);
                if d >= need(s) || d >= d_now - NOT_CLOSER_M {
                    chosen = Some(s);
                    break;
                }
                if d > best.0 + NOT_CLOSER_M {
                    best = (d, s);
                }
            }
            let chosen = chosen.unwrap_or(best.1);
            allowed = allowed.min(chosen);
            // Not catching up is no giving way.
            if chosen < 1.0 && worst.is_none_or(|w| chosen < w.3) {
                worst = Some((n.sysid, d1, tau1, chosen));
            }
        }
        self.apply_guard(now, allowed, worst, g.enabled);
    }

    fn apply_guard(
        &mut self,
        now: f64,
        allowed: f64,
        worst: Option<(SystemId, f64, f64, f64)>,
        enabled: bool,
    ) {
        self.guard
            .warned
            .retain(|(_, last)| now - *last < ANNOUNCE_CLEAR_S);
        let me = self.cfg.sysid.0;
        if worst.is_some() {
            self.guard.clear_since = None;
        }
        match (worst, self.guard.yielding_to) {
            (Some((who, d, tau, s)), None) => {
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
                let since = *self.guard.clear_since.get_or_insert(now);
                if now - since >= ANNOUNCE_CLEAR_S {
                    self.notice(
                        Severity::Info,
                        format!("V{me} clear of V{}: resuming", who.0),
                    );
                    self.guard.yielding_to = None;
                    self.guard.clear_since = None;
                }
            }
            _ => {}
        }
        self.guard.target = if enabled { allowed } else { 1.0 };
        self.announce_catch_up();
    }

    /// The pace that makes up lost plan time: up to [`CATCH_UP`] faster than the plan while
    /// following it unblended, as far as max_speed and max_accel allow over the next
    /// seconds of it; the plan's own pace when on time.
    fn catch_up_pace(&self) -> f64 {
        use super::machine::Phase;
        use super::setpoint::Motion;
        let following =
            self.phase == Phase::Patrol && matches!(self.motion, Motion::Follow { blend: None });
        if !following || self.guard.behind < ON_TIME_S {
            return 1.0;
        }
        // The plan read ahead the way the schedule moves along it (back when g < 0).
        let k = self.time_scale * self.warp_pace().0;
        let steps = (CATCH_UP_LOOKAHEAD_S / 0.25) as usize;
        let (mut vel, mut acc) = (0.0_f64, 0.0_f64);
        for i in 0..=steps {
            let s = self.plan.sample(self.plan_t + i as f64 * 0.25 * k);
            vel = vel.max(s.vel.norm() * k.abs());
            acc = acc.max(s.acc.norm() * k * k);
        }
        let by_speed = self.cfg.max_speed / vel.max(1e-6);
        let by_acc = (self.cfg.max_acc / acc.max(1e-6)).sqrt();
        (1.0 + CATCH_UP).min(by_speed).min(by_acc).max(1.0)
    }

    /// One notice when a vehicle starts making up lost time, one when it is on time again.
    fn announce_catch_up(&mut self) {
        let me = self.cfg.sysid.0;
        let behind = self.guard.behind;
        if !self.guard.catching_up && behind > ANNOUNCE_BEHIND_S && self.guard.target > 1.0 {
            self.guard.catching_up = true;
            let text = format!("V{me} {behind:.1} s behind plan: catching up");
            self.notice(Severity::Info, text);
        } else if self.guard.catching_up && behind < ON_TIME_S {
            self.guard.catching_up = false;
            self.notice(Severity::Info, format!("V{me} on plan time again"));
        }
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
