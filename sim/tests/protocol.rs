//! Protocol and flight-stack behaviour of one simulated vehicle, driven sans I/O: messages go
//! straight into `SimVehicle::handle`, physics advances with `step`, telemetry comes out of
//! `poll`, all on simulated time.

#![allow(deprecated)] // REQUEST_DATA_STREAM and friends are what the clients send.

use hyperpatrol_sim::model::QuadModel;
use hyperpatrol_sim::protocol::{
    BootTimes, Dest, Flavor, LinkId, MavMessage, Outgoing, SimVehicle, VehicleConfig,
};
use mavlink::dialects::ardupilotmega::{
    MavCmd, MavDataStream, MavFrame, MavLandedState, MavMissionResult, MavMissionType, MavModeFlag,
    MavParamType, MavResult, MavState, PositionTargetTypemask, COMMAND_INT_DATA, COMMAND_LONG_DATA,
    MISSION_CLEAR_ALL_DATA, MISSION_COUNT_DATA, MISSION_ITEM_INT_DATA, MISSION_REQUEST_INT_DATA,
    MISSION_REQUEST_LIST_DATA, PARAM_REQUEST_LIST_DATA, PARAM_REQUEST_READ_DATA, PARAM_SET_DATA,
    REQUEST_DATA_STREAM_DATA, SET_POSITION_TARGET_GLOBAL_INT_DATA,
    SET_POSITION_TARGET_LOCAL_NED_DATA, TIMESYNC_DATA,
};

const GCS: (u8, u8) = (255, 190);
const LINK: LinkId = LinkId(0);
const DT: f64 = 1.0 / 400.0;
const STEP_US: u64 = 2_500;
/// Telemetry is collected every this many physics steps (100 Hz).
const POLL_EVERY: u64 = 4;

/// Position-only type_mask (pymavlink scripts), 0x0DF8.
const MASK_POS: u16 = 3576;
/// Position + yaw (MAVSDK), 0x09F8.
const MASK_POS_YAW: u16 = 2552;
/// Velocity only, 0x0DC7.
const MASK_VEL: u16 = 0x0DC7;

struct Sim {
    v: SimVehicle,
    now_us: u64,
    steps: u64,
    /// Everything the vehicle sent since the last `take`.
    sent: Vec<Outgoing>,
}

impl Sim {
    fn new(flavor: Flavor) -> Sim {
        Sim::with(flavor, |_| {})
    }

    fn with(flavor: Flavor, tweak: impl FnOnce(&mut VehicleConfig)) -> Sim {
        let mut cfg = VehicleConfig::new(1, flavor, QuadModel::default_quad());
        cfg.boot = BootTimes::all_at(1.0);
        tweak(&mut cfg);
        let mut v = SimVehicle::new(cfg);
        v.attach_link(LINK);
        Sim {
            v,
            now_us: 0,
            steps: 0,
            sent: Vec::new(),
        }
    }

    /// Deliver one message from the GCS on LINK; returns the immediate replies.
    fn send(&mut self, msg: MavMessage) -> Vec<Outgoing> {
        self.send_from(LINK, GCS, msg)
    }

    fn send_from(&mut self, link: LinkId, sender: (u8, u8), msg: MavMessage) -> Vec<Outgoing> {
        let mut out = Vec::new();
        self.v.handle(self.now_us, link, sender, &msg, &mut out);
        self.sent.extend(out.iter().cloned());
        out
    }

    fn tick(&mut self) {
        self.now_us += STEP_US;
        self.v.step(self.now_us, DT);
        self.steps += 1;
        if self.steps.is_multiple_of(POLL_EVERY) {
            let mut out = Vec::new();
            self.v.poll(self.now_us, &mut out);
            self.sent.extend(out);
        }
    }

    fn run(&mut self, secs: f64) {
        let n = (secs / DT).round() as u64;
        for _ in 0..n {
            self.tick();
        }
    }

    /// Step until `done` holds (checked every 10 ms) or `max_secs` pass; true if it held.
    fn run_until(&mut self, max_secs: f64, mut done: impl FnMut(&Sim) -> bool) -> bool {
        let n = (max_secs / DT).round() as u64;
        for i in 0..n {
            if i.is_multiple_of(4) && done(self) {
                return true;
            }
            self.tick();
        }
        done(self)
    }

    /// Stream a setpoint at 20 Hz while stepping for `secs`.
    fn stream(&mut self, secs: f64, msg: &MavMessage) {
        let n = (secs / DT).round() as u64;
        for i in 0..n {
            if i.is_multiple_of(20) {
                self.send(msg.clone());
            }
            self.tick();
        }
    }

    fn take(&mut self) -> Vec<Outgoing> {
        std::mem::take(&mut self.sent)
    }

    fn alt(&self) -> f64 {
        -self.v.truth().pos.z
    }

    /// Wait for the GPS fix, set `mode`, arm.
    fn ready_and_armed(&mut self, mode: Option<MavMessage>) {
        self.run(1.2);
        if let Some(m) = mode {
            assert_eq!(
                ack_result(&self.send(m)),
                Some(MavResult::MAV_RESULT_ACCEPTED)
            );
        }
        assert_eq!(
            ack_result(&self.send(arm(true))),
            Some(MavResult::MAV_RESULT_ACCEPTED)
        );
        assert!(self.v.armed());
    }

    /// ArduPilot: GUIDED, arm, take off to `alt` and wait until there.
    fn apm_airborne(&mut self, alt: f64) {
        self.ready_and_armed(Some(apm_mode(4)));
        let r = self.send(cmd_long(
            MavCmd::MAV_CMD_NAV_TAKEOFF,
            [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, alt as f32],
        ));
        assert_eq!(ack_result(&r), Some(MavResult::MAV_RESULT_ACCEPTED));
        assert!(
            self.run_until(30.0, |s| (s.alt() - alt).abs() < 0.3),
            "alt {}",
            self.alt()
        );
        self.run(2.0);
    }
}

fn cmd_long(command: MavCmd, p: [f32; 7]) -> MavMessage {
    MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        param1: p[0],
        param2: p[1],
        param3: p[2],
        param4: p[3],
        param5: p[4],
        param6: p[5],
        param7: p[6],
        command,
        target_system: 1,
        target_component: 1,
        confirmation: 0,
    })
}

