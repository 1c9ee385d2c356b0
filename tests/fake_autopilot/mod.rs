//! A scripted fake autopilot for the sans-IO vehicle machine tests: wall time and the
//! vehicle's boot clock are advanced by the test, no sockets, no sleeps.
#![allow(dead_code, deprecated)]

use hyperpatrol::geo::{GeoPoint, LocalLevelFrame};
use hyperpatrol::vehicle::modes::px4_custom_mode;
use hyperpatrol::vehicle::shared;
use hyperpatrol::vehicle::{
    ComponentId, EndAction, Flavour, MavMessage, ModeTarget, Origin, Output, SafetyLimits,
    SharedTrajectory, State, SystemId, TrajSample, Trajectory, VehicleCommand, VehicleConfig,
    VehicleEvent, VehicleMachine,
};
use mavlink::dialects::ardupilotmega as mav;
use nalgebra::Vector3;
use std::time::Duration;

/// A horizontal circle around the structure's axis, flown anticlockwise, facing the axis.
#[derive(Debug, Clone, Copy)]
pub struct Circle {
    pub radius: f64,
    pub z: f64,
    pub omega: f64,
    pub duration: f64,
}

impl Trajectory for Circle {
    fn sample(&self, t: f64) -> TrajSample {
        let t = t.clamp(0.0, self.duration);
        let a = self.omega * t;
        let (s, c) = a.sin_cos();
        let r = self.radius;
        let w = self.omega;
        TrajSample {
            pos: Vector3::new(r * c, r * s, self.z),
            vel: Vector3::new(-r * w * s, r * w * c, 0.0),
            acc: Vector3::new(-r * w * w * c, -r * w * w * s, 0.0),
            yaw: (-s).atan2(-c),
        }
    }
    fn duration(&self) -> f64 {
        self.duration
    }
}

pub const SYSID: u8 = 3;

pub fn circle(radius: f64) -> Circle {
    Circle {
        radius,
        z: 15.0,
        omega: 0.1,
        duration: 600.0,
    }
}

pub fn limits() -> SafetyLimits {
    SafetyLimits {
        max_radius: 40.0,
        min_alt: 2.0,
        max_alt: 40.0,
        max_tracking_error: 5.0,
        tracking_grace: 2.0,
        link_timeout: 3.0,
        end_action: EndAction::Hold,
        takeoff_alt: None,
    }
}

pub fn config(safety: SafetyLimits) -> VehicleConfig {
    VehicleConfig {
        sysid: SystemId(SYSID),
        home_enu: Vector3::new(30.0, -5.0, 0.0),
        origin: Origin::Local,
        safety,
        rate_hz: 20.0,
        cruise_speed: 5.0,
        max_speed: 10.0,
        max_acc: 3.0,
        guard: Default::default(),
    }
}

/// What the fake saw, stamped with its own boot time (s).
#[derive(Debug, Clone)]
pub struct Sent {
    pub vt: f64,
    pub state: State,
    pub msg: MavMessage,
}

