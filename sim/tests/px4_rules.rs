//! PX4 behaviours the simulator follows from PX4's source (audit of issue 20), each test naming
//! the rule it pins:
//! * mavlink_receiver.cpp, set_message_interval: HEARTBEAT and ids without a stream → FAILED.
//! * Commander.cpp, handle_command(ARM_DISARM): a refused arm or disarm (TRANSITION_DENIED) is
//!   ACKed TEMPORARILY_REJECTED; a mode that prevents arming (modeCheck.cpp) says "Arming denied:
//!   Resolve system health failures first".
//! * Commander.cpp, handle_command(NAV_TAKEOFF): only a mode change, so it is accepted disarmed
//!   and arming then takes off; navigator takeoff.cpp, set_takeoff_position: NaN = MIS_TAKEOFF_ALT
//!   above the vehicle, never below it.
//! * navigator mission_block.cpp, is_mission_item_reached_or_completed: a waypoint needs the
//!   horizontal acceptance radius and NAV_MC_ALT_RAD vertically; a take-off NAV_MC_ALT_RAD.

use crate::common;

use common::Bench;
use hyperpatrol_sim::protocol::{BootTimes, Flavor, MavMessage};
use mavlink::dialects::ardupilotmega::{
    MavCmd, MavFrame, MavResult, COMMAND_LONG_DATA, MISSION_COUNT_DATA, MISSION_ITEM_INT_DATA,
};

const NAN: f32 = f32::NAN;

fn px4() -> Bench {
    let mut b = Bench::new(Flavor::Px4, |c| {
        c.boot = BootTimes::INSTANT;
        c.home_wander_m = 0.0;
    });
    b.run(0.1);
    b
}

fn alt(b: &Bench) -> f64 {
    -b.v.truth().pos.z
}

/// DO_SET_MODE to a PX4 (main, sub) mode; the ACK's result.
fn set_mode(b: &mut Bench, main: f32, sub: f32) -> MavResult {
    b.command(
        MavCmd::MAV_CMD_DO_SET_MODE,
        [1.0, main, sub, 0.0, 0.0, 0.0, 0.0],
    )
}

fn texts(log: &[(f64, MavMessage)]) -> Vec<String> {
    log.iter()
        .filter_map(|(_, m)| match m {
            MavMessage::STATUSTEXT(t) => Some(t.text.to_str().unwrap_or("").to_string()),
            _ => None,
        })
        .collect()
}

/// Take off to `metres` above home and settle in AUTO.LOITER.
fn airborne(b: &mut Bench, metres: f32) {
    assert_eq!(b.arm().0, MavResult::MAV_RESULT_ACCEPTED);
    let home = b.v.autopilot().home_geo().alt_m as f32;
    let r = b.command(
        MavCmd::MAV_CMD_NAV_TAKEOFF,
        [NAN, NAN, NAN, NAN, NAN, NAN, home + metres],
    );
    assert_eq!(r, MavResult::MAV_RESULT_ACCEPTED);
    b.run(20.0);
    assert_eq!(b.v.mode_name(), "AUTO.LOITER");
    assert!(
        (alt(b) - f64::from(metres)).abs() < 0.3,
        "at {:.2} m",
        alt(b)
    );
}

#[test]
fn set_message_interval_refuses_heartbeat_and_unknown_ids_with_failed() {
    let mut b = px4();
    let interval = |b: &mut Bench, id: f32, us: f32| {
        b.command(
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            [id, us, 0.0, 0.0, 0.0, 0.0, 0.0],
        )
    };
    // Measured on PX4 v1.15.4 SITL: HEARTBEAT FAILED, HOME_POSITION at 2 Hz ACCEPTED.
    assert_eq!(
        interval(&mut b, 0.0, 200_000.0),
        MavResult::MAV_RESULT_FAILED
    );
    assert_eq!(
        interval(&mut b, 242.0, 500_000.0),
        MavResult::MAV_RESULT_ACCEPTED
    );
    // No stream of that id: set_message_interval returns PX4_ERROR → FAILED.
    assert_eq!(
        interval(&mut b, 9999.0, 1000.0),
        MavResult::MAV_RESULT_FAILED
    );
}