fn arm(on: bool) -> MavMessage {
    cmd_long(
        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        [if on { 1.0 } else { 0.0 }, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    )
}

fn apm_mode(n: u32) -> MavMessage {
    cmd_long(
        MavCmd::MAV_CMD_DO_SET_MODE,
        [1.0, n as f32, 0.0, 0.0, 0.0, 0.0, 0.0],
    )
}

fn px4_mode(main: u8, sub: u8) -> MavMessage {
    // pymavlink's PX4 encoding: base flags 29 in param1 (must be ignored).
    cmd_long(
        MavCmd::MAV_CMD_DO_SET_MODE,
        [29.0, f32::from(main), f32::from(sub), 0.0, 0.0, 0.0, 0.0],
    )
}

fn local_target(mask: u16, frame: MavFrame, pos: [f32; 3], vel: [f32; 3]) -> MavMessage {
    MavMessage::SET_POSITION_TARGET_LOCAL_NED(SET_POSITION_TARGET_LOCAL_NED_DATA {
        time_boot_ms: 0,
        x: pos[0],
        y: pos[1],
        z: pos[2],
        vx: vel[0],
        vy: vel[1],
        vz: vel[2],
        afx: 0.0,
        afy: 0.0,
        afz: 0.0,
        yaw: 0.0,
        yaw_rate: 0.0,
        type_mask: PositionTargetTypemask::from_bits_retain(mask),
        target_system: 1,
        target_component: 1,
        coordinate_frame: frame,
    })
}

fn ned_target(x: f32, y: f32, z: f32) -> MavMessage {
    local_target(MASK_POS, MavFrame::MAV_FRAME_LOCAL_NED, [x, y, z], [0.0; 3])
}

fn acks(out: &[Outgoing]) -> Vec<(MavCmd, MavResult, Dest)> {
    out.iter()
        .filter_map(|o| match &o.msg {
            MavMessage::COMMAND_ACK(a) => Some((a.command, a.result, o.dest)),
            _ => None,
        })
        .collect()
}

fn ack_result(out: &[Outgoing]) -> Option<MavResult> {
    let a = acks(out);
    assert!(a.len() <= 1, "more than one ACK: {a:?}");
    a.first().map(|a| a.1)
}

fn statustexts(out: &[Outgoing]) -> Vec<String> {
    out.iter()
        .filter_map(|o| match &o.msg {
            MavMessage::STATUSTEXT(t) => Some(t.text.to_str().unwrap_or("").to_string()),
            _ => None,
        })
        .collect()
}

fn heartbeats(out: &[Outgoing]) -> Vec<mavlink::dialects::ardupilotmega::HEARTBEAT_DATA> {
    out.iter()
        .filter_map(|o| match &o.msg {
            MavMessage::HEARTBEAT(h) => Some(h.clone()),
            _ => None,
        })
        .collect()
}

fn count(out: &[Outgoing], name: &str) -> usize {
    use mavlink::Message;
    out.iter().filter(|o| o.msg.message_name() == name).count()
}

fn last_global(
    out: &[Outgoing],
) -> Option<mavlink::dialects::ardupilotmega::GLOBAL_POSITION_INT_DATA> {
    out.iter().rev().find_map(|o| match &o.msg {
        MavMessage::GLOBAL_POSITION_INT(g) => Some(g.clone()),
        _ => None,
    })
}

fn request_all_streams(s: &mut Sim, rate: u16) {
    let r = s.send(MavMessage::REQUEST_DATA_STREAM(REQUEST_DATA_STREAM_DATA {
        req_message_rate: rate,
        target_system: 1,
        target_component: 0,
        req_stream_id: MavDataStream::MAV_DATA_STREAM_ALL,
        start_stop: 1,
    }));
    assert!(
        acks(&r).is_empty(),
        "REQUEST_DATA_STREAM is not a command: no ACK"
    );
}

/// Great-circle offset (north, east) in metres between two points on a 6371 km sphere: an
/// independent check of the simulator's geodesy.
fn sphere_offset(lat0: f64, lon0: f64, lat1: f64, lon1: f64) -> (f64, f64) {
    let r = 6_371_000.0;
    let (p0, p1) = (lat0.to_radians(), lat1.to_radians());
    let dl = (lon1 - lon0).to_radians();
    let a = ((p1 - p0) / 2.0).sin().powi(2) + p0.cos() * p1.cos() * (dl / 2.0).sin().powi(2);
    let d = 2.0 * r * a.sqrt().asin();
    let brg = (dl.sin() * p1.cos()).atan2(p0.cos() * p1.sin() - p0.sin() * p1.cos() * dl.cos());
    (d * brg.cos(), d * brg.sin())
}

// ----- heartbeat and identity -----------------------------------------------------------------

#[test]
fn heartbeat_encodes_each_flavour() {
    let mut px4 = Sim::new(Flavor::Px4);
    px4.run(0.05);
    let hb = heartbeats(&px4.take());
    let h = hb.first().expect("PX4 heartbeat at once");
    assert_eq!(h.custom_mode, 50_593_792, "AUTO.LOITER");
    assert_eq!(h.autopilot as u32, 12);
    assert_eq!(h.mavtype as u32, 2);
    assert!(h
        .base_mode
        .contains(MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED));
    assert!(!h
        .base_mode
        .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED));
    assert_eq!(h.system_status, MavState::MAV_STATE_STANDBY);

    let mut apm = Sim::new(Flavor::ArduPilot);
    apm.run(0.05);
    let hb = heartbeats(&apm.take());
    let h = hb.first().expect("ArduPilot heartbeat at once");
    assert_eq!(h.custom_mode, 0, "STABILIZE");
    assert_eq!(h.autopilot as u32, 3);
    assert_eq!(h.mavtype as u32, 2);
    assert!(h
        .base_mode
        .contains(MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED));

    // 1 Hz.
    apm.run(10.0);
    let n = heartbeats(&apm.take()).len();
    assert!((9..=11).contains(&n), "{n} heartbeats in 10 s");

    // Arming and mode changes send an extra heartbeat at once, showing the new state.
    apm.run(0.5);
    let out = apm.send(apm_mode(4));
    let hb = heartbeats(&out);
    assert_eq!(
        hb.last().map(|h| h.custom_mode),
        Some(4),
        "GUIDED heartbeat right after the ACK"
    );
    let out = apm.send(arm(true));
    let h = heartbeats(&out).pop().expect("heartbeat after arming");
    assert!(h.base_mode.contains(
        MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED | MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    ));
    assert_eq!(h.system_status, MavState::MAV_STATE_ACTIVE);
    assert!(out
        .iter()
        .all(|o| o.dest == Dest::All || matches!(o.msg, MavMessage::COMMAND_ACK(_))));
}

#[test]
fn px4_mode_encoding_round_trips_through_do_set_mode() {
    let mut s = Sim::new(Flavor::Px4);
    s.run(1.2);
    for (main, sub, name) in [
        (3u8, 0u8, "POSCTL"),
        (4, 6, "AUTO.LAND"),
        (4, 3, "AUTO.LOITER"),
        (2, 0, "ALTCTL"),
    ] {
        let out = s.send(px4_mode(main, sub));
        assert_eq!(
            ack_result(&out),
            Some(MavResult::MAV_RESULT_ACCEPTED),
            "{name}"
        );
        let h = heartbeats(&out)
            .pop()
            .expect("heartbeat after a mode change");
        assert_eq!(
            h.custom_mode,
            (u32::from(main) << 16) | (u32::from(sub) << 24)
        );
        assert_eq!(s.v.mode_name(), name);
    }
    // Unknown modes fail and leave the mode alone.
    let out = s.send(px4_mode(42, 0));
    assert_eq!(ack_result(&out), Some(MavResult::MAV_RESULT_FAILED));
    assert_eq!(s.v.mode_name(), "ALTCTL");
}

// ----- command ACK rules ------------------------------------------------------------------------

