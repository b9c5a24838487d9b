#!/usr/bin/env python3
"""ADRC-EMC against the two baselines on the emulated rig (issue 6).

    tools/compare_controllers.py --axisbench BUILD/bench/axisbench --docs docs [--seeds 1,2,3]

1. Tunes the baselines (pid, ladrc) on the nominal rig: a coarse grid, then a coordinate
   search, minimising the integrated absolute true angle error after a 0.2 N m torque step at
   hold, subject to <= 10 % overshoot (and settling inside 5 %) on a 0.1 rad step.
2. Runs every scenario for ADRC-EMC (Table 1 defaults, untouched) and the tuned baselines with
   the same rig, limits and seeds.
3. Writes docs/results.md and docs/figures/*.png. Every number and curve comes from the
   `axisbench simulate` runs made here.

Error is always the true one: target_rad - true_angle_rad (the emulator's angle against the
operator's target, the same yardstick for every controller; ADRC-EMC's own err_true in
session.json is against its smoothed reference x_ref1 instead).
"""

import argparse
import concurrent.futures as futures
import csv
import datetime
import json
import math
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

BAND_RAD = 0.002  # recovery band for disturbances, rad, around the undisturbed error level
STEP_BAND = 0.05  # settling band for target steps, fraction of the step
OVERSHOOT_LIMIT_PCT = 10.0
CONTROLLERS = ("adrc-emc", "pid", "ladrc")
LABEL = {"adrc-emc": "ADRC-EMC (Table 1)", "pid": "cascade PID (tuned)", "ladrc": "LADRC (tuned)"}
COLOR = {"adrc-emc": "tab:blue", "pid": "tab:red", "ladrc": "tab:green"}

# Tuning runs (nominal rig, seed 1).
TUNE_DIST = dict(profile="hold:value=0", duration=11.0, faults=["torque-step:0.2@6"], event=6.0)
TUNE_STEP = dict(profile="step:amp=0.1,at=5", duration=10.0, faults=[])

PID_KEYS = ("angle_p", "rate_p", "rate_i", "rate_d")
PID_RANGE = {"angle_p": (0.05, 100.0), "rate_p": (0.005, 20.0), "rate_i": (0.0, 100.0), "rate_d": (0.0, 2.0)}
PID_GRID = {
    "angle_p": [2.0, 4.0, 8.0, 16.0],
    "rate_p": [0.1, 0.2, 0.4, 0.8, 1.6],
    "rate_i": [0.3, 1.0, 3.0, 10.0],
    "rate_d": [0.0, 0.004, 0.016, 0.064],
}
LADRC_KEYS = ("controller_bandwidth", "observer_bandwidth")
LADRC_RANGE = {"controller_bandwidth": (0.1, 200.0), "observer_bandwidth": (0.1, 2000.0)}
LADRC_GRID = {
    "controller_bandwidth": [round(x, 3) for x in np.geomspace(0.5, 40.0, 14)],
    "observer_bandwidth": [round(x, 3) for x in np.geomspace(2.0, 200.0, 14)],
}

SQUARE = "square:low=0,high=0.1,period=8"
SWEEP = dict(profile="hold:value=0", duration=12.0, faults=["torque-step:0.2@6"], event=6.0)
SWEEP_INERTIA = [0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0, 1.25, 1.5, 1.75, 2.0, 2.5, 3.0]
SWEEP_POLE = [0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0, 1.25, 1.5, 2.0]
SCENARIOS = [
    dict(key="square", title="0 -> 0.1 rad square wave", profile=SQUARE, duration=20.0, kind="track"),
    dict(key="torque_step", title="0.2 N m torque step at hold (t = 8 s)", profile="hold:value=0",
         duration=14.0, faults=["torque-step:0.2@8"], kind="event", event=8.0, zoom=(7.0, 14.0)),
    dict(key="imbalance", title="constant imbalance torque 0.3 N m, hold (from loop closure)",
         profile="hold:value=0", duration=10.0, faults=["imbalance:0.3"], kind="engage", zoom=(2.5, 10.0)),
    dict(key="inertia_x0.5", title="plant inertia x0.5, square wave", profile=SQUARE, duration=20.0,
         faults=["inertia:0.5"], kind="track"),
    dict(key="inertia_x2", title="plant inertia x2, square wave", profile=SQUARE, duration=20.0,
         faults=["inertia:2"], kind="track"),
    dict(key="gyro_noise_x3", title="gyro noise x3, square wave", profile=SQUARE, duration=20.0,
         faults=["gyro-noise:3"], kind="track"),
    dict(key="actuator_pole_-30pct", title="actuator pole -30 % (rig 9.66 rad/s, model 13.8), square wave",
         profile=SQUARE, duration=20.0, sets=["rig.actuator_pole=9.66"], kind="track"),
    dict(key="jump_0.2", title="0.2 rad jump (saturates the command)", profile="step:amp=0.2,at=5",
         duration=10.0, kind="track", zoom=(4.5, 10.0)),
    dict(key="vibration", title="hold under vibration (imu.vibration_mps2 = 3, x10)", profile="hold:value=0",
         duration=10.0, sets=["imu.vibration_mps2=3"], kind="hold"),
]


