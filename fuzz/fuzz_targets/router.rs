//! Router decisions on arbitrary frames and link changes: a frame is never sent back where it
//! came from, only to links the router has, and the daemon's own (sys, comp) is an echo.
//!
//! The body is `fuzz/harness/router.rs`, which the test suite also replays on the seeds.
#![no_main]

// Not every harness uses the shared message builder.
#[allow(dead_code)]
#[path = "../harness/common.rs"]
mod common;
#[path = "../harness/router.rs"]
mod harness;

libfuzzer_sys::fuzz_target!(|data: &[u8]| harness::fuzz(data));
