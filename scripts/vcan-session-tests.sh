#!/bin/sh
# CAN session tests, run on a host with vcan0 (directly, or inside the qemu VM by
# scripts/vcan-tests.sh): plant-emulator on vcan0 and `axisbench run` against it, once armed
# (20 s square wave) and once without --arm (a dry run). The results are checked afterwards by
# build/tests/test_vcan_results. POSIX sh (busybox in the VM).
#   vcan-session-tests.sh [RESULTS_DIR] [CONFIG]
set -e
out="${1:-/tmp/vcan-results}"
config="${2:-/data/vm-session.toml}"
mkdir -p "$out"
run_against_emulator() {
  name="$1"
  shift
  # Both ask for SCHED_FIFO (the bench above the emulator): under emulation the VM has more
  # busy threads than vCPUs, and plain scheduling stalls the loop for up to ~10 ms.
  plant-emulator --can vcan0 --config "$config" --truth "$out/$name-truth.csv" --quiet --rt &
  emulator=$!
  sleep 1
  status=0
  axisbench run --can vcan0 --config "$config" --out "$out/$name" --quiet --rt "$@" || status=$?
  kill -TERM "$emulator"
  wait "$emulator" || true
  echo "$status" > "$out/$name.status"
  echo "vcan-session-tests: $name exit status $status"
}
run_against_emulator armed --arm --duration 20 --profile square:low=0,high=0.1,period=4 \
  --set session.calibration_file="$out/none.json"
run_against_emulator dryrun --duration 6 --profile square:low=0,high=0.1,period=4 \
  --set session.calibration_file="$out/none.json"
# Fault matrix on vcan (issue 7, docs/safety.md): the emulator's IMU, then one ESC, goes silent
# 8 s after the emulator started (~7 s into the bench's session); the bench must abort and
# send zeros. Figures are read afterwards from each session's can.log (last RawIMU / Status of
# the silent node -> first all-zero RawCommand) and session.json.
run_fault_case() {
  name="$1"
  fault="$2"
  plant-emulator --can vcan0 --config "$config" --quiet --rt --fault "$fault" &
  emulator=$!
  sleep 1
  status=0
  axisbench run --can vcan0 --config "$config" --out "$out/$name" --quiet --rt --arm --duration 12 \
    --profile hold:value=0 --set session.calibration_file="$out/none.json" || status=$?
  kill -TERM "$emulator"
  wait "$emulator" || true
  echo "$status" > "$out/$name.status"
  echo "vcan-session-tests: $name exit status $status"
}
run_fault_case fault-imu-silence imu-silence@8
run_fault_case fault-esc-silence esc-silence:1@8
