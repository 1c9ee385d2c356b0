//! Per-vehicle control state machine, sans-IO.
//!
//! A [`VehicleMachine`] is fed telemetry ([`VehicleMachine::handle_message`]), operator
//! commands ([`VehicleMachine::command`]) and wall-clock ticks ([`VehicleMachine::tick`]); it
//! answers with [`Output`]s (MAVLink messages for the autopilot, events, flight-log rows)
//! drained with [`VehicleMachine::drain_outputs`]. It owns no socket and no timer, so every
//! behaviour is testable with a scripted fake autopilot.
//!
//! ```text
//!  Discovering ──(heartbeat + position)──> Ready          (never arms by itself)
//!  Ready ──start, disarmed, takeoff asked──> Preflight ──(autopilot ready)──> Arming
//!  Arming ──(armed)──> TakingOff ──(altitude, or the autopilot's takeoff done)──> PreStream
//!  Arming ──refused──> Preflight (back-off) … deadline ──> Failed (the autopilot's reason)
//!  Ready/PilotOverride/Interrupted/Done/Failed ──start──> PreStream ──(≥1 s on PX4)──>
//!  ModeSwitch ──(heartbeat shows OFFBOARD/GUIDED)──> Transit ──(arrived)──> Patrol
//!  Patrol ──pause / geofence / tracking error / telemetry lost──> Paused ──continue──> Patrol
//!  ours ──(another mode, disarmed, or someone else's position target)──> PilotOverride
//!  any but Discovering ──(no heartbeat for link_timeout)──> LinkLost (a stop setpoint first)
//!  LinkLost ──(heartbeat back, still OFFBOARD/GUIDED)──> Patrol/Paused (rejoin, no jump)
//!  LinkLost ──(back, but lost 4 times within 60 s in flight)──> Paused(link) (hold)
//!  any ──(boot clock back 3 times in 10 s: two autopilots as one id)──> Failed (start refused)
//!  LinkLost ──(heartbeat back, mode changed by the failsafe)──> Interrupted (wait for start)
//!  Patrol ──(end of plan) / stop──> Ending ──(hold shows; land/RTL: touchdown)──> Done
//! ```
//!
//! The full table (state × event → state, commands sent) is in docs/daemon.md.
//!
//! Time: the trajectory runs on the *vehicle's* clock ([`VehicleClock`], from time_boot_ms),
//! setpoints are paced in vehicle time, and every timeout is in vehicle time too.
//!
//! The machine is split by concern: [`machine`] (states and transitions), `telemetry`
//! (what the autopilot says), `commands` (operator commands and autopilot command
//! tracking), `safety` (readiness, geofence, tracking and telemetry monitors), `recovery`
//! (link loss, telemetry gaps and reboots), `setpoint` (motion and the
//! SET_POSITION_TARGET_* stream) and [`feedforward`] (what the autopilot leaves out of it:
//! drag and lag, learnt and added on the wire).

pub mod clock;
mod commands;
pub mod feedforward;
pub mod frames;
pub mod gps_time;
pub mod guard;
pub mod machine;
pub mod modes;
mod plan_clock;
mod recovery;
mod safety;
mod setpoint;
mod telemetry;
pub mod traj;
mod view;

pub use clock::VehicleClock;
pub use guard::{GuardConfig, Neighbour};
pub use machine::VehicleMachine;
pub use modes::{Flavour, FlightMode, ModeTarget};
pub use traj::{SharedTrajectory, TrajSample, Trajectory, Transit};
pub use view::VehicleView;

use nalgebra::Vector3;
use std::fmt;
use std::sync::Arc;

/// The MAVLink dialect the daemon speaks (ardupilotmega, a superset of common).
pub use crate::mavio::MavMessage;

pub use crate::mavio::{ComponentId, SystemId};

/// The autopilot's component id: setpoints and commands always go to (sysid, 1).
pub const AUTOPILOT_COMPONENT: ComponentId = ComponentId(1);

/// What to do when the patrol ends or is stopped, and how mission ENU maps to the vehicle's
/// frames: the mission's own types, so nothing maps one onto the other.
pub use crate::mission::{EndAction, Origin};