#[test]
fn every_copy_of_a_command_is_acked_to_its_sender() {
    let mut s = Sim::new(Flavor::Px4);
    s.run(1.2);
    let other = LinkId(7);
    s.v.attach_link(other);
    let cmds = [
        cmd_long(
            MavCmd::MAV_CMD_REQUEST_MESSAGE,
            [148.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        ),
        cmd_long(
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            [245.0, 1.0e6, 0.0, 0.0, 0.0, 0.0, 0.0],
        ),
        px4_mode(4, 3),
        cmd_long(
            MavCmd::MAV_CMD_REQUEST_MESSAGE,
            [242.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        ),
    ];
    for c in &cmds {
        let MavMessage::COMMAND_LONG(d) = c else {
            unreachable!()
        };
        // MAVSDK sends each command up to 4 times with confirmation 0.
        for _ in 0..4 {
            let out = s.send_from(other, (1, 195), c.clone());
            let a = acks(&out);
            assert_eq!(a.len(), 1);
            assert_eq!(a[0].0, d.command);
            assert_eq!(a[0].1, MavResult::MAV_RESULT_ACCEPTED);
            assert_eq!(
                a[0].2,
                Dest::Link(other),
                "ACK goes back where the command came from"
            );
        }
    }
    // REQUEST_MESSAGE follows its ACK with the message itself.
    let out = s.send(cmd_long(
        MavCmd::MAV_CMD_REQUEST_MESSAGE,
        [148.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    ));
    let ack_at = out
        .iter()
        .position(|o| matches!(o.msg, MavMessage::COMMAND_ACK(_)))
        .expect("ack");
    let ver_at = out
        .iter()
        .position(|o| matches!(o.msg, MavMessage::AUTOPILOT_VERSION(_)))
        .expect("version");
    assert!(ack_at < ver_at);
    let MavMessage::AUTOPILOT_VERSION(v) = &out[ver_at].msg else {
        unreachable!()
    };
    let caps = v.capabilities.bits();
    for bit in [0x4u64, 0x8, 0x80, 0x100, 0x2000, 0x10] {
        assert!(caps & bit != 0, "capability {bit:#x} in {caps:#x}");
    }
    assert_eq!(caps & 0x20000, 0, "PX4 encodes params bytewise, not C-cast");
    let out = s.send(cmd_long(
        MavCmd::MAV_CMD_REQUEST_MESSAGE,
        [242.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    ));
    assert_eq!(count(&out, "HOME_POSITION"), 1);

    // COMMAND_INT is handled like COMMAND_LONG.
    let out = s.send(MavMessage::COMMAND_INT(COMMAND_INT_DATA {
        command: MavCmd::MAV_CMD_REQUEST_MESSAGE,
        param1: 148.0,
        target_system: 1,
        target_component: 0,
        ..Default::default()
    }));
    assert_eq!(
        acks(&out).first().map(|a| (a.0, a.1)),
        Some((
            MavCmd::MAV_CMD_REQUEST_MESSAGE,
            MavResult::MAV_RESULT_ACCEPTED
        ))
    );
    assert_eq!(count(&out, "AUTOPILOT_VERSION"), 1);
}

#[test]
fn command_ack_is_addressed_to_the_requester() {
    let mut s = Sim::new(Flavor::ArduPilot);
    s.run(1.2);
    let request = cmd_long(
        MavCmd::MAV_CMD_REQUEST_MESSAGE,
        [148.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    );
    // A GCS, a MAVSDK companion computer sharing the vehicle's sysid, and a pymavlink script
    // (source component 0): each ACK names its own requester, accepted or not.
    for sender in [GCS, (1, 195), (255, 0)] {
        for (cmd, result) in [
            (request.clone(), MavResult::MAV_RESULT_ACCEPTED),
            (
                cmd_long(MavCmd::MAV_CMD_DO_SET_SERVO, [0.0; 7]),
                MavResult::MAV_RESULT_UNSUPPORTED,
            ),
        ] {
            let out = s.send_from(LINK, sender, cmd);
            let a: Vec<_> = out
                .iter()
                .filter_map(|o| match &o.msg {
                    MavMessage::COMMAND_ACK(a) => Some(a),
                    _ => None,
                })
                .collect();
            assert_eq!(a.len(), 1, "{out:?}");
            assert_eq!(a[0].result, result);
            assert_eq!(
                (a[0].target_system, a[0].target_component),
                sender,
                "{:?}",
                a[0]
            );
        }
    }
    // A TIMESYNC answer is addressed the same way.
    let out = s.send_from(
        LINK,
        (1, 195),
        MavMessage::TIMESYNC(TIMESYNC_DATA {
            tc1: 0,
            ts1: 7,
            ..Default::default()
        }),
    );
    assert!(
        matches!(&out[0].msg, MavMessage::TIMESYNC(t) if (t.target_system, t.target_component) == (1, 195)),
        "{out:?}"
    );
}

#[test]
fn unknown_commands_are_unsupported_and_foreign_ones_ignored() {
    let mut s = Sim::new(Flavor::ArduPilot);
    let out = s.send(cmd_long(
        MavCmd::MAV_CMD_DO_SET_SERVO,
        [5.0, 1500.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    ));
    assert_eq!(
        acks(&out),
        vec![(
            MavCmd::MAV_CMD_DO_SET_SERVO,
            MavResult::MAV_RESULT_UNSUPPORTED,
            Dest::Link(LINK)
        )]
    );
    // Addressed to another system or component: dropped silently.
    let mut other = cmd_long(MavCmd::MAV_CMD_DO_SET_SERVO, [0.0; 7]);
    if let MavMessage::COMMAND_LONG(d) = &mut other {
        d.target_system = 2;
    }
    assert!(s.send(other).is_empty());
    let mut gimbal = cmd_long(MavCmd::MAV_CMD_DO_SET_SERVO, [0.0; 7]);
    if let MavMessage::COMMAND_LONG(d) = &mut gimbal {
        d.target_component = 154;
    }
    assert!(s.send(gimbal).is_empty());
    assert_eq!(s.v.not_for_us(), 2);
}

// ----- arming -------------------------------------------------------------------------------

#[test]
fn arming_is_refused_with_a_reason_until_the_gps_has_a_fix() {
    for (flavor, result, text) in [
        (Flavor::ArduPilot, MavResult::MAV_RESULT_FAILED, "PreArm: "),
        (
            Flavor::Px4,
            MavResult::MAV_RESULT_TEMPORARILY_REJECTED,
            "Arming denied: ",
        ),
    ] {
        let mut s = Sim::new(flavor);
        s.run(0.2);
        let out = s.send(arm(true));
        assert_eq!(ack_result(&out), Some(result), "{flavor:?}");
        let texts = statustexts(&out);
        assert!(texts.iter().any(|t| t.starts_with(text)), "{texts:?}");
        assert!(!s.v.armed());
        // Health in SYS_STATUS says the same: no GPS, no pre-arm.
        s.take();
        request_all_streams(&mut s, 2);
        s.run(0.6);
        let sys = s.take().into_iter().find_map(|o| match o.msg {
            MavMessage::SYS_STATUS(d) => Some(d),
            _ => None,
        });
        let sys = sys.expect("SYS_STATUS");
        assert_eq!(sys.onboard_control_sensors_health.bits() & 0x1000_0020, 0);

        s.run(0.5);
        let out = s.send(arm(true));
        assert_eq!(
            ack_result(&out),
            Some(MavResult::MAV_RESULT_ACCEPTED),
            "{flavor:?} after the fix"
        );
        assert!(s.v.armed());
        s.run(0.6);
        let sys = s.take().into_iter().rev().find_map(|o| match o.msg {
            MavMessage::SYS_STATUS(d) => Some(d),
            _ => None,
        });
        let bits = sys
            .expect("SYS_STATUS")
            .onboard_control_sensors_health
            .bits();
        assert_eq!(
            bits & 0x1000_0020,
            0x1000_0020,
            "GPS and PREARM healthy: {bits:#x}"
        );
    }
}

#[test]
fn disarm_in_the_air_needs_force_and_idle_vehicles_disarm_themselves() {
    let mut s = Sim::new(Flavor::ArduPilot);
    s.apm_airborne(5.0);
    let out = s.send(arm(false));
    assert_eq!(ack_result(&out), Some(MavResult::MAV_RESULT_DENIED));
    assert!(!statustexts(&out).is_empty());
    assert!(s.v.armed());
    let forced = cmd_long(
        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        [0.0, 21196.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    );
    assert_eq!(
        ack_result(&s.send(forced)),
        Some(MavResult::MAV_RESULT_ACCEPTED)
    );
    assert!(!s.v.armed());

    // DISARM_DELAY: armed on the ground without taking off.
    let mut s = Sim::new(Flavor::ArduPilot);
    s.ready_and_armed(Some(apm_mode(4)));
    s.run(8.0);
    assert!(s.v.armed(), "still inside DISARM_DELAY (10 s)");
    assert!(
        s.run_until(3.0, |s| !s.v.armed()),
        "auto-disarmed after 10 s"
    );
    // ... and 0 disables it.
    let mut s = Sim::new(Flavor::ArduPilot);
    assert!(s.v.set_param("DISARM_DELAY", 0.0));
    s.ready_and_armed(Some(apm_mode(4)));
    s.run(15.0);
    assert!(s.v.armed());
}

// ----- takeoff, position targets, landing --------------------------------------------------------

#[test]
fn ardupilot_takeoff_outside_guided_or_disarmed_fails() {
    let mut s = Sim::new(Flavor::ArduPilot);
    s.ready_and_armed(None); // STABILIZE
    let takeoff = cmd_long(
        MavCmd::MAV_CMD_NAV_TAKEOFF,
        [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 10.0],
    );
    assert_eq!(
        ack_result(&s.send(takeoff.clone())),
        Some(MavResult::MAV_RESULT_FAILED)
    );
    let mut s = Sim::new(Flavor::ArduPilot);
    s.run(1.2);
    assert_eq!(
        ack_result(&s.send(apm_mode(4))),
        Some(MavResult::MAV_RESULT_ACCEPTED)
    );
    assert_eq!(
        ack_result(&s.send(takeoff)),
        Some(MavResult::MAV_RESULT_FAILED),
        "disarmed"
    );
    s.run(2.0);
    assert!(s.alt() < 0.01);
}

#[test]
fn guided_flight_takeoff_target_global_position_and_land() {
    let mut s = Sim::new(Flavor::ArduPilot);
    s.ready_and_armed(Some(apm_mode(4)));
    let r = s.send(cmd_long(
        MavCmd::MAV_CMD_NAV_TAKEOFF,
        [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 10.0],
    ));
    assert_eq!(ack_result(&r), Some(MavResult::MAV_RESULT_ACCEPTED));
    request_all_streams(&mut s, 10);
    s.run(3.0);
    let landed: Vec<_> = s
        .take()
        .into_iter()
        .filter_map(|o| match o.msg {
            MavMessage::EXTENDED_SYS_STATE(e) => Some(e.landed_state),
            _ => None,
        })
        .collect();
    assert!(
        landed.contains(&MavLandedState::MAV_LANDED_STATE_TAKEOFF),
        "{landed:?}"
    );
    s.run(12.0);
    assert!((s.alt() - 10.0).abs() < 0.5, "altitude {}", s.alt());
    assert_eq!(s.v.mode_name(), "GUIDED");

    // One position target, not streamed: reached and held.
    s.send(ned_target(20.0, 10.0, -15.0));
    assert!(
        s.run_until(30.0, |s| (s.v.truth().pos
            - nalgebra::Vector3::new(20.0, 10.0, -15.0))
        .norm()
            < 0.5),
        "at {:?}",
        s.v.truth().pos
    );
    s.run(3.0);
    s.take();
    s.run(0.5);
    let recent = s.take();
    let echo = recent.iter().rev().find_map(|o| match &o.msg {
        MavMessage::POSITION_TARGET_LOCAL_NED(t) => Some(t.clone()),
        _ => None,
    });
    let echo = echo.expect("the target is echoed");
    assert_eq!((echo.x, echo.y, echo.z), (20.0, 10.0, -15.0));
    assert_eq!(echo.type_mask.bits() & 0b111, 0, "position is controlled");
    let g = last_global(&recent).expect("GLOBAL_POSITION_INT");
    let (home_lat, home_lon, home_alt) = (-35.363261, 149.165230, 584.0);
    let (n, e) = sphere_offset(
        home_lat,
        home_lon,
        f64::from(g.lat) * 1e-7,
        f64::from(g.lon) * 1e-7,
    );
    assert!(
        (n - 20.0).abs() < 0.5 && (e - 10.0).abs() < 0.5,
        "offset ({n}, {e})"
    );
    assert!(
        (f64::from(g.alt) / 1000.0 - (home_alt + 15.0)).abs() < 0.5,
        "alt {}",
        g.alt
    );
    assert!((f64::from(g.relative_alt) / 1000.0 - 15.0).abs() < 0.5);

    // LAND: descend, report landing, touch down and disarm.
    let r = s.send(cmd_long(
        MavCmd::MAV_CMD_NAV_LAND,
        [0.0, 0.0, 0.0, f32::NAN, 0.0, 0.0, 0.0],
    ));
    assert_eq!(ack_result(&r), Some(MavResult::MAV_RESULT_ACCEPTED));
    assert_eq!(s.v.mode_name(), "LAND");
    s.run(2.0);
    let saw_landing = s
        .take()
        .iter()
        .any(|o| matches!(&o.msg, MavMessage::EXTENDED_SYS_STATE(e) if e.landed_state == MavLandedState::MAV_LANDED_STATE_LANDING));
    assert!(saw_landing);
    assert!(
        s.run_until(60.0, |s| !s.v.armed()),
        "disarmed on touchdown, alt {}",
        s.alt()
    );
    assert!(s.v.truth().landed);
    let p = s.v.truth().pos;
    assert!(
        (p.x - 20.0).abs() < 1.0 && (p.y - 10.0).abs() < 1.0,
        "landed where it was: {p:?}"
    );
    s.take();
    s.run(1.1);
    let out = s.take();
    assert!(out
        .iter()
        .any(|o| matches!(&o.msg, MavMessage::EXTENDED_SYS_STATE(e) if e.landed_state == MavLandedState::MAV_LANDED_STATE_ON_GROUND)));
    assert!(heartbeats(&out).iter().all(|h| !h
        .base_mode
        .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED)));
}

#[test]
fn ardupilot_guided_keeps_the_last_position_but_velocity_targets_time_out() {
    let mut s = Sim::new(Flavor::ArduPilot);
    s.apm_airborne(8.0);
    s.send(local_target(
        MASK_POS_YAW,
        MavFrame::MAV_FRAME_LOCAL_NED,
        [-10.0, 5.0, -8.0],
        [0.0; 3],
    ));
    s.run(40.0);
    assert_eq!(s.v.mode_name(), "GUIDED");
    let p = s.v.truth().pos;
    assert!(
        (p - nalgebra::Vector3::new(-10.0, 5.0, -8.0)).norm() < 0.3,
        "held {p:?}"
    );

    // A velocity target flies for GUID_TIMEOUT (3 s) and then the vehicle stops.
    s.send(local_target(
        MASK_VEL,
        MavFrame::MAV_FRAME_LOCAL_NED,
        [0.0; 3],
        [2.0, 0.0, 0.0],
    ));
    s.run(2.5);
    assert!(s.v.truth().vel.x > 1.5, "moving at {:?}", s.v.truth().vel);
    s.run(4.0);
    assert!(
        s.v.truth().vel.norm() < 0.3,
        "stopped: {:?}",
        s.v.truth().vel
    );
    let stop = s.v.truth().pos;
    s.run(5.0);
    assert!(
        (s.v.truth().pos - stop).norm() < 1.0,
        "holding after the timeout"
    );

    // Targets outside GUIDED are not flown (but counted).
    let before = s.v.setpoints_received();
    assert_eq!(
        ack_result(&s.send(apm_mode(5))),
        Some(MavResult::MAV_RESULT_ACCEPTED)
    );
    let here = s.v.truth().pos;
    s.send(ned_target(30.0, 30.0, -8.0));
    s.run(5.0);
    assert!((s.v.truth().pos - here).norm() < 1.0);
    assert_eq!(s.v.setpoints_received(), before + 1);
    assert_eq!(s.v.setpoints_from(GCS), before + 1);
    assert_eq!(s.v.setpoints_from((9, 9)), 0);
}

#[test]
fn global_and_body_frame_targets_are_resolved() {
    let mut s = Sim::new(Flavor::ArduPilot);
    s.apm_airborne(10.0);
    // 30 m north, 0 east, 12 m above home, by lat/lon (frame 6, relative altitude).
    let lat: f64 = -35.363261 + 30.0 / 110_950.0;
    s.send(MavMessage::SET_POSITION_TARGET_GLOBAL_INT(
        SET_POSITION_TARGET_GLOBAL_INT_DATA {
            lat_int: (lat * 1e7).round() as i32,
            lon_int: (149.165230f64 * 1e7).round() as i32,
            alt: 12.0,
            type_mask: PositionTargetTypemask::from_bits_retain(MASK_POS),
            target_system: 1,
            target_component: 0,
            coordinate_frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            ..Default::default()
        },
    ));
    assert!(
        s.run_until(30.0, |s| (s.v.truth().pos
            - nalgebra::Vector3::new(30.0, 0.0, -12.0))
        .norm()
            < 0.5),
        "{:?}",
        s.v.truth().pos
    );
    // LOCAL_OFFSET_NED: 5 m east of where it is.
    let here = s.v.truth().pos;
    s.send(local_target(
        MASK_POS,
        MavFrame::MAV_FRAME_LOCAL_OFFSET_NED,
        [0.0, 5.0, 0.0],
        [0.0; 3],
    ));
    let goal = here + nalgebra::Vector3::new(0.0, 5.0, 0.0);
    assert!(s.run_until(20.0, |s| (s.v.truth().pos - goal).norm() < 0.5));
}

// ----- PX4 offboard -------------------------------------------------------------------------------

#[test]
fn px4_offboard_needs_a_setpoint_stream() {
    let mut s = Sim::new(Flavor::Px4);
    s.run(1.2);
    let out = s.send(px4_mode(6, 0));
    let r = ack_result(&out);
    assert!(
        matches!(
            r,
            Some(MavResult::MAV_RESULT_TEMPORARILY_REJECTED | MavResult::MAV_RESULT_DENIED)
        ),
        "{r:?}"
    );
    assert_eq!(s.v.mode_name(), "AUTO.LOITER");
    // One stray setpoint long ago is no stream.
    s.send(ned_target(0.0, 0.0, -5.0));
    s.run(2.0);
    assert!(matches!(
        ack_result(&s.send(px4_mode(6, 0))),
        Some(MavResult::MAV_RESULT_TEMPORARILY_REJECTED)
    ));

    // Streamed setpoints (any mode) are the proof of life.
    let sp = local_target(
        MASK_POS_YAW,
        MavFrame::MAV_FRAME_LOCAL_NED,
        [0.0, 0.0, -5.0],
        [0.0; 3],
    );
    s.stream(1.0, &sp);
    let out = s.send(px4_mode(6, 0));
    assert_eq!(ack_result(&out), Some(MavResult::MAV_RESULT_ACCEPTED));
    assert_eq!(heartbeats(&out).pop().map(|h| h.custom_mode), Some(6 << 16));
    // Arming in OFFBOARD with the stream running takes off to the setpoint.
    assert_eq!(
        ack_result(&s.send(arm(true))),
        Some(MavResult::MAV_RESULT_ACCEPTED)
    );
    s.stream(10.0, &sp);
    assert_eq!(s.v.mode_name(), "OFFBOARD");
    assert!((s.alt() - 5.0).abs() < 0.3, "alt {}", s.alt());
}

#[test]
fn px4_offboard_loss_falls_back_to_hold_after_com_of_loss_t() {
    let mut s = Sim::new(Flavor::Px4);
    s.run(1.2);
    let sp = local_target(
        MASK_POS_YAW,
        MavFrame::MAV_FRAME_LOCAL_NED,
        [3.0, 0.0, -6.0],
        [0.0; 3],
    );
    s.stream(1.0, &sp);
    assert_eq!(
        ack_result(&s.send(px4_mode(6, 0))),
        Some(MavResult::MAV_RESULT_ACCEPTED)
    );
    assert_eq!(
        ack_result(&s.send(arm(true))),
        Some(MavResult::MAV_RESULT_ACCEPTED)
    );
    s.stream(10.0, &sp);
    s.take();
    // Stop streaming: still OFFBOARD within COM_OF_LOSS_T (1 s), AUTO.LOITER after it.
    s.run(0.8);
    assert_eq!(s.v.mode_name(), "OFFBOARD");
    s.run(0.4);
    assert_eq!(s.v.mode_name(), "AUTO.LOITER");
    let out = s.take();
    assert!(
        statustexts(&out).iter().any(|t| t.contains("offboard")),
        "{:?}",
        statustexts(&out)
    );
    assert_eq!(
        heartbeats(&out).last().map(|h| h.custom_mode),
        Some(50_593_792)
    );
    // Holding in the air where it was.
    let here = s.v.truth().pos;
    s.run(5.0);
    assert!(s.v.armed() && (s.v.truth().pos - here).norm() < 0.5 && s.alt() > 5.0);

    // COM_OBL_ACT = 0: land instead.
    let mut s = Sim::new(Flavor::Px4);
    assert!(s.v.set_param("COM_OBL_ACT", 0.0));
    s.run(1.2);
    s.stream(1.0, &sp);
    s.send(px4_mode(6, 0));
    s.send(arm(true));
    s.stream(8.0, &sp);
    s.run(1.5);
    assert_eq!(s.v.mode_name(), "AUTO.LAND");
    assert!(s.run_until(30.0, |s| !s.v.armed()));
}

#[test]
fn px4_takeoff_uses_mis_takeoff_alt_then_loiters() {
    let mut s = Sim::new(Flavor::Px4);
    s.ready_and_armed(None);
    let nan = f32::NAN;
    let out = s.send(cmd_long(MavCmd::MAV_CMD_NAV_TAKEOFF, [nan; 7]));
    assert_eq!(ack_result(&out), Some(MavResult::MAV_RESULT_ACCEPTED));
    assert_eq!(s.v.mode_name(), "AUTO.TAKEOFF");
    assert!(s.run_until(20.0, |s| s.v.mode_name() == "AUTO.LOITER"));
    // Reached within NAV_MC_ALT_RAD (0.8 m) of MIS_TAKEOFF_ALT 2.5: the mode switched below
    // the target, and the loiter holds the target (navigator takeoff.cpp, on_active).
    assert!(s.alt() < 2.3, "switched at {}", s.alt());
    s.run(8.0);
    assert!(
        (2.3..2.7).contains(&s.alt()),
        "MIS_TAKEOFF_ALT 2.5, at {}",
        s.alt()
    );
}

// ----- parameters -----------------------------------------------------------------------------

#[test]
fn param_list_read_and_set_follow_the_flavour_encoding() {
    for flavor in [Flavor::ArduPilot, Flavor::Px4] {
        let mut s = Sim::new(flavor);
        let out = s.send(MavMessage::PARAM_REQUEST_LIST(PARAM_REQUEST_LIST_DATA {
            target_system: 1,
            target_component: 0,
        }));
        let values: Vec<_> = out
            .iter()
            .filter_map(|o| match &o.msg {
                MavMessage::PARAM_VALUE(p) => Some(p.clone()),
                _ => None,
            })
            .collect();
        assert!(values.len() >= 10);
        let n = values[0].param_count as usize;
        assert_eq!(values.len(), n, "{flavor:?}: every parameter once");
        let mut idx: Vec<_> = values.iter().map(|p| p.param_index as usize).collect();
        idx.sort_unstable();
        assert_eq!(idx, (0..n).collect::<Vec<_>>());
        assert!(values.iter().all(|p| p.param_count as usize == n));

        let (name, int_name) = match flavor {
            Flavor::ArduPilot => ("WPNAV_SPEED", "RTL_ALT"),
            Flavor::Px4 => ("MIS_TAKEOFF_ALT", "COM_OBL_ACT"),
        };
        // Read by name (index -1) ...
        let out = s.send(MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
            param_index: -1,
            target_system: 1,
            target_component: 1,
            param_id: int_name.into(),
        }));
        let MavMessage::PARAM_VALUE(p) = &out[0].msg else {
            panic!("{out:?}")
        };
        assert_eq!(p.param_id.to_str().ok(), Some(int_name));
        assert!(matches!(p.param_type, MavParamType::MAV_PARAM_TYPE_INT32));
        match flavor {
            Flavor::ArduPilot => assert_eq!(p.param_value, 1500.0, "C cast"),
            Flavor::Px4 => assert_eq!(p.param_value.to_bits(), 1, "bytewise"),
        }
        // ... and by index.
        let out = s.send(MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
            param_index: p.param_index as i16,
            target_system: 1,
            target_component: 1,
            param_id: "".into(),
        }));
        assert!(
            matches!(&out[0].msg, MavMessage::PARAM_VALUE(q) if q.param_id.to_str().ok() == Some(int_name))
        );
        // PARAM_SET applies and echoes.
        let out = s.send(MavMessage::PARAM_SET(PARAM_SET_DATA {
            param_value: 7.5,
            target_system: 1,
            target_component: 1,
            param_id: name.into(),
            param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
        }));
        let MavMessage::PARAM_VALUE(p) = &out[0].msg else {
            panic!("{out:?}")
        };
        let expect = match flavor {
            Flavor::ArduPilot => 20.0, // clamped to WPNAV_SPEED's minimum
            Flavor::Px4 => 7.5,
        };
        assert_eq!(p.param_value, expect);
        assert_eq!(out[0].dest, Dest::All);
        assert_eq!(s.v.autopilot().params().get(name), Some(f64::from(expect)));
        // Unknown names get no reply (as the real stacks).
        let out = s.send(MavMessage::PARAM_SET(PARAM_SET_DATA {
            param_value: 1.0,
            target_system: 1,
            target_component: 1,
            param_id: "NO_SUCH_PARAM".into(),
            param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
        }));
        assert!(out.is_empty());
    }
}

/// Fastest horizontal speed while flying 60 m north in GUIDED with WPNAV_SPEED = `speed_cms`.
fn max_speed_with(speed_cms: Option<f32>) -> f64 {
    let mut s = Sim::new(Flavor::ArduPilot);
    if let Some(v) = speed_cms {
        let out = s.send(MavMessage::PARAM_SET(PARAM_SET_DATA {
            param_value: v,
            target_system: 1,
            target_component: 0,
            param_id: "WPNAV_SPEED".into(),
            param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
        }));
        assert!(matches!(&out[0].msg, MavMessage::PARAM_VALUE(p) if p.param_value == v));
    }
    s.apm_airborne(10.0);
    s.send(ned_target(60.0, 0.0, -10.0));
    let mut vmax: f64 = 0.0;
    s.run_until(60.0, |s| {
        vmax = vmax.max(s.v.truth().vel.xy().norm());
        (s.v.truth().pos.x - 60.0).abs() < 0.5
    });
    vmax
}

#[test]
fn setting_a_speed_parameter_changes_the_speed_flown() {
    let slow = max_speed_with(Some(300.0));
    let fast = max_speed_with(None);
    assert!(slow < 3.3, "WPNAV_SPEED 3 m/s flew {slow}");
    assert!(slow > 2.5, "and does reach it: {slow}");
    assert!(fast > 6.0, "default 10 m/s flew {fast}");
}

// ----- streams ----------------------------------------------------------------------------------

#[test]
fn ardupilot_streams_only_heartbeat_until_asked() {
    let mut s = Sim::new(Flavor::ArduPilot);
    s.run(12.0);
    let out = s.take();
    let periodic = [
        "SYS_STATUS",
        "GPS_RAW_INT",
        "GLOBAL_POSITION_INT",
        "LOCAL_POSITION_NED",
        "ATTITUDE",
        "VFR_HUD",
        "BATTERY_STATUS",
        "EXTENDED_SYS_STATE",
    ];
    for name in periodic {
        assert_eq!(count(&out, name), 0, "{name} before any request");
    }
    assert!(count(&out, "HEARTBEAT") >= 11);
    assert!(count(&out, "TIMESYNC") >= 1);

    request_all_streams(&mut s, 4);
    s.run(5.0);
    let out = s.take();
    for name in [
        "SYS_STATUS",
        "GPS_RAW_INT",
        "GLOBAL_POSITION_INT",
        "ATTITUDE",
        "VFR_HUD",
    ] {
        let n = count(&out, name);
        assert!((18..=22).contains(&n), "{name}: {n} in 5 s at 4 Hz");
    }
    // Only on the link that asked.
    let other = LinkId(3);
    s.v.attach_link(other);
    s.run(2.0);
    assert!(s.take().iter().all(|o| o.dest != Dest::Link(other)
        || matches!(o.msg, MavMessage::HEARTBEAT(_) | MavMessage::TIMESYNC(_))));
    // Stopping a group stops it.
    s.send(MavMessage::REQUEST_DATA_STREAM(REQUEST_DATA_STREAM_DATA {
        req_message_rate: 4,
        target_system: 1,
        target_component: 0,
        req_stream_id: MavDataStream::MAV_DATA_STREAM_POSITION,
        start_stop: 0,
    }));
    s.run(2.0);
    let out = s.take();
    assert_eq!(count(&out, "GLOBAL_POSITION_INT"), 0);
    assert!(count(&out, "ATTITUDE") >= 7);

    // With stream_by_default the same flavour streams at once.
    let mut s = Sim::with(Flavor::ArduPilot, |c| c.stream_by_default = true);
    s.run(2.0);
    assert!(count(&s.take(), "GLOBAL_POSITION_INT") >= 9);
}

#[test]
fn px4_streams_by_default_and_set_message_interval_changes_a_rate_per_link() {
    let mut s = Sim::new(Flavor::Px4);
    let other = LinkId(9);
    s.v.attach_link(other);
    s.run(5.0);
    let out = s.take();
    let on = |out: &[Outgoing], link: LinkId, name: &str| {
        use mavlink::Message;
        out.iter()
            .filter(|o| o.dest == Dest::Link(link) && o.msg.message_name() == name)
            .count()
    };
    let n = on(&out, LINK, "ATTITUDE");
    assert!((49..=51).contains(&n), "default ATTITUDE 10 Hz: {n}");
    assert!(on(&out, LINK, "EXTENDED_SYS_STATE") >= 4);

    // 5 Hz on LINK only.
    let r = s.send(cmd_long(
        MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
        [30.0, 200_000.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    ));
    assert_eq!(ack_result(&r), Some(MavResult::MAV_RESULT_ACCEPTED));
    assert_eq!(s.v.stream_interval_us(LINK, 30), Some(200_000));
    s.run(10.0);
    let out = s.take();
    let n = on(&out, LINK, "ATTITUDE");
    assert!((49..=51).contains(&n), "ATTITUDE at 5 Hz: {n} in 10 s");
    let m = on(&out, other, "ATTITUDE");
    assert!((99..=101).contains(&m), "the other link keeps 10 Hz: {m}");
    // -1 stops, 0 restores the default.
    s.send(cmd_long(
        MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
        [30.0, -1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    ));
    s.run(2.0);
    assert_eq!(on(&s.take(), LINK, "ATTITUDE"), 0);
    s.send(cmd_long(
        MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
        [30.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    ));
    s.run(2.0);
    let n = on(&s.take(), LINK, "ATTITUDE");
    assert!((19..=21).contains(&n), "{n}");
    // Messages without a stream are refused: FAILED, as PX4's set_message_interval does.
    let r = s.send(cmd_long(
        MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
        [9999.0, 1000.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    ));
    assert_eq!(ack_result(&r), Some(MavResult::MAV_RESULT_FAILED));
}

#[test]
fn timesync_requests_are_answered_with_the_simulated_clock() {
    let mut s = Sim::new(Flavor::ArduPilot);
    s.run(3.0);
    let out = s.send(MavMessage::TIMESYNC(TIMESYNC_DATA {
        tc1: 0,
        ts1: 42,
        ..Default::default()
    }));
    let MavMessage::TIMESYNC(t) = &out[0].msg else {
        panic!("{out:?}")
    };
    assert_eq!(t.ts1, 42);
    assert_eq!(t.tc1, s.now_us as i64 * 1000);
}

// ----- missions ---------------------------------------------------------------------------------

fn item(seq: u16, command: MavCmd, frame: MavFrame, lat: f64, lon: f64, alt: f32) -> MavMessage {
    MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
        x: (lat * 1e7).round() as i32,
        y: (lon * 1e7).round() as i32,
        z: alt,
        seq,
        command,
        target_system: 1,
        target_component: 0,
        frame,
        autocontinue: 1,
        ..Default::default()
    })
}

#[test]
fn mission_upload_download_and_flight() {
    let mut s = Sim::new(Flavor::ArduPilot);
    let (lat0, lon0) = (-35.363261, 149.165230);
    let dlat = 25.0 / 110_950.0;
    let rel = MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT;
    let items = [
        item(0, MavCmd::MAV_CMD_NAV_WAYPOINT, rel, 0.0, 0.0, 0.0), // home placeholder
        item(1, MavCmd::MAV_CMD_NAV_TAKEOFF, rel, 0.0, 0.0, 8.0),
        item(2, MavCmd::MAV_CMD_NAV_WAYPOINT, rel, lat0 + dlat, lon0, 8.0),
        item(3, MavCmd::MAV_CMD_NAV_LAND, rel, 0.0, 0.0, 0.0),
    ];
    let out = s.send(MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
        count: items.len() as u16,
        target_system: 1,
        target_component: 0,
        ..Default::default()
    }));
    let mut reply = out;
    for (i, it) in items.iter().enumerate() {
        assert!(
            matches!(&reply[0].msg, MavMessage::MISSION_REQUEST_INT(r) if usize::from(r.seq) == i && r.target_system == GCS.0 && r.target_component == GCS.1),
            "request {i}: {reply:?}"
        );
        // A duplicated item (lossy links retry) changes nothing.
        if i == 1 {
            assert!(s.send(items[0].clone()).is_empty());
        }
        reply = s.send(it.clone());
    }
    assert!(
        matches!(&reply[0].msg, MavMessage::MISSION_ACK(a) if a.mavtype as u32 == 0),
        "{reply:?}"
    );
    assert_eq!(s.v.autopilot().mission_items().len(), 4);
    // Download: home is item 0.
    let out = s.send(MavMessage::MISSION_REQUEST_LIST(
        MISSION_REQUEST_LIST_DATA {
            target_system: 1,
            target_component: 0,
            ..Default::default()
        },
    ));
    assert!(matches!(&out[0].msg, MavMessage::MISSION_COUNT(c) if c.count == 4));
    let out = s.send(MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
        seq: 2,
        target_system: 1,
        target_component: 0,
        ..Default::default()
    }));
    assert!(
        matches!(&out[0].msg, MavMessage::MISSION_ITEM_INT(i) if i.seq == 2 && i.x == ((lat0 + dlat) * 1e7).round() as i32)
    );

    // Fly it: GUIDED arm, then AUTO.
    s.ready_and_armed(Some(apm_mode(4)));
    s.take();
    assert_eq!(
        ack_result(&s.send(apm_mode(3))),
        Some(MavResult::MAV_RESULT_ACCEPTED)
    );
    assert!(
        s.run_until(60.0, |s| !s.v.armed()),
        "mission ends with a landing and disarm"
    );
    let out = s.take();
    let reached: Vec<u16> = out
        .iter()
        .filter_map(|o| match &o.msg {
            MavMessage::MISSION_ITEM_REACHED(r) => Some(r.seq),
            _ => None,
        })
        .collect();
    assert_eq!(reached, vec![1, 2, 3]);
    assert!(count(&out, "MISSION_CURRENT") >= 3);
    let p = s.v.truth().pos;
    assert!(
        (p.x - 25.0).abs() < 2.5 && p.y.abs() < 2.5 && s.v.truth().landed,
        "landed at {p:?}"
    );
}

