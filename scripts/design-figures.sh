#!/usr/bin/env bash
# The figures and numbers of docs/design.md: the paper's and the exact internal model of ADRC-EMC,
# margins on the design model (axisbench design) and the simulated 0.2 N m torque step at hold
# (axisbench simulate, seed 1), overlaid by axisbench report.
#   scripts/design-figures.sh [BUILD_DIR]     (default build/; writes docs/figures/design_*.png)
set -euo pipefail
cd "$(dirname "$0")/.."
bin="${1:-build}/bench/axisbench"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
exact=(--set control.internal_model=exact)
fast=(--set "control.predictor_gamma=[0.4,0.5,0.6,0.7]")
mid=(--set "control.predictor_gamma=[0.3,0.4,0.5,0.6]")

# Margins: exit status 4 says a design is below the default minimums, which all three are.
"$bin" design --no-figures --out "$work/d-paper" >/dev/null || true
"$bin" design --no-figures --out "$work/d-exact" "${exact[@]}" >/dev/null || true
"$bin" design --no-figures --out "$work/d-exact-fast" "${exact[@]}" "${fast[@]}" >/dev/null || true
/usr/bin/python3 scripts/plot_design.py "$work/d-paper" "$work/d-exact" "$work/d-exact-fast" \
  --out "$work/plots" --labels "Table 1,exact model Table 1 gains,exact model predictor 0.4-0.7"
cp "$work/plots/bode.png" docs/figures/design_bode_paper_vs_exact.png
cp "$work/plots/nyquist.png" docs/figures/design_nyquist_paper_vs_exact.png

# The 0.2 N m torque step at hold, as docs/results.md runs it.
step() {
  local name=$1
  shift
  "$bin" simulate --profile hold:value=0 --duration 14 --fault torque-step:0.2@8 --quiet \
    --no-report --out "$work/$name" --set "session.calibration_file=$work/none.json" "$@" \
    >/dev/null 2>&1
}
step paper-table1
step paper-pred-0.3 "${mid[@]}"
step exact-table1 "${exact[@]}"
step exact-pred-0.3 "${exact[@]}" "${mid[@]}"
step exact-pred-0.4 "${exact[@]}" "${fast[@]}"
"$bin" report --out "$work/cmp" "$work/paper-table1" "$work/paper-pred-0.3" "$work/exact-table1" \
  "$work/exact-pred-0.3" "$work/exact-pred-0.4" >/dev/null
cp "$work/cmp/errors_overlay.png" docs/figures/design_torque_step_paper_vs_exact.png
# Per session: peak true error after the step (t >= 8 s), command std at the quiet hold before
# it (6-8 s), peak command.
/usr/bin/python3 - "$work"/paper-table1 "$work"/paper-pred-0.3 "$work"/exact-table1 \
  "$work"/exact-pred-0.3 "$work"/exact-pred-0.4 <<'PY'
import csv, os, statistics, sys
print("| session | peak true error after the step (mrad) | command std at hold, 6-8 s (N m) | peak command (N m) |")
print("|---|---|---|---|")
for d in sys.argv[1:]:
    rows = [r for r in csv.DictReader(open(os.path.join(d, "session.csv"))) if r["state"] == "closed_loop"]
    t = lambda r: float(r["t_s"])
    peak = max(abs(float(r["true_angle_rad"]) - float(r["target_rad"])) for r in rows if t(r) >= 8.0)
    hold = statistics.pstdev(float(r["u_cmd_nm"]) for r in rows if 6.0 <= t(r) < 8.0)
    upeak = max(abs(float(r["u_cmd_nm"])) for r in rows)
    print(f"| {os.path.basename(d)} | {1e3 * peak:.1f} | {hold:.4f} | {upeak:.3f} |")
PY
