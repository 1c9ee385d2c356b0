//! Faults the fault matrix (issue 10) found in the daemon, each replayed against the scripted
//! fake autopilot: a reboot mid-patrol, a telemetry gap shorter than the link timeout, a
//! takeoff refused or answered twice, and telemetry requests lost on the way.
#![allow(deprecated)]

use crate::fake_autopilot;

use fake_autopilot::*;
use hyperpatrol::vehicle::{
    shared, CommandError, Flavour, HoldReason, MavMessage, State, VehicleCommand, VehicleEvent,
    VehicleMachine,
};
use mavlink::dialects::ardupilotmega as mav;
use nalgebra::Vector3;

fn commands_since(f: &Fake, mark: usize, cmd: mav::MavCmd) -> usize {
    f.sent[mark..]
        .iter()
        .filter(|s| matches!(&s.msg, MavMessage::COMMAND_LONG(c) if c.command == cmd))
        .count()
}

fn texts(f: &Fake) -> Vec<String> {
    f.events
        .iter()
        .filter_map(|e| match e {
            VehicleEvent::Transition { to, reason, .. } => Some(format!("{to}: {reason}")),
            VehicleEvent::Notice { text, .. } => Some(text.clone()),
            VehicleEvent::AutopilotText { .. } => None,
        })
        .collect()
}

/// Runs in steps of `step` vehicle seconds, for at most `secs`, until the machine is in `to`.
fn run_until(f: &mut Fake, m: &mut VehicleMachine, to: State, step: f64, secs: f64) {
    for _ in 0..(secs / step).round() as usize {
        f.run(m, step);
        if m.state() == to {
            return;
        }
    }
    panic!("never reached {to}: {} ({:?})", m.state(), texts(f));
}

/// Starts a vehicle on the ground (after 2 s of discovery) and runs until it is in `to`.
fn start_until(f: &mut Fake, m: &mut VehicleMachine, to: State, step: f64) {
    f.run(m, 2.0);
    m.command(f.wall, VehicleCommand::Start).expect("start");
    run_until(f, m, to, step, 40.0);
}

/// Starts a vehicle on the ground and runs until it patrols.
fn launch(f: &mut Fake, m: &mut VehicleMachine) {
    start_until(f, m, State::Patrol, 0.1);
}

/// Starts a vehicle, cuts its link during the takeoff for longer than `link_timeout`, and
/// restores it: the start must go on to the patrol.
fn takeoff_through_a_link_loss(f: &mut Fake, m: &mut VehicleMachine) {
    start_until(f, m, State::TakingOff, 0.01);
    f.link_up = false;
    f.run(m, 4.0);
    assert_eq!(m.state(), State::LinkLost);
    f.link_up = true;
    run_until(f, m, State::Patrol, 0.1, 10.0);
}

#[test]
fn a_reboot_mid_patrol_stops_the_stream_says_so_and_waits_for_a_start() {
    let mut f = on_ground(Flavour::ArduPilot);
    let mut m = takeoff_machine();
    launch(&mut f, &mut m);
    f.run(&mut m, 3.0);
    let mark = f.sent.len();
    let events = f.events.len();
    f.reboot();
    f.run(&mut m, 15.0);
    let after = &f.sent[mark..];
    assert!(
        !after.iter().any(|s| is_setpoint(&s.msg)),
        "setpoints streamed to a rebooted autopilot"
    );
    assert_eq!(m.state(), State::Interrupted, "{:?}", texts(&f));
    let said: Vec<String> = texts(&f)[events..].to_vec();
    assert!(said.iter().any(|t| t.contains("rebooted")), "{said:?}");
    // It forgot its streams: asked again. Nothing arms or takes off without a start.
    assert!(after
        .iter()
        .any(|s| matches!(&s.msg, MavMessage::REQUEST_DATA_STREAM(_))));
    assert_eq!(
        commands_since(&f, mark, mav::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM),
        0
    );
    assert_eq!(
        commands_since(&f, mark, mav::MavCmd::MAV_CMD_NAV_TAKEOFF),
        0
    );
    // An explicit start flies it again, from the ground.
    launch(&mut f, &mut m);
    assert!(f.armed && f.altitude() > 4.0);
}

