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

step "python venv (pymavlink, mavsdk, pytest)"
if [ ! -x .venv/bin/python ]; then
  python3 -m venv .venv
fi
.venv/bin/python -m pip install --quiet --disable-pip-version-check -r tests/python/requirements.txt

step "pytest tests/python"
export HYPERPATROL_BIN_DIR="$PWD/target/debug"
set +e
.venv/bin/python -m pytest -q tests/python
rc=$?
set -e
# pytest exits 5 when it collected no tests: that is a failure of this suite, not a pass.
exit $rc
