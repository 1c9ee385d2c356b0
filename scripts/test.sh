#!/usr/bin/env bash
# Runs every test of hyperpatrol from a clean checkout: formatting, lints, Rust unit/property/
# integration tests, and the Python (pymavlink + MAVSDK) tests against the built binaries.
# It sets up what it needs itself (the Python venv in .venv, cargo-fuzz in .tools).
#
# The order is chosen for the 2-core machine CI runs on. Compiling is CPU-bound; the flights
# of the integration tests and of pytest are paced by the wall clock (eight pytest flights at
# once: about 0.9 of one core, their processes included) but stall when the host does: at
# 5-10x a stall of a tenth of a second is a simulated second without setpoints or heartbeats.
# So the one build the tests need comes first (clippy lints during it), then the CPU-bound
# Rust tests, then every flight at once: pytest's, several at a time, and the daemon's fleet
# flights (daemon_sim::) beside them. The fuzz targets' build runs beside all of it in the
# idle scheduling class (it gets only the CPU no one else wants), and their smoke run once
# the flights have begun. Each step's line gives the minutes:seconds since the start.
#
#   PYTEST_WORKERS (default 8): tests pytest runs at a time; 0 = one at a time. Measured on
#   the 2-core machine with daemon_sim:: and the fuzz job beside it: 8 at a time 2 min 43 s.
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

# The fuzz targets are their own workspace (fuzz/target), not linted: built with plain rustc
# at the idle scheduling class (SCHED_IDLE: CPU time no other task wants), beside what follows,
# and run once the flights have begun (below), when most of the two cores are free. The build
# alone takes 128 s of wall time and 222 s of CPU; waiting for it after the Rust tests cost
# 1.5-2 min of every suite.
idle=(nice -n 19)
chrt --idle 0 true 2>/dev/null && idle=(chrt --idle 0)
step "the fuzz targets' build, beside what follows (scripts/fuzz-smoke.sh build, ${idle[*]})"
rm -f "$logs/fuzz-build.rc" "$logs/fuzz-run.rc" "$logs/flights.started"
# In a process group of its own (job control on while it starts), so that if this script ends
# early (a failed build) the whole fuzz job, cargo and every rustc under it, ends with it.
# Not a session of its own (setsid): with the kernel's autogroups each session gets an equal
# share of the CPU whatever its priority, and the fuzz build then took half of it (the test
# build 11 min instead of 6). The smoke run waits for the flights: beside the CPU-bound build
# and Rust tests an idle-class target could starve for longer than libFuzzer's hang timeout.
set -m
env -u RUSTC_WORKSPACE_WRAPPER -u CLIPPY_ARGS "${idle[@]}" bash -c '
  bash scripts/fuzz-smoke.sh build >"$1" 2>&1; rc=$?; echo $rc >"$2"
  [ "$rc" = 0 ] || exit 0
  until [ -e "$3" ]; do sleep 1; done
  bash scripts/fuzz-smoke.sh run >"$4" 2>&1; echo $? >"$5"' _ \
  "$logs/fuzz-build.log" "$logs/fuzz-build.rc" "$logs/flights.started" \
  "$logs/fuzz-run.log" "$logs/fuzz-run.rc" &
fuzz_job=$!
set +m
trap 'kill -- -"$fuzz_job" 2>/dev/null || true' EXIT

step "build: binaries, tests, benches; clippy's lints on every target, warnings are errors"
cargo test --workspace --all-targets --locked --no-run

# The Rust tests first, but for the daemon's flights against the simulator (daemon_sim::):
# their unit and property tests are CPU-bound, and beside the flights they would stall them.
step "cargo test (unit, property, integration; the flights of daemon_sim:: come later)"
cargo test --workspace --locked -- --skip daemon_sim::

# Set up for pytest: downloads and installs, little CPU.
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

# The flights last: paced by the wall clock, they leave most of the CPU idle. pytest's, several
# at a time (the longest first: conftest.py), and beside them the daemon's fleet flights of
# daemon_sim:: (two at a time, cargo's test threads) and the fuzz smoke run at the idle class.
# Measured on the 2-core machine: pytest 8 at a time with all of that beside it, 163 s, every
# test passing (4 at a time alone: 310 s; then daemon_sim:: alone after it: 120 s more).
# At 10x a 100 ms scheduling stall is a simulated second, so no compile runs at normal
# priority beside them: only the fuzz build, if it has not finished yet, at the idle class.
export HYPERPATROL_BIN_DIR="$PWD/target/debug"
# Screenshots the browser tests take are kept here.
export HP_ARTIFACTS="$PWD/$logs/artifacts"
pytest=(.venv/bin/python -m pytest -q)
set +e
step "pytest tests/python -m solo (the tests that need the CPU to themselves, alone)"
"${pytest[@]}" -m solo tests/python
solo_rc=$?
touch "$logs/flights.started"
step "cargo test daemon_sim:: (three-vehicle fleets; log in $logs/daemon_sim.log), beside pytest"
# --workspace, as the build: with -p hyperpatrol alone cargo resolves the shared crates'
# features without the other members' (crates/microbench's criterion) and compiles them again.
cargo test --workspace --locked --test integration daemon_sim:: >"$logs/daemon_sim.log" 2>&1 &
daemon_sim=$!
workers=${PYTEST_WORKERS:-8}
if [ "$workers" = 0 ]; then
  step "pytest tests/python (one at a time)"
  "${pytest[@]}" --durations=15 -m "not solo" tests/python
else
  step "pytest tests/python ($workers at a time)"
  "${pytest[@]}" --durations=15 -n "$workers" --dist load -m "not solo" tests/python
fi
pytest_rc=$?
[ "$pytest_rc" -eq 0 ] && pytest_rc=$solo_rc
step "cargo test daemon_sim:: (its result)"
wait "$daemon_sim"
cargo_rc=$?
grep -E '^test |^test result|panicked|FAILED' "$logs/daemon_sim.log"
[ "$cargo_rc" -ne 0 ] && tail -60 "$logs/daemon_sim.log"

step "fuzz smoke: every target for ${FUZZ_SMOKE_SECONDS:-10} s (scripts/fuzz-smoke.sh)"
wait "$fuzz_job"
trap - EXIT
fuzz_rc=0
if [ "$(cat "$logs/fuzz-build.rc" 2>/dev/null || echo 1)" != 0 ]; then
  echo "fuzz: the build failed:" >&2
  tail -40 "$logs/fuzz-build.log" >&2
  fuzz_rc=1
else
  cat "$logs/fuzz-run.log"
  [ "$(cat "$logs/fuzz-run.rc" 2>/dev/null || echo 1)" = 0 ] || fuzz_rc=1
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
