//! The vehicle machine (public API only) fed arbitrary decoded messages, operator commands and
//! ticks at fuzzed wall times. Asserts: no panic; every setpoint it sends is inside the
//! geofence and altitude band; after a takeover (PilotOverride, Interrupted) it sends no
//! setpoint, mode change, arm, takeoff or landing command until an operator command is
//! accepted.
//!
//! The body is `fuzz/harness/vehicle.rs`, which the test suite also replays on the seeds.
#![no_main]

#[path = "../harness/common.rs"]
mod common;
#[path = "../harness/vehicle.rs"]
mod harness;

libfuzzer_sys::fuzz_target!(|data: &[u8]| harness::fuzz(data));