#[test]
fn arming_in_a_mode_that_prevents_it_is_temporarily_rejected() {
    let mut b = px4();
    // Disarmed mode changes go through; AUTO.RTL carries mode_req_prevent_arming.
    assert_eq!(set_mode(&mut b, 4.0, 5.0), MavResult::MAV_RESULT_ACCEPTED);
    let (r, texts) = b.arm();
    assert_eq!(r, MavResult::MAV_RESULT_TEMPORARILY_REJECTED);
    // 51 characters; STATUSTEXT carries 50 (docs/autopilots.md §1).
    assert_eq!(texts.len(), 1, "{texts:?}");
    assert!(texts[0].starts_with("Arming denied: Resolve system health failures"));
    assert!(!b.v.armed());
}

#[test]
fn disarming_in_the_air_is_temporarily_rejected() {
    let mut b = px4();
    airborne(&mut b, 5.0);
    let (r, texts) = b.arm_disarm(false);
    assert_eq!(r, MavResult::MAV_RESULT_TEMPORARILY_REJECTED);
    assert!(texts.iter().any(|t| t == "Disarming denied: not landed"));
    assert!(b.v.armed());
}

#[test]
fn takeoff_while_disarmed_is_a_mode_change_and_arming_takes_off() {
    let mut b = px4();
    let home = b.v.autopilot().home_geo().alt_m as f32;
    let r = b.command(
        MavCmd::MAV_CMD_NAV_TAKEOFF,
        [NAN, NAN, NAN, NAN, NAN, NAN, home + 4.0],
    );
    assert_eq!(r, MavResult::MAV_RESULT_ACCEPTED);
    assert_eq!(b.v.mode_name(), "AUTO.TAKEOFF");
    // Nothing moves while disarmed.
    b.run(3.0);
    assert!(!b.v.armed() && alt(&b) < 0.05);
    // Arming activates the take-off to the altitude asked.
    assert_eq!(b.arm().0, MavResult::MAV_RESULT_ACCEPTED);
    b.run(20.0);
    assert_eq!(b.v.mode_name(), "AUTO.LOITER");
    assert!((alt(&b) - 4.0).abs() < 0.2, "at {:.2} m", alt(&b));
}

#[test]
fn takeoff_without_altitude_climbs_mis_takeoff_alt_above_the_vehicle_not_home() {
    let mut b = px4();
    airborne(&mut b, 10.0);
    // NaN: MIS_TAKEOFF_ALT (2.5 m) above where the vehicle is.
    let r = b.command(MavCmd::MAV_CMD_NAV_TAKEOFF, [NAN; 7]);
    assert_eq!(r, MavResult::MAV_RESULT_ACCEPTED);
    b.run(15.0);
    assert!((alt(&b) - 12.5).abs() < 0.3, "at {:.2} m", alt(&b));
}

#[test]
fn takeoff_below_the_vehicle_holds_its_altitude() {
    let mut b = px4();
    airborne(&mut b, 10.0);
    let home = b.v.autopilot().home_geo().alt_m as f32;
    let out = b.send(MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        command: MavCmd::MAV_CMD_NAV_TAKEOFF,
        param7: home + 3.0,
        target_system: 1,
        target_component: 1,
        ..Default::default()
    }));
    let said: Vec<(f64, MavMessage)> = out.into_iter().map(|o| (0.0, o.msg)).collect();
    assert!(texts(&said)
        .iter()
        .any(|t| t == "Already higher than takeoff altitude"));
    b.run(10.0);
    assert!((alt(&b) - 10.0).abs() < 0.3, "at {:.2} m", alt(&b));
}

fn item(seq: u16, command: MavCmd, alt: f32) -> MavMessage {
    MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
        seq,
        command,
        frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
        z: alt,
        target_system: 1,
        target_component: 0,
        autocontinue: 1,
        ..Default::default()
    })
}

fn upload(b: &mut Bench, items: &[MavMessage]) {
    b.send(MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
        count: items.len() as u16,
        target_system: 1,
        target_component: 0,
        ..Default::default()
    }));
    for it in items {
        b.send(it.clone());
    }
    assert_eq!(b.v.autopilot().mission_items().len(), items.len());
}

