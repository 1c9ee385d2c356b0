//! Safety at start, takeover, stop and shutdown (issue 8), against the scripted fake
//! autopilot: each test fails on the machine as it was before these rules.
#![allow(deprecated)]

use crate::fake_autopilot;

use fake_autopilot::*;
use hyperpatrol::vehicle::modes::px4_custom_mode;
use hyperpatrol::vehicle::{
    shared, CommandError, ComponentId, EndAction, Flavour, HoldReason, MavMessage, ModeTarget,
    State, SystemId, VehicleCommand, VehicleEvent,
};
use mavlink::dialects::ardupilotmega as mav;
use nalgebra::Vector3;

fn commands(f: &Fake, cmd: mav::MavCmd) -> Vec<&Sent> {
    f.sent
        .iter()
        .filter(|s| matches!(&s.msg, MavMessage::COMMAND_LONG(c) if c.command == cmd))
        .collect()
}

fn reason_of(f: &Fake, to: State) -> Option<String> {
    f.events.iter().rev().find_map(|e| match e {
        VehicleEvent::Transition { to: t, reason, .. } if *t == to => Some(reason.clone()),
        _ => None,
    })
}

#[test]
fn a_start_before_discovery_is_refused_with_what_to_wait_for() {
    let mut m = takeoff_machine();
    let e = m
        .command(std::time::Duration::from_secs(1), VehicleCommand::Start)
        .unwrap_err();
    assert_eq!(e, CommandError::NotDiscovered(SYSID));
    assert!(e.to_string().contains("wait for its heartbeat"));
}

#[test]
fn a_start_during_takeoff_is_accepted_and_the_start_goes_on() {
    let mut f = on_ground(Flavour::ArduPilot);
    let mut m = takeoff_machine();
    f.run(&mut m, 2.0);
    m.command(f.wall, VehicleCommand::Start).expect("start");
    for _ in 0..200 {
        f.run(&mut m, 0.05);
        if m.state() == State::TakingOff {
            break;
        }
    }
    assert_eq!(m.state(), State::TakingOff);
    // A GCS repeating MISSION_START while the vehicle climbs: accepted, not DENIED.
    for _ in 0..10 {
        m.command(f.wall, VehicleCommand::Start)
            .expect("early start accepted");
        f.run(&mut m, 0.1);
    }
    f.run(&mut m, 5.0);
    assert!(
        matches!(m.state(), State::Transit | State::Patrol),
        "{}",
        m.state()
    );
    assert_eq!(commands(&f, mav::MavCmd::MAV_CMD_NAV_TAKEOFF).len(), 1);
}

#[test]
fn arming_waits_for_the_autopilots_pre_arm_bit() {
    let mut f = on_ground(Flavour::Px4);
    f.report_status = true;
    f.ready_at = Some(f.boot + 12.0);
    let mut m = takeoff_machine();
    f.run(&mut m, 2.0);
    m.command(f.wall, VehicleCommand::Start).expect("start");
    let t_start = f.boot;
    f.run(&mut m, 8.0);
    assert_eq!(m.state(), State::Preflight);
    assert!(commands(&f, mav::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM).is_empty());
    f.run(&mut m, 8.0);
    let arms = commands(&f, mav::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM);
    assert_eq!(arms.len(), 1, "one arm, once ready");
    assert!(arms[0].vt >= t_start + 10.0);
    assert!(f.armed);
}

#[test]
fn a_refused_arm_is_retried_with_back_off_and_then_flies() {
    let mut f = on_ground(Flavour::ArduPilot);
    f.ready_at = Some(f.boot + 20.0);
    let mut m = takeoff_machine();
    f.run(&mut m, 2.0);
    m.command(f.wall, VehicleCommand::Start).expect("start");
    f.run(&mut m, 30.0);
    let arms = commands(&f, mav::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM);
    // 2, 4, 8 s back-off: a handful of attempts in 20 s, not one a second.
    assert!((3..=6).contains(&arms.len()), "{} arm attempts", arms.len());
    let gaps: Vec<f64> = arms.windows(2).map(|w| w[1].vt - w[0].vt).collect();
    assert!(gaps.windows(2).all(|g| g[1] >= g[0] - 0.1), "gaps {gaps:?}");
    assert!(f.armed);
    assert!(
        matches!(
            m.state(),
            State::Transit
                | State::Patrol
                | State::TakingOff
                | State::PreStream
                | State::ModeSwitch
        ),
        "{}",
        m.state()
    );
    assert!(f.events.iter().any(|e| matches!(e,
        VehicleEvent::Notice { text, .. } if text.contains("PreArm: Need 3D Fix"))));
}

