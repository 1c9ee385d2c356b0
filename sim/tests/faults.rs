//! Fault injection beyond the link layer: an autopilot reboot (sans I/O, on the real vehicle)
//! and the simulated-time fault timetable (`--cut`, `--reboot`) through a running fleet.

#![allow(deprecated)] // REQUEST_DATA_STREAM is what ArduPilot clients send.

use crate::common;

use std::time::Duration;

use common::Bench;
use hyperpatrol_sim::autopilot::boot::BootStage;
use hyperpatrol_sim::fleet::control::{self, Command};
use hyperpatrol_sim::fleet::schedule::Schedule;
use hyperpatrol_sim::fleet::{ClockMode, ControlRequest, FleetBuilder, FleetConfig, Scope};
use hyperpatrol_sim::links::FaultConfig;
use hyperpatrol_sim::mavio::Decoder;
use hyperpatrol_sim::model::QuadModel;
use hyperpatrol_sim::protocol::{BootTimes, Flavor, MavMessage, SimVehicle, VehicleConfig};
use mavlink::dialects::ardupilotmega::{
    MavCmd, MavDataStream, MavModeFlag, MavResult, REQUEST_DATA_STREAM_DATA,
};
use tokio::io::AsyncReadExt;
use tokio::net::TcpStream;
use tokio::sync::{mpsc, oneshot};
use tokio::time::timeout;

/// Guard against a hung test; never a timing assertion.
const GUARD: Duration = Duration::from_secs(30);

fn time_boot_ms(msg: &MavMessage) -> Option<u32> {
    match msg {
        MavMessage::ATTITUDE(d) => Some(d.time_boot_ms),
        MavMessage::LOCAL_POSITION_NED(d) => Some(d.time_boot_ms),
        MavMessage::GLOBAL_POSITION_INT(d) => Some(d.time_boot_ms),
        _ => None,
    }
}

fn armed_in(msg: &MavMessage) -> Option<bool> {
    match msg {
        MavMessage::HEARTBEAT(h) => Some(
            h.base_mode
                .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED),
        ),
        _ => None,
    }
}

#[test]
fn a_reboot_mid_flight_comes_back_disarmed_on_the_ground_on_a_new_clock() {
    let mut b = Bench::new(Flavor::ArduPilot, |c| c.boot = BootTimes::all_at(2.0));
    assert!(b.v.set_param("WPNAV_SPEED", 500.0));
    b.run(2.5);
    let guided = [1.0, 4.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    assert_eq!(
        b.command(MavCmd::MAV_CMD_DO_SET_MODE, guided),
        MavResult::MAV_RESULT_ACCEPTED
    );
    assert_eq!(b.arm().0, MavResult::MAV_RESULT_ACCEPTED);
    let takeoff = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 10.0];
    assert_eq!(
        b.command(MavCmd::MAV_CMD_NAV_TAKEOFF, takeoff),
        MavResult::MAV_RESULT_ACCEPTED
    );
    let before = b.run(10.0);
    assert!(
        -b.v.truth().pos.z > 5.0,
        "not airborne: {:?}",
        b.v.truth().pos
    );
    let last_stamp = before.iter().filter_map(|(_, m)| time_boot_ms(m)).max();
    assert!(last_stamp.is_some_and(|t| t > 12_000), "{last_stamp:?}");

    b.v.reboot(b.now_us);
    b.now_us = 0;
    // Disarmed, on the ground at home, in the boot mode, booting again; parameters kept.
    assert!(!b.v.armed());
    assert!(b.v.truth().landed);
    assert!(b.v.truth().pos.norm() < 0.01, "{:?}", b.v.truth().pos);
    assert_eq!(b.v.mode_name(), "STABILIZE");
    assert!(b.v.autopilot().boot_stage() < BootStage::Ready);
    assert_eq!(b.v.autopilot().params().get("WPNAV_SPEED"), Some(500.0));
    // Streams are back to the boot defaults (ArduPilot: heartbeats only until asked again).
    let after = b.run(1.0);
    assert!(after.iter().all(|(_, m)| time_boot_ms(m).is_none()));
    assert!(after.iter().filter_map(|(_, m)| armed_in(m)).all(|a| !a));
    assert!(
        after.iter().any(|(_, m)| armed_in(m).is_some()),
        "no heartbeat after the reboot"
    );
    // Asked again, its stamps start from the reboot.
    b.send(MavMessage::REQUEST_DATA_STREAM(REQUEST_DATA_STREAM_DATA {
        req_message_rate: 4,
        target_system: 1,
        target_component: 0,
        req_stream_id: MavDataStream::MAV_DATA_STREAM_ALL,
        start_stop: 1,
    }));
    let stamps: Vec<u32> = b
        .run(0.5)
        .iter()
        .filter_map(|(_, m)| time_boot_ms(m))
        .collect();
    assert!(
        !stamps.is_empty() && stamps.iter().all(|&t| t <= 1_600),
        "{stamps:?}"
    );
    // And arming waits for the boot sequence again.
    assert_eq!(b.arm().0, MavResult::MAV_RESULT_FAILED);
    b.run(1.0);
    assert_eq!(b.arm().0, MavResult::MAV_RESULT_ACCEPTED);
}

