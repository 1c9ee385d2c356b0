//! The vehicle state machine against a scripted fake autopilot (sans-IO: no sockets, no
//! sleeps; wall time and the vehicle's boot clock are advanced by the test).
// REQUEST_DATA_STREAM is deprecated in the XML, but ArduPilot needs it: the tests check it.
#![allow(deprecated)]

use crate::fake_autopilot;

use fake_autopilot::*;
use hyperpatrol::vehicle::frames::{enu_to_ned, yaw_enu_to_ned};
use hyperpatrol::vehicle::modes::px4_custom_mode;
use hyperpatrol::vehicle::{
    shared, ComponentId, EndAction, Flavour, HoldReason, MavMessage, ModeTarget, State, TrajSample,
    Trajectory, VehicleCommand, VehicleEvent,
};
use mavlink::dialects::ardupilotmega as mav;
use nalgebra::Vector3;
use std::time::Duration;

#[test]
fn discovery_sets_flavour_from_the_heartbeat() {
    for (flavour, expect) in [
        (Flavour::Px4, Flavour::Px4),
        (Flavour::ArduPilot, Flavour::ArduPilot),
    ] {
        let mut f = Fake::new(flavour);
        let mut m = machine(shared(circle(20.0)), limits());
        assert_eq!(m.state(), State::Discovering);
        f.run(&mut m, 1.2);
        assert_eq!(m.flavour(), Some(expect));
        assert_eq!(m.state(), State::Ready);
    }
    // A heartbeat from a non-autopilot (MAV_AUTOPILOT_INVALID) is not a vehicle.
    let mut m = machine(shared(circle(20.0)), limits());
    let mut hb = Fake::new(Flavour::Px4).heartbeat();
    if let MavMessage::HEARTBEAT(h) = &mut hb {
        h.autopilot = mav::MavAutopilot::MAV_AUTOPILOT_INVALID;
    }
    m.handle_message(Duration::from_secs(1), ComponentId(1), &hb);
    assert_eq!(m.flavour(), None);
    // Nor is a heartbeat from another component of the vehicle's system.
    let hb = Fake::new(Flavour::Px4).heartbeat();
    m.handle_message(Duration::from_secs(1), ComponentId(191), &hb);
    assert_eq!(m.flavour(), None);
}

#[test]
fn px4_streams_setpoints_at_least_one_second_before_offboard() {
    let mut f = Fake::new(Flavour::Px4);
    let mut m = machine(shared(circle(20.0)), limits());
    to_patrol(&mut f, &mut m);
    let offboard = f.set_mode_requests(ModeTarget::Control);
    let first_mode = offboard.first().map(|s| s.vt).unwrap_or(f64::NAN);
    let before: Vec<_> = f
        .sent
        .iter()
        .filter(|s| is_setpoint(&s.msg) && s.vt <= first_mode)
        .collect();
    let first_sp = before.first().map(|s| s.vt).unwrap_or(f64::NAN);
    assert!(
        first_mode - first_sp >= 1.0 - 1e-9,
        "prestream {first_sp}..{first_mode}"
    );
    assert!(
        before.len() >= 20,
        "only {} setpoints before OFFBOARD",
        before.len()
    );
    // The pre-stream holds the vehicle where it is.
    let held = sp_ned(before[0]);
    assert!(
        (held - Vector3::new(2.0, 1.0, -10.0)).norm() < 1e-4,
        "held {held}"
    );
    let ts = transitions(&f);
    assert!(ts.contains(&(State::PreStream, State::ModeSwitch)));
    assert!(ts.contains(&(State::ModeSwitch, State::Transit)));
    assert!(ts.contains(&(State::Transit, State::Patrol)));
}