#[test]
fn an_arm_refused_for_good_gives_up_with_the_autopilots_reason() {
    for (flavour, refusal) in [
        (Flavour::ArduPilot, mav::MavResult::MAV_RESULT_FAILED),
        (
            Flavour::Px4,
            mav::MavResult::MAV_RESULT_TEMPORARILY_REJECTED,
        ),
    ] {
        let mut f = on_ground(flavour);
        f.ready_at = Some(1e9);
        f.arm_refusal = refusal;
        let mut m = takeoff_machine();
        f.run(&mut m, 2.0);
        m.command(f.wall, VehicleCommand::Start).expect("start");
        f.run(&mut m, 130.0);
        assert_eq!(m.state(), State::Failed, "{flavour:?}");
        let why = reason_of(&f, State::Failed).unwrap_or_default();
        assert!(why.contains("not armable"), "{why}");
        if flavour == Flavour::ArduPilot {
            assert!(why.contains("PreArm: Need 3D Fix"), "{why}");
        } else {
            assert!(why.contains("TEMPORARILY_REJECTED"), "{why}");
        }
        // Given up: nothing more is sent.
        let n = f.sent.len();
        f.run(&mut m, 20.0);
        let after: Vec<_> = f.sent[n..]
            .iter()
            .filter(|s| matches!(&s.msg, MavMessage::COMMAND_LONG(c) if c.command == mav::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM))
            .collect();
        assert!(after.is_empty());
    }
}

/// PX4 sets home again at arming, and on SIH its altitude estimate wanders while disarmed: a
/// take-off target from the HOME_POSITION heard before arming (500.0 m) would climb 0.6 m
/// short of takeoff_alt. The target is the vehicle's own altitude (500.6 m) + takeoff_alt.
#[test]
fn px4_takeoff_is_aimed_from_the_vehicles_altitude_not_a_stale_home() {
    let mut f = on_ground(Flavour::Px4);
    f.home_amsl = Some(500.0);
    f.ground_amsl = 500.6;
    let mut m = takeoff_machine();
    f.run(&mut m, 3.0);
    // The home PX4 sets at arming is not heard before the take-off goes out.
    f.next_home = f64::INFINITY;
    m.command(f.wall, VehicleCommand::Start).expect("start");
    f.run(&mut m, 3.0);
    let takeoffs = commands(&f, mav::MavCmd::MAV_CMD_NAV_TAKEOFF);
    let first = takeoffs.first().expect("a takeoff was sent");
    let MavMessage::COMMAND_LONG(c) = &first.msg else {
        panic!("not a COMMAND_LONG");
    };
    assert!(
        (f64::from(c.param7) - 505.6).abs() < 0.01,
        "param7 {}",
        c.param7
    );
}

/// PX4 ends AUTO.TAKEOFF 0.8 m short (NAV_MC_ALT_RAD) and climbs on to the target in
/// AUTO.LOITER: the start waits until the vehicle is within 0.2 m of the target (in AMSL, as
/// PX4 sets home again during the climb) before it takes over; on real SITL it handed over at
/// 4.6-4.7 m of a 5 m take-off.
#[test]
fn px4_takeoff_hands_over_once_the_loiter_has_climbed_to_the_target() {
    let mut f = on_ground(Flavour::Px4);
    f.home_amsl = Some(500.0);
    f.ground_amsl = 500.0;
    f.takeoff_stop = 4.2;
    f.loiter_climb_to = Some(5.0);
    let mut m = takeoff_machine();
    f.run(&mut m, 3.0);
    m.command(f.wall, VehicleCommand::Start).expect("start");
    let mut handed_over_at = None;
    for _ in 0..400 {
        f.run(&mut m, 0.05);
        if !f.set_mode_requests(ModeTarget::Control).is_empty() {
            handed_over_at = Some(-f.pos_ned.z);
            break;
        }
    }
    let alt = handed_over_at.expect("the daemon took over");
    assert!(alt >= 4.8, "took over at {alt:.2} m");
}

/// If PX4's loiter never reaches the target, the start goes on after a while all the same.
#[test]
fn px4_takeoff_that_never_settles_goes_on_after_the_settle_time() {
    let mut f = on_ground(Flavour::Px4);
    f.home_amsl = Some(500.0);
    f.takeoff_stop = 4.2;
    let mut m = takeoff_machine();
    f.run(&mut m, 3.0);
    m.command(f.wall, VehicleCommand::Start).expect("start");
    f.run(&mut m, 12.0);
    assert!(f.set_mode_requests(ModeTarget::Control).is_empty());
    f.run(&mut m, 12.0);
    assert!(!f.set_mode_requests(ModeTarget::Control).is_empty());
    assert!(f.events.iter().any(|e| matches!(e,
        VehicleEvent::Notice { text, .. } if text.contains("takeoff complete by the autopilot"))));
}

