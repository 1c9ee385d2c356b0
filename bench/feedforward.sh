#!/usr/bin/env bash
# The adaptive feed-forward on the full tower patrol (tests/python/missions/tower3.toml,
# three vehicles, one bounce cycle, speedup 5): PX4 flavour on SIH's airframe at PX4's default
# gains with the feed-forward off (the PX4-SITL parity test) and on, and the ArduPilot flavour
# off and on in one test (one vehicle on the tower's climb, tests/python/missions/tower1.toml). Prints per-vehicle patrol RMS and max of the flight log's `err` (the
# distance from the plan's setpoint) and what was learnt; BENCHMARKS.md "Adaptive
# feed-forward" holds the figures.
#
#   bench/feedforward.sh            # once
#   RUNS=3 bench/feedforward.sh     # several times (the host's stalls move the figures)
#
# Debug build, as the pytest suite uses; Python venv of tests/python. About 5 min per run.
set -euo pipefail
cd "$(dirname "$0")/.."
RUNS=${RUNS:-1}
TARGET=${CARGO_TARGET_DIR:-$PWD/target}
cargo build --locked --workspace --bins >&2
PY=.venv/bin/python
if [ ! -x "$PY" ]; then
  python3 -m venv .venv
fi
"$PY" -m pip install --quiet --disable-pip-version-check -r tests/python/requirements.txt
for run in $(seq 1 "$RUNS"); do
  echo "== run $run of $RUNS"
  HYPERPATROL_BIN_DIR="$TARGET/debug" "$PY" -m pytest -q -s \
    -p no:cacheprovider --basetemp="$TARGET/bench-feedforward" \
    tests/python/test_daemon_px4_tracking.py tests/python/test_daemon_feedforward.py \
    | grep -E "vehicle [0-9]|fleet|passed|failed" || true
done
