//! Shared helpers of the daemon-vs-simulator tests: the simulator binary, a fleet flight
//! through the in-process daemon, and the flown setpoints read back from the tlog.
#![allow(dead_code)] // each test binary uses its own subset

use std::path::PathBuf;
use std::time::Duration;

use hyperpatrol::demo::{ensure_sim, simulated_mission, Flavor, SimOptions, SimProcess};
use hyperpatrol::report::{analyze_dir_with, FlightReport, ReportOptions, TRUTH_FILE};
use hyperpatrol::run::{run, runtime, LoadedMission, RunOptions, RunOutcome};

/// The built-in mission.
pub const TOWER: &str = include_str!("../../config/tower.toml");

/// Simulated seconds per wall second (SPEC: 10x). `HYPERPATROL_TEST_SPEEDUP` lowers it on a
/// saturated machine, where a 100 ms scheduling stall at 10x is a second of flight.
pub fn speedup() -> f64 {
    std::env::var("HYPERPATROL_TEST_SPEEDUP")
        .ok()
        .and_then(|s| s.parse::<f64>().ok())
        .filter(|s| s.is_finite() && *s > 0.0)
        .unwrap_or(10.0)
}

/// A guard against a hung flight (never a timing assertion): a bounce cycle of the tower at
/// 10x takes about 25 s of wall time, at 2x about two minutes.
pub const FLIGHT_GUARD: Duration = Duration::from_secs(300);

/// The daemon binary under test.
pub fn daemon_bin() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_hyperpatrol"))
}

/// The simulator binary next to the daemon's, built with cargo if it is missing (the one
/// lookup the demo uses too).
pub fn sim_bin() -> PathBuf {
    ensure_sim().unwrap_or_else(|e| panic!("{e:#}"))
}

/// A fresh directory for one test's logs.
pub fn log_dir(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
    dir
}

/// One flight: the simulator with one vehicle per mission vehicle, the daemon in-process
/// with `--autostart --exit-when-done`, takeoff and landing forced; then the report
/// (ground truth included, no pictures).
pub struct Flight {
    pub dir: PathBuf,
    pub mission: LoadedMission,
    pub outcome: RunOutcome,
    pub report: FlightReport,
}

/// Flights run side by side (the test harness's threads). At 10x a 100 ms scheduling stall is
/// a second of simulated time (PX4's offboard-loss timeout), but two fleets take 15 % of one
/// core between them: measured on the 2-core machine, the two daemon_sim fleets at once flew
/// within 0.002 m RMS and 0.007 m of separation of the same fleets one at a time, in 120 s
/// instead of 238 s. What stalls them is a compile beside them at normal priority: scripts/test.sh
/// flies them beside pytest's flights, with only an idle-class compile (SCHED_IDLE) on the side.
pub fn fly(flavor: Flavor, mission_text: &str, name: &str) -> Flight {
    let dir = log_dir(name);
    let text = simulated_mission(mission_text, true, Some("land"))
        .unwrap_or_else(|e| panic!("mission: {e:#}"));
    let mission = LoadedMission::from_toml(&text).unwrap_or_else(|e| panic!("mission: {e}"));
    let vehicles = mission.validated.mission.vehicles.len() as u8;
    // Longer patrols get a longer guard: three times their planned wall time.
    let planned = mission
        .validated
        .plans
        .iter()
        .map(|p| p.duration())
        .fold(0.0, f64::max);
    let guard = FLIGHT_GUARD.max(Duration::from_secs_f64(3.0 * planned / speedup()));
    // The runtime `run` and `demo` fly on, not a test-only one.
    let rt = runtime().unwrap_or_else(|e| panic!("runtime: {e:#}"));
    let outcome = rt.block_on(async {
        let sim = SimProcess::spawn(&SimOptions {
            bin: sim_bin(),
            flavor,
            vehicles,
            speedup: speedup(),
            record: Some(dir.join(TRUTH_FILE)),
            log: Some(dir.join("sim.log")),
            extra: Vec::new(),
        })
        .await
        .unwrap_or_else(|e| panic!("simulator: {e:#}"));
        let opts = RunOptions {
            links: vec![format!("tcpout:{}", sim.tcp)],
            log_dir: Some(dir.clone()),
            autostart: true,
            exit_when_done: true,
            duration: Some(guard),
            ..RunOptions::default()
        };
        let outcome = run(&mission, opts).await;
        let quit = sim.quit().await;
        let outcome = outcome.unwrap_or_else(|e| panic!("daemon: {e}"));
        quit.unwrap_or_else(|e| panic!("simulator stop: {e:#}"));
        outcome
    });
    let report = analyze_dir_with(
        &dir,
        &ReportOptions {
            plots: false,
            ..ReportOptions::default()
        },
    )
    .unwrap_or_else(|e| panic!("report: {e}"));
    Flight {
        dir,
        mission,
        outcome,
        report,
    }
}
