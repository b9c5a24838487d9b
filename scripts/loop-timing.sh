#!/usr/bin/env bash
# The real-time loop against the machine's floor (issues 6, 19), as paired, interleaved
# repetitions: for each period (1 ms and 20 ms) and each of LOOP_PAIRS rounds, cyclictest
# (rt-tests), then `axisbench run --rt` in two configurations, all at SCHED_FIFO 80 on the same
# CPU for the same time:
#   emulator  the built-in emulator (its thread SCHED_OTHER on the other CPUs, session.json
#             "threads" shows it) on the in-process bus: what the bench measures on this machine;
#   loopback  `--can loopback`: the bench alone on an in-process bus with no rig and no emulator
#             behind it (nothing answers, so the session is a dry run: no checks, no calibration,
#             the loop idles to the end sending a zero RawCommand every step and NodeStatus at
#             1 Hz, rows and frames recorded by the recorder thread). It is the bench's own floor
#             (the process a rig on SocketCAN would see: the loop and the recorder, no emulator),
#             minus the controller's arithmetic (~0.1 us a step, bench_core) and the decoding of
#             received frames (~0.2 us per RawIMU, bench_codec).
# The order of the two bench runs alternates from round to round (emulator first in odd rounds),
# so neither always follows cyclictest directly. Each pair's p99 ratio is that bench run's p99
# lateness over the same round's cyclictest p99; the report gives every pair, and the median
# and spread (min, max) over pairs.
#
#   scripts/loop-timing.sh [BUILD_DIR] [--doc FILE]    (default build; ~ pairs x 2 x 65 s)
#   LOOP_S=20 LOOP_PAIRS=5 LOOP_PERIODS="1000 20000" LOOP_TIMING_OUT=/tmp/lt scripts/loop-timing.sh
#
# Output: the Markdown section "Real-time loop against the machine's floor" on stdout (with
# --doc FILE, also spliced into FILE in place of that section: docs/performance.md); raw
# cyclictest logs, sessions, runs.tsv and loop_timing.json in $LOOP_TIMING_OUT (default: a new
# /tmp/axisbench-loop-timing.XXXX). Run it on a quiet machine: it prints the load average before
# each run. Not part of CI.
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="$repo/build"
doc=""
while [[ $# -gt 0 ]]; do
  case "$1" in
    --doc) doc="$2"; shift 2 ;;
    *) build="$(cd "$1" && pwd)"; shift ;;
  esac
done
axisbench="$build/bench/axisbench"
[[ -x "$axisbench" ]] || { echo "loop-timing: $axisbench not found; build first" >&2; exit 2; }
secs="${LOOP_S:-20}"
pairs="${LOOP_PAIRS:-5}"
periods="${LOOP_PERIODS:-1000 20000}"
out="${LOOP_TIMING_OUT:-$(mktemp -d /tmp/axisbench-loop-timing.XXXX)}"
mkdir -p "$out"
py=/usr/bin/python3
"$repo/scripts/install-packages.sh" rt-tests python3-numpy

cpu=$(( $(nproc) - 1 ))  # axisbench --rt pins to the last CPU by default; cyclictest -a the same
echo "loop-timing: CPU $cpu, SCHED_FIFO 80, ${secs} s per run, $pairs pairs per period, raw data in $out" >&2

# 1 ms needs more than control.step_s (the config refuses or the session aborts otherwise):
#  - imu.rate_hz: 1000 Hz RawIMU does not fit a 1 Mbit/s bus (7 frames, ~1.1 ms of wire time per
#    transfer: pre-arm refuses at ~100 Hz received); 500 Hz is the fastest whole multiple of
#    rig.plant_step_s (0.5 ms) that fits with margin;
#  - safety.still_rate_limit_rad_s: the gyro-noise spread during calibration grows with the rate
#    (0.044 rad/s at 500 Hz against the 0.04 limit);
#  - nothing else: the ADRC-EMC eigenvalues are bandwidths (control.*_bandwidth, rad/s: Table 1's
#    at 20 ms, the same continuous-time loop at 1 ms), and the overrun and tx-failure budgets are
#    in seconds (safety.overrun_budget_s 0.1 s = 100 steps at 1 ms, safety.tx_failure_budget_s
#    0.06 s = 60 steps), the values this script once computed by hand.
set_1ms=(--set control.step_s=0.001 --set imu.rate_hz=500 --set safety.still_rate_limit_rad_s=0.08)
set_20ms=(--set control.step_s=0.02)

