//! The simulator's integration tests in one test binary, each file a module: one link of the
//! crate and its dependencies instead of one per file.
//!
//! One file's tests: `cargo test -p hyperpatrol-sim --test integration dynamics::`.

mod common;

mod boot;
mod dynamics;
mod faults;
mod frame_corpus;
mod links;
mod protocol;
mod px4_rules;
mod px4_takeoff;
mod robustness;
