//! Operator commands, and the commands the machine sends the autopilot: tracked until
//! acknowledged and confirmed, retried when the refusal is transient, given up when it is not.

use super::gps_time;
use super::machine::{Ending, Join, Launch, Phase};
use super::setpoint::Motion;
use super::telemetry::{end_mode, POSITION_FRESH_S};
use super::{
    CommandError, EndAction, Flavour, MavMessage, ModeTarget, Severity, State, SystemId,
    VehicleCommand, VehicleMachine, AUTOPILOT_COMPONENT,
};
use mavlink::dialects::ardupilotmega as mav;
use mavlink::Message as _;
use std::time::Duration;

/// Command retry period and attempts (vehicle seconds).
const COMMAND_RETRY_S: f64 = 1.0;
const COMMAND_ATTEMPTS: u32 = 5;
/// A start that has to arm gives up when the autopilot is still not armable this long after
/// the start (vehicle seconds; ArduCopter SITL needs ~24–41 s from boot, PX4 SIH ~35 s).
pub(super) const START_DEADLINE_S: f64 = 120.0;
/// Back-off between refused arming attempts: doubles from the first, up to the last.
const ARM_BACKOFF_FIRST_S: f64 = 2.0;
const ARM_BACKOFF_MAX_S: f64 = 10.0;
/// A takeoff refused on the ground is asked for again after this long (vehicle s), up to
/// this many requests in all.
const TAKEOFF_RETRY_S: f64 = 2.0;
const TAKEOFF_ATTEMPTS: u32 = 3;
/// Above this (m over home) a takeoff is under way.
const TAKEOFF_UNDER_WAY_M: f64 = 0.5;
/// A take-off counts as reached this close below its target (PX4: in m AMSL).
const TAKEOFF_REACHED_M: f64 = 0.2;
/// PX4 ends AUTO.TAKEOFF NAV_MC_ALT_RAD (0.8 m) short and climbs on to the target in
/// AUTO.LOITER, slowly at the end (real SITL: within 0.2 m 5-15 s later); the start waits for
/// that at most this long, then goes on from wherever the vehicle is.
const PX4_TAKEOFF_SETTLE_S: f64 = 15.0;

/// What a tracked command is for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Purpose {
    SetMode(ModeTarget),
    Arm,
    Takeoff,
    Land,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Pending {
    pub purpose: Purpose,
    pub command: mav::MavCmd,
    pub params: [f32; 7],
    pub sent_v: f64,
    pub attempts: u32,
    pub acked: bool,
}

/// The one command in flight to the autopilot (the machine never has two).
#[derive(Debug, Clone, Default)]
pub(super) struct CommandTracker {
    pub pending: Option<Pending>,
}

impl CommandTracker {
    pub fn clear(&mut self) {
        self.pending = None;
    }

    fn purpose(&self) -> Option<Purpose> {
        self.pending.map(|p| p.purpose)
    }
}

/// Whether a refusal may pass by itself (retry) or is final (give up at once).
fn transient(result: mav::MavResult) -> bool {
    matches!(result, mav::MavResult::MAV_RESULT_TEMPORARILY_REJECTED)
}

/// A command that moves the vehicle, sent to it by another system: a takeover.
pub fn moves_vehicle(msg: &MavMessage) -> bool {
    match msg {
        MavMessage::SET_POSITION_TARGET_LOCAL_NED(_)
        | MavMessage::SET_POSITION_TARGET_GLOBAL_INT(_)
        | MavMessage::SET_ATTITUDE_TARGET(_) => true,
        MavMessage::COMMAND_LONG(c) => moving_command(c.command),
        MavMessage::COMMAND_INT(c) => moving_command(c.command),
        // A guided "fly here" (MAVProxy, Mission Planner): an item with current = 2.
        MavMessage::MISSION_ITEM_INT(m) => m.current == 2,
        #[allow(deprecated)]
        MavMessage::MISSION_ITEM(m) => m.current == 2,
        _ => false,
    }
}

/// Commands that move a vehicle without changing its mode (a mode change shows in the
/// heartbeat, which is the autopilot's own word for it).
fn moving_command(c: mav::MavCmd) -> bool {
    use mav::MavCmd as C;
    matches!(
        c,
        C::MAV_CMD_DO_REPOSITION
            | C::MAV_CMD_NAV_WAYPOINT
            | C::MAV_CMD_DO_CHANGE_SPEED
            | C::MAV_CMD_CONDITION_YAW
    )
}

