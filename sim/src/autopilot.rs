//! The per-vehicle flight stack: modes of each flavour, arming, takeoff/land/RTL, guided and
//! offboard targets, missions, failsafes and parameters.
//!
//! It knows nothing of MAVLink framing: `protocol` decodes messages into calls on
//! [`Autopilot`] and turns its state and [`Event`]s back into messages. Time is the simulated
//! time since boot (`now_us`), so a sped-up clock behaves exactly like a real-time one.

pub mod boot;
mod commands;
mod flight;
pub mod geo;
pub mod mission;
pub mod modes;
pub mod params;
mod targets;
mod tuning;

use std::collections::HashMap;

use nalgebra::Vector3;

use crate::control::{ControlLimits, Controller, Setpoint};
use crate::model::QuadModel;
use crate::physics::{BodyState, Environment, Quad};

use boot::{BootStage, BootTimes};
use geo::{GeoPoint, LocalFrame};
use mission::{MissionItem, MissionRun};
pub use modes::{Behavior, Mode};
use params::ParamTable;
use tuning::{controller_gains, Tuning};

/// Which real autopilot the vehicle imitates.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Flavor {
    ArduPilot,
    Px4,
}

/// Standard gravity, m/s^2.
const GRAVITY: f64 = 9.80665;
/// Motor command while armed on the ground (spinning, well below hover).
const IDLE_THROTTLE: f64 = 0.05;
/// How long the vehicle must rest on the ground before a descent counts as a touchdown.
const TOUCHDOWN_S: f64 = 0.5;
/// Battery capacity, mAh.
const BATTERY_CAPACITY_MAH: f64 = 5000.0;

/// Settings of one flight stack.
#[derive(Debug, Clone)]
pub struct AutopilotConfig {
    pub sysid: u8,
    pub flavor: Flavor,
    pub model: QuadModel,
    pub env: Environment,
    pub seed: u64,
    /// Home and EKF origin at boot.
    pub home: GeoPoint,
    /// When the boot stages (attitude, GPS fix, EKF origin, pre-arm) come good.
    pub boot: BootTimes,
    /// PX4 offboard proof-of-life rules (refuse OFFBOARD without a stream, offboard-loss
    /// failsafe).
    pub strict_px4_offboard: bool,
    /// Amplitude of the altitude estimate's wander while disarmed on the ground (m).
    pub home_wander_m: f64,
}

/// Outcome class of a refused command (maps onto MAV_RESULT).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CmdResult {
    Accepted,
    TemporarilyRejected,
    Denied,
    Unsupported,
    Failed,
}

/// Why a command was refused: the result and, where the real autopilot says why, a
/// STATUSTEXT line.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Refusal {
    pub result: CmdResult,
    pub reason: Option<String>,
}

impl Refusal {
    fn new(result: CmdResult, reason: impl Into<String>) -> Refusal {
        Refusal {
            result,
            reason: Some(reason.into()),
        }
    }
}

/// STATUSTEXT severities the stack uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Severity {
    Critical,
    Warning,
    Notice,
    Info,
}

/// Things the protocol layer must tell the world about.
#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    StatusText(Severity, String),
    /// Mode or armed state changed: send an extra HEARTBEAT now.
    StateChanged,
    /// Home was set or moved: send HOME_POSITION.
    HomeChanged,
    /// The EKF origin was set (boot): ArduPilot announces it with GPS_GLOBAL_ORIGIN.
    OriginSet,
    MissionCurrent(u16),
    MissionItemReached(u16),
}

/// MAVLink landed state (EXTENDED_SYS_STATE.landed_state).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LandedState {
    OnGround,
    InAir,
    Takeoff,
    Landing,
}

/// Reference of a global altitude.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AltRef {
    /// Above mean sea level.
    Amsl,
    /// Above home.
    RelHome,
    /// Above the terrain (flat terrain at the origin altitude here).
    Terrain,
}

/// Coordinate frame of an incoming position target.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TargetFrame {
    /// NED from the EKF origin.
    LocalNed,
    /// Position relative to the vehicle, NED axes.
    LocalOffsetNed,
    /// Position relative to the vehicle, axes rotated by its heading (ArduPilot semantics);
    /// velocity/acceleration in heading axes.
    BodyNed,
    BodyOffsetNed,
    /// `pos` = (lat deg, lon deg, alt m).
    Global(AltRef),
}

/// A position target as it came off the wire, after type_mask decoding, before frame
/// resolution. `None` = ignored by the type_mask (or NaN).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RawTarget {
    pub pos: Option<Vector3<f64>>,
    pub vel: Option<Vector3<f64>>,
    pub acc: Option<Vector3<f64>>,
    pub yaw: Option<f64>,
    pub yaw_rate: Option<f64>,
}

