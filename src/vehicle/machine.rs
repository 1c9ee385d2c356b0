//! The machine's phases (each carrying its own data) and its transitions.

use super::commands::CommandTracker;
use super::feedforward::FeedForward;
use super::guard::Guard;
use super::safety::SafetyMonitor;
use super::setpoint::{Anchor, Blend, Motion, BLEND_MAX_DISTANCE_M, REJOIN_WINDOW_S};
use super::telemetry::{Autopilot, StreamRequests};
use super::traj::{self, SharedTrajectory, TrajSample, Transit};
use super::{
    frames, EndAction, Flavour, HoldReason, ModeTarget, Output, Severity, State, VehicleClock,
    VehicleConfig, VehicleEvent,
};
use crate::keepout::Keepout;
use crate::mavio::SystemId;
use crate::timing::warp::Warp;
use nalgebra::Vector3;
use std::sync::Arc;
use std::time::Duration;

/// How long PX4 must see setpoints before it accepts OFFBOARD (vehicle seconds).
const PX4_PRESTREAM_S: f64 = 1.0;
/// Takeoff must be complete within this long after arming (vehicle seconds).
pub(super) const TAKEOFF_TIMEOUT_S: f64 = 60.0;
/// After handing a vehicle to LAND/RTL, wait this long (vehicle seconds) for the touchdown
/// before calling the end action done unconfirmed (an autopilot that never auto-disarms).
const TOUCHDOWN_TIMEOUT_S: f64 = 300.0;

/// How a start joins the trajectory.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Join {
    /// From the beginning of the plan (transit to its first point).
    Fresh,
    /// Near where we left it (nearest trajectory time, blend or transit).
    Resume,
}

/// A start that has to arm and take off first: its clock and attempts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Launch {
    /// Vehicle time of the start command (the readiness and arming deadline runs from it).
    pub since_v: f64,
    /// Arming requests sent so far.
    pub arms: u32,
    /// Earliest vehicle time of the next arming request (back-off after a refusal).
    pub next_arm_v: f64,
    /// PX4: the heartbeat has shown AUTO.TAKEOFF since the takeoff was sent.
    pub takeoff_mode_seen: bool,
    /// Takeoff requests sent so far (each one tracked and retried on its own).
    pub takeoffs: u32,
    /// A refused takeoff is asked for again at this vehicle time.
    pub next_takeoff_v: Option<f64>,
    /// PX4: the take-off target sent (NAV_TAKEOFF param 7, m AMSL).
    pub target_amsl: Option<f64>,
    /// PX4: vehicle time its take-off ended short of the target (AUTO.LOITER seen, climbing on).
    pub loiter_since_v: Option<f64>,
}

impl Launch {
    /// A launch starting at vehicle time `v`.
    pub fn new(v: f64) -> Self {
        Self {
            since_v: v,
            arms: 0,
            next_arm_v: v,
            takeoff_mode_seen: false,
            takeoffs: 0,
            next_takeoff_v: None,
            target_amsl: None,
            loiter_since_v: None,
        }
    }
}

/// An end action under way.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Ending {
    pub action: EndAction,
    /// The mode when the end began (a heartbeat still showing it is not a takeover).
    pub start_mode: Option<u32>,
    /// LAND/RTL: the autopilot shows the end mode; waiting for the touchdown.
    pub handed_back: bool,
    /// The autopilot accepted the end command (it is in its hands even before the mode
    /// shows).
    pub accepted: bool,
}

/// The machine's phase: [`State`] plus the data that only that state needs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Phase {
    Discovering,
    Ready,
    Preflight(Launch),
    Arming(Launch),
    TakingOff(Launch),
    PreStream {
        join: Join,
        sent: u32,
        first_v: Option<f64>,
    },
    ModeSwitch {
        join: Join,
    },
    /// `to_start`: a fresh synchronised start, held at the plan's first point until the
    /// fleet releases it (`Some(arrived)`).
    Transit {
        to_start: Option<bool>,
    },
    Patrol,
    Paused(HoldReason),
    PilotOverride,
    LinkLost {
        prior: State,
        back_wall: Option<Duration>,
    },
    Interrupted,
    Ending(Ending),
    Done,
    Failed,
}

