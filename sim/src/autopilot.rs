//! The per-vehicle flight stack: modes of each flavour, arming, takeoff/land/RTL, guided and
//! offboard targets, missions, failsafes and parameters.
//!
//! It knows nothing of MAVLink framing: `protocol` decodes messages into calls on
//! [`Autopilot`] and turns its state and [`Event`]s back into messages. Time is the simulated
//! time since boot (`now_us`), so a sped-up clock behaves exactly like a real-time one.

pub mod boot;
pub mod geo;
pub mod mission;
pub mod modes;
pub mod params;

use std::collections::HashMap;

use nalgebra::{Rotation3, Vector3};

use crate::control::{ControlLimits, Controller, Setpoint};
use crate::model::QuadModel;
use crate::physics::{BodyState, Environment, Quad};

use boot::{BootStage, BootTimes};
use geo::{GeoPoint, LocalFrame};
use mission::{MissionItem, MissionRun};
pub use modes::{Behavior, Mode};
use params::ParamTable;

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
/// PX4 offboard proof of life: the newest setpoint must be this fresh (a > 2 Hz stream). Like
/// PX4's commander, only its age counts: MAVSDK sends one setpoint and asks for OFFBOARD at once.
const OFFBOARD_FRESH_US: u64 = 500_000;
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

/// Parameters digested into the numbers the stack uses every step.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Tuning {
    speed_xy: f64,
    speed_up: f64,
    speed_dn: f64,
    tilt: f64,
    yaw_rate: f64,
    land_speed: f64,
    land_alt_low: f64,
    rtl_alt: f64,
    rtl_speed: Option<f64>,
    mission_speed: Option<f64>,
    guided_timeout_s: f64,
    offboard_loss_s: f64,
    offboard_loss_action: i64,
    disarm_delay_preflight_s: f64,
    disarm_delay_land_s: f64,
    takeoff_alt: f64,
    /// How far below its target a take-off counts as complete.
    takeoff_alt_rad: f64,
    wp_radius: f64,
    arming_checks: bool,
}