#[test]
fn px4_takeoff_that_stops_short_completes_by_the_autopilots_word() {
    let mut f = on_ground(Flavour::Px4);
    // PX4 ends its take-off within NAV_MC_ALT_RAD of its own target, which can lie below
    // takeoff_alt (a target from a stale home): the daemon goes on by the mode change.
    f.takeoff_stop = 4.25;
    let mut m = takeoff_machine();
    f.run(&mut m, 2.0);
    m.command(f.wall, VehicleCommand::Start).expect("start");
    f.run(&mut m, 10.0);
    assert!(
        matches!(m.state(), State::Transit | State::Patrol),
        "{}",
        m.state()
    );
    assert!(f.events.iter().any(|e| matches!(e,
        VehicleEvent::Notice { text, .. } if text.contains("takeoff complete by the autopilot"))));
}

#[test]
fn a_takeoff_that_never_completes_times_out() {
    let mut f = on_ground(Flavour::ArduPilot);
    f.takeoff_stop = 1.0; // stuck low, still in GUIDED
    let mut m = takeoff_machine();
    f.run(&mut m, 2.0);
    m.command(f.wall, VehicleCommand::Start).expect("start");
    f.run(&mut m, 70.0);
    assert_eq!(m.state(), State::Failed);
    let why = reason_of(&f, State::Failed).unwrap_or_default();
    assert!(why.contains("takeoff not complete"), "{why}");
}

#[test]
fn a_fleet_stop_leaves_a_vehicle_someone_else_took_alone() {
    let mut f = Fake::new(Flavour::ArduPilot);
    let mut m = machine(shared(circle(20.0)), limits());
    to_patrol(&mut f, &mut m);
    f.run(&mut m, 2.0);
    f.mode = 5; // LOITER, by the GCS
    let hb = f.heartbeat();
    f.deliver(&mut m, &hb);
    assert_eq!(m.state(), State::PilotOverride);
    let t = f.boot;
    let e = m
        .command(f.wall, VehicleCommand::Stop(EndAction::Land))
        .unwrap_err();
    assert!(matches!(e, CommandError::NotInOurHands(..)), "{e}");
    f.collect(&mut m);
    f.run(&mut m, 5.0);
    assert!(f.sent.iter().all(|s| s.vt <= t || !matches!(&s.msg, MavMessage::COMMAND_LONG(c)
        if c.command == mav::MavCmd::MAV_CMD_NAV_LAND || c.command == mav::MavCmd::MAV_CMD_DO_SET_MODE)));
    assert_eq!(m.state(), State::PilotOverride);
    // A vehicle never started is not ours either.
    let mut f = Fake::new(Flavour::Px4);
    let mut m = machine(shared(circle(20.0)), limits());
    f.run(&mut m, 1.5);
    assert!(m
        .command(f.wall, VehicleCommand::Stop(EndAction::Rtl))
        .is_err());
}

#[test]
fn shutdown_leaves_an_end_action_the_autopilot_has_alone() {
    let mut safety = limits();
    safety.end_action = EndAction::Land;
    let mut f = Fake::new(Flavour::ArduPilot);
    f.acks = true;
    let mut m = machine(shared(circle(20.0)), safety);
    to_patrol(&mut f, &mut m);
    f.run(&mut m, 2.0);
    m.command(f.wall, VehicleCommand::Stop(EndAction::Land))
        .expect("stop");
    f.collect(&mut m);
    f.touchdown_at = Some(f.boot + 30.0); // a slow descent
    f.run(&mut m, 1.5);
    assert_eq!(m.state(), State::Ending(EndAction::Land));
    let t = f.boot;
    m.shutdown();
    f.collect(&mut m);
    assert!(
        commands(&f, mav::MavCmd::MAV_CMD_DO_SET_MODE)
            .iter()
            .all(|s| s.vt < t),
        "shutdown commanded a landing vehicle"
    );
    assert!(f.flavour.is_mode(f.mode, ModeTarget::Land));
}

#[test]
fn shutdown_while_pre_streaming_sends_no_mode_change() {
    let mut f = Fake::new(Flavour::Px4);
    f.mode = px4_custom_mode(4, 3); // AUTO.LOITER
    let mut m = machine(shared(circle(20.0)), limits());
    f.run(&mut m, 1.5);
    m.command(f.wall, VehicleCommand::Start).expect("start");
    f.collect(&mut m);
    f.run(&mut m, 0.3);
    assert_eq!(m.state(), State::PreStream);
    let n = f.sent.len();
    m.shutdown();
    f.collect(&mut m);
    assert!(!f.sent[n..]
        .iter()
        .any(|s| matches!(&s.msg, MavMessage::COMMAND_LONG(_))));
}