#[test]
fn ardupilot_requests_guided_and_its_telemetry_streams() {
    let mut f = Fake::new(Flavour::ArduPilot);
    let mut m = machine(shared(circle(20.0)), limits());
    f.run(&mut m, 1.2);
    let streams: Vec<_> = f
        .sent
        .iter()
        .filter_map(|s| match &s.msg {
            MavMessage::REQUEST_DATA_STREAM(r) => Some(r.clone()),
            _ => None,
        })
        .collect();
    assert!(streams.iter().any(|r| r.req_stream_id
        == mav::MavDataStream::MAV_DATA_STREAM_POSITION
        && r.start_stop == 1
        && r.target_system == SYSID
        && r.req_message_rate > 0));
    let intervals: Vec<f32> = f
        .sent
        .iter()
        .filter_map(|s| match &s.msg {
            MavMessage::COMMAND_LONG(c)
                if c.command == mav::MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL =>
            {
                Some(c.param1)
            }
            _ => None,
        })
        .collect();
    for id in [32.0, 33.0, 242.0, 245.0] {
        assert!(intervals.contains(&id), "no interval request for {id}");
    }
    m.command(f.wall, VehicleCommand::Start).expect("start");
    f.run(&mut m, 2.0);
    let guided = f.set_mode_requests(ModeTarget::Control);
    assert!(!guided.is_empty());
    if let MavMessage::COMMAND_LONG(c) = &guided[0].msg {
        assert_eq!(
            (c.param2, c.target_system, c.target_component),
            (4.0, SYSID, 1)
        );
    }
    assert!(matches!(m.state(), State::Transit | State::Patrol));
}

#[test]
fn patrol_setpoints_are_the_plan_in_local_ned() {
    let plan = circle(20.0);
    let mut f = Fake::new(Flavour::Px4);
    let mut m = machine(shared(plan), limits());
    // The plan itself on the wire: with the feed-forward on, the setpoints run ahead by the
    // lag it learns of this fake (a setpoint period); tests/vehicle_feedforward.rs.
    m.set_feedforward(false);
    to_patrol(&mut f, &mut m);
    let t0 = f.boot;
    f.run(&mut m, 5.0);
    let home = Vector3::new(30.0, -5.0, 0.0);
    let patrol_rows: Vec<_> = f
        .rows
        .iter()
        .filter(|r| r.state == State::Patrol && r.vehicle_time > t0)
        .collect();
    let sps = f.setpoints_after(t0);
    assert_eq!(patrol_rows.len(), sps.len());
    assert!(sps.len() >= 95, "{} setpoints in 5 s at 20 Hz", sps.len());
    for (row, s) in patrol_rows.iter().zip(&sps) {
        let sp = local(&s.msg).expect("local setpoint");
        assert_eq!(sp.type_mask.bits(), 2048);
        assert_eq!(sp.coordinate_frame, mav::MavFrame::MAV_FRAME_LOCAL_NED);
        assert_eq!((sp.target_system, sp.target_component), (SYSID, 1));
        let want = plan.sample(row.plan_time);
        // ENU (x east, y north, z up) relative to home -> NED (north, east, down).
        let rel = want.pos - home;
        let ned = Vector3::new(rel.y, rel.x, -rel.z);
        assert!((sp_ned(s) - ned).norm() < 1e-3, "{} vs {ned}", sp_ned(s));
        let vel = Vector3::new(f64::from(sp.vx), f64::from(sp.vy), f64::from(sp.vz));
        assert!((vel - Vector3::new(want.vel.y, want.vel.x, -want.vel.z)).norm() < 1e-4);
        let yaw = std::f64::consts::FRAC_PI_2 - want.yaw;
        let dyaw = (f64::from(sp.yaw) - yaw).rem_euclid(std::f64::consts::TAU);
        assert!(!(1e-4..=std::f64::consts::TAU - 1e-4).contains(&dyaw));
        assert_eq!(enu_to_ned(&rel), ned);
        assert!((yaw_enu_to_ned(want.yaw) - f64::from(sp.yaw)).abs() < 1e-4);
    }
    // Trajectory time follows vehicle time.
    let (a, b) = (patrol_rows[0], patrol_rows[patrol_rows.len() - 1]);
    assert!(((b.plan_time - a.plan_time) - (b.vehicle_time - a.vehicle_time)).abs() < 1e-6);
}

#[test]
fn trajectory_runs_on_the_vehicle_clock_at_ten_times_real_time() {
    let mut f = Fake::new(Flavour::Px4);
    f.speedup = 10.0;
    let mut m = machine(shared(circle(20.0)), limits());
    to_patrol(&mut f, &mut m);
    let (w0, v0, p0) = (f.wall, f.boot, m.plan_time());
    f.run(&mut m, 10.0);
    let wall = (f.wall - w0).as_secs_f64();
    assert!((wall - 1.0).abs() < 1e-3, "wall {wall}");
    assert!(
        (m.plan_time() - p0 - (f.boot - v0)).abs() < 0.02,
        "plan advanced {}",
        m.plan_time() - p0
    );
    // 20 Hz of *vehicle* time: ~200 setpoints in 10 vehicle seconds (1 wall second).
    let n = f.setpoints_after(v0).len();
    assert!((195..=205).contains(&n), "{n} setpoints");
}