impl Tuning {
    fn from_params(flavor: Flavor, p: &ParamTable) -> Tuning {
        match flavor {
            Flavor::ArduPilot => {
                let rtl_speed = p.get_or("RTL_SPEED", 0.0) / 100.0;
                let land_high = p.get_or("LAND_SPEED_HIGH", 0.0) / 100.0;
                let speed_dn = p.get_or("WPNAV_SPEED_DN", 150.0) / 100.0;
                let delay = p.get_or("DISARM_DELAY", 10.0);
                Tuning {
                    speed_xy: p.get_or("WPNAV_SPEED", 1000.0) / 100.0,
                    speed_up: p.get_or("WPNAV_SPEED_UP", 250.0) / 100.0,
                    speed_dn: if land_high > 0.0 { land_high } else { speed_dn },
                    tilt: (p.get_or("ANGLE_MAX", 3000.0) / 100.0).to_radians(),
                    yaw_rate: (p.get_or("ATC_SLEW_YAW", 6000.0) / 100.0).to_radians(),
                    land_speed: p.get_or("LAND_SPEED", 50.0) / 100.0,
                    land_alt_low: p.get_or("LAND_ALT_LOW", 1000.0) / 100.0,
                    rtl_alt: p.get_or("RTL_ALT", 1500.0) / 100.0,
                    rtl_speed: (rtl_speed > 0.0).then_some(rtl_speed),
                    mission_speed: None,
                    guided_timeout_s: p.get_or("GUID_TIMEOUT", 3.0),
                    offboard_loss_s: f64::INFINITY,
                    offboard_loss_action: 1,
                    disarm_delay_preflight_s: delay,
                    disarm_delay_land_s: delay,
                    takeoff_alt: 2.0,
                    takeoff_alt_rad: 0.3,
                    wp_radius: p.get_or("WPNAV_RADIUS", 200.0) / 100.0,
                    arming_checks: p.get_or("ARMING_CHECK", 1.0) != 0.0,
                }
            }
            Flavor::Px4 => Tuning {
                speed_xy: p.get_or("MPC_XY_VEL_MAX", 12.0),
                speed_up: p.get_or("MPC_Z_VEL_MAX_UP", 3.0),
                speed_dn: p.get_or("MPC_Z_VEL_MAX_DN", 1.5),
                tilt: p.get_or("MPC_TILTMAX_AIR", 45.0).to_radians(),
                yaw_rate: p.get_or("MPC_YAWRAUTO_MAX", 45.0).to_radians(),
                land_speed: p.get_or("MPC_LAND_SPEED", 0.7),
                land_alt_low: p.get_or("MPC_LAND_ALT2", 5.0),
                rtl_alt: p.get_or("RTL_RETURN_ALT", 30.0),
                rtl_speed: None,
                mission_speed: Some(p.get_or("MPC_XY_CRUISE", 5.0)),
                guided_timeout_s: f64::INFINITY,
                offboard_loss_s: p.get_or("COM_OF_LOSS_T", 1.0),
                offboard_loss_action: p.get_or("COM_OBL_ACT", 1.0) as i64,
                disarm_delay_preflight_s: p.get_or("COM_DISARM_PRFLT", 10.0),
                disarm_delay_land_s: p.get_or("COM_DISARM_LAND", 2.0),
                takeoff_alt: p.get_or("MIS_TAKEOFF_ALT", 2.5),
                takeoff_alt_rad: p.get_or("NAV_MC_ALT_RAD", 0.8),
                wp_radius: p.get_or("NAV_ACC_RAD", 2.0),
                arming_checks: p.get_or("COM_ARM_WO_GPS", 0.0) == 0.0,
            },
        }
    }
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
        let ctrl = Controller::new(&cfg.model);
        let params = ParamTable::for_flavor(cfg.flavor, cfg.sysid);
        let tuning = Tuning::from_params(cfg.flavor, &params);
        let mut ap = Autopilot {
            flavor: cfg.flavor,
            strict_offboard: cfg.strict_px4_offboard,
            quad,
            ctrl,
            params,
            tuning,
            frame: LocalFrame::new(cfg.home),
            home_ned: Vector3::zeros(),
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

    fn offboard_stream_alive(&self) -> bool {
        let Some(last) = self.offboard.map(|t| t.received_us) else {
            return false;
        };
        self.now_us.saturating_sub(last) <= OFFBOARD_FRESH_US
    }

    // ----- mode changes ------------------------------------------------------------------------

    /// Switch mode at a client's request, with the checks the real autopilot makes.
    pub fn request_mode(&mut self, mode: Mode) -> Result<(), Refusal> {
        if mode == self.mode {
            return Ok(());
        }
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
                    // PX4 flies the setpoint that is already streaming.
                    Flavor::Px4 => self.offboard,
                };
            }
            Behavior::Takeoff => {
                let alt = self.tuning.takeoff_alt.max(0.5);
                self.takeoff = Some(self.takeoff_point(alt));
            }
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

    fn takeoff_point(&self, alt_rel_home: f64) -> Vector3<f64> {
        let p = self.pos();
        Vector3::new(p.x, p.y, self.home_ned.z - alt_rel_home)
    }

    // ----- arming ------------------------------------------------------------------------------

    pub fn arm(&mut self, force: bool) -> Result<(), Refusal> {
        if self.armed {
            return Ok(());
        }
        if !force && self.tuning.arming_checks {
            if let Some((result, texts)) = boot::arm_refusal(self.flavor, self.stage) {
                // Critical, as both stacks send them; out before the ACK (see commands.rs).
                for t in texts {
                    self.text(Severity::Critical, *t);
                }
                return Err(Refusal {
                    result,
                    reason: None,
                });
            }
        }
        if !force && matches!(self.mode.behavior, Behavior::Rtl | Behavior::Land) {
            let why = match self.flavor {
                Flavor::ArduPilot => "Arm: Mode not armable".to_string(),
                Flavor::Px4 => format!("Arming denied: not possible in {}", self.mode.name),
            };
            return Err(Refusal::new(CmdResult::Denied, why));
        }
        if !force
            && self.flavor == Flavor::Px4
            && self.mode.behavior == Behavior::Guided
            && self.strict_offboard
            && !self.offboard_stream_alive()
        {
            return Err(Refusal::new(
                CmdResult::Denied,
                "Arming denied: no offboard signal",
            ));
        }
        self.armed = true;
        self.flying = false;
        self.flew_since_arm = false;
        self.idle_since_us = Some(self.now_us);
        self.ctrl.reset();
        self.capture_hold();
        // Like both real stacks: home is where the vehicle arms.
        if self.on_ground() {
            // The terrain is flat at the origin altitude: home sits on it.
            let p = self.pos();
            self.home_ned = Vector3::new(p.x, p.y, 0.0);
            self.events.push(Event::HomeChanged);
        }
        self.text(Severity::Info, "Arming motors");
        self.events.push(Event::StateChanged);
        Ok(())
    }

