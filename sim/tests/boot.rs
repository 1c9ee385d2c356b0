//! The boot sequence of each flavour and the fleet's simulated UTC clock, driven sans I/O on
//! simulated time: GPS fix, EKF origin, LOCAL_POSITION_NED, the pre-arm bit and the refused
//! arms come when the real autopilots have them.

use crate::common;

use common::{Bench, DT, UTC0};
use hyperpatrol_sim::protocol::MavMessage;
use hyperpatrol_sim::protocol::{BootTimes, Flavor};
use mavlink::dialects::ardupilotmega::{GpsFixType, MavResult};

/// First time a message satisfying `pred` was sent.
fn first(log: &[(f64, MavMessage)], pred: impl Fn(&MavMessage) -> bool) -> Option<f64> {
    log.iter().find(|(_, m)| pred(m)).map(|(t, _)| *t)
}

#[test]
fn each_flavour_boots_like_its_sitl_and_refuses_to_arm_until_then() {
    // (flavour, GPS fix, origin, pre-arm, refusal result, text every refusal carries)
    let cases = [
        (
            Flavor::ArduPilot,
            10.0,
            20.0,
            24.0_f64,
            MavResult::MAV_RESULT_FAILED,
            "PreArm: ",
        ),
        (
            Flavor::Px4,
            10.0,
            30.0,
            35.0_f64,
            MavResult::MAV_RESULT_TEMPORARILY_REJECTED,
            // 51 characters: STATUSTEXT carries 50 (PX4 sends the rest in a second chunk,
            // which needs the MAVLink 2 extension fields this build leaves out).
            "Arming denied: Resolve system health failures",
        ),
    ];
    for (flavor, fix_s, origin_s, ready_s, refused, text) in cases {
        let mut b = Bench::new(flavor, |_| {});
        let mut log = Vec::new();
        let mut refusals = Vec::new();
        let mut armed_at = None;
        // Try to arm every simulated second, as an impatient script would.
        for _ in 0..45 {
            log.extend(b.run(1.0));
            let (r, texts) = b.arm();
            if r == MavResult::MAV_RESULT_ACCEPTED {
                armed_at = Some(b.now_us as f64 * 1e-6);
                break;
            }
            assert_eq!(r, refused, "{flavor:?} at {}", b.now_us);
            assert!(texts.iter().any(|t| t.starts_with(text)), "{texts:?}");
            refusals.push(texts);
        }
        let armed_at = armed_at.expect("armed in the end");
        assert!(
            (armed_at - ready_s.ceil()).abs() < 1e-6,
            "{flavor:?}: armed at {armed_at}"
        );
        assert_eq!(refusals.len() as f64, ready_s.ceil() - 1.0);
        let near = |t: Option<f64>, want: f64, what: &str| {
            let t = t.unwrap_or_else(|| panic!("{flavor:?}: no {what}"));
            assert!(
                (t - want).abs() <= 0.5,
                "{flavor:?}: {what} at {t}, want {want}"
            );
        };
        near(
            first(
                &log,
                |m| matches!(m, MavMessage::GPS_RAW_INT(g) if g.fix_type == GpsFixType::GPS_FIX_TYPE_3D_FIX),
            ),
            fix_s,
            "3-D fix",
        );
        assert!(
            first(&log, |m| matches!(m, MavMessage::GPS_RAW_INT(_))).is_some_and(|t| t < 1.0),
            "GPS_RAW_INT (no fix) streams from the start"
        );
        near(
            first(&log, |m| matches!(m, MavMessage::LOCAL_POSITION_NED(_))),
            origin_s,
            "LOCAL_POSITION_NED",
        );
        near(
            first(&log, |m| {
                matches!(m, MavMessage::SYS_STATUS(s)
                    if s.onboard_control_sensors_health.bits() & 0x1000_0000 != 0)
            }),
            ready_s,
            "pre-arm bit",
        );
        let origins: Vec<f64> = log
            .iter()
            .filter(|(_, m)| matches!(m, MavMessage::GPS_GLOBAL_ORIGIN(_)))
            .map(|(t, _)| *t)
            .collect();
        match flavor {
            // ArduPilot announces the origin once, when it is set.
            Flavor::ArduPilot => {
                assert_eq!(origins.len(), 1, "{origins:?}");
                near(origins.first().copied(), origin_s, "GPS_GLOBAL_ORIGIN");
                // The texts say why, and they change as the boot goes on.
                assert_eq!(refusals[0], ["PreArm: EKF attitude is bad"]);
                assert_eq!(refusals[5], ["PreArm: Need 3D Fix"]);
                assert_eq!(refusals[15], ["PreArm: Need Position Estimate"]);
            }
            Flavor::Px4 => assert!(origins.is_empty(), "{origins:?}"),
        }
    }
}

#[test]
fn instant_ready_arms_at_once_and_boot_time_stretches_the_sequence() {
    for flavor in [Flavor::ArduPilot, Flavor::Px4] {
        let mut b = Bench::new(flavor, |c| c.boot = BootTimes::INSTANT);
        b.run(DT);
        assert_eq!(b.arm().0, MavResult::MAV_RESULT_ACCEPTED, "{flavor:?}");
        let mut b = Bench::new(flavor, |c| c.boot = BootTimes::scaled(flavor, 6.0));
        b.run(5.9);
        assert_ne!(b.arm().0, MavResult::MAV_RESULT_ACCEPTED, "{flavor:?}");
        b.run(0.2);
        assert_eq!(b.arm().0, MavResult::MAV_RESULT_ACCEPTED, "{flavor:?}");
    }
}

#[test]
fn system_time_is_the_shared_utc_clock_plus_simulated_time() {
    let times = |flavor, sysid_offset: u64| {
        let mut b = Bench::new(flavor, |c| {
            c.unix_time_at_boot_us = UTC0;
            c.seed += sysid_offset;
        });
        b.run(30.0)
            .into_iter()
            .filter_map(|(t, m)| match m {
                MavMessage::SYSTEM_TIME(s) => Some((t, s.time_unix_usec, s.time_boot_ms)),
                _ => None,
            })
            .collect::<Vec<_>>()
    };
    for flavor in [Flavor::ArduPilot, Flavor::Px4] {
        let a = times(flavor, 0);
        assert!(a.len() >= 28, "at least 1 Hz: {}", a.len());
        for (t, unix, boot_ms) in &a {
            let now_us = (t * 1e6).round() as u64;
            assert_eq!(u64::from(*boot_ms), now_us / 1000);
            // ArduPilot has UTC from the GPS only: 0 before the 3-D fix (10 s).
            if flavor == Flavor::ArduPilot && *t < 10.0 {
                assert_eq!(*unix, 0, "{t}");
            } else {
                assert_eq!(*unix, UTC0 + now_us, "{flavor:?} {t}");
            }
        }
        // Another vehicle of the same fleet reports the same UTC at the same simulated time.
        assert_eq!(a, times(flavor, 7));
    }
}
