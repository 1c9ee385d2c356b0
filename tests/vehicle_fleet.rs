//! A fleet of companions (issue 11), against the scripted fake autopilot: the common start
//! in GPS time (HP_START_TOW) and the in-flight separation guard.
#![allow(deprecated)]

use crate::fake_autopilot;

use fake_autopilot::*;
use hyperpatrol::vehicle::gps_time::tow_of_unix;
use hyperpatrol::vehicle::{
    shared, CommandError, Flavour, MavMessage, Neighbour, SharedTrajectory, State, SystemId,
    VehicleCommand, VehicleConfig, VehicleEvent, VehicleMachine,
};
use mavlink::dialects::ardupilotmega as mav;
use nalgebra::Vector3;

/// The fake's UTC at boot 0 (2026-12-17T00:00:00Z).
const UNIX_AT_BOOT: f64 = 1_797_465_600.0;

fn system_time(f: &Fake) -> MavMessage {
    MavMessage::SYSTEM_TIME(mav::SYSTEM_TIME_DATA {
        time_unix_usec: ((UNIX_AT_BOOT + f.boot) * 1e6) as u64,
        time_boot_ms: (f.boot * 1000.0) as u32,
    })
}

fn discovered(f: &mut Fake, m: &mut VehicleMachine, with_time: bool) {
    f.run(m, 1.5);
    assert_eq!(m.state(), State::Ready);
    if with_time {
        let t = system_time(f);
        f.deliver(m, &t);
    }
}

fn tow_in(f: &Fake, secs: f64) -> u32 {
    tow_of_unix(UNIX_AT_BOOT + f.boot + secs).ceil() as u32
}

#[test]
fn the_plan_clock_reads_zero_at_the_common_start_whatever_the_transit() {
    let mut f = Fake::new(Flavour::ArduPilot);
    let mut m = machine(shared(circle(20.0)), limits());
    discovered(&mut f, &mut m, true);
    let tow = tow_in(&f, 20.0);
    m.set_start_tow(Some(tow));
    m.command(f.wall, VehicleCommand::Start).expect("start");
    f.collect(&mut m);
    let t0_unix = m.common_start_utc().expect("a common start was latched");
    assert!((tow_of_unix(t0_unix) - f64::from(tow)).abs() < 1e-6);
    let t0 = t0_unix - UNIX_AT_BOOT; // in the fake's boot time
                                     // The transit (~12 m at 5 m/s) is over long before: the vehicle waits at its first point.
    while f.boot < t0 - 0.5 {
        f.run(&mut m, 0.5);
        assert_ne!(m.state(), State::Patrol, "started before the common start");
    }
    f.run(&mut m, 2.0);
    assert_eq!(m.state(), State::Patrol);
    let first = f
        .rows
        .iter()
        .find(|r| r.state == State::Patrol)
        .expect("patrol rows");
    // Exactly the common start, not the tick that noticed it (one setpoint period late).
    let zero = first.vehicle_time - first.plan_time;
    assert!((zero - t0).abs() < 1e-3, "plan clock zero {zero} vs {t0}");
    assert!(first.plan_time >= 0.0 && first.plan_time < 0.06);
}

#[test]
fn a_common_start_in_the_past_too_far_ahead_or_without_gps_time_is_refused() {
    let mut f = Fake::new(Flavour::ArduPilot);
    let mut m = machine(shared(circle(20.0)), limits());
    discovered(&mut f, &mut m, false);
    m.set_start_tow(Some(tow_in(&f, 60.0)));
    let e = m.command(f.wall, VehicleCommand::Start).unwrap_err();
    assert_eq!(e, CommandError::NoGpsTime(SYSID));
    let t = system_time(&f);
    f.deliver(&mut m, &t);
    m.set_start_tow(Some(tow_in(&f, -30.0)));
    let e = m.command(f.wall, VehicleCommand::Start).unwrap_err();
    assert!(e.to_string().contains("s past"), "{e}");
    m.set_start_tow(Some(tow_in(&f, 4000.0)));
    let e = m.command(f.wall, VehicleCommand::Start).unwrap_err();
    assert!(e.to_string().contains("ahead"), "{e}");
    assert_eq!(m.state(), State::Ready, "a refused start changes nothing");
    assert!(f.setpoints_after(0.0).is_empty());
    // Within the hour: accepted.
    m.set_start_tow(Some(tow_in(&f, 600.0)));
    m.command(f.wall, VehicleCommand::Start).expect("start");
}

