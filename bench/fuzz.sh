#!/usr/bin/env bash
# Runs every cargo-fuzz target (or the ones named) for SECONDS each, one after the other, at
# nice 19, and prints per target: executions, libFuzzer's coverage (cov:, ft:) and whether it
# found a crash. Logs go to fuzz/logs/TARGET.log (fuzz/logs/SANITIZER/ with a sanitizer), new
# inputs to fuzz/corpus/TARGET (not checked in), crashes to fuzz/artifacts/TARGET/.
#
#   bench/fuzz.sh 600                  # every target, 10 min each
#   bench/fuzz.sh 60 mavio_stream      # one target
#   FUZZ_SANITIZER=address RUSTC_BOOTSTRAP=1 bench/fuzz.sh 600   # with AddressSanitizer
#   FUZZ_RUNS=10000000 bench/fuzz.sh 7200 mission   # stop at 10 M executions (or 2 h)
#   FUZZ_TIMEOUT=120 bench/fuzz.sh 3600 router        # one input may take 120 s (default 10;
#                                                    # raise it beside other load: it is wall time)
#
# Needs cargo-fuzz (`cargo install cargo-fuzz`). Without a sanitizer (the default) it builds on
# the stable toolchain; AddressSanitizer needs RUSTC_BOOTSTRAP=1 (or nightly).
set -euo pipefail
cd "$(dirname "$0")/.."
secs=${1:?usage: bench/fuzz.sh SECONDS [TARGET...]}
shift
sanitizer=${FUZZ_SANITIZER:-none}
runs=()
[ -n "${FUZZ_RUNS:-}" ] && runs=(-runs="$FUZZ_RUNS")
if [ $# -gt 0 ]; then
  targets=("$@")
else
  mapfile -t targets < <(cargo fuzz list)
fi
# A sanitizer build goes to its own target and log directories, so it replaces neither the
# plain build nor the logs of a plain run.
dir=()
logs=fuzz/logs
if [ "$sanitizer" != none ]; then
  dir=(--target-dir "fuzz/target/$sanitizer")
  logs="fuzz/logs/$sanitizer"
fi
mkdir -p "$logs"
nice -n 19 cargo fuzz build -s "$sanitizer" -a "${dir[@]}" >/dev/null
printf '%-16s %12s %8s %8s %s\n' target executions cov ft result
for t in "${targets[@]}"; do
  mkdir -p "fuzz/corpus/$t" "fuzz/seeds/$t"
  set +e
  nice -n 19 cargo fuzz run -s "$sanitizer" -a "${dir[@]}" "$t" "fuzz/corpus/$t" "fuzz/seeds/$t" -- \
    -max_total_time="$secs" -timeout="${FUZZ_TIMEOUT:-10}" -rss_limit_mb=2048 -print_final_stats=1 "${runs[@]}" \
    >"$logs/$t.log" 2>&1
  rc=$?
  set -e
  execs=$(grep -o 'stat::number_of_executed_units: [0-9]*' "$logs/$t.log" | awk '{print $2}' | tail -1)
  last=$(grep -E '#[0-9]+.*cov: [0-9]+' "$logs/$t.log" | tail -1)
  cov=$(sed -n 's/.*cov: \([0-9]*\).*/\1/p' <<<"$last")
  ft=$(sed -n 's/.*ft: \([0-9]*\).*/\1/p' <<<"$last")
  result=ok
  [ "$rc" -ne 0 ] && result="CRASH (exit $rc, see $logs/$t.log)"
  printf '%-16s %12s %8s %8s %s\n' "$t" "${execs:-?}" "${cov:-?}" "${ft:-?}" "$result"
done