#[test]
fn a_reboot_of_a_vehicle_waiting_for_a_start_is_discovered_again() {
    let mut f = on_ground(Flavour::ArduPilot);
    let mut m = takeoff_machine();
    f.run(&mut m, 2.0);
    assert_eq!(m.state(), State::Ready);
    let mark = f.events.len();
    f.reboot();
    f.run(&mut m, 2.0);
    // Everything learnt in the old boot is dropped; its first position discovers it again.
    assert_eq!(m.state(), State::Ready);
    let said = &texts(&f)[mark..];
    assert_eq!(said[0], "Discovering: autopilot rebooted", "{said:?}");
    assert_eq!(said[1], "Ready: discovered", "{said:?}");
}

#[test]
fn a_short_telemetry_gap_rejoins_from_where_the_vehicle_is() {
    let (mut f, mut m) = patrolling();
    f.run(&mut m, 6.0);
    // 2 s without a frame either way, under the 3 s link timeout: the vehicle holds its last
    // setpoint (it gets no other) while 2 s of plan (4 m at 2 m/s) would pass.
    f.link_up = false;
    f.run(&mut m, 2.0);
    let held = f.pos_ned;
    let mark = f.sent.len();
    f.link_up = true;
    f.run(&mut m, 1.0);
    let first = f.sent[mark..]
        .iter()
        .find(|s| is_setpoint(&s.msg))
        .expect("setpoints after the gap");
    let jump = (sp_ned(first) - held).norm();
    assert!(jump < 0.5, "first setpoint {jump:.2} m from the vehicle");
    assert!(!transitions(&f).iter().any(|(_, to)| *to == State::LinkLost));
    assert_eq!(m.state(), State::Patrol);
    // And the blend is smooth: no step between setpoints above 20 Hz at max speed.
    let sps: Vec<Vector3<f64>> = f.sent[mark..]
        .iter()
        .filter(|s| is_setpoint(&s.msg))
        .map(sp_ned)
        .collect();
    let step = sps
        .windows(2)
        .map(|w| (w[1] - w[0]).norm())
        .fold(0.0, f64::max);
    assert!(step < 10.0 / 20.0 + 1e-6, "setpoint step {step:.2} m");
}

#[test]
fn a_takeoff_answered_already_flying_after_its_ack_was_lost_goes_on() {
    let mut f = on_ground(Flavour::ArduPilot);
    f.lose_ack_of = Some(mav::MavCmd::MAV_CMD_NAV_TAKEOFF);
    let mut m = takeoff_machine();
    launch(&mut f, &mut m);
    assert!(!transitions(&f).iter().any(|(_, to)| *to == State::Failed));
}

#[test]
fn a_takeoff_refused_on_the_ground_is_asked_for_again() {
    let mut f = on_ground(Flavour::ArduPilot);
    f.refuse_takeoffs = 2;
    let mut m = takeoff_machine();
    launch(&mut f, &mut m);
    assert_eq!(commands_since(&f, 0, mav::MavCmd::MAV_CMD_NAV_TAKEOFF), 3);
    assert!(texts(&f)
        .iter()
        .any(|t| t.contains("takeoff FAILED: again")));
}

#[test]
fn a_takeoff_refused_every_time_fails_the_start_after_three() {
    let mut f = on_ground(Flavour::ArduPilot);
    f.refuse_takeoffs = 100;
    let mut m = takeoff_machine();
    f.run(&mut m, 2.0);
    m.command(f.wall, VehicleCommand::Start).expect("start");
    f.run(&mut m, 20.0);
    assert_eq!(m.state(), State::Failed);
    assert_eq!(
        commands_since(&f, 0, mav::MavCmd::MAV_CMD_NAV_TAKEOFF),
        3,
        "{:?}",
        texts(&f)
    );
    assert!(texts(&f)
        .iter()
        .any(|t| t.contains("takeoff refused 3 times")));
}