#[test]
fn pilot_mode_change_stops_setpoints_at_once_and_is_never_retaken() {
    let mut f = Fake::new(Flavour::Px4);
    let mut m = machine(shared(circle(20.0)), limits());
    to_patrol(&mut f, &mut m);
    f.run(&mut m, 2.0);
    // The pilot switches to POSCTL; the very next heartbeat shows it.
    f.mode = px4_custom_mode(3, 0);
    let hb = f.heartbeat();
    f.deliver(&mut m, &hb);
    let t_override = f.boot;
    assert_eq!(m.state(), State::PilotOverride);
    f.run(&mut m, 15.0);
    assert!(
        f.setpoints_after(t_override).is_empty(),
        "setpoints after override"
    );
    let retake = f
        .set_mode_requests(ModeTarget::Control)
        .iter()
        .filter(|s| s.vt > t_override)
        .count();
    assert_eq!(retake, 0);
    assert_eq!(m.state(), State::PilotOverride);
    assert!(f.events.iter().any(|e| matches!(e,
        VehicleEvent::Transition { to: State::PilotOverride, reason, .. } if reason.contains("POSCTL"))));
    // Only an explicit start takes control again.
    m.command(f.wall, VehicleCommand::Start)
        .expect("explicit restart");
    f.run(&mut m, 3.0);
    assert!(!f.setpoints_after(t_override).is_empty());
}

#[test]
fn ardupilot_link_loss_stops_and_rejoins_without_a_jump() {
    let mut f = Fake::new(Flavour::ArduPilot);
    let mut m = machine(shared(circle(20.0)), limits());
    to_patrol(&mut f, &mut m);
    f.run(&mut m, 10.0);
    f.link_up = false;
    let t_cut = f.boot;
    f.run(&mut m, 3.5);
    assert_eq!(m.state(), State::LinkLost);
    let t_lost = f.boot;
    f.run(&mut m, 6.0);
    // No setpoints once the loss is declared (a few went out during the timeout itself).
    assert!(f.setpoints_after(t_lost).is_empty());
    assert!(f.setpoints_after(t_cut).len() <= 3 * 20 + 2);
    // The vehicle drifted while we could not see it; GUIDED held (ArduPilot semantics).
    f.pos_ned += Vector3::new(1.5, -1.0, 0.3);
    f.link_up = true;
    f.next_hb = f.boot;
    f.next_pos = f.boot + 0.02;
    let t_back = f.boot;
    let reported = f.pos_enu();
    f.run(&mut m, 20.0);
    let after = f.setpoints_after(t_back);
    assert!(!after.is_empty(), "no rejoin");
    let home = Vector3::new(30.0, -5.0, 0.0);
    let first = sp_ned(after[0]);
    let first_enu = home + Vector3::new(first.y, first.x, -first.z);
    assert!(
        (first_enu - reported).norm() <= 1.0,
        "first setpoint {first_enu} vs reported {reported}"
    );
    // And no jump afterwards either: 20 Hz steps stay small.
    let max_step = after
        .windows(2)
        .map(|w| (sp_ned(w[1]) - sp_ned(w[0])).norm())
        .fold(0.0, f64::max);
    assert!(max_step < 0.5, "max step {max_step}");
    assert_eq!(m.state(), State::Patrol);
    // Streams were requested again after the reconnect (ArduPilot forgets them).
    assert!(f
        .sent
        .iter()
        .any(|s| s.vt >= t_back && matches!(&s.msg, MavMessage::REQUEST_DATA_STREAM(_))));
}

