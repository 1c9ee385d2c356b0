//! The daemon's framer on a byte stream (TCP, serial): the input is cut into chunks at
//! fuzzed points, as reads would cut it. Every frame must be a whole frame of the input, and
//! what it records in the tlog must be readable by pymavlink's framing.
//!
//! The body is `fuzz/harness/mavio_stream.rs`, which the test suite also replays on the seeds.
#![no_main]

// Not every harness uses the shared message builder.
#[allow(dead_code)]
#[path = "../harness/common.rs"]
mod common;
#[path = "../harness/mavio_stream.rs"]
mod harness;

libfuzzer_sys::fuzz_target!(|data: &[u8]| harness::fuzz(data));
