#!/usr/bin/env bash
# Runs every test of hyperpatrol from a clean checkout: formatting, lints, Rust unit/property/
# integration tests, and the Python (pymavlink + MAVSDK) tests against the built binaries.
# It sets up what it needs itself (the Python venv in .venv, cargo-fuzz in .tools).
#
# The order is chosen for the 2-core machine CI runs on. Compiling is CPU-bound; the flights
# of the integration tests and of pytest are paced by the wall clock (pytest alone, one test
# at a time: 16 % of one core) but stall when the host does: at 5-10x a stall of a tenth of a
# second is a simulated second without setpoints or heartbeats. So every compile comes first:
# the one build the tests need (clippy lints during it) and, beside it at the lowest priority,
# the fuzz targets' build, which takes the cores whenever the test build leaves one idle and
# goes on through the CPU-bound Rust tests. Then the fuzz smoke, the daemon's fleet flights
# alone, and pytest's flights (several at a time, nothing else). (Compiled at idle priority
# beside pytest, builds still cost it: one clean-clone run lost three flights to host stalls,
# a 20 % loss run among them holding for good after four "link" losses in 5 s, and pytest
# took 7.5 min instead of 5.) Each step's line gives the minutes:seconds since the start.
#
#   PYTEST_WORKERS (default 4): tests pytest runs at a time; 0 = one at a time. Measured on
#   the 2-core machine: 4 at a time 4 min 48 s (0.63 cores busy on average), 3 at a time 6 min 40 s.
set -euo pipefail
cd "$(dirname "$0")/.."

step() { printf '\n==> [%d:%02d] %s\n' $((SECONDS / 60)) $((SECONDS % 60)) "$*"; }

# A clean CI checkout gains nothing from incremental compilation, and pays for writing it.
if [ "${CI:-}" = true ]; then
  export CARGO_INCREMENTAL=0
fi
logs=target/test-logs
mkdir -p "$logs"

step "cargo fmt --check"
cargo fmt --all -- --check

# Clippy lints the workspace's crates during the one build the tests need: clippy-driver
# stands in for rustc on the workspace members (deps are built by rustc as usual), which is
# what `cargo clippy` does for its check build. A separate `cargo clippy --all-targets` was a
# second front-end pass over every crate: 5.5-8.7 min of the 2-core runner's CPU. CLIPPY_ARGS
# carries `-D warnings` as `cargo clippy -- -D warnings` hands it to the driver. Every cargo
# call of this script keeps both variables, or it would rebuild the workspace without them.
export RUSTC_WORKSPACE_WRAPPER
RUSTC_WORKSPACE_WRAPPER=$(command -v clippy-driver) || {
  echo "clippy-driver not found: rustup component add clippy" >&2
  exit 1
}
export CLIPPY_ARGS="-D__CLIPPY_HACKERY__warnings__CLIPPY_HACKERY__"
# That the driver lints (and a lint fails the build) is checked, not assumed: one lint on a
# two-line crate must fail it.
lint_probe=$(mktemp -d)
printf 'pub fn f(v: &Vec<u8>) -> usize {\n    v.len()\n}\n' >"$lint_probe/probe.rs"
if "$RUSTC_WORKSPACE_WRAPPER" rustc --edition 2021 --crate-type lib --emit metadata \
  --out-dir "$lint_probe" "$lint_probe/probe.rs" >/dev/null 2>&1; then
  echo "clippy-driver did not fail a crate with a lint warning: lints would go unchecked" >&2
  exit 1
fi
rm -rf "$lint_probe"

# The fuzz targets are their own workspace (fuzz/target), not linted: built with plain rustc,
# at nice 19 so that the test build and the Rust tests beside it keep the CPU they can use.
step "the fuzz targets' build, beside what follows (scripts/fuzz-smoke.sh build, nice 19)"
rm -f "$logs/fuzz-build.rc"
# In a process group of its own (job control on while it starts), so that if this script ends
# early (a failed build) the whole fuzz build, cargo and every rustc under it, ends with it.
# Not a session of its own (setsid): with the kernel's autogroups each session gets an equal
# share of the CPU whatever its nice level, and the fuzz build then took half of it (the test
# build 11 min instead of 6).
set -m
env -u RUSTC_WORKSPACE_WRAPPER -u CLIPPY_ARGS nice -n 19 bash -c \
  'bash scripts/fuzz-smoke.sh build >"$1" 2>&1; echo $? >"$2"' _ \
  "$logs/fuzz-build.log" "$logs/fuzz-build.rc" &