#[test]
fn shutdown_mid_patrol_asks_the_autopilot_to_hold_once() {
    let mut f = Fake::new(Flavour::Px4);
    let mut m = machine(shared(circle(20.0)), limits());
    to_patrol(&mut f, &mut m);
    let n = f.set_mode_requests(ModeTarget::Hold).len();
    m.shutdown();
    f.collect(&mut m);
    f.run(&mut m, 3.0);
    assert_eq!(f.set_mode_requests(ModeTarget::Hold).len(), n + 1);
    assert_eq!(m.state(), State::Done);
}

#[test]
fn positions_that_stop_while_heartbeats_go_on_hold_then_rejoin() {
    let mut f = Fake::new(Flavour::ArduPilot);
    let mut m = machine(shared(circle(20.0)), limits());
    to_patrol(&mut f, &mut m);
    f.run(&mut m, 3.0);
    f.positions_off = true;
    // Nothing else carries a time stamp here: the loss shows by wall time, at link_timeout.
    f.run(&mut m, 4.0);
    assert_eq!(m.state(), State::Paused(HoldReason::Telemetry));
    // Holding the last setpoint: zero velocity.
    let last = f
        .sent
        .iter()
        .rev()
        .find(|s| is_setpoint(&s.msg))
        .expect("setpoint");
    if let MavMessage::SET_POSITION_TARGET_LOCAL_NED(sp) = &last.msg {
        assert_eq!((sp.vx, sp.vy, sp.vz), (0.0, 0.0, 0.0));
    }
    // The streams are asked for again.
    let t = f.boot;
    f.run(&mut m, 1.0);
    assert!(f
        .sent
        .iter()
        .any(|s| s.vt > t - 2.5 && matches!(&s.msg, MavMessage::REQUEST_DATA_STREAM(_))));
    f.positions_off = false;
    f.run(&mut m, 1.0);
    assert!(
        matches!(m.state(), State::Patrol | State::Transit),
        "{}",
        m.state()
    );
}

#[test]
fn a_vehicle_outside_the_fence_is_held_then_ended() {
    let mut safety = limits();
    safety.end_action = EndAction::Rtl;
    let mut f = Fake::new(Flavour::ArduPilot);
    let mut m = machine(shared(circle(20.0)), safety);
    to_patrol(&mut f, &mut m);
    f.run(&mut m, 2.0);
    // Blown out of the 40 m fence, and stuck there.
    f.stuck = true;
    f.pos_ned = Vector3::new(20.0, 30.0, -10.0);
    f.run(&mut m, 0.5);
    assert_eq!(m.state(), State::Paused(HoldReason::Geofence));
    assert!(reason_of(&f, State::Paused(HoldReason::Geofence))
        .is_some_and(|r| r.contains("vehicle outside the geofence")));
    f.run(&mut m, 11.0);
    assert_eq!(m.state(), State::Ending(EndAction::Rtl));
    assert!(!f.set_mode_requests(ModeTarget::Rtl).is_empty());
}

#[test]
fn someone_elses_position_target_is_a_takeover() {
    let mut f = Fake::new(Flavour::ArduPilot);
    let mut m = machine(shared(circle(20.0)), limits());
    to_patrol(&mut f, &mut m);
    f.run(&mut m, 1.0);
    let fly_here =
        MavMessage::SET_POSITION_TARGET_GLOBAL_INT(mav::SET_POSITION_TARGET_GLOBAL_INT_DATA {
            target_system: SYSID,
            target_component: 1,
            ..Default::default()
        });
    m.foreign_command(f.wall, SystemId(255), &fly_here);
    assert_eq!(m.state(), State::PilotOverride);
    let t = f.boot;
    f.collect(&mut m);
    f.run(&mut m, 3.0);
    assert!(f.setpoints_after(t).is_empty());
    // Telemetry requests from the GCS are not a takeover.
    let mut f = Fake::new(Flavour::ArduPilot);
    let mut m = machine(shared(circle(20.0)), limits());
    to_patrol(&mut f, &mut m);
    let interval = MavMessage::COMMAND_LONG(mav::COMMAND_LONG_DATA {
        command: mav::MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
        target_system: SYSID,
        target_component: 1,
        ..Default::default()
    });
    m.foreign_command(f.wall, SystemId(255), &interval);
    assert_eq!(m.state(), State::Patrol);
    let _ = ComponentId(1);
}

#[test]
fn a_denied_mode_change_is_not_retried() {
    let mut f = Fake::new(Flavour::ArduPilot);
    f.mode = 5;
    f.acks = true;
    f.deny_mode = Some(ModeTarget::Control);
    let mut m = machine(shared(circle(20.0)), limits());
    f.run(&mut m, 1.5);
    m.command(f.wall, VehicleCommand::Start).expect("start");
    f.collect(&mut m);
    f.run(&mut m, 8.0);
    assert_eq!(f.set_mode_requests(ModeTarget::Control).len(), 1);
    assert_eq!(m.state(), State::Ready);
    assert!(reason_of(&f, State::Ready).is_some_and(|r| r.contains("DENIED")));
}
