#!/usr/bin/env bash
# The standard pymavlink flight (connect -> wait until ready: GPS fix and pre-arm, with the
# realistic ArduPilot boot of 24 simulated s -> GUIDED -> arm -> take off to 5 m -> 20 m north
# -> land -> disarmed) against hyperpatrol-sim (ArduPilot flavour, one vehicle, TCP) at each
# speedup; prints wall time, simulated time flown and the simulator's CPU per simulated second.
#
#   bench/sim_speedup.sh [SPEEDUP ...]     # default: 1 10 50 100 200 0 (0 = as fast as possible)
#
# PROFILE=release (default) or dev (opt-level 1; quicker to build). Uses the Python venv of
# tests/python. Everything is on 127.0.0.1 with OS-chosen ports.
set -euo pipefail
cd "$(dirname "$0")/.."
PROFILE=${PROFILE:-release}
case "$PROFILE" in
  release) cargo build --release --locked -p hyperpatrol-sim --bin hyperpatrol-sim >&2; DIR=release ;;
  dev) cargo build --locked -p hyperpatrol-sim --bin hyperpatrol-sim >&2; DIR=debug ;;
  *) echo "PROFILE must be release or dev" >&2; exit 2 ;;
esac
PY=.venv/bin/python
if [ ! -x "$PY" ]; then
  python3 -m venv .venv
fi
"$PY" -m pip install --quiet --disable-pip-version-check -r tests/python/requirements.txt
HYPERPATROL_BIN_DIR="$PWD/target/$DIR" RUST_LOG=warn "$PY" bench/sim_speedup.py "$@"