#[test]
fn fence_and_rally_lists_are_empty_and_kept_apart_from_the_plan() {
    let mut s = Sim::new(Flavor::Px4);
    let plan = MavMissionType::MAV_MISSION_TYPE_MISSION;
    let fence = MavMissionType::MAV_MISSION_TYPE_FENCE;
    let rally = MavMissionType::MAV_MISSION_TYPE_RALLY;
    let rel = MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT;
    let count = |n: u16, mission_type| {
        MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
            count: n,
            target_system: 1,
            mission_type,
            ..Default::default()
        })
    };
    let mission_ack = |out: &[Outgoing]| match &out[0].msg {
        MavMessage::MISSION_ACK(a) => (a.mavtype, a.mission_type, a.target_system),
        other => panic!("{other:?}"),
    };
    // A two-item plan; its requests and ACK say MISSION.
    let out = s.send(count(2, plan));
    assert!(
        matches!(&out[0].msg, MavMessage::MISSION_REQUEST_INT(r) if r.mission_type == plan),
        "{out:?}"
    );
    s.send(item(0, MavCmd::MAV_CMD_NAV_TAKEOFF, rel, 0.0, 0.0, 5.0));
    let out = s.send(item(1, MavCmd::MAV_CMD_NAV_LAND, rel, 0.0, 0.0, 0.0));
    assert_eq!(
        mission_ack(&out),
        (MavMissionResult::MAV_MISSION_ACCEPTED, plan, GCS.0)
    );
    // Fence and rally read back empty, in their own type.
    for t in [fence, rally] {
        let out = s.send(MavMessage::MISSION_REQUEST_LIST(
            MISSION_REQUEST_LIST_DATA {
                target_system: 1,
                mission_type: t,
                ..Default::default()
            },
        ));
        assert!(
            matches!(&out[0].msg, MavMessage::MISSION_COUNT(c) if c.count == 0 && c.mission_type == t),
            "{out:?}"
        );
        let out = s.send(MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
            seq: 0,
            target_system: 1,
            mission_type: t,
            ..Default::default()
        }));
        assert_eq!(
            mission_ack(&out),
            (MavMissionResult::MAV_MISSION_INVALID_SEQUENCE, t, GCS.0)
        );
    }
    // A fence upload is refused, clearing it is fine, and neither touches the plan.
    assert_eq!(
        mission_ack(&s.send(count(3, fence))),
        (MavMissionResult::MAV_MISSION_UNSUPPORTED, fence, GCS.0)
    );
    let out = s.send(MavMessage::MISSION_CLEAR_ALL(MISSION_CLEAR_ALL_DATA {
        target_system: 1,
        mission_type: fence,
        ..Default::default()
    }));
    assert_eq!(
        mission_ack(&out),
        (MavMissionResult::MAV_MISSION_ACCEPTED, fence, GCS.0)
    );
    assert_eq!(s.v.autopilot().mission_items().len(), 2);
    let out = s.send(MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
        seq: 1,
        target_system: 1,
        mission_type: plan,
        ..Default::default()
    }));
    assert!(
        matches!(&out[0].msg, MavMessage::MISSION_ITEM_INT(i) if i.seq == 1 && i.mission_type == plan),
        "{out:?}"
    );
    // MAV_MISSION_TYPE_ALL clears the plan as well.
    let out = s.send(MavMessage::MISSION_CLEAR_ALL(MISSION_CLEAR_ALL_DATA {
        target_system: 1,
        mission_type: MavMissionType::MAV_MISSION_TYPE_ALL,
        ..Default::default()
    }));
    assert_eq!(mission_ack(&out).1, MavMissionType::MAV_MISSION_TYPE_ALL);
    assert!(s.v.autopilot().mission_items().is_empty());
}

