//! `hyperpatrol run` against `hyperpatrol-sim`: a three-vehicle fleet flies five bounce cycles
//! of the tower mission for each autopilot flavour (ArduPilot's as an endless patrol ended by
//! `max_duration`), measured on the simulator's ground truth;
//! the CLI's readiness lines, GCS forwarding, signal handling and refusal of a bad mission.

use crate::common;

use std::io::{BufRead, BufReader};
use std::net::UdpSocket;
use std::process::{Command, Stdio};
use std::time::Duration;

use common::{daemon_bin, fly, log_dir, TOWER};
use hyperpatrol::demo::{simulated_mission, Flavor};
use hyperpatrol::geo::ned_to_enu;
use hyperpatrol::mavio::{encode_v2, FrameDecoder, FrameHeader, MavMessage};
use hyperpatrol::mavio::{ComponentId, SystemId};
use hyperpatrol::record::{read_flight_log, read_tlog};
use hyperpatrol::report::{vehicle_log_file, Source, TLOG_FILE};
use hyperpatrol::run::{Finish, StopReason};
use hyperpatrol::vehicle::VehicleConfig;
use mavlink::dialects::ardupilotmega as mav;
use nalgebra::Vector3;

/// The tower mission patrolling `n` cycles.
fn tower_cycles(n: usize) -> String {
    TOWER.replace(
        "# waypoints: default = one bounce cycle",
        &format!("cycles = {n}\n# waypoints: default = one bounce cycle"),
    )
}

/// Flies `mission` and checks what a flight must show; `cycles`: every station is visited in
/// each of them (on the flight log's stations: every station seen in at least that many
/// separate visits, which the bounce gives only cycle by cycle).
fn fly_and_check(flavor: Flavor, mission: &str, name: &str, cycles: usize) -> common::Flight {
    let f = fly(flavor, mission, name);
    let m = &f.mission.validated.mission;
    assert_eq!(
        f.outcome.reason,
        StopReason::Finished(Finish::Done),
        "{:?}",
        f.outcome.status
    );
    println!("{}", f.report.to_text());
    let ids: Vec<u8> = m.vehicles.iter().map(|v| v.id.0).collect();
    for v in &f.report.vehicles {
        assert_eq!(
            v.stations_visited, m.steps,
            "vehicle {} visited {}/{} stations",
            v.id, v.stations_visited, m.steps
        );
        assert_eq!(v.source, Source::Truth, "vehicle {}: no ground truth", v.id);
        let t = v
            .tracking_truth
            .as_ref()
            .unwrap_or_else(|| panic!("vehicle {}: no truth tracking", v.id));
        println!(
            "{flavor:?} vehicle {}: truth RMS {:.3} m, max {:.3} m",
            v.id, t.rms, t.max
        );
        assert!(t.rms < 0.5, "vehicle {} tracking RMS {:.3} m", v.id, t.rms);
    }
    let sep = f
        .report
        .fleet
        .separation
        .as_ref()
        .unwrap_or_else(|| panic!("no separation measured"));
    println!(
        "{flavor:?} min separation {:.3} m (required {})",
        sep.distance, m.safety.min_separation
    );
    assert!(
        sep.distance >= m.safety.min_separation,
        "vehicles {} and {} came within {:.3} m",
        sep.a,
        sep.b,
        sep.distance
    );

    // No setpoint outside the geofence: the flight logs' rows, and independently what went
    // out on the wire (every SET_POSITION_TARGET_LOCAL_NED of the daemon in the tlog).
    let mut logged = 0;
    for (i, v) in m.vehicles.iter().enumerate() {
        let fence = VehicleConfig::from_mission(m, i).map(|c| c.safety);
        let fence = fence.unwrap_or_else(|| panic!("no config for vehicle {i}"));
        let rows = read_flight_log(f.dir.join(vehicle_log_file(&ids, i)))
            .unwrap_or_else(|e| panic!("{e}"));
        let mut visits = vec![0usize; m.steps];
        let mut last = None;
        for s in rows.iter().filter_map(|r| r.station) {
            if last != Some(s) {
                visits[s] += 1;
                last = Some(s);
            }
        }
        let fewest = visits.iter().copied().min().unwrap_or(0);
        println!(
            "vehicle {}: every station visited at least {fewest} times",
            v.id
        );
        assert!(
            fewest >= cycles,
            "vehicle {}: a station was visited {fewest} times in {cycles} cycles: {visits:?}",
            v.id
        );
        for r in &rows {
            assert!(
                fence.contains(&r.sp_pos),
                "vehicle {} setpoint {:?}",
                v.id,
                r.sp_pos
            );
        }
        logged += rows.len();
    }
    let mut sent = 0;
    for e in read_tlog(f.dir.join(TLOG_FILE)).unwrap_or_else(|e| panic!("{e}")) {
        let Some(MavMessage::SET_POSITION_TARGET_LOCAL_NED(sp)) = &e.frame.msg else {
            continue;
        };
        assert_eq!(e.frame.header.system, SystemId(199));
        let i = m
            .vehicles
            .iter()
            .position(|v| v.id.0 == sp.target_system)
            .unwrap_or_else(|| panic!("setpoint for unknown vehicle {}", sp.target_system));
        let cfg = VehicleConfig::from_mission(m, i).unwrap_or_else(|| panic!("no config for {i}"));
        let ned = Vector3::new(f64::from(sp.x), f64::from(sp.y), f64::from(sp.z));
        let enu = cfg.home_enu + ned_to_enu(ned);
        assert!(cfg.safety.contains(&enu), "sent setpoint {enu:?}");
        sent += 1;
    }
    assert!(
        sent >= logged,
        "{sent} setpoints on the wire, {logged} logged"
    );
    assert_eq!(f.report.fleet.setpoints_outside_fence, 0);
    f
}