struct Ctl(mpsc::Sender<ControlRequest>);

impl Ctl {
    async fn ask(&self, line: &str) -> String {
        let cmd: Command = control::parse(line).unwrap();
        let (tx, rx) = oneshot::channel();
        self.0
            .send(ControlRequest { cmd, reply: tx })
            .await
            .unwrap();
        rx.await.unwrap()
    }
}

fn field<'a>(status: &'a str, prefix: &str, name: &str) -> &'a str {
    let line = status
        .lines()
        .find(|l| l.starts_with(prefix))
        .unwrap_or_else(|| panic!("no {prefix:?} in {status}"));
    line.split_whitespace()
        .find_map(|w| w.strip_prefix(&format!("{name}=")))
        .unwrap_or_else(|| panic!("no {name} in {line}"))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_timetable_cuts_restores_and_reboots_at_simulated_times() {
    let mut cfg = VehicleConfig::new(1, Flavor::ArduPilot, QuadModel::default_quad());
    cfg.boot = BootTimes::INSTANT;
    cfg.stream_by_default = true;
    let mut b = FleetBuilder::new(vec![SimVehicle::new(cfg)], 3).unwrap();
    let spec = "tcpin:127.0.0.1:0".parse().unwrap();
    let addr = b
        .add_link(&spec, FaultConfig::default(), Scope::All)
        .await
        .unwrap()
        .local_addr()
        .unwrap();
    let schedule = Schedule::new(&["0@1+2".parse().unwrap()], &["1@4".parse().unwrap()]);
    let fleet = b
        .build(FleetConfig {
            clock: ClockMode::Lockstep,
            schedule,
            ..Default::default()
        })
        .unwrap();
    let ctl = Ctl(fleet.control());
    let task = tokio::spawn(fleet.run(std::future::pending()));
    let mut client = TcpStream::connect(addr).await.unwrap();
    // Let the link accept the client before time runs.
    tokio::time::sleep(Duration::from_millis(100)).await;

    assert_eq!(ctl.ask("step 0.5").await, "ok t_us=500000");
    assert_eq!(field(&ctl.ask("status").await, "link 0", "cut"), "0");
    ctl.ask("step 1.0").await;
    assert_eq!(field(&ctl.ask("status").await, "link 0", "cut"), "1");
    ctl.ask("step 2.0").await;
    let s = ctl.ask("status").await;
    assert_eq!(field(&s, "link 0", "cut"), "0");
    assert_eq!(field(&s, "vehicle 1", "boots"), "0");
    ctl.ask("step 1.0").await;
    assert_eq!(field(&ctl.ask("status").await, "vehicle 1", "boots"), "1");
    // The control port reboots too; unknown vehicles are an error.
    assert_eq!(ctl.ask("reboot 1").await, "ok");
    assert!(ctl.ask("reboot 7").await.starts_with("error"));
    ctl.ask("step 0.5").await;
    assert_eq!(field(&ctl.ask("status").await, "vehicle 1", "boots"), "2");

    // What the client read: stamps up to the cut, none stamped inside it, then from 3 s to
    // 4 s, then a clock that went back to 0 at the first reboot (and again at the second).
    let mut dec = Decoder::new();
    let counters = Default::default();
    let mut stamps = Vec::new();
    let mut buf = vec![0u8; 65536];
    while let Ok(Ok(n)) = timeout(Duration::from_millis(300), client.read(&mut buf)).await {
        if n == 0 {
            break;
        }
        dec.push(&buf[..n], &counters);
        while let Some(f) = dec.next_frame(&counters) {
            stamps.extend(time_boot_ms(&f.msg));
        }
    }
    assert!(!stamps.is_empty());
    assert!(
        !stamps.iter().any(|&t| (1_050..2_950).contains(&t)),
        "stamps sent while the link was cut: {stamps:?}"
    );
    let backs: Vec<(u32, u32)> = stamps
        .windows(2)
        .filter(|w| w[1] < w[0])
        .map(|w| (w[0], w[1]))
        .collect();
    assert_eq!(backs.len(), 2, "clock resets seen: {backs:?}");
    assert!(backs[0].0 >= 3_900 && backs[0].1 <= 100, "{backs:?}");
    let _ = ctl.ask("quit").await;
    let _ = timeout(GUARD, task).await;
}