#[test]
fn rtl_climbs_to_rtl_alt_returns_lands_and_disarms() {
    let mut s = Sim::new(Flavor::ArduPilot);
    s.apm_airborne(5.0);
    s.send(ned_target(30.0, -20.0, -5.0));
    assert!(s.run_until(30.0, |s| (s.v.truth().pos
        - nalgebra::Vector3::new(30.0, -20.0, -5.0))
    .norm()
        < 0.5));
    // pymavlink's set_mode_rtl() sends MAV_CMD_NAV_RETURN_TO_LAUNCH.
    let r = s.send(cmd_long(MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH, [0.0; 7]));
    assert_eq!(ack_result(&r), Some(MavResult::MAV_RESULT_ACCEPTED));
    assert_eq!(s.v.mode_name(), "RTL");
    let mut top: f64 = 0.0;
    // Distance from home when the climb first reached RTL_ALT.
    let mut out_at_climb = None;
    let done = s.run_until(120.0, |s| {
        let p = s.v.truth().pos;
        top = top.max(-p.z);
        if -p.z > 14.5 && out_at_climb.is_none() {
            out_at_climb = Some(p.xy().norm());
        }
        !s.v.armed()
    });
    assert!(done, "disarmed after RTL, at {:?}", s.v.truth().pos);
    assert!((top - 15.0).abs() < 0.6, "climbed to RTL_ALT 15 m: {top}");
    let out = out_at_climb.unwrap_or(0.0);
    assert!(
        out > 34.0,
        "the climb happened before the return ({out} m out)"
    );
    let p = s.v.truth().pos;
    assert!(
        p.xy().norm() < 1.5 && s.v.truth().landed,
        "landed at home: {p:?}"
    );
}

