#!/usr/bin/env bash
# End-to-end streaming benchmark (SPEC §7): CPU per setpoint and setpoint-interval jitter of
# `hyperpatrol run` streaming N vehicles at 50 Hz to a fake ArduPilot fleet on one UDP port,
# compared in the same run with a plain pymavlink loop streaming the same setpoints.
#
#   bench/stream/run.sh [N ...]          # default: 100
#
# Environment: RATE (50 Hz), WINDOW (20 s measured), WARMUP (8 s after every vehicle's first
# setpoint, for the daemon: transit and Patrol), OUT (target/stream-bench), LOG_DIR=1 to also
# run the daemon with --log-dir (recording every setpoint row and the tlog), HYPERPATROL_BIN
# (a prebuilt hyperpatrol to measure instead of building this checkout's), NICE (e.g. -10:
# run the receiver and both senders at that nice level, to shield them from other load),
# TASKSET (a CPU list, e.g. 1: pin the receiver and both senders to those cores), WEB_PAGES
# (e.g. "1 10": the daemon also with --web and that many pages reading its live feed).
# Everything is on 127.0.0.1 with OS-chosen ports, and every wait is bounded.
set -euo pipefail
cd "$(dirname "$0")/../.."

RATE=${RATE:-50}
WINDOW=${WINDOW:-20}
WARMUP=${WARMUP:-8}
OUT=${OUT:-target/stream-bench}
if [ "$#" -gt 0 ]; then VEHICLES=("$@"); else VEHICLES=(100); fi
CLK_TCK=$(getconf CLK_TCK)
HP=${HYPERPATROL_BIN:-target/release/hyperpatrol}
RECV=target/stream-receiver/release/stream-receiver
PY=.venv/bin/python
# The senders' own system id: above every vehicle's (1..N, up to 250).
SYSID=254
PRIO=()
if [ -n "${NICE:-}" ]; then PRIO=(nice -n "$NICE"); fi
if [ -n "${TASKSET:-}" ]; then PRIO+=(taskset -c "$TASKSET"); fi

step() { printf '\n==> %s\n' "$*" >&2; }

step "build (release): hyperpatrol and the fake autopilot"
if [ -z "${HYPERPATROL_BIN:-}" ]; then
  cargo build --release --locked -p hyperpatrol --bin hyperpatrol
fi
CARGO_TARGET_DIR=target/stream-receiver \
  cargo build --release --offline --manifest-path bench/stream/receiver/Cargo.toml

step "python venv (pymavlink)"
if [ ! -x "$PY" ]; then
  python3 -m venv .venv
fi
"$PY" -m pip install --quiet --disable-pip-version-check -r tests/python/requirements.txt

mkdir -p "$OUT"
RESULTS="$OUT/results.jsonl"
: >"$RESULTS"

# Background processes of the current phase, ended on exit whatever happens.
PIDS=()
cleanup() {
  for p in "${PIDS[@]}"; do
    kill "$p" 2>/dev/null || true
  done
}
trap cleanup EXIT

# wait_port FILE: the port from the receiver's first line ("listening 127.0.0.1:PORT").
wait_port() {
  local f=$1 i
  for i in $(seq 1 100); do
    if [ -s "$f" ] && head -n1 "$f" | grep -q '^listening '; then
      head -n1 "$f" | sed 's/.*://'
      return 0
    fi
    sleep 0.1
  done
  echo "receiver did not start (see $f)" >&2
  return 1
}

# stop PID: SIGTERM, up to 10 s for a clean exit, then SIGKILL.
stop() {
  local p=$1 i
  kill -TERM "$p" 2>/dev/null || return 0
  for i in $(seq 1 100); do
    kill -0 "$p" 2>/dev/null || { wait "$p" 2>/dev/null || true; return 0; }
    sleep 0.1
  done
  kill -KILL "$p" 2>/dev/null || true
  wait "$p" 2>/dev/null || true
}

