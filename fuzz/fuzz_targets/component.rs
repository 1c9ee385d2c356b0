//! The daemon component's parameter and command handling on arbitrary messages: settings stay
//! valid, every command addressed to the daemon gets exactly one answer (an ACK or a fleet
//! action that will be acknowledged), replies go back to the requester.
//!
//! The body is `fuzz/harness/component.rs`, which the test suite also replays on the seeds.
#![no_main]

#[path = "../harness/common.rs"]
mod common;
#[path = "../harness/component.rs"]
mod harness;

libfuzzer_sys::fuzz_target!(|data: &[u8]| harness::fuzz(data));
