//! PX4's take-off stops short of its target, as PX4 v1.15 SIH does: NAV_TAKEOFF to 5 m above
//! home climbs to ~4.2 m, counts as reached within NAV_MC_ALT_RAD (0.8 m), and the mode goes
//! from AUTO.TAKEOFF to AUTO.LOITER, which holds where the vehicle is.

mod common;

use common::Bench;
use hyperpatrol_sim::protocol::{BootTimes, Flavor, MavMessage};
use mavlink::dialects::ardupilotmega::{MavCmd, MavLandedState, MavResult};

/// PX4 custom_mode of (main, sub).
fn px4_mode(main: u32, sub: u32) -> u32 {
    (main << 16) | (sub << 24)
}

#[test]
fn px4_takeoff_to_5_m_holds_short_in_auto_loiter_and_in_air() {
    let mut b = Bench::new(Flavor::Px4, |c| c.boot = BootTimes::INSTANT);
    b.run(0.1);
    assert_eq!(b.arm().0, MavResult::MAV_RESULT_ACCEPTED);
    let home_amsl = 488.0; // the PX4 flavour's default home (Zurich)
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
    // Climb until the mode leaves AUTO.TAKEOFF; note the altitude there.
    let mut switched_at = None;
    for _ in 0..4000 {
        b.run(0.005);
        if b.v.mode_name() != "AUTO.TAKEOFF" {
            switched_at = Some(-b.v.truth().pos.z);
            break;
        }
    }
    let alt = switched_at.expect("the take-off completed");
    assert_eq!(b.v.mode_name(), "AUTO.LOITER");
    assert!((4.15..=4.3).contains(&alt), "switched at {alt:.2} m");
    // And it holds there, below the target, in the air.
    let log = b.run(10.0);
    let hold = -b.v.truth().pos.z;
    assert!((4.1..=4.5).contains(&hold), "holds at {hold:.2} m");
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
fn nav_mc_alt_rad_sets_how_far_short_it_stops() {
    let mut b = Bench::new(Flavor::Px4, |c| c.boot = BootTimes::INSTANT);
    assert!(b.v.set_param("NAV_MC_ALT_RAD", 0.2));
    b.run(0.1);
    assert_eq!(b.arm().0, MavResult::MAV_RESULT_ACCEPTED);
    let nan = f32::NAN;
    let r = b.command(
        MavCmd::MAV_CMD_NAV_TAKEOFF,
        [nan, nan, nan, nan, nan, nan, 493.0],
    );
    assert_eq!(r, MavResult::MAV_RESULT_ACCEPTED);
    b.run(15.0);
    assert_eq!(b.v.mode_name(), "AUTO.LOITER");
    let hold = -b.v.truth().pos.z;
    assert!((4.75..=5.1).contains(&hold), "holds at {hold:.2} m");
}
