//! Per-vehicle control state machine, sans-IO.
//!
//! A [`VehicleMachine`] is fed telemetry ([`VehicleMachine::handle_message`]), operator
//! commands ([`VehicleMachine::command`]) and wall-clock ticks ([`VehicleMachine::tick`]); it
//! answers with [`Output`]s (MAVLink messages for the autopilot, events, flight-log rows)
//! drained with [`VehicleMachine::drain_outputs`]. It owns no socket and no timer, so every
//! behaviour is testable with a scripted fake autopilot.
//!
//! ```text
//!  Discovering ──(heartbeat + position [+ home])──> Ready            (takeoff = false)
//!  Discovering ──> Arming ──(armed)──> TakingOff ──(altitude)──> Ready  (takeoff = true)
//!  Ready/PilotOverride/Interrupted/Done ──start──> PreStream ──(≥1 s of setpoints on PX4)──>
//!  ModeSwitch ──(heartbeat shows OFFBOARD/GUIDED)──> Transit ──(arrived)──> Patrol
//!  Patrol ──pause / geofence / tracking error──> Paused ──continue──> Patrol (blend back)
//!  Transit/Patrol/Paused ──(heartbeat shows another mode, or disarmed)──> PilotOverride
//!  any but Discovering ──(no heartbeat for link_timeout)──> LinkLost
//!  LinkLost ──(heartbeat back, still OFFBOARD/GUIDED)──> Patrol/Paused (rejoin, no jump)
//!  LinkLost ──(heartbeat back, mode changed by the failsafe)──> Interrupted (wait for start)
//!  Patrol ──(end of plan) / stop──> Ending ──(heartbeat shows hold; land/RTL: touchdown)──> Done
//! ```
//!
//! Time: the trajectory runs on the *vehicle's* clock ([`VehicleClock`], from time_boot_ms),
//! setpoints are paced in vehicle time, and every timeout is in vehicle time too.

pub mod clock;
pub mod frames;
pub mod modes;
pub mod traj;

pub use clock::VehicleClock;
pub use modes::{Flavour, FlightMode, ModeTarget};
pub use traj::{SharedTrajectory, TrajSample, Trajectory, Transit};

use frames::GeoPoint;
use mavlink::dialects::ardupilotmega as mav;
use nalgebra::Vector3;
use std::fmt;
use std::sync::Arc;
use std::time::Duration;

/// The MAVLink dialect the daemon speaks (ardupilotmega, a superset of common).
pub use crate::mavio::MavMessage;

pub use crate::mavio::{ComponentId, SystemId};

/// The autopilot's component id: setpoints and commands always go to (sysid, 1).
pub const AUTOPILOT_COMPONENT: ComponentId = ComponentId(1);

/// How long PX4 must see setpoints before it accepts OFFBOARD (vehicle seconds).
const PX4_PRESTREAM_S: f64 = 1.0;
/// Command retry period and attempts (vehicle seconds).
const COMMAND_RETRY_S: f64 = 1.0;
const COMMAND_ATTEMPTS: u32 = 5;
/// Takeoff must reach 90 % of its altitude within this long.
const TAKEOFF_TIMEOUT_S: f64 = 60.0;
/// After handing a vehicle to LAND/RTL, wait this long (vehicle seconds) for the touchdown
/// before calling the end action done unconfirmed (an autopilot that never auto-disarms).
const TOUCHDOWN_TIMEOUT_S: f64 = 300.0;
/// A position older than this (vehicle seconds) is not used for decisions.
const POSITION_FRESH_S: f64 = 1.0;
/// Rejoins farther than this from the trajectory fly a transit instead of a blend.
const BLEND_MAX_DISTANCE_M: f64 = 3.0;
/// Shortest blend, and the share of cruise speed a blend may add.
const BLEND_MIN_S: f64 = 2.0;
const BLEND_SPEED_SHARE: f64 = 0.5;
/// The share of the mission's max acceleration a blend may demand: a vehicle rejoining from a
/// hover has to pick up the trajectory's speed, and a hard blend is flown metres behind.
const BLEND_ACC_SHARE: f64 = 0.8;
/// Window searched for the nearest trajectory time when rejoining (trajectory seconds).
const REJOIN_WINDOW_S: f64 = 60.0;
/// How fast the trajectory time scale may change (per vehicle second).
const TIME_SCALE_SLEW: f64 = 0.2;
/// Telemetry requests are repeated this often while data is missing.
const STREAM_RETRY_S: f64 = 2.0;

/// What to do when the patrol ends or is stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EndAction {
    /// Switch to the flavour's hold mode (PX4 AUTO.LOITER, ArduPilot BRAKE).
    Hold,
    /// Land where the vehicle is (MAV_CMD_NAV_LAND).
    Land,
    /// Return to launch.
    Rtl,
}

impl fmt::Display for EndAction {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::Hold => "hold",
            Self::Land => "land",
            Self::Rtl => "rtl",
        })
    }
}

/// How mission ENU maps to the vehicle's frames.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Origin {
    /// Setpoints in MAV_FRAME_LOCAL_NED relative to the vehicle's home (= EKF origin).
    Local,
    /// Setpoints in MAV_FRAME_GLOBAL_RELATIVE_ALT_INT; mission ENU is anchored here.
    Global(GeoPoint),
}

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
    /// `Some(alt)` when the mission asks the daemon to arm and take off to `alt` m.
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
}

/// Why the vehicle holds in [`State::Paused`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HoldReason {
    /// An operator paused the patrol.
    Commanded,
    /// The next setpoint would have left the geofence.
    Geofence,
    /// The vehicle fell too far behind its setpoints.
    TrackingError,
}

/// The machine's states (payload-light, for events and tests).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum State {
    /// Waiting for the autopilot's heartbeat and position.
    Discovering,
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
    /// Someone else changed the mode: we stopped commanding and wait for an explicit start.
    PilotOverride,
    /// No heartbeat within the link timeout: we stopped commanding.
    LinkLost,
    /// The link came back but the vehicle had left OFFBOARD/GUIDED: wait for a start.
    Interrupted,
    /// Executing the end action.
    Ending(EndAction),
    /// End action confirmed.
    Done,
    /// Arming, takeoff or the end action failed.
    Failed,
}

impl State {
    /// Whether setpoints are streamed in this state.
    pub fn streams(self) -> bool {
        matches!(
            self,
            Self::PreStream | Self::ModeSwitch | Self::Transit | Self::Patrol | Self::Paused(_)
        )
    }

    /// Whether the vehicle is (supposed to be) under our control mode.
    fn commanding(self) -> bool {
        matches!(self, Self::Transit | Self::Patrol | Self::Paused(_))
    }
}

