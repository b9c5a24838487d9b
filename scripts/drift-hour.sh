#!/usr/bin/env bash
# The angle estimate over the soak's hour on the virtual clock: `axisbench simulate`
# of the soak's profile (square 0 / 0.1 rad, period 4 s) at the default 20 ms step for DRIFT_S
# seconds (default 3600), for each seed, angle aiding off / on, the emulated gyro bias walk off
# (0) / on (2e-5, the emulator's default). The drift watch is off in these runs
# (safety.drift_limit_rad=0) so each shows its whole course; the table gives max |est - true|,
# the drift watch's largest filtered value, the tracking error against the truth, how the run
# ended (the tilt monitor still acts), and for each candidate limit (DRIFT_LIMITS) how the run
# ends with the watch at that limit. Then the tracking cost of aiding at the emulator's
# vibration and at 10x (walk off). Each simulated hour takes a few seconds (the virtual clock); the session folders
# are removed after reading, unless DRIFT_KEEP=1.
#   scripts/drift-hour.sh [BUILD_DIR]      DRIFT_S=600 DRIFT_SEEDS="1 2" scripts/drift-hour.sh
set -euo pipefail
cd "$(dirname "$0")/.."
build="${1:-build}"
bin="$build/bench/axisbench"
[ -x "$bin" ] || { echo "drift-hour: $bin not built" >&2; exit 2; }
seconds="${DRIFT_S:-3600}"
seeds="${DRIFT_SEEDS:-1 2 3 4 5}"
limits="${DRIFT_LIMITS:-0.02 0.05 0.1 0.15 0.2}"
work="$(mktemp -d "${TMPDIR:-/tmp}/axisbench-drift.XXXX")"
rows="$work/rows.tsv"
: >"$rows"

one() {  # label aiding walk seed vibration drift_limit
  local label=$1 aiding=$2 walk=$3 seed=$4 vib=$5 limit=$6
  local out="$work/$label-$aiding-$walk-$seed-$vib-$limit"
  "$bin" simulate --quiet --no-report --out "$out" --duration "$seconds" \
    --profile "square:low=0,high=0.1,period=4" --seed "$seed" \
    --set "control.angle_aiding=$aiding" --set "imu.gyro_bias_walk=$walk" \
    --set "imu.vibration_mps2=$vib" --set "safety.drift_limit_rad=$limit" </dev/null >/dev/null || true
  python3 - "$out" "$label" "$aiding" "$walk" "$seed" "$vib" "$limit" >>"$rows" <<'PY'
import json, sys
out, label, aiding, walk, seed, vib, limit = sys.argv[1:8]
j = json.load(open(f"{out}/session.json"))
m, d = j["metrics"], j["drift_watch"]
reason = j.get("abort_reason") or ""
end = "completed" if j["outcome"] == "completed" else (
    ("drift watch" if "drifted" in reason else "tilt" if "tilt" in reason else reason[:50])
    + f" at {j['abort_time_s']:.0f} s")
print("\t".join([label, aiding, walk, seed, vib, limit, f"{d['est_true_max_rad']:.4f}",
                 f"{d['filtered_max_rad']:.4f}", f"{m['err_true_max_rad']:.4f}",
                 f"{m['err_true_rms_rad']:.5f}", end]))
PY
  [ "${DRIFT_KEEP:-0}" = 1 ] || rm -rf "$out"
}

# The hour, the watch off: each run's whole course (the tilt monitor still acts).
for walk in 0 2e-5; do
  for aiding in false true; do
    for seed in $seeds; do one hour "$aiding" "$walk" "$seed" 0.3 0; done
  done
done
# The same runs with the watch at each candidate limit, where it can trip (the watch changes
# nothing before it trips, so a run whose filtered maximum stays below a limit passes it).
while IFS=$'\t' read -r label aiding walk seed vib _ _ filtered _; do
  for limit in $limits; do
    if python3 -c "import sys; sys.exit(0 if $filtered > $limit else 1)"; then
      one limit "$aiding" "$walk" "$seed" "$vib" "$limit"
    fi
  done
done < <(grep -P '^hour\t' "$rows")
# The tracking cost of aiding: the walk off, the emulator's vibration and 10x.
for vib in 0.3 3; do
  for aiding in false true; do
    for seed in $seeds; do one vibration "$aiding" 0 "$seed" "$vib" 0; done
  done
done

python3 - "$rows" "$limits" "$seconds" <<'PY'
import sys
rows = [l.rstrip("\n").split("\t") for l in open(sys.argv[1]) if l.strip()]
limits, seconds = sys.argv[2].split(), sys.argv[3]
trips = {}
for r in rows:
    if r[0] == "limit":
        trips[(r[1], r[2], r[3], r[5])] = r[10]
print(f"Hour runs ({seconds} s at 20 ms; the watch off, then the end with the watch at each "
      "limit):\n")
print("| aiding | bias walk | seed | max \\|est - true\\| | max filtered drift | max \\|ref - true\\| "
      "| end, watch off | " + " | ".join(f"limit {l}" for l in limits) + " |")
print("|---" * (7 + len(limits)) + "|")
for r in rows:
    if r[0] != "hour":
        continue
    cells = [trips.get((r[1], r[2], r[3], l), "passes") for l in limits]
    print(f"| {'on' if r[1] == 'true' else 'off'} | {r[2]} | {r[3]} | {r[6]} | {r[7]} | {r[8]} | "
          f"{r[10]} | " + " | ".join(cells) + " |")
print("\nTracking cost of aiding (bias walk off, the hour; mean over the seeds):\n")
print("| vibration (m/s^2) | aiding | max \\|ref - true\\| | rms \\|ref - true\\| | max \\|est - true\\| |")
print("|---|---|---|---|---|")
groups = {}
for r in rows:
    if r[0] == "vibration":
        groups.setdefault((r[4], r[1]), []).append(r)
for (vib, aiding), g in groups.items():
    mean = lambda i: sum(float(x[i]) for x in g) / len(g)
    print(f"| {vib} | {'on' if aiding == 'true' else 'off'} | {mean(8):.4f} | {mean(9):.5f} | "
          f"{mean(6):.4f} |")
PY
echo "drift-hour: rows in $rows"