/// A resolved guided/offboard target.
#[derive(Debug, Clone, Copy, PartialEq)]
struct GuidedTarget {
    sp: Setpoint,
    received_us: u64,
    /// Set when the target carries velocity/acceleration that must time out (ArduPilot).
    expires: bool,
}

/// Descent towards the ground at the current horizontal position.
#[derive(Debug, Clone, Copy, PartialEq)]
struct LandState {
    x: f64,
    y: f64,
    /// The descending z target (NED, m).
    z: f64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum RtlPhase {
    Climb,
    Return,
    Land(LandState),
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct RtlState {
    phase: RtlPhase,
    /// Return altitude as a NED z.
    z: f64,
}

/// Battery bookkeeping (a simple coulomb counter with a linear 4S voltage curve).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Battery {
    pub used_mah: f64,
    pub current_a: f64,
}

impl Battery {
    /// Remaining charge, 0..100 %.
    pub fn remaining_pct(&self) -> f64 {
        (100.0 * (1.0 - self.used_mah / BATTERY_CAPACITY_MAH)).clamp(0.0, 100.0)
    }

    /// Pack voltage, V.
    pub fn voltage(&self) -> f64 {
        14.0 + 2.8 * self.remaining_pct() / 100.0
    }
}

/// One vehicle's flight stack around its physics.
#[derive(Debug, Clone)]
pub struct Autopilot {
    flavor: Flavor,
    strict_offboard: bool,
    quad: Quad,
    ctrl: Controller,
    params: ParamTable,
    tuning: Tuning,
    frame: LocalFrame,
    /// Home, NED from the origin.
    home_ned: Vector3<f64>,
    /// Amplitude and phase of the altitude estimate's wander while disarmed, about the boot
    /// origin's altitude (`flight.rs`, `wander_altitude`).
    home_wander_m: f64,
    wander_phase: f64,
    boot_alt_m: f64,
    mode: Mode,
    armed: bool,
    /// Motors are flying the vehicle (as opposed to idling on the ground).
    flying: bool,
    flew_since_arm: bool,
    now_us: u64,
    boot: BootTimes,
    /// Boot progress (advanced in `step`).
    stage: BootStage,
    hold_pos: Vector3<f64>,
    yaw_hold: f64,
    guided: Option<GuidedTarget>,
    /// PX4: the newest offboard setpoint, kept in every mode for the proof of life.
    offboard: Option<GuidedTarget>,
    /// Takeoff in progress: target point (NED).
    takeoff: Option<Vector3<f64>>,
    /// PX4: the NAV_TAKEOFF param 7 (AMSL, NaN = MIS_TAKEOFF_ALT) the navigator has not used
    /// yet; it turns into the target when AUTO.TAKEOFF runs armed (`px4_takeoff_point`).
    takeoff_request: Option<f64>,
    land: Option<LandState>,
    rtl: Option<RtlState>,
    pub(crate) mission_items: Vec<MissionItem>,
    pub(crate) run: MissionRun,
    speed_override: Option<f64>,
    touchdown_s: f64,
    idle_since_us: Option<u64>,
    setpoints_total: u64,
    setpoints_by_sender: HashMap<(u8, u8), u64>,
    last_setpoint_us: Option<u64>,
    current_sp: Option<Setpoint>,
    battery: Battery,
    events: Vec<Event>,
}

impl Autopilot {
    pub fn new(cfg: &AutopilotConfig) -> Autopilot {
        let quad = Quad::new(cfg.model.clone(), cfg.env.clone(), cfg.seed);
        let params = ParamTable::for_flavor(cfg.flavor, cfg.sysid);
        let ctrl = Controller::with_gains(
            &cfg.model,
            controller_gains(cfg.flavor, false, &cfg.model, &params),
            ControlLimits::default(),
        );
        let tuning = Tuning::from_params(cfg.flavor, &params);
        let wander_m = if cfg.home_wander_m.is_finite() {
            cfg.home_wander_m.abs()
        } else {
            0.0
        };
        let wander_phase = f64::from(cfg.sysid) * 1.3 + (cfg.seed % 97) as f64 * 0.1;
        // Home is first set where the estimate is at boot.
        let first_home = GeoPoint {
            alt_m: cfg.home.alt_m + wander_m * flight::wander(0.0, wander_phase),
            ..cfg.home
        };
        let mut ap = Autopilot {
            flavor: cfg.flavor,
            strict_offboard: cfg.strict_px4_offboard,
            quad,
            ctrl,
            params,
            tuning,
            frame: LocalFrame::new(first_home),
            home_ned: Vector3::zeros(),
            home_wander_m: wander_m,
            wander_phase,
            boot_alt_m: cfg.home.alt_m,
            mode: modes::boot_mode(cfg.flavor),
            armed: false,
            flying: false,
            flew_since_arm: false,
            now_us: 0,
            boot: cfg.boot,
            stage: BootStage::Initialising,
            hold_pos: Vector3::zeros(),
            yaw_hold: 0.0,
            guided: None,
            offboard: None,
            takeoff: None,
            takeoff_request: None,
            land: None,
            rtl: None,
            mission_items: Vec::new(),
            run: MissionRun::default(),
            speed_override: None,
            touchdown_s: 0.0,
            idle_since_us: None,
            setpoints_total: 0,
            setpoints_by_sender: HashMap::new(),
            last_setpoint_us: None,
            current_sp: None,
            battery: Battery {
                used_mah: 0.0,
                current_a: 0.0,
            },
            events: Vec::new(),
        };
        ap.hold_pos = ap.pos();
        ap.yaw_hold = ap.heading();
        ap.apply_limits();
        ap
    }