/// A fake autopilot: heartbeats at 1 Hz and LOCAL_POSITION_NED at 20 Hz of *its* clock,
/// follows OFFBOARD/GUIDED position targets exactly (or not at all when `stuck`), obeys
/// DO_SET_MODE, ARM and TAKEOFF. `speedup` vehicle seconds pass per wall second.
pub struct Fake {
    pub flavour: Flavour,
    pub wall: Duration,
    pub boot: f64,
    pub speedup: f64,
    pub mode: u32,
    pub armed: bool,
    pub pos_ned: Vector3<f64>,
    pub stuck: bool,
    /// In LAND/RTL: touches down (and auto-disarms) at this vehicle time.
    pub touchdown_at: Option<f64>,
    pub link_up: bool,
    pub next_hb: f64,
    pub next_pos: f64,
    pub sent: Vec<Sent>,
    pub events: Vec<VehicleEvent>,
    pub rows: Vec<hyperpatrol::vehicle::TrackRow>,
    /// Answers commands with COMMAND_ACK (delivered on the next step).
    pub acks: bool,
    /// Pre-arm checks pass from this boot time on (`None`: always armable).
    pub ready_at: Option<f64>,
    /// Sends SYS_STATUS (pre-arm bit present; healthy once ready) at 1 Hz.
    pub report_status: bool,
    /// The result of an ARM before `ready_at`.
    pub arm_refusal: mav::MavResult,
    /// Where a takeoff ends (m above home), 2.5 s after the command.
    pub takeoff_stop: f64,
    /// Boot time at which the takeoff in progress ends.
    pub takeoff_done_at: Option<f64>,
    /// DO_SET_MODE to this target is DENIED.
    pub deny_mode: Option<ModeTarget>,
    /// Positions are not sent (heartbeats go on).
    pub positions_off: bool,
    /// Messages to deliver on the next step (ACKs, texts).
    pub inbox: Vec<MavMessage>,
    /// The next this many messages to the autopilot are lost on the way (never seen).
    pub lose_next: u32,
    /// The ACK of the next command of this kind is lost on the way back.
    pub lose_ack_of: Option<mav::MavCmd>,
    /// The next command of this kind is lost on the way.
    pub lose_cmd_of: Option<mav::MavCmd>,
    /// The first SET_MESSAGE_INTERVAL of each of these message ids is lost.
    pub lost_intervals: Vec<u32>,
    /// Sends positions and SYS_STATUS only once asked for them, and HOME_POSITION when
    /// asked (ArduPilot sends nothing but heartbeats until a ground station asks).
    pub streams_on_request: bool,
    /// Message ids asked for (SET_MESSAGE_INTERVAL, or 32 for a REQUEST_DATA_STREAM).
    pub requested: Vec<u32>,
    /// The next this many takeoffs on the ground are refused (FAILED).
    pub refuse_takeoffs: u32,
    /// PX4-like altitudes AMSL: `Some(home)` sends HOME_POSITION at this altitude every 2 s
    /// and GLOBAL_POSITION_INT with each position; arming sets home to `ground_amsl`.
    pub home_amsl: Option<f64>,
    /// The altitude estimate AMSL of the ground the vehicle stands on.
    pub ground_amsl: f64,
    pub next_home: f64,
    /// PX4-like: after a take-off that ended at `takeoff_stop`, the loiter climbs on to this
    /// height (m above the ground) at 0.2 m/s.
    pub loiter_climb_to: Option<f64>,
}

impl Fake {
    pub fn new(flavour: Flavour) -> Self {
        let mode = match flavour {
            Flavour::Px4 => px4_custom_mode(4, 3),
            Flavour::ArduPilot => 5,
        };
        Self {
            flavour,
            wall: Duration::from_secs(100),
            boot: 50.0,
            speedup: 1.0,
            mode,
            armed: true,
            // Airborne, 10 m up, a little north-east of home.
            pos_ned: Vector3::new(2.0, 1.0, -10.0),
            stuck: false,
            touchdown_at: None,
            link_up: true,
            next_hb: 50.0,
            next_pos: 50.0,
            sent: Vec::new(),
            events: Vec::new(),
            rows: Vec::new(),
            acks: false,
            ready_at: None,
            report_status: false,
            arm_refusal: mav::MavResult::MAV_RESULT_FAILED,
            takeoff_stop: 5.0,
            takeoff_done_at: None,
            deny_mode: None,
            positions_off: false,
            inbox: Vec::new(),
            lose_next: 0,
            lose_ack_of: None,
            lose_cmd_of: None,
            lost_intervals: Vec::new(),
            streams_on_request: false,
            requested: Vec::new(),
            refuse_takeoffs: 0,
            home_amsl: None,
            ground_amsl: 500.0,
            next_home: 50.0,
            loiter_climb_to: None,
        }
    }

