//! Which setpoint message a global mission gets, per flavour (issue 9): ArduCopter drops the
//! acceleration of SET_POSITION_TARGET_GLOBAL_INT, so ArduPilot gets LOCAL_NED relative to
//! its EKF origin once GPS_GLOBAL_ORIGIN is known; PX4 keeps GLOBAL_INT.
#![allow(deprecated)]

use crate::fake_autopilot;

use fake_autopilot::*;
use hyperpatrol::geo::LocalLevelFrame;
use hyperpatrol::vehicle::{Flavour, MavMessage, State, Trajectory};
use mavlink::dialects::ardupilotmega as mav;
use nalgebra::Vector3;

fn patrol(sent: Vec<(State, f64, MavMessage)>) -> Vec<MavMessage> {
    sent.into_iter()
        .filter(|(s, _, _)| *s == State::Patrol)
        .map(|(_, _, m)| m)
        .collect()
}

#[test]
fn ardupilot_global_missions_fly_local_ned_from_the_ekf_origin() {
    let (sent, frame, ekf) = fly_global(Flavour::ArduPilot, true);
    let sent: Vec<MavMessage> = patrol(sent);
    assert!(sent.len() > 60, "{} patrol setpoints", sent.len());
    let ekf_frame = LocalLevelFrame::new(ekf);
    for msg in &sent {
        let MavMessage::SET_POSITION_TARGET_LOCAL_NED(sp) = msg else {
            panic!("ArduPilot got {msg:?}");
        };
        assert_eq!(sp.coordinate_frame, mav::MavFrame::MAV_FRAME_LOCAL_NED);
        // Back to the mission frame: on the circle (r = 20 m, z = 15 m) within a centimetre.
        let ned = Vector3::new(f64::from(sp.x), f64::from(sp.y), f64::from(sp.z));
        let g = ekf_frame.enu_to_geodetic(Vector3::new(ned.y, ned.x, -ned.z));
        let enu = frame.geodetic_to_enu(g);
        assert!(((enu.x.hypot(enu.y)) - 20.0).abs() < 0.01, "{enu}");
        assert!((enu.z - 15.0).abs() < 0.01, "{enu}");
        // The feed-forward ArduCopter would drop from GLOBAL_INT is there.
        let acc = f64::from(sp.afx).hypot(f64::from(sp.afy));
        assert!((acc - 20.0 * 0.1 * 0.1).abs() < 0.01, "centripetal {acc}");
    }
}

#[test]
fn without_the_ekf_origin_and_on_px4_global_missions_stay_global_int() {
    for (flavour, ekf) in [(Flavour::ArduPilot, false), (Flavour::Px4, true)] {
        let (sent, _, _) = fly_global(flavour, ekf);
        let sent: Vec<MavMessage> = patrol(sent);
        assert!(sent.len() > 60);
        assert!(
            sent.iter()
                .all(|m| matches!(m, MavMessage::SET_POSITION_TARGET_GLOBAL_INT(_))),
            "{flavour:?}"
        );
    }
    let _ = circle(20.0).duration();
}
