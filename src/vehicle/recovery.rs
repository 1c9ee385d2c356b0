//! When the autopilot or its telemetry goes away and comes back: the link lost and restored,
//! a gap in the telemetry shorter than the link timeout, and a reboot of the autopilot.
//!
//! The rule is the same for each: stop commanding what we can no longer see, and when it is
//! back, rejoin from where the vehicle *is* (never from where the plan clock ran on to), or
//! wait for an explicit start when the autopilot is no longer in our hands.

use super::machine::{Join, Launch, Phase};
use super::safety::{SafetyMonitor, LINK_LOSSES_MAX, LINK_LOSS_WINDOW_S};
use super::setpoint::Motion;
use super::telemetry::{Autopilot, POSITION_FRESH_S};
use super::traj::TrajSample;
use super::{Flavour, HoldReason, ModeTarget, Severity, State, VehicleMachine};
use std::time::Duration;

/// A step of the vehicle clock this long (vehicle s) between two ticks is a telemetry gap:
/// the clock stood still at its newest stamp (a short cut, a stalled link) and then jumped.
/// Setpoint ticks are 10–500 ms apart; the clock runs at most 0.3 s past its newest stamp.
pub(super) const CLOCK_GAP_S: f64 = 0.75;
/// How long (vehicle s) the stop of a lost link is streamed.
pub(super) const BRAKE_S: f64 = 1.0;

impl VehicleMachine {
    /// Feeds a telemetry stamp to the vehicle clock; a clock that went back is a reboot, or,
    /// going back again and again, two autopilots.
    pub(super) fn stamp(&mut self, wall: Duration, time_boot_ms: u32) {
        if self.clock.observe(wall, time_boot_ms) {
            if self.clock.interleaved(wall) {
                self.on_two_autopilots(wall);
            } else {
                self.on_reboot(wall);
            }
        }
    }

    /// Two autopilots send as this system id (their boot clocks interleave): every command
    /// and setpoint reaches both and nothing tells whose telemetry is whose. Nothing more is
    /// commanded, and a start is refused while it lasts.
    fn on_two_autopilots(&mut self, wall: Duration) {
        let v = self.clock.now(wall).unwrap_or(0.0);
        self.motion = Motion::Idle;
        self.cmd.clear();
        self.common_start_v = None;
        let why = format!("two autopilots answer as system {}", self.cfg.sysid.0);
        self.set_phase(Phase::Failed, v, &why, Severity::Error);
    }

    /// The autopilot restarted (its boot clock went back): everything the machine knew of it
    /// in the old boot's time is void. A vehicle that was ours is not commanded again until an
    /// explicit start; a discovered one is discovered again (readiness, home, positions).
    fn on_reboot(&mut self, wall: Duration) {
        let v = self.clock.now(wall).unwrap_or(0.0);
        let prior = self.state();
        // What the heartbeat says (flavour, mode, armed) is current; the rest is re-learned.
        self.ap = Autopilot {
            flavour: self.ap.flavour,
            armed: self.ap.armed,
            mode: self.ap.mode,
            last_hb_wall: self.ap.last_hb_wall,
            ..Autopilot::default()
        };
        self.safety = SafetyMonitor::default();
        self.motion = Motion::Idle;
        self.cmd.clear();
        self.common_start_v = None;
        self.last_tick_v = None;
        self.last_sp_v = None;
        self.state_since_v = v;
        // ArduPilot forgets every stream rate it was asked for.
        self.request_streams(wall);
        let why = "autopilot rebooted";
        match prior {
            State::Discovering => {}
            State::Ready => self.set_phase(Phase::Discovering, v, why, Severity::Warning),
            State::Done | State::Failed => {
                self.notice(Severity::Warning, format!("V{} {why}", self.cfg.sysid.0));
            }
            _ => {
                let why = "autopilot rebooted: send start";
                self.set_phase(Phase::Interrupted, v, why, Severity::Warning);
            }
        }
    }