/// Fly the uploaded mission; the altitude at each MISSION_ITEM_REACHED.
fn fly_mission(b: &mut Bench, secs: f64) -> Vec<(u16, f64)> {
    assert_eq!(b.arm().0, MavResult::MAV_RESULT_ACCEPTED);
    assert_eq!(set_mode(b, 4.0, 4.0), MavResult::MAV_RESULT_ACCEPTED);
    let mut reached = Vec::new();
    for _ in 0..(secs / 0.01) as usize {
        for (_, m) in b.run(0.01) {
            if let MavMessage::MISSION_ITEM_REACHED(r) = m {
                reached.push((r.seq, alt(b)));
            }
        }
    }
    reached
}

#[test]
fn mission_takeoff_is_reached_within_nav_mc_alt_rad() {
    let mut b = px4();
    upload(
        &mut b,
        &[
            item(0, MavCmd::MAV_CMD_NAV_TAKEOFF, 5.0),
            item(1, MavCmd::MAV_CMD_NAV_LOITER_UNLIM, 5.0),
        ],
    );
    let reached = fly_mission(&mut b, 15.0);
    let (seq, at) = reached[0];
    assert_eq!(seq, 0);
    // Altitude above target − NAV_MC_ALT_RAD (0.8 m).
    assert!((4.15..4.4).contains(&at), "take-off reached at {at:.2} m");
}

#[test]
fn mission_waypoint_needs_nav_mc_alt_rad_vertically_not_a_3d_radius() {
    let mut b = px4();
    // The waypoint is straight above the take-off point, 1.5 m higher: inside NAV_ACC_RAD
    // (2 m) as a distance, outside NAV_MC_ALT_RAD (0.8 m) as a height.
    upload(
        &mut b,
        &[
            item(0, MavCmd::MAV_CMD_NAV_TAKEOFF, 5.0),
            item(1, MavCmd::MAV_CMD_NAV_WAYPOINT, 6.5),
            item(2, MavCmd::MAV_CMD_NAV_LOITER_UNLIM, 6.5),
        ],
    );
    let reached = fly_mission(&mut b, 20.0);
    let at = reached
        .iter()
        .find(|(s, _)| *s == 1)
        .map(|(_, a)| *a)
        .expect("the waypoint is reached");
    assert!(at >= 5.69, "waypoint reached at {at:.2} m");
}

fn ned_setpoint(z: f32) -> MavMessage {
    use mavlink::dialects::ardupilotmega::{
        PositionTargetTypemask, SET_POSITION_TARGET_LOCAL_NED_DATA,
    };
    MavMessage::SET_POSITION_TARGET_LOCAL_NED(SET_POSITION_TARGET_LOCAL_NED_DATA {
        z,
        // Position only (velocity, acceleration, yaw rate ignored).
        type_mask: PositionTargetTypemask::from_bits_retain(0b1101_1111_1000),
        target_system: 1,
        target_component: 1,
        coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
        ..Default::default()
    })
}

#[test]
fn offboard_signal_is_a_setpoint_younger_than_com_of_loss_t() {
    let mut b = px4();
    airborne(&mut b, 5.0);
    // One setpoint 0.7 s old: inside COM_OF_LOSS_T (1 s), so OFFBOARD is available.
    b.send(ned_setpoint(-5.0));
    b.run(0.7);
    assert_eq!(set_mode(&mut b, 6.0, 0.0), MavResult::MAV_RESULT_ACCEPTED);
    assert_eq!(b.v.mode_name(), "OFFBOARD");
    // 1.2 s old: lost; OFFBOARD is refused.
    assert_eq!(set_mode(&mut b, 4.0, 3.0), MavResult::MAV_RESULT_ACCEPTED);
    b.send(ned_setpoint(-5.0));
    b.run(1.2);
    assert_eq!(
        set_mode(&mut b, 6.0, 0.0),
        MavResult::MAV_RESULT_TEMPORARILY_REJECTED
    );
}