    // ----- accessors -------------------------------------------------------------------------

    pub fn flavor(&self) -> Flavor {
        self.flavor
    }
    pub fn mode(&self) -> Mode {
        self.mode
    }
    pub fn armed(&self) -> bool {
        self.armed
    }
    /// Motors are flying the vehicle (not idling or off on the ground).
    pub fn flying(&self) -> bool {
        self.flying
    }
    /// Boot finished: GPS 3-D fix, EKF origin and home set, pre-arm checks pass.
    pub fn ready(&self) -> bool {
        self.stage == BootStage::Ready
    }
    /// How far the boot sequence has got.
    pub fn boot_stage(&self) -> BootStage {
        self.stage
    }
    /// EKF origin and home set: the vehicle knows where it is.
    fn has_position(&self) -> bool {
        self.stage >= BootStage::Origin
    }
    pub fn truth(&self) -> &BodyState {
        &self.quad.state
    }
    /// The state as the estimator has it ([`Quad::estimate`]): what the controller flies on
    /// and the position telemetry reports.
    pub fn estimate(&self) -> BodyState {
        self.quad.estimate()
    }
    pub fn quad(&self) -> &Quad {
        &self.quad
    }
    /// Roll, pitch, yaw (rad).
    pub fn euler(&self) -> (f64, f64, f64) {
        self.quad.euler()
    }
    /// GPS position with its noise, NED from the origin.
    pub fn gps_position(&mut self) -> Vector3<f64> {
        self.quad.gps_position()
    }
    pub fn local_frame(&self) -> &LocalFrame {
        &self.frame
    }
    /// Home, NED from the origin.
    pub fn home_ned(&self) -> Vector3<f64> {
        self.home_ned
    }
    pub fn home_geo(&self) -> GeoPoint {
        self.frame.to_geo(&self.home_ned)
    }
    pub fn params(&self) -> &ParamTable {
        &self.params
    }
    pub fn controller_limits(&self) -> ControlLimits {
        self.ctrl.limits
    }
    pub fn battery(&self) -> Battery {
        self.battery
    }
    /// The setpoint the controller flew on the last step (for POSITION_TARGET_* echoes).
    pub fn current_setpoint(&self) -> Option<&Setpoint> {
        self.current_sp.as_ref()
    }
    /// Setpoint messages addressed to this vehicle, in any mode.
    pub fn setpoints_received(&self) -> u64 {
        self.setpoints_total
    }
    pub fn setpoints_from(&self, sender: (u8, u8)) -> u64 {
        self.setpoints_by_sender.get(&sender).copied().unwrap_or(0)
    }
    pub fn last_setpoint_us(&self) -> Option<u64> {
        self.last_setpoint_us
    }
    pub fn mission_items(&self) -> &[MissionItem] {
        &self.mission_items
    }
    /// Sequence number of the current mission item.
    pub fn mission_current(&self) -> u16 {
        self.run.current as u16
    }
    /// Take the events produced since the last call.
    pub fn drain_events(&mut self) -> std::vec::Drain<'_, Event> {
        self.events.drain(..)
    }

    pub fn landed_state(&self) -> LandedState {
        if !self.armed || !self.flying {
            return LandedState::OnGround;
        }
        if self.takeoff.is_some() || self.run.in_takeoff() {
            return LandedState::Takeoff;
        }
        let landing = self.land.is_some()
            || matches!(
                self.rtl,
                Some(RtlState {
                    phase: RtlPhase::Land(_),
                    ..
                })
            )
            || (self.mode.behavior == Behavior::Mission && self.run.in_landing());
        if landing {
            LandedState::Landing
        } else {
            LandedState::InAir
        }
    }