/// How a takeover command is named in the transition's reason.
fn describe(msg: &MavMessage) -> String {
    match msg {
        MavMessage::COMMAND_LONG(c) => format!("{:?}", c.command),
        MavMessage::COMMAND_INT(c) => format!("{:?}", c.command),
        other => other.message_name().to_string(),
    }
}

impl VehicleMachine {
    /// An operator command. Accepted commands take effect at once (their outputs are queued).
    pub fn command(&mut self, wall: Duration, cmd: VehicleCommand) -> Result<(), CommandError> {
        let id = self.cfg.sysid.0;
        let state = self.state();
        let v = self.clock.now(wall);
        match cmd {
            // Two autopilots as one system id: a start would arm both.
            VehicleCommand::Start if self.clock.interleaved(wall) => {
                Err(CommandError::TwoAutopilots(id))
            }
            VehicleCommand::Start => self.start(v),
            VehicleCommand::Pause => match state {
                State::Transit | State::Patrol => {
                    let hold = self.hold_point(true);
                    let v = v.unwrap_or(self.state_since_v);
                    self.enter_hold(v, super::HoldReason::Commanded, hold, "operator pause");
                    Ok(())
                }
                State::Paused(_) => Ok(()),
                s => Err(CommandError::WrongState(id, s)),
            },
            VehicleCommand::Continue => match state {
                State::Paused(_) => {
                    let v = v.unwrap_or(self.state_since_v);
                    // The operator has seen the link's record (Paused(link)) and goes on.
                    self.safety.forget_link_losses();
                    self.join_trajectory(v, Join::Resume, "operator continue");
                    Ok(())
                }
                State::Patrol | State::Transit => Ok(()),
                s => Err(CommandError::WrongState(id, s)),
            },
            VehicleCommand::Stop(action) => self.stop(v.unwrap_or(self.state_since_v), action),
        }
    }

    /// Why a start at wall time `wall` would be refused, without starting anything: a start
    /// for the whole fleet asks every vehicle first, and is carried out only if none refuses.
    pub fn start_refusal(&self, wall: Duration) -> Option<CommandError> {
        if self.clock.interleaved(wall) {
            return Some(CommandError::TwoAutopilots(self.cfg.sysid.0));
        }
        self.start_join(self.clock.peek(wall)).err()
    }

    /// How a start at vehicle time `v` joins the plan, or why it is refused; `Ok(None)`: the
    /// vehicle is ours already. No side effects.
    fn start_join(&self, v: Option<f64>) -> Result<Option<(f64, Join)>, CommandError> {
        let id = self.cfg.sysid.0;
        let state = self.state();
        let join = match state {
            State::Discovering => return Err(CommandError::NotDiscovered(id)),
            s @ State::Ending(_) => return Err(CommandError::AlreadyActive(id, s)),
            // Otherwise ours: the start goes on, or the patrol flies (paused or not). A repeat
            // is what a GCS sends when the ACK of its start was lost; MAVLink commands are
            // idempotent, so it is ACCEPTED and changes nothing.
            s if s.in_our_hands() => return Ok(None),
            State::Ready | State::Done | State::Failed => Join::Fresh,
            State::PilotOverride | State::Interrupted => Join::Resume,
            s => return Err(CommandError::NotReady(id, s)),
        };
        let v = v.ok_or(CommandError::NotReady(id, state))?;
        if join == Join::Fresh {
            self.latch_common_start(v)?;
        }
        if self.cfg.safety.takeoff_alt.is_none() && !self.ap.armed {
            return Err(CommandError::NotArmed(id));
        }
        Ok(Some((v, join)))
    }

