//! The fleet's part of a fleet of companions (issue 11): HP_START_TOW checked against the
//! vehicles' GPS time, and every autopilot's position report kept as a neighbour track.
#![allow(deprecated)]

use crate::fake_autopilot;

use hyperpatrol::daemon::{
    DaemonComponent, Fleet, FleetOutput, Incoming, Settings, YawMode, DAEMON_COMPONENT,
};
use hyperpatrol::vehicle::gps_time::tow_of_unix;
use hyperpatrol::vehicle::{
    shared, ComponentId, MavMessage, SystemId, TrajSample, Trajectory, VehicleConfig,
    VehicleMachine,
};
use mavlink::dialects::ardupilotmega as mav;
use nalgebra::Vector3;
use std::time::Duration;

#[derive(Debug)]
struct Still;
impl Trajectory for Still {
    fn sample(&self, _: f64) -> TrajSample {
        TrajSample::hold(Vector3::new(0.0, 0.0, 10.0), 0.0)
    }
    fn duration(&self) -> f64 {
        60.0
    }
}

const UNIX_AT_BOOT: f64 = 1_797_465_600.0;

/// A one-vehicle companion: the daemon inside vehicle 2's system (2, 191).
fn companion() -> Fleet {
    let settings = Settings {
        scale: 1.0,
        speed: 5.0,
        rate_hz: 20.0,
        yaw_mode: YawMode::FaceAxis,
        start_tow: None,
        feedforward: true,
    };
    // The scripted-autopilot tests' vehicle, as vehicle 2.
    let cfg = VehicleConfig {
        sysid: SystemId(2),
        ..fake_autopilot::config(fake_autopilot::limits())
    };
    let component = DaemonComponent::new(SystemId(2), DAEMON_COMPONENT, settings);
    let machine = VehicleMachine::new(cfg, shared(Still));
    Fleet::new(component, vec![machine], None, false).expect("fleet")
}

fn from(sysid: u8, compid: u8, msg: MavMessage) -> Incoming {
    Incoming {
        sysid: SystemId(sysid),
        compid: ComponentId(compid),
        msg,
    }
}

fn set_start_tow(f: &mut Fleet, wall: Duration, tow: f32) -> (f32, Vec<String>) {
    f.handle_message(
        wall,
        &from(
            255,
            190,
            MavMessage::PARAM_SET(mav::PARAM_SET_DATA {
                param_value: tow,
                target_system: 2,
                target_component: DAEMON_COMPONENT.0,
                param_id: "HP_START_TOW".into(),
                param_type: mav::MavParamType::MAV_PARAM_TYPE_REAL32,
            }),
        ),
    );
    let mut echo = f32::NAN;
    let mut texts = Vec::new();
    for o in f.drain_outputs() {
        match o {
            FleetOutput::Send(MavMessage::PARAM_VALUE(v)) => echo = v.param_value,
            FleetOutput::Send(MavMessage::STATUSTEXT(s)) => texts.push(
                String::from_utf8_lossy(s.text.as_ref())
                    .trim_end_matches('\0')
                    .into(),
            ),
            _ => {}
        }
    }
    (echo, texts)
}

#[test]
fn a_start_time_is_checked_against_the_vehicles_gps_time_once_known() {
    let mut f = companion();
    let wall = Duration::from_secs(10);
    // No GPS time yet: any time of week is taken (the start checks it again).
    assert_eq!(set_start_tow(&mut f, wall, 12.0).0, 12.0);
    // The autopilot's GPS time (SYSTEM_TIME with its boot clock) arrives.
    let boot = 40.0;
    f.handle_message(
        wall,
        &from(
            2,
            1,
            MavMessage::SYSTEM_TIME(mav::SYSTEM_TIME_DATA {
                time_unix_usec: ((UNIX_AT_BOOT + boot) * 1e6) as u64,
                time_boot_ms: (boot * 1000.0) as u32,
            }),
        ),
    );
    let now_tow = tow_of_unix(UNIX_AT_BOOT + boot);
    let (echo, texts) = set_start_tow(&mut f, wall, (now_tow - 30.0).round() as f32);
    assert_eq!(echo, 12.0, "a past start is refused and the old value kept");
    assert!(
        texts
            .iter()
            .any(|t| t.starts_with("HP_START_TOW: start TOW") && t.ends_with("s past")),
        "{texts:?}"
    );
    let (echo, _) = set_start_tow(&mut f, wall, (now_tow + 7200.0).round() as f32);
    assert_eq!(echo, 12.0, "more than an hour ahead is refused");
    let ahead = (now_tow + 120.0).round() as f32;
    assert_eq!(set_start_tow(&mut f, wall, ahead).0, ahead);
    assert_eq!(f.component().settings().start_tow, Some(ahead as u32));
}

#[test]
fn every_autopilots_position_report_is_a_neighbour_track() {
    let mut f = companion();
    let report = |lat: i32, lon: i32| {
        MavMessage::GLOBAL_POSITION_INT(mav::GLOBAL_POSITION_INT_DATA {
            time_boot_ms: 1000,
            lat,
            lon,
            alt: 600_000,
            relative_alt: 10_000,
            vx: 100,
            vy: 0,
            vz: 0,
            hdg: 0,
        })
    };
    let wall = Duration::from_secs(1);
    f.handle_message(wall, &from(7, 1, report(-353_632_610, 1_491_652_300)));
    f.handle_message(wall, &from(8, 1, report(-353_632_000, 1_491_652_300)));
    // Not an autopilot's (a camera, the GCS), or no position yet: not a track.
    f.handle_message(wall, &from(9, 100, report(-353_632_610, 1_491_652_300)));
    f.handle_message(wall, &from(10, 1, report(0, 0)));
    assert_eq!(f.neighbours().len(), 2);
}