    /// The autopilot restarts: its boot clock starts over, it comes back disarmed on the
    /// ground at home in its boot mode and forgets every stream it was asked for.
    pub fn reboot(&mut self) {
        self.boot = 0.2;
        self.next_hb = 0.2;
        self.next_pos = 0.2;
        self.armed = false;
        self.mode = match self.flavour {
            Flavour::ArduPilot => 0,
            Flavour::Px4 => px4_custom_mode(4, 3),
        };
        self.pos_ned = Vector3::zeros();
        self.takeoff_done_at = None;
        self.touchdown_at = None;
        self.requested.clear();
    }

    fn asked_for(&self, id: u32) -> bool {
        !self.streams_on_request || self.requested.contains(&id)
    }

    /// Metres climbed above home.
    pub fn altitude(&self) -> f64 {
        -self.pos_ned.z
    }

    pub fn start_descent_if_landing(&mut self) {
        let landing = [ModeTarget::Land, ModeTarget::Rtl]
            .into_iter()
            .any(|t| self.flavour.is_mode(self.mode, t));
        self.touchdown_at = landing.then_some(self.boot + 2.0);
    }

    pub fn control_mode(&self) -> u32 {
        self.flavour.custom_mode(ModeTarget::Control)
    }

    pub fn heartbeat(&self) -> MavMessage {
        let mut base = mav::MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
        if self.armed {
            base |= mav::MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
        }
        MavMessage::HEARTBEAT(mav::HEARTBEAT_DATA {
            custom_mode: self.mode,
            mavtype: mav::MavType::MAV_TYPE_QUADROTOR,
            autopilot: match self.flavour {
                Flavour::Px4 => mav::MavAutopilot::MAV_AUTOPILOT_PX4,
                Flavour::ArduPilot => mav::MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
            },
            base_mode: base,
            system_status: mav::MavState::MAV_STATE_ACTIVE,
            mavlink_version: 3,
        })
    }

    pub fn position(&self) -> MavMessage {
        MavMessage::LOCAL_POSITION_NED(mav::LOCAL_POSITION_NED_DATA {
            time_boot_ms: (self.boot * 1000.0) as u32,
            x: self.pos_ned.x as f32,
            y: self.pos_ned.y as f32,
            z: self.pos_ned.z as f32,
            vx: 0.0,
            vy: 0.0,
            vz: 0.0,
        })
    }

    /// GLOBAL_POSITION_INT beside each position when altitudes AMSL are on (`home_amsl`).
    pub fn global_position(&self) -> Option<MavMessage> {
        let home = self.home_amsl?;
        let alt = self.ground_amsl - self.pos_ned.z;
        Some(MavMessage::GLOBAL_POSITION_INT(
            mav::GLOBAL_POSITION_INT_DATA {
                time_boot_ms: (self.boot * 1000.0) as u32,
                lat: 473_977_420,
                lon: 85_455_940,
                alt: (alt * 1000.0).round() as i32,
                relative_alt: ((alt - home) * 1000.0).round() as i32,
                hdg: u16::MAX,
                ..Default::default()
            },
        ))
    }

    pub fn pos_enu(&self) -> Vector3<f64> {
        Vector3::new(30.0, -5.0, 0.0)
            + Vector3::new(self.pos_ned.y, self.pos_ned.x, -self.pos_ned.z)
    }

    pub fn deliver(&mut self, m: &mut VehicleMachine, msg: &MavMessage) {
        m.handle_message(self.wall, ComponentId(1), msg);
    }

    pub fn collect(&mut self, m: &mut VehicleMachine) {
        let state = m.state();
        let outs: Vec<Output> = m.drain_outputs().collect();
        for o in outs {
            match o {
                Output::Send(msg) => {
                    self.react(&msg);
                    self.sent.push(Sent {
                        vt: self.boot,
                        state,
                        msg,
                    });
                }
                Output::Event(e) => self.events.push(e),
                Output::Row(r) => self.rows.push(r),
            }
        }
    }

