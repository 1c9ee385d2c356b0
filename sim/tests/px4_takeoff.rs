//! PX4's take-off as PX4 v1.15 does it: NAV_TAKEOFF to 5 m above home counts as reached
//! within NAV_MC_ALT_RAD (0.8 m) below the target (navigator mission_block.cpp,
//! is_mission_item_reached), and the commander switches AUTO.TAKEOFF to AUTO.LOITER; the
//! loiter point is the take-off's own position setpoint (takeoff.cpp, on_active:
//! setLoiterItemFromCurrentPositionSetpoint; loiter.cpp keeps it when already on it), so the
//! vehicle climbs on to the target and holds there (real SITL: 5.1-5.3 m peak, 4.8-5.2 m held).

use crate::common;

use common::Bench;
use hyperpatrol_sim::protocol::{BootTimes, Flavor, MavMessage};
use mavlink::dialects::ardupilotmega::{MavCmd, MavLandedState, MavResult};

/// PX4 custom_mode of (main, sub).
fn px4_mode(main: u32, sub: u32) -> u32 {
    (main << 16) | (sub << 24)
}

/// Climbs until the mode leaves AUTO.TAKEOFF (20 s at most); the altitude there.
fn climb_until_the_mode_switches(b: &mut Bench) -> f64 {
    for _ in 0..4000 {
        b.run(0.005);
        if b.v.mode_name() != "AUTO.TAKEOFF" {
            return -b.v.truth().pos.z;
        }
    }
    panic!("the take-off never completed");
}

#[test]
fn px4_takeoff_to_5_m_switches_within_nav_mc_alt_rad_and_loiters_at_the_target() {
    let mut b = Bench::new(Flavor::Px4, |c| c.boot = BootTimes::INSTANT);
    b.run(0.1);
    assert_eq!(b.arm().0, MavResult::MAV_RESULT_ACCEPTED);
    // Home as PX4 set it at arming (it wanders before: see the test below).
    let home_amsl = b.v.autopilot().home_geo().alt_m as f32;
    let r = b.command(
        MavCmd::MAV_CMD_NAV_TAKEOFF,
        [
            f32::NAN,
            f32::NAN,
            f32::NAN,
            f32::NAN,
            f32::NAN,
            f32::NAN,
            home_amsl + 5.0,
        ],
    );
    assert_eq!(r, MavResult::MAV_RESULT_ACCEPTED);
    assert_eq!(b.v.mode_name(), "AUTO.TAKEOFF");
    let alt = climb_until_the_mode_switches(&mut b);
    assert_eq!(b.v.mode_name(), "AUTO.LOITER");
    assert!((4.15..=4.3).contains(&alt), "switched at {alt:.2} m");
    // And it climbs on to the take-off target and holds there, in the air.
    let log = b.run(10.0);
    let hold = -b.v.truth().pos.z;
    assert!((4.8..=5.2).contains(&hold), "holds at {hold:.2} m");
    assert!(b.v.truth().vel.norm() < 0.05);
    let heartbeat = log.iter().rev().find_map(|(_, m)| match m {
        MavMessage::HEARTBEAT(h) => Some(h.custom_mode),
        _ => None,
    });
    assert_eq!(
        heartbeat,
        Some(px4_mode(4, 3)),
        "AUTO.LOITER in the heartbeat"
    );
    let landed = log.iter().rev().find_map(|(_, m)| match m {
        MavMessage::EXTENDED_SYS_STATE(e) => Some(e.landed_state),
        _ => None,
    });
    assert_eq!(landed, Some(MavLandedState::MAV_LANDED_STATE_IN_AIR));
}

#[test]
fn nav_mc_alt_rad_sets_where_the_mode_switches_not_where_it_holds() {
    let mut b = Bench::new(Flavor::Px4, |c| c.boot = BootTimes::INSTANT);
    assert!(b.v.set_param("NAV_MC_ALT_RAD", 0.2));
    b.run(0.1);
    assert_eq!(b.arm().0, MavResult::MAV_RESULT_ACCEPTED);
    let nan = f32::NAN;
    let target = b.v.autopilot().home_geo().alt_m as f32 + 5.0;
    let r = b.command(
        MavCmd::MAV_CMD_NAV_TAKEOFF,
        [nan, nan, nan, nan, nan, nan, target],
    );
    assert_eq!(r, MavResult::MAV_RESULT_ACCEPTED);
    let alt = climb_until_the_mode_switches(&mut b);
    assert!((4.75..=5.0).contains(&alt), "switched at {alt:.2} m");
    b.run(10.0);
    assert_eq!(b.v.mode_name(), "AUTO.LOITER");
    let hold = -b.v.truth().pos.z;
    assert!((4.8..=5.2).contains(&hold), "holds at {hold:.2} m");
}