    /// The vehicle clock stepped `dv` since the last tick. Over a telemetry gap the vehicle
    /// held (or drifted on from) the last setpoint while the plan clock would have jumped
    /// ahead by the gap: a patrol rejoins from the vehicle's position, as after a lost link,
    /// and a transit resumes where it paused. Returns the step the plan may advance by.
    pub(super) fn bridge_gap(&mut self, v: f64, dv: f64) -> f64 {
        if dv <= CLOCK_GAP_S {
            return dv;
        }
        match (&self.phase, &mut self.motion) {
            (Phase::Patrol, Motion::Follow { .. }) => {
                let why = format!("telemetry gap of {dv:.1} s");
                self.notice(Severity::Warning, format!("V{} {why}", self.cfg.sysid.0));
                self.rejoin_behind(v, dv, &why);
            }
            // A transit still under way resumes where it paused.
            (Phase::Transit { .. }, Motion::Transit { tr, start_v })
                if v - dv - *start_v < tr.dur =>
            {
                *start_v += dv;
            }
            _ => {}
        }
        0.0
    }

    /// Rejoins the patrol from where the vehicle is after `away` vehicle s over which its
    /// plan clock stood still (a telemetry gap, a lost link). The fleet's plans ran on, so
    /// the rejoin is behind theirs: that time is made up as the guard's is (guard.rs,
    /// `CATCH_UP`), or the plan clocks drift apart, gap after gap.
    fn rejoin_behind(&mut self, v: f64, away: f64, why: &str) {
        let on_time = self.plan_t + away.max(0.0) * self.time_scale;
        self.join_trajectory(v, Join::Resume, why);
        let behind = self.guard.behind + on_time - self.plan_t;
        self.guard.behind = if behind.is_finite() {
            behind.max(0.0)
        } else {
            0.0
        };
    }

    /// Whether the stop of a lost link is still being streamed (see
    /// [`VehicleMachine::enter_link_lost`]).
    pub(super) fn braking(&self, v: f64) -> bool {
        matches!(self.phase, Phase::LinkLost { .. })
            && matches!(self.motion, Motion::Hold(_))
            && v - self.state_since_v < BRAKE_S
    }

    /// Whether the autopilot's mode is one our takeoff puts it in (ArduPilot climbs in
    /// GUIDED; PX4 in AUTO.TAKEOFF, then holds in AUTO.LOITER).
    fn taking_off_for_us(&self) -> bool {
        self.ap.in_control()
            || self.ap.is_mode(ModeTarget::Takeoff)
            || (self.ap.flavour == Some(Flavour::Px4) && self.ap.is_mode(ModeTarget::Hold))
    }

    /// No heartbeat for `link_timeout`: stop commanding. The autopilot would fly our last
    /// target on (ArduPilot keeps a moving one for GUID_TIMEOUT, 3 s; PX4 until
    /// COM_OF_LOSS_T), so a vehicle in flight whose positions still arrive (a link that is
    /// lossy rather than cut) is first sent a stop where it is, for [`BRAKE_S`]. Over a cut
    /// link (no position for a second of wall time) nothing more is sent.
    pub(super) fn enter_link_lost(&mut self, v: f64, wall: Duration) {
        let prior = self.state();
        let flying = matches!(prior, State::Transit | State::Patrol | State::Paused(_));
        if flying {
            self.safety.link_lost(v);
        }
        let held = matches!(prior, State::Paused(_)) && matches!(self.motion, Motion::Hold(_));
        if !held {
            let yaw = self.current_yaw();
            let rate = self.clock.rate();
            let live = self
                .ap
                .fresh_fix(v)
                .filter(|f| wall.saturating_sub(f.wall).as_secs_f64() * rate <= POSITION_FRESH_S);
            self.motion = match live {
                Some(f) if flying && self.allowed(&f.enu) => {
                    Motion::Hold(TrajSample::hold(f.enu, yaw))
                }
                _ => Motion::Idle,
            };
        }
        if matches!(self.motion, Motion::Hold(_)) {
            self.last_sp_v = None;
        }
        self.cmd.clear();
        let t = self.cfg.safety.link_timeout;
        let phase = Phase::LinkLost {
            prior,
            back_wall: None,
        };
        let why = format!("no heartbeat for {t:.1} s");
        self.set_phase(phase, v, &why, Severity::Warning);
    }

