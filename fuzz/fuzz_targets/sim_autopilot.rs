//! The simulator's autopilot (ArduPilot or PX4 flavour) fed arbitrary messages, physics steps
//! and telemetry polls: never panics, and the simulated body stays finite.
//!
//! The body is `fuzz/harness/sim_autopilot.rs`, which the test suite also replays on the seeds.
#![no_main]

#[path = "../harness/common.rs"]
mod common;
#[path = "../harness/sim_autopilot.rs"]
mod harness;

libfuzzer_sys::fuzz_target!(|data: &[u8]| harness::fuzz(data));