#[test]
fn px4_reposition_flies_to_a_global_point_in_hold() {
    let mut s = Sim::new(Flavor::Px4);
    s.ready_and_armed(None);
    s.send(cmd_long(MavCmd::MAV_CMD_NAV_TAKEOFF, [f32::NAN; 7]));
    assert!(s.run_until(20.0, |s| s.v.mode_name() == "AUTO.LOITER"));
    // MAVSDK goto_location: COMMAND_INT 192, frame GLOBAL (AMSL), p2 = 1, yaw in degrees.
    let (lat0, lon0, alt0) = (47.397742f64, 8.545594f64, 488.0f32);
    let east = 15.0 / (111_320.0 * lat0.to_radians().cos());
    let r = s.send(MavMessage::COMMAND_INT(COMMAND_INT_DATA {
        param1: f32::NAN,
        param2: 1.0,
        param4: 90.0,
        x: (lat0 * 1e7).round() as i32,
        y: ((lon0 + east) * 1e7).round() as i32,
        z: alt0 + 6.0,
        command: MavCmd::MAV_CMD_DO_REPOSITION,
        target_system: 1,
        target_component: 1,
        frame: MavFrame::MAV_FRAME_GLOBAL,
        ..Default::default()
    }));
    assert_eq!(ack_result(&r), Some(MavResult::MAV_RESULT_ACCEPTED));
    let goal = nalgebra::Vector3::new(0.0, 15.0, -6.0);
    assert!(
        s.run_until(30.0, |s| (s.v.truth().pos - goal).norm() < 0.5),
        "at {:?}",
        s.v.truth().pos
    );
    s.run(3.0);
    let yaw = s.v.autopilot().euler().2;
    assert!(
        (yaw - std::f64::consts::FRAC_PI_2).abs() < 0.1,
        "faces east: {yaw}"
    );
    assert_eq!(s.v.mode_name(), "AUTO.LOITER");
}