    pub fn disarm(&mut self, force: bool) -> Result<(), Refusal> {
        if !self.armed {
            return Ok(());
        }
        if !force && self.flying && !self.on_ground() {
            let why = match self.flavor {
                Flavor::ArduPilot => "Disarm: vehicle is flying (use force)",
                Flavor::Px4 => "Disarming denied: not landed",
            };
            return Err(Refusal::new(CmdResult::Denied, why));
        }
        self.disarm_now("Disarming motors");
        Ok(())
    }

    fn disarm_now(&mut self, why: &str) {
        self.armed = false;
        self.flying = false;
        self.takeoff = None;
        self.speed_override = None;
        self.idle_since_us = None;
        self.touchdown_s = 0.0;
        self.ctrl.reset();
        self.apply_limits();
        self.text(Severity::Info, why);
        self.events.push(Event::StateChanged);
    }

    // ----- commands ----------------------------------------------------------------------------

    /// MAV_CMD_NAV_TAKEOFF. `alt` is the command's param7: ArduPilot metres above home,
    /// PX4 metres AMSL (NaN = use MIS_TAKEOFF_ALT).
    pub fn takeoff(&mut self, alt: f64) -> Result<(), Refusal> {
        match self.flavor {
            Flavor::ArduPilot => {
                if !self.armed || self.mode.behavior != Behavior::Guided {
                    return Err(Refusal::new(
                        CmdResult::Failed,
                        "Takeoff: must be armed and in GUIDED",
                    ));
                }
                if self.flying && !self.on_ground() {
                    return Err(Refusal::new(CmdResult::Failed, "Takeoff: already flying"));
                }
                if !(alt.is_finite() && alt > 0.0) {
                    return Err(Refusal::new(CmdResult::Failed, "Takeoff: bad altitude"));
                }
                let target = self.takeoff_point(alt);
                self.takeoff = Some(target);
                self.yaw_hold = self.heading();
                self.guided = Some(GuidedTarget {
                    sp: Setpoint {
                        pos: Some(target),
                        vel: None,
                        acc: None,
                        yaw: Some(self.yaw_hold),
                        yaw_rate: None,
                    },
                    received_us: self.now_us,
                    expires: false,
                });
                self.start_flying();
                Ok(())
            }
            Flavor::Px4 => {
                if !self.has_position() {
                    return Err(Refusal::new(
                        CmdResult::TemporarilyRejected,
                        "Takeoff denied: no position",
                    ));
                }
                if !self.armed {
                    return Err(Refusal::new(CmdResult::Denied, "Takeoff denied: disarmed"));
                }
                let home_alt = self.home_geo().alt_m;
                let rel = if alt.is_finite() {
                    alt - home_alt
                } else {
                    f64::NAN
                };
                let rel = if rel.is_finite() && rel >= 0.5 {
                    rel
                } else {
                    self.tuning.takeoff_alt.max(0.5)
                };
                let mode = modes::for_behavior(self.flavor, Behavior::Takeoff);
                if self.mode != mode {
                    self.enter_mode(mode);
                }
                self.takeoff = Some(self.takeoff_point(rel));
                Ok(())
            }
        }
    }

    /// MAV_CMD_NAV_LAND / LAND mode.
    pub fn land(&mut self) -> Result<(), Refusal> {
        self.request_mode(modes::for_behavior(self.flavor, Behavior::Land))
    }

    /// MAV_CMD_NAV_RETURN_TO_LAUNCH / RTL mode.
    pub fn rtl(&mut self) -> Result<(), Refusal> {
        self.request_mode(modes::for_behavior(self.flavor, Behavior::Rtl))
    }