    pub fn ready(&self) -> bool {
        self.ready_at.is_none_or(|t| self.boot >= t)
    }

    fn ack(&mut self, command: mav::MavCmd, result: mav::MavResult) {
        if self.lose_ack_of == Some(command) {
            self.lose_ack_of = None;
            return;
        }
        if self.acks {
            self.inbox
                .push(MavMessage::COMMAND_ACK(mav::COMMAND_ACK_DATA {
                    command,
                    result,
                    ..Default::default()
                }));
        }
    }

    pub fn text(&mut self, text: &str) {
        self.inbox
            .push(MavMessage::STATUSTEXT(mav::STATUSTEXT_DATA {
                severity: mav::MavSeverity::MAV_SEVERITY_CRITICAL,
                text: text.into(),
                ..Default::default()
            }));
    }

    pub fn sys_status(&self) -> MavMessage {
        let prearm = mav::MavSysStatusSensor::from_bits_truncate(0x1000_0000);
        // PX4 v1.15.4 sets the pre-arm bit in health only, never in present or enabled
        // (measured on its SITL, 2026-12-23); ArduPilot in all three.
        let declared = match self.flavour {
            Flavour::Px4 => mav::MavSysStatusSensor::empty(),
            Flavour::ArduPilot => prearm,
        };
        MavMessage::SYS_STATUS(mav::SYS_STATUS_DATA {
            onboard_control_sensors_present: declared,
            onboard_control_sensors_enabled: declared,
            onboard_control_sensors_health: if self.ready() {
                prearm
            } else {
                mav::MavSysStatusSensor::empty()
            },
            ..Default::default()
        })
    }