#[test]
fn telemetry_requests_lost_before_any_stamp_are_made_again() {
    let mut f = Fake::new(Flavour::ArduPilot);
    f.streams_on_request = true;
    // The whole first request burst is lost: only heartbeats arrive, nothing time-stamped.
    f.lose_next = 20;
    let mut m = machine(shared(circle(20.0)), limits());
    f.run(&mut m, 12.0);
    assert_eq!(m.state(), State::Ready, "{:?}", texts(&f));
    assert_eq!(
        m.command(f.wall, VehicleCommand::Start)
            .map_err(|e| e.to_string()),
        Ok(())
    );
}

#[test]
fn a_readiness_report_lost_on_the_way_is_asked_for_again_before_arming() {
    let mut f = on_ground(Flavour::Px4);
    f.report_status = true;
    f.streams_on_request = true;
    f.lost_intervals = vec![1];
    let mut m = takeoff_machine();
    f.run(&mut m, 2.0);
    assert_eq!(m.state(), State::Ready);
    f.ready_at = Some(f.boot + 8.0);
    m.command(f.wall, VehicleCommand::Start).expect("start");
    f.run(&mut m, 15.0);
    // SYS_STATUS was asked for again, so arming waited for the pre-arm bit: one arm, taken.
    assert_eq!(
        commands_since(&f, 0, mav::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM),
        1,
        "{:?}",
        texts(&f)
    );
    assert!(f.armed);
    assert!(!matches!(
        m.command(f.wall, VehicleCommand::Start),
        Err(CommandError::NotReady(..))
    ));
}

#[test]
fn a_link_lost_during_the_takeoff_and_back_lets_the_start_go_on() {
    for flavour in [Flavour::ArduPilot, Flavour::Px4] {
        // The takeoff completes while nothing gets through.
        let mut f = on_ground(flavour);
        let mut m = takeoff_machine();
        takeoff_through_a_link_loss(&mut f, &mut m);
    }
}

#[test]
fn a_takeoff_lost_with_the_link_is_sent_again_when_the_link_is_back() {
    // The takeoff is lost, and the link goes before its retry.
    let mut f = on_ground(Flavour::ArduPilot);
    f.lose_cmd_of = Some(mav::MavCmd::MAV_CMD_NAV_TAKEOFF);
    let mut m = takeoff_machine();
    takeoff_through_a_link_loss(&mut f, &mut m);
    assert!(f.altitude() > 4.0);
}

/// A ground station resends a MISSION_START whose ACK was lost (the 50 % GCS-link row): once
/// the start is under way, the repeat is ACCEPTED and changes nothing, as mavlink.io asks of
/// commands ("idempotent": an ARM of an armed vehicle is acknowledged ACCEPTED). It was
/// DENIED ("already active"), so the GCS never heard its start accepted.
#[test]
fn a_start_sent_again_after_its_ack_was_lost_is_accepted_and_changes_nothing() {
    let mut f = on_ground(Flavour::ArduPilot);
    let mut m = takeoff_machine();
    start_until(&mut f, &mut m, State::TakingOff, 0.01);
    let mut seen = Vec::new();
    for to in [
        State::TakingOff,
        State::Transit,
        State::Patrol,
        State::Paused(HoldReason::Commanded),
    ] {
        if to == State::Paused(HoldReason::Commanded) {
            m.command(f.wall, VehicleCommand::Pause).expect("pause");
        }
        run_until(&mut f, &mut m, to, 0.01, 40.0);
        let (sent, events) = (f.sent.len(), f.events.len());
        assert_eq!(
            m.command(f.wall, VehicleCommand::Start),
            Ok(()),
            "start again in {to}"
        );
        f.run(&mut m, 0.05);
        assert_eq!(m.state(), to);
        for cmd in [
            mav::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            mav::MavCmd::MAV_CMD_NAV_TAKEOFF,
            mav::MavCmd::MAV_CMD_DO_SET_MODE,
        ] {
            assert_eq!(
                commands_since(&f, sent, cmd),
                0,
                "{cmd:?} after a repeated start in {to}"
            );
        }
        assert!(!f.events[events..]
            .iter()
            .any(|e| matches!(e, VehicleEvent::Transition { .. })));
        seen.push(to);
    }
    assert_eq!(seen.len(), 4);
}