runs="$out/runs.tsv"
printf 'period_us\tround\tkind\tpath\tload1\tstarted\texit\n' >"$runs"
load1() { cut -d' ' -f1 /proc/loadavg; }
record() { printf '%s\t%s\t%s\t%s\t%s\t%s\t%s\n' "$@" >>"$runs"; }

bench_run() {  # period round kind
  local period=$1 round=$2 kind=$3 sess="$out/$3-${1}us-$2" rc=0 l started
  local extra=() target=()
  if [[ $period -eq 1000 ]]; then extra=("${set_1ms[@]}"); else extra=("${set_20ms[@]}"); fi
  [[ $kind == loopback ]] && target=(--can loopback)
  rm -rf "$sess"
  l=$(load1); started=$(date -u +%H:%M:%S)
  echo "loop-timing: ${period} us round $round: $kind (load $l)" >&2
  "$axisbench" run --rt "${target[@]}" --profile hold:value=0 --duration "$secs" --quiet --no-report \
    --out "$sess" "${extra[@]}" >"$sess.stdout" 2>"$sess.stderr" || rc=$?
  grep -- "--rt" "$sess.stderr" | sed "s/^/loop-timing:   /" >&2 || true
  [[ $rc -eq 0 ]] || { echo "loop-timing: $kind at ${period} us exited $rc:" >&2; grep '^!' "$sess.stderr" >&2 || true; }
  record "$period" "$round" "$kind" "$sess" "$l" "$started" "$rc"
}

for period in $periods; do
  loops=$(( secs * 1000000 / period ))
  for round in $(seq 1 "$pairs"); do
    ct="$out/cyclictest-${period}us-$round.log"
    l=$(load1); started=$(date -u +%H:%M:%S); rc=0
    echo "loop-timing: ${period} us round $round: cyclictest (load $l)" >&2
    cyclictest -m -p 80 --policy=fifo -a "$cpu" -t 1 -i "$period" -l "$loops" -v >"$ct" 2>"$ct.err" || rc=$?
    [[ $rc -eq 0 ]] || { echo "loop-timing: cyclictest failed at ${period} us (no RT privilege?):" >&2; cat "$ct.err" >&2; }
    record "$period" "$round" cyclictest "$ct" "$l" "$started" "$rc"
    if (( round % 2 )); then order=(emulator loopback); else order=(loopback emulator); fi
    for kind in "${order[@]}"; do bench_run "$period" "$round" "$kind"; done
  done
done

commands="$out/commands.md"
{
  echo "    cyclictest -m -p 80 --policy=fifo -a $cpu -t 1 -v -i 1000 -l $(( secs * 1000 ))   # and -i 20000 -l $(( secs * 50 ))"
  echo "    axisbench run --rt [--can loopback] --profile hold:value=0 --duration $secs ${set_1ms[*]}   # 1 ms"
  echo "    axisbench run --rt [--can loopback] --profile hold:value=0 --duration $secs ${set_20ms[*]}   # 20 ms"
} >"$commands"
head=$(git -C "$repo" rev-parse --short HEAD 2>/dev/null || echo "?")
"$py" "$repo/tools/loop_timing.py" --out "$out" --runs "$runs" --commands "$commands" --cpu "$cpu" \
  --seconds "$secs" --commit "$head" --invocation "LOOP_S=$secs LOOP_PAIRS=$pairs scripts/loop-timing.sh" \
  >"$out/loop_timing.md"
cat "$out/loop_timing.md"
if [[ -n $doc ]]; then
  "$py" "$repo/tools/loop_timing.py" --splice "$doc" --section "$out/loop_timing.md"
  echo "loop-timing: section replaced in $doc" >&2
fi
