#!/usr/bin/env python3
"""Figures of an `axisbench identify` session: identify-fit.png (held-out one-step predictions of
the rate increment against the measurement) and identify-bode.png (the identified model's
frequency response from torque to rate, 1/(J s) * p/(s + p), against the empirical transfer
estimate from the recorded excitation window).   scripts/plot_identify.py SESSION_DIR"""

import csv
import json
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from plot_common import run, save  # noqa: E402
import numpy as np  # noqa: E402


def main():
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    d = sys.argv[1]
    with open(os.path.join(d, "identify.json")) as f:
        ident = json.load(f)
    with open(os.path.join(d, "identify-fit.csv"), newline="") as f:
        rows = list(csv.DictReader(f))
    fig, ax = plt.subplots(figsize=(10, 4))
    ax.plot([float(r["measured_rate_increment_rad_s"]) for r in rows], lw=0.8, label="measured")
    ax.plot([float(r["predicted_rate_increment_rad_s"]) for r in rows], lw=0.8, label="model, one step ahead")
    ax.set_xlabel("held-out step")
    ax.set_ylabel("rate increment [rad/s]")
    ax.set_title(f"held-out fit {ident['fit']['fit_percent_holdout']:.1f} %")
    ax.legend(fontsize=8)
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    save(fig, os.path.join(d, "identify-fit.png"))

    with open(os.path.join(d, "session.csv"), newline="") as f:
        reader = csv.DictReader(f)
        t0, t1 = ident["window_s"]
        data = [(float(r["u_applied_nm"]), float(r["gyro_rate_rad_s"])) for r in reader
                if r["state"] == "closed_loop" and t0 <= float(r["t_s"]) < t1]
    u = np.array([x[0] for x in data])
    w = np.array([x[1] for x in data])
    step = json.load(open(os.path.join(d, "session.json")))["config"]["control"]["step_s"]
    # Empirical transfer estimate, Welch-averaged over segments of 256 steps.
    n = 256
    segments = [(u[i:i + n], w[i:i + n]) for i in range(0, len(u) - n + 1, n // 2)]
    win = np.hanning(n)
    suu = sum(np.abs(np.fft.rfft(win * (a - a.mean()))) ** 2 for a, _ in segments)
    suw = sum(np.conj(np.fft.rfft(win * (a - a.mean()))) * np.fft.rfft(win * (b - b.mean())) for a, b in segments)
    freq = np.fft.rfftfreq(n, step)
    g_emp = suw / np.maximum(suu, 1e-30)
    j = ident["estimates"]["inertia_kgm2"]["value"]
    p = ident["estimates"]["actuator_pole_rad_s"]["value"]
    s = 2j * np.pi * freq[1:]
    g_model = 1.0 / (j * s) * p / (s + p)
    fig, (mag, ph) = plt.subplots(2, 1, sharex=True, figsize=(8, 6))
    mag.loglog(freq[1:], np.abs(g_emp[1:]), ".", ms=3, label="empirical (recorded)")
    mag.loglog(freq[1:], np.abs(g_model), lw=1.5, label=f"model J={j:.4f}, p={p:.2f}")
    mag.set_ylabel("|rate / torque| [rad/s/(N m)]")
    mag.legend(fontsize=8)
    ph.semilogx(freq[1:], np.degrees(np.angle(g_emp[1:])), ".", ms=3)
    ph.semilogx(freq[1:], np.degrees(np.angle(g_model)), lw=1.5)
    ph.set_ylabel("phase [deg]")
    ph.set_xlabel("frequency [Hz]")
    for a in (mag, ph):
        a.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    save(fig, os.path.join(d, "identify-bode.png"))
    print(f"plot: figures in {d}")


if __name__ == "__main__":
    run(main)