    fn start(&mut self, v: Option<f64>) -> Result<(), CommandError> {
        let Some((v, join)) = self.start_join(v)? else {
            return Ok(());
        };
        self.safety.forget_link_losses();
        if join == Join::Fresh {
            self.common_start_v = self.latch_common_start(v)?;
        }
        let airborne = |alt: f64| self.ap.fix.is_some_and(|f| f.rel_alt >= 0.9 * alt);
        match self.cfg.safety.takeoff_alt {
            Some(_) if !self.ap.armed => {
                let launch = Launch::new(v);
                self.safety.clear_refusal();
                let why = "start: waiting for the autopilot to be armable";
                self.set_phase(Phase::Preflight(launch), v, why, Severity::Info);
                self.preflight(v, launch);
                Ok(())
            }
            Some(alt) if join == Join::Fresh && !airborne(alt) => {
                // Armed on the ground (someone armed it): take off first.
                let launch = Launch::new(v);
                self.send_takeoff(v, launch);
                Ok(())
            }
            _ => self.begin_start(v, join),
        }
    }

    /// The common start (HP_START_TOW) of a fresh start at vehicle time `v`, in vehicle
    /// time: refused without the autopilot's GPS time, or when it is past or over an hour
    /// ahead.
    fn latch_common_start(&self, v: f64) -> Result<Option<f64>, CommandError> {
        let id = self.cfg.sysid.0;
        let Some(tow) = self.start_tow else {
            return Ok(None);
        };
        let offset = self.ap.utc_offset.ok_or(CommandError::NoGpsTime(id))?;
        let unix = gps_time::next_start(v + offset, tow)
            .map_err(|e| CommandError::StartTime(id, e.to_string()))?;
        Ok(Some(unix - offset))
    }

    /// Sets HP_START_TOW for the next fresh start (`None`: start on arrival).
    pub fn set_start_tow(&mut self, tow: Option<u32>) {
        self.start_tow = tow;
    }

    /// The autopilot's UTC (Unix s) at wall time `wall`, once it has told its GPS time.
    pub fn utc_at(&self, wall: Duration) -> Option<f64> {
        Some(self.clock.peek(wall)? + self.ap.utc_offset?)
    }

    /// The common start the vehicle is heading for, in the autopilot's UTC (Unix s).
    pub fn common_start_utc(&self) -> Option<f64> {
        Some(self.common_start_v? + self.ap.utc_offset?)
    }

    fn stop(&mut self, v: f64, action: EndAction) -> Result<(), CommandError> {
        let id = self.cfg.sysid.0;
        match self.phase {
            Phase::Preflight(_) | Phase::Arming(_) if !self.ap.armed => {
                self.cmd.clear();
                self.set_phase(Phase::Ready, v, "stop before takeoff", Severity::Info);
                Ok(())
            }
            Phase::Ending(e) if e.action == action => Ok(()),
            Phase::Ending(e) if e.handed_back || e.accepted => {
                Err(CommandError::AlreadyEnding(id, self.state()))
            }
            _ if self.state().in_our_hands() => {
                self.begin_ending(v, action, "operator stop");
                Ok(())
            }
            _ => Err(CommandError::NotInOurHands(id, self.state())),
        }
    }

    /// A command from another system that moves this vehicle (a GCS "fly here", a position
    /// target, a mode change): while we drive the vehicle that is a takeover, and we stop
    /// commanding it at once, as for a mode change seen in the heartbeat.
    pub fn foreign_command(&mut self, wall: Duration, from: SystemId, msg: &MavMessage) {
        if !moves_vehicle(msg) {
            return;
        }
        let ours = match self.phase {
            Phase::Ending(e) => !(e.handed_back || e.accepted),
            Phase::Preflight(_) => false,
            _ => self.state().in_our_hands(),
        };
        if ours {
            let v = self.clock.now(wall).unwrap_or(self.state_since_v);
            let why = format!("{} from system {}", describe(msg), from.0);
            self.taken_over(v, &why);
        }
    }

    /// Stops commanding for a daemon shutdown. A vehicle flying in our control mode is asked
    /// once to hold (so PX4 does not fall into its offboard-loss failsafe); an end action the
    /// autopilot already has, a start still on the ground or pre-streaming, and vehicles that
    /// are not ours get nothing.
    pub fn shutdown(&mut self) {
        let state = self.state();
        if !state.in_our_hands() {
            return;
        }
        let with_autopilot = match self.phase {
            Phase::Ending(e) => e.handed_back || e.accepted,
            _ => false,
        };
        let hold = !with_autopilot
            && self.ap.armed
            && self.ap.in_control()
            && !matches!(self.phase, Phase::PreStream { .. });
        if let (true, Some(fl)) = (hold, self.ap.flavour) {
            let (p1, p2, p3) = fl.set_mode_params(ModeTarget::Hold);
            self.emit_command(
                mav::MavCmd::MAV_CMD_DO_SET_MODE,
                [p1, p2, p3, 0.0, 0.0, 0.0, 0.0],
                0,
            );
        }
        self.motion = Motion::Idle;
        self.cmd.clear();
        let why = if hold {
            "daemon shutting down: asked the autopilot to hold"
        } else {
            "daemon shutting down: left to the autopilot"
        };
        let v = self.last_tick_v.unwrap_or(self.state_since_v);
        self.set_phase(Phase::Done, v, why, Severity::Warning);
    }

