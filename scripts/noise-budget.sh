#!/usr/bin/env bash
# Where the quiet-hold command noise comes from (issue 30): for every controller row of
# docs/results.json (plus a LADRC row, and the ADRC-EMC rows with the angle aiding), the quiet
# hold with every emulated noise source on, each one off in turn, each one alone and all off,
# over the seeds; rewrites the generated part of docs/design.md's section "Where the quiet-hold
# command noise comes from" (between its noise-budget markers).
#
#   scripts/noise-budget.sh [BUILD_DIR]      (default: build; about 3 min on 2 cores)
#   SEEDS=1,2,3 JOBS=2 DURATION=30 scripts/noise-budget.sh /work/build-perf
#
# Needs a built axisbench and python3 (its standard library only). Not part of CI: minutes of
# simulation; tests/docs/test_doc_commands.cpp lists it as a campaign.
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/campaign-args.sh"
campaign_args noise-budget nodoc "$@"

start=$(date +%s)
nice python3 "$repo/tools/noise_budget.py" --axisbench "$axisbench" --docs "$repo/docs" \
  --seeds "${SEEDS:-1,2,3}" --jobs "${JOBS:-2}" --duration "${DURATION:-30}"
echo "noise-budget: wrote $repo/docs/design.md's noise budget in $(( $(date +%s) - start )) s"
