#!/usr/bin/env bash
# The whole fault matrix (docs/faults.md): the short rows CI runs plus the long form (PX4 for
# every row where the flavour matters), printing each row's `ROW ...` figures.
#
#   cargo build --workspace --bins && scripts/fault-matrix.sh [PYTEST ARGS...]
set -euo pipefail
cd "$(dirname "$0")/.."
if [ ! -x .venv/bin/python ]; then
  python3 -m venv .venv
  .venv/bin/python -m pip install --quiet -r tests/python/requirements.txt
fi
export HYPERPATROL_BIN_DIR="${HYPERPATROL_BIN_DIR:-$PWD/target/debug}"
export HYPERPATROL_FAULT_LONG=1
# The simulator's fault unit tests and the timetable/reboot test first (fast).
cargo test -p hyperpatrol-sim --lib -- links::faults fleet::schedule
cargo test -p hyperpatrol-sim --test integration faults::
.venv/bin/python -m pytest -s -q tests/python/test_fault_matrix.py "$@" | tee /tmp/fault-matrix.log
grep '^ROW ' /tmp/fault-matrix.log || true