#[test]
fn px4_link_loss_with_failsafe_waits_for_an_explicit_start() {
    let mut f = Fake::new(Flavour::Px4);
    let mut m = machine(shared(circle(20.0)), limits());
    to_patrol(&mut f, &mut m);
    f.run(&mut m, 3.0);
    f.link_up = false;
    f.run(&mut m, 4.0);
    assert_eq!(m.state(), State::LinkLost);
    // PX4's offboard-loss failsafe put it in AUTO.LOITER meanwhile.
    f.mode = px4_custom_mode(4, 3);
    f.link_up = true;
    f.next_hb = f.boot;
    f.next_pos = f.boot + 0.02;
    let t_back = f.boot;
    f.run(&mut m, 5.0);
    assert_eq!(m.state(), State::Interrupted);
    assert!(f.setpoints_after(t_back).is_empty());
    m.command(f.wall, VehicleCommand::Start).expect("resume");
    let reported = f.pos_enu();
    let t_start = f.boot;
    f.run(&mut m, 5.0);
    let after = f.setpoints_after(t_start);
    let first = sp_ned(after[0]);
    let first_enu = Vector3::new(30.0, -5.0, 0.0) + Vector3::new(first.y, first.x, -first.z);
    assert!((first_enu - reported).norm() <= 1.0);
    assert!(matches!(m.state(), State::Patrol | State::Transit));
}

#[test]
fn geofence_never_sends_a_point_outside_and_holds() {
    // A 34 m fence around the axis.
    let mut safety = limits();
    safety.max_radius = 34.0;
    // Start inside the fence: a circle of radius 25 that later widens beyond it.
    #[derive(Debug)]
    struct Widening;
    impl Trajectory for Widening {
        fn sample(&self, t: f64) -> TrajSample {
            let c = circle(25.0 + t * 0.5);
            let mut s = c.sample(t);
            s.vel = Vector3::zeros();
            s.acc = Vector3::zeros();
            s
        }
        fn duration(&self) -> f64 {
            120.0
        }
    }
    let mut f = Fake::new(Flavour::Px4);
    let mut m = machine(shared(Widening), safety);
    to_patrol(&mut f, &mut m);
    f.run(&mut m, 30.0);
    let home = Vector3::new(30.0, -5.0, 0.0);
    for s in f.sent.iter().filter(|s| is_setpoint(&s.msg)) {
        let n = sp_ned(s);
        let enu = home + Vector3::new(n.y, n.x, -n.z);
        assert!(
            (enu.x * enu.x + enu.y * enu.y).sqrt() <= 34.0 + 1e-3,
            "setpoint outside the fence: {enu}"
        );
        assert!(enu.z >= 2.0 - 1e-3 && enu.z <= 40.0 + 1e-3);
    }
    assert_eq!(m.state(), State::Paused(HoldReason::Geofence));
    assert!(f.events.iter().any(|e| matches!(e,
        VehicleEvent::Notice { text, .. } if text.contains("geofence"))));
    // Still streaming (a hold), so PX4 keeps OFFBOARD.
    let t = f.boot;
    f.run(&mut m, 1.0);
    assert!(f.setpoints_after(t).len() >= 19);
}

#[test]
fn pause_holds_the_position_with_zero_velocity_and_continue_rejoins() {
    let mut f = Fake::new(Flavour::ArduPilot);
    let mut m = machine(shared(circle(20.0)), limits());
    to_patrol(&mut f, &mut m);
    f.run(&mut m, 5.0);
    let here = f.pos_ned;
    m.command(f.wall, VehicleCommand::Pause).expect("pause");
    let t = f.boot;
    f.run(&mut m, 5.0);
    let held = f.setpoints_after(t);
    assert!(held.len() >= 95);
    // Held where the vehicle was last reported (at most one 20 Hz report ago).
    let hold = sp_ned(held[0]);
    assert!((hold - here).norm() < 0.25, "hold {hold} vs {here}");
    for s in &held {
        let sp = local(&s.msg).expect("local");
        assert!((sp_ned(s) - hold).norm() < 1e-6, "moved while paused");
        assert_eq!((sp.vx, sp.vy, sp.vz), (0.0, 0.0, 0.0));
        assert_eq!((sp.afx, sp.afy, sp.afz), (0.0, 0.0, 0.0));
        assert_eq!(sp.type_mask.bits(), 2048);
    }
    assert_eq!(m.state(), State::Paused(HoldReason::Commanded));
    let frozen = m.plan_time();
    m.command(f.wall, VehicleCommand::Continue)
        .expect("continue");
    let t = f.boot;
    f.run(&mut m, 5.0);
    assert_eq!(m.state(), State::Patrol);
    assert!(m.plan_time() > frozen);
    let after = f.setpoints_after(t);
    assert!((sp_ned(after[0]) - here).norm() < 0.3);
}

#[test]
fn scale_change_blends_between_plans_without_a_jump() {
    blends_onto_a_bigger_circle(600.0);
}

