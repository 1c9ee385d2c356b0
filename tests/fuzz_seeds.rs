//! Every fuzz target's harness (`fuzz/harness/`, the very code cargo-fuzz runs, see
//! `fuzz/fuzz_targets/`) over the target's checked-in seeds (`fuzz/seeds/`): the harnesses keep
//! compiling with the code they test, and each seed still passes their assertions (no panic,
//! setpoints in the fence, no command after a takeover, ...). A replay, not fuzzing: the
//! campaigns are `bench/fuzz.sh` and `scripts/fuzz-smoke.sh` (BENCHMARKS.md "Robustness").

#[path = "../fuzz/harness/common.rs"]
mod common;
#[path = "../fuzz/harness/component.rs"]
mod component;
#[path = "../fuzz/harness/mavio_datagram.rs"]
mod mavio_datagram;
#[path = "../fuzz/harness/mavio_stream.rs"]
mod mavio_stream;
#[path = "../fuzz/harness/mission.rs"]
mod mission;
#[path = "../fuzz/harness/router.rs"]
mod router;
#[path = "../fuzz/harness/sim_autopilot.rs"]
mod sim_autopilot;
#[path = "../fuzz/harness/sim_mavio.rs"]
mod sim_mavio;
#[path = "../fuzz/harness/vehicle.rs"]
mod vehicle;

use std::path::Path;

/// Runs `fuzz` on every seed of `target`; there must be some.
fn replay(target: &str, fuzz: fn(&[u8])) {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fuzz/seeds")
        .join(target);
    let mut n = 0;
    for entry in std::fs::read_dir(&dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display())) {
        let path = entry.expect("seed entry").path();
        let data = std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        fuzz(&data);
        n += 1;
    }
    assert!(n > 0, "no seeds in {}", dir.display());
}

#[test]
fn component_seeds() {
    replay("component", component::fuzz);
}

#[test]
fn mavio_datagram_seeds() {
    replay("mavio_datagram", mavio_datagram::fuzz);
}

#[test]
fn mavio_stream_seeds() {
    replay("mavio_stream", mavio_stream::fuzz);
}

#[test]
fn mission_seeds() {
    replay("mission", mission::fuzz);
}

#[test]
fn router_seeds() {
    replay("router", router::fuzz);
}

#[test]
fn sim_autopilot_seeds() {
    replay("sim_autopilot", sim_autopilot::fuzz);
}

#[test]
fn sim_mavio_seeds() {
    replay("sim_mavio", sim_mavio::fuzz);
}

#[test]
fn vehicle_seeds() {
    replay("vehicle", vehicle::fuzz);
}
