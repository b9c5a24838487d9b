#!/usr/bin/env bash
# Builds the libFuzzer targets (tests/fuzz/) with clang, ASan and UBSan into build-asan/ and runs
# each for a bounded time, starting from its seed corpus (tests/fuzz/corpus/<target>/; the
# corpus grown by the run is kept in build-asan/corpus/<target>/, not in the repo).
#   scripts/fuzz.sh [SECONDS_PER_TARGET]       (default 20; 5 targets, so ~2 min + build)
#   FUZZ_RUNS=10000000 scripts/fuzz.sh 0       (a campaign: each target for that many executions,
#                                               no time limit; scripts/fuzz-campaign.sh)
# A crash leaves its reproducer in build-asan/crashes/<target>-crash-*: copy it to
# tests/fuzz/crashes/<corpus-name>-<what> and the replay test (test_fuzz_replay) runs it in the
# normal suite. Exit status: 0 when no target crashed, 1 otherwise (2: build failed).
# Environment: FUZZ_JOBS (build parallelism, default 2), FUZZ_BUILD_DIR (default build-asan: the
# asan preset's folder), FUZZ_TARGETS (corpus names to run, e.g. "config tune"; default all), FUZZ_TIMEOUT (seconds one
# input may take before libFuzzer calls it a hang, default 10), FUZZ_NO_BUILD=1 (run what is built).
set -euo pipefail
cd "$(dirname "$0")/.."
seconds="${1:-20}"
runs="${FUZZ_RUNS:-}"
if [ -n "$runs" ]; then
  [[ $runs =~ ^[0-9]+$ && $runs -gt 0 ]] || { echo "fuzz: FUZZ_RUNS must be a positive integer" >&2; exit 2; }
  [[ $seconds =~ ^[0-9]+$ ]] || { echo "fuzz: SECONDS must be an integer (0: no time limit)" >&2; exit 2; }
else
  [[ $seconds =~ ^[0-9]+$ && $seconds -gt 0 ]] || { echo "fuzz: SECONDS must be a positive integer" >&2; exit 2; }
fi
# libFuzzer's bound: a time (-max_total_time), or with FUZZ_RUNS a count of executions (-runs).
bound=(-max_total_time="$seconds")
[ -n "$runs" ] && bound=(-runs="$runs" -max_total_time="$seconds")
build="${FUZZ_BUILD_DIR:-build-asan}"
jobs="${FUZZ_JOBS:-2}"
timeout="${FUZZ_TIMEOUT:-10}"
[[ $timeout =~ ^[0-9]+$ && $timeout -gt 0 ]] || { echo "fuzz: FUZZ_TIMEOUT must be a positive integer" >&2; exit 2; }

# name in the corpus : executable
targets=(dronecan:fuzz_dronecan_frames candump:fuzz_candump_log config:fuzz_config_text specs:fuzz_spec_parsers tune:fuzz_tune_plan)
exes=()  # every target is built, whichever run
for t in "${targets[@]}"; do exes+=("${t#*:}"); done
if [ -n "${FUZZ_TARGETS:-}" ]; then
  chosen=()
  for name in $FUZZ_TARGETS; do
    match=""
    for t in "${targets[@]}"; do [ "${t%%:*}" = "$name" ] && match=$t; done
    [ -n "$match" ] || { echo "fuzz: unknown target '$name' in FUZZ_TARGETS (dronecan candump config specs tune)" >&2; exit 2; }
    chosen+=("$match")
  done
  targets=("${chosen[@]}")
fi
if [ "${FUZZ_NO_BUILD:-0}" != 1 ]; then
  # libFuzzer ships in libclang-rt-*-dev on Debian. The asan preset (clang, ASan+UBSan, the
  # fuzz targets, warnings not errors: the gcc build keeps them honest) is the build the ASan
  # stage of .ci/run then completes and tests: one clang build serves both.
  scripts/install-packages.sh clang libclang-rt-dev ninja-build lld
  . scripts/build-dir.sh
  ninja_build_dir "$build"
  cmake --preset asan -B "$build" >/dev/null || exit 2
  nice cmake --build "$build" -j "$jobs" --target "${exes[@]}" || exit 2
fi

mkdir -p "$build/crashes"
status=0
for t in "${targets[@]}"; do
  name=${t%%:*} exe=${t#*:}
  corpus="$build/corpus/$name"
  mkdir -p "$corpus"
  dict=()
  [ -f "tests/fuzz/$name.dict" ] && dict=(-dict="tests/fuzz/$name.dict")
  if [ -n "$runs" ]; then echo "fuzz: $exe for $runs executions"; else echo "fuzz: $exe for $seconds s"; fi
  if ! "$build/tests/fuzz/$exe" "${bound[@]}" -max_len=4096 -timeout="$timeout" \
      -rss_limit_mb=2048 -print_final_stats=1 "${dict[@]}" \
      -artifact_prefix="$build/crashes/$name-" "$corpus" "tests/fuzz/corpus/$name" \
      >"$build/$name.log" 2>&1; then
    status=1
    echo "fuzz: $exe FAILED; reproducer(s):" >&2
    ls "$build/crashes/$name-"* >&2 || true
    grep -m 20 -E 'ERROR|invariant|SUMMARY|==[0-9]+==' "$build/$name.log" >&2 || true
  fi
  grep -E '^stat::number_of_executed_units|^stat::average_exec_per_sec|^stat::new_units_added|cov: ' "$build/$name.log" | tail -n 4 | sed "s/^/fuzz: $name: /"
done
if [ "$status" -eq 0 ]; then
  if [ -n "$runs" ]; then echo "fuzz: OK (${#targets[@]} targets x $runs executions, no crash)"
  else echo "fuzz: OK (${#targets[@]} targets x $seconds s, no crash)"; fi
fi
exit "$status"
