#!/usr/bin/env bash
# The CI smoke form of the fuzzing (issue 10), run by scripts/test.sh: every cargo-fuzz target
# built on the stable toolchain as `cargo fuzz build -s none -a` builds them (libFuzzer
# coverage, debug assertions and overflow checks, no sanitizer) and run for FUZZ_SMOKE_SECONDS (default 10) from the checked-in seeds, as many at
# a time as there are cores. Fails if a target does not build, crashes, or hangs on one input
# for 60 s (the long runs, bench/fuzz.sh, use 10 s; a smoke run may share the machine). The
# long runs and their numbers: bench/fuzz.sh, BENCHMARKS.md "Robustness".
#
#   scripts/fuzz-smoke.sh          # build, then run
#   scripts/fuzz-smoke.sh build    # only build (scripts/test.sh starts this early)
#   scripts/fuzz-smoke.sh run      # only run (after a build)
#
# It needs no cargo-fuzz: it builds the targets as `cargo fuzz build` does (see build()).
set -euo pipefail
cd "$(dirname "$0")/.."
mode=${1:-all}
secs=${FUZZ_SMOKE_SECONDS:-10}

# What `cargo fuzz build -s none -a` of cargo-fuzz 0.13.2 runs (its src/project.rs: libFuzzer's
# coverage and comparison tracing, no branch folding, `--cfg fuzzing`, debug assertions, one
# codegen unit, dead code stripped, `--target` so that build scripts and proc macros are not
# instrumented), with plain cargo: installing
# cargo-fuzz compiled it from source on every clean clone (2-3 min of the 2-core runner's CPU).
# Optimised less than the long runs (opt-level 1, no debug info: 232 s and 369 s of CPU for the
# build on the 2-core machine, against 283 s and 445 s at the release profile's 3); the 10 s
# runs then execute 2-4x fewer inputs, still 13 000 to 520 000 per target.
build() {
  local host flags
  host=$(rustc -vV | sed -n 's/^host: //p')
  flags="-Cpasses=sancov-module -Cllvm-args=-sanitizer-coverage-level=4"
  flags+=" -Cllvm-args=-sanitizer-coverage-inline-8bit-counters"
  flags+=" -Cllvm-args=-sanitizer-coverage-pc-table -Cllvm-args=-sanitizer-coverage-trace-compares"
  flags+=" -Cllvm-args=-simplifycfg-branch-fold-threshold=0 --cfg fuzzing"
  flags+=" -Cdebug-assertions -Ccodegen-units=1"
  case $host in *-linux-*) flags+=" -Cllvm-args=-sanitizer-coverage-stack-depth" ;; esac
  RUSTFLAGS="$flags" CARGO_PROFILE_RELEASE_OPT_LEVEL=1 CARGO_PROFILE_RELEASE_DEBUG=0 \
    cargo build --manifest-path fuzz/Cargo.toml --target "$host" --release --locked --bins
}

# The fuzz targets: the [[bin]]s of fuzz/Cargo.toml.
targets() {
  sed -n '/^\[\[bin\]\]/,/^name/s/^name = "\(.*\)"$/\1/p' fuzz/Cargo.toml
}

# One target: its log in $work/log; prints one line, returns non-zero on a failure.
run_one() {
  local t=$1 work
  work=$(mktemp -d)
  mkdir -p "fuzz/seeds/$t"
  # The binary the build made, run directly (as `cargo fuzz run` would after building).
  if "$bin_dir/$t" "$work" "fuzz/seeds/$t" -max_total_time="$secs" -timeout=60 \
    -rss_limit_mb=2048 -print_final_stats=1 >"$work/log" 2>&1; then
    local n
    n=$(grep -o 'stat::number_of_executed_units: [0-9]*' "$work/log" | awk '{print $2}')
    echo "fuzz $t: ok, ${n:-?} executions in ${secs} s"
    rm -rf "$work"
  else
    echo "fuzz $t: FAILED (log below)"
    tail -40 "$work/log"
    rm -rf "$work"
    return 1
  fi
}

# Every target, as many at a time as there are cores, each into its own file; then the files
# in order, so the lines of two targets do not interleave.
run() {
  local host status=0 t
  host=$(rustc -vV | sed -n 's/^host: //p')
  export bin_dir="fuzz/target/$host/release" secs
  export -f run_one
  targets | xargs -P "$(nproc)" -I{} bash -c 'run_one "$1" >"fuzz/target/smoke-$1.txt" 2>&1' _ {} ||
    status=1
  for t in $(targets); do
    cat "fuzz/target/smoke-$t.txt"
  done
  return $status
}

case $mode in
  build) build ;;
  run) run ;;
  all) build && run ;;
  *)
    echo "usage: scripts/fuzz-smoke.sh [build|run]" >&2
    exit 2
    ;;
esac