/// An endless patrol's plans last for ever (`duration` infinite without `max_duration`): the
/// swap's ratio of durations must not turn the plan clock into NaN.
#[test]
fn an_endless_plan_replaced_blends_without_a_jump() {
    blends_onto_a_bigger_circle(f64::INFINITY);
}

fn blends_onto_a_bigger_circle(duration: f64) {
    let mut f = Fake::new(Flavour::Px4);
    let mut m = machine(
        shared(Circle {
            duration,
            ..circle(20.0)
        }),
        limits(),
    );
    to_patrol(&mut f, &mut m);
    f.run(&mut m, 5.0);
    let t = f.boot;
    let before = m.plan_time();
    let bigger = Circle {
        duration,
        ..circle(26.0)
    };
    m.replace_plan(f.wall, shared(bigger), 5.0);
    assert!(
        (m.plan_time() - before).abs() < 1.0,
        "plan time {} after {before}",
        m.plan_time()
    );
    f.run(&mut m, 15.0);
    let after = f.setpoints_after(t);
    let steps: Vec<f64> = after
        .windows(2)
        .map(|w| (sp_ned(w[1]) - sp_ned(w[0])).norm())
        .collect();
    let max_step = steps.iter().copied().fold(0.0, f64::max);
    // Plan speed 2.6 m/s plus at most half the 5 m/s cruise from the blend, at 20 Hz:
    // (2.6 + 2.5) / 20 ≈ 0.26 m. Swapping without a blend would jump 6 m.
    assert!(max_step < 0.3, "max step {max_step}");
    // After the blend the setpoints are on the new circle.
    let home = Vector3::new(30.0, -5.0, 0.0);
    let last = sp_ned(after[after.len() - 1]);
    let enu = home + Vector3::new(last.y, last.x, -last.z);
    assert!(
        ((enu.x * enu.x + enu.y * enu.y).sqrt() - 26.0).abs() < 0.01,
        "{enu}"
    );
}

#[test]
fn tracking_error_beyond_the_bound_holds_after_the_grace_period() {
    let mut f = Fake::new(Flavour::Px4);
    let mut m = machine(shared(circle(20.0)), limits());
    to_patrol(&mut f, &mut m);
    f.stuck = true;
    let t = f.boot;
    f.run(&mut m, 6.0);
    assert_eq!(m.state(), State::Paused(HoldReason::TrackingError));
    // It did not give up before the error (2.0 m/s × t > 5 m after 2.5 s) plus the 2 s grace.
    let at = f
        .sent
        .iter()
        .filter(|s| is_setpoint(&s.msg) && s.state == State::Paused(HoldReason::TrackingError))
        .map(|s| s.vt)
        .next()
        .unwrap_or(f64::NAN);
    assert!(at - t > 4.0, "held after {}", at - t);
    // Holding where the vehicle is, not where the plan went.
    let last = f
        .sent
        .iter()
        .rev()
        .find(|s| is_setpoint(&s.msg))
        .map(sp_ned);
    assert!(last.is_some_and(|p| (p - f.pos_ned).norm() < 1e-3));
}

#[test]
fn end_of_plan_runs_the_end_action() {
    let mut plan = circle(20.0);
    plan.duration = 8.0;
    let mut safety = limits();
    safety.end_action = EndAction::Rtl;
    let mut f = Fake::new(Flavour::ArduPilot);
    let mut m = machine(shared(plan), safety);
    to_patrol(&mut f, &mut m);
    f.run(&mut m, 9.0);
    // In RTL but still flying: the end action is not done until the vehicle is down.
    assert!(
        matches!(m.state(), State::Ending(EndAction::Rtl)),
        "{}",
        m.state()
    );
    f.run(&mut m, 3.0);
    assert_eq!(m.state(), State::Done);
    assert!(!f.armed);
    assert!(!f.set_mode_requests(ModeTarget::Rtl).is_empty());
    let done_at = f.boot;
    f.run(&mut m, 3.0);
    assert!(f.setpoints_after(done_at).is_empty());
}

