//! The daemon's integration tests in one test binary, each file a module: one link of the
//! crate and its dependencies instead of one per file. `fuzz_seeds` stays a binary of its own: the
//! fuzz harnesses it includes name their helpers `crate::common`, as in the fuzz crate.
//!
//! One file's tests: `cargo test --test integration daemon_sim::`.

mod common;
mod fake_autopilot;

mod cli_check;
mod cli_logs;
mod cli_plan;
mod daemon_fleet;
mod daemon_sim;
mod frame_corpus;
mod fuzz_regressions;
mod link_loopback;
mod module_graph;
mod plan_fleet;
mod record_tlog;
mod report_metrics;
mod vehicle_broad_phase;
mod vehicle_faults;
mod vehicle_feedforward;
mod vehicle_fleet;
mod vehicle_frames;
mod vehicle_keepout;
mod vehicle_machine;
mod vehicle_safety;
mod vehicle_schedule;
