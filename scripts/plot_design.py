#!/usr/bin/env python3
"""Figures of `axisbench design` (Debian's python3-matplotlib).

    scripts/plot_design.py DESIGN_DIR [DESIGN_DIR...] [--out OUT_DIR] [--labels A,B,...]

Reads each folder's design.json and frequency-<controller>.csv and writes, into OUT_DIR (default:
the first folder):
    bode.png        loop transfer L at the plant input: |L| in dB and its phase, with the
                    gain and phase margins marked; |S| and the torque-to-angle response below
    nyquist.png     L in the complex plane around -1, with the unit circle and the circle
                    |1 + L| = 1 / Ms of the sensitivity peak
Several folders (e.g. the paper's and the exact internal model) are overlaid, labelled with
--labels or with "<controller> (<internal model>)".
"""

import argparse
import csv
import json
import math
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from plot_common import run, save  # noqa: E402


def read_csv(path):
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        rows = list(reader)
    return {k: [float(r[k]) for r in rows] for k in reader.fieldnames}


def unwrap_deg(phases):
    out, offset, last = [], 0.0, None
    for p in phases:
        if last is not None:
            while p + offset - last > 180.0:
                offset -= 360.0
            while p + offset - last < -180.0:
                offset += 360.0
        out.append(p + offset)
        last = p + offset
    return out


def curves(folders, labels):
    for i, folder in enumerate(folders):
        path = os.path.join(folder, "design.json")
        if not os.path.exists(path):
            sys.exit(f"plot_design: no design.json in {folder}")
        with open(path) as f:
            design = json.load(f)
        for d in design["designs"]:
            if d["csv"] is None:
                continue
            label = f"{d['controller']}"
            if d["controller"] == "adrc-emc":
                label += f" ({design['internal_model']})"
            if labels and len(folders) > 1:
                label = labels[i] + ": " + label
            elif labels:
                label = labels[0] + ": " + label
            yield label, d["margins"], read_csv(os.path.join(folder, d["csv"]))


def fmt(v, spec):
    return "-" if v is None or isinstance(v, str) else format(v, spec)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("folders", nargs="+")
    ap.add_argument("--out")
    ap.add_argument("--labels")
    args = ap.parse_args()
    out = args.out or args.folders[0]
    os.makedirs(out, exist_ok=True)
    labels = args.labels.split(",") if args.labels else None
    data = list(curves(args.folders, labels))

    fig, (ax_mag, ax_ph, ax_s) = plt.subplots(3, 1, figsize=(8, 9), sharex=True)
    for label, m, c in data:
        gm, pm = m["gain_margin"], m["phase_margin_deg"]
        text = f"{label}: GM {fmt(gm, '.2f')}, PM {fmt(pm, '.1f')} deg, Ms {fmt(m['sensitivity_peak'], '.2f')}"
        (line,) = ax_mag.semilogx(c["omega_rad_s"], c["loop_abs_db"], label=text)
        ax_ph.semilogx(c["omega_rad_s"], unwrap_deg(c["loop_phase_deg"]), color=line.get_color())
        ax_s.loglog(c["omega_rad_s"], c["sensitivity_abs"], color=line.get_color(), label="|S|")
        ax_s.loglog(c["omega_rad_s"], c["disturbance_abs_rad_per_nm"], color=line.get_color(),
                    linestyle="--", label="|theta/d| rad/(N m)")
        if isinstance(m["gain_margin_omega_rad_s"], float):
            ax_mag.plot(m["gain_margin_omega_rad_s"], -m["gain_margin_db"], "v", color=line.get_color())
        if isinstance(m["gain_crossover_omega_rad_s"], float):
            ax_mag.plot(m["gain_crossover_omega_rad_s"], 0.0, "o", color=line.get_color())
    ax_mag.axhline(0.0, color="k", linewidth=0.6)
    ax_mag.set_ylabel("|L| (dB)")
    ax_mag.legend(fontsize=7)
    ax_mag.grid(True, which="both", alpha=0.3)
    ax_ph.set_ylabel("arg L (deg)")
    ax_ph.grid(True, which="both", alpha=0.3)
    ax_s.set_ylim(bottom=1e-6)
    ax_s.set_ylabel("|S| (solid), |theta/d| (dashed)")
    ax_s.set_xlabel("omega (rad/s)")
    ax_s.grid(True, which="both", alpha=0.3)
    ax_mag.set_title("Loop broken at the plant input (axisbench design)")
    fig.tight_layout()
    save(fig, os.path.join(out, "bode.png"))

    fig, ax = plt.subplots(figsize=(7, 7))
    t = [2 * math.pi * k / 200 for k in range(201)]
    ax.plot([math.cos(a) for a in t], [math.sin(a) for a in t], color="0.7", linewidth=0.8)
    for label, m, c in data:
        (line,) = ax.plot(c["loop_re"], c["loop_im"], label=label)
        ax.plot(c["loop_re"], [-v for v in c["loop_im"]], color=line.get_color(), linestyle=":")
        ms = m["sensitivity_peak"]
        if isinstance(ms, float) and ms > 0:
            r = 1.0 / ms
            ax.plot([-1 + r * math.cos(a) for a in t], [r * math.sin(a) for a in t],
                    color=line.get_color(), linestyle="--", linewidth=0.8)
    ax.plot([-1], [0], "k+", markersize=12)
    ax.set_xlim(-3, 1.5)
    ax.set_ylim(-2.25, 2.25)
    ax.set_aspect("equal")
    ax.set_xlabel("Re L")
    ax.set_ylabel("Im L")
    ax.set_title("Nyquist (dashed: |1 + L| = 1/Ms)")
    ax.legend(fontsize=8)
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    save(fig, os.path.join(out, "nyquist.png"))


if __name__ == "__main__":
    run(main)