    pub fn react(&mut self, msg: &MavMessage) {
        if !self.link_up {
            return;
        }
        use mav::MavResult as R;
        if self.lose_next > 0 {
            self.lose_next -= 1;
            return;
        }
        if let MavMessage::COMMAND_LONG(c) = msg {
            if self.lose_cmd_of == Some(c.command) {
                self.lose_cmd_of = None;
                return;
            }
            if c.command == mav::MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL {
                let id = c.param1 as u32;
                if let Some(k) = self.lost_intervals.iter().position(|&x| x == id) {
                    self.lost_intervals.remove(k);
                    return;
                }
                self.requested.push(id);
            }
        }
        if let MavMessage::REQUEST_DATA_STREAM(_) = msg {
            self.requested.push(32);
        }
        match msg {
            MavMessage::COMMAND_LONG(c) if c.command == mav::MavCmd::MAV_CMD_DO_SET_MODE => {
                let mode = match self.flavour {
                    Flavour::Px4 => px4_custom_mode(c.param2 as u8, c.param3 as u8),
                    Flavour::ArduPilot => c.param2 as u32,
                };
                if self
                    .deny_mode
                    .is_some_and(|t| self.flavour.is_mode(mode, t))
                {
                    self.ack(c.command, R::MAV_RESULT_DENIED);
                    return;
                }
                self.mode = mode;
                self.ack(c.command, R::MAV_RESULT_ACCEPTED);
                self.start_descent_if_landing();
            }
            MavMessage::COMMAND_LONG(c) if c.command == mav::MavCmd::MAV_CMD_NAV_LAND => {
                self.mode = self.flavour.custom_mode(ModeTarget::Land);
                self.ack(c.command, R::MAV_RESULT_ACCEPTED);
                self.start_descent_if_landing();
            }
            MavMessage::COMMAND_LONG(c)
                if c.command == mav::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM =>
            {
                if c.param1 == 1.0 && !self.ready() {
                    let refusal = self.arm_refusal;
                    self.ack(c.command, refusal);
                    if self.flavour == Flavour::ArduPilot {
                        self.text("PreArm: Need 3D Fix");
                    }
                    return;
                }
                self.armed = c.param1 == 1.0;
                if self.armed && self.home_amsl.is_some() {
                    // PX4 sets home where it arms (heard at the next HOME_POSITION).
                    self.home_amsl = Some(self.ground_amsl);
                }
                self.ack(c.command, R::MAV_RESULT_ACCEPTED);
            }
            MavMessage::COMMAND_LONG(c) if c.command == mav::MavCmd::MAV_CMD_NAV_TAKEOFF => {
                let climbing = self.takeoff_done_at.is_some() || self.altitude() > 0.1;
                if self.flavour == Flavour::ArduPilot && climbing {
                    // ArduCopter: "can't takeoff again" once off the ground.
                    self.ack(c.command, R::MAV_RESULT_FAILED);
                    return;
                }
                if self.refuse_takeoffs > 0 {
                    self.refuse_takeoffs -= 1;
                    self.ack(c.command, R::MAV_RESULT_FAILED);
                    return;
                }
                self.ack(c.command, R::MAV_RESULT_ACCEPTED);
                if self.flavour == Flavour::Px4 {
                    self.mode = self.flavour.custom_mode(ModeTarget::Takeoff);
                }
                // Idempotent, as autopilots are: a repeated takeoff does not restart the climb.
                if self.takeoff_done_at.is_none() && self.pos_ned.z > -self.takeoff_stop + 0.1 {
                    self.takeoff_done_at = Some(self.boot + 2.5);
                }
            }
            MavMessage::COMMAND_LONG(c)
                if c.command == mav::MavCmd::MAV_CMD_REQUEST_MESSAGE
                    && c.param1 == 242.0
                    && self.streams_on_request =>
            {
                self.ack(c.command, R::MAV_RESULT_ACCEPTED);
                // Home at 500 m AMSL.
                self.inbox
                    .push(MavMessage::HOME_POSITION(mav::HOME_POSITION_DATA {
                        latitude: 473_977_420,
                        longitude: 85_455_940,
                        altitude: 500_000,
                        ..Default::default()
                    }));
            }
            MavMessage::COMMAND_LONG(c) => self.ack(c.command, R::MAV_RESULT_ACCEPTED),
            MavMessage::SET_POSITION_TARGET_LOCAL_NED(sp)
                if self.mode == self.control_mode() && !self.stuck =>
            {
                self.pos_ned = Vector3::new(f64::from(sp.x), f64::from(sp.y), f64::from(sp.z));
            }
            _ => {}
        }
    }