class Runner:
    def __init__(self, axisbench, workdir, jobs):
        self.axisbench = axisbench
        self.workdir = workdir
        self.jobs = jobs
        self.count = 0
        self.cache = {}

    def run(self, controller, profile, duration, faults=(), sets=(), seed=1):
        key = (controller, profile, duration, tuple(faults), tuple(sets), seed)
        if key in self.cache:
            return self.cache[key]
        self.count += 1
        out = os.path.join(self.workdir, f"s{self.count:05d}")
        cmd = [self.axisbench, "simulate", "--controller", controller, "--profile", profile,
               "--duration", str(duration), "--seed", str(seed), "--out", out, "--no-report", "--quiet"]
        for f in faults:
            cmd += ["--fault", f]
        for s in sets:
            cmd += ["--set", s]
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode != 0:
            raise RuntimeError(f"{' '.join(cmd)} -> {proc.returncode}: {proc.stderr.strip()}")
        data = read_csv(os.path.join(out, "session.csv"))
        with open(os.path.join(out, "session.json")) as f:
            data["json"] = json.load(f)
        data["cmd"] = " ".join(cmd[1:]).replace(out, "DIR")
        shutil.rmtree(out, ignore_errors=True)
        self.cache[key] = data
        return data

    def map(self, fn, items):
        with futures.ThreadPoolExecutor(max_workers=self.jobs) as pool:
            return list(pool.map(fn, items))


def read_csv(path):
    with open(path, newline="") as f:
        reader = csv.reader(f)
        header = next(reader)
        rows = list(reader)
    col = {name: i for i, name in enumerate(header)}
    want = ["t_s", "target_rad", "true_angle_rad", "u_cmd_nm", "u_sat", "meas_angle_rad", "ref_angle_rad"]
    out = {name: np.array([float(r[col[name]]) for r in rows]) for name in want}
    out["active"] = np.array([r[col["state"]] == "closed_loop" for r in rows])
    return out


def last_exit_time(t, e, band, start):
    """Time after `start` at which |e| enters `band` for good; None if it ends outside."""
    sel = t >= start - 1e-9
    tt, ee = t[sel], np.abs(e[sel])
    if len(tt) == 0 or ee[-1] > band:
        return None
    outside = np.nonzero(ee > band)[0]
    if len(outside) == 0:
        return 0.0
    return float(tt[outside[-1] + 1] - start)


def step_segments(d):
    """(begin, end, from, to) of every target step inside the closed loop."""
    t, r, a = d["t_s"], d["target_rad"], d["active"]
    segs = []
    idx = [i for i in range(1, len(t)) if a[i] and a[i - 1] and abs(r[i] - r[i - 1]) > 1e-6]
    for n, i in enumerate(idx):
        end = idx[n + 1] if n + 1 < len(idx) else int(np.nonzero(a)[0][-1]) + 1
        segs.append((i, end, r[i - 1], r[i]))
    return segs