/// A neighbour standing still on the circle `ahead` rad ahead of the vehicle's plan point.
fn still_neighbour(m: &VehicleMachine, ahead: f64, priority: Option<u8>) -> Neighbour {
    let c = circle(20.0);
    let a = c.omega * m.plan_time() + ahead;
    Neighbour {
        sysid: SystemId(1),
        pos: Vector3::new(c.radius * a.cos(), c.radius * a.sin(), c.z),
        vel: Vector3::zeros(),
        acc: Vector3::zeros(),
        age_s: 0.1,
        priority,
        plan: None,
    }
}

/// Flies `secs` with the neighbour shown every 50 ms; the closest the vehicle came to it.
fn fly_near(f: &mut Fake, m: &mut VehicleMachine, n: &[Neighbour], secs: f64) -> f64 {
    let mut closest = f64::INFINITY;
    for _ in 0..(secs / 0.05).round() as usize {
        m.observe_neighbours(n);
        f.run(m, 0.05);
        for x in n {
            closest = closest.min((f.pos_enu() - x.pos).norm());
        }
    }
    closest
}

fn notices(f: &Fake) -> Vec<String> {
    f.events
        .iter()
        .filter_map(|e| match e {
            VehicleEvent::Notice { text, .. } => Some(text.clone()),
            _ => None,
        })
        .collect()
}

/// The guard's tests fly with a 3 m `min_separation` (clearance 3.25 m).
fn guard_config() -> VehicleConfig {
    let mut cfg = config(limits());
    cfg.guard.min_separation = 3.0;
    cfg
}

/// A vehicle flying `plan` with `cfg`, 2 s into its patrol.
fn patrolling_with(cfg: VehicleConfig, plan: SharedTrajectory) -> (Fake, VehicleMachine) {
    let mut f = Fake::new(Flavour::ArduPilot);
    let mut m = VehicleMachine::new(cfg, plan);
    to_patrol(&mut f, &mut m);
    f.run(&mut m, 2.0);
    (f, m)
}

fn guarded(enabled: bool) -> (Fake, VehicleMachine) {
    let mut cfg = guard_config();
    cfg.guard.enabled = enabled;
    patrolling_with(cfg, shared(circle(20.0)))
}

#[test]
fn the_guard_holds_short_of_a_neighbour_in_the_way_and_resumes_without_a_jump() {
    let (mut f, mut m) = guarded(true);
    // 8 m ahead along the circle (2 m/s): reached in 4 s without the guard.
    let n = [still_neighbour(&m, 0.4, Some(0))];
    let t_before = m.plan_time();
    let closest = fly_near(&mut f, &mut m, &n, 15.0);
    assert!(
        closest >= 3.0,
        "came within {closest:.2} m (min_separation 3 m)"
    );
    assert!(
        m.guard_pace() < 0.05,
        "not holding: pace {}",
        m.guard_pace()
    );
    assert!(m.plan_time() - t_before < 6.0, "the plan clock ran on");
    assert_eq!(m.state(), State::Patrol, "a guard hold is not a pause");
    let texts = notices(&f);
    assert!(
        texts.iter().any(|t| t.starts_with("V3 gives way to V1")),
        "{texts:?}"
    );
    // The neighbour moves off: the vehicle speeds up again, along its own plan.
    let mark = f.sent.len();
    fly_near(&mut f, &mut m, &[], 8.0);
    // At its plan's pace, or faster while it makes up the time lost (below).
    assert!(m.guard_pace() >= 1.0, "pace {}", m.guard_pace());
    assert!(notices(&f).iter().any(|t| t == "V3 clear of V1: resuming"));
    let sps: Vec<Vector3<f64>> = f.sent[mark..]
        .iter()
        .filter(|s| is_setpoint(&s.msg))
        .map(sp_ned)
        .collect();
    let max_step = sps
        .windows(2)
        .map(|w| (w[1] - w[0]).norm())
        .fold(0.0, f64::max);
    // 2 m/s at 20 Hz is 0.1 m per setpoint: a jump would be metres.
    assert!(max_step < 0.12, "setpoint jumped {max_step:.2} m");
}

