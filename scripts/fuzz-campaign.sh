#!/usr/bin/env bash
# The long fuzz campaign (outside CI, which runs scripts/fuzz.sh 10): every libFuzzer target of
# tests/fuzz/ for RUNS executions (default 10^7), at the lowest CPU priority so the machine stays
# usable. The figures (executions, exec/s, coverage, time per target) go into docs/safety.md;
# any crash input is kept in build-fuzz/crashes/ for tests/fuzz/crashes/ (see scripts/fuzz.sh).
#   scripts/fuzz-campaign.sh [RUNS]        (about 1-3 h on 2 cores for 10^7; log: build-fuzz/*.log)
set -euo pipefail
cd "$(dirname "$0")/.."
runs="${1:-10000000}"
start=$(date +%s)
FUZZ_RUNS="$runs" nice -n 19 scripts/fuzz.sh 0
echo "fuzz-campaign: $(( $(date +%s) - start )) s in all"