    // ----------------------------------------------------------------------------------
    // Launch: readiness, arming, takeoff
    // ----------------------------------------------------------------------------------

    /// Waits for the autopilot's readiness, then arms; gives up at the deadline with the
    /// autopilot's own reason.
    pub(super) fn preflight(&mut self, v: f64, l: Launch) {
        if v - l.since_v > START_DEADLINE_S {
            let why = self
                .safety
                .not_armable_reason(self.ap.flavour, v - l.since_v);
            let why = format!("not armable after {START_DEADLINE_S:.0} s: {why}");
            self.fail(v, &why);
            return;
        }
        if v < l.next_arm_v {
            return;
        }
        if let Err(why) = self
            .safety
            .readiness
            .verdict(self.ap.flavour, v - l.since_v)
        {
            self.safety.waiting_for(why);
            return;
        }
        let l = Launch {
            arms: l.arms + 1,
            ..l
        };
        self.set_phase(
            Phase::Arming(l),
            v,
            "autopilot ready: arming",
            Severity::Info,
        );
        let guided_first = self.ap.flavour == Some(Flavour::ArduPilot) && !self.ap.in_control();
        if guided_first {
            self.send_set_mode(ModeTarget::Control, v);
        } else {
            self.send_arm(v);
        }
    }

    pub(super) fn arming_heartbeat(&mut self, v: f64, l: Launch, in_control: bool) {
        if self.ap.armed {
            self.send_takeoff(v, l);
        } else if self.ap.flavour == Some(Flavour::ArduPilot)
            && in_control
            && self.cmd.purpose() == Some(Purpose::SetMode(ModeTarget::Control))
        {
            self.send_arm(v);
        }
    }

    /// Arming refused or unanswered: back to waiting, and try again after a back-off.
    fn arm_refused(&mut self, v: f64, why: String) {
        let Phase::Arming(l) = self.phase else { return };
        self.cmd.clear();
        let backoff = (ARM_BACKOFF_FIRST_S * 2f64.powi(l.arms.saturating_sub(1).min(8) as i32))
            .min(ARM_BACKOFF_MAX_S);
        self.safety.arm_refused(&why);
        let reason = self
            .safety
            .not_armable_reason(self.ap.flavour, v - l.since_v);
        let text = format!(
            "V{} arming refused ({why}): {reason}; retrying in {backoff:.0} s",
            self.cfg.sysid.0
        );
        self.notice(Severity::Warning, text);
        let l = Launch {
            next_arm_v: v + backoff,
            ..l
        };
        self.set_phase(Phase::Preflight(l), v, "arming refused", Severity::Warning);
    }

