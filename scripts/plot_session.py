#!/usr/bin/env python3
"""Figures of axisbench sessions (Debian's python3-matplotlib).

    scripts/plot_session.py SESSION_DIR [--out FILE.png]   angle tracking and both errors (paper Fig. 4)
    scripts/plot_session.py SESSION_DIR --figures OUT_DIR   all report figures: tracking.png,
                                                           disturbance.png (Fig. 7), command.png,
                                                           lateness.png
    scripts/plot_session.py --compare OUT_DIR SESSION_DIR...  errors_overlay.png
"""

import argparse
import csv
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from plot_common import run, save  # noqa: E402

ACTIVE = ("closed_loop", "spool_down", "aborted")


def read_session(session_dir):
    path = os.path.join(session_dir, "session.csv")
    if not os.path.exists(path):
        sys.exit(f"plot_session: no session.csv in {session_dir}")
    with open(path, newline="") as f:
        reader = csv.reader(f)
        header = next(reader)
        rows = [r for r in reader if len(r) == len(header)]  # a torn last line is skipped
    cols = {name: [r[i] for r in rows] for i, name in enumerate(header)}
    keep = [i for i, s in enumerate(cols["state"]) if s in ACTIVE]

    def series(name):
        return [float(cols[name][i]) for i in keep]

    return cols, keep, series


def name_of(session_dir):
    return os.path.basename(os.path.normpath(session_dir))


def plot_tracking(session_dir, out):
    cols, keep, series = read_session(session_dir)
    if not keep:
        print(f"plot_session: {session_dir} has no closed-loop rows", file=sys.stderr)
        return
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
    fig.suptitle(f"axisbench session {name_of(session_dir)}")
    fig.tight_layout()
    save(fig, out)
    print(f"plot: {out}")


def plot_report_figures(session_dir, out_dir):
    os.makedirs(out_dir, exist_ok=True)
    plot_tracking(session_dir, os.path.join(out_dir, "tracking.png"))
    cols, keep, series = read_session(session_dir)
    if not keep:
        return
    t = series("t_s")
    # Disturbance estimate against the truth (paper Fig. 7).
    fig, ax = plt.subplots(figsize=(10, 4))
    ax.plot(t, series("dist_est_nm"), color="tab:blue", lw=1.2, label="estimate ($x_{d1}$)")
    if "true_dist_nm" in cols:
        ax.plot(t, series("true_dist_nm"), color="k", lw=0.8, ls="--", label="true (emulator)")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("disturbance torque [N m]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    save(fig, os.path.join(out_dir, "disturbance.png"))
    # Command against u_ref, with the limit seen in the session.
    fig, ax = plt.subplots(figsize=(10, 4))
    ax.plot(t, series("u_cmd_nm"), color="tab:red", lw=1.0, label="command")
    ax.plot(t, series("u_ref_nm"), color="k", lw=0.8, label="$u_{ref}$")
    limit = 1.5
    try:
        import json

        with open(os.path.join(session_dir, "session.json")) as f:
            limit = json.load(f)["config"]["control"]["torque_limit_nm"]
    except (OSError, KeyError, ValueError):
        pass
    for sign in (1, -1):
        ax.axhline(sign * limit, color="0.5", ls=":", lw=1.0)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("torque [N m]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    save(fig, os.path.join(out_dir, "command.png"))
    # Loop lateness histogram over every step.
    late = [float(v) for v in cols["loop_late_us"]]
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.hist(late, bins=50, color="tab:purple")
    ax.set_xlabel("loop lateness [us]")
    ax.set_ylabel("steps")
    ax.set_yscale("log")
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    save(fig, os.path.join(out_dir, "lateness.png"))
    print(f"plot: figures in {out_dir}")


def plot_compare(out_dir, sessions):
    os.makedirs(out_dir, exist_ok=True)
    fig, (top, bottom) = plt.subplots(2, 1, sharex=True, figsize=(10, 7))
    for s in sessions:
        cols, keep, series = read_session(s)
        if not keep:
            continue
        t = series("t_s")
        top.plot(t, series("err_est_rad"), lw=1.0, label=name_of(s))
        key = "true_angle_rad" if "true_angle_rad" in cols else None
        if key:
            ref = series("ref_angle_rad")
            true = series(key)
            bottom.plot(t, [r - x for r, x in zip(ref, true)], lw=1.0, label=name_of(s))
        else:
            bottom.plot(t, series("err_meas_rad"), lw=0.6, label=name_of(s))
    top.set_ylabel("estimated error [rad]")
    bottom.set_ylabel("true (or measured) error [rad]")
    bottom.set_xlabel("t [s]")
    for ax in (top, bottom):
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    out = os.path.join(out_dir, "errors_overlay.png")
    save(fig, out)
    print(f"plot: {out}")


def main():
    parser = argparse.ArgumentParser(description="Figures of axisbench sessions")
    parser.add_argument("sessions", nargs="*")
    parser.add_argument("--out", help="tracking PNG (default: SESSION_DIR/tracking.png)")
    parser.add_argument("--figures", metavar="OUT_DIR", help="write every report figure there")
    parser.add_argument("--compare", metavar="OUT_DIR", help="overlay the errors of the sessions")
    args = parser.parse_args()
    if args.compare:
        plot_compare(args.compare, args.sessions)
    elif len(args.sessions) != 1:
        parser.error("give one SESSION_DIR (or --compare OUT_DIR SESSION_DIR...)")
    elif args.figures:
        plot_report_figures(args.sessions[0], args.figures)
    else:
        plot_tracking(args.sessions[0], args.out or os.path.join(args.sessions[0], "tracking.png"))


if __name__ == "__main__":
    run(main)
