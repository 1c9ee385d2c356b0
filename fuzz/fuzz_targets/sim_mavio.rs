//! The simulator's framer on a byte stream cut at fuzzed points: never panics, every message
//! came from bytes of the input, counters add up.
//!
//! The body is `fuzz/harness/sim_mavio.rs`, which the test suite also replays on the seeds.
#![no_main]

// Not every harness uses the shared message builder.
#[allow(dead_code)]
#[path = "../harness/common.rs"]
mod common;
#[path = "../harness/sim_mavio.rs"]
mod harness;

libfuzzer_sys::fuzz_target!(|data: &[u8]| harness::fuzz(data));