/// Safety limits of one vehicle (mission `[safety]`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SafetyLimits {
    /// Geofence: horizontal distance from the structure's axis (m).
    pub max_radius: f64,
    /// Geofence: lowest allowed mission-ENU z (m).
    pub min_alt: f64,
    /// Geofence: highest allowed mission-ENU z (m).
    pub max_alt: f64,
    /// Tracking error that triggers a hold (m).
    pub max_tracking_error: f64,
    /// How long the tracking error may exceed the bound before the hold (vehicle s).
    pub tracking_grace: f64,
    /// No heartbeat for this long (vehicle s) is a lost link.
    pub link_timeout: f64,
    /// End of patrol / stop behaviour.
    pub end_action: EndAction,
    /// `Some(alt)` when the mission asks the daemon to arm and take off to `alt` m (only
    /// after an explicit start).
    pub takeoff_alt: Option<f64>,
}

impl SafetyLimits {
    /// Whether a mission-ENU point is inside the geofence and altitude limits.
    pub fn contains(&self, p: &Vector3<f64>) -> bool {
        p.iter().all(|c| c.is_finite())
            && (p.x * p.x + p.y * p.y).sqrt() <= self.max_radius
            && p.z >= self.min_alt
            && p.z <= self.max_alt
    }
}

/// Static configuration of one vehicle machine.
#[derive(Debug, Clone, PartialEq)]
pub struct VehicleConfig {
    /// The vehicle's system id.
    pub sysid: SystemId,
    /// The vehicle's home (EKF origin) in mission ENU.
    pub home_enu: Vector3<f64>,
    /// Local or global setpoints.
    pub origin: Origin,
    /// Safety limits.
    pub safety: SafetyLimits,
    /// Setpoint rate (Hz, vehicle time), 2..100.
    pub rate_hz: f64,
    /// Cruise speed the plan was timed for, and of transits (m/s).
    pub cruise_speed: f64,
    /// Upper bound on speed when re-timing (m/s).
    pub max_speed: f64,
    /// Upper bound on transit acceleration (m/s²).
    pub max_acc: f64,
    /// The separation guard's settings.
    pub guard: GuardConfig,
}

/// Why the vehicle holds in [`State::Paused`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HoldReason {
    /// An operator paused the patrol.
    Commanded,
    /// The next setpoint would have left the geofence, or the vehicle is outside it.
    Geofence,
    /// The vehicle fell too far behind its setpoints.
    TrackingError,
    /// Positions stopped arriving while the heartbeat goes on.
    Telemetry,
    /// The link was lost too often to rejoin the patrol (see the safety monitor's
    /// `LINK_LOSSES_MAX`): held until an operator's continue.
    Link,
}

/// The machine's states (payload-light, for events and tests; the machine's own phases
/// carry their data).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum State {
    /// Waiting for the autopilot's heartbeat and position.
    Discovering,
    /// Started with a takeoff: waiting for the autopilot's readiness (pre-arm checks, GPS,
    /// EKF) before arming, and between refused arming attempts.
    Preflight,
    /// Arming (ArduPilot: entering GUIDED first).
    Arming,
    /// Climbing to the takeoff altitude.
    TakingOff,
    /// Discovered; waiting for a start command.
    Ready,
    /// Streaming hold setpoints before asking for the control mode (PX4 proof of life).
    PreStream,
    /// DO_SET_MODE sent; waiting for the heartbeat to show OFFBOARD/GUIDED.
    ModeSwitch,
    /// Flying from the vehicle to the trajectory.
    Transit,
    /// Following the trajectory.
    Patrol,
    /// Holding a point in OFFBOARD/GUIDED.
    Paused(HoldReason),
    /// Someone else took the vehicle: we stopped commanding and wait for an explicit start.
    PilotOverride,
    /// No heartbeat within the link timeout: we stopped commanding.
    LinkLost,
    /// The link came back but the vehicle had left OFFBOARD/GUIDED: wait for a start.
    Interrupted,
    /// Executing the end action.
    Ending(EndAction),
    /// End action confirmed (or handed over for good).
    Done,
    /// Arming, takeoff or the end action failed.
    Failed,
}