    // ----- internals shared by the behaviours -------------------------------------------------

    fn pos(&self) -> Vector3<f64> {
        self.quad.state.pos
    }

    fn heading(&self) -> f64 {
        self.quad.euler().2
    }

    fn on_ground(&self) -> bool {
        let s = &self.quad.state;
        s.landed || (-s.pos.z < 0.15 && s.vel.norm() < 0.3)
    }

    fn text(&mut self, severity: Severity, text: impl Into<String>) {
        self.events.push(Event::StatusText(severity, text.into()));
    }

    fn hold_setpoint(&self) -> Setpoint {
        Setpoint {
            pos: Some(self.hold_pos),
            vel: Some(Vector3::zeros()),
            acc: None,
            yaw: Some(self.yaw_hold),
            yaw_rate: None,
        }
    }

    fn capture_hold(&mut self) {
        self.hold_pos = self.pos();
        self.yaw_hold = self.heading();
    }

    fn apply_limits(&mut self) {
        let offboard = self.mode.behavior == Behavior::Guided;
        self.ctrl.gains = controller_gains(self.flavor, offboard, &self.quad.model, &self.params);
        let t = &self.tuning;
        let mut xy = t.speed_xy;
        match self.mode.behavior {
            Behavior::Mission => {
                if let Some(s) = t.mission_speed {
                    xy = xy.min(s);
                }
            }
            Behavior::Rtl => {
                if let Some(s) = t.rtl_speed {
                    xy = s;
                }
            }
            _ => {}
        }
        if let Some(s) = self.speed_override {
            xy = s;
        }
        self.ctrl.limits = ControlLimits {
            max_speed_xy: xy.max(0.1),
            max_speed_up: t.speed_up.max(0.1),
            max_speed_down: t.speed_dn.max(0.1),
            max_accel_xy: GRAVITY * t.tilt.tan().max(0.05),
            max_tilt: t.tilt,
            max_yaw_rate: t.yaw_rate.max(0.05),
        };
    }

    /// PX4's offboard proof of life. PX4: commander HealthAndArmingChecks/checks/
    /// offboardCheck.cpp, checkAndReport: the newest offboard_control_mode (published with each
    /// accepted setpoint) younger than COM_OF_LOSS_T; only its age counts (MAVSDK sends one
    /// setpoint and asks for OFFBOARD at once). The same age ends OFFBOARD (`failsafes`).
    fn offboard_stream_alive(&self) -> bool {
        let Some(last) = self.offboard.map(|t| t.received_us) else {
            return false;
        };
        let fresh_us = (self.tuning.offboard_loss_s.max(0.0) * 1e6) as u64;
        self.now_us.saturating_sub(last) < fresh_us
    }

    // ----- mode changes ------------------------------------------------------------------------

    /// Switch mode at a client's request, with the checks the real autopilot makes.
    pub fn request_mode(&mut self, mode: Mode) -> Result<(), Refusal> {
        if mode == self.mode {
            return Ok(());
        }
        // PX4: commander UserModeIntention.cpp, change: always allowed while disarmed, canRun
        // (ModeUtil/mode_requirements.cpp) only when armed; the simulator also refuses disarmed
        // (docs/autopilots.md §7, "differs").
        if mode.needs_position && !self.has_position() {
            // ArduPilot: GCS_MAVLINK::_set_mode_common answers FAILED when the vehicle refuses
            // the mode; PX4's commander (printRejectMode) answers TEMPORARILY_REJECTED.
            let (result, why) = match self.flavor {
                Flavor::ArduPilot => (
                    CmdResult::Failed,
                    format!("Mode change to {} failed: requires position", mode.name),
                ),
                Flavor::Px4 => (
                    CmdResult::TemporarilyRejected,
                    format!("Switching to {} is currently not available", mode.name),
                ),
            };
            return Err(Refusal::new(result, why));
        }
        // PX4: ModeUtil/mode_requirements.cpp: OFFBOARD has mode_req_offboard_signal; modeCheck.cpp
        // clears its can-run bit without a signal.
        if self.flavor == Flavor::Px4
            && mode.behavior == Behavior::Guided
            && self.strict_offboard
            && !self.offboard_stream_alive()
        {
            return Err(Refusal::new(
                CmdResult::TemporarilyRejected,
                "Switching to Offboard is currently not available: no offboard signal",
            ));
        }
        if self.flavor == Flavor::ArduPilot
            && mode.behavior == Behavior::Mission
            && self.mission_items.len() <= 1
        {
            return Err(Refusal::new(
                CmdResult::Failed,
                "Mode change to AUTO failed: no mission",
            ));
        }
        self.enter_mode(mode);
        Ok(())
    }