/// Issue 23: the tower patrolled endlessly, each cycle planned by the cycle search (the third
/// on in flight), until `max_duration` (just past five cycles) ends it with the end action.
#[test]
fn ardupilot_fleet_patrols_endlessly_until_max_duration() {
    const MAX_S: f64 = 1110.0;
    let mission = TOWER.replace(
        "# waypoints: default = one bounce cycle",
        &format!("cycles = \"endless\"\nmax_duration = {MAX_S}\n# waypoints: default"),
    );
    let f = fly_and_check(
        Flavor::Ardupilot,
        &mission,
        "daemon-sim-endless-ardupilot",
        5,
    );
    for v in &f.outcome.status.vehicles {
        assert!(
            (v.plan_time - MAX_S).abs() < 1.0,
            "vehicle {} ended its patrol at plan time {:.1} s, not at max_duration",
            v.sysid,
            v.plan_time
        );
    }
}

/// Five cycles of the tower, flown without a stop at the hand-overs.
#[test]
fn px4_fleet_flies_five_cycles() {
    fly_and_check(Flavor::Px4, &tower_cycles(5), "daemon-sim-cycles-px4", 5);
}

#[test]
fn a_mission_outside_its_geofence_is_refused_before_any_link_opens() {
    let dir = log_dir("daemon-sim-refused");
    let text = simulated_mission(TOWER, false, None).unwrap_or_else(|e| panic!("{e:#}"));
    let bad = text.replace("max_radius = 25.0", "max_radius = 12.0");
    assert_ne!(bad, text, "the fence line moved in tower.toml");
    let path = dir.join("bad.toml");
    std::fs::write(&path, bad).unwrap_or_else(|e| panic!("{e}"));
    let out = Command::new(daemon_bin())
        .arg("run")
        .arg(&path)
        .args(["--link", "udpin:127.0.0.1:0", "--log-dir"])
        .arg(dir.join("logs"))
        .output()
        .unwrap_or_else(|e| panic!("{e}"));
    let stderr = String::from_utf8_lossy(&out.stderr);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("safety.max_radius"), "{stderr}");
    assert!(!stdout.contains("ready"), "links opened: {stdout}");
    assert!(!dir.join("logs").exists(), "the log dir was written");
}

/// A child process that a failing test must not leave behind.
struct KillOnDrop(std::process::Child);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        if matches!(self.0.try_wait(), Ok(None)) {
            let _ = self.0.kill();
            let _ = self.0.wait();
        }
    }
}