impl fmt::Display for State {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Paused(HoldReason::Commanded) => f.write_str("Paused"),
            Self::Paused(HoldReason::Geofence) => f.write_str("Paused(geofence)"),
            Self::Paused(HoldReason::TrackingError) => f.write_str("Paused(tracking)"),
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
    /// The setpoint, mission ENU.
    pub setpoint: TrajSample,
    /// The latest reported position, mission ENU.
    pub position: Option<Vector3<f64>>,
    /// |setpoint − position| (m).
    pub tracking_error: Option<f64>,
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
    /// The vehicle is not discovered or its link is down.
    #[error("vehicle {0} not ready ({1})")]
    NotReady(u8, State),
    /// Already flying the patrol.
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
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Fix {
    enu: Vector3<f64>,
    rel_alt: f64,
    vtime: f64,
    wall: Duration,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct GlobalRaw {
    lat_deg: f64,
    lon_deg: f64,
    rel_alt: f64,
    vtime: f64,
    wall: Duration,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Purpose {
    SetMode(ModeTarget),
    Arm,
    Takeoff,
    Land,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Pending {
    purpose: Purpose,
    command: mav::MavCmd,
    params: [f32; 7],
    sent_v: f64,
    attempts: u32,
    acked: bool,
}

/// Where a blend starts from.
#[derive(Debug, Clone)]
enum Anchor {
    Point(TrajSample),
    Plan { traj: SharedTrajectory, t: f64 },
}

#[derive(Debug, Clone)]
struct Blend {
    from: Anchor,
    start_v: f64,
    dur: f64,
}

#[derive(Debug, Clone)]
enum Motion {
    Idle,
    Hold(TrajSample),
    Transit { tr: Transit, start_v: f64 },
    Follow { blend: Option<Blend> },
}

/// How a start joins the trajectory.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Join {
    /// From the beginning of the plan (transit to its first point).
    Fresh,
    /// Near where we left it (nearest trajectory time, blend or transit).
    Resume,
}

/// The per-vehicle state machine. See the module documentation.
#[derive(Debug)]
pub struct VehicleMachine {
    cfg: VehicleConfig,
    plan: SharedTrajectory,
    pending_plan: Option<(SharedTrajectory, f64)>,
    plan_speed: f64,
    cruise: f64,
    state: State,
    flavour: Option<Flavour>,
    armed: bool,
    mode: Option<u32>,
    clock: VehicleClock,
    last_tick_v: Option<f64>,
    last_hb_wall: Option<Duration>,
    ending_start_mode: Option<u32>,
    /// In Ending(Land/Rtl): the autopilot shows the end mode; waiting for touchdown.
    handed_back: bool,
    link_back_wall: Option<Duration>,
    resume_after_link: Option<State>,
    fix: Option<Fix>,
    global_raw: Option<GlobalRaw>,
    home_alt_amsl: Option<f64>,
    heading_enu: Option<f64>,
    plan_t: f64,
    time_scale: f64,
    time_scale_target: f64,
    motion: Motion,
    join: Join,
    last_sp: Option<TrajSample>,
    last_sp_v: Option<f64>,
    state_since_v: f64,
    prestream_count: u32,
    prestream_first_v: Option<f64>,
    pending: Option<Pending>,
    track_err_since: Option<f64>,
    start_requested: bool,
    streams_requested_v: Option<f64>,
    streams_wanted: bool,
    /// Fleet-synchronised start: a fresh transit ends holding the plan's first point until
    /// [`VehicleMachine::release_start`] (the fleet's plans share one clock).
    sync_start: bool,
    /// Set on a fresh join while `sync_start`; cleared by the release.
    awaiting_release: bool,
    /// The fresh transit has reached the plan's first point (waiting for the release).
    at_start: bool,
    outputs: Vec<Output>,
}

impl VehicleMachine {
    /// A machine for one vehicle flying `plan` (timed for `cfg.cruise_speed`).
    pub fn new(cfg: VehicleConfig, plan: SharedTrajectory) -> Self {
        let plan_speed = cfg.cruise_speed;
        let mut cfg = cfg;
        cfg.rate_hz = cfg.rate_hz.clamp(2.0, 100.0);
        Self {
            cruise: plan_speed,
            cfg,
            plan,
            pending_plan: None,
            plan_speed,
            state: State::Discovering,
            flavour: None,
            armed: false,
            mode: None,
            clock: VehicleClock::new(),
            last_tick_v: None,
            last_hb_wall: None,
            ending_start_mode: None,
            handed_back: false,
            link_back_wall: None,
            resume_after_link: None,
            fix: None,
            global_raw: None,
            home_alt_amsl: None,
            heading_enu: None,
            plan_t: 0.0,
            time_scale: 1.0,
            time_scale_target: 1.0,
            motion: Motion::Idle,
            join: Join::Fresh,
            last_sp: None,
            last_sp_v: None,
            state_since_v: 0.0,
            prestream_count: 0,
            prestream_first_v: None,
            pending: None,
            track_err_since: None,
            start_requested: false,
            streams_requested_v: None,
            streams_wanted: false,
            sync_start: false,
            awaiting_release: false,
            at_start: false,
            outputs: Vec::new(),
        }
    }

    /// The vehicle's system id.
    pub fn sysid(&self) -> SystemId {
        self.cfg.sysid
    }

    /// The current state.
    pub fn state(&self) -> State {
        self.state
    }

    /// The autopilot flavour, once discovered.
    pub fn flavour(&self) -> Option<Flavour> {
        self.flavour
    }

    /// Trajectory time (s) of the patrol.
    pub fn plan_time(&self) -> f64 {
        self.plan_t
    }

    /// Latest reported position in mission ENU.
    pub fn position(&self) -> Option<Vector3<f64>> {
        self.fix.map(|f| f.enu)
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
        let streams = self.state.streams() || self.ending_holds();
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

    /// Replaces the plan (re-planned with a new scale or yaw mode, timed for `plan_speed`).
    /// While patrolling the vehicle blends from the old plan to the new one over a few
    /// seconds; during a transit or an ongoing blend the swap waits until it finishes.
    pub fn replace_plan(&mut self, wall: Duration, plan: SharedTrajectory, plan_speed: f64) {
        let v = self.clock.now(wall);
        let blending = matches!(self.motion, Motion::Follow { blend: Some(_) });
        if matches!(self.state, State::Transit) || (self.state == State::Patrol && blending) {
            self.pending_plan = Some((plan, plan_speed));
            return;
        }
        self.swap_plan(v, plan, plan_speed);
    }

    fn swap_plan(&mut self, v: Option<f64>, plan: SharedTrajectory, plan_speed: f64) {
        let old = std::mem::replace(&mut self.plan, plan);
        let old_t = self.plan_t;
        let ratio = if old.duration() > 0.0 {
            self.plan.duration() / old.duration()
        } else {
            1.0
        };
        let here = old.sample(old_t).pos;
        let guess = old_t * ratio;
        let new_t = traj::nearest_time(self.plan.as_ref(), &here, guess, 30.0);
        self.plan_t = if self.state == State::Ready || self.state == State::Discovering {
            0.0
        } else {
            new_t
        };
        self.plan_speed = plan_speed.max(1e-3);
        self.time_scale_target = self.retime_target();
        self.time_scale = self.time_scale.min(self.time_scale_target.max(0.1));
        if let (State::Patrol, Some(v)) = (self.state, v) {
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
    fn blend_duration(&self, distance: f64, dvel: f64) -> f64 {
        let extra = BLEND_SPEED_SHARE * self.cruise.max(0.1);
        let acc = BLEND_ACC_SHARE * self.cfg.max_acc.max(0.1);
        let by_speed = 1.875 * distance / extra;
        let by_acc = 3.75 * dvel / acc + (2.0 * 5.77 * distance / acc).sqrt();
        by_speed.max(by_acc).max(BLEND_MIN_S)
    }

    // ----------------------------------------------------------------------------------
    // Inputs
    // ----------------------------------------------------------------------------------

    /// Feeds one message received from this vehicle's system (`compid` = sender component).
    pub fn handle_message(&mut self, wall: Duration, compid: ComponentId, msg: &MavMessage) {
        if compid != AUTOPILOT_COMPONENT {
            return;
        }
        match msg {
            MavMessage::HEARTBEAT(hb) => self.on_heartbeat(wall, hb),
            MavMessage::LOCAL_POSITION_NED(p) => {
                self.clock.observe(wall, p.time_boot_ms);
                if self.cfg.origin == Origin::Local {
                    let ned = Vector3::new(f64::from(p.x), f64::from(p.y), f64::from(p.z));
                    if ned.iter().all(|c| c.is_finite()) {
                        let vtime = self.clock.now(wall).unwrap_or(0.0);
                        self.fix = Some(Fix {
                            enu: self.cfg.home_enu + frames::ned_to_enu(&ned),
                            rel_alt: -ned.z,
                            vtime,
                            wall,
                        });
                        self.on_position(wall);
                    }
                }
            }
            MavMessage::GLOBAL_POSITION_INT(g) => {
                self.clock.observe(wall, g.time_boot_ms);
                if g.hdg != u16::MAX {
                    let hdg_ned = (f64::from(g.hdg) / 100.0).to_radians();
                    self.heading_enu = Some(frames::yaw_ned_to_enu(hdg_ned));
                }
                if let Origin::Global(origin) = self.cfg.origin {
                    let vtime = self.clock.now(wall).unwrap_or(0.0);
                    let raw = GlobalRaw {
                        lat_deg: f64::from(g.lat) / 1e7,
                        lon_deg: f64::from(g.lon) / 1e7,
                        rel_alt: f64::from(g.relative_alt) / 1000.0,
                        vtime,
                        wall,
                    };
                    self.global_raw = Some(raw);
                    if let Some(home_alt) = self.home_alt_amsl {
                        let p = GeoPoint {
                            lat_deg: raw.lat_deg,
                            lon_deg: raw.lon_deg,
                            alt_m: home_alt + raw.rel_alt,
                        };
                        self.fix = Some(Fix {
                            enu: frames::geodetic_to_enu(&origin, &p),
                            rel_alt: raw.rel_alt,
                            vtime,
                            wall,
                        });
                        self.on_position(wall);
                    }
                }
            }
            MavMessage::ATTITUDE(a) => {
                self.clock.observe(wall, a.time_boot_ms);
                if a.yaw.is_finite() {
                    self.heading_enu = Some(frames::yaw_ned_to_enu(f64::from(a.yaw)));
                }
            }
            MavMessage::HOME_POSITION(h) => {
                self.home_alt_amsl = Some(f64::from(h.altitude) / 1000.0);
            }
            MavMessage::COMMAND_ACK(ack) => self.on_ack(ack),
            MavMessage::EXTENDED_SYS_STATE(x)
                if self.handed_back
                    && x.landed_state == mav::MavLandedState::MAV_LANDED_STATE_ON_GROUND =>
            {
                if let State::Ending(_) = self.state {
                    self.set_state(State::Done, "landed (on ground)", Severity::Info);
                }
            }
            MavMessage::STATUSTEXT(s) => {
                let text = String::from_utf8_lossy(s.text.as_ref())
                    .trim_end_matches('\0')
                    .to_string();
                tracing::info!(vehicle = self.cfg.sysid.0, %text, "autopilot says");
                self.outputs
                    .push(Output::Event(VehicleEvent::AutopilotText {
                        severity: s.severity as u8,
                        text,
                    }));
            }
            _ => {}
        }
    }

    /// An operator command. Accepted commands take effect at once (their outputs are queued).
    pub fn command(&mut self, wall: Duration, cmd: VehicleCommand) -> Result<(), CommandError> {
        let id = self.cfg.sysid.0;
        let v = self.clock.now(wall);
        match cmd {
            VehicleCommand::Start => match self.state {
                State::Arming | State::TakingOff => {
                    self.start_requested = true;
                    Ok(())
                }
                State::Ready
                | State::PilotOverride
                | State::Interrupted
                | State::Done
                | State::Failed => {
                    let join = if matches!(self.state, State::PilotOverride | State::Interrupted) {
                        Join::Resume
                    } else {
                        Join::Fresh
                    };
                    if !self.armed {
                        if self.cfg.safety.takeoff_alt.is_some() && self.flavour.is_some() {
                            self.start_requested = true;
                            self.begin_arming(v.unwrap_or(0.0));
                            return Ok(());
                        }
                        return Err(CommandError::NotArmed(id));
                    }
                    self.begin_start(v, join)
                }
                s if s.streams() || matches!(s, State::Ending(_)) => {
                    Err(CommandError::AlreadyActive(id, s))
                }
                s => Err(CommandError::NotReady(id, s)),
            },
            VehicleCommand::Pause => match self.state {
                State::Transit | State::Patrol => {
                    let hold = self.hold_point(true);
                    self.enter_hold(HoldReason::Commanded, hold, "operator pause");
                    Ok(())
                }
                State::Paused(_) => Ok(()),
                s => Err(CommandError::WrongState(id, s)),
            },
            VehicleCommand::Continue => match self.state {
                State::Paused(_) => {
                    let v = v.unwrap_or(self.state_since_v);
                    self.join_trajectory(v, Join::Resume, "operator continue");
                    Ok(())
                }
                State::Patrol | State::Transit => Ok(()),
                s => Err(CommandError::WrongState(id, s)),
            },
            VehicleCommand::Stop(action) => match self.state {
                State::Discovering | State::LinkLost => Err(CommandError::NotReady(id, self.state)),
                State::Arming | State::TakingOff if !self.armed => {
                    self.pending = None;
                    self.start_requested = false;
                    self.set_state(State::Ready, "stop before takeoff", Severity::Info);
                    Ok(())
                }
                _ => {
                    self.begin_ending(v.unwrap_or(self.state_since_v), action, "operator stop");
                    Ok(())
                }
            },
        }
    }

    /// Stops commanding for a daemon shutdown: a commanded vehicle is asked once to hold
    /// (so PX4 does not fall into its offboard-loss failsafe), then nothing more is sent.
    pub fn shutdown(&mut self) {
        if self.state.streams() || matches!(self.state, State::Ending(_)) {
            if let Some(fl) = self.flavour {
                let (p1, p2, p3) = fl.set_mode_params(ModeTarget::Hold);
                self.emit_command(
                    mav::MavCmd::MAV_CMD_DO_SET_MODE,
                    [p1, p2, p3, 0.0, 0.0, 0.0, 0.0],
                    0,
                );
            }
            self.motion = Motion::Idle;
            self.pending = None;
            self.set_state(State::Done, "daemon shutting down", Severity::Warning);
        }
    }

    /// Makes fresh starts wait at the plan's first point for [`Self::release_start`], so
    /// that a fleet whose transits differ in length still starts its plans together (the
    /// separation check assumes one plan clock for the whole fleet).
    pub fn set_synchronized_start(&mut self, on: bool) {
        self.sync_start = on;
        if !on {
            self.awaiting_release = false;
        }
    }

    /// Whether a fresh start is on its way to the plan's first point (or not yet released).
    pub fn heading_to_start(&self) -> bool {
        self.awaiting_release && self.state == State::Transit
    }

    /// Whether the vehicle holds at the plan's first point, waiting for the release.
    pub fn waiting_at_start(&self) -> bool {
        self.heading_to_start() && self.at_start
    }

    /// Releases a vehicle waiting at the plan's first point: the patrol starts now.
    pub fn release_start(&mut self, wall: Duration) {
        if !self.waiting_at_start() {
            return;
        }
        self.awaiting_release = false;
        self.at_start = false;
        self.motion = Motion::Follow { blend: None };
        self.track_err_since = None;
        // The plan clock starts at the release, not at the last tick.
        if let Some(v) = self.clock.now(wall) {
            self.last_tick_v = Some(v);
        }
        self.set_state(State::Patrol, "reached the trajectory", Severity::Info);
        if let Some((p, speed)) = self.pending_plan.take() {
            self.swap_plan(self.last_tick_v, p, speed);
        }
    }

    /// Advances timers and streams the next setpoint when it is due (call often).
    pub fn tick(&mut self, wall: Duration) {
        let Some(v) = self.clock.now(wall) else {
            return;
        };
        let dv = self.last_tick_v.map_or(0.0, |last| (v - last).max(0.0));
        self.last_tick_v = Some(v);

        // (b) link loss: no heartbeat within the timeout, measured on the vehicle clock.
        // The heartbeat's age is wall time since it arrived, at the measured clock rate.
        if let Some(hb) = self.last_hb_wall {
            let age_v = wall.saturating_sub(hb).as_secs_f64() * self.clock.rate();
            if self.state != State::Discovering
                && self.state != State::LinkLost
                && age_v > self.cfg.safety.link_timeout
            {
                self.enter_link_lost(v);
                return;
            }
        }

        self.retry_streams(v);
        self.run_timers(v);

        // Advance the trajectory clock while following it.
        if self.state == State::Patrol {
            if let Motion::Follow { blend } = &mut self.motion {
                let step = TIME_SCALE_SLEW * dv;
                self.time_scale += (self.time_scale_target - self.time_scale).clamp(-step, step);
                let adv = dv * self.time_scale;
                self.plan_t += adv;
                if let Some(Blend {
                    from: Anchor::Plan { t, .. },
                    ..
                }) = blend
                {
                    *t += adv;
                }
                if let Some(b) = blend {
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
        if let Motion::Transit { tr, start_v } = &self.motion {
            if self.state == State::Transit && v - start_v >= tr.dur && self.awaiting_release {
                // Hold the plan's first point (the transit's clamped end) until released.
                self.at_start = true;
            } else if self.state == State::Transit && v - start_v >= tr.dur {
                self.motion = Motion::Follow { blend: None };
                self.track_err_since = None;
                self.set_state(State::Patrol, "reached the trajectory", Severity::Info);
                if let Some((p, speed)) = self.pending_plan.take() {
                    self.swap_plan(Some(v), p, speed);
                }
            }
        }

        if self.state.streams() || self.ending_holds() {
            let due = self
                .last_sp_v
                .is_none_or(|last| v - last >= 1.0 / self.cfg.rate_hz - 1e-9);
            if due {
                self.stream_setpoint(v);
            }
        }
    }

    // ----------------------------------------------------------------------------------
    // Telemetry handlers
    // ----------------------------------------------------------------------------------

    fn on_heartbeat(&mut self, wall: Duration, hb: &mav::HEARTBEAT_DATA) {
        let Some(fl) = Flavour::from_autopilot(hb.autopilot as u8) else {
            return;
        };
        let v = self.clock.now(wall);
        if self.flavour.is_none() {
            self.flavour = Some(fl);
            self.streams_wanted = true;
            self.notice(
                Severity::Info,
                format!("V{} discovered: {fl:?}", self.cfg.sysid.0),
            );
            self.request_streams(v.unwrap_or(0.0));
        }
        let prev_mode = self.mode;
        self.mode = Some(hb.custom_mode);
        self.armed = hb
            .base_mode
            .contains(mav::MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED);
        self.last_hb_wall = Some(wall);

        if self.state == State::LinkLost {
            self.link_back_wall = Some(wall);
            // Ask again for the telemetry (ArduPilot forgets per-link stream rates).
            self.request_streams(v.unwrap_or(0.0));
            self.notice(
                Severity::Info,
                format!("V{} heartbeat back", self.cfg.sysid.0),
            );
            return;
        }

        let in_control = fl.is_mode(hb.custom_mode, ModeTarget::Control);
        match self.state {
            // (a) someone else changed the mode (or disarmed): stop commanding at once.
            s if s.commanding() && (!in_control || !self.armed) => {
                let why = if self.armed {
                    format!("mode changed to {}", fl.mode_of(hb.custom_mode))
                } else {
                    "vehicle disarmed".to_string()
                };
                self.motion = Motion::Idle;
                self.pending = None;
                self.set_state(State::PilotOverride, &why, Severity::Warning);
            }
            State::ModeSwitch if in_control => {
                self.pending = None;
                let vv = v.unwrap_or(self.state_since_v);
                self.join_trajectory(vv, self.join, "control mode confirmed");
            }
            State::Arming => {
                if self.armed {
                    self.send_takeoff(v.unwrap_or(0.0));
                } else if fl == Flavour::ArduPilot
                    && in_control
                    && matches!(
                        self.pending,
                        Some(Pending {
                            purpose: Purpose::SetMode(_),
                            ..
                        })
                    )
                {
                    self.send_arm(v.unwrap_or(0.0));
                }
            }
            State::Ending(action) => {
                let target = match action {
                    EndAction::Hold => ModeTarget::Hold,
                    EndAction::Land => ModeTarget::Land,
                    EndAction::Rtl => ModeTarget::Rtl,
                };
                let someone_else = !fl.is_mode(hb.custom_mode, target)
                    && !in_control
                    && self.ending_start_mode != Some(hb.custom_mode);
                if someone_else {
                    // A pilot took over while we were handing back: do not fight them.
                    self.pending = None;
                    self.motion = Motion::Idle;
                    let why = format!("mode changed to {}", fl.mode_of(hb.custom_mode));
                    self.set_state(State::PilotOverride, &why, Severity::Warning);
                } else if fl.is_mode(hb.custom_mode, target) {
                    self.pending = None;
                    self.motion = Motion::Idle;
                    let mode = fl.mode_of(hb.custom_mode);
                    if action == EndAction::Hold || !self.armed {
                        let why = if action == EndAction::Hold {
                            format!("vehicle in {mode}")
                        } else {
                            format!("landed ({mode}, disarmed)")
                        };
                        self.set_state(State::Done, &why, Severity::Info);
                    } else if !self.handed_back {
                        // LAND/RTL fly on by themselves: done once the vehicle is down.
                        self.handed_back = true;
                        self.state_since_v = v.unwrap_or(self.state_since_v);
                        self.notice(
                            Severity::Info,
                            format!("V{} in {mode}: waiting for touchdown", self.cfg.sysid.0),
                        );
                    }
                }
            }
            _ => {}
        }
        if prev_mode != self.mode {
            tracing::debug!(vehicle = self.cfg.sysid.0, mode = %fl.mode_of(hb.custom_mode), "mode");
        }
    }

    fn on_position(&mut self, wall: Duration) {
        let v = self.clock.now(wall).unwrap_or(0.0);
        match self.state {
            State::Discovering if self.flavour.is_some() => {
                self.streams_wanted = self.home_alt_amsl.is_none();
                match self.cfg.safety.takeoff_alt {
                    Some(alt)
                        if !(self.armed && self.fix.is_some_and(|f| f.rel_alt >= 0.9 * alt)) =>
                    {
                        self.set_state(State::Ready, "discovered", Severity::Info);
                        self.begin_arming(v);
                    }
                    _ => self.set_state(State::Ready, "discovered", Severity::Info),
                }
            }
            State::TakingOff => {
                let alt = self.cfg.safety.takeoff_alt.unwrap_or(0.0);
                if self.fix.is_some_and(|f| f.rel_alt >= 0.9 * alt) {
                    self.pending = None;
                    self.set_state(State::Ready, "takeoff altitude reached", Severity::Info);
                    if std::mem::take(&mut self.start_requested) {
                        if let Err(e) = self.begin_start(Some(v), Join::Fresh) {
                            self.notice(Severity::Error, e.to_string());
                        }
                    }
                }
            }
            State::LinkLost if self.link_back_wall.is_some_and(|back| wall >= back) => {
                self.link_back_wall = None;
                self.on_link_restored(v);
            }
            _ => {}
        }
    }

    fn on_ack(&mut self, ack: &mav::COMMAND_ACK_DATA) {
        let Some(p) = self.pending else { return };
        if p.command != ack.command {
            return;
        }
        use mav::MavResult as R;
        match ack.result {
            R::MAV_RESULT_ACCEPTED if p.purpose == Purpose::Takeoff => {
                // Takeoff is confirmed by altitude (with its own timeout), not by re-sending.
                self.pending = None;
            }
            R::MAV_RESULT_ACCEPTED | R::MAV_RESULT_IN_PROGRESS => {
                self.pending = Some(Pending { acked: true, ..p });
            }
            other => {
                // Refused: the retry timer re-sends, and gives up after the last attempt.
                self.notice(
                    Severity::Warning,
                    format!("V{} {:?} refused: {:?}", self.cfg.sysid.0, p.command, other),
                );
            }
        }
    }

    // ----------------------------------------------------------------------------------
    // Transitions
    // ----------------------------------------------------------------------------------

    fn set_state(&mut self, to: State, reason: &str, severity: Severity) {
        let from = self.state;
        if from == to {
            return;
        }
        self.state = to;
        self.state_since_v = self.last_tick_v.unwrap_or(self.state_since_v);
        match severity {
            Severity::Error => {
                tracing::error!(vehicle = self.cfg.sysid.0, %from, %to, reason, "transition")
            }
            Severity::Warning => {
                tracing::warn!(vehicle = self.cfg.sysid.0, %from, %to, reason, "transition")
            }
            Severity::Info => {
                tracing::info!(vehicle = self.cfg.sysid.0, %from, %to, reason, "transition")
            }
        }
        self.outputs.push(Output::Event(VehicleEvent::Transition {
            from,
            to,
            reason: reason.to_string(),
            severity,
        }));
    }

    fn notice(&mut self, severity: Severity, text: String) {
        tracing::info!(vehicle = self.cfg.sysid.0, ?severity, %text, "notice");
        self.outputs
            .push(Output::Event(VehicleEvent::Notice { severity, text }));
    }

    fn fresh_fix(&self, v: f64) -> Option<Fix> {
        self.fix.filter(|f| v - f.vtime <= POSITION_FRESH_S)
    }

    fn current_yaw(&self) -> f64 {
        self.heading_enu
            .or(self.last_sp.map(|s| s.yaw))
            .unwrap_or_else(|| self.plan.sample(self.plan_t).yaw)
    }

    /// The point to hold: the vehicle's position when it is inside the fence (so it brakes
    /// where it is), else the last setpoint sent (inside by construction).
    fn hold_point(&self, prefer_vehicle: bool) -> Option<TrajSample> {
        let yaw = self
            .last_sp
            .map(|s| s.yaw)
            .unwrap_or_else(|| self.current_yaw());
        let vehicle = self
            .fix
            .filter(|f| self.cfg.safety.contains(&f.enu))
            .map(|f| TrajSample::hold(f.enu, yaw));
        let last = self.last_sp.map(|s| TrajSample::hold(s.pos, s.yaw));
        if prefer_vehicle {
            vehicle.or(last)
        } else {
            last.or(vehicle)
        }
    }

    fn enter_hold(&mut self, reason: HoldReason, hold: Option<TrajSample>, why: &str) {
        match hold {
            Some(h) => {
                self.motion = Motion::Hold(h);
                self.track_err_since = None;
                let sev = if reason == HoldReason::Commanded {
                    Severity::Info
                } else {
                    Severity::Warning
                };
                self.set_state(State::Paused(reason), why, sev);
            }
            None => {
                // Nothing safe to hold in OFFBOARD/GUIDED: hand over to the autopilot's hold.
                let v = self.last_tick_v.unwrap_or(0.0);
                self.begin_ending(v, EndAction::Hold, "no hold point inside the geofence");
            }
        }
    }

    fn begin_start(&mut self, v: Option<f64>, join: Join) -> Result<(), CommandError> {
        let id = self.cfg.sysid.0;
        let v = v.ok_or(CommandError::NotReady(id, self.state))?;
        let fix = self
            .fresh_fix(v)
            .ok_or(CommandError::NotReady(id, self.state))?;
        if !self.cfg.safety.contains(&fix.enu) {
            return Err(CommandError::OutsideGeofence(id));
        }
        self.join = join;
        self.motion = Motion::Hold(TrajSample::hold(fix.enu, self.current_yaw()));
        self.prestream_count = 0;
        self.prestream_first_v = None;
        self.last_sp_v = None;
        self.set_state(State::PreStream, "start", Severity::Info);
        self.state_since_v = v;
        Ok(())
    }

    fn begin_arming(&mut self, v: f64) {
        self.set_state(
            State::Arming,
            "takeoff requested by the mission",
            Severity::Info,
        );
        self.state_since_v = v;
        let guided_first = self.flavour == Some(Flavour::ArduPilot)
            && !self
                .mode
                .is_some_and(|m| Flavour::ArduPilot.is_mode(m, ModeTarget::Control));
        if guided_first {
            self.send_set_mode(ModeTarget::Control, v);
        } else {
            self.send_arm(v);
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

    fn send_takeoff(&mut self, v: f64) {
        let alt = self.cfg.safety.takeoff_alt.unwrap_or(2.5) as f32;
        let params = match self.flavour {
            // PX4: NaN = "use current / default"; altitude is AMSL.
            Some(Flavour::Px4) => {
                let amsl = self.home_alt_amsl.map_or(f32::NAN, |h| h as f32 + alt);
                [
                    f32::NAN,
                    f32::NAN,
                    f32::NAN,
                    f32::NAN,
                    f32::NAN,
                    f32::NAN,
                    amsl,
                ]
            }
            _ => [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, alt],
        };
        self.send_tracked(
            Purpose::Takeoff,
            mav::MavCmd::MAV_CMD_NAV_TAKEOFF,
            params,
            v,
        );
        self.set_state(State::TakingOff, "armed", Severity::Info);
        self.state_since_v = v;
    }

    fn send_set_mode(&mut self, target: ModeTarget, v: f64) {
        let Some(fl) = self.flavour else { return };
        let (p1, p2, p3) = fl.set_mode_params(target);
        self.send_tracked(
            Purpose::SetMode(target),
            mav::MavCmd::MAV_CMD_DO_SET_MODE,
            [p1, p2, p3, 0.0, 0.0, 0.0, 0.0],
            v,
        );
    }

    fn begin_ending(&mut self, v: f64, action: EndAction, why: &str) {
        // Keep holding in OFFBOARD/GUIDED until the autopilot confirms the new mode.
        if self.state.streams() {
            if let Some(h) = self.hold_point(false) {
                self.motion = Motion::Hold(h);
            }
        } else {
            self.motion = Motion::Idle;
        }
        self.set_state(State::Ending(action), why, Severity::Info);
        self.state_since_v = v;
        self.ending_start_mode = self.mode;
        self.handed_back = false;
        match action {
            EndAction::Hold => self.send_set_mode(ModeTarget::Hold, v),
            EndAction::Rtl => self.send_set_mode(ModeTarget::Rtl, v),
            EndAction::Land => {
                let params = match self.flavour {
                    Some(Flavour::Px4) => [f32::NAN; 7],
                    _ => [0.0, 0.0, 0.0, f32::NAN, 0.0, 0.0, 0.0],
                };
                self.send_tracked(Purpose::Land, mav::MavCmd::MAV_CMD_NAV_LAND, params, v);
            }
        }
    }

    fn ending_holds(&self) -> bool {
        matches!(self.state, State::Ending(_))
            && matches!(self.motion, Motion::Hold(_))
            && self
                .mode
                .zip(self.flavour)
                .is_some_and(|(m, fl)| fl.is_mode(m, ModeTarget::Control))
    }

    fn join_trajectory(&mut self, v: f64, join: Join, why: &str) {
        let from = self
            .fresh_fix(v)
            .filter(|f| self.cfg.safety.contains(&f.enu))
            .map(|f| TrajSample::hold(f.enu, self.current_yaw()))
            .or(match &self.motion {
                Motion::Hold(h) => Some(*h),
                _ => self.last_sp,
            });
        let Some(from) = from else {
            self.begin_ending(v, EndAction::Hold, "no position to join from");
            return;
        };
        self.awaiting_release = self.sync_start && join == Join::Fresh;
        self.at_start = false;
        let t_star = match join {
            Join::Fresh => 0.0,
            Join::Resume => {
                traj::nearest_time(self.plan.as_ref(), &from.pos, self.plan_t, REJOIN_WINDOW_S)
            }
        };
        self.plan_t = t_star;
        // The plan clock restarts here: time spent away (a link outage, over which the vehicle
        // clock may have jumped) must not be added on the next tick.
        self.last_tick_v = Some(v);
        self.time_scale = self.time_scale_target.clamp(0.1, 1.0);
        self.track_err_since = None;
        let target = self.plan.sample(t_star);
        let d = (target.pos - from.pos).norm();
        if join == Join::Fresh || d > BLEND_MAX_DISTANCE_M {
            let tr = Transit::new(from, target, self.cruise, self.cfg.max_acc, 1.0);
            self.motion = Motion::Transit { tr, start_v: v };
            self.set_state(
                State::Transit,
                &format!("{why}: transit {d:.1} m"),
                Severity::Info,
            );
        } else {
            self.motion = Motion::Follow {
                blend: Some(Blend {
                    from: Anchor::Point(from),
                    start_v: v,
                    dur: self.blend_duration(d, (target.vel - from.vel).norm()),
                }),
            };
            self.set_state(
                State::Patrol,
                &format!("{why}: rejoin at t={t_star:.1} s, blend {d:.1} m"),
                Severity::Info,
            );
        }
        // The first setpoint of the join goes out now.
        self.last_sp_v = None;
    }

    fn enter_link_lost(&mut self, v: f64) {
        self.resume_after_link = Some(self.state);
        self.motion = Motion::Idle;
        self.pending = None;
        self.link_back_wall = None;
        let t = self.cfg.safety.link_timeout;
        self.set_state(
            State::LinkLost,
            &format!("no heartbeat for {t:.1} s"),
            Severity::Warning,
        );
        self.state_since_v = v;
    }

    fn on_link_restored(&mut self, v: f64) {
        let prior = self.resume_after_link.take().unwrap_or(State::Ready);
        let in_control = self
            .mode
            .zip(self.flavour)
            .is_some_and(|(m, fl)| fl.is_mode(m, ModeTarget::Control));
        match prior {
            State::Transit | State::Patrol | State::Paused(_) if in_control && self.armed => {
                if let State::Paused(reason) = prior {
                    let hold = self.hold_point(true);
                    self.enter_hold(reason, hold, "link back: holding again");
                } else {
                    self.join_trajectory(v, Join::Resume, "link back");
                }
            }
            State::Transit | State::Patrol | State::Paused(_) => {
                self.set_state(
                    State::Interrupted,
                    "link back, vehicle left OFFBOARD/GUIDED: send start to resume",
                    Severity::Warning,
                );
            }
            State::PreStream | State::ModeSwitch | State::Arming | State::TakingOff => {
                self.set_state(State::Ready, "link back: start aborted", Severity::Warning);
            }
            State::Ending(action) => self.begin_ending(v, action, "link back: ending again"),
            other => self.set_state(other, "link back", Severity::Info),
        }
    }

    // ----------------------------------------------------------------------------------
    // Timers
    // ----------------------------------------------------------------------------------

    fn run_timers(&mut self, v: f64) {
        if self.state == State::PreStream {
            let needed = match self.flavour {
                Some(Flavour::Px4) => PX4_PRESTREAM_S,
                _ => 0.0,
            };
            // Measured from the first setpoint actually sent, in vehicle time.
            let enough = self.prestream_count as f64 >= needed * self.cfg.rate_hz;
            let streamed = self.prestream_first_v.map_or(0.0, |first| v - first);
            if streamed >= needed && enough && self.prestream_first_v.is_some() {
                let in_control = self
                    .mode
                    .zip(self.flavour)
                    .is_some_and(|(m, fl)| fl.is_mode(m, ModeTarget::Control));
                self.set_state(State::ModeSwitch, "setpoints streaming", Severity::Info);
                self.state_since_v = v;
                if in_control {
                    self.join_trajectory(v, self.join, "already in control mode");
                } else {
                    self.send_set_mode(ModeTarget::Control, v);
                }
            }
        }
        if self.handed_back
            && matches!(self.state, State::Ending(_))
            && v - self.state_since_v > TOUCHDOWN_TIMEOUT_S
        {
            self.set_state(
                State::Done,
                "no touchdown seen (still armed): done unconfirmed",
                Severity::Warning,
            );
        }
        if self.state == State::TakingOff && v - self.state_since_v > TAKEOFF_TIMEOUT_S {
            self.pending = None;
            self.set_state(State::Failed, "takeoff timed out", Severity::Error);
        }
        let Some(mut p) = self.pending else { return };
        if v - p.sent_v < COMMAND_RETRY_S {
            return;
        }
        if p.attempts >= COMMAND_ATTEMPTS {
            self.pending = None;
            let why = format!(
                "{:?} not confirmed after {} attempts",
                p.command, p.attempts
            );
            match self.state {
                State::ModeSwitch => {
                    self.motion = Motion::Idle;
                    self.set_state(State::Ready, &why, Severity::Error);
                }
                State::Arming | State::TakingOff | State::Ending(_) => {
                    self.motion = Motion::Idle;
                    self.set_state(State::Failed, &why, Severity::Error);
                }
                _ => self.notice(Severity::Error, why),
            }
            return;
        }
        // An accepted command is not re-sent; its confirmation (heartbeat) still has to come
        // within the same number of retry periods.
        p.attempts += 1;
        p.sent_v = v;
        self.pending = Some(p);
        if !p.acked {
            self.emit_command(p.command, p.params, p.attempts - 1);
        }
    }

    fn send_tracked(&mut self, purpose: Purpose, command: mav::MavCmd, params: [f32; 7], v: f64) {
        self.pending = Some(Pending {
            purpose,
            command,
            params,
            sent_v: v,
            attempts: 1,
            acked: false,
        });
        self.emit_command(command, params, 0);
    }

    fn emit_command(&mut self, command: mav::MavCmd, p: [f32; 7], confirmation: u32) {
        self.outputs.push(Output::Send(MavMessage::COMMAND_LONG(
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

    fn retry_streams(&mut self, v: f64) {
        let missing = self.fix.is_none()
            || self.link_back_wall.is_some()
            || (matches!(self.cfg.origin, Origin::Global(_)) && self.home_alt_amsl.is_none());
        if !(self.streams_wanted || missing) || self.flavour.is_none() {
            return;
        }
        if self
            .streams_requested_v
            .is_some_and(|last| v - last < STREAM_RETRY_S)
        {
            return;
        }
        self.request_streams(v);
    }

    /// Asks for the telemetry the machine needs. ArduPilot sends nothing until asked
    /// (per link, and again after a reconnect); PX4 streams by default, and accepts the same
    /// SET_MESSAGE_INTERVAL requests.
    // REQUEST_DATA_STREAM is deprecated in the XML but is what ArduPilot's stream groups use.
    #[allow(deprecated)]
    fn request_streams(&mut self, v: f64) {
        let Some(fl) = self.flavour else { return };
        self.streams_requested_v = Some(v);
        let hz = self.cfg.rate_hz.clamp(5.0, 50.0);
        let us = (1e6 / hz) as f32;
        let cmd = mav::MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL;
        for (id, interval) in [
            (32.0, us),           // LOCAL_POSITION_NED
            (33.0, us),           // GLOBAL_POSITION_INT
            (30.0, us),           // ATTITUDE
            (242.0, 1_000_000.0), // HOME_POSITION
            (245.0, 1_000_000.0), // EXTENDED_SYS_STATE
        ] {
            self.emit_command(cmd, [id, interval, 0.0, 0.0, 0.0, 0.0, 0.0], 0);
        }
        // HOME_POSITION once right now.
        self.emit_command(
            mav::MavCmd::MAV_CMD_REQUEST_MESSAGE,
            [242.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            0,
        );
        if fl == Flavour::ArduPilot {
            use mav::MavDataStream as S;
            for (stream, rate) in [
                (S::MAV_DATA_STREAM_POSITION, hz as u16),
                (S::MAV_DATA_STREAM_EXTRA1, hz as u16),
                (S::MAV_DATA_STREAM_EXTENDED_STATUS, 2),
            ] {
                self.outputs
                    .push(Output::Send(MavMessage::REQUEST_DATA_STREAM(
                        mav::REQUEST_DATA_STREAM_DATA {
                            req_message_rate: rate,
                            target_system: self.cfg.sysid.0,
                            target_component: AUTOPILOT_COMPONENT.0,
                            req_stream_id: stream,
                            start_stop: 1,
                        },
                    )));
            }
        }
        self.streams_wanted = false;
    }

    // ----------------------------------------------------------------------------------
    // Setpoints
    // ----------------------------------------------------------------------------------

    fn desired(&self, v: f64) -> Option<TrajSample> {
        match &self.motion {
            Motion::Idle => None,
            Motion::Hold(h) => Some(*h),
            Motion::Transit { tr, start_v } => Some(tr.sample(v - start_v)),
            Motion::Follow { blend } => {
                let k = self.time_scale;
                let scale = |mut s: TrajSample| {
                    s.vel *= k;
                    s.acc *= k * k;
                    s
                };
                let target = scale(self.plan.sample(self.plan_t));
                Some(match blend {
                    None => target,
                    Some(b) => {
                        let from = match &b.from {
                            Anchor::Point(p) => *p,
                            Anchor::Plan { traj, t } => scale(traj.sample(*t)),
                        };
                        traj::mix(&from, &target, (v - b.start_v) / b.dur, b.dur)
                    }
                })
            }
        }
    }

    fn stream_setpoint(&mut self, v: f64) {
        let Some(mut sp) = self.desired(v) else {
            return;
        };
        // (c) never send a setpoint outside the geofence: refuse it, hold, report.
        if !self.cfg.safety.contains(&sp.pos)
            || !sp.vel.iter().chain(sp.acc.iter()).all(|c| c.is_finite())
        {
            let text = format!(
                "V{} refused setpoint outside geofence ({:.1}, {:.1}, {:.1})",
                self.cfg.sysid.0, sp.pos.x, sp.pos.y, sp.pos.z
            );
            self.notice(Severity::Warning, text);
            if matches!(self.motion, Motion::Hold(_)) {
                // A hold point is checked when chosen; this is the vehicle outside the fence.
                self.begin_ending(v, EndAction::Hold, "hold point outside geofence");
                return;
            }
            let hold = self.hold_point(false);
            self.enter_hold(HoldReason::Geofence, hold, "next setpoint outside geofence");
            match self.desired(v) {
                Some(h) if self.cfg.safety.contains(&h.pos) => sp = h,
                _ => return,
            }
        }

        // (d) tracking error above the bound for longer than the grace period: hold.
        let fix = self.fresh_fix(v);
        let err = fix.map(|f| (f.enu - sp.pos).norm());
        if matches!(self.state, State::Transit | State::Patrol) {
            match err {
                Some(e) if e > self.cfg.safety.max_tracking_error => {
                    let since = *self.track_err_since.get_or_insert(v);
                    if v - since >= self.cfg.safety.tracking_grace {
                        let hold = self.hold_point(true);
                        self.enter_hold(
                            HoldReason::TrackingError,
                            hold,
                            &format!("tracking error {e:.1} m"),
                        );
                        match self.desired(v) {
                            Some(h) => sp = h,
                            None => return,
                        }
                    }
                }
                _ => self.track_err_since = None,
            }
        }

        let msg = self.setpoint_message(&sp, v);
        if let Some(msg) = msg {
            self.outputs.push(Output::Send(msg));
            if self.state == State::PreStream {
                self.prestream_count += 1;
                self.prestream_first_v.get_or_insert(v);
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
                state: self.state,
                setpoint: sp,
                position: fix.map(|f| f.enu),
                tracking_error: err,
            }));
        }
    }

    // Frame 6 (GLOBAL_RELATIVE_ALT_INT) is deprecated in favour of 3, but it is what
    // PX4/ArduPilot and MAVSDK use for SET_POSITION_TARGET_GLOBAL_INT.
    /// The SET_POSITION_TARGET_* this vehicle is sent for `sp` at vehicle time `v` (public for
    /// the benchmark of the hot path; `None` without a fix of the geographic origin).
    #[allow(deprecated)]
    pub fn setpoint_message(&self, sp: &TrajSample, v: f64) -> Option<MavMessage> {
        let vel = frames::enu_to_ned(&sp.vel);
        let acc = frames::enu_to_ned(&sp.acc);
        let yaw = frames::yaw_enu_to_ned(sp.yaw) as f32;
        let time_boot_ms = (v * 1000.0).clamp(0.0, f64::from(u32::MAX)) as u32;
        let mask = mav::PositionTargetTypemask::POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE;
        match self.cfg.origin {
            Origin::Local => {
                let p = frames::enu_to_ned(&(sp.pos - self.cfg.home_enu));
                Some(MavMessage::SET_POSITION_TARGET_LOCAL_NED(
                    mav::SET_POSITION_TARGET_LOCAL_NED_DATA {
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
                    },
                ))
            }
            Origin::Global(origin) => {
                let home_alt = self.home_alt_amsl?;
                let g = frames::enu_to_geodetic(&origin, &sp.pos);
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
    }
}

/// Convenience: wrap a trajectory for [`VehicleMachine::new`].
pub fn shared<T: Trajectory + 'static>(t: T) -> SharedTrajectory {
    Arc::new(t)
}
