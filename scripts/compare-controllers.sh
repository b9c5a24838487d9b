#!/usr/bin/env bash
# ADRC-EMC (Table 1 and tuned, paper and exact internal model) against the cascade PID and the
# linear ADRC on the emulated rig: every tuned row by `axisbench tune --search`
# with the same budget, cost and minimum margins (gain margin >= 2, phase margin >= 35 deg), then
# every scenario with the same rig, limits and seeds; regenerates docs/results.md,
# docs/results.json and docs/figures/compare_*.png, tuning_search.png, robustness_sweep.png and
# fronts.png (every search runs with --front: each row's front of peak against quiet-hold
# command std on one axes; results.md says, point by point, where one front beats another).
#
#   scripts/compare-controllers.sh [BUILD_DIR]      (default: build; about 5 min on 2 cores)
#   SEEDS=1,2,3 JOBS=2 BUDGET=300 scripts/compare-controllers.sh /work/build-perf
#
# Needs a built axisbench (scripts/setup.sh or cmake) and Debian's python3-matplotlib and
# python3-numpy (installed here when missing). Not part of CI: slow and machine-dependent.
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/campaign-args.sh"
campaign_args compare-controllers nodoc "$@"

py=/usr/bin/python3
"$repo/scripts/install-packages.sh" python3-matplotlib python3-numpy

start=$(date +%s)
nice "$py" "$repo/tools/compare_controllers.py" --axisbench "$axisbench" --docs "$repo/docs" \
  --seeds "${SEEDS:-1,2,3}" --jobs "${JOBS:-2}" --budget "${BUDGET:-300}"
echo "compare-controllers: wrote $repo/docs/results.md, results.json and $repo/docs/figures/ in $(( $(date +%s) - start )) s"
