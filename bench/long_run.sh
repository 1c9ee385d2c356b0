#!/usr/bin/env bash
# Long simulated patrol: RSS of `hyperpatrol run` and the size of its logs every 20 s, for
# WALL seconds (default 600) of wall time. BENCHMARKS.md "Robustness" / "Long run".
#
#   cargo build --workspace --bins && bench/long_run.sh [OUT_DIR]
#
# The three-vehicle fleet of tests/python/missions/ring3.toml as an endless patrol
# (`cycles = "endless"`, `max_duration` 8 h: every cycle planned in flight by the cycle search),
# the simulator at --speedup ${SPEEDUP:-50}. Prints the samples to OUT_DIR/rss.txt.
set -u
cd "$(dirname "$0")/.."
D=${1:-/tmp/hyperpatrol-long-run}
BIN=${HYPERPATROL_BIN_DIR:-target/debug}
mkdir -p "$D"; rm -rf "$D/logs" "$D/rss.txt"
sed 's|^waypoints = .*|cycles = "endless"\nmax_duration = 28800|' tests/python/missions/ring3.toml \
  >"$D/ring-8h.toml"
"$BIN/hyperpatrol-sim" --flavor ardupilot --vehicles 3 --no-default-links \
  --link tcpin:127.0.0.1:0 --control tcpin:127.0.0.1:0 --speedup "${SPEEDUP:-50}" \
  >"$D/sim.out" 2>"$D/sim.err" &
SIM=$!
for _ in $(seq 100); do grep -q '^ready' "$D/sim.out" && break; sleep 0.2; done
PORT=$(grep '^listening tcp' "$D/sim.out" | head -1 | awk '{print $3}')
CTRL=$(grep '^control tcp' "$D/sim.out" | head -1 | awk '{print $3}')
"$BIN/hyperpatrol" run "$D/ring-8h.toml" --link "tcpout:$PORT" --log-dir "$D/logs" \
  --autostart --exit-when-done >"$D/daemon.out" 2>"$D/daemon.err" &
HP=$!
start=$(date +%s)
sim_us() {
  python3 -c "import socket;s=socket.create_connection(('${CTRL%:*}',${CTRL#*:}));s.sendall(b'time\n');print(s.recv(200).decode().split('t_us=')[1].split()[0])" 2>/dev/null
}
while kill -0 $HP 2>/dev/null && [ $(($(date +%s) - start)) -lt "${WALL:-600}" ]; do
  echo "$(($(date +%s) - start)) sim_us=$(sim_us) rss_kb=$(ps -o rss= -p $HP)" \
    "tlog=$(stat -c %s "$D/logs/traffic.tlog" 2>/dev/null) csv=$(cat "$D"/logs/vehicle-*.csv 2>/dev/null | wc -c)" \
    | tee -a "$D/rss.txt"
  sleep 20
done
kill -INT $HP; wait $HP; echo "daemon exit $?" | tee -a "$D/rss.txt"
kill -INT $SIM; wait $SIM
