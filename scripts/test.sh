#!/usr/bin/env bash
# Runs every test of hyperpatrol from a clean checkout: formatting, lints, Rust unit/property/
# integration tests, and the Python (pymavlink + MAVSDK) tests against the built binaries.
# It sets up what it needs itself (the Python venv in .venv).
set -euo pipefail
cd "$(dirname "$0")/.."

step() { printf '\n==> %s\n' "$*"; }

# A clean CI checkout gains nothing from incremental compilation, and pays for writing it.
if [ "${CI:-}" = true ]; then
  export CARGO_INCREMENTAL=0
fi

step "cargo fmt --check"
cargo fmt --all -- --check

step "cargo clippy (all targets, warnings are errors)"
cargo clippy --workspace --all-targets --locked -- -D warnings

step "build binaries"
cargo build --workspace --bins --locked

step "cargo test (unit, property, integration)"
cargo test --workspace --locked

# The fuzz targets (their own workspace, every dependency built again with coverage
# instrumentation) are built in the background at idle priority while pytest runs, which
# leaves most of the CPU idle (its flights are paced by the wall clock), and run after it.
# Started beside the cargo steps above instead, they took about 150 s longer in one measured
# run (idle priority yields the CPU, not the caches and memory bandwidth a compile needs).
step "fuzz smoke: build in the background (log: target/fuzz-build.log)"
idle=(nice -n 19)
if command -v chrt >/dev/null && chrt -i 0 true 2>/dev/null; then
  idle=(chrt -i 0)
fi
mkdir -p target
setsid -w "${idle[@]}" bash scripts/fuzz-smoke.sh build >target/fuzz-build.log 2>&1 &
fuzz_build=$!
trap 'kill -- -"$fuzz_build" 2>/dev/null || true' EXIT

step "python venv (pymavlink, mavsdk, pytest)"
if [ ! -x .venv/bin/python ]; then
  python3 -m venv .venv
fi
.venv/bin/python -m pip install --quiet --disable-pip-version-check -r tests/python/requirements.txt

step "pytest tests/python"
export HYPERPATROL_BIN_DIR="$PWD/target/debug"
set +e
.venv/bin/python -m pytest -q --durations=15 tests/python
rc=$?
set -e

step "fuzz smoke: every target for ${FUZZ_SMOKE_SECONDS:-10} s (scripts/fuzz-smoke.sh)"
if ! wait "$fuzz_build"; then
  echo "fuzz: the build failed:" >&2
  tail -40 target/fuzz-build.log >&2
  fuzz_rc=1
else
  bash scripts/fuzz-smoke.sh run && fuzz_rc=0 || fuzz_rc=1
fi
trap - EXIT
# pytest exits 5 when it collected no tests: that is a failure of this suite, not a pass.
[ "$rc" -ne 0 ] && exit "$rc"
exit "$fuzz_rc"