def step_metrics(d):
    t, y = d["t_s"], d["true_angle_rad"]
    res = []
    for b, e, r0, r1 in step_segments(d):
        span = r1 - r0
        direction = 1.0 if span > 0 else -1.0
        seg_t, seg_y = t[b:e], y[b:e]
        over = max(0.0, float(np.max(direction * (seg_y - r1)))) / abs(span) * 100.0
        settle = last_exit_time(seg_t, seg_y - r1, STEP_BAND * abs(span), t[b]) if e - b > 1 else None
        res.append(dict(t=float(t[b]), overshoot_pct=over, settling_s=settle))
    return res


def metrics(d, scenario):
    a = d["active"]
    t = d["t_s"][a]
    e = (d["target_rad"] - d["true_angle_rad"])[a]
    u = d["u_cmd_nm"][a]
    m = dict(err_max=float(np.max(np.abs(e))), err_rms=float(np.sqrt(np.mean(e ** 2))),
             u_peak=float(np.max(np.abs(u))), sat=float(np.mean(d["u_sat"][a])),
             u_rms=float(np.sqrt(np.mean(u ** 2))))
    em = (d["target_rad"] - d["meas_angle_rad"])[a]
    m["meas_err_max"] = float(np.max(np.abs(em)))
    m["meas_err_rms"] = float(np.sqrt(np.mean(em ** 2)))
    kind = scenario.get("kind")
    m["recovery"] = None
    m["overshoot"] = None
    if kind == "track":
        steps = step_metrics(d)
        m["overshoot"] = max(s["overshoot_pct"] for s in steps)
        settles = [s["settling_s"] for s in steps]
        m["recovery"] = None if any(s is None for s in settles) else max(settles)
    elif kind == "event":
        # Around the error level of the second before the event: the gyro-only angle estimate
        # drifts (bias walk) the same way for every controller, and that is not the recovery.
        base = float(np.mean(e[(t >= scenario["event"] - 1.0) & (t < scenario["event"])]))
        m["recovery"] = last_exit_time(t, e - base, BAND_RAD, scenario["event"])
    elif kind == "engage":
        base = float(np.mean(e[t >= t[-1] - 1.0]))  # the steady level it settles to
        m["recovery"] = last_exit_time(t, e - base, BAND_RAD, float(t[0]))
    return m


# ---------------------------------------------------------------- tuning

def tune_eval(runner, controller, gains):
    sets = [f"{controller}.{k}={v:.6g}" for k, v in gains.items()]
    dist = runner.run(controller, TUNE_DIST["profile"], TUNE_DIST["duration"], TUNE_DIST["faults"], sets)
    step = runner.run(controller, TUNE_STEP["profile"], TUNE_STEP["duration"], TUNE_STEP["faults"], sets)
    t = dist["t_s"]
    e = dist["target_rad"] - dist["true_angle_rad"]
    w = (t >= TUNE_DIST["event"]) & dist["active"]
    dt = float(t[1] - t[0])
    iae = float(np.sum(np.abs(e[w])) * dt)
    peak = float(np.max(np.abs(e[w])))
    quiet = (t >= 4.0) & (t < TUNE_DIST["event"]) & dist["active"]
    u_quiet_rms = float(np.std(dist["u_cmd_nm"][quiet]))
    sm = step_metrics(step)[0]
    feasible = (sm["overshoot_pct"] <= OVERSHOOT_LIMIT_PCT and sm["settling_s"] is not None
                and math.isfinite(iae) and peak < 0.3)
    return dict(gains=dict(gains), iae=iae, peak=peak, overshoot=sm["overshoot_pct"],
                settling=sm["settling_s"], u_quiet_rms=u_quiet_rms, feasible=feasible)


def cost(r):
    return r["iae"] if r["feasible"] else math.inf


def clamp(controller, k, v):
    lo, hi = (PID_RANGE if controller == "pid" else LADRC_RANGE)[k]
    return min(max(v, lo), hi)