/// Heartbeats lost while positions still get through (a lossy link: three heartbeats in a row
/// lost is 1 in 8 at 50 % loss) until the link is declared lost; then heartbeats again.
fn lose_heartbeats_until_link_lost(f: &mut Fake, m: &mut VehicleMachine) -> f64 {
    f.next_hb = f64::INFINITY;
    run_until(f, m, State::LinkLost, 0.01, 5.0);
    let t_lost = f.boot;
    f.run(m, 1.5);
    f.next_hb = f.boot;
    t_lost
}

/// A vehicle flying the 20 m circle, patrolling.
fn patrolling() -> (Fake, VehicleMachine) {
    let mut f = Fake::new(Flavour::ArduPilot);
    let mut m = machine(shared(circle(20.0)), limits());
    to_patrol(&mut f, &mut m);
    (f, m)
}

/// A lost link (heartbeats only), and the patrol rejoined once they are back.
fn lose_link_and_rejoin(f: &mut Fake, m: &mut VehicleMachine) {
    lose_heartbeats_until_link_lost(f, m);
    run_until(f, m, State::Patrol, 0.1, 5.0);
}

/// The stop a lost link sends: stationary (no velocity, no acceleration) at the vehicle.
fn assert_stop_at(s: &fake_autopilot::Sent, at: Vector3<f64>) {
    let sp = local(&s.msg).expect("LOCAL_NED setpoint");
    assert_eq!((sp.vx, sp.vy, sp.vz), (0.0, 0.0, 0.0), "{sp:?}");
    assert_eq!((sp.afx, sp.afy, sp.afz), (0.0, 0.0, 0.0), "{sp:?}");
    assert!(
        (sp_ned(s) - at).norm() < 0.2,
        "stop at {} vs vehicle {at}",
        sp_ned(s)
    );
}

/// A lost link stops the stream, and the autopilot flies our last target on: ArduCopter a
/// moving one for GUID_TIMEOUT (3 s). On the tower at 50 % loss a vehicle flew 2.3 m past its
/// last setpoint into its neighbour. The last setpoints are now a stop where the vehicle is.
#[test]
fn a_link_lost_in_flight_is_sent_a_stop_where_the_vehicle_is_then_nothing() {
    let (mut f, mut m) = patrolling();
    f.run(&mut m, 5.0);
    let moving = f.setpoints_after(f.boot - 0.2);
    assert!(local(&moving[0].msg).is_some_and(|sp| sp.vx != 0.0 || sp.vy != 0.0));
    let t_lost = lose_heartbeats_until_link_lost(&mut f, &mut m);
    let at = f.pos_ned;
    let stops: Vec<_> = f
        .setpoints_after(t_lost - 0.011)
        .into_iter()
        .filter(|s| s.state == State::LinkLost)
        .collect();
    // Streamed at 20 Hz for a second while the clock runs (positions arrive), then silence.
    assert!((15..=22).contains(&stops.len()), "{} stops", stops.len());
    for s in &stops {
        assert_stop_at(s, at);
    }
    assert!(stops.iter().all(|s| s.vt <= t_lost + 1.05));
    // The link is back: the patrol rejoins from where the vehicle is.
    run_until(&mut f, &mut m, State::Patrol, 0.1, 5.0);
}