    /// MAV_CMD_NAV_LOITER_UNLIM: hold where we are.
    pub fn loiter(&mut self) -> Result<(), Refusal> {
        self.request_mode(modes::for_behavior(self.flavor, Behavior::Hold))
    }

    /// MAV_CMD_MISSION_START from item `first`.
    pub fn mission_start(&mut self, first: Option<u16>) -> Result<(), Refusal> {
        if let Some(seq) = first {
            self.mission_set_current(seq);
        }
        let mode = modes::for_behavior(self.flavor, Behavior::Mission);
        if self.mode == mode {
            self.mission_enter();
            return Ok(());
        }
        self.request_mode(mode)
    }

    /// MAV_CMD_DO_CHANGE_SPEED: `speed` m/s for ground/air speed types (0, 1); climb and
    /// descent types are accepted and ignored. Negative = back to the parameter.
    pub fn change_speed(&mut self, speed_type: u32, speed: f64) -> Result<(), Refusal> {
        if speed_type > 3 || !speed.is_finite() {
            return Err(Refusal {
                result: CmdResult::Failed,
                reason: None,
            });
        }
        if speed_type <= 1 {
            self.speed_override = (speed > 0.0).then_some(speed.clamp(0.1, 30.0));
            self.apply_limits();
        }
        Ok(())
    }

    /// MAV_CMD_DO_REPOSITION: fly to a point (NaN fields keep the current value).
    /// `alt_amsl` metres AMSL; `yaw` rad; `change_mode` = bit 0 of param2.
    pub fn reposition(
        &mut self,
        lat_deg: f64,
        lon_deg: f64,
        alt_amsl: f64,
        yaw: f64,
        speed: f64,
        change_mode: bool,
    ) -> Result<(), Refusal> {
        if !self.has_position() {
            return Err(Refusal::new(CmdResult::Denied, "Reposition: no position"));
        }
        let here = self.frame.to_geo(&self.pos());
        let ok = |v: f64| v.is_finite() && v != 0.0;
        let target_geo = GeoPoint {
            lat_deg: if ok(lat_deg) { lat_deg } else { here.lat_deg },
            lon_deg: if ok(lon_deg) { lon_deg } else { here.lon_deg },
            alt_m: if alt_amsl.is_finite() {
                alt_amsl
            } else {
                here.alt_m
            },
        };
        let target = self.frame.to_ned(&target_geo);
        if speed.is_finite() && speed > 0.0 {
            self.speed_override = Some(speed.clamp(0.1, 30.0));
            self.apply_limits();
        }
        match self.flavor {
            Flavor::ArduPilot => {
                if self.mode.behavior != Behavior::Guided {
                    if !change_mode {
                        return Err(Refusal::new(CmdResult::Failed, "Reposition: not in GUIDED"));
                    }
                    self.request_mode(modes::for_behavior(self.flavor, Behavior::Guided))?;
                }
                if yaw.is_finite() {
                    self.yaw_hold = yaw;
                }
                self.takeoff = None;
                self.guided = Some(GuidedTarget {
                    sp: Setpoint {
                        pos: Some(target),
                        vel: None,
                        acc: None,
                        yaw: Some(self.yaw_hold),
                        yaw_rate: None,
                    },
                    received_us: self.now_us,
                    expires: false,
                });
            }
            Flavor::Px4 => {
                let hold = modes::for_behavior(self.flavor, Behavior::Hold);
                if self.mode != hold {
                    self.request_mode(hold)?;
                }
                self.hold_pos = target;
                if yaw.is_finite() {
                    self.yaw_hold = yaw;
                }
                if self.armed && !self.flying && target.z < self.pos().z - 0.3 {
                    self.start_flying();
                }
            }
        }
        Ok(())
    }

    /// MAV_CMD_DO_SET_HOME: `None` = here.
    pub fn set_home(&mut self, at: Option<GeoPoint>) -> Result<(), Refusal> {
        if !self.has_position() {
            return Err(Refusal::new(CmdResult::Denied, "Set home: no position"));
        }
        self.home_ned = match at {
            Some(g) if g.lat_deg.is_finite() && g.lon_deg.is_finite() && g.alt_m.is_finite() => {
                self.frame.to_ned(&g)
            }
            Some(_) => {
                return Err(Refusal {
                    result: CmdResult::Failed,
                    reason: None,
                })
            }
            None => self.pos(),
        };
        self.events.push(Event::HomeChanged);
        Ok(())
    }