#[test]
fn without_the_guard_the_same_encounter_breaks_the_separation() {
    let (mut f, mut m) = guarded(false);
    let n = [still_neighbour(&m, 0.4, Some(0))];
    let closest = fly_near(&mut f, &mut m, &n, 15.0);
    assert!(closest < 1.0, "closest {closest:.2} m");
    // Still announced, so an operator sees what the guard would have done.
    assert!(notices(&f).iter().any(|t| t.contains("guard off")));
}

#[test]
fn the_higher_priority_vehicle_keeps_its_pace_and_announces_the_encounter() {
    let (mut f, mut m) = guarded(true);
    // A lower-priority neighbour (the same priority, a higher id) crossing ahead: by slowing
    // it lets this vehicle pass.
    let n = crossing(&m, 9, Some(0));
    let t_before = m.plan_time();
    m.observe_neighbours(&n);
    f.run(&mut m, 1.0);
    assert!((m.guard_pace() - 1.0).abs() < 1e-9);
    assert!((m.plan_time() - t_before - 1.0).abs() < 0.06);
    let texts = notices(&f);
    assert!(
        texts
            .iter()
            .any(|t| t.starts_with("V3 close to V9") && t.ends_with("V9 gives way")),
        "{texts:?}"
    );
}

/// Head-on, the neighbour of lower priority can only slow along its path, and stopped where it
/// is it still stands in this vehicle's way: this one gives way too (on the tower at 50 % loss
/// the one of higher priority kept its pace into one that had stopped for it, 1.91 m and
/// 1.71 m; the rule was that the lower priority gives way alone).
#[test]
fn head_on_the_higher_priority_vehicle_gives_way_too() {
    let (mut f, mut m) = guarded(true);
    let n = head_on(&m, 9, Some(0));
    for _ in 0..20 {
        m.observe_neighbours(&n);
        f.run(&mut m, 0.05);
    }
    assert!(m.guard_pace() < 0.6, "kept its pace {}", m.guard_pace());
    assert!(
        notices(&f)
            .iter()
            .any(|t| t.starts_with("V3 gives way to V9")),
        "{:?}",
        notices(&f)
    );
}

/// A neighbour 6 m ahead on the circle, coming straight at the vehicle at 2 m/s.
fn head_on(m: &VehicleMachine, sysid: u8, priority: Option<u8>) -> [Neighbour; 1] {
    let c = circle(20.0);
    let a = c.omega * m.plan_time() + 0.3;
    let pos = Vector3::new(c.radius * a.cos(), c.radius * a.sin(), c.z);
    let here = m.plan().sample(m.plan_time()).pos;
    [Neighbour {
        sysid: SystemId(sysid),
        pos,
        vel: (here - pos).normalize() * 2.0,
        acc: Vector3::zeros(),
        age_s: 0.1,
        priority,
        plan: None,
    }]
}

/// A neighbour crossing the vehicle's path at right angles 4 m ahead, due at the crossing
/// at the same time (2 s): both close in, and slowing lets it pass first.
fn crossing(m: &VehicleMachine, sysid: u8, priority: Option<u8>) -> [Neighbour; 1] {
    let plan = m.plan().clone();
    let s = plan.sample(m.plan_time());
    let tangent = s.vel.normalize();
    let outward = Vector3::new(s.pos.x, s.pos.y, 0.0).normalize();
    let cross = s.pos + tangent * 2.0 * s.vel.norm();
    [Neighbour {
        sysid: SystemId(sysid),
        pos: cross + outward * 4.0,
        vel: -outward * 2.0,
        acc: Vector3::zeros(),
        age_s: 0.1,
        priority,
        plan: None,
    }]
}

/// The guard's pace after the crossing neighbour has been shown for 1 s.
fn pace_against(f: &mut Fake, m: &mut VehicleMachine, sysid: u8, priority: Option<u8>) -> f64 {
    let n = crossing(m, sysid, priority);
    for _ in 0..20 {
        m.observe_neighbours(&n);
        f.run(m, 0.05);
    }
    m.guard_pace()
}