impl State {
    /// Every state, each hold reason and end action included (the flight log reads its state
    /// names back against this list; the match in `record`'s test keeps it complete).
    pub const ALL: [State; 22] = {
        use EndAction as E;
        use HoldReason as H;
        [
            State::Discovering,
            State::Preflight,
            State::Arming,
            State::TakingOff,
            State::Ready,
            State::PreStream,
            State::ModeSwitch,
            State::Transit,
            State::Patrol,
            State::PilotOverride,
            State::LinkLost,
            State::Interrupted,
            State::Done,
            State::Failed,
            State::Paused(H::Commanded),
            State::Paused(H::Geofence),
            State::Paused(H::TrackingError),
            State::Paused(H::Telemetry),
            State::Paused(H::Link),
            State::Ending(E::Hold),
            State::Ending(E::Land),
            State::Ending(E::Rtl),
        ]
    };

    /// Whether setpoints are streamed in this state.
    pub fn streams(self) -> bool {
        matches!(
            self,
            Self::PreStream | Self::ModeSwitch | Self::Transit | Self::Patrol | Self::Paused(_)
        )
    }

    /// Whether the vehicle is (supposed to be) under our control mode.
    pub fn commanding(self) -> bool {
        matches!(self, Self::Transit | Self::Patrol | Self::Paused(_))
    }

    /// Whether the daemon is driving the vehicle (a start is under way or the patrol flies):
    /// the only states in which a stop may command it.
    pub fn in_our_hands(self) -> bool {
        self.streams()
            || matches!(
                self,
                Self::Preflight | Self::Arming | Self::TakingOff | Self::Ending(_)
            )
    }
}

impl fmt::Display for State {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Paused(HoldReason::Commanded) => f.write_str("Paused"),
            Self::Paused(HoldReason::Geofence) => f.write_str("Paused(geofence)"),
            Self::Paused(HoldReason::TrackingError) => f.write_str("Paused(tracking)"),
            Self::Paused(HoldReason::Telemetry) => f.write_str("Paused(telemetry)"),
            Self::Paused(HoldReason::Link) => f.write_str("Paused(link)"),
            Self::Ending(a) => write!(f, "Ending({a})"),
            other => write!(f, "{other:?}"),
        }
    }
}

/// Severity of an event (maps to MAV_SEVERITY).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Severity {
    /// Failures.
    Error,
    /// Safety reactions (override, link loss, geofence, tracking).
    Warning,
    /// Normal progress.
    Info,
}

/// Something worth logging, recording and announcing by STATUSTEXT.
#[derive(Debug, Clone, PartialEq)]
pub enum VehicleEvent {
    /// A state change.
    Transition {
        /// Previous state.
        from: State,
        /// New state.
        to: State,
        /// Why, for humans.
        reason: String,
        /// How serious.
        severity: Severity,
    },
    /// A notice that is not a transition (refused setpoint, command result, ...).
    Notice {
        /// How serious.
        severity: Severity,
        /// For humans.
        text: String,
    },
    /// A STATUSTEXT the autopilot sent.
    AutopilotText {
        /// MAV_SEVERITY value.
        severity: u8,
        /// The text.
        text: String,
    },
}

/// One flight-log row, written each time a setpoint is sent.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackRow {
    /// Vehicle time (s since boot).
    pub vehicle_time: f64,
    /// Trajectory time (s).
    pub plan_time: f64,
    /// State when sent.
    pub state: State,
    /// The plan's setpoint, mission ENU (the feed-forward's correction is not in it).
    pub setpoint: TrajSample,
    /// The latest reported position, mission ENU.
    pub position: Option<Vector3<f64>>,
    /// The latest reported velocity, mission ENU.
    pub velocity: Option<Vector3<f64>>,
    /// |setpoint − position| (m).
    pub tracking_error: Option<f64>,
    /// The adaptive feed-forward: what it has learnt and what it changed on the wire.
    pub feedforward: FeedForwardRow,
}