impl Phase {
    /// The payload-light state.
    pub fn state(&self) -> State {
        match self {
            Self::Discovering => State::Discovering,
            Self::Ready => State::Ready,
            Self::Preflight(_) => State::Preflight,
            Self::Arming(_) => State::Arming,
            Self::TakingOff(_) => State::TakingOff,
            Self::PreStream { .. } => State::PreStream,
            Self::ModeSwitch { .. } => State::ModeSwitch,
            Self::Transit { .. } => State::Transit,
            Self::Patrol => State::Patrol,
            Self::Paused(r) => State::Paused(*r),
            Self::PilotOverride => State::PilotOverride,
            Self::LinkLost { .. } => State::LinkLost,
            Self::Interrupted => State::Interrupted,
            Self::Ending(e) => State::Ending(e.action),
            Self::Done => State::Done,
            Self::Failed => State::Failed,
        }
    }
}

/// The per-vehicle state machine. See the module documentation.
#[derive(Debug)]
pub struct VehicleMachine {
    pub(super) cfg: VehicleConfig,
    pub(super) plan: SharedTrajectory,
    pub(super) pending_plan: Option<(SharedTrajectory, f64)>,
    pub(super) plan_speed: f64,
    pub(super) cruise: f64,
    pub(super) phase: Phase,
    pub(super) ap: Autopilot,
    pub(super) clock: VehicleClock,
    pub(super) last_tick_v: Option<f64>,
    pub(super) state_since_v: f64,
    pub(super) plan_t: f64,
    /// The schedule clock σ (`timing::warp`): patrol seconds at the operator's and the
    /// guard's pace, from the plan's start. The plan time moves by W's change over it.
    pub(super) sched_t: f64,
    pub(super) time_scale: f64,
    pub(super) time_scale_target: f64,
    pub(super) motion: Motion,
    pub(super) last_sp: Option<TrajSample>,
    pub(super) last_sp_v: Option<f64>,
    pub(super) cmd: CommandTracker,
    pub(super) safety: SafetyMonitor,
    pub(super) streams: StreamRequests,
    /// Fleet-synchronised start: a fresh transit ends holding the plan's first point until
    /// [`VehicleMachine::release_start`] (the fleet's plans share one clock).
    pub(super) sync_start: bool,
    /// HP_START_TOW: the GPS time of week (s) at which the plan clock reads 0, for the next
    /// fresh start (`None`: start on arrival at the first point).
    pub(super) start_tow: Option<u32>,
    /// The common start of the fresh start under way, in vehicle time (latched at the start
    /// command from `start_tow` and the autopilot's GPS time).
    pub(super) common_start_v: Option<f64>,
    pub(super) guard: Guard,
    /// The fleet's chaotic schedule, if the mission has one: the pace the plan is read at.
    pub(super) warp: Option<Arc<Warp>>,
    /// Keep-outs in force (the mission's and those uploaded live): setpoints keep their
    /// margins, a reported position deep in one holds the vehicle.
    pub(super) keepouts: Arc<[Keepout]>,
    /// The adaptive feed-forward (drag and lag the autopilot leaves out).
    pub(super) ff: FeedForward,
    pub(super) outputs: Vec<Output>,
}

impl VehicleMachine {
    /// A machine for one vehicle flying `plan` (timed for `cfg.cruise_speed`).
    pub fn new(cfg: VehicleConfig, plan: SharedTrajectory) -> Self {
        let plan_speed = cfg.cruise_speed;
        let mut cfg = cfg;
        cfg.rate_hz = cfg.rate_hz.clamp(2.0, 100.0);
        let ff = FeedForward::new(cfg.sysid.0);
        Self {
            cruise: plan_speed,
            cfg,
            plan,
            pending_plan: None,
            plan_speed,
            phase: Phase::Discovering,
            ap: Autopilot::default(),
            clock: VehicleClock::new(),
            last_tick_v: None,
            state_since_v: 0.0,
            plan_t: 0.0,
            sched_t: 0.0,
            time_scale: 1.0,
            time_scale_target: 1.0,
            motion: Motion::Idle,
            last_sp: None,
            last_sp_v: None,
            cmd: CommandTracker::default(),
            safety: SafetyMonitor::default(),
            streams: StreamRequests::default(),
            sync_start: false,
            start_tow: None,
            common_start_v: None,
            guard: Guard::default(),
            warp: None,
            keepouts: Arc::from(Vec::new()),
            ff,
            outputs: Vec::new(),
        }
    }

    /// The vehicle's system id.
    pub fn sysid(&self) -> SystemId {
        self.cfg.sysid
    }

    /// The current state.
    pub fn state(&self) -> State {
        self.phase.state()
    }