#[test]
fn the_missions_priority_decides_before_the_system_id() {
    // Equal priorities: the higher id gives way (V3 to V1; V9 to V3).
    let (mut f, mut m) = guarded(true);
    assert!(pace_against(&mut f, &mut m, 1, Some(0)) < 0.9);
    let (mut f, mut m) = guarded(true);
    assert_eq!(pace_against(&mut f, &mut m, 9, Some(0)), 1.0);
    // V9 with priority 5 has the right of way over V3 (priority 0).
    let (mut f, mut m) = guarded(true);
    let pace = pace_against(&mut f, &mut m, 9, Some(5));
    assert!(
        pace < 0.9,
        "V3 kept its pace {pace} against V9 of priority 5"
    );
    assert!(notices(&f)
        .iter()
        .any(|t| t.starts_with("V3 gives way to V9")));
    // And V3 with priority 5 keeps it against V1 (priority 0), which is told to give way.
    let mut cfg = guard_config();
    cfg.guard.priority = 5;
    let (mut f, mut m) = patrolling_with(cfg, shared(circle(20.0)));
    assert_eq!(pace_against(&mut f, &mut m, 1, Some(0)), 1.0);
    let texts = notices(&f);
    assert!(
        texts.iter().any(|t| t.ends_with("V1 gives way")),
        "{texts:?}"
    );
}

#[test]
fn a_stale_neighbour_is_kept_at_a_larger_distance_never_ignored() {
    let (mut f, mut m) = guarded(true);
    let mut n = still_neighbour(&m, 0.9, Some(0));
    n.age_s = 3.0; // 2 s past stale: 10 m more margin at 5 m/s
    let closest = fly_near(&mut f, &mut m, &[n], 12.0);
    // A fresh track would have been passed at 3.25 m; this one is kept at 13.25 m, less the
    // distance the slew takes to stop.
    assert!(closest >= 10.5, "closest {closest:.2} m to a stale track");
    assert!(m.guard_pace() < 0.05);
}

#[test]
fn a_vehicle_being_run_into_keeps_its_pace_the_one_behind_gives_way() {
    // A neighbour of higher priority (sysid 1) 5 m behind on the circle, catching up at
    // 3 m/s: slowing would only help it run into us, so we keep our pace and it must give
    // way (it does, being the one closing in on a vehicle not closing in on it).
    let (mut f, mut m) = guarded(true);
    let c = circle(20.0);
    let a = c.omega * m.plan_time() - 0.25;
    let pos = Vector3::new(c.radius * a.cos(), c.radius * a.sin(), c.z);
    let tangent = Vector3::new(-a.sin(), a.cos(), 0.0);
    let n = [Neighbour {
        sysid: SystemId(1),
        pos,
        vel: tangent * 3.0,
        acc: Vector3::zeros(),
        age_s: 0.1,
        priority: Some(0),
        plan: None,
    }];
    let t_before = m.plan_time();
    m.observe_neighbours(&n);
    f.run(&mut m, 1.0);
    assert!(
        (m.guard_pace() - 1.0).abs() < 1e-9,
        "slowed for a vehicle behind"
    );
    assert!((m.plan_time() - t_before - 1.0).abs() < 0.06);
}

#[test]
fn inside_the_clearance_a_vehicle_moves_on_when_that_takes_it_away() {
    // A higher-priority neighbour 2 m behind on the circle (it stopped there): moving on
    // opens the distance, so the vehicle is not held next to it.
    let (mut f, mut m) = guarded(true);
    let n = [still_neighbour(&m, -0.1, Some(0))];
    let t_before = m.plan_time();
    fly_near(&mut f, &mut m, &n, 3.0);
    assert!(
        m.plan_time() - t_before > 2.5,
        "held next to a neighbour behind it"
    );
}

/// A neighbour of lower priority standing still in the path (held for its link, tower
/// mission at 50 % loss: it cannot give way). The vehicle gave way while its own motion
/// closed in, and stopped giving way once the guard had slowed it below the closing speed
/// (0.2 m/s): it crept on, and on the tower came 1.41 m from the held vehicle.
#[test]
fn a_vehicle_gives_way_to_a_standing_neighbour_of_lower_priority_in_its_path() {
    let (mut f, mut m) = guarded(true);
    let n = [Neighbour {
        sysid: SystemId(5),
        ..still_neighbour(&m, 0.4, Some(0))
    }];
    let closest = fly_near(&mut f, &mut m, &n, 30.0);
    assert!(
        closest >= 2.7,
        "came within {closest:.2} m (min_separation 3 m)"
    );
    assert!(
        m.guard_pace() < 0.05,
        "not holding: pace {}",
        m.guard_pace()
    );
}