/// Four losses of the link in flight within a minute (the tower at 50 % loss lost it every
/// 10 s or so): the vehicle is not rejoined but held, until an operator's continue.
#[test]
fn a_link_lost_four_times_in_a_minute_holds_instead_of_rejoining() {
    let (mut f, mut m) = patrolling();
    for _ in 0..3 {
        f.run(&mut m, 5.0);
        lose_link_and_rejoin(&mut f, &mut m);
    }
    f.run(&mut m, 5.0);
    let t = lose_heartbeats_until_link_lost(&mut f, &mut m);
    run_until(&mut f, &mut m, State::Paused(HoldReason::Link), 0.1, 5.0);
    assert!(
        texts(&f)
            .iter()
            .any(|t| t == "Paused(link): link lost 4 times in 60 s"),
        "{:?}",
        texts(&f)
    );
    // Held where it is, in our hands (the hold streams): not a metre of patrol more.
    let at = f.pos_ned;
    f.run(&mut m, 20.0);
    assert_eq!(m.state(), State::Paused(HoldReason::Link));
    let held = f.setpoints_after(t + 1.5);
    assert!(held.len() > 300);
    for s in held {
        assert_stop_at(s, at);
    }
    // The operator goes on: the patrol rejoins, and the link's record is forgiven.
    m.command(f.wall, VehicleCommand::Continue)
        .expect("continue");
    run_until(&mut f, &mut m, State::Patrol, 0.1, 5.0);
    f.run(&mut m, 5.0);
    lose_link_and_rejoin(&mut f, &mut m);
}

/// Losses spread out (three in any minute, one every 20 s or so) are each rejoined.
#[test]
fn link_losses_three_in_any_minute_are_each_rejoined() {
    let (mut f, mut m) = patrolling();
    for _ in 0..6 {
        lose_link_and_rejoin(&mut f, &mut m);
        f.run(&mut m, 17.0);
    }
    assert_eq!(m.state(), State::Patrol);
}

/// A second autopilot, booted `younger_by` s after `f`'s, sends as the same system id for
/// `secs` (its positions interleave with `f`'s, one every 50 ms).
fn second_autopilot_for(f: &mut Fake, m: &mut VehicleMachine, younger_by: f64, secs: f64) {
    let mut g = on_ground(Flavour::ArduPilot);
    for _ in 0..(secs / 0.05).round() as usize {
        f.run(m, 0.05);
        g.wall = f.wall;
        g.boot = f.boot - younger_by;
        let p = g.position();
        g.deliver(m, &p);
        f.collect(m);
    }
}

/// Two vehicles given one system id (on one link or two): every command would reach both.
/// Their boot clocks interleave, which is told from a reboot: the vehicle is Failed, nothing
/// is commanded and a start is refused while the second one is heard.
#[test]
fn two_autopilots_with_one_system_id_are_never_started() {
    for discovered_first in [true, false] {
        let mut f = on_ground(Flavour::ArduPilot);
        let mut m = takeoff_machine();
        f.run(&mut m, if discovered_first { 2.0 } else { 0.01 });
        assert_eq!(
            m.state() == State::Ready,
            discovered_first,
            "{:?}",
            texts(&f)
        );
        let mark = f.sent.len();
        second_autopilot_for(&mut f, &mut m, 20.0, 1.0);
        assert_eq!(m.state(), State::Failed, "{:?}", texts(&f));
        assert!(
            texts(&f)
                .iter()
                .any(|t| t == "Failed: two autopilots answer as system 3"),
            "{:?}",
            texts(&f)
        );
        assert!(matches!(
            m.command(f.wall, VehicleCommand::Start),
            Err(CommandError::TwoAutopilots(3))
        ));
        second_autopilot_for(&mut f, &mut m, 20.0, 5.0);
        assert_eq!(
            commands_since(&f, mark, mav::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM),
            0
        );
        assert!(f.setpoints_after(0.0).is_empty());
        assert!(!f.armed);
        // The second one is switched off: after 10 s of one clock a start is taken again.
        f.run(&mut m, 11.0);
        m.command(f.wall, VehicleCommand::Start)
            .expect("one autopilot again");
    }
}
