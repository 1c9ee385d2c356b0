//! Which setpoint message a global mission gets, per flavour (issue 9): ArduCopter drops the
//! acceleration of SET_POSITION_TARGET_GLOBAL_INT, so ArduPilot gets LOCAL_NED relative to
//! its EKF origin once GPS_GLOBAL_ORIGIN is known; PX4 keeps GLOBAL_INT.
#![allow(deprecated)]

mod fake_autopilot;

use fake_autopilot::*;
use hyperpatrol::geo::{GeoPoint, LocalLevelFrame};
use hyperpatrol::vehicle::{
    shared, ComponentId, Flavour, MavMessage, Origin, Output, State, Trajectory, VehicleCommand,
    VehicleMachine,
};
use mavlink::dialects::ardupilotmega as mav;
use nalgebra::Vector3;
use std::time::Duration;

/// Flies the circle with a global origin, the vehicle hovering on its first point; the EKF
/// origin (if any) is reported 30 m east and 2 m below the mission's axis base.
fn fly(flavour: Flavour, ekf_origin: bool) -> (Vec<MavMessage>, LocalLevelFrame, GeoPoint) {
    let origin = GeoPoint::new(47.397742, 8.545594, 490.0);
    let frame = LocalLevelFrame::new(origin);
    let ekf = frame.enu_to_geodetic(Vector3::new(30.0, 0.0, -2.0));
    let mut cfg = config(limits());
    cfg.origin = Origin::Global(origin);
    let plan = circle(20.0);
    let mut m = VehicleMachine::new(cfg, shared(plan));
    let here = frame.enu_to_geodetic(Vector3::new(20.0, 0.0, 15.0));
    let (lat, lon) = here.to_deg_e7();
    let mut fake = Fake::new(flavour);
    fake.mode = fake
        .flavour
        .custom_mode(hyperpatrol::vehicle::ModeTarget::Control);
    let mut wall = Duration::from_secs(10);
    let mut boot_ms = 20_000u32;
    let mut sent = Vec::new();
    for i in 0..300u32 {
        wall += Duration::from_millis(50);
        boot_ms += 50;
        if i % 20 == 0 {
            m.handle_message(wall, ComponentId(1), &fake.heartbeat());
            m.handle_message(
                wall,
                ComponentId(1),
                &MavMessage::HOME_POSITION(mav::HOME_POSITION_DATA {
                    altitude: 500_000,
                    ..Default::default()
                }),
            );
            if ekf_origin {
                let (elat, elon) = ekf.to_deg_e7();
                m.handle_message(
                    wall,
                    ComponentId(1),
                    &MavMessage::GPS_GLOBAL_ORIGIN(mav::GPS_GLOBAL_ORIGIN_DATA {
                        latitude: elat,
                        longitude: elon,
                        altitude: (ekf.alt_m * 1000.0).round() as i32,
                        ..Default::default()
                    }),
                );
            }
        }
        m.handle_message(
            wall,
            ComponentId(1),
            &MavMessage::GLOBAL_POSITION_INT(mav::GLOBAL_POSITION_INT_DATA {
                time_boot_ms: boot_ms,
                lat,
                lon,
                alt: 505_000,
                relative_alt: 5_000,
                hdg: u16::MAX,
                ..Default::default()
            }),
        );
        if i == 30 {
            assert_eq!(m.state(), State::Ready);
            m.command(wall, VehicleCommand::Start).expect("start");
        }
        m.tick(wall);
        let patrol = m.state() == State::Patrol;
        for o in m.drain_outputs() {
            if let Output::Send(msg) = o {
                if patrol && is_setpoint(&msg) {
                    sent.push(msg);
                }
            }
        }
    }
    (sent, frame, ekf)
}

#[test]
fn ardupilot_global_missions_fly_local_ned_from_the_ekf_origin() {
    let (sent, frame, ekf) = fly(Flavour::ArduPilot, true);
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
        let (sent, _, _) = fly(flavour, ekf);
        assert!(sent.len() > 60);
        assert!(
            sent.iter()
                .all(|m| matches!(m, MavMessage::SET_POSITION_TARGET_GLOBAL_INT(_))),
            "{flavour:?}"
        );
    }
    let _ = circle(20.0).duration();
}