/// A vehicle patrolling a 20 m circle at 4.5 m/s (the tower's pace after a rejoin).
fn fast_patrol() -> (Circle, Fake, VehicleMachine) {
    let fast = Circle {
        omega: 0.225,
        ..circle(20.0)
    };
    let mut cfg = guard_config();
    cfg.cruise_speed = 4.5;
    let (f, m) = patrolling_with(cfg, shared(fast));
    (fast, f, m)
}

/// System 5, standing on the circle `c` at angle `a` (rad).
fn standing_on(c: &Circle, m: &VehicleMachine, a: f64) -> Neighbour {
    Neighbour {
        sysid: SystemId(5),
        pos: Vector3::new(c.radius * a.cos(), c.radius * a.sin(), c.z),
        ..still_neighbour(m, 0.0, Some(0))
    }
}

/// At 4.5 m/s (the tower after a rejoin) the guard still stops a vehicle short of a standing
/// neighbour it sees 3 s ahead: its pace takes 2 s to come down, 4.5 m of the 14.
#[test]
fn a_fast_vehicle_stops_short_of_a_standing_neighbour_in_its_path() {
    let (fast, mut f, mut m) = fast_patrol();
    // 14 m ahead on the circle: 3 s at full pace.
    let n = [standing_on(&fast, &m, fast.omega * m.plan_time() + 0.7)];
    let closest = fly_near(&mut f, &mut m, &n, 20.0);
    assert!(
        closest >= 3.0,
        "came within {closest:.2} m (min_separation 3 m)"
    );
}

/// The guard acts in a transit too: on the tower at 50 % loss, two starts desynchronised by
/// the loss sent one vehicle's straight transit past another climbing at its home, 1.95 m.
/// Here a neighbour stands in the middle of the transit's line.
#[test]
fn a_transit_stops_short_of_a_neighbour_on_its_line() {
    let mut f = Fake::new(Flavour::ArduPilot);
    let mut m = VehicleMachine::new(guard_config(), shared(circle(20.0)));
    f.run(&mut m, 1.5);
    let from = f.pos_enu();
    let to = m.plan().sample(0.0).pos;
    let n = [Neighbour {
        sysid: SystemId(5),
        pos: (from + to) / 2.0,
        ..still_neighbour(&m, 0.0, Some(0))
    }];
    m.command(f.wall, VehicleCommand::Start).expect("start");
    let mut closest = f64::INFINITY;
    let mut transit = false;
    for _ in 0..400 {
        m.observe_neighbours(&n);
        f.run(&mut m, 0.05);
        transit |= m.state() == State::Transit;
        closest = closest.min((f.pos_enu() - n[0].pos).norm());
    }
    assert!(transit, "never in transit: {:?}", m.state());
    assert!(
        closest >= 3.0,
        "came within {closest:.2} m (min_separation 3 m)"
    );
    assert_eq!(m.state(), State::Transit, "held in the transit");
    assert!(
        m.guard_pace() < 0.05,
        "not holding: pace {}",
        m.guard_pace()
    );
}

/// A rejoin blends from where the vehicle is to its plan over a second or two. The blend ran
/// on its own clock, so a guard holding the vehicle still let it slide the blend's way: on
/// the tower at 50 % loss, 0.9 m on towards a held neighbour after the guard stopped the plan
/// (1.87 m). The blend now runs at the guard's pace (which takes 2 s to come down: a few
/// tenths of a metre of blend go by meanwhile; before, all 2 m of it).
#[test]
fn a_rejoin_blend_stops_with_the_guard() {
    let (mut f, mut m) = guarded(true);
    m.command(f.wall, VehicleCommand::Pause).expect("pause");
    f.run(&mut m, 1.0);
    // Pushed 1.5 m outwards while held (wind): the continue blends back in.
    let out = Vector3::new(f.pos_ned.x, f.pos_ned.y, 0.0).normalize() * 1.5;
    f.pos_ned += out;
    f.run(&mut m, 0.2);
    // A neighbour on the plan 3 m ahead: inside the 3.25 m clearance from the plan, so the
    // guard holds, and the blend would bring the vehicle closer.
    let n = [Neighbour {
        sysid: SystemId(5),
        ..still_neighbour(&m, 0.15, Some(0))
    }];
    m.observe_neighbours(&n);
    m.command(f.wall, VehicleCommand::Continue)
        .expect("continue");
    let before = f.pos_enu();
    let before_d = (before - n[0].pos).norm();
    let closest = fly_near(&mut f, &mut m, &n, 3.0);
    assert!(
        m.guard_pace() < 0.05,
        "not holding: pace {}",
        m.guard_pace()
    );
    let moved = (f.pos_enu() - before).norm();
    assert!(
        closest >= before_d - 0.5 && moved < 0.6,
        "slid {moved:.2} m, from {before_d:.2} m to {closest:.2} m of the neighbour"
    );
}

