//! The daemon's framer on datagrams (UDP): the input is split into datagrams at 0xA5 0x5A
//! pairs. Frames never span datagrams, every byte is a frame's or counted as garbage, and the
//! tlog form of any input (a frame or not) is either refused or a whole valid frame.
//!
//! The body is `fuzz/harness/mavio_datagram.rs`, which the test suite also replays on the seeds.
#![no_main]

// Not every harness uses the shared message builder.
#[allow(dead_code)]
#[path = "../harness/common.rs"]
mod common;
#[path = "../harness/mavio_datagram.rs"]
mod harness;

libfuzzer_sys::fuzz_target!(|data: &[u8]| harness::fuzz(data));