    /// Altitude (or the autopilot's own "takeoff done") reached: the start goes on.
    pub(super) fn takeoff_progress(&mut self, v: f64, l: Launch) {
        let alt = self.cfg.safety.takeoff_alt.unwrap_or(0.0);
        let Some(rel) = self.ap.fix.map(|f| f.rel_alt) else {
            return;
        };
        // PX4 measures relative_alt from a home it sets again during the climb: where the
        // target is known in AMSL, the altitude AMSL tells whether it was reached.
        let here_amsl = self.fresh_alt_amsl(v);
        let reached = match (l.target_amsl, here_amsl) {
            (Some(target), Some(here)) => here >= target - TAKEOFF_REACHED_M,
            _ => rel >= 0.9 * alt,
        };
        // PX4 ends its takeoff short of the target (its acceptance radius) and switches to
        // AUTO.LOITER: that switch, well above the ground, is its own "takeoff done". Its
        // loiter climbs on to the target; with the target known, the start waits for it.
        let px4_done = self.ap.flavour == Some(Flavour::Px4)
            && l.takeoff_mode_seen
            && self.ap.is_mode(ModeTarget::Hold)
            && self.ap.armed
            && rel >= 0.5 * alt;
        if px4_done && !reached && l.target_amsl.is_some() && here_amsl.is_some() {
            let since = l.loiter_since_v.unwrap_or(v);
            if v - since < PX4_TAKEOFF_SETTLE_S {
                self.phase = Phase::TakingOff(Launch {
                    loiter_since_v: Some(since),
                    ..l
                });
                return;
            }
        }
        if !(reached || px4_done) {
            return;
        }
        self.cmd.clear();
        let why = if reached {
            format!("takeoff altitude reached ({rel:.1} m)")
        } else {
            format!("takeoff complete by the autopilot at {rel:.1} m")
        };
        self.notice(Severity::Info, format!("V{} {why}", self.cfg.sysid.0));
        if let Err(e) = self.begin_start(v, Join::Fresh) {
            self.notice(Severity::Error, e.to_string());
            self.set_phase(Phase::Ready, v, &why, Severity::Warning);
        }
    }

    fn send_arm(&mut self, v: f64) {
        self.send_tracked(
            Purpose::Arm,
            mav::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            v,
        );
    }

    /// Whether the vehicle shows a takeoff under way: off the ground, the autopilot says it
    /// is in the air, or (PX4) its takeoff mode showed.
    pub(super) fn climbing(&self) -> bool {
        use mav::MavLandedState as L;
        let Phase::TakingOff(l) = self.phase else {
            return false;
        };
        l.takeoff_mode_seen
            || self
                .ap
                .fix
                .is_some_and(|f| f.rel_alt >= TAKEOFF_UNDER_WAY_M)
            || matches!(
                self.ap.landed,
                Some(L::MAV_LANDED_STATE_TAKEOFF | L::MAV_LANDED_STATE_IN_AIR)
            )
    }

    /// A takeoff was refused. A refusal of a repeat while the vehicle climbs (ArduCopter
    /// answers "already flying" to a takeoff resent after a lost ACK) changes nothing; on the
    /// ground it is asked for again after a pause, and the start fails after the last try.
    fn takeoff_refused(&mut self, v: f64, result: &str) {
        self.cmd.clear();
        let id = self.cfg.sysid.0;
        let Phase::TakingOff(l) = self.phase else {
            self.notice(Severity::Error, format!("V{id} takeoff {result}"));
            return;
        };
        if self.climbing() {
            let text = format!("V{id} takeoff under way (repeat {result})");
            self.notice(Severity::Info, text);
            return;
        }
        if l.takeoffs >= TAKEOFF_ATTEMPTS {
            let why = format!("takeoff refused {} times ({result})", l.takeoffs);
            self.fail(v, &why);
            return;
        }
        let text = format!("V{id} takeoff {result}: again in {TAKEOFF_RETRY_S:.0} s");
        self.notice(Severity::Warning, text);
        self.phase = Phase::TakingOff(Launch {
            next_takeoff_v: Some(v + TAKEOFF_RETRY_S),
            ..l
        });
    }

    /// The pause after a refused takeoff is over: ask again unless the climb began anyway.
    pub(super) fn retry_takeoff(&mut self, v: f64, l: Launch) {
        let l = Launch {
            next_takeoff_v: None,
            ..l
        };
        self.phase = Phase::TakingOff(l);
        if !self.climbing() && self.ap.armed {
            self.send_takeoff(v, l);
        }
    }

    pub(super) fn send_takeoff(&mut self, v: f64, l: Launch) {
        let mut l = Launch {
            takeoffs: l.takeoffs + 1,
            ..l
        };
        let alt = self.cfg.safety.takeoff_alt.unwrap_or(2.5);
        let params = match self.ap.flavour {
            // PX4: NaN = "use current / default"; altitude is AMSL.
            Some(Flavour::Px4) => {
                let target = self.px4_takeoff_amsl(v, alt);
                l.target_amsl = target.or(l.target_amsl);
                let mut p = [f32::NAN; 7];
                p[6] = target.map_or(f32::NAN, |a| a as f32);
                p
            }
            _ => [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, alt as f32],
        };
        self.send_tracked(
            Purpose::Takeoff,
            mav::MavCmd::MAV_CMD_NAV_TAKEOFF,
            params,
            v,
        );
        self.set_phase(Phase::TakingOff(l), v, "armed", Severity::Info);
    }