    /// Set a parameter (already decoded to engineering units) and re-tune. Returns its index.
    pub fn set_param(&mut self, name: &str, value: f64) -> Option<usize> {
        let i = self.params.set(name, value)?;
        self.tuning = Tuning::from_params(self.flavor, &self.params);
        self.apply_limits();
        Some(i)
    }

    // ----- setpoints ---------------------------------------------------------------------------

    /// A SET_POSITION_TARGET_* addressed to this vehicle. Counted in any mode; flown in
    /// GUIDED/OFFBOARD. Returns whether the target was taken (now or, for PX4, for later).
    pub fn position_target(
        &mut self,
        now_us: u64,
        sender: (u8, u8),
        frame: TargetFrame,
        raw: RawTarget,
    ) -> bool {
        self.count_setpoint(now_us, sender);
        let Some(sp) = self.resolve_target(frame, &raw) else {
            return false;
        };
        let expires = sp.vel.is_some() || sp.acc.is_some();
        let target = GuidedTarget {
            sp,
            received_us: now_us,
            expires,
        };
        match self.flavor {
            Flavor::Px4 => {
                self.offboard = Some(target);
                if self.mode.behavior == Behavior::Guided {
                    self.guided = Some(target);
                }
                true
            }
            Flavor::ArduPilot => {
                if self.mode.behavior != Behavior::Guided {
                    return false;
                }
                self.takeoff = None;
                self.guided = Some(target);
                true
            }
        }
    }

    fn count_setpoint(&mut self, now_us: u64, sender: (u8, u8)) {
        self.now_us = self.now_us.max(now_us);
        self.setpoints_total += 1;
        *self.setpoints_by_sender.entry(sender).or_insert(0) += 1;
        self.last_setpoint_us = Some(now_us);
    }

    /// A setpoint the flavour refuses (PX4: bad frame, force, nothing usable): counted, not
    /// flown, and no offboard proof of life.
    pub fn setpoint_refused(&mut self, now_us: u64, sender: (u8, u8)) {
        self.count_setpoint(now_us, sender);
    }

    /// ArduPilot's answer to a setpoint it cannot use (`mode_guided.init(true)`): in GUIDED, stop
    /// and hold where the vehicle is; in any other mode, nothing.
    pub fn guided_stop(&mut self, now_us: u64, sender: (u8, u8)) {
        self.count_setpoint(now_us, sender);
        if self.mode.behavior != Behavior::Guided {
            return;
        }
        self.takeoff = None;
        self.capture_hold();
        self.guided = None;
    }