#[test]
fn takeoff_only_after_an_explicit_start() {
    let mut safety = limits();
    safety.takeoff_alt = Some(5.0);
    safety.min_alt = 1.0;
    let mut f = Fake::new(Flavour::ArduPilot);
    f.armed = false;
    f.mode = 0;
    f.pos_ned = Vector3::zeros();
    let mut m = machine(shared(circle(20.0)), safety);
    let autopilot_cmds = |f: &Fake| -> Vec<mav::MavCmd> {
        f.sent
            .iter()
            .filter_map(|s| match &s.msg {
                MavMessage::COMMAND_LONG(c)
                    if c.command != mav::MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL
                        && c.command != mav::MavCmd::MAV_CMD_REQUEST_MESSAGE =>
                {
                    Some(c.command)
                }
                _ => None,
            })
            .collect()
    };
    // Discovered and left alone: no mode change, no arming, however long it waits.
    f.run(&mut m, 30.0);
    assert_eq!(m.state(), State::Ready);
    assert!(autopilot_cmds(&f).is_empty(), "{:?}", autopilot_cmds(&f));
    assert!(!f.armed);
    m.command(f.wall, VehicleCommand::Start).expect("start");
    f.collect(&mut m);
    f.run(&mut m, 8.0);
    let cmds = autopilot_cmds(&f);
    // ArduPilot: GUIDED first, then arm, then takeoff.
    let pos = |c: mav::MavCmd| cmds.iter().position(|x| *x == c);
    let (g, a, t) = (
        pos(mav::MavCmd::MAV_CMD_DO_SET_MODE),
        pos(mav::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM),
        pos(mav::MavCmd::MAV_CMD_NAV_TAKEOFF),
    );
    assert!(g < a && a < t && g.is_some(), "{cmds:?}");
    let ts = transitions(&f);
    assert!(ts.contains(&(State::Ready, State::Preflight)), "{ts:?}");
    assert!(ts.contains(&(State::Arming, State::TakingOff)), "{ts:?}");
    // The start goes on by itself once the altitude is reached.
    assert!(ts.contains(&(State::TakingOff, State::PreStream)), "{ts:?}");
    assert!(
        matches!(m.state(), State::Transit | State::Patrol),
        "{}",
        m.state()
    );
}

#[test]
fn start_is_refused_when_disarmed_without_takeoff() {
    let mut f = Fake::new(Flavour::Px4);
    f.armed = false;
    let mut m = machine(shared(circle(20.0)), limits());
    f.run(&mut m, 1.5);
    assert!(m.command(f.wall, VehicleCommand::Start).is_err());
    f.run(&mut m, 2.0);
    assert!(f.setpoints_after(0.0).is_empty());
}

#[test]
fn global_origin_streams_global_int_relative_to_home() {
    // ArduPilot, armed, already in GUIDED; home 500 m AMSL; hovering 5 m above home at
    // mission ENU (20, 0, 15), i.e. on the circle's first point. No EKF origin reported.
    let plan = circle(20.0);
    let (sent, frame, _) = fly_global(Flavour::ArduPilot, false);
    let (lat, lon) = frame
        .enu_to_geodetic(Vector3::new(20.0, 0.0, 15.0))
        .to_deg_e7();
    let sent: Vec<(State, f64, mav::SET_POSITION_TARGET_GLOBAL_INT_DATA)> = sent
        .into_iter()
        .map(|(s, t, m)| match m {
            MavMessage::SET_POSITION_TARGET_GLOBAL_INT(sp) => (s, t, sp),
            other => panic!("{other:?} with a global origin"),
        })
        .collect();
    assert!(sent.len() > 300, "{} setpoints", sent.len());
    let (_, _, first) = &sent[0];
    assert_eq!((first.lat_int, first.lon_int), (lat, lon));
    assert!((first.alt - 5.0).abs() < 1e-3, "alt {}", first.alt);
    let patrol: Vec<_> = sent.iter().filter(|s| s.0 == State::Patrol).collect();
    assert!(!patrol.is_empty());
    for (_, t, sp) in patrol {
        assert_eq!(sp.type_mask.bits(), 2048);
        assert_eq!(sp.coordinate_frame as u32, 6);
        assert_eq!((sp.target_system, sp.target_component), (SYSID, 1));
        let want = plan.sample(*t);
        let g = frame.enu_to_geodetic(want.pos);
        let (wlat, wlon) = g.to_deg_e7();
        assert!((sp.lat_int - wlat).abs() <= 1 && (sp.lon_int - wlon).abs() <= 1);
        // Altitude relative to home: 490 + 15 - 500 = 5 m.
        assert!((f64::from(sp.alt) - 5.0).abs() < 1e-3);
    }
}