    /// PX4's take-off target (NAV_TAKEOFF param 7, AMSL) `alt` above where the vehicle
    /// stands: from its own altitude, as PX4 does for a NaN target (takeoff.cpp,
    /// set_takeoff_position), not from the HOME_POSITION heard before arming, which PX4 sets
    /// again at arming (on SIH 0.1-0.8 m off). A home only when no altitude is fresh; `None`
    /// (NaN: PX4's MIS_TAKEOFF_ALT) without either.
    fn px4_takeoff_amsl(&self, v: f64, alt: f64) -> Option<f64> {
        match (self.fresh_alt_amsl(v), self.ap.home_alt_amsl) {
            (Some(here), _) => Some(here + alt),
            (None, Some(home)) => Some(home + alt),
            (None, None) => None,
        }
    }

    /// The vehicle's altitude AMSL if heard within the last second.
    fn fresh_alt_amsl(&self, v: f64) -> Option<f64> {
        self.ap
            .alt_amsl
            .filter(|&(a, at)| a.is_finite() && (v - at).abs() <= POSITION_FRESH_S)
            .map(|(a, _)| a)
    }

    pub(super) fn send_set_mode(&mut self, target: ModeTarget, v: f64) {
        let Some(fl) = self.ap.flavour else { return };
        let (p1, p2, p3) = fl.set_mode_params(target);
        self.send_tracked(
            Purpose::SetMode(target),
            mav::MavCmd::MAV_CMD_DO_SET_MODE,
            [p1, p2, p3, 0.0, 0.0, 0.0, 0.0],
            v,
        );
    }

    pub(super) fn send_end_action(&mut self, v: f64, action: EndAction) {
        match action {
            EndAction::Hold => self.send_set_mode(ModeTarget::Hold, v),
            EndAction::Rtl => self.send_set_mode(ModeTarget::Rtl, v),
            EndAction::Land => {
                let params = match self.ap.flavour {
                    Some(Flavour::Px4) => [f32::NAN; 7],
                    _ => [0.0, 0.0, 0.0, f32::NAN, 0.0, 0.0, 0.0],
                };
                self.send_tracked(Purpose::Land, mav::MavCmd::MAV_CMD_NAV_LAND, params, v);
            }
        }
    }

    // ----------------------------------------------------------------------------------
    // Acknowledgements and retries
    // ----------------------------------------------------------------------------------

    pub(super) fn on_ack(&mut self, v: f64, ack: &mav::COMMAND_ACK_DATA) {
        let Some(p) = self.cmd.pending else { return };
        if p.command != ack.command {
            return;
        }
        use mav::MavResult as R;
        match ack.result {
            R::MAV_RESULT_ACCEPTED | R::MAV_RESULT_IN_PROGRESS => {
                if p.purpose == Purpose::Takeoff && ack.result == R::MAV_RESULT_ACCEPTED {
                    // Takeoff is confirmed by altitude (with its own timeout), not by re-sending.
                    self.cmd.clear();
                } else {
                    self.cmd.pending = Some(Pending { acked: true, ..p });
                }
                if let Phase::Ending(e) = &mut self.phase {
                    let end = match e.action {
                        EndAction::Land => p.purpose == Purpose::Land,
                        a => p.purpose == Purpose::SetMode(end_mode(a)),
                    };
                    e.accepted |= end;
                }
            }
            other => self.refused(v, p, other),
        }
    }