    /// The autopilot flavour, once discovered.
    pub fn flavour(&self) -> Option<Flavour> {
        self.ap.flavour
    }

    /// Trajectory time (s) of the patrol.
    pub fn plan_time(&self) -> f64 {
        self.plan_t
    }

    /// Latest reported position in mission ENU.
    pub fn position(&self) -> Option<Vector3<f64>> {
        self.ap.fix.map(|f| f.enu)
    }

    /// Where the vehicle's home is, geodetic and in mission ENU (HOME_POSITION): the anchor
    /// the fleet places its neighbours' reported positions with.
    pub fn home(&self) -> Option<(frames::GeoPoint, Vector3<f64>)> {
        self.ap.home.map(|g| (g, self.cfg.home_enu))
    }

    /// The pace the separation guard allows the plan clock (1 = the plan's own; above 1
    /// while making up lost time).
    pub fn guard_pace(&self) -> f64 {
        self.guard.scale
    }

    /// Plan seconds lost to giving way and to link outages, not yet made up.
    pub fn behind_plan(&self) -> f64 {
        self.guard.behind
    }

    /// The keep-outs in force from now on (the fleet shares one set).
    pub fn set_keepouts(&mut self, zones: Arc<[Keepout]>) {
        self.keepouts = zones;
    }

    /// The keep-outs in force.
    pub fn keepouts(&self) -> &[Keepout] {
        &self.keepouts
    }

    /// The vehicle clock (for diagnostics and pacing).
    pub fn clock(&self) -> &VehicleClock {
        &self.clock
    }