    /// Runs for `secs` of vehicle time: the machine is ticked every 5 ms of vehicle time.
    pub fn run(&mut self, m: &mut VehicleMachine, secs: f64) {
        let dt = 0.005;
        let steps = (secs / dt).round() as usize;
        for _ in 0..steps {
            self.boot += dt;
            self.wall += Duration::from_secs_f64(dt / self.speedup);
            if self.touchdown_at.is_some_and(|t| self.boot >= t) {
                self.touchdown_at = None;
                self.pos_ned.z = 0.0;
                self.armed = false;
            }
            if let Some(t) = self.takeoff_done_at.filter(|&t| self.boot < t) {
                // A steady climb over the 2.5 s of the takeoff.
                let done = 1.0 - (t - self.boot) / 2.5;
                self.pos_ned.z = -self.takeoff_stop * done.clamp(0.0, 1.0);
            }
            if self.takeoff_done_at.is_some_and(|t| self.boot >= t) {
                self.takeoff_done_at = None;
                self.pos_ned.z = -self.takeoff_stop;
                if self.flavour == Flavour::Px4 {
                    self.mode = self.flavour.custom_mode(ModeTarget::Hold);
                }
            }
            if let Some(to) = self.loiter_climb_to.filter(|_| {
                self.armed && self.takeoff_done_at.is_none() && self.mode != self.control_mode()
            }) {
                if -self.pos_ned.z >= self.takeoff_stop - 0.01 && -self.pos_ned.z < to {
                    self.pos_ned.z = (self.pos_ned.z - 0.2 * dt).max(-to);
                }
            }
            for msg in std::mem::take(&mut self.inbox) {
                if self.link_up {
                    self.deliver(m, &msg);
                }
            }
            if self.link_up && self.boot >= self.next_hb {
                self.next_hb += 1.0;
                let hb = self.heartbeat();
                self.deliver(m, &hb);
                if self.report_status && self.asked_for(1) {
                    let s = self.sys_status();
                    self.deliver(m, &s);
                }
            }
            if self.link_up
                && !self.positions_off
                && self.boot >= self.next_pos
                && self.asked_for(32)
            {
                self.next_pos += 0.05;
                let p = self.position();
                self.deliver(m, &p);
                if let Some(g) = self.global_position() {
                    self.deliver(m, &g);
                }
            }
            if let Some(home) = self
                .home_amsl
                .filter(|_| self.link_up && self.boot >= self.next_home)
            {
                self.next_home += 2.0;
                let h = MavMessage::HOME_POSITION(mav::HOME_POSITION_DATA {
                    latitude: 473_977_420,
                    longitude: 85_455_940,
                    altitude: (home * 1000.0).round() as i32,
                    ..Default::default()
                });
                self.deliver(m, &h);
            }
            m.tick(self.wall);
            self.collect(m);
        }
    }

    pub fn setpoints_after(&self, vt: f64) -> Vec<&Sent> {
        self.sent
            .iter()
            .filter(|s| s.vt > vt && is_setpoint(&s.msg))
            .collect()
    }

    pub fn set_mode_requests(&self, target: ModeTarget) -> Vec<&Sent> {
        let (_, p2, p3) = self.flavour.set_mode_params(target);
        self.sent
            .iter()
            .filter(|s| match &s.msg {
                MavMessage::COMMAND_LONG(c) => {
                    c.command == mav::MavCmd::MAV_CMD_DO_SET_MODE
                        && c.param2 == p2
                        && c.param3 == p3
                }
                _ => false,
            })
            .collect()
    }
}

pub fn is_setpoint(m: &MavMessage) -> bool {
    matches!(
        m,
        MavMessage::SET_POSITION_TARGET_LOCAL_NED(_)
            | MavMessage::SET_POSITION_TARGET_GLOBAL_INT(_)
    )
}

pub fn local(m: &MavMessage) -> Option<&mav::SET_POSITION_TARGET_LOCAL_NED_DATA> {
    match m {
        MavMessage::SET_POSITION_TARGET_LOCAL_NED(sp) => Some(sp),
        _ => None,
    }
}

pub fn sp_ned(s: &Sent) -> Vector3<f64> {
    let sp = local(&s.msg).map_or(Vector3::repeat(f64::NAN), |sp| {
        Vector3::new(f64::from(sp.x), f64::from(sp.y), f64::from(sp.z))
    });
    sp
}

pub fn machine(plan: SharedTrajectory, safety: SafetyLimits) -> VehicleMachine {
    VehicleMachine::new(config(safety), plan)
}

/// Discovers, starts and flies until the machine is patrolling.
pub fn to_patrol(f: &mut Fake, m: &mut VehicleMachine) {
    f.run(m, 1.5);
    assert_eq!(m.state(), State::Ready);
    m.command(f.wall, VehicleCommand::Start)
        .expect("start accepted");
    f.collect(m);
    for _ in 0..120 {
        f.run(m, 0.5);
        if m.state() == State::Patrol {
            return;
        }
    }
    panic!("never reached Patrol: {:?}", m.state());
}

pub fn transitions(f: &Fake) -> Vec<(State, State)> {
    f.events
        .iter()
        .filter_map(|e| match e {
            VehicleEvent::Transition { from, to, .. } => Some((*from, *to)),
            _ => None,
        })
        .collect()
}

