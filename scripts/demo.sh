#!/usr/bin/env bash
# The main job: install and build, run a 20 s square-wave bench session in real time against
# the built-in emulator (DroneCAN over the in-process bus; the default rig is the emulated
# AP_Periph IMU and ESC boards: allocation takes the first ~3 s of the session's pre-arm
# checks), then plot it and print its summary.
#   scripts/demo.sh [extra axisbench run options]
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh release
out="logs/$(date +%Y%m%d-%H%M%S)-demo"
status=0
# --rt: SCHED_FIFO and mlockall where allowed (said plainly when refused); on a loaded machine
# plain scheduling can stall the emulator long enough for the IMU-silence monitor to abort.
build/bench/axisbench run --profile "square:low=0,high=0.1,period=4" --duration 20 --rt \
  --out "$out" "$@" || status=$?
# `run` wrote its report (report.md, tracking.png, disturbance.png, command.png, lateness.png).
sed -n '1,/## Steps/p' "$out/report.md" | head -n -1
echo "session folder: $out (report: $out/report.md, plot: $out/tracking.png; exit status $status)"
exit "$status"