    /// Switch mode without checks (the stack's own transitions).
    fn enter_mode(&mut self, mode: Mode) {
        let old = self.mode;
        self.mode = mode;
        self.takeoff = None;
        self.land = None;
        self.rtl = None;
        self.capture_hold();
        match mode.behavior {
            Behavior::Manual | Behavior::Hold => {}
            Behavior::Guided => {
                self.guided = match self.flavor {
                    // ArduPilot enters GUIDED holding where it is.
                    Flavor::ArduPilot => None,
                    // PX4 flies the setpoint that is already streaming (mc_pos_control takes the
                    // newest trajectory_setpoint as it is in OFFBOARD; control/px4.rs).
                    Flavor::Px4 => self.offboard,
                };
            }
            Behavior::Takeoff => match self.flavor {
                Flavor::ArduPilot => {
                    let alt = self.tuning.takeoff_alt.max(0.5);
                    self.takeoff = Some(self.takeoff_point(alt));
                }
                Flavor::Px4 => {
                    self.takeoff_request = None;
                    self.takeoff = Some(self.px4_takeoff_point());
                }
            },
            Behavior::Mission => self.mission_enter(),
            Behavior::Rtl => self.rtl = Some(self.rtl_begin()),
            Behavior::Land => {
                let p = self.pos();
                self.land = Some(LandState {
                    x: p.x,
                    y: p.y,
                    z: p.z,
                });
            }
        }
        if old.behavior != mode.behavior {
            self.ctrl.reset();
        }
        self.apply_limits();
        self.events.push(Event::StateChanged);
    }

    fn enter_behavior(&mut self, b: Behavior) {
        self.enter_mode(modes::for_behavior(self.flavor, b));
    }

    /// PX4's take-off target (navigator takeoff.cpp, set_takeoff_position): param 7 AMSL if
    /// given, else MIS_TAKEOFF_ALT above where the vehicle is (not above home), and never
    /// below where it is ("Already higher than takeoff altitude"). Uses up the request.
    fn px4_takeoff_point(&mut self) -> Vector3<f64> {
        let p = self.pos();
        let here_amsl = self.frame.to_geo(&p).alt_m;
        let asked = self.takeoff_request.take().unwrap_or(f64::NAN);
        let target_amsl = if asked.is_finite() {
            asked
        } else {
            here_amsl + self.tuning.takeoff_alt.max(0.5)
        };
        if target_amsl < here_amsl {
            self.text(Severity::Critical, "Already higher than takeoff altitude");
        }
        Vector3::new(p.x, p.y, p.z - (target_amsl - here_amsl).max(0.0))
    }

    fn takeoff_point(&self, alt_rel_home: f64) -> Vector3<f64> {
        let p = self.pos();
        Vector3::new(p.x, p.y, self.home_ned.z - alt_rel_home)
    }

    // ----- missions ----------------------------------------------------------------------------

    /// Replace the mission (after a completed upload). Restarts it from the first item.
    pub fn set_mission(&mut self, items: Vec<MissionItem>) {
        self.mission_items = items;
        self.run = MissionRun::default();
        self.run.current = self.first_mission_item();
        self.events
            .push(Event::MissionCurrent(self.run.current as u16));
        if self.mode.behavior == Behavior::Mission {
            self.mission_enter();
        }
    }

    pub fn mission_set_current(&mut self, seq: u16) -> bool {
        let seq = usize::from(seq).max(self.first_mission_item());
        if seq >= self.mission_items.len() && !self.mission_items.is_empty() {
            return false;
        }
        self.run.restart_at(seq);
        self.events.push(Event::MissionCurrent(seq as u16));
        true
    }

    fn first_mission_item(&self) -> usize {
        // ArduPilot keeps home in item 0. PX4: mission items are numbered from 0, no home item
        // (navigator mission_base.cpp).
        match self.flavor {
            Flavor::ArduPilot => 1,
            Flavor::Px4 => 0,
        }
    }

    fn mission_enter(&mut self) {
        let first = self.first_mission_item();
        if self.run.current >= self.mission_items.len()
            || self.run.finished
            || self.run.current < first
        {
            self.run.restart_at(first);
        } else {
            let c = self.run.current;
            self.run.restart_at(c);
        }
        self.events
            .push(Event::MissionCurrent(self.run.current as u16));
    }
}