/// The newest HOME_POSITION altitude in a stretch of traffic.
fn home_alt(log: &[(f64, MavMessage)]) -> Option<f64> {
    log.iter().rev().find_map(|(_, m)| match m {
        MavMessage::HOME_POSITION(h) => Some(f64::from(h.altitude) / 1000.0),
        _ => None,
    })
}

/// SIH's altitude estimate wanders while disarmed, and home follows it in steps (set again
/// once the estimate is 2·epv off); PX4 sets home again at arming. A take-off aimed from the
/// home heard before arming misses by the drift since; one aimed from the vehicle's altitude
/// after arming (as PX4's own NaN target) does not.
#[test]
fn home_wanders_while_disarmed_and_a_takeoff_from_a_stale_home_misses_by_the_drift() {
    let mut b = Bench::new(Flavor::Px4, |c| c.boot = BootTimes::INSTANT);
    let (mut homes, mut rels, mut alts) = (Vec::new(), Vec::new(), Vec::new());
    for _ in 0..120 {
        for (_, m) in b.run(1.0) {
            match m {
                MavMessage::HOME_POSITION(h) => homes.push(f64::from(h.altitude) / 1000.0),
                MavMessage::GLOBAL_POSITION_INT(g) => {
                    rels.push(f64::from(g.relative_alt) / 1000.0);
                    alts.push(f64::from(g.alt) / 1000.0);
                }
                _ => {}
            }
        }
    }
    let span = |v: &[f64]| {
        v.iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &a| {
                (l.min(a), h.max(a))
            })
    };
    // Over two minutes the estimate wanders over most of a metre, within ±0.5 m of boot.
    let (lo, hi) = span(&alts);
    assert!(
        hi - lo > 0.5 && lo >= 487.49 && hi <= 488.51,
        "{lo:.2}..{hi:.2} m"
    );
    // Home moves in a few steps, not with every sample.
    let mut steps: Vec<f64> = homes.windows(2).map(|w| w[1] - w[0]).collect();
    steps.retain(|d| d.abs() > 1e-3);
    assert!(homes.len() >= 50, "{} HOME_POSITIONs", homes.len());
    assert!((1..=10).contains(&steps.len()), "home steps {steps:?}");
    // On the ground, relative_alt is the drift since home was last set.
    let (rlo, rhi) = span(&rels);
    assert!(
        rlo >= -0.57 && rhi <= 0.57 && rhi - rlo > 0.1,
        "{rlo:.2}..{rhi:.2} m"
    );
    // Arm once the estimate has drifted 0.3 m from the last home heard (deterministic).
    let mut stale = *homes.last().expect("a home");
    for _ in 0..240 {
        let log = b.run(0.5);
        stale = home_alt(&log).unwrap_or(stale);
        let alt = log.iter().rev().find_map(|(_, m)| match m {
            MavMessage::GLOBAL_POSITION_INT(g) => Some(f64::from(g.alt) / 1000.0),
            _ => None,
        });
        if alt.is_some_and(|a| (a - stale).abs() > 0.3) {
            break;
        }
    }
    assert_eq!(b.arm().0, MavResult::MAV_RESULT_ACCEPTED);
    let armed_home = b.v.autopilot().home_geo().alt_m;
    // Armed: home stays put.
    b.run(5.0);
    assert_eq!(b.v.autopilot().home_geo().alt_m, armed_home);
    let nan = f32::NAN;
    let r = b.command(
        MavCmd::MAV_CMD_NAV_TAKEOFF,
        [nan, nan, nan, nan, nan, nan, (stale + 5.0) as f32],
    );
    assert_eq!(r, MavResult::MAV_RESULT_ACCEPTED);
    b.run(15.0);
    let held = -b.v.truth().pos.z;
    let drift = stale - armed_home;
    assert!(drift.abs() > 0.3, "drift {drift:.2} m");
    assert!(
        (held - (5.0 + drift)).abs() < 0.2,
        "held {held:.2} m, drift {drift:.2} m"
    );
}

/// `home_wander_m = 0` keeps home where the vehicle booted (ArduPilot's default).
#[test]
fn no_wander_keeps_home_still() {
    let mut b = Bench::new(Flavor::Px4, |c| {
        c.boot = BootTimes::INSTANT;
        c.home_wander_m = 0.0;
    });
    let log = b.run(30.0);
    assert_eq!(home_alt(&log), Some(488.0));
}