    pub(super) fn on_link_restored(&mut self, v: f64, prior: State) {
        let in_control = self.ap.in_control();
        match prior {
            State::Transit | State::Patrol | State::Paused(_) if in_control && self.ap.armed => {
                let losses = self.safety.link_losses(v);
                if let State::Paused(reason) = prior {
                    let hold = self.hold_point(true);
                    self.enter_hold(v, reason, hold, "link back: holding again");
                } else if losses >= LINK_LOSSES_MAX {
                    // A link that keeps dropping cannot carry the patrol: each rejoin starts
                    // the separation guard over. Hold for an operator.
                    let hold = self.hold_point(true);
                    let why = format!("link lost {losses} times in {LINK_LOSS_WINDOW_S:.0} s");
                    self.enter_hold(v, HoldReason::Link, hold, &why);
                } else {
                    self.rejoin_behind(v, v - self.state_since_v, "link back");
                }
            }
            State::Transit | State::Patrol | State::Paused(_) => {
                self.set_phase(
                    Phase::Interrupted,
                    v,
                    "link back, vehicle left OFFBOARD/GUIDED: send start to resume",
                    Severity::Warning,
                );
            }
            // The takeoff we asked for went on without us: the start goes on with it.
            State::TakingOff if self.ap.armed && self.taking_off_for_us() => {
                // PX4 shows its takeoff in the mode (ArduPilot's is GUIDED, which says nothing).
                let px4_took_off = self.ap.flavour == Some(Flavour::Px4)
                    && (self.ap.is_mode(ModeTarget::Takeoff) || self.ap.is_mode(ModeTarget::Hold));
                let l = Launch {
                    takeoffs: 1,
                    takeoff_mode_seen: px4_took_off,
                    ..Launch::new(v)
                };
                let why = "link back: the takeoff goes on";
                self.set_phase(Phase::TakingOff(l), v, why, Severity::Info);
                self.takeoff_progress(v, l);
                // Still on the ground: the takeoff may have been lost with the link (and an
                // armed ArduCopter disarms by itself 10 s after arming without one).
                if matches!(self.phase, Phase::TakingOff(_)) && !self.climbing() {
                    self.send_takeoff(v, l);
                }
            }
            State::Preflight
            | State::PreStream
            | State::ModeSwitch
            | State::Arming
            | State::TakingOff => {
                let why = "link back: start aborted, send start again";
                self.set_phase(Phase::Ready, v, why, Severity::Warning);
            }
            // An end action the autopilot was already flying is left to it.
            State::Ending(_) if !self.ap.in_control() => {
                let why = "link back: the end action is the autopilot's";
                self.set_phase(Phase::Done, v, why, Severity::Info);
            }
            State::Ending(action) => self.begin_ending(v, action, "link back: ending again"),
            State::PilotOverride => {
                self.set_phase(Phase::PilotOverride, v, "link back", Severity::Info)
            }
            State::Interrupted => {
                self.set_phase(Phase::Interrupted, v, "link back", Severity::Info)
            }
            State::Done => self.set_phase(Phase::Done, v, "link back", Severity::Info),
            State::Failed => self.set_phase(Phase::Failed, v, "link back", Severity::Info),
            State::Discovering | State::Ready | State::LinkLost => {
                self.set_phase(Phase::Ready, v, "link back", Severity::Info)
            }
        }
    }
}