/// A rejoin blends from the vehicle at rest to its plan point, which runs on meanwhile: the
/// vehicle falls metres behind it and then catches up. The guard predicted the plan shifted
/// back by that lag, which misses what lies ahead on the plan: on the tower at 50 % loss it
/// missed a held neighbour by 2.5 m that the blend then flew into at 4 m/s (0.97 m). It now
/// predicts the blend itself.
#[test]
fn a_rejoin_blend_from_rest_stops_short_of_a_neighbour_on_the_plan_ahead() {
    let (fast, mut f, mut m) = fast_patrol();
    m.command(f.wall, VehicleCommand::Pause).expect("pause");
    f.run(&mut m, 4.0);
    // 20 m ahead along the plan of where the vehicle stopped (1 rad on the circle): the
    // blend gets there at about 1.7 times the plan's pace (before: 1.43 m; with neighbours
    // 12 to 26 m ahead, 0.80 to 1.90 m).
    let here = f.pos_enu();
    let n = [standing_on(&fast, &m, here.y.atan2(here.x) + 1.0)];
    m.observe_neighbours(&n);
    m.command(f.wall, VehicleCommand::Continue)
        .expect("continue");
    let closest = fly_near(&mut f, &mut m, &n, 15.0);
    assert!(
        closest >= 3.0,
        "came within {closest:.2} m (min_separation 3 m)"
    );
}

/// A neighbour that has just started moving (a transit from its home, a rejoin) is farther
/// along than its velocity says. On the tower at 50 % loss, a vehicle in transit saw one
/// climbing from its home, 3.7 m in 1.4 s by its velocity, give way only 1 s before they
/// passed, at 1.89 m: the other sped up into its path. Here a neighbour at rest 6 m off the
/// plan ahead, speeding up towards it at 2 m/s². Only towards a neighbour that outranks it:
/// counted towards every neighbour, the accelerations of three transits started together
/// made all three give way to each other and hold for good (PX4 fleet start of
/// tests/python/test_daemon_safety.py).
#[test]
fn a_neighbour_of_higher_rank_speeding_up_towards_the_path_is_given_way_to() {
    let look = |sysid: u8, acc: f64| {
        let (mut f, mut m) = guarded(true);
        let s = m.plan().sample(m.plan_time() + 2.0);
        let outward = Vector3::new(s.pos.x, s.pos.y, 0.0).normalize();
        let n = [Neighbour {
            sysid: SystemId(sysid),
            pos: s.pos + outward * 6.0,
            vel: -outward * 0.5,
            acc: -outward * acc,
            ..still_neighbour(&m, 0.0, Some(0))
        }];
        fly_near(&mut f, &mut m, &n, 0.5);
        m.guard_pace()
    };
    // By its velocity alone it stays 5 m off: full pace.
    let pace = look(1, 0.0);
    assert!((pace - 1.0).abs() < 1e-9, "pace {pace}");
    let pace = look(1, 2.0);
    assert!(pace < 0.9, "kept its pace: {pace}");
    // Of lower rank (system 5 against this vehicle's 3), it gives way itself.
    let pace = look(5, 2.0);
    assert!((pace - 1.0).abs() < 1e-9, "pace {pace}");
}

/// Plan seconds the vehicle is behind the clock it started with (vehicle seconds since).
fn behind(f: &Fake, m: &VehicleMachine, (v0, t0): (f64, f64)) -> f64 {
    (f.boot - v0) - (m.plan_time() - t0)
}

