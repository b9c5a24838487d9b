#!/usr/bin/env bash
# Soak run (not in CI): `axisbench run` against the built-in emulator at a 1 ms control step
# for SECONDS of real time (default 3600), then the counters that matter for a
# long session: rows written against steps run (must be equal), rows/frames dropped, overruns,
# lateness (max, p99), and the process's RSS at start and end (VmRSS sampled from /proc every
# 10 s). Exit 0 when rows == steps, nothing was dropped and the session completed.
#   scripts/soak.sh [SECONDS] [extra axisbench run options, e.g. --rt]
#   scripts/soak.sh 3600 --virtual-clock    the same session on the virtual clock (the built-in
#     emulator, as fast as the CPU allows: the hour in minutes; lateness and RSS then say
#     nothing about real time, the estimate and the drift watch the same as in real time)
# Disk: ~0.6 MB/s of can.log and ~0.2 MB/s of CSV at 1 ms (about 3 GB for the hour).
# Environment: AXISBENCH_BIN (default build/bench/axisbench, built by scripts/setup.sh release
# when missing), SOAK_OUT (session folder, default logs/<stamp>-soak).
set -euo pipefail
cd "$(dirname "$0")/.."
seconds="${1:-3600}"
shift || true
[[ $seconds =~ ^[0-9]+$ && $seconds -ge 10 ]] || { echo "soak: SECONDS must be an integer >= 10" >&2; exit 2; }
bin="${AXISBENCH_BIN:-build/bench/axisbench}"
[ -x "$bin" ] || scripts/setup.sh release
out="${SOAK_OUT:-logs/$(date +%Y%m%d-%H%M%S)-soak}"

# 1 ms step. What else that needs:
#  - IMU at 500 Hz, not 1 kHz: a RawIMU is 7 frames of up to ~160 bits, so 1 kHz would need
#    1.1 Mbit/s on the 1 Mbit/s bus (the emulator's sends are refused, the IMU arrives at
#    ~135 Hz and the pre-arm check refuses); 500 Hz is ~0.6 Mbit/s. The loop extrapolates.
#  - nothing for the control gains: the eigenvalues are bandwidths (rad/s, control.*_bandwidth),
#    the same continuous-time loop at any step (Table 1's at 20 ms);
#  - the stillness limit of calibration: the per-sample gyro noise grows with the IMU rate;
#  - the overrun and tx-failure budgets are in seconds (the same at any step); the defaults,
#    100 ms and 60 ms, are shorter than the host stalls of this virtual machine: a soak measured a
#    109 ms host stall (110 skipped deadlines, aborted at 461 s with 100 ms), and at 1 ms the
#    backlog a host stall leaves on the 1 Mbit/s bus kept RawCommand out for 3 ms and more; both
#    budgets are 0.25 s here, as the IMU silence limit below;
#  - the silence limits: a soak measures the recorder and the loop over an hour, not the
#    monitors; on a virtual machine whose host stalls it for ~50 ms now and then (measured: a
#    53 ms lateness with SCHED_FIFO on an otherwise idle CPU, and the IMU then silent 55 ms >
#    the 50 ms default) the IMU/ESC limits are 0.25 s / 0.5 s here;
#  - no gyro bias walk in the emulated IMU: the angle estimate integrates the gyro alone (paper
#    eq. 14, x1 out of the loop), so a bias walk of 2e-5 rad/s/sqrt(s) drifts it by ~q t^1.5 /
#    sqrt(3), 0.3 rad after half an hour (measured before the drift watch: the tilt monitor
#    aborted a soak at 1730 s, accelerometer -0.35 rad, estimate +0.003, truth -0.30). That is
#    the estimator's limit, not what a soak measures; the drift watch (safety.drift_limit_rad)
#    stops such a run: `scripts/soak.sh 3600 --set imu.gyro_bias_walk=2e-5` (a later --set wins);
#    with `--set control.angle_aiding=true` (beyond the paper) the accelerometer bounds the
#    estimate and the walk runs the hour (docs/safety.md, scripts/drift-hour.sh).
"$bin" run --quiet --no-report --out "$out" --duration "$seconds" \
  --profile "square:low=0,high=0.1,period=4" \
  --set control.step_s=0.001 --set imu.rate_hz=500 --set safety.still_rate_limit_rad_s=0.06 \
  --set safety.overrun_budget_s=0.25 --set safety.tx_failure_budget_s=0.25 \
  --set safety.imu_silence_timeout_s=0.25 \
  --set safety.esc_silence_timeout_s=0.5 --set can.esc_command_timeout_s=0.5 --set imu.gyro_bias_walk=0 \
  --set session.status_line_hz=1 "$@" &