def tune(runner, controller, log):
    keys = PID_KEYS if controller == "pid" else LADRC_KEYS
    grid = PID_GRID if controller == "pid" else LADRC_GRID
    points = [{}]
    for k in keys:
        points = [dict(p, **{k: v}) for p in points for v in grid[k]]
    evals = runner.map(lambda g: tune_eval(runner, controller, g), points)
    grid_evals = list(evals)
    feasible = [r for r in evals if r["feasible"]]
    if not feasible:
        raise RuntimeError(f"{controller}: no feasible grid point")
    best = min(feasible, key=cost)
    log.append(f"{controller}: grid of {len(points)} points, {len(feasible)} feasible, best IAE "
               f"{best['iae']:.5f} at {best['gains']}")
    # Coordinate search: multiply/divide each gain by f, accept the best improvement, shrink f.
    coord = []
    for f in (2.0, 1.41, 1.19, 1.09, 1.045):
        improved = True
        rounds = 0
        while improved and rounds < 6:
            improved = False
            rounds += 1
            cands = []
            for k in keys:
                base = best["gains"][k]
                options = [base * f, base / f] if base > 0 else [grid[k][1] / 4.0]
                for v in options:
                    g = dict(best["gains"])
                    g[k] = round(clamp(controller, k, v), 6)
                    if g != best["gains"]:
                        cands.append(g)
            res = runner.map(lambda g: tune_eval(runner, controller, g), cands)
            coord += res
            top = min(res, key=cost) if res else None
            if top is not None and cost(top) < cost(best) - 1e-9:
                best = top
                improved = True
    log.append(f"{controller}: coordinate search, {len(coord)} more evaluations, best IAE "
               f"{best['iae']:.5f} at {best['gains']} (overshoot {best['overshoot']:.2f} %)")
    return best, grid_evals, coord


# ---------------------------------------------------------------- robustness sweep

def sweep(runner, gain_sets, seed):
    """Max true error after a 0.2 N m step at hold, per controller, against the rig's inertia and
    actuator pole factors (the controllers' models unchanged)."""
    out = {}
    for what, factors in (("inertia", SWEEP_INERTIA), ("actuator_pole", SWEEP_POLE)):
        jobs = [(c, f) for c in CONTROLLERS for f in factors]

        def go(cf, what=what):
            c, f = cf
            faults = list(SWEEP["faults"])
            sets = list(gain_sets[c])
            if what == "inertia":
                faults.append(f"inertia:{f:g}")
            else:
                sets.append(f"rig.actuator_pole={13.8 * f:.6g}")
            d = runner.run(c, SWEEP["profile"], SWEEP["duration"], faults, sets, seed)
            a = d["active"]
            t = d["t_s"][a]
            e = (d["target_rad"] - d["true_angle_rad"])[a]
            tail = t >= t[-1] - 3.0
            wobble = float(np.std(e[tail]))
            sat_tail = float(np.mean(d["u_sat"][a][tail]))
            return dict(err_max=float(np.max(np.abs(e))), sat=float(np.mean(d["u_sat"][a])),
                        stable=wobble < BAND_RAD and sat_tail == 0.0 and float(np.max(np.abs(e))) < 0.3)

        res = dict(zip(jobs, runner.map(go, jobs)))
        out[what] = {c: [(f, res[(c, f)]) for f in factors] for c in CONTROLLERS}
    return out