/// The adaptive feed-forward in a flight-log row. The row's setpoint is the plan's; what
/// was sent differs from it by these.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FeedForwardRow {
    /// Learnt drag (1/s).
    pub drag: f64,
    /// Learnt lag (s).
    pub lag: f64,
    /// How far ahead of the plan the setpoint was sampled (s).
    pub advance: f64,
    /// The acceleration sent minus the plan's (m/s², mission ENU).
    pub acc: Vector3<f64>,
    /// The velocity sent minus the plan's (m/s, mission ENU).
    pub vel: Vector3<f64>,
}

/// What the machine asks its driver to do.
#[derive(Debug, Clone, PartialEq)]
pub enum Output {
    /// Send to the vehicle (the message carries its target (sysid, 1) where it has one).
    Send(MavMessage),
    /// Log / record / announce.
    Event(VehicleEvent),
    /// Record.
    Row(TrackRow),
}

/// Operator commands for one vehicle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VehicleCommand {
    /// Start (or explicitly resume after an override or interruption) the patrol.
    Start,
    /// Hold in place, staying in OFFBOARD/GUIDED.
    Pause,
    /// Leave a hold and rejoin the trajectory.
    Continue,
    /// Stop the patrol and run an end action.
    Stop(EndAction),
}

/// Why a command was refused (becomes a DENIED ack and a STATUSTEXT).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum CommandError {
    /// No heartbeat and position yet: the start cannot be carried out.
    #[error("vehicle {0} not discovered yet: wait for its heartbeat and position")]
    NotDiscovered(u8),
    /// The vehicle is not discovered or its link is down.
    #[error("vehicle {0} not ready ({1})")]
    NotReady(u8, State),
    /// Ending its patrol: a start waits until the end action is done.
    #[error("vehicle {0} already active ({1})")]
    AlreadyActive(u8, State),
    /// Disarmed and the mission does not ask for a takeoff.
    #[error("vehicle {0} is not armed")]
    NotArmed(u8),
    /// The vehicle is outside the geofence: no hold setpoint could be sent.
    #[error("vehicle {0} is outside the geofence")]
    OutsideGeofence(u8),
    /// Nothing to pause or continue.
    #[error("vehicle {0} cannot do that in {1}")]
    WrongState(u8, State),
    /// A stop for a vehicle the daemon is not driving (taken over, never started, ...).
    #[error("vehicle {0} is not ours to stop ({1}): left alone")]
    NotInOurHands(u8, State),
    /// The end action is already with the autopilot.
    #[error("vehicle {0} already ending ({1}): left to the autopilot")]
    AlreadyEnding(u8, State),
    /// HP_START_TOW is set but the autopilot has not told its GPS time (SYSTEM_TIME) yet.
    #[error("V{0}: no GPS time yet (SYSTEM_TIME)")]
    NoGpsTime(u8),
    /// HP_START_TOW cannot be used now.
    #[error("V{0}: {1}")]
    StartTime(u8, String),
    /// Two autopilots send as this system id (their boot clocks interleave).
    #[error("V{0}: two autopilots answer as system {0}")]
    TwoAutopilots(u8),
}

impl CommandError {
    /// What a refused start waits for, short enough to follow "V2 " in one STATUSTEXT.
    pub fn waits_for(&self) -> String {
        match self {
            Self::NotDiscovered(_) => "not discovered (heartbeat, position)".into(),
            Self::NotReady(_, s) => format!("not ready ({s})"),
            Self::AlreadyActive(_, s) => format!("still {s}"),
            Self::NotArmed(_) => "not armed, no takeoff_alt".into(),
            Self::NoGpsTime(_) => "no GPS time yet (SYSTEM_TIME)".into(),
            Self::StartTime(_, why) => why.clone(),
            Self::TwoAutopilots(_) => "two autopilots as one id".into(),
            other => other.to_string(),
        }
    }

    /// Whether waiting cures the refusal (TEMPORARILY_REJECTED) or someone must act (DENIED).
    pub fn is_temporary(&self) -> bool {
        matches!(
            self,
            Self::NotDiscovered(_)
                | Self::NotReady(..)
                | Self::AlreadyActive(..)
                | Self::NoGpsTime(_)
        )
    }
}

/// Convenience: wrap a trajectory for [`VehicleMachine::new`].
pub fn shared<T: Trajectory + 'static>(t: T) -> SharedTrajectory {
    Arc::new(t)
}