    /// Takes the outputs produced so far.
    pub fn drain_outputs(&mut self) -> std::vec::Drain<'_, Output> {
        self.outputs.drain(..)
    }

    /// Wall time of the next setpoint or timer, for the driver's sleep. Timers (retries,
    /// link loss) are polled at least every 100 ms; a setpoint is due one period after the
    /// nominal time of the last one, converted to wall time at the clock's measured rate.
    pub fn next_wakeup(&self, wall: Duration) -> Duration {
        let idle = wall + Duration::from_millis(100);
        let streams = self.state().streams() || self.ending_holds();
        let (Some(v), Some(last)) = (self.clock.peek(wall), self.last_sp_v) else {
            return if streams { wall } else { idle };
        };
        if !streams {
            return idle;
        }
        let due_in_v = (last + 1.0 / self.cfg.rate_hz - v).max(0.0);
        let due_in_wall = due_in_v / self.clock.rate().max(1e-3);
        (wall + Duration::from_secs_f64(due_in_wall.min(0.1))).min(idle)
    }

    /// Makes fresh starts wait at the plan's first point for [`Self::release_start`], so
    /// that a fleet whose transits differ in length still starts its plans together (the
    /// separation check assumes one plan clock for the whole fleet).
    pub fn set_synchronized_start(&mut self, on: bool) {
        self.sync_start = on;
        if !on {
            if let Phase::Transit { to_start } = &mut self.phase {
                *to_start = None;
            }
        }
    }

    /// Whether a fresh start is on its way to the plan's first point (or not yet released).
    pub fn heading_to_start(&self) -> bool {
        matches!(self.phase, Phase::Transit { to_start: Some(_) })
    }

    /// Whether the vehicle holds at the plan's first point, waiting for the release.
    pub fn waiting_at_start(&self) -> bool {
        self.common_start_v.is_none()
            && matches!(
                self.phase,
                Phase::Transit {
                    to_start: Some(true)
                }
            )
    }

    /// Whether a start is under way and not yet on the trajectory (arming, taking off,
    /// pre-streaming, switching mode, or flying to the plan's first point): the fleet holds
    /// the synchronised release for it.
    pub fn starting(&self) -> bool {
        self.common_start_v.is_none()
            && matches!(
                self.phase,
                Phase::Preflight(_)
                    | Phase::Arming(_)
                    | Phase::TakingOff(_)
                    | Phase::PreStream { .. }
                    | Phase::ModeSwitch { .. }
                    | Phase::Transit {
                        to_start: Some(false)
                    }
            )
    }

    /// Releases a vehicle waiting at the plan's first point: the patrol starts now.
    pub fn release_start(&mut self, wall: Duration) {
        if !self.waiting_at_start() {
            return;
        }
        // The plan clock starts at the release, not at the last tick.
        let v = self.clock.now(wall);
        if let Some(v) = v {
            self.last_tick_v = Some(v);
        }
        let v = v.unwrap_or(self.state_since_v);
        self.begin_patrol(v, 0.0, "reached the trajectory");
    }

    /// Starts following the plan at plan time `plan_t`.
    pub(super) fn begin_patrol(&mut self, v: f64, plan_t: f64, why: &str) {
        self.motion = Motion::Follow { blend: None };
        self.safety.reset_tracking();
        self.plan_t = plan_t;
        self.common_start_v = None;
        self.set_phase(Phase::Patrol, v, why, Severity::Info);
        if let Some((p, speed)) = self.pending_plan.take() {
            self.swap_plan(Some(v), p, speed);
        }
    }

    /// A vehicle holding its first point for the common start (HP_START_TOW) starts its plan
    /// when the vehicle clock reaches it, with the plan clock reading exactly the time since
    /// (a tick is up to one setpoint period late); one that arrives late starts at once.
    pub(super) fn common_start(&mut self, v: f64) {
        let Some(t0) = self.common_start_v else {
            return;
        };
        let Phase::Transit {
            to_start: Some(true),
        } = self.phase
        else {
            return;
        };
        let since = v - t0;
        if since < 0.0 {
            return;
        }
        if since > 2.0 / self.cfg.rate_hz {
            let text = format!(
                "V{} late for the common start by {since:.1} s: starting now",
                self.cfg.sysid.0
            );
            self.notice(Severity::Warning, text);
            self.begin_patrol(v, 0.0, "reached the trajectory late");
        } else {
            self.begin_patrol(v, since, "common start");
        }
    }

    /// Advances timers and streams the next setpoint when it is due (call often).
    pub fn tick(&mut self, wall: Duration) {
        let Some(v) = self.clock.now(wall) else {
            // Nothing time-stamped yet: ArduPilot sends only heartbeats until asked, and a
            // request lost on the way would otherwise never be made again.
            self.retry_streams(wall);
            return;
        };
        let dv = self.last_tick_v.map_or(0.0, |last| (v - last).max(0.0));
        self.last_tick_v = Some(v);
        let dv = self.bridge_gap(v, dv);

        // Link loss: no heartbeat within the timeout, measured on the vehicle clock (the
        // heartbeat's age is wall time since it arrived, at the measured clock rate).
        if let Some(hb) = self.ap.last_hb_wall {
            let age_v = wall.saturating_sub(hb).as_secs_f64() * self.clock.rate();
            if !matches!(self.phase, Phase::Discovering | Phase::LinkLost { .. })
                && age_v > self.cfg.safety.link_timeout
            {
                self.enter_link_lost(v, wall);
                return;
            }
        }

        self.retry_streams(wall);
        self.run_timers(v);
        self.watch(v, wall);
        self.advance_plan(v, dv);

        if self.state().streams() || self.ending_holds() || self.braking(v) {
            let due = self
                .last_sp_v
                .is_none_or(|last| v - last >= 1.0 / self.cfg.rate_hz - 1e-9);
            if due {
                self.stream_setpoint(v);
            }
        }
    }

    // ----------------------------------------------------------------------------------
    // Transitions
    // ----------------------------------------------------------------------------------

    /// Enters `to` at vehicle time `v` and announces the change (nothing when only the
    /// phase's data changed).
    pub(super) fn set_phase(&mut self, to: Phase, v: f64, reason: &str, severity: Severity) {
        let from = self.state();
        self.phase = to;
        if from == to.state() {
            return;
        }
        self.state_since_v = v;
        let to = to.state();
        let id = self.cfg.sysid.0;
        match severity {
            Severity::Error => tracing::error!(vehicle = id, %from, %to, reason, "transition"),
            Severity::Warning => tracing::warn!(vehicle = id, %from, %to, reason, "transition"),
            Severity::Info => tracing::info!(vehicle = id, %from, %to, reason, "transition"),
        }
        self.outputs.push(Output::Event(VehicleEvent::Transition {
            from,
            to,
            reason: reason.to_string(),
            severity,
        }));
    }

    pub(super) fn notice(&mut self, severity: Severity, text: String) {
        tracing::info!(vehicle = self.cfg.sysid.0, ?severity, %text, "notice");
        self.outputs
            .push(Output::Event(VehicleEvent::Notice { severity, text }));
    }

    /// Stops commanding at once: someone else has the vehicle.
    pub(super) fn taken_over(&mut self, v: f64, why: &str) {
        self.motion = Motion::Idle;
        self.cmd.clear();
        self.set_phase(Phase::PilotOverride, v, why, Severity::Warning);
    }

    /// Gives up a start or an end action: nothing more is sent.
    pub(super) fn fail(&mut self, v: f64, why: &str) {
        self.motion = Motion::Idle;
        self.cmd.clear();
        self.set_phase(Phase::Failed, v, why, Severity::Error);
    }

    pub(super) fn current_yaw(&self) -> f64 {
        self.ap
            .heading_enu
            .or(self.last_sp.map(|s| s.yaw))
            .unwrap_or_else(|| self.plan.sample(self.plan_t).yaw)
    }

    /// The point to hold: the vehicle's position when it is inside the fence (so it brakes
    /// where it is), else the last setpoint sent (inside by construction).
    pub(super) fn hold_point(&self, prefer_vehicle: bool) -> Option<TrajSample> {
        let yaw = self
            .last_sp
            .map(|s| s.yaw)
            .unwrap_or_else(|| self.current_yaw());
        let vehicle = self
            .ap
            .fix
            .filter(|f| self.allowed(&f.enu))
            .map(|f| TrajSample::hold(f.enu, yaw));
        let last = self.last_sp.map(|s| TrajSample::hold(s.pos, s.yaw));
        if prefer_vehicle {
            vehicle.or(last)
        } else {
            last.or(vehicle)
        }
    }

    pub(super) fn enter_hold(
        &mut self,
        v: f64,
        reason: HoldReason,
        hold: Option<TrajSample>,
        why: &str,
    ) {
        match hold {
            Some(h) => {
                self.motion = Motion::Hold(h);
                self.safety.reset_tracking();
                // The hold goes out now, not a period later (the clock may be stalled).
                self.last_sp_v = None;
                let sev = if reason == HoldReason::Commanded {
                    Severity::Info
                } else {
                    Severity::Warning
                };
                self.set_phase(Phase::Paused(reason), v, why, sev);
            }
            None => {
                // Nothing safe to hold in OFFBOARD/GUIDED: hand over to the autopilot's hold.
                self.begin_ending(v, EndAction::Hold, "no hold point inside the geofence");
            }
        }
    }

    /// Starts streaming towards the trajectory from a fresh fix inside the fence.
    pub(super) fn begin_start(&mut self, v: f64, join: Join) -> Result<(), super::CommandError> {
        use super::CommandError as E;
        let id = self.cfg.sysid.0;
        let fix = self.ap.fresh_fix(v).ok_or(E::NotReady(id, self.state()))?;
        if !self.allowed(&fix.enu) {
            return Err(E::OutsideGeofence(id));
        }
        self.motion = Motion::Hold(TrajSample::hold(fix.enu, self.current_yaw()));
        self.last_sp_v = None;
        self.safety.reset_breach();
        let phase = Phase::PreStream {
            join,
            sent: 0,
            first_v: None,
        };
        self.set_phase(phase, v, "start", Severity::Info);
        Ok(())
    }

    pub(super) fn begin_ending(&mut self, v: f64, action: EndAction, why: &str) {
        // Keep holding in OFFBOARD/GUIDED until the autopilot confirms the new mode.
        if self.state().streams() {
            if let Some(h) = self.hold_point(false) {
                self.motion = Motion::Hold(h);
            }
        } else {
            self.motion = Motion::Idle;
        }
        let ending = Ending {
            action,
            start_mode: self.ap.mode,
            handed_back: false,
            accepted: false,
        };
        self.set_phase(Phase::Ending(ending), v, why, Severity::Info);
        self.send_end_action(v, action);
    }

    /// Whether hold setpoints still go out while ending (the autopilot has not left our
    /// control mode yet).
    pub(super) fn ending_holds(&self) -> bool {
        matches!(self.phase, Phase::Ending(_))
            && matches!(self.motion, Motion::Hold(_))
            && self.ap.in_control()
    }

    pub(super) fn join_trajectory(&mut self, v: f64, join: Join, why: &str) {
        let from = self
            .ap
            .fresh_fix(v)
            .filter(|f| self.allowed(&f.enu))
            .map(|f| TrajSample::hold(f.enu, self.current_yaw()))
            .or(match &self.motion {
                Motion::Hold(h) => Some(*h),
                _ => self.last_sp,
            });
        let Some(from) = from else {
            self.begin_ending(v, EndAction::Hold, "no position to join from");
            return;
        };
        let common = self.common_start_v.is_some();
        let to_start = ((self.sync_start || common) && join == Join::Fresh).then_some(false);
        let t_star = match join {
            Join::Fresh => {
                self.sched_t = 0.0;
                0.0
            }
            Join::Resume => {
                let (plan, t0) = (self.plan.as_ref(), self.plan_t);
                traj::nearest_time(
                    plan,
                    &from.pos,
                    t0,
                    REJOIN_WINDOW_S,
                    traj::TIME_COST_M_PER_S,
                )
            }
        };
        self.plan_t = t_star;
        // The plan clock restarts here: time spent away (a link outage, over which the vehicle
        // clock may have jumped) must not be added on the next tick.
        self.last_tick_v = Some(v);
        self.time_scale = self.time_scale_target.clamp(0.1, 1.0);
        self.safety.reset_tracking();
        let target = self.plan.sample(t_star);
        let d = (target.pos - from.pos).norm();
        if join == Join::Fresh || d > BLEND_MAX_DISTANCE_M {
            let tr = Transit::new(from, target, self.cruise, self.cfg.max_acc, 1.0);
            self.motion = Motion::Transit { tr, start_v: v };
            let why = format!("{why}: transit {d:.1} m");
            self.set_phase(Phase::Transit { to_start }, v, &why, Severity::Info);
        } else {
            self.motion = Motion::Follow {
                blend: Some(Blend {
                    from: Anchor::Point(from),
                    start_v: v,
                    dur: self.blend_duration(d, (target.vel - from.vel).norm()),
                }),
            };
            let why = format!("{why}: rejoin at t={t_star:.1} s, blend {d:.1} m");
            self.set_phase(Phase::Patrol, v, &why, Severity::Info);
        }
        // The first setpoint of the join goes out now.
        self.last_sp_v = None;
    }

    // ----------------------------------------------------------------------------------
    // Timers
    // ----------------------------------------------------------------------------------

    fn run_timers(&mut self, v: f64) {
        match self.phase {
            Phase::PreStream {
                join,
                sent,
                first_v: Some(first),
            } => {
                let needed = match self.ap.flavour {
                    Some(Flavour::Px4) => PX4_PRESTREAM_S,
                    _ => 0.0,
                };
                // Measured from the first setpoint actually sent, in vehicle time.
                let enough = f64::from(sent) >= needed * self.cfg.rate_hz;
                if v - first >= needed && enough {
                    let phase = Phase::ModeSwitch { join };
                    self.set_phase(phase, v, "setpoints streaming", Severity::Info);
                    if self.ap.in_control() {
                        self.join_trajectory(v, join, "already in control mode");
                    } else {
                        self.send_set_mode(ModeTarget::Control, v);
                    }
                }
            }
            Phase::Ending(e) if e.handed_back && v - self.state_since_v > TOUCHDOWN_TIMEOUT_S => {
                let why = "no touchdown seen (still armed): done unconfirmed";
                self.set_phase(Phase::Done, v, why, Severity::Warning);
            }
            Phase::Preflight(l) => self.preflight(v, l),
            Phase::TakingOff(l) if l.next_takeoff_v.is_some_and(|t| v >= t) => {
                self.retry_takeoff(v, l)
            }
            Phase::TakingOff(_) if v - self.state_since_v > TAKEOFF_TIMEOUT_S => {
                let alt = self.ap.fix.map_or(f64::NAN, |f| f.rel_alt);
                let want = self.cfg.safety.takeoff_alt.unwrap_or(0.0);
                let why = format!(
                    "takeoff not complete after {TAKEOFF_TIMEOUT_S:.0} s (at {alt:.1} of {want:.1} m): left to the autopilot"
                );
                self.fail(v, &why);
            }
            _ => {}
        }
        self.retry_commands(v);
    }

    /// Replaces the plan (re-planned with a new scale or yaw mode, timed for `plan_speed`).
    /// While patrolling the vehicle blends from the old plan to the new one over a few
    /// seconds; during a transit or an ongoing blend the swap waits until it finishes.
    pub fn replace_plan(&mut self, wall: Duration, plan: SharedTrajectory, plan_speed: f64) {
        let v = self.clock.now(wall);
        let blending = matches!(self.motion, Motion::Follow { blend: Some(_) });
        if matches!(self.phase, Phase::Transit { .. }) || (self.phase == Phase::Patrol && blending)
        {
            self.pending_plan = Some((plan, plan_speed));
            return;
        }
        self.swap_plan(v, plan, plan_speed);
    }
}
