#!/usr/bin/env bash
# The main job: build, run a simulated bench session against the emulated rig, plot it and
# print its summary.   scripts/demo.sh [extra axisbench simulate options]
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh release
out="logs/$(date +%Y%m%d-%H%M%S)-demo"
build/bench/axisbench simulate --profile "square:low=0,high=0.1,period=4" --duration 20 \
  --out "$out" "$@"
/usr/bin/python3 scripts/plot_session.py "$out"
echo "session folder: $out"
