#!/usr/bin/env bash
# Runs every test of hyperpatrol from a clean checkout: formatting, lints, Rust unit/property/
# integration tests, and the Python (pymavlink + MAVSDK) tests against the built binaries.
# It sets up what it needs itself (the Python venv in .venv, cargo-fuzz in .tools).
#
# The order is chosen for the 2-core machine CI runs on. Compiling is CPU-bound; the flights
# of the integration tests and of pytest are paced by the wall clock and leave most of the CPU
# idle (pytest alone, one test at a time: 16 % of one core). So, after the one compile the
# tests need: the Rust tests, the daemon's fleet flights alone, then pytest's flights (several
# at a time) while the lints and the fuzz targets compile at idle priority, which yields the
# CPU to every flight. Their output is printed after the flights.
#
#   PYTEST_WORKERS (default 3): tests pytest runs at a time; 0 = one at a time.
set -euo pipefail
cd "$(dirname "$0")/.."

step() { printf '\n==> %s\n' "$*"; }

# A clean CI checkout gains nothing from incremental compilation, and pays for writing it.
if [ "${CI:-}" = true ]; then
  export CARGO_INCREMENTAL=0
fi
logs=target/test-logs
mkdir -p "$logs"

step "cargo fmt --check"
cargo fmt --all -- --check

step "build: binaries and tests"
cargo test --workspace --locked --no-run

# The Rust tests first, but for the daemon's flights against the simulator (daemon_sim::):
# their unit and property tests are CPU-bound, and beside the flights they would stall them.
step "cargo test (unit, property, integration; the flights of daemon_sim:: follow)"
cargo test --workspace --locked -- --skip daemon_sim::

# The daemon's fleet flights at 10x, alone and before anything compiles in the background:
# beside pytest's flights PX4 lost its offboard link (a host stall of 100 ms is a simulated
# second), and beside the idle-priority fuzz build too the ArduPilot fleet's plan clocks drifted
# apart until its vehicles held each other (each of the 3 runs tried); alone they pass.
step "cargo test daemon_sim:: (three-vehicle fleets against the simulator, one at a time)"
cargo_rc=0
cargo test -p hyperpatrol --locked --test integration daemon_sim:: || cargo_rc=$?

# Clippy checks into its own target directory: a check build shares no compiled crate with
# the test build except proc-macros and build scripts, and a second directory keeps cargo's
# lock on target/ free for the test run.
step "clippy and the fuzz targets: compiled in the background at idle priority (logs: $logs/)"
idle=(nice -n 19)
if command -v chrt >/dev/null && chrt -i 0 true 2>/dev/null; then
  idle=(chrt -i 0)
fi
rm -f "$logs/clippy.rc" "$logs/fuzz-build.rc"
setsid -w "${idle[@]}" bash -c '
  CARGO_TARGET_DIR=target/clippy cargo clippy --workspace --all-targets --locked -- -D warnings \
    >"$1/clippy.log" 2>&1
  echo $? >"$1/clippy.rc"
  bash scripts/fuzz-smoke.sh build >"$1/fuzz-build.log" 2>&1
  echo $? >"$1/fuzz-build.rc"
' background "$logs" &
background=$!
trap 'kill -- -"$background" 2>/dev/null || true' EXIT

step "python venv (pymavlink, mavsdk, pytest)"
if [ ! -x .venv/bin/python ]; then
  python3 -m venv .venv
fi
.venv/bin/python -m pip install --quiet --disable-pip-version-check -r tests/python/requirements.txt

export HYPERPATROL_BIN_DIR="$PWD/target/debug"
pytest=(.venv/bin/python -m pytest -q)
set +e
if [ "${PYTEST_WORKERS:-3}" = 0 ]; then
  step "pytest tests/python (one at a time)"
  "${pytest[@]}" --durations=15 tests/python
  pytest_rc=$?
else
  step "pytest tests/python -m solo (the tests that need the CPU to themselves, alone)"
  "${pytest[@]}" -m solo tests/python
  solo_rc=$?
  step "pytest tests/python (${PYTEST_WORKERS:-3} at a time)"
  "${pytest[@]}" --durations=15 -n "${PYTEST_WORKERS:-3}" --dist worksteal -m "not solo" tests/python
  pytest_rc=$?
  [ "$pytest_rc" -eq 0 ] && pytest_rc=$solo_rc
fi
set -e

step "clippy (all targets, warnings are errors)"
wait "$background" || true
cat "$logs/clippy.log"
clippy_rc=$(cat "$logs/clippy.rc" 2>/dev/null || echo 1)

step "fuzz smoke: every target for ${FUZZ_SMOKE_SECONDS:-10} s (scripts/fuzz-smoke.sh)"
fuzz_rc=0
if [ "$(cat "$logs/fuzz-build.rc" 2>/dev/null || echo 1)" != 0 ]; then
  echo "fuzz: the build failed:" >&2
  tail -40 "$logs/fuzz-build.log" >&2
  fuzz_rc=1
else
  bash scripts/fuzz-smoke.sh run || fuzz_rc=1
fi
trap - EXIT

failed=()
[ "$cargo_rc" -ne 0 ] && failed+=("cargo test daemon_sim:: (exit $cargo_rc)")
[ "$clippy_rc" != 0 ] && failed+=("clippy (exit $clippy_rc)")
# pytest exits 5 when it collected no tests: that is a failure of this suite, not a pass.
[ "$pytest_rc" -ne 0 ] && failed+=("pytest (exit $pytest_rc)")
[ "$fuzz_rc" -ne 0 ] && failed+=("fuzz smoke")
if [ "${#failed[@]}" -gt 0 ]; then
  printf '\nFAILED: %s\n' "${failed[*]}" >&2
  exit 1
fi
printf '\nall tests passed\n'