/// Flies the circle with a global origin, the vehicle hovering 5 m above a 500 m AMSL home on
/// the circle's first point: (state, plan time, setpoint) of every setpoint sent; the EKF
/// origin (if any) is reported 30 m east and 2 m below the mission's axis base.
pub fn fly_global(
    flavour: Flavour,
    ekf_origin: bool,
) -> (Vec<(State, f64, MavMessage)>, LocalLevelFrame, GeoPoint) {
    let origin = GeoPoint::new(47.397742, 8.545594, 490.0);
    let frame = LocalLevelFrame::new(origin);
    let ekf = frame.enu_to_geodetic(Vector3::new(30.0, 0.0, -2.0));
    let mut cfg = config(limits());
    cfg.origin = Origin::Global(origin);
    let plan = circle(20.0);
    let mut m = VehicleMachine::new(cfg, shared(plan));
    let here = frame.enu_to_geodetic(Vector3::new(20.0, 0.0, 15.0));
    let (lat, lon) = here.to_deg_e7();
    let mut fake = Fake::new(flavour);
    fake.mode = fake
        .flavour
        .custom_mode(hyperpatrol::vehicle::ModeTarget::Control);
    let mut wall = Duration::from_secs(10);
    let mut boot_ms = 20_000u32;
    let mut sent = Vec::new();
    for i in 0..400u32 {
        wall += Duration::from_millis(50);
        boot_ms += 50;
        if i % 20 == 0 {
            m.handle_message(wall, ComponentId(1), &fake.heartbeat());
            m.handle_message(
                wall,
                ComponentId(1),
                &MavMessage::HOME_POSITION(mav::HOME_POSITION_DATA {
                    altitude: 500_000,
                    ..Default::default()
                }),
            );
            if ekf_origin {
                let (elat, elon) = ekf.to_deg_e7();
                m.handle_message(
                    wall,
                    ComponentId(1),
                    &MavMessage::GPS_GLOBAL_ORIGIN(mav::GPS_GLOBAL_ORIGIN_DATA {
                        latitude: elat,
                        longitude: elon,
                        altitude: (ekf.alt_m * 1000.0).round() as i32,
                        ..Default::default()
                    }),
                );
            }
        }
        m.handle_message(
            wall,
            ComponentId(1),
            &MavMessage::GLOBAL_POSITION_INT(mav::GLOBAL_POSITION_INT_DATA {
                time_boot_ms: boot_ms,
                lat,
                lon,
                alt: 505_000,
                relative_alt: 5_000,
                hdg: u16::MAX,
                ..Default::default()
            }),
        );
        if i == 30 {
            assert_eq!(m.state(), State::Ready);
            m.command(wall, VehicleCommand::Start).expect("start");
        }
        m.tick(wall);
        let (state, t) = (m.state(), m.plan_time());
        for o in m.drain_outputs() {
            if let Output::Send(msg) = o {
                if is_setpoint(&msg) {
                    sent.push((state, t, msg));
                }
            }
        }
    }
    (sent, frame, ekf)
}

/// A disarmed vehicle on the ground at home in its boot mode, answering commands.
pub fn on_ground(flavour: Flavour) -> Fake {
    let mut f = Fake::new(flavour);
    f.armed = false;
    f.mode = match flavour {
        Flavour::ArduPilot => 0,
        Flavour::Px4 => px4_custom_mode(4, 3),
    };
    f.pos_ned = Vector3::zeros();
    f.acks = true;
    f
}

/// A machine whose mission takes off to 5 m (fence floor 1 m) and flies a 20 m circle.
pub fn takeoff_machine() -> VehicleMachine {
    let mut safety = limits();
    safety.takeoff_alt = Some(5.0);
    safety.min_alt = 1.0;
    machine(shared(circle(20.0)), safety)
}
