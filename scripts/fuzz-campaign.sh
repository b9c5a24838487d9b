#!/usr/bin/env bash
# The long fuzz campaign (outside CI, which runs scripts/fuzz.sh 10): every libFuzzer target of
# tests/fuzz/ for RUNS executions (default 10^7), at the lowest CPU priority so the machine stays
# usable, in two lanes (one per core) whose work is about even at this machine's exec/s. The
# figures (executions, exec/s, coverage, time per target) go into docs/safety.md; any crash input
# is kept in build-asan/crashes/ for tests/fuzz/crashes/ (see scripts/fuzz.sh).
#   scripts/fuzz-campaign.sh [RUNS]      (about 3 h on 2 idle cores for 10^7, most of it
#                                         fuzz_tune_plan and fuzz_config_text; logs:
#                                         build-asan/<target>.log, build-asan/lane-*.log)
# A slow input is called a hang only after 120 s: at nice 19 on a busy machine a 0.3 s input has
# taken 14 s of wall-clock time.
set -euo pipefail
cd "$(dirname "$0")/.."
runs="${1:-10000000}"
build="${FUZZ_BUILD_DIR:-build-asan}"
start=$(date +%s)
FUZZ_RUNS=1 FUZZ_TARGETS=tune scripts/fuzz.sh 0 >/dev/null  # builds every target, runs one input
lane() {
  FUZZ_NO_BUILD=1 FUZZ_TIMEOUT=120 FUZZ_TARGETS="$1" FUZZ_RUNS="$runs" nice -n 19 scripts/fuzz.sh 0 \
    >"$build/lane-$2.log" 2>&1
}
lane "tune specs dronecan" a & a=$!
lane "config candump" b & b=$!
status=0
wait "$a" || status=1
wait "$b" || status=1
cat "$build/lane-a.log" "$build/lane-b.log"
echo "fuzz-campaign: $(( $(date +%s) - start )) s in all"
exit "$status"