pid=$!
rss() { awk '/^VmRSS:/ {print $2}' "/proc/$pid/status" 2>/dev/null || true; }
sleep 5
rss_start=$(rss)
rss_last=$rss_start rss_max=$rss_start
while kill -0 "$pid" 2>/dev/null; do
  r=$(rss)
  if [ -n "$r" ]; then
    rss_last=$r
    [ "$r" -gt "$rss_max" ] && rss_max=$r
  fi
  sleep 10 &
  wait $! || true
done
status=0
wait "$pid" || status=$?

python3 - "$out" "$status" "${rss_start:-0}" "${rss_last:-0}" "${rss_max:-0}" <<'PY'
import json, sys
out, status, rss0, rss1, rssmax = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4]), int(sys.argv[5])
j = json.load(open(f"{out}/session.json"))
c, t = j["counters"], j["timing"]
ok = (status == 0 and c["rows_written"] == c["steps"] and c["rows_dropped"] == 0
      and c["frames_dropped_by_recorder"] == 0 and j["outcome"] == "completed")
print(f"soak: session folder {out}, exit status {status}, outcome {j['outcome']}"
      + (f" ({j['abort_reason']})" if j.get("abort_reason") else ""))
print(f"soak: steps {c['steps']}, rows written {c['rows_written']} "
      f"({'equal' if c['rows_written'] == c['steps'] else 'NOT EQUAL'}), rows dropped {c['rows_dropped']}, "
      f"frames logged {c['frames_logged']}, frames dropped {c['frames_dropped_by_recorder']}")
print(f"soak: overruns {c['overruns']}, skipped steps {c['skipped_steps']}, lateness max "
      f"{t['lateness_us']['max']:.0f} us, p99 {t['lateness_us']['p99']:.0f} us, p50 "
      f"{t['lateness_us']['p50']:.0f} us; compute max {t['compute_us']['max']:.0f} us, p99 {t['compute_us']['p99']:.0f} us")
print(f"soak: RSS start {rss0} kB, end {rss1} kB, max {rssmax} kB (growth {rss1 - rss0:+d} kB)")
print(f"soak: rx rejected {sum(v for k, v in c['rx'].items() if k not in ('frames','transfers','single_frame_transfers','multi_frame_transfers'))}, "
      f"bus tx_queue_full {c['bus']['tx_queue_full']}, rx_dropped {c['bus']['rx_dropped']}, "
      f"imu extrapolated steps {c['imu_extrapolated_steps']}")
m, d = j.get("metrics", {}), j.get("drift_watch", {})
sc = j["config"]["safety"]
if "est_true_max_rad" in d:
    print(f"soak: angle estimate max |est - true| {d['est_true_max_rad']:.4f} rad, tracking max "
          f"|ref - true| {m['err_true_max_rad']:.4f} rad; drift watch max |filtered est - acc| "
          f"{d['filtered_max_rad']:.4f} rad (warning at {sc['drift_limit_rad'] / 2:.3f}, "
          f"abort at {sc['drift_limit_rad']:.3f} rad)")
sys.exit(0 if ok else 1)
PY