def plot_sweep(path, sw):
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for ax, (what, label) in zip(axes, (("inertia", "rig inertia / model inertia (0.04 kg m^2)"),
                                         ("actuator_pole", "rig actuator pole / model pole (13.8 rad/s)"))):
        for c in CONTROLLERS:
            pts = sw[what][c]
            f = [p[0] for p in pts]
            y = [p[1]["err_max"] for p in pts]
            ax.plot(f, y, "-", color=COLOR[c], lw=1, label=LABEL[c])
            ax.plot([p[0] for p in pts if p[1]["stable"]], [p[1]["err_max"] for p in pts if p[1]["stable"]],
                    "o", color=COLOR[c], ms=4)
            ax.plot([p[0] for p in pts if not p[1]["stable"]],
                    [p[1]["err_max"] for p in pts if not p[1]["stable"]], "x", color=COLOR[c], ms=7, mew=2)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xticks([0.5, 0.7, 1, 1.5, 2, 3] if what == "inertia" else [0.5, 0.7, 1, 1.5, 2])
        ax.get_xaxis().set_major_formatter(matplotlib.ticker.ScalarFormatter())
        ax.set_xlabel(label)
        ax.set_ylabel("max |true error| (rad)")
        ax.grid(alpha=0.3, which="both")
    axes[0].legend(fontsize=8)
    fig.suptitle("Robustness: hold, 0.2 N m torque step at 6 s, seed 1 (x: sustained oscillation or "
                 "saturation in the last 3 s)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# ---------------------------------------------------------------- output

def fmt(v, spec, none="not settled"):
    if v is None:
        return none
    return format(v, spec)


def plot_scenario(path, scenario, runs):
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(9, 6), sharex=True, gridspec_kw=dict(height_ratios=[2, 1]))
    zoom = scenario.get("zoom")
    first = True
    for c in CONTROLLERS:
        d = runs[c]
        a = d["active"]
        t = d["t_s"]
        if first:
            ax1.plot(t[a], d["target_rad"][a], "k--", lw=1, label="target")
            first = False
        ax1.plot(t[a], d["true_angle_rad"][a], color=COLOR[c], lw=1.1, label=LABEL[c])
        ax2.plot(t[a], d["u_cmd_nm"][a], color=COLOR[c], lw=0.9, label=LABEL[c])
    ax2.axhline(1.5, color="grey", lw=0.6, ls=":")
    ax2.axhline(-1.5, color="grey", lw=0.6, ls=":")
    ax1.set_ylabel("true angle (rad)")
    ax2.set_ylabel("u_cmd (N m)")
    ax2.set_xlabel("t (s), session time; seed 1")
    ax1.set_title(scenario["title"])
    ax1.legend(loc="best", fontsize=8)
    ax1.grid(alpha=0.3)
    ax2.grid(alpha=0.3)
    if zoom:
        ax1.set_xlim(*zoom)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_tuning(path, ladrc_grid, ladrc_best):
    wcs = LADRC_GRID["controller_bandwidth"]
    wos = LADRC_GRID["observer_bandwidth"]
    z = np.full((len(wos), len(wcs)), np.nan)
    for r in ladrc_grid:
        i = wos.index(r["gains"]["observer_bandwidth"])
        j = wcs.index(r["gains"]["controller_bandwidth"])
        z[i, j] = math.log10(r["iae"]) if r["feasible"] else np.nan
    fig, ax = plt.subplots(figsize=(7, 5.5))
    im = ax.pcolormesh(np.arange(len(wcs) + 1), np.arange(len(wos) + 1), z, cmap="viridis", shading="flat")
    ax.set_xticks(np.arange(len(wcs)) + 0.5)
    ax.set_xticklabels([f"{w:.3g}" for w in wcs], rotation=60, fontsize=7)
    ax.set_yticks(np.arange(len(wos)) + 0.5)
    ax.set_yticklabels([f"{w:.3g}" for w in wos], fontsize=7)
    ax.set_xlabel("ladrc.controller_bandwidth (rad/s)")
    ax.set_ylabel("ladrc.observer_bandwidth (rad/s)")
    ax.set_title("LADRC grid: log10 IAE after a 0.2 N m step (blank: > 10 % overshoot\n"
                 f"or unsettled); refined optimum wc={ladrc_best['gains']['controller_bandwidth']:.3g}, "
                 f"wo={ladrc_best['gains']['observer_bandwidth']:.3g}", fontsize=9)
    fig.colorbar(im, ax=ax, label="log10 IAE (rad s)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--axisbench", required=True)
    ap.add_argument("--docs", required=True)
    ap.add_argument("--seeds", default="1,2,3")
    ap.add_argument("--jobs", type=int, default=2)
    args = ap.parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]
    t0 = time.time()
    figdir = os.path.join(args.docs, "figures")
    os.makedirs(figdir, exist_ok=True)
    work = tempfile.mkdtemp(prefix="axisbench-compare-")
    runner = Runner(os.path.abspath(args.axisbench), work, args.jobs)
    log = []
    try:
        probe = runner.run("adrc-emc", TUNE_STEP["profile"], TUNE_STEP["duration"])
        version = "axisbench " + str(probe["json"].get("software_version", "?"))
        tuned = {}
        searches = {}
        for c in ("pid", "ladrc"):
            best, grid_evals, coord = tune(runner, c, log)
            tuned[c] = best
            searches[c] = (grid_evals, coord)
            print(log[-2], "\n" + log[-1], flush=True)
        reference = tune_eval(runner, "adrc-emc", {})
        gain_sets = {"adrc-emc": [], "pid": [f"pid.{k}={v:.6g}" for k, v in tuned["pid"]["gains"].items()],
                     "ladrc": [f"ladrc.{k}={v:.6g}" for k, v in tuned["ladrc"]["gains"].items()]}
        n_tuning_runs = runner.count

        results = {}
        for sc in SCENARIOS:
            jobs = [(c, s) for c in CONTROLLERS for s in seeds]

            def go(cs, sc=sc):
                c, s = cs
                return runner.run(c, sc["profile"], sc["duration"], sc.get("faults", []),
                                  list(sc.get("sets", [])) + gain_sets[c], s)

            runs = dict(zip(jobs, runner.map(go, jobs)))
            results[sc["key"]] = {c: [metrics(runs[(c, s)], sc) for s in seeds] for c in CONTROLLERS}
            results[sc["key"]]["_cmd"] = {c: runs[(c, seeds[0])]["cmd"] for c in CONTROLLERS}
            plot_scenario(os.path.join(figdir, f"compare_{sc['key']}.png"), sc,
                          {c: runs[(c, seeds[0])] for c in CONTROLLERS})
            print(f"scenario {sc['key']}: done", flush=True)
        plot_tuning(os.path.join(figdir, "tuning_ladrc_grid.png"), searches["ladrc"][0], tuned["ladrc"])
        sw = sweep(runner, gain_sets, seeds[0])
        plot_sweep(os.path.join(figdir, "robustness_sweep.png"), sw)
        print("robustness sweep: done", flush=True)
        elapsed = time.time() - t0
        write_md(os.path.join(args.docs, "results.md"), version, seeds, tuned, reference, searches, log,
                 results, n_tuning_runs, runner.count, elapsed, sw)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    print(f"compare-controllers: {runner.count} simulate runs in {time.time() - t0:.0f} s", flush=True)