#[test]
fn legacy_set_mode_message_and_mission_request() {
    use mavlink::dialects::ardupilotmega::SET_MODE_DATA;
    let mut s = Sim::with(Flavor::ArduPilot, |c| c.mission_request_int = false);
    s.run(1.2);
    let out = s.send(MavMessage::SET_MODE(SET_MODE_DATA {
        custom_mode: 5,
        target_system: 1,
        base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    }));
    assert!(
        acks(&out).is_empty(),
        "SET_MODE is a message, not a command"
    );
    assert_eq!(s.v.mode_name(), "LOITER");
    assert_eq!(heartbeats(&out).pop().map(|h| h.custom_mode), Some(5));
    // Old scripts wait for MISSION_REQUEST; MISSION_ITEM answers are accepted.
    let out = s.send(MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
        count: 2,
        target_system: 1,
        target_component: 0,
        ..Default::default()
    }));
    assert!(matches!(&out[0].msg, MavMessage::MISSION_REQUEST(r) if r.seq == 0));
    let float_item = |seq: u16| {
        MavMessage::MISSION_ITEM(mavlink::dialects::ardupilotmega::MISSION_ITEM_DATA {
            x: -35.36,
            y: 149.16,
            z: 10.0,
            seq,
            command: MavCmd::MAV_CMD_NAV_WAYPOINT,
            target_system: 1,
            frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
            autocontinue: 1,
            ..Default::default()
        })
    };
    let out = s.send(float_item(0));
    assert!(matches!(&out[0].msg, MavMessage::MISSION_REQUEST(r) if r.seq == 1));
    let out = s.send(float_item(1));
    assert!(matches!(&out[0].msg, MavMessage::MISSION_ACK(a) if a.mavtype as u32 == 0));
    let it = &s.v.autopilot().mission_items()[1];
    assert!((it.x - -35.36).abs() < 1e-6 && (it.y - 149.16).abs() < 1e-5);
}