/// Waits (bounded) for a datagram carrying a message that `pick` accepts.
/// `say` is sent before every read (the daemon answers a udpin peer once it has heard it).
fn recv_until<T>(
    sock: &UdpSocket,
    say: &[u8],
    mut pick: impl FnMut(&FrameHeader, &MavMessage) -> Option<T>,
) -> Option<T> {
    let mut parser = FrameDecoder::new();
    let mut buf = [0u8; 2048];
    let mut frames = Vec::new();
    for _ in 0..200 {
        let _ = sock.send(say);
        let Ok(n) = sock.recv(&mut buf) else {
            continue;
        };
        frames.clear();
        parser.decode_datagram(&buf[..n], &mut frames);
        for fr in &frames {
            if let Some(msg) = &fr.msg {
                if let Some(t) = pick(&fr.header, msg) {
                    return Some(t);
                }
            }
        }
    }
    None
}

#[test]
fn run_announces_its_endpoints_answers_a_gcs_and_stops_on_sigint() {
    let dir = log_dir("daemon-sim-cli");
    let text = simulated_mission(TOWER, false, None).unwrap_or_else(|e| panic!("{e:#}"));
    let path = dir.join("tower.toml");
    std::fs::write(&path, text).unwrap_or_else(|e| panic!("{e}"));
    let child = Command::new(daemon_bin())
        .arg("run")
        .arg(&path)
        .args(["--link", "udpin:127.0.0.1:0", "--gcs", "udpin:127.0.0.1:0"])
        .arg("--log-dir")
        .arg(dir.join("logs"))
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap_or_else(|e| panic!("{e}"));
    let mut child = KillOnDrop(child);
    let stdout = child.0.stdout.take().unwrap_or_else(|| panic!("no stdout"));
    let mut lines = Vec::new();
    for line in BufReader::new(stdout).lines() {
        let line = line.unwrap_or_else(|e| panic!("{e}"));
        let done = line == "ready";
        lines.push(line);
        if done {
            break;
        }
    }
    assert_eq!(lines.len(), 3, "{lines:?}");
    assert!(lines[0].starts_with("link 0 udpin 127.0.0.1:"), "{lines:?}");
    assert!(lines[1].starts_with("gcs 1 udpin 127.0.0.1:"), "{lines:?}");
    let gcs_port: u16 = lines[1]
        .rsplit(':')
        .next()
        .and_then(|p| p.parse().ok())
        .unwrap_or_else(|| panic!("{lines:?}"));
    assert_ne!(gcs_port, 0);

    // A GCS says hello; the daemon's heartbeat and parameters come back on that link.
    let sock = UdpSocket::bind("127.0.0.1:0").unwrap_or_else(|e| panic!("{e}"));
    sock.set_read_timeout(Some(Duration::from_millis(100)))
        .unwrap_or_else(|e| panic!("{e}"));
    sock.connect(("127.0.0.1", gcs_port))
        .unwrap_or_else(|e| panic!("{e}"));
    let gcs = FrameHeader {
        system: SystemId(255),
        component: ComponentId(190),
        sequence: 0,
    };
    let hello = MavMessage::HEARTBEAT(mav::HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: mav::MavType::MAV_TYPE_GCS,
        autopilot: mav::MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: mav::MavModeFlag::empty(),
        system_status: mav::MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    });
    let ask = MavMessage::PARAM_REQUEST_READ(mav::PARAM_REQUEST_READ_DATA {
        param_index: -1,
        target_system: 199,
        target_component: 191,
        param_id: "HP_SPEED".into(),
    });
    let hb = recv_until(&sock, &encode_v2(gcs, &hello), |h, m| {
        (matches!(m, MavMessage::HEARTBEAT(_)) && h.system == SystemId(199)).then_some(h.component)
    });
    assert_eq!(hb, Some(ComponentId(191)));
    let speed = recv_until(&sock, &encode_v2(gcs, &ask), |_, m| match m {
        MavMessage::PARAM_VALUE(p) => Some(p.param_value),
        _ => None,
    });
    assert_eq!(speed, Some(5.0), "HP_SPEED is the mission's cruise speed");

    // SIGINT: logs flushed, exit 0.
    let pid = child.0.id().to_string();
    let killed = Command::new("kill").args(["-INT", &pid]).status();
    assert!(killed.is_ok_and(|s| s.success()));
    let status = child.0.wait().unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(status.code(), Some(0));
    assert!(dir.join("logs").join("mission.toml").is_file());
    assert!(dir.join("logs").join(TLOG_FILE).is_file());
}
