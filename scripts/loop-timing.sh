#!/usr/bin/env bash
# The real-time loop against the machine's floor (issue 6): on this machine, in one go,
# cyclictest (rt-tests) and `axisbench run --rt` against the built-in emulator at the same period
# (1 ms and 20 ms) and the same priority (SCHED_FIFO 80, same CPU), one after the other; prints
# both lateness distributions (mean, p50, p99, max) and their ratios, the per-step compute cost,
# and the IMU-to-RawCommand latency derived from the session's can.log timestamps.
#
#   scripts/loop-timing.sh [BUILD_DIR]          (default: build; about 2 x (20 + 23) s)
#   LOOP_S=20 LOOP_TIMING_OUT=/tmp/lt scripts/loop-timing.sh /work/build-perf
#
# Output: Markdown on stdout; the raw cyclictest logs, sessions and loop_timing.json in
# $LOOP_TIMING_OUT (default: a new /tmp/axisbench-loop-timing.XXXX). Not part of CI.
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="$(cd "${1:-$repo/build}" && pwd)"
axisbench="$build/bench/axisbench"
[[ -x "$axisbench" ]] || { echo "loop-timing: $axisbench not found; build first" >&2; exit 2; }
secs="${LOOP_S:-20}"
out="${LOOP_TIMING_OUT:-$(mktemp -d /tmp/axisbench-loop-timing.XXXX)}"
mkdir -p "$out"
py=/usr/bin/python3
"$repo/scripts/install-packages.sh" rt-tests python3-numpy

cpu=$(( $(nproc) - 1 ))  # axisbench --rt pins to the last CPU by default; cyclictest -a the same
echo "loop-timing: CPU $cpu, SCHED_FIFO 80, ${secs} s per run, raw data in $out" >&2

# 1 ms needs more than control.step_s (the config refuses or the session aborts otherwise):
#  - imu.rate_hz: 1000 Hz RawIMU does not fit a 1 Mbit/s bus (7 frames, ~1.1 ms of wire time per
#    transfer: pre-arm refuses at ~100 Hz received); 500 Hz is the fastest whole multiple of
#    rig.plant_step_s (0.5 ms) that fits with margin;
#  - safety.still_rate_limit_rad_s: the gyro-noise spread during calibration grows with the rate
#    (0.044 rad/s at 500 Hz against the 0.04 limit);
#  - the ADRC-EMC eigenvalues: Table 1's gammas are per 20 ms step; the same continuous-time poles
#    at 1 ms are gamma' = 1 - (1 - gamma)^(1/20) (Table 1's at 1 ms drive the loop unstable and the
#    tracking-error monitor aborts).
gam() { "$py" -c "import sys; print('[' + ','.join('%.5f' % (1 - (1 - float(g)) ** (1 / 20)) for g in sys.argv[1:]) + ']')" "$@"; }
set_1ms=(--set control.step_s=0.001 --set imu.rate_hz=500 --set safety.still_rate_limit_rad_s=0.08
         --set "control.guidance_gamma=$(gam 0.276 0.276 0.276)"
         --set "control.feedback_gamma=$(gam 0.276 0.276 0.276)"
         --set "control.predictor_gamma=$(gam 0.276 0.3 0.4 0.5)")
set_20ms=(--set control.step_s=0.02)

specs=()
for period in 1000 20000; do
  loops=$(( secs * 1000000 / period ))
  ct="$out/cyclictest-${period}us.log"
  if ! cyclictest -m -p 80 --policy=fifo -a "$cpu" -t 1 -i "$period" -l "$loops" -v >"$ct" 2>"$ct.err"; then
    echo "loop-timing: cyclictest refused or failed at ${period} us (no RT privilege?):" >&2
    cat "$ct.err" >&2
  fi
  grep -qi "unable\|failed\|permission" "$ct.err" && { echo "loop-timing: cyclictest: $(head -3 "$ct.err")" >&2; } || true
  sess="$out/run-${period}us"
  rm -rf "$sess"
  if [[ $period -eq 1000 ]]; then extra=("${set_1ms[@]}"); else extra=("${set_20ms[@]}"); fi
  rc=0
  "$axisbench" run --rt --profile hold:value=0 --duration "$secs" --quiet --no-report --out "$sess" \
    "${extra[@]}" >"$sess.stdout" 2>"$sess.stderr" || rc=$?
  grep -- "--rt" "$sess.stderr" | sed "s/^/loop-timing: ${period} us: /" >&2 || true
  [[ $rc -eq 0 ]] || { echo "loop-timing: axisbench run at ${period} us exited $rc:" >&2; grep '^!' "$sess.stderr" >&2 || true; }
  specs+=("$period:$ct:$sess")
done

echo "Commands (the same CPU $cpu, one after the other):"
echo ""
echo "    cyclictest -m -p 80 --policy=fifo -a $cpu -t 1 -v -i 1000 -l $(( secs * 1000 ))   # and -i 20000 -l $(( secs * 50 ))"
echo "    axisbench run --rt --profile hold:value=0 --duration $secs ${set_1ms[*]}   # 1 ms"
echo "    axisbench run --rt --profile hold:value=0 --duration $secs ${set_20ms[*]}   # 20 ms"
echo ""
"$py" "$repo/tools/loop_timing.py" --out "$out" "${specs[@]}"
