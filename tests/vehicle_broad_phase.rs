//! The separation guard's broad phase (issue 24): a vehicle's tick looks only at the tracks
//! that can reach its guard before the broad phase looks again, not at the whole fleet.

use crate::fake_autopilot;

use std::time::Duration;

use fake_autopilot::*;
use hyperpatrol::daemon::Neighbours;
use hyperpatrol::vehicle::{shared, Flavour, MavMessage, State, SystemId, VehicleMachine};
use mavlink::dialects::ardupilotmega as mav;

const LAT0: f64 = 47.397_742;
const LON0: f64 = 8.545_594;
/// Degrees of latitude per metre north.
const DEG_PER_M: f64 = 1.0 / 111_195.0;

/// A report of a system `north_m` metres north of (LAT0, LON0), standing still.
fn at(boot_ms: u32, north_m: f64) -> MavMessage {
    MavMessage::GLOBAL_POSITION_INT(mav::GLOBAL_POSITION_INT_DATA {
        time_boot_ms: boot_ms,
        lat: ((LAT0 + north_m * DEG_PER_M) * 1e7).round() as i32,
        lon: (LON0 * 1e7).round() as i32,
        alt: 500_000,
        ..Default::default()
    })
}

fn patrolling() -> (Fake, VehicleMachine) {
    let mut f = Fake::new(Flavour::ArduPilot);
    let mut m = VehicleMachine::new(config(limits()), shared(circle(20.0)));
    to_patrol(&mut f, &mut m);
    f.run(&mut m, 1.0);
    assert_eq!(m.state(), State::Patrol);
    (f, m)
}

fn ms(x: u64) -> Duration {
    Duration::from_millis(x)
}

#[test]
fn a_tick_looks_only_at_the_tracks_that_can_reach_the_guard() {
    let (_f, mut m) = patrolling();
    let me = m.sysid();
    assert!(
        ![2, 240].contains(&me.0) && !(10..210).contains(&me.0),
        "{me:?}"
    );
    let mut n = Neighbours::default();
    n.observe(ms(0), me, &at(1000, 0.0));
    // One neighbour 10 m away, and 200 more from 1 km on, 10 m apart.
    n.observe(ms(0), SystemId(2), &at(1000, 10.0));
    for i in 0..200u8 {
        n.observe(
            ms(0),
            SystemId(10 + i),
            &at(1000, 1000.0 + 10.0 * f64::from(i)),
        );
    }
    for k in 0..10 {
        n.show(ms(10 * k), &mut m);
    }
    let c = n.look_counts();
    assert_eq!((c.ticks, c.pairs), (10, 10), "one pair a tick: {c:?}");
    assert_eq!(
        (c.scans, c.scanned),
        (1, 202),
        "one broad-phase look: {c:?}"
    );

    // A system heard for the first time is looked at by every vehicle at once.
    n.observe(ms(100), SystemId(240), &at(1100, -12.0));
    n.show(ms(110), &mut m);
    let c2 = n.look_counts();
    assert_eq!((c2.scans, c2.pairs - c.pairs), (2, 2), "{c2:?}");

    // A known one that came near is seen once the broad phase looks again: at the latest
    // LOOK_AGAIN_S of the vehicle's time later.
    n.observe(ms(120), SystemId(10), &at(1120, 20.0));
    n.show(ms(130), &mut m);
    assert_eq!(n.look_counts().pairs - c2.pairs, 2, "not yet");
    let again = (hyperpatrol::daemon::neighbours::LOOK_AGAIN_S * 1000.0) as u64;
    n.show(ms(110 + again + 1), &mut m);
    let c3 = n.look_counts();
    assert_eq!((c3.scans, c3.pairs - c2.pairs), (3, 2 + 3), "{c3:?}");
}

#[test]
fn a_vehicle_not_patrolling_looks_at_no_one() {
    let mut f = Fake::new(Flavour::ArduPilot);
    let mut m = VehicleMachine::new(config(limits()), shared(circle(20.0)));
    f.run(&mut m, 1.5);
    assert_eq!(m.state(), State::Ready);
    let mut n = Neighbours::default();
    n.observe(ms(0), m.sysid(), &at(1000, 0.0));
    n.observe(ms(0), SystemId(2), &at(1000, 3.0));
    n.show(ms(10), &mut m);
    assert_eq!(n.look_counts().pairs, 0);
}
