//! The mission TOML parser, validator and planner (`hyperpatrol check`): never panics, and
//! (run with `-timeout`) never takes long, whatever the file asks for.
//!
//! The body is `fuzz/harness/mission.rs`, which the test suite also replays on the seeds.
#![no_main]

// Not every harness uses the shared message builder.
#[allow(dead_code)]
#[path = "../harness/common.rs"]
mod common;
#[path = "../harness/mission.rs"]
mod harness;

libfuzzer_sys::fuzz_target!(|data: &[u8]| harness::fuzz(data));