    fn resolve_target(&mut self, frame: TargetFrame, raw: &RawTarget) -> Option<Setpoint> {
        let here = self.pos();
        let yaw = self.heading();
        let rot = Rotation3::from_axis_angle(&Vector3::z_axis(), yaw);
        let (pos, vel, acc) = match frame {
            TargetFrame::LocalNed => (raw.pos, raw.vel, raw.acc),
            TargetFrame::LocalOffsetNed => (raw.pos.map(|p| p + here), raw.vel, raw.acc),
            TargetFrame::BodyNed | TargetFrame::BodyOffsetNed => (
                raw.pos.map(|p| rot * p + here),
                raw.vel.map(|v| rot * v),
                raw.acc.map(|a| rot * a),
            ),
            TargetFrame::Global(alt_ref) => {
                let pos = raw.pos.map(|g| {
                    let alt = match alt_ref {
                        AltRef::Amsl => g.z,
                        AltRef::RelHome => self.home_geo().alt_m + g.z,
                        AltRef::Terrain => self.frame.origin().alt_m + g.z,
                    };
                    self.frame.to_ned(&GeoPoint {
                        lat_deg: g.x,
                        lon_deg: g.y,
                        alt_m: alt,
                    })
                });
                (pos, raw.vel, raw.acc)
            }
        };
        // PX4 reads targets per axis: an unset position axis holds where the vehicle is, an
        // unset velocity or acceleration axis has no feed-forward.
        let fill = |v: Vector3<f64>, with: Vector3<f64>| {
            v.zip_map(&with, |a, b| if a.is_finite() { a } else { b })
        };
        let pos = pos.map(|p| fill(p, here));
        let vel = vel.map(|v| fill(v, Vector3::zeros()));
        let acc = acc.map(|a| fill(a, Vector3::zeros()));
        if pos.is_none()
            && vel.is_none()
            && acc.is_none()
            && raw.yaw.is_none()
            && raw.yaw_rate.is_none()
        {
            return None;
        }
        if let Some(y) = raw.yaw {
            self.yaw_hold = y;
        }
        let (yaw, yaw_rate) = match (raw.yaw, raw.yaw_rate) {
            (None, None) => (Some(self.yaw_hold), None),
            other => other,
        };
        // Yaw-only targets keep the current position.
        let pos = if pos.is_none() && vel.is_none() && acc.is_none() {
            Some(self.hold_pos)
        } else {
            pos
        };
        Some(Setpoint {
            pos,
            vel,
            acc,
            yaw,
            yaw_rate,
        })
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
        // ArduPilot keeps home in item 0.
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

    // ----- stepping ----------------------------------------------------------------------------

    /// Advance the flight stack and physics by `dt` simulated seconds.
    pub fn step(&mut self, now_us: u64, dt: f64) {
        self.now_us = now_us;
        self.advance_boot(now_us);
        if !(dt.is_finite() && dt > 0.0) {
            return;
        }
        self.failsafes();

        let motors = if self.armed {
            let sp = self.behavior_setpoint(dt);
            if self.flying {
                self.flew_since_arm = true;
                self.current_sp = Some(sp);
                self.ctrl.update(&sp, &self.quad.state, dt)
            } else {
                self.current_sp = None;
                [IDLE_THROTTLE; 4]
            }
        } else {
            self.current_sp = None;
            [0.0; 4]
        };
        self.quad.step(motors, dt);
        self.after_step(dt);
    }

    /// Move the boot sequence on to the stage of `now_us`, announcing each stage entered.
    fn advance_boot(&mut self, now_us: u64) {
        let target = self.boot.stage_at(now_us);
        while self.stage < target {
            self.stage = match self.stage {
                BootStage::Initialising => BootStage::Attitude,
                BootStage::Attitude => BootStage::GpsFix,
                BootStage::GpsFix => BootStage::Origin,
                BootStage::Origin | BootStage::Ready => BootStage::Ready,
            };
            for t in boot::stage_texts(self.flavor, self.stage) {
                self.text(Severity::Info, *t);
            }
            if self.stage == BootStage::Origin {
                // Home is set where the EKF origin is (flat terrain, vehicle on the ground).
                self.events.push(Event::OriginSet);
                self.events.push(Event::HomeChanged);
            }
        }
    }

    fn start_flying(&mut self) {
        if self.armed && !self.flying {
            self.flying = true;
            self.touchdown_s = 0.0;
            self.idle_since_us = None;
            self.ctrl.reset();
        }
    }

    fn failsafes(&mut self) {
        let now = self.now_us;
        // PX4: offboard signal lost.
        if self.flavor == Flavor::Px4
            && self.strict_offboard
            && self.mode.behavior == Behavior::Guided
        {
            let last = self.offboard.map(|t| t.received_us).unwrap_or(0);
            let timeout_us = (self.tuning.offboard_loss_s.max(0.0) * 1e6) as u64;
            if now.saturating_sub(last) > timeout_us {
                let (b, what) = match self.tuning.offboard_loss_action {
                    0 => (Behavior::Land, "landing"),
                    2 => (Behavior::Rtl, "returning"),
                    _ => (Behavior::Hold, "holding"),
                };
                self.text(
                    Severity::Critical,
                    format!("Failsafe: offboard signal lost, {what}"),
                );
                self.enter_behavior(b);
            }
        }
        // ArduPilot: velocity/acceleration targets time out, position targets persist.
        if self.flavor == Flavor::ArduPilot && self.mode.behavior == Behavior::Guided {
            let timeout_us = (self.tuning.guided_timeout_s.max(0.0) * 1e6) as u64;
            if let Some(t) = self.guided {
                if t.expires && now.saturating_sub(t.received_us) > timeout_us {
                    let here = self.pos();
                    self.guided = Some(GuidedTarget {
                        sp: Setpoint {
                            pos: Some(t.sp.pos.unwrap_or(here)),
                            vel: None,
                            acc: None,
                            yaw: Some(self.yaw_hold),
                            yaw_rate: None,
                        },
                        received_us: t.received_us,
                        expires: false,
                    });
                }
            }
        }
    }

    /// The setpoint of the current behaviour (and whether motors should fly: `self.flying`).
    fn behavior_setpoint(&mut self, dt: f64) -> Setpoint {
        match self.mode.behavior {
            Behavior::Manual | Behavior::Hold => self.hold_setpoint(),
            Behavior::Guided => {
                let target = self
                    .guided
                    .map(|t| t.sp)
                    .unwrap_or_else(|| self.hold_setpoint());
                if !self.flying && self.flavor == Flavor::Px4 && wants_climb(&target, &self.pos()) {
                    self.start_flying();
                }
                target
            }
            Behavior::Takeoff => {
                let Some(target) = self.takeoff else {
                    return self.hold_setpoint();
                };
                self.start_flying();
                Setpoint {
                    pos: Some(target),
                    vel: None,
                    acc: None,
                    yaw: Some(self.yaw_hold),
                    yaw_rate: None,
                }
            }
            Behavior::Mission => self.mission_setpoint(dt),
            Behavior::Rtl => {
                let mut st = self.rtl.unwrap_or_else(|| self.rtl_begin());
                if !self.flying && !matches!(st.phase, RtlPhase::Land(_)) {
                    if self.on_ground() {
                        // On the ground already: nothing to return from.
                        st.phase = RtlPhase::Land(self.land_here());
                    } else {
                        self.start_flying();
                    }
                }
                let sp = self.rtl_step(&mut st, dt);
                self.rtl = Some(st);
                sp
            }
            Behavior::Land => {
                let mut st = self.land.unwrap_or_else(|| self.land_here());
                let sp = self.land_step(&mut st, dt);
                self.land = Some(st);
                sp
            }
        }
    }

    fn land_here(&self) -> LandState {
        let p = self.pos();
        LandState {
            x: p.x,
            y: p.y,
            z: p.z,
        }
    }

    fn land_step(&self, st: &mut LandState, dt: f64) -> Setpoint {
        let p = self.pos();
        let alt = -p.z;
        let speed = if alt > self.tuning.land_alt_low {
            self.tuning.speed_dn
        } else {
            self.tuning.land_speed
        }
        .max(0.1);
        st.z = (st.z + speed * dt).min(p.z + 2.0).min(1.0);
        Setpoint {
            pos: Some(Vector3::new(st.x, st.y, st.z)),
            vel: Some(Vector3::new(0.0, 0.0, speed)),
            acc: None,
            yaw: Some(self.yaw_hold),
            yaw_rate: None,
        }
    }

    fn rtl_begin(&self) -> RtlState {
        let p = self.pos();
        let z = (self.home_ned.z - self.tuning.rtl_alt).min(p.z);
        RtlState {
            phase: RtlPhase::Climb,
            z,
        }
    }

    fn rtl_step(&self, st: &mut RtlState, dt: f64) -> Setpoint {
        let p = self.pos();
        let home = self.home_ned;
        if st.phase == RtlPhase::Climb && p.z <= st.z + 0.5 {
            st.phase = RtlPhase::Return;
        }
        if st.phase == RtlPhase::Return {
            let d = Vector3::new(home.x - p.x, home.y - p.y, 0.0).norm();
            if d < 1.0 && self.quad.state.vel.xy().norm() < 0.5 {
                st.phase = RtlPhase::Land(LandState {
                    x: home.x,
                    y: home.y,
                    z: p.z,
                });
            }
        }
        match &mut st.phase {
            RtlPhase::Climb => Setpoint {
                pos: Some(Vector3::new(self.hold_pos.x, self.hold_pos.y, st.z)),
                vel: None,
                acc: None,
                yaw: Some(self.yaw_hold),
                yaw_rate: None,
            },
            RtlPhase::Return => Setpoint {
                pos: Some(Vector3::new(home.x, home.y, st.z)),
                vel: None,
                acc: None,
                yaw: Some(self.yaw_hold),
                yaw_rate: None,
            },
            RtlPhase::Land(l) => self.land_step(l, dt),
        }
    }

    /// Whether the active behaviour is bringing the vehicle down to the ground, and whether
    /// touching down ends the flight (disarm).
    fn descending(&self) -> (bool, bool) {
        match self.mode.behavior {
            Behavior::Land => (true, true),
            Behavior::Rtl => {
                let landing = matches!(
                    self.rtl,
                    Some(RtlState {
                        phase: RtlPhase::Land(_),
                        ..
                    })
                );
                (landing, landing)
            }
            Behavior::Mission if self.run.in_landing() => (true, true),
            _ => {
                let low = self
                    .current_sp
                    .and_then(|sp| sp.pos)
                    .map(|p| p.z > self.home_ned.z - 0.3)
                    .unwrap_or(false);
                let sinking = self
                    .current_sp
                    .map(|sp| sp.pos.is_none() && sp.vel.is_some_and(|v| v.z > 0.05))
                    .unwrap_or(false);
                (self.takeoff.is_none() && (low || sinking), false)
            }
        }
    }

    fn after_step(&mut self, dt: f64) {
        let on_ground = self.on_ground();
        let p = self.pos();

        // Takeoff completion. PX4 (navigator mission_block.cpp, is_mission_item_reached):
        // reached within NAV_MC_ALT_RAD below the target; the commander then switches to
        // AUTO.LOITER, whose loiter point is the current position (loiter.cpp,
        // set_loiter_position): the vehicle holds short of the target, 4.2-4.3 m of a 5 m
        // take-off on real SITL.
        if let Some(t) = self.takeoff {
            if self.flying && p.z <= t.z + self.tuning.takeoff_alt_rad {
                self.takeoff = None;
                if self.flavor == Flavor::Px4 && self.mode.behavior == Behavior::Takeoff {
                    self.enter_behavior(Behavior::Hold);
                }
            }
        }

        // Touchdown.
        if self.flying {
            let (descending, ends_flight) = self.descending();
            if on_ground && descending {
                self.touchdown_s += dt;
                if self.touchdown_s >= TOUCHDOWN_S {
                    self.flying = false;
                    self.touchdown_s = 0.0;
                    self.capture_hold();
                    if ends_flight {
                        if self.mode.behavior == Behavior::Mission {
                            self.mission_landed();
                        }
                        self.land = None;
                        self.rtl = None;
                        self.disarm_now("Landed: disarming");
                    } else {
                        self.idle_since_us = Some(self.now_us);
                    }
                }
            } else {
                self.touchdown_s = 0.0;
            }
        } else if self.armed && on_ground && self.descending().1 {
            // LAND/RTL while idling on the ground: nothing to descend, the landing is complete.
            if self.mode.behavior == Behavior::Mission {
                self.mission_landed();
            }
            self.rtl = None;
            self.land = None;
            self.disarm_now("Landed: disarming");
        }

        // Auto-disarm when armed on the ground and not taking off.
        if self.armed && !self.flying {
            let since = *self.idle_since_us.get_or_insert(self.now_us);
            let delay = if self.flew_since_arm {
                self.tuning.disarm_delay_land_s
            } else {
                self.tuning.disarm_delay_preflight_s
            };
            if delay > 0.0 && self.now_us.saturating_sub(since) as f64 >= delay * 1e6 {
                self.disarm_now("Disarming: auto disarm");
            }
        }

        // Battery.
        let avg = self.quad.state.motors.iter().sum::<f64>() / 4.0;
        self.battery.current_a = match (self.armed, self.flying) {
            (false, _) => 0.3,
            (true, false) => 1.5,
            (true, true) => 5.0 + 40.0 * avg,
        };
        self.battery.used_mah += self.battery.current_a * dt / 3.6;
    }
}

/// A PX4 offboard target that asks to leave the ground.
fn wants_climb(sp: &Setpoint, here: &Vector3<f64>) -> bool {
    sp.pos.is_some_and(|p| p.z < here.z - 0.3)
        || (sp.pos.is_none() && sp.vel.is_some_and(|v| v.z < -0.1))
}