    fn refused(&mut self, v: f64, p: Pending, result: mav::MavResult) {
        let id = self.cfg.sysid.0;
        let why = format!("{:?} {}", p.command, result_name(result));
        if p.purpose == Purpose::Arm {
            // Pre-arm checks fail for a while after boot (FAILED on ArduPilot, DENIED or
            // TEMPORARILY_REJECTED on PX4): wait and retry, up to the start's deadline.
            if result == mav::MavResult::MAV_RESULT_UNSUPPORTED {
                self.fail(v, &format!("arming refused: {why}"));
            } else {
                self.arm_refused(v, result_name(result).to_string());
            }
            return;
        }
        if p.purpose == Purpose::Takeoff {
            self.takeoff_refused(v, result_name(result));
            return;
        }
        if transient(result) {
            // The retry timer sends it again, and gives up after the last attempt.
            self.notice(Severity::Warning, format!("V{id} {why}: will retry"));
            return;
        }
        // Final: retrying a DENIED/FAILED/UNSUPPORTED command would only repeat the answer.
        self.cmd.clear();
        match self.phase {
            Phase::ModeSwitch { .. } => {
                self.motion = Motion::Idle;
                let why = format!("control mode refused ({why}): send start to try again");
                self.set_phase(Phase::Ready, v, &why, Severity::Error);
            }
            Phase::Ending(Ending { action, .. }) if action != EndAction::Hold => {
                self.begin_ending(v, EndAction::Hold, &format!("{action} refused ({why})"));
            }
            Phase::Arming(_) | Phase::TakingOff(_) | Phase::Ending(_) => {
                self.fail(v, &format!("refused: {why}: left to the autopilot"));
            }
            _ => self.notice(Severity::Error, format!("V{id} {why}")),
        }
    }

    pub(super) fn retry_commands(&mut self, v: f64) {
        let Some(mut p) = self.cmd.pending else {
            return;
        };
        if v - p.sent_v < COMMAND_RETRY_S {
            return;
        }
        if p.purpose == Purpose::Takeoff && self.climbing() {
            // Its ACK was lost, but the climb shows: a repeat would only be refused.
            self.cmd.clear();
            return;
        }
        if p.attempts >= COMMAND_ATTEMPTS {
            self.cmd.clear();
            let why = format!(
                "{:?} not confirmed after {} attempts",
                p.command, p.attempts
            );
            match self.phase {
                Phase::Arming(_) if p.purpose == Purpose::Arm => {
                    self.arm_refused(v, "no confirmation".into())
                }
                Phase::ModeSwitch { .. } => {
                    self.motion = Motion::Idle;
                    self.set_phase(Phase::Ready, v, &why, Severity::Error);
                }
                Phase::Arming(_) | Phase::TakingOff(_) | Phase::Ending(_) => self.fail(v, &why),
                _ => self.notice(Severity::Error, why),
            }
            return;
        }
        // An accepted command is not re-sent; its confirmation (heartbeat) still has to come
        // within the same number of retry periods.
        p.attempts += 1;
        p.sent_v = v;
        self.cmd.pending = Some(p);
        if !p.acked {
            self.emit_command(p.command, p.params, p.attempts - 1);
        }
    }

    fn send_tracked(&mut self, purpose: Purpose, command: mav::MavCmd, params: [f32; 7], v: f64) {
        self.cmd.pending = Some(Pending {
            purpose,
            command,
            params,
            sent_v: v,
            attempts: 1,
            acked: false,
        });
        self.emit_command(command, params, 0);
    }

    pub(super) fn emit_command(&mut self, command: mav::MavCmd, p: [f32; 7], confirmation: u32) {
        self.outputs
            .push(super::Output::Send(MavMessage::COMMAND_LONG(
                mav::COMMAND_LONG_DATA {
                    param1: p[0],
                    param2: p[1],
                    param3: p[2],
                    param4: p[3],
                    param5: p[4],
                    param6: p[5],
                    param7: p[6],
                    command,
                    target_system: self.cfg.sysid.0,
                    target_component: AUTOPILOT_COMPONENT.0,
                    confirmation: confirmation.min(255) as u8,
                },
            )));
    }
}

fn result_name(r: mav::MavResult) -> &'static str {
    use mav::MavResult as R;
    match r {
        R::MAV_RESULT_ACCEPTED => "ACCEPTED",
        R::MAV_RESULT_TEMPORARILY_REJECTED => "TEMPORARILY_REJECTED",
        R::MAV_RESULT_DENIED => "DENIED",
        R::MAV_RESULT_UNSUPPORTED => "UNSUPPORTED",
        R::MAV_RESULT_FAILED => "FAILED",
        R::MAV_RESULT_IN_PROGRESS => "IN_PROGRESS",
        R::MAV_RESULT_CANCELLED => "CANCELLED",
        _ => "refused",
    }
}