# phase LABEL N WARMUP RECEIVER_FLAGS -- SENDER_CMD...: one measurement; the sender's pid is
# the one measured. Appends the receiver's JSON line to $RESULTS.
phase() {
  local label=$1 n=$2 warm=$3 rflags=$4
  shift 5
  local dir="$OUT/$label"
  mkdir -p "$dir"
  local timeout=$((WINDOW + 120))
  step "$label: $n vehicles at $RATE Hz (warm-up ${warm} s, window ${WINDOW} s)"
  # shellcheck disable=SC2086
  "${PRIO[@]}" "$RECV" --vehicles "$n" --rate-hz "$RATE" --warmup "$warm" --window "$WINDOW" \
    --homes "$OUT/homes-$n.json" \
    --timeout "$timeout" --pid-file "$dir/sender.pid" --clk-tck "$CLK_TCK" \
    --label "$label" $rflags >"$dir/receiver.out" 2>"$dir/receiver.err" &
  local rpid=$!
  PIDS+=("$rpid")
  local port
  port=$(wait_port "$dir/receiver.out")
  local cmd=()
  for a in "$@"; do cmd+=("${a//@PORT@/$port}"); done
  echo "    ${cmd[*]}" >&2
  # nice and taskset exec the command: $! is the sender's own pid.
  "${PRIO[@]}" "${cmd[@]}" >"$dir/sender.out" 2>"$dir/sender.err" &
  local spid=$!
  PIDS+=("$spid")
  echo "$spid" >"$dir/sender.pid"
  # Until the receiver reports (bounded by its --timeout), or the sender dies first.
  while kill -0 "$rpid" 2>/dev/null && kill -0 "$spid" 2>/dev/null; do
    sleep 0.2
  done
  stop "$rpid"
  local rc=0
  wait "$rpid" || rc=$?
  stop "$spid"
  if [ "$rc" -ne 0 ]; then
    echo "$label: receiver failed (rc $rc); see $dir/" >&2
    tail -n 5 "$dir/receiver.err" "$dir/sender.err" >&2 || true
    return 1
  fi
  local line fleet
  line=$(tail -n1 "$dir/receiver.out")
  # The daemon's guard counts, from its log line at exit ("fleet loop ... guard_pairs=").
  fleet=$(grep -ho 'fleet loop.*' "$dir/sender.err" "$dir/sender.out" 2>/dev/null | tail -n1 || true)
  if [ -n "$fleet" ]; then
    line=$("$PY" bench/stream/report.py --guard "$n" "$line" "$fleet") || return 1
  fi
  echo "$line" >>"$RESULTS"
  echo "$line" >&2
}

for n in "${VEHICLES[@]}"; do
  m="$OUT/mission-$n.toml"
  homes="$OUT/homes-$n.json"
  step "mission: $n vehicles"
  "$PY" bench/stream/gen_mission.py --hyperpatrol "$HP" --vehicles "$n" --rate "$RATE" \
    --out "$m" --homes-out "$homes"

  phase "daemon-$n" "$n" "$WARMUP" "" -- \
    "$HP" run "$m" --link "udpout:127.0.0.1:@PORT@" --autostart --sysid "$SYSID"

  # The same link with `,pack`: the frames of one wake-up several to a datagram.
  phase "daemon-pack-$n" "$n" "$WARMUP" "" -- \
    "$HP" run "$m" --link "udpout:127.0.0.1:@PORT@,pack" --autostart --sysid "$SYSID"

  # WEB_PAGES="1 10": the daemon again with --web and that many pages reading its live
  # feed (plus one stuck page that never reads), to measure what watching costs it.
  for pages in ${WEB_PAGES:-}; do
    wport=$("$PY" -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
    "$PY" bench/stream/web_pages.py --url "http://127.0.0.1:$wport" --pages "$pages" --stuck 1 \
      --duration "$((WARMUP + WINDOW + 15))" >"$OUT/web-pages-$pages-$n.json" &
    pages_pid=$!
    PIDS+=("$pages_pid")
    phase "daemon-web$pages-$n" "$n" "$WARMUP" "" -- \
      "$HP" run "$m" --link "udpout:127.0.0.1:@PORT@" --autostart --sysid "$SYSID" \
      --web "127.0.0.1:$wport"
    wait "$pages_pid" 2>/dev/null || true
    echo "    pages: $(cat "$OUT/web-pages-$pages-$n.json")" >&2
  done

  if [ "${LOG_DIR:-0}" = 1 ]; then
    rm -rf "$OUT/logs-$n"
    phase "daemon-logdir-$n" "$n" "$WARMUP" "" -- \
      "$HP" run "$m" --link "udpout:127.0.0.1:@PORT@" --autostart --sysid "$SYSID" \
      --log-dir "$OUT/logs-$n"
  fi

  plan_s=$((WINDOW + 20))
  "$HP" plan "$m" --rate "$RATE" --duration "$plan_s" --format csv --out "$OUT/plan-$n.csv"
  phase "pymavlink-$n" "$n" 2 "--passive" -- \
    "$PY" bench/stream/pymav_stream.py --port @PORT@ --vehicles "$n" --rate "$RATE" \
    --plan-csv "$OUT/plan-$n.csv" --homes "$homes" --duration "$((WINDOW + 15))" \
    --sysid "$SYSID"
done

step "results ($RESULTS)"
"$PY" bench/stream/report.py "$RESULTS"
