#!/usr/bin/env bash
# CI smoke form of the fuzzing (issue 10): builds every cargo-fuzz target on the stable
# toolchain and runs each for FUZZ_SMOKE_SECONDS (default 10) from the checked-in seeds. Fails
# if a target crashes, hangs (10 s per input) or does not build. The long runs are
# bench/fuzz.sh; numbers in BENCHMARKS.md "Robustness".
set -euo pipefail
cd "$(dirname "$0")/.."
secs=${FUZZ_SMOKE_SECONDS:-10}
if ! command -v cargo-fuzz >/dev/null; then
  echo "cargo-fuzz missing: cargo install cargo-fuzz --locked" >&2
  exit 1
fi
cargo fuzz build -s none -a
status=0
for t in $(cargo fuzz list); do
  work=$(mktemp -d)
  mkdir -p "fuzz/seeds/$t"
  if cargo fuzz run -s none -a "$t" "$work" "fuzz/seeds/$t" -- \
    -max_total_time="$secs" -timeout=10 -rss_limit_mb=2048 >"$work/log" 2>&1; then
    echo "fuzz $t: ok ($(grep -oE '#[0-9]+' "$work/log" | tail -1 | tr -d '#') executions in ${secs}s)"
  else
    echo "fuzz $t: FAILED" >&2
    tail -40 "$work/log" >&2
    status=1
  fi
  rm -rf "$work"
done
exit $status