/// Flies `secs` clear of everything; the fastest its plan clock ran over any second of it
/// (plan s per vehicle s).
fn fastest_plan_clock(f: &mut Fake, m: &mut VehicleMachine, secs: f64) -> f64 {
    let mut top = 0.0_f64;
    for _ in 0..secs.round() as usize {
        let (v0, t0) = (f.boot, m.plan_time());
        fly_near(f, m, &[], 1.0);
        top = top.max((m.plan_time() - t0) / (f.boot - v0));
    }
    top
}

/// Held for a neighbour, a vehicle falls behind the fleet's common plan clock; once clear it
/// makes the time up, a little faster than its plan, and then runs at the plan's pace again.
/// Without it a long patrol's give-ways add up: on the tower, under load, the three plan
/// clocks drifted 5 s apart in 690 s and the vehicles then gave way to each other for good.
#[test]
fn a_vehicle_the_guard_held_makes_up_the_lost_time_once_clear() {
    let (mut f, mut m) = guarded(true);
    let start = (f.boot, m.plan_time());
    let n = [still_neighbour(&m, 0.4, Some(0))];
    fly_near(&mut f, &mut m, &n, 10.0);
    let lost = behind(&f, &m, start);
    assert!(lost > 5.0, "held only {lost:.1} s");
    let top = fastest_plan_clock(&mut f, &mut m, (lost / 0.1 + 40.0).ceil());
    let left = behind(&f, &m, start);
    assert!(
        left.abs() < 0.1,
        "{left:.2} s behind, {lost:.2} s after the hold"
    );
    assert!(
        (m.guard_pace() - 1.0).abs() < 1e-9,
        "pace {}",
        m.guard_pace()
    );
    // The circle's 2 m/s is far below max_speed: at most 10 % faster than the plan.
    assert!(
        top > 1.09 && top < 1.1 + 1e-3,
        "plan clock at up to {top:.3}x"
    );
    let texts = notices(&f);
    assert!(
        texts
            .iter()
            .any(|t| t.starts_with("V3 ") && t.ends_with("s behind plan: catching up")),
        "{texts:?}"
    );
    assert!(
        texts.iter().any(|t| t == "V3 on plan time again"),
        "{texts:?}"
    );
}

/// A plan near the mission's max_speed leaves little to catch up with: never faster than
/// max_speed allows (the circle's 2 m/s against 2.05 m/s: 2.5 %).
#[test]
fn catching_up_never_exceeds_max_speed() {
    let mut cfg = guard_config();
    cfg.max_speed = 2.05;
    let (mut f, mut m) = patrolling_with(cfg, shared(circle(20.0)));
    let start = (f.boot, m.plan_time());
    let n = [still_neighbour(&m, 0.4, Some(0))];
    fly_near(&mut f, &mut m, &n, 10.0);
    let lost = behind(&f, &m, start);
    let top = fastest_plan_clock(&mut f, &mut m, 60.0);
    assert!(
        top > 1.02 && top <= 1.025 + 1e-3,
        "plan clock at up to {top:.4}x"
    );
    let left = behind(&f, &m, start);
    assert!(left > lost - 2.0, "{lost:.2} s lost, {left:.2} s left");
}

/// After a lost link the vehicle rejoins where it is, behind the fleet's plans, which ran on
/// over the outage: it makes that time up too, and ends on the clock it started with.
#[test]
fn a_rejoin_after_a_lost_link_makes_up_the_outage() {
    let (mut f, mut m) = guarded(true);
    let start = (f.boot, m.plan_time());
    f.link_up = false;
    fly_near(&mut f, &mut m, &[], 8.0);
    assert_eq!(m.state(), State::LinkLost);
    f.link_up = true;
    f.next_hb = f.boot;
    f.next_pos = f.boot + 0.02;
    fly_near(&mut f, &mut m, &[], 1.0);
    assert_eq!(m.state(), State::Patrol);
    let owed = m.behind_plan();
    let lost = behind(&f, &m, start);
    assert!(
        owed > 7.0 && (owed - lost).abs() < 0.5,
        "owes {owed:.2} s, {lost:.2} s behind"
    );
    fly_near(&mut f, &mut m, &[], lost / 0.1 + 40.0);
    let left = behind(&f, &m, start);
    assert!(
        left.abs() < 0.1,
        "{left:.2} s behind, {lost:.2} s after the rejoin"
    );
    assert!(m.behind_plan() < 0.05);
}