def agg(ms, key, how):
    vals = [m[key] for m in ms]
    if any(v is None for v in vals):
        n = sum(v is None for v in vals)
        good = [v for v in vals if v is not None]
        if not good:
            return None, f"not settled ({n}/{len(vals)} seeds)"
        return None, f"{max(good):.2f} s; {n}/{len(vals)} seeds not settled"
    if how == "mean":
        return float(np.mean(vals)), None
    return float(np.max(vals)), None


def write_md(path, version, seeds, tuned, reference, searches, log, results, n_tune, n_all, elapsed, sw):
    L = []
    L.append("# ADRC-EMC against the tuned baselines on the emulated rig\n")
    L.append("Generated by `scripts/compare-controllers.sh` "
             f"({datetime.datetime.now().astimezone().strftime('%Y-%m-%d %H:%M %Z')}, {version}, "
             f"{platform.node() or 'host'}; {n_all} `axisbench simulate` runs, {n_tune} of them for tuning, "
             f"{elapsed:.0f} s). Do not edit by hand: every number and figure below comes from those runs.\n")
    L.append("## How it is measured\n")
    L.append("- Plant: the in-process emulated rig of `axisbench simulate` (paper Table 1 rig, default config), "
             "same limits (torque limit 1.5 N m, ESC quantization) and the same seeds "
             f"({', '.join(map(str, seeds))}) for every controller. Control step T = 20 ms, IMU 200 Hz.")
    L.append("- **Error = true angle error from the emulator**: `target_rad - true_angle_rad`, over the "
             "closed-loop rows (the loop closes at t = 3 s after calibration and spool-up). It is taken against "
             "the operator's target for every controller (ADRC-EMC's `err_true` in session.json is against its "
             "smoothed guidance reference instead, which would flatter it on steps).")
    L.append(f"- Recovery: for target steps, the worst 5 % settling time over the scenario's steps (time until "
             f"|y - target| stays within 5 % of the step, true angle); for the torque step, the time after the "
             f"step until e stays within {BAND_RAD * 1e3:.0f} mrad of its mean over the second before the step; "
             f"for the imbalance, the time from the loop closure until e stays within {BAND_RAD * 1e3:.0f} mrad of "
             "its mean over the last second. (Bands are relative because the gyro-only angle estimate drifts "
             "with the emulated gyro bias walk, by a few mrad over a session, the same for every controller.) "
             "`not settled` = outside the band at the end of the segment.")
    L.append("- Peak command = max |u_cmd| (N m, after the torque limit); saturation fraction = share of "
             "closed-loop steps where the limit clipped the command.")
    L.append(f"- Each cell is the mean over the {len(seeds)} seeds (max error and peak command: the worst "
             "seed). Figures show seed 1.")
    L.append("- Square wave: `square:low=0,high=0.1,period=8` for 20 s (steps at 4, 8, 12, 16 s; period 8 so the "
             "loop closes on the low level and each level lasts 4 s).\n")

    L.append("## Tuned baseline gains\n")
    L.append("Search on the nominal rig, seed 1: cost = integral of |true error| (IAE, rad s) over the 5 s after "
             "a 0.2 N m torque step at hold (`hold:value=0 --fault torque-step:0.2@6 --duration 11`); "
             "constraint: overshoot <= 10 % and settled within 5 % on a 0.1 rad step "
             "(`step:amp=0.1,at=5 --duration 10`), true angle. First a full grid, then a coordinate search from "
             "the best feasible grid point (each gain multiplied and divided by f = 2, 1.41, 1.19, 1.09, 1.045 "
             "in turn, the best improving move kept until none improves), gains clamped to the config ranges. "
             "Not tuned (left at their defaults, the same limits for all): `pid.integrator_limit_nm` = 0.6, "
             "`pid.d_cutoff_hz` = 15, the torque limit.\n")
    L.append("| controller | gains | IAE after 0.2 N m step (rad s) | peak error (rad) | overshoot 0.1 rad step (%) "
             "| settling 5 % (s) | quiet-hold command std (N m) |")
    L.append("|---|---|---|---|---|---|---|")
    defaults = {"pid": "defaults: angle_p 4, rate_p 0.3, rate_i 0.6, rate_d 0.004",
                "ladrc": "defaults: controller_bandwidth 3, observer_bandwidth 20"}
    rows = [("adrc-emc", reference, "Table 1 (untouched)")]
    for c in ("pid", "ladrc"):
        rows.append((c, tuned[c], ", ".join(f"`{c}.{k}` = {v:.4g}" for k, v in tuned[c]["gains"].items())))
    for c, r, g in rows:
        L.append(f"| {LABEL[c]} | {g} | {r['iae']:.5f} | {r['peak']:.4f} | {r['overshoot']:.2f} | "
                 f"{fmt(r['settling'], '.2f')} | {r['u_quiet_rms']:.4f} |")
    L.append("")
    for c in ("pid", "ladrc"):
        grid_evals, coord = searches[c]
        L.append(f"- {c}: {defaults[c]}. " + " ".join(x for x in log if x.startswith(c + ":")).replace(c + ": ", ""))
        seen, top = set(), []
        for r in sorted([r for r in grid_evals + coord if r["feasible"]], key=cost):
            k = tuple(f"{v:.4g}" for v in r["gains"].values())
            if k not in seen:
                seen.add(k)
                top.append(r)
        top = top[:5]
        L.append(f"  Five best feasible points: " + "; ".join(
            "(" + ", ".join(f"{v:.4g}" for v in r["gains"].values()) + f") IAE {r['iae']:.5f}, OS {r['overshoot']:.1f} %"
            for r in top) + ".")
        inf = [r for r in grid_evals if not r["feasible"]]
        L.append(f"  {len(inf)} of {len(grid_evals)} grid points violated the constraint.")
    L.append("\n![LADRC tuning grid](figures/tuning_ladrc_grid.png)\n")

    L.append("## Results per scenario\n")
    for sc in SCENARIOS:
        res = results[sc["key"]]
        L.append(f"### {sc['title']}\n")
        extra = " ".join(f"--fault {f}" for f in sc.get("faults", [])) + " " + " ".join(
            f"--set {s}" for s in sc.get("sets", []))
        L.append(f"`axisbench simulate --profile {sc['profile']} --duration {sc['duration']:g} {extra.strip()}` "
                 "(+ the tuned `--set` gains for the baselines)\n")
        head = "| controller | max \\|e\\| (rad) | RMS e (rad) | recovery (s) | peak \\|u\\| (N m) | saturation fraction |"
        sep = "|---|---|---|---|---|---|"
        if sc["kind"] == "track":
            head += " worst overshoot (%) |"
            sep += "---|"
        if sc["key"] == "vibration":
            head += " accel-measured max \\|e\\| (rad) | accel-measured RMS e (rad) |"
            sep += "---|---|"
        L.append(head)
        L.append(sep)
        for c in CONTROLLERS:
            ms = res[c]
            emax, _ = agg(ms, "err_max", "max")
            erms, _ = agg(ms, "err_rms", "mean")
            if sc["kind"] == "hold":
                rec = "n/a (no event)"
            else:
                v, note = agg(ms, "recovery", "mean")
                rec = note if note else f"{v:.2f}"
            up, _ = agg(ms, "u_peak", "max")
            sat, _ = agg(ms, "sat", "mean")
            line = f"| {LABEL[c]} | {emax:.4f} | {erms:.5f} | {rec} | {up:.3f} | {sat:.4f} |"
            if sc["kind"] == "track":
                os_, _ = agg(ms, "overshoot", "max")
                line += f" {os_:.1f} |"
            if sc["key"] == "vibration":
                mm, _ = agg(ms, "meas_err_max", "max")
                mr, _ = agg(ms, "meas_err_rms", "mean")
                line += f" {mm:.4f} | {mr:.5f} |"
            L.append(line)
        if sc["key"] == "vibration":
            L.append("\nIn the emulator the vibration (`imu.vibration_mps2`) is added to the accelerometer only "
                     "(plant_emulator/src/imu_model.cpp), and the loop is gyro-only (DESIGN.md section 2): it "
                     "changes the accelerometer-measured error, not the true one. A real frame's vibration would "
                     "also reach the gyro; this scenario does not model that.")
        L.append(f"\n![{sc['title']}](figures/compare_{sc['key']}.png)\n")
    L.append("## Robustness margins\n")
    L.append("Hold, 0.2 N m torque step at 6 s, 12 s session, seed 1; the rig's inertia (`--fault inertia:F`) or "
             "actuator pole (`--set rig.actuator_pole=13.8*F`) scaled, every controller's model left at the "
             "nominal values. Stable = in the last 3 s the true error's standard deviation is below "
             f"{BAND_RAD * 1e3:.0f} mrad and the command never saturates.\n")
    for what, title in (("inertia", "inertia factor"), ("actuator_pole", "actuator pole factor")):
        factors = [f for f, _ in sw[what][CONTROLLERS[0]]]
        L.append(f"| {title} | " + " | ".join(f"{f:g}" for f in factors) + " |")
        L.append("|---|" + "---|" * len(factors))
        for c in CONTROLLERS:
            L.append(f"| {LABEL[c]} max \\|e\\| (rad) | " + " | ".join(
                f"{r['err_max']:.3f}" + ("" if r["stable"] else " **osc**") for _, r in sw[what][c]) + " |")
        L.append("")
        for c in CONTROLLERS:
            ok = [f for f, r in sw[what][c] if r["stable"]]
            if not ok:
                L.append(f"- {LABEL[c]}: not stable at any {title} tried")
                continue
            gaps = not all(r["stable"] for f, r in sw[what][c] if min(ok) <= f <= max(ok))
            L.append(f"- {LABEL[c]}: stable from {min(ok):g} to {max(ok):g} (of {factors[0]:g} to {factors[-1]:g} "
                     "tried)" + (", not at every factor in between" if gaps else ""))
        L.append("")
    L.append("![robustness](figures/robustness_sweep.png)\n")
    with open(path, "w") as f:
        f.write("\n".join(L) + "\n")


if __name__ == "__main__":
    sys.exit(main())
