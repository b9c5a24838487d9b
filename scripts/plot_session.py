#!/usr/bin/env python3
"""Plot a session like the paper's Fig. 4: angle tracking on top (target, guidance reference,
predictor estimate, accelerometer angle, and the true angle where the plant was emulated), both
tracking errors below.

    scripts/plot_session.py SESSION_DIR [--out FILE.png]

Writes SESSION_DIR/tracking.png by default. Needs python3-matplotlib (Debian package)."""

import argparse
import csv
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def read_columns(path):
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        columns = {name: [] for name in reader.fieldnames}
        for row in reader:
            for name in reader.fieldnames:
                columns[name].append(row[name])
    return columns


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("session_dir")
    parser.add_argument("--out", help="PNG file (default: SESSION_DIR/tracking.png)")
    args = parser.parse_args()
    csv_path = os.path.join(args.session_dir, "session.csv")
    if not os.path.exists(csv_path):
        sys.exit(f"plot_session: no session.csv in {args.session_dir}")
    cols = read_columns(csv_path)
    keep = [i for i, s in enumerate(cols["state"]) if s in ("closed_loop", "spool_down", "aborted")]
    if not keep:
        sys.exit("plot_session: the session has no closed-loop rows")

    def series(name):
        return [float(cols[name][i]) for i in keep]

    t = series("t_s")
    fig, (top, bottom) = plt.subplots(2, 1, sharex=True, figsize=(10, 7))
    top.plot(t, series("target_rad"), color="0.6", lw=1.0, ls=":", label="target")
    top.plot(t, series("ref_angle_rad"), color="k", lw=0.8, label="guidance reference")
    top.plot(t, series("est_angle_rad"), color="tab:blue", lw=2.0, ls="--", label="estimate $x_1$")
    top.plot(t, series("meas_angle_rad"), color="tab:orange", lw=0.6, alpha=0.7, label="accelerometer $\\tilde{x}_1$")
    if "true_angle_rad" in cols:
        top.plot(t, series("true_angle_rad"), color="tab:green", lw=0.8, label="true (emulator)")
    top.set_ylabel("angle [rad]")
    top.legend(loc="upper right", fontsize=8)
    top.grid(True, alpha=0.3)
    bottom.plot(t, series("err_meas_rad"), color="tab:orange", lw=0.6, alpha=0.8, label="measured error $\\tilde{e}$")
    bottom.plot(t, series("err_est_rad"), color="tab:blue", lw=2.0, label="estimated error $e$")
    bottom.set_ylabel("tracking error [rad]")
    bottom.set_xlabel("t [s]")
    bottom.legend(loc="upper right", fontsize=8)
    bottom.grid(True, alpha=0.3)
    fig.suptitle(f"axisbench session {os.path.basename(os.path.normpath(args.session_dir))}")
    fig.tight_layout()
    out = args.out or os.path.join(args.session_dir, "tracking.png")
    fig.savefig(out, dpi=110)
    print(f"plot: {out}")


if __name__ == "__main__":
    main()