#[test]
fn hostile_values_never_panic() {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let nasty = [
        f32::NAN,
        f32::INFINITY,
        f32::NEG_INFINITY,
        f32::MAX,
        -f32::MAX,
        0.0,
        -1.0,
        1.0,
        21196.0,
        65535.0,
        1e9,
    ];
    let ids = [
        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        MavCmd::MAV_CMD_NAV_TAKEOFF,
        MavCmd::MAV_CMD_NAV_LAND,
        MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH,
        MavCmd::MAV_CMD_NAV_LOITER_UNLIM,
        MavCmd::MAV_CMD_MISSION_START,
        MavCmd::MAV_CMD_DO_SET_MODE,
        MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
        MavCmd::MAV_CMD_GET_MESSAGE_INTERVAL,
        MavCmd::MAV_CMD_REQUEST_MESSAGE,
        MavCmd::MAV_CMD_DO_REPOSITION,
        MavCmd::MAV_CMD_DO_CHANGE_SPEED,
        MavCmd::MAV_CMD_DO_SET_HOME,
    ];
    for flavor in [Flavor::ArduPilot, Flavor::Px4] {
        let mut s = Sim::new(flavor);
        s.run(1.2);
        let pick = |rng: &mut rand_chacha::ChaCha8Rng| nasty[rng.gen_range(0..nasty.len())];
        for round in 0..400 {
            let c = ids[rng.gen_range(0..ids.len())];
            let p: [f32; 7] = std::array::from_fn(|_| pick(&mut rng));
            let out = if round % 2 == 0 {
                s.send(cmd_long(c, p))
            } else {
                s.send(MavMessage::COMMAND_INT(COMMAND_INT_DATA {
                    param1: p[0],
                    param2: p[1],
                    param3: p[2],
                    param4: p[3],
                    x: rng.gen(),
                    y: rng.gen(),
                    z: p[6],
                    command: c,
                    target_system: 1,
                    target_component: 1,
                    frame: [
                        MavFrame::MAV_FRAME_GLOBAL,
                        MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
                        MavFrame::MAV_FRAME_LOCAL_NED,
                    ][round % 3],
                    ..Default::default()
                }))
            };
            assert_eq!(acks(&out).len(), 1, "every command is answered");
            let mask = rng.gen::<u16>();
            s.send(local_target(
                mask,
                MavFrame::MAV_FRAME_BODY_OFFSET_NED,
                [pick(&mut rng), pick(&mut rng), pick(&mut rng)],
                [pick(&mut rng); 3],
            ));
            s.send(MavMessage::SET_POSITION_TARGET_GLOBAL_INT(
                SET_POSITION_TARGET_GLOBAL_INT_DATA {
                    lat_int: rng.gen(),
                    lon_int: rng.gen(),
                    alt: pick(&mut rng),
                    type_mask: PositionTargetTypemask::from_bits_retain(rng.gen()),
                    coordinate_frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                    ..Default::default()
                },
            ));
            s.send(MavMessage::PARAM_SET(PARAM_SET_DATA {
                param_value: pick(&mut rng),
                target_system: 1,
                target_component: 1,
                param_id: [
                    "WPNAV_SPEED",
                    "COM_OF_LOSS_T",
                    "DISARM_DELAY",
                    "MPC_XY_VEL_MAX",
                    "RTL_ALT",
                ][round % 5]
                    .into(),
                param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
            }));
            s.send(MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
                count: rng.gen_range(0..4),
                target_system: 1,
                target_component: 0,
                ..Default::default()
            }));
            for seq in 0..3 {
                s.send(MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
                    param1: pick(&mut rng),
                    param2: pick(&mut rng),
                    x: rng.gen(),
                    y: rng.gen(),
                    z: pick(&mut rng),
                    seq,
                    command: [
                        MavCmd::MAV_CMD_NAV_WAYPOINT,
                        MavCmd::MAV_CMD_DO_JUMP,
                        MavCmd::MAV_CMD_NAV_TAKEOFF,
                        MavCmd::MAV_CMD_NAV_LOITER_TIME,
                    ][rng.gen_range(0..4)],
                    frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
                    ..Default::default()
                }));
            }
            s.run(0.02);
        }
        s.take();
        s.run(2.0);
        assert!(count(&s.take(), "HEARTBEAT") >= 2, "{flavor:?} still alive");
        let t = s.v.truth();
        assert!(
            t.pos.iter().chain(t.vel.iter()).all(|c| c.is_finite()),
            "{flavor:?}: bad input never corrupts the state: {t:?}"
        );
    }
}
