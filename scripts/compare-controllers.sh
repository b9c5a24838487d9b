#!/usr/bin/env bash
# ADRC-EMC (Table 1) against the fairly tuned cascade PID and linear ADRC on the emulated rig
# (issue 6): tunes the baselines, runs every scenario with the same rig, limits and seeds, and
# regenerates docs/results.md and docs/figures/compare_*.png, tuning_*.png.
#
#   scripts/compare-controllers.sh [BUILD_DIR]      (default: build; about 2-4 min on 2 cores)
#   SEEDS=1,2,3 JOBS=2 scripts/compare-controllers.sh /work/build-perf
#
# Needs a built axisbench (scripts/setup.sh or cmake) and Debian's python3-matplotlib and
# python3-numpy (installed here when missing). Not part of CI: slow and machine-dependent.
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${1:-$repo/build}"
build="$(cd "$build" && pwd)"
axisbench="$build/bench/axisbench"
[[ -x "$axisbench" ]] || { echo "compare-controllers: $axisbench not found; build first (scripts/setup.sh)" >&2; exit 2; }

py=/usr/bin/python3
"$repo/scripts/install-packages.sh" python3-matplotlib python3-numpy

start=$(date +%s)
nice "$py" "$repo/tools/compare_controllers.py" --axisbench "$axisbench" --docs "$repo/docs" \
  --seeds "${SEEDS:-1,2,3}" --jobs "${JOBS:-2}"
echo "compare-controllers: wrote $repo/docs/results.md and $repo/docs/figures/ in $(( $(date +%s) - start )) s"