fuzz_build=$!
set +m
trap 'kill -- -"$fuzz_build" 2>/dev/null || true' EXIT

step "build: binaries, tests, benches; clippy's lints on every target, warnings are errors"
cargo test --workspace --all-targets --locked --no-run

# The Rust tests first, but for the daemon's flights against the simulator (daemon_sim::):
# their unit and property tests are CPU-bound, and beside the flights they would stall them.
step "cargo test (unit, property, integration; the flights of daemon_sim:: follow)"
cargo test --workspace --locked -- --skip daemon_sim::

# Set up for pytest while the fuzz build finishes: downloads and installs, little CPU.
step "python venv (pymavlink, mavsdk, pytest)"
if [ ! -x .venv/bin/python ]; then
  python3 -m venv .venv
fi
.venv/bin/python -m pip install --quiet --disable-pip-version-check -r tests/python/requirements.txt

# The web view's browser test drives Debian's Chromium through its chromedriver.
if ! command -v chromedriver >/dev/null || ! command -v chromium >/dev/null; then
  step "chromium and chromium-driver (apt-get; for tests/python/test_web_view.py)"
  sudo=()
  [ "$(id -u)" = 0 ] || sudo=(sudo -n)
  "${sudo[@]}" apt-get update -qq
  DEBIAN_FRONTEND=noninteractive "${sudo[@]}" apt-get install -y -qq --no-install-recommends \
    chromium chromium-driver >/dev/null
fi

step "waiting for the fuzz targets' build"
wait "$fuzz_build" || true
trap - EXIT
step "fuzz smoke: every target for ${FUZZ_SMOKE_SECONDS:-10} s (scripts/fuzz-smoke.sh)"
fuzz_rc=0
if [ "$(cat "$logs/fuzz-build.rc" 2>/dev/null || echo 1)" != 0 ]; then
  echo "fuzz: the build failed:" >&2
  tail -40 "$logs/fuzz-build.log" >&2
  fuzz_rc=1
else
  bash scripts/fuzz-smoke.sh run || fuzz_rc=1
fi

# The daemon's fleet flights at 10x, both at once and nothing else: beside pytest's flights PX4
# lost its offboard link (a host stall of 100 ms is a simulated second), and beside the
# idle-priority fuzz build the ArduPilot fleet's plan clocks drifted apart until its vehicles
# held each other (each of the 3 runs tried, before a vehicle made up lost plan time). Two
# fleets side by side fly as one alone does (tests/common says how it was measured).
step "cargo test daemon_sim:: (three-vehicle fleets against the simulator, two at a time)"
cargo_rc=0
# --workspace, as the build: with -p hyperpatrol alone cargo resolves the shared crates'
# features without the other members' (crates/microbench's criterion) and compiles them again
# (73 s on the CI runner).
cargo test --workspace --locked --test integration daemon_sim:: || cargo_rc=$?

export HYPERPATROL_BIN_DIR="$PWD/target/debug"
# Screenshots the browser tests take are kept here.
export HP_ARTIFACTS="$PWD/$logs/artifacts"
pytest=(.venv/bin/python -m pytest -q)
set +e
if [ "${PYTEST_WORKERS:-4}" = 0 ]; then
  step "pytest tests/python (one at a time)"
  "${pytest[@]}" --durations=15 tests/python
  pytest_rc=$?
else
  step "pytest tests/python -m solo (the tests that need the CPU to themselves, alone)"
  "${pytest[@]}" -m solo tests/python
  solo_rc=$?
  step "pytest tests/python (${PYTEST_WORKERS:-4} at a time)"
  "${pytest[@]}" --durations=15 -n "${PYTEST_WORKERS:-4}" --dist worksteal -m "not solo" tests/python
  pytest_rc=$?
  [ "$pytest_rc" -eq 0 ] && pytest_rc=$solo_rc
fi
set -e

failed=()
[ "$cargo_rc" -ne 0 ] && failed+=("cargo test daemon_sim:: (exit $cargo_rc)")
# pytest exits 5 when it collected no tests: that is a failure of this suite, not a pass.
[ "$pytest_rc" -ne 0 ] && failed+=("pytest (exit $pytest_rc)")
[ "$fuzz_rc" -ne 0 ] && failed+=("fuzz smoke")
if [ "${#failed[@]}" -gt 0 ]; then
  printf '\nFAILED: %s\n' "${failed[*]}" >&2
  exit 1
fi
printf '\nall tests passed\n'
