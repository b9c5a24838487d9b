#!/usr/bin/env python3
"""ADRC-EMC against the two baselines on the emulated rig.

    tools/compare_controllers.py --axisbench BUILD/bench/axisbench --docs docs [--seeds 1,2,3]
                                 [--budget 300] [--jobs 2]

1. Tunes every tuned row with `axisbench tune --search` (the same budget, seed, cost and minimum
   margins for each: gain margin >= 2, phase margin >= 35 deg, the config's defaults): ADRC-EMC
   with the paper's internal model, ADRC-EMC with the exact one, the cascade PID, the LADRC.
   ADRC-EMC (Table 1) is the paper's gains, untouched.
2. Runs every scenario for every row with the same rig, limits and seeds, and the robustness
   sweep.
3. Writes docs/results.md, docs/results.json (per row: its gains as config overrides for
   `axisbench simulate --set`, its margins, each scenario's figures; per tuned row its search's
   front of peak against quiet-hold command std) and docs/figures/*.png (fronts.png: every
   row's front on one axes; results.md says, point by point, where one front beats another).
   Every number and curve comes from the `axisbench` runs made here.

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
# less any without a feasible design; the searched rows are searched in this order (the cascade
# before the Kalman quiet search, whose row is its front's point at the cascade's noise).
ROWS = ["adrc-emc-table1", "adrc-emc-tuned", "adrc-emc-exact-tuned", "pid", "adrc-emc-kalman-tuned",
        "adrc-emc-kalman-quiet", "ladrc"]
CONTROLLER = {"adrc-emc-table1": "adrc-emc", "adrc-emc-tuned": "adrc-emc",
              "adrc-emc-exact-tuned": "adrc-emc", "adrc-emc-kalman-tuned": "adrc-emc",
              "adrc-emc-kalman-quiet": "adrc-emc", "pid": "pid", "ladrc": "ladrc"}
LABEL = {"adrc-emc-table1": "ADRC-EMC (Table 1)", "adrc-emc-tuned": "ADRC-EMC (tuned)",
         "adrc-emc-exact-tuned": "ADRC-EMC exact model (tuned)",
         "adrc-emc-kalman-tuned": "ADRC-EMC Kalman predictor (tuned)",
         "adrc-emc-kalman-quiet": "ADRC-EMC Kalman predictor (quiet search, at the cascade's noise)",
         "pid": "cascade PID (tuned)", "ladrc": "LADRC (tuned)"}
COLOR = {"adrc-emc-table1": "tab:blue", "adrc-emc-tuned": "tab:purple",
         "adrc-emc-exact-tuned": "tab:orange", "adrc-emc-kalman-tuned": "tab:brown",
         "adrc-emc-kalman-quiet": "tab:olive", "pid": "tab:red", "ladrc": "tab:green"}
# What each tuned row's search starts from (besides --controller): the exact row's model; the
# Kalman rows' predictor design (with the rejection lead and the command filter searched too);
# the LADRC's actuator model.
KALMAN_SETS = ["control.internal_model=exact", "control.predictor_design=kalman"]
SEARCH_SETS = {"adrc-emc-tuned": [], "adrc-emc-exact-tuned": ["control.internal_model=exact"],
               "adrc-emc-kalman-tuned": KALMAN_SETS, "adrc-emc-kalman-quiet": KALMAN_SETS, "pid": [],
               "ladrc": ["ladrc.actuator_speedup=4"]}
# The quiet search weighs the quiet-hold std 5x more (--noise-scale 0.002 N m against the default
# 0.01), which puts its candidates at the quiet end of the front, where the cascade is.
SEARCH_ARGS = {"adrc-emc-kalman-quiet": ["--noise-scale", "0.002"]}
TUNED_ADRC = ("adrc-emc-tuned", "adrc-emc-exact-tuned", "adrc-emc-kalman-tuned", "adrc-emc-kalman-quiet")
# Every comparison run, every row alike: the tracking-error monitor (0.1 rad by default) would
# abort the cascade and the LADRC at every 0.1 rad target step, whose whole size is their
# tracking error at once (ADRC-EMC's is against its smoothed reference): a safety limit, not a
# figure of merit. The searches keep the default (their target step is 0.05 rad).
# The tilt limit goes up with it (0.35 -> 0.55 rad, the stops at 0.7): a target within the
# tracking limit of the tilt limit is refused (an error the tracking monitor accepts would trip
# the tilt monitor), and the 0.2 rad jump needs 0.2 + 0.3 rad.
BENCH_SETS = ("safety.tracking_error_limit_rad=0.3", "safety.tilt_limit_rad=0.55")
MIN_GAIN_MARGIN = 2.0  # the config's defaults, which every search is held to
MIN_PHASE_MARGIN_DEG = 35.0

SQUARE = "square:low=0,high=0.1,period=6"  # the loop closes at ~6.0 s: on a low level
SWEEP = dict(profile="hold:value=0", duration=15.0, faults=["torque-step:0.2@9"], event=9.0)
SWEEP_INERTIA = [0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0, 1.25, 1.5, 1.75, 2.0, 2.5, 3.0]
SWEEP_POLE = [0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0, 1.25, 1.5, 2.0]
SCENARIOS = [
    dict(key="square", title="0 -> 0.1 rad square wave", profile=SQUARE, duration=24.0, kind="track"),
    dict(key="torque_step", title="0.2 N m torque step at hold (t = 8 s)", profile="hold:value=0",
         duration=14.0, faults=["torque-step:0.2@8"], kind="event", event=8.0, zoom=(7.0, 14.0)),
    dict(key="imbalance", title="constant imbalance torque 0.3 N m, hold (from loop closure)",
         profile="hold:value=0", duration=10.0, faults=["imbalance:0.3"], kind="engage", zoom=(2.5, 10.0)),
    dict(key="inertia_x0.5", title="plant inertia x0.5, square wave", profile=SQUARE, duration=24.0,
         faults=["inertia:0.5"], kind="track"),
    dict(key="inertia_x2", title="plant inertia x2, square wave", profile=SQUARE, duration=24.0,
         faults=["inertia:2"], kind="track"),
    dict(key="gyro_noise_x3", title="gyro noise x3, square wave", profile=SQUARE, duration=24.0,
         faults=["gyro-noise:3"], kind="track"),
    dict(key="actuator_pole_-30pct", title="actuator pole -30 % (rig 9.66 rad/s, model 13.8), square wave",
         profile=SQUARE, duration=24.0, sets=["rig.actuator_pole=9.66"], kind="track"),
    dict(key="jump_0.2", title="0.2 rad jump (saturates the command)", profile="step:amp=0.2,at=9",
         duration=14.0, kind="track", zoom=(8.5, 14.0)),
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
        for s in list(sets) + list(BENCH_SETS):
            cmd += ["--set", s]
        proc = subprocess.run(cmd, capture_output=True, text=True)
        # 3: a monitor aborted the session (e.g. the tracking-error limit); 4: a pre-arm check
        # refused it (e.g. the calibration under gyro noise x3): results, kept and marked.
        if proc.returncode not in (0, 3, 4):
            raise RuntimeError(f"{' '.join(cmd)} -> {proc.returncode}: {proc.stderr.strip()}")
        data = read_csv(os.path.join(out, "session.csv"))
        data["aborted"] = proc.returncode in (3, 4)
        data["abort_reason"] = proc.stderr.strip().splitlines()[-1] if proc.returncode else None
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
    if not a.any():  # aborted before the loop closed
        nan = float("nan")
        return dict(err_max=nan, err_rms=nan, u_peak=nan, sat=nan, u_rms=nan, meas_err_max=nan,
                    meas_err_rms=nan, recovery=None, overshoot=0.0, aborted=True,
                    abort_reason=d.get("abort_reason"))
    t = d["t_s"][a]
    e = (d["target_rad"] - d["true_angle_rad"])[a]
    u = d["u_cmd_nm"][a]
    m = dict(err_max=float(np.max(np.abs(e))), err_rms=float(np.sqrt(np.mean(e ** 2))),
             u_peak=float(np.max(np.abs(u))), sat=float(np.mean(d["u_sat"][a])),
             u_rms=float(np.sqrt(np.mean(u ** 2))))
    em = (d["target_rad"] - d["meas_angle_rad"])[a]
    m["aborted"] = bool(d.get("aborted"))
    m["abort_reason"] = d.get("abort_reason")
    m["meas_err_max"] = float(np.max(np.abs(em)))
    m["meas_err_rms"] = float(np.sqrt(np.mean(em ** 2)))
    kind = scenario.get("kind")
    m["recovery"] = None
    m["overshoot"] = None
    if kind == "track":
        steps = step_metrics(d)
        m["overshoot"] = max((s["overshoot_pct"] for s in steps), default=0.0)
        settles = [s["settling_s"] for s in steps]
        m["recovery"] = None if (not settles or any(s is None for s in settles)) else max(settles)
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

def parse_value(text):
    """A --set value as JSON (numbers, arrays, quoted strings), else the bare word."""
    try:
        return json.loads(text)
    except ValueError:
        return text


def search(axisbench, row, budget, jobs, workdir, log):
    """`axisbench tune --search --front` for one tuned row; returns (overrides, search.json with
    its front.json under "front", seconds)."""
    cache = os.environ.get("SEARCH_CACHE")  # reuse a finished search of the same budget (a rerun)
    out = os.path.join(cache or workdir, f"search-{row}-{budget}")
    cmd = [axisbench, "tune", "--search", "--controller", CONTROLLER[row], "--budget", str(budget),
           "--jobs", str(jobs), "--seed", "1", "--front", "--out", out]
    for st in SEARCH_SETS[row]:
        cmd += ["--set", st]
    cmd += SEARCH_ARGS.get(row, [])
    t0 = time.time()
    if cache and all(os.path.exists(os.path.join(out, f)) for f in ("search.json", "front.json")):
        proc = subprocess.CompletedProcess(cmd, 0 if os.path.exists(os.path.join(out, "tune-plan.toml")) else 4)
        took = float(open(os.path.join(out, "seconds")).read()) if os.path.exists(os.path.join(out, "seconds")) else 0.0
    else:
        proc = subprocess.run(cmd, capture_output=True, text=True)
        took = time.time() - t0
        if os.path.isdir(out):
            with open(os.path.join(out, "seconds"), "w") as f:
                f.write(f"{took:.1f}\n")
    if proc.returncode == 4 and os.path.exists(os.path.join(out, "search.json")):
        # No feasible candidate: the row is reported as such, with how close the search came.
        sj = read_search(out)
        margined = [e for e in sj["evaluations"] if e["reason"] and not e["reason"].startswith("stability margins")]
        close = min(sj["evaluations"], key=lambda e: e["violation"])
        log.append(f"{row}: `axisbench tune --search --controller {CONTROLLER[row]} --budget {budget} --seed 1"
                   + "".join(f" --set {x}" for x in SEARCH_SETS[row]) + "".join(f" {x}" for x in SEARCH_ARGS.get(row, [])) + "".join(f" {x}" for x in SEARCH_ARGS.get(row, []))
                   + f"`: {len(sj['evaluations'])} candidates, **none feasible** ({len(margined)} met the minimum "
                   f"margins but failed in simulation; the closest: {close['reason']}); {took:.0f} s")
        print(log[-1], flush=True)
        return None, sj, took
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} -> {proc.returncode}: {proc.stderr.strip()}\n{proc.stdout[-2000:]}")
    sj = read_search(out)
    best = sj["evaluations"][sj["ranking"][0]]
    overrides = {}
    for o in best["overrides"]:
        k, v = o.split("=", 1)
        overrides[k] = parse_value(v)
    feasible = sum(1 for e in sj["evaluations"] if e["feasible"])
    log.append(f"{row}: `axisbench tune --search --controller {CONTROLLER[row]} --budget {budget} --seed 1"
               + "".join(f" --set {x}" for x in SEARCH_SETS[row]) + "".join(f" {x}" for x in SEARCH_ARGS.get(row, []))
               + f"`: {len(sj['evaluations'])} candidates, {feasible} feasible, {took:.0f} s; best J "
               f"{best['cost']:.4f}")
    print(log[-1], flush=True)
    return overrides, sj, took


def overrides_of(override_list):
    out = {}
    for o in override_list:
        k, v = o.split("=", 1)
        out[k] = parse_value(v)
    return out


def quiet_front_point(searches, log):
    """The Kalman quiet search's front point with the smallest peak among those no noisier at the
    quiet hold than the tuned cascade (its search's best), or None."""
    kalman, pid = searches.get("adrc-emc-kalman-quiet"), searches.get("pid")
    if not kalman or kalman[0] is None or not pid or pid[0] is None:
        return None
    best_pid = pid[1]["evaluations"][pid[1]["ranking"][0]]["figures"][0]["quiet_u_std_nm"]
    quiet = [p for p in kalman[1]["front"]["points"] if p["quiet_u_std_nm"] <= best_pid]
    if not quiet:
        log.append(f"adrc-emc-kalman-quiet: no point of the quiet search's front is as quiet as the cascade "
                   f"({best_pid:.4f} N m)")
        return None
    p = min(quiet, key=lambda q: q["peak_rad"])
    log.append(f"adrc-emc-kalman-quiet: {p['name']} of the quiet search's front, the smallest peak "
               f"({1e3 * p['peak_rad']:.1f} mrad) at a quiet-hold std ({p['quiet_u_std_nm']:.4f} N m) no "
               f"higher than the tuned cascade's search figure ({best_pid:.4f} N m)")
    print(log[-1], flush=True)
    return overrides_of(p["overrides"])


def read_search(folder):
    """A search folder's search.json, with its front.json under "front"."""
    with open(os.path.join(folder, "search.json")) as f:
        sj = json.load(f)
    with open(os.path.join(folder, "front.json")) as f:
        sj["front"] = json.load(f)
    return sj


def set_args(overrides):
    """The --set assignments of a row for `simulate --controller C` (the controller itself is
    given by --controller, so it is left out here)."""
    return [f"{k}={json.dumps(v) if not isinstance(v, str) else v}" for k, v in overrides.items()
            if k != "control.controller"]


def design_margins(axisbench, overrides, workdir):
    """`axisbench design --json` margins of a row's design."""
    out = tempfile.mkdtemp(prefix="design-", dir=workdir)
    os.rmdir(out)
    cmd = [axisbench, "design", "--json", "--no-figures", "--out", out]
    for k, v in overrides.items():
        cmd += ["--set", f"{k}={json.dumps(v) if not isinstance(v, str) else v}"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode not in (0, 4):
        raise RuntimeError(f"{' '.join(cmd)} -> {proc.returncode}: {proc.stderr.strip()}")
    shutil.rmtree(out, ignore_errors=True)
    return json.loads(proc.stdout)["designs"][0]["margins"]


def tune_eval(runner, row, sets, closure):
    """The search's own figures (bench/procedures/tune_search.hpp), for every row alike: a 0.2 N m
    torque step 3 s after the loop closes (IAE and peak over 5 s, command std over the quiet hold
    from closure + 1 s), a 0.05 rad target step 2 s after it (overshoot, 5 % settling)."""
    c = CONTROLLER[row]
    event = closure + 3.0
    dist = runner.run(c, "hold:value=0", round(event + 5.0, 3), [f"torque-step:0.2@{event:g}"], sets)
    step = runner.run(c, f"step:amp=0.05,at={closure + 2.0:g}", round(closure + 7.0, 3), [], sets)
    t = dist["t_s"]
    e = dist["target_rad"] - dist["true_angle_rad"]
    w = (t >= event - 1e-9) & dist["active"]
    dt = float(t[1] - t[0])
    quiet = (t >= closure + 1.0) & (t < event) & dist["active"]
    sm = step_metrics(step)[0]
    return dict(iae=float(np.sum(np.abs(e[w])) * dt), peak=float(np.max(np.abs(e[w]))),
                overshoot=sm["overshoot_pct"], settling=sm["settling_s"],
                u_quiet_std=float(np.std(dist["u_cmd_nm"][quiet])))


# ---------------------------------------------------------------- fronts

def front_points(searches):
    """Every tuned row's front (tune --search --front: seed 1, nominal rig), by peak; rows with
    no feasible candidate left out."""
    return {row: sj["front"]["points"] for row, (_, sj, _) in searches.items() if sj["front"]["points"]}


def point_name(p):
    return p["name"] or f"evaluation {p['evaluation']} (not in front-plan.toml)"


def point_text(p):
    return f"{point_name(p)} ({1e3 * p['peak_rad']:.1f} mrad, {p['quiet_u_std_nm']:.4f} N m)"


def beaters(p, front):
    """The points of `front` with both a lower peak and a lower quiet-hold std than `p`."""
    return [q for q in front if q["peak_rad"] < p["peak_rad"] and q["quiet_u_std_nm"] < p["quiet_u_std_nm"]]


def plot_fronts(path, fronts, searches):
    """Every tuned row's front on one axes, each row's best-cost candidate (its tuned gains) a star."""
    fig, ax = plt.subplots(figsize=(8, 5))
    for row, pts in fronts.items():
        ax.step([1e3 * p["peak_rad"] for p in pts], [p["quiet_u_std_nm"] for p in pts], "-o", where="post",
                color=COLOR[row], ms=4, lw=1.2, label=f"{LABEL[row]}: {len(pts)} points")
        best = searches[row][1]["front"]["best_cost"]
        ax.plot([1e3 * best["peak_rad"]], [best["quiet_u_std_nm"]], "*", color=COLOR[row], ms=13, mec="k")
    ax.plot([], [], "*", color="0.6", mec="k", ms=11, label="a row's best-cost candidate (its tuned gains)")
    ax.set_xlabel("peak true error after the 0.2 N m torque step (mrad), nominal rig, seed 1")
    ax.set_ylabel("quiet-hold command std (N m)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("Fronts of tune --search --front (same budget, cost, margins and constraints for every row)",
                 fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def front_pair_lines(b, a, fronts):
    """Whether front `a` beats each point of front `b`, said as a sentence."""
    pts = fronts[b]
    unbeaten = [p for p in pts if not beaters(p, fronts[a])]
    n, k = len(pts), len(pts) - len(unbeaten)
    head = f"- {LABEL[a]} against {LABEL[b]}: {k} of {n} points of {LABEL[b]}'s front {'is' if k == 1 else 'are'} " \
           f"beaten by a point of {LABEL[a]}'s (both a lower peak and a lower std)"
    if not unbeaten:
        return [head + f": **{LABEL[a]}'s front dominates {LABEL[b]}'s over its whole range** (peak "
                f"{1e3 * pts[0]['peak_rad']:.1f}-{1e3 * pts[-1]['peak_rad']:.1f} mrad)."]
    if k == 0:
        return [head + f": **none**; {LABEL[a]}'s front dominates no part of {LABEL[b]}'s."]
    shown = ", ".join(point_text(p) for p in unbeaten[:6]) + (f" and {len(unbeaten) - 6} more" if len(unbeaten) > 6 else "")
    return [head + f"; **not over {LABEL[b]}'s whole range**: no {LABEL[a]} point beats {shown}."]


def front_table(b, fronts):
    """Point by point: for each point of `b`'s front, the points of every other front that beat it."""
    others = [a for a in fronts if a != b]
    L = [f"| {LABEL[b]} front point | peak (mrad) | quiet std (N m) | "
         + " | ".join(f"beaten by {LABEL[a]}" for a in others) + " |",
         "|---|---|---|" + "---|" * len(others)]
    for p in fronts[b]:
        cells = []
        for a in others:
            by = beaters(p, fronts[a])
            names = ", ".join(point_name(q) for q in by[:4]) + (f" +{len(by) - 4}" if len(by) > 4 else "")
            cells.append(f"yes: {names}" if by else "no")
        L.append(f"| {point_name(p)} | {1e3 * p['peak_rad']:.2f} | {p['quiet_u_std_nm']:.4f} | " + " | ".join(cells) + " |")
    return L + [""]


def front_lines(fronts, searches, budget):
    """The section of results.md that compares the fronts, point by point."""
    L = ["## The trade-off as fronts\n",
         f"Each tuned row's search above ran with `--front` (`axisbench tune --search --front --budget {budget} "
         "--seed 1`; docs/design.md, \"Model-based gain search\"): its front is every feasible candidate (the "
         "ranking's feasibility: the minimum margins and every constraint of the search, the robustness rigs "
         "included) that no other feasible candidate of the same search beats on both the peak true error after "
         "the 0.2 N m torque step and the quiet-hold command std. Both figures are the search's own runs on the "
         "nominal rig, session seed 1, one run per candidate (the goal table above takes the worst of the seeds, "
         "for the tuned gains only, so a row's numbers there differ). A point of one front is **beaten** by "
         "another front when some point of that front has both a strictly lower peak and a strictly lower std; "
         "points are named as in each search's front-plan.toml (their gains: docs/results.json, `fronts`). The "
         "star of each row is its best-cost candidate, the tuned gains of the tables above; the cost weighs in "
         "IAE and the robustness rigs too, so it need not be on the front.\n"]
    L.append("| row | front points | of feasible gain sets | peak (mrad) | quiet std (N m) | best-cost candidate on the front |")
    L.append("|---|---|---|---|---|---|")
    for row, (_, sj, _) in searches.items():
        fr, pts = sj["front"], sj["front"]["points"]
        if not pts:
            L.append(f"| {LABEL[row]} | 0 | 0 | none feasible | | |")
            continue
        L.append(f"| {LABEL[row]} | {len(pts)} | {fr['feasible_gain_sets']} | {1e3 * pts[0]['peak_rad']:.1f} - "
                 f"{1e3 * pts[-1]['peak_rad']:.1f} | {pts[-1]['quiet_u_std_nm']:.4f} - {pts[0]['quiet_u_std_nm']:.4f} | "
                 + ("yes" if fr["best_cost"]["on_front"] else "no") + " |")
    L.append("")
    if len(fronts) < 2:
        L.append("Fewer than two rows have a front: nothing to compare.\n")
        return L
    for b in fronts:
        for a in fronts:
            if a != b:
                L.extend(front_pair_lines(b, a, fronts))
    L.append("")
    for b in fronts:
        L.extend(front_table(b, fronts))
    L.append("![fronts](figures/fronts.png)\n")
    return L


# ---------------------------------------------------------------- robustness sweep

def sweep(runner, gain_sets, seed):
    """Max true error after a 0.2 N m step at hold, per controller, against the rig's inertia and
    actuator pole factors (the controllers' models unchanged)."""
    out = {}
    for what, factors in (("inertia", SWEEP_INERTIA), ("actuator_pole", SWEEP_POLE)):
        jobs = [(c, f) for c in ROWS for f in factors]

        def go(cf, what=what):
            c, f = cf
            faults = list(SWEEP["faults"])
            sets = list(gain_sets[c])
            if what == "inertia":
                faults.append(f"inertia:{f:g}")
            else:
                sets.append(f"rig.actuator_pole={13.8 * f:.6g}")
            d = runner.run(CONTROLLER[c], SWEEP["profile"], SWEEP["duration"], faults, sets, seed)
            a = d["active"]
            if not a.any():
                return dict(err_max=float("nan"), sat=float("nan"), stable=False)
            t = d["t_s"][a]
            e = (d["target_rad"] - d["true_angle_rad"])[a]
            tail = t >= t[-1] - 3.0
            wobble = float(np.std(e[tail]))
            sat_tail = float(np.mean(d["u_sat"][a][tail]))
            return dict(err_max=float(np.max(np.abs(e))), sat=float(np.mean(d["u_sat"][a])),
                        stable=(not d["aborted"]) and wobble < BAND_RAD and sat_tail == 0.0
                        and float(np.max(np.abs(e))) < 0.3)

        res = dict(zip(jobs, runner.map(go, jobs)))
        out[what] = {c: [(f, res[(c, f)]) for f in factors] for c in ROWS}
    return out


def plot_sweep(path, sw):
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for ax, (what, label) in zip(axes, (("inertia", "rig inertia / model inertia (0.04 kg m^2)"),
                                         ("actuator_pole", "rig actuator pole / model pole (13.8 rad/s)"))):
        for c in ROWS:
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
    fig.suptitle(f"Robustness: hold, 0.2 N m torque step at {SWEEP['event']:g} s, seed 1 (x: sustained oscillation or "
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
    for c in ROWS:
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


def plot_search(path, searches):
    """Best feasible cost so far against candidates evaluated, per tuned row."""
    fig, ax = plt.subplots(figsize=(7, 4.2))
    for row, (_, sj, _) in searches.items():
        best, xs, ys = math.inf, [], []
        for i, e in enumerate(sj["evaluations"]):
            if e["feasible"] and e["cost"] < best:
                best = e["cost"]
            if math.isfinite(best):
                xs.append(i + 1)
                ys.append(best)
        ax.plot(xs, ys, color=COLOR[row], lw=1.2, label=LABEL[row])
    ax.set_xlabel("candidates evaluated (tune --search, seed 1)")
    ax.set_ylabel("best feasible cost J")
    ax.set_yscale("log")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    ax.set_title("Gain search progress (same budget, cost and minimum margins for every row)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--axisbench", required=True)
    ap.add_argument("--docs", required=True)
    ap.add_argument("--seeds", default="1,2,3")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--budget", type=int, default=300, help="tune --search candidates per tuned row")
    args = ap.parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]
    t0 = time.time()
    figdir = os.path.join(args.docs, "figures")
    os.makedirs(figdir, exist_ok=True)
    work = tempfile.mkdtemp(prefix="axisbench-compare-")
    axisbench = os.path.abspath(args.axisbench)
    runner = Runner(axisbench, work, args.jobs)
    log = []
    try:
        probe = runner.run("adrc-emc", "hold:value=0", 10.0)
        version = "axisbench " + str(probe["json"].get("software_version", "?"))
        closure = float(probe["t_s"][probe["active"]][0])
        searches = {}
        overrides = {"adrc-emc-table1": {"control.controller": "adrc-emc"}}
        for row in list(ROWS[1:]):
            ov, sj, took = search(axisbench, row, args.budget, args.jobs, work, log)
            searches[row] = (ov, sj, took)
            if row == "adrc-emc-kalman-quiet" and ov is not None:
                ov = quiet_front_point(searches, log)
            if ov is None:
                ROWS.remove(row)
            else:
                overrides[row] = ov
        search_seconds = sum(x[2] for x in searches.values())
        gain_sets = {row: set_args(overrides[row]) for row in ROWS}
        margins = {row: design_margins(axisbench, overrides[row], work) for row in ROWS}
        tuning = {row: tune_eval(runner, row, gain_sets[row], closure) for row in ROWS}

        results = {}
        for sc in SCENARIOS:
            jobs = [(c, s) for c in ROWS for s in seeds]

            def go(cs, sc=sc):
                c, s = cs
                return runner.run(CONTROLLER[c], sc["profile"], sc["duration"], sc.get("faults", []),
                                  list(sc.get("sets", [])) + gain_sets[c], s)

            runs = dict(zip(jobs, runner.map(go, jobs)))
            results[sc["key"]] = {c: [metrics(runs[(c, s)], sc) for s in seeds] for c in ROWS}
            results[sc["key"]]["_cmd"] = {c: runs[(c, seeds[0])]["cmd"] for c in ROWS}
            plot_scenario(os.path.join(figdir, f"compare_{sc['key']}.png"), sc,
                          {c: runs[(c, seeds[0])] for c in ROWS})
            print(f"scenario {sc['key']}: done", flush=True)
        plot_search(os.path.join(figdir, "tuning_search.png"), searches)
        fronts = front_points(searches)
        plot_fronts(os.path.join(figdir, "fronts.png"), fronts, searches)
        sw = sweep(runner, gain_sets, seeds[0])
        plot_sweep(os.path.join(figdir, "robustness_sweep.png"), sw)
        print("robustness sweep: done", flush=True)
        elapsed = time.time() - t0
        write_json(os.path.join(args.docs, "results.json"), version, seeds, args.budget, overrides, margins,
                   tuning, results, sw, closure, fronts)
        write_md(os.path.join(args.docs, "results.md"), version, seeds, args.budget, overrides, margins, tuning,
                 searches, log, results, runner.count, elapsed, search_seconds, sw, closure)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    print(f"compare-controllers: {runner.count} simulate runs and {len(ROWS) - 1} searches in "
          f"{time.time() - t0:.0f} s", flush=True)


def write_json(path, version, seeds, budget, overrides, margins, tuning, results, sw, closure, fronts):
    rows = []
    for row in ROWS:
        scen = {}
        for sc in SCENARIOS:
            ms = results[sc["key"]][row]
            scen[sc["key"]] = dict(per_seed=ms, command=results[sc["key"]]["_cmd"][row])
        rows.append(dict(key=row, label=LABEL[row], controller=CONTROLLER[row], overrides=overrides[row],
                         margins={k: margins[row].get(k) for k in ("status", "gain_margin", "phase_margin_deg",
                                                                   "delay_margin_s", "sensitivity_peak")},
                         tuning_figures=tuning[row], scenarios=scen,
                         robustness={what: [dict(factor=f, **r) for f, r in sw[what][row]]
                                     for what in ("inertia", "actuator_pole")}))
    doc = dict(generated_by="scripts/compare-controllers.sh", version=version, seeds=seeds,
               search_budget=budget, min_gain_margin=MIN_GAIN_MARGIN, min_phase_margin_deg=MIN_PHASE_MARGIN_DEG,
               loop_closure_s=closure,
               rerun="axisbench simulate --set KEY=VALUE for each entry of a row's overrides "
                     "(arrays and strings as JSON) and of bench_sets, plus the scenario's command "
                     "(--profile/--duration/--fault/--seed)",
               bench_sets=list(BENCH_SETS),
               rows=rows,
               fronts={row: [dict(p, label=LABEL[row]) for p in pts] for row, pts in fronts.items()})
    with open(path, "w") as f:
        json.dump(doc, f, indent=1)
        f.write("\n")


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


def gains_text(overrides):
    skip = ("control.controller", "control.inertia", "control.actuator_pole")
    parts = []
    for k, v in overrides.items():
        if k in skip:
            continue
        if isinstance(v, list):
            v = "[" + ", ".join(f"{x:.4g}" for x in v) + "]"
        elif isinstance(v, float):
            v = f"{v:.4g}"
        parts.append(f"`{k}` = {v}")
    return ", ".join(parts) if parts else "Table 1 (untouched)"


def margin_text(m):
    if m.get("status") != "stable":
        return "unstable"
    gm = m.get("gain_margin")
    pm = m.get("phase_margin_deg")
    gm_s = "inf" if gm in (None, "inf") else f"{gm:.2f}"
    pm_s = "-" if pm is None else f"{pm:.1f}"
    return gm_s, pm_s


def stable_range(sw_row):
    ok = [f for f, r in sw_row if r["stable"]]
    if not ok:
        return None
    return min(ok), max(ok)


def goal_lines(results, tuning, margins, sw):
    """The goal of docs/results.md, measured: tuned ADRC-EMC against the tuned cascade."""
    L = ["## Goal (issue 15), as measured\n"]
    peak = {row: max(m["err_max"] for m in results["torque_step"][row]) for row in ROWS}
    L.append("| row | peak error, 0.2 N m step at hold (rad, worst seed) | ratio to the tuned cascade | quiet-hold "
             "command std (N m) | stable inertia range | gain margin | phase margin (deg) |")
    L.append("|---|---|---|---|---|---|---|")
    for row in ROWS:
        rng = stable_range(sw["inertia"][row])
        m = margin_text(margins[row])
        gm, pm = (m, m) if isinstance(m, str) else m
        L.append(f"| {LABEL[row]} | {peak[row]:.4f} | {(peak[row] / peak['pid']) if 'pid' in peak else float('nan'):.2f} | {tuning[row]['u_quiet_std']:.4f} | "
                 + (f"x{rng[0]:g} - x{rng[1]:g}" if rng else "none") + f" | {gm} | {pm} |")
    L.append("")
    tuned = [r for r in TUNED_ADRC if r in ROWS]
    if "pid" not in ROWS or not tuned:
        L.append("No feasible tuned cascade or tuned ADRC-EMC: the goal cannot be measured (see the search lines above).")
        return L
    # The goal: quiet-hold command std <= the cascade's and peak <= 0.8 x the cascade's (worst seed).
    quiet_pid = tuning["pid"]["u_quiet_std"]
    for row in tuned:
        ratio = peak[row] / peak["pid"]
        quieter = tuning[row]["u_quiet_std"] <= quiet_pid
        L.append(f"- {LABEL[row]}: peak ratio {ratio:.2f} (goal <= 0.8), quiet-hold command std "
                 f"{tuning[row]['u_quiet_std']:.4f} against {quiet_pid:.4f} N m "
                 f"({'no higher' if quieter else 'higher'}): "
                 + ("**goal met**" if quieter and ratio <= 0.8 else "goal not met"))
    met = any(tuning[r]["u_quiet_std"] <= quiet_pid and peak[r] / peak["pid"] <= 0.8 for r in tuned)
    L.append("")
    L.append("**Goal met** by at least one tuned ADRC-EMC row." if met else
             "**Goal not met** by any tuned ADRC-EMC row: docs/design.md, \"What limits ADRC-EMC at the "
             "minimum margins\", says what limits it.")
    L.append("")
    return L


def write_md(path, version, seeds, budget, overrides, margins, tuning, searches, log, results, n_all, elapsed,
             search_seconds, sw, closure):
    L = []
    L.append("# ADRC-EMC against the tuned baselines on the emulated rig\n")
    L.append("Generated by `scripts/compare-controllers.sh` "
             f"({datetime.datetime.now().astimezone().strftime('%Y-%m-%d %H:%M %Z')}, {version}, "
             f"{platform.node() or 'host'}; {len(ROWS) - 1} `axisbench tune --search` runs of {budget} candidates "
             f"each ({search_seconds:.0f} s), {n_all} `axisbench simulate` runs, {elapsed:.0f} s in all). Do not edit "
             "by hand: every number and figure below comes from those runs.\n")
    L.append("## How it is measured\n")
    L.append("- Plant: the in-process emulated rig of `axisbench simulate` (paper Table 1 rig, default config), "
             "same limits (torque limit 1.5 N m, ESC quantization) and the same seeds "
             f"({', '.join(map(str, seeds))}) for every controller. Control step T = 20 ms, IMU 200 Hz.")
    L.append("- **Error = true angle error from the emulator**: `target_rad - true_angle_rad`, over the "
             f"closed-loop rows (the loop closes at t = {closure:.2f} s, after the nodes' pre-arm checks, "
             "calibration and spool-up). It is taken against "
             "the operator's target for every controller (ADRC-EMC's `err_true` in session.json is against its "
             "smoothed guidance reference instead, which would flatter it on steps).")
    L.append(f"- Recovery: for target steps, the worst 5 % settling time over the scenario's steps (time until "
             f"|y - target| stays within 5 % of the step, true angle); for the torque step, the time after the "
             f"step until e stays within {BAND_RAD * 1e3:.0f} mrad of its mean over the second before the step; "
             f"for the imbalance, the time from the loop closure until e stays within {BAND_RAD * 1e3:.0f} mrad of "
             "its mean over the last second. (Bands are relative because the gyro-only angle estimate drifts "
             "with the emulated gyro bias walk, by a few mrad over a session, the same for every controller.) "
             "`not settled` = outside the band at the end of the segment.")
    L.append("- Every run here has `--set safety.tracking_error_limit_rad=0.3` (default 0.1 rad), every row alike: "
             "the cascade's and the LADRC's tracking error is the whole 0.1 rad target step at once, and the "
             "monitor would abort them at every step of the square wave; and `--set safety.tilt_limit_rad=0.55` "
             "(default 0.35 rad, the stops at 0.7): a target within the tracking limit of the tilt limit is refused, "
             "and the 0.2 rad jump needs 0.2 + 0.3 rad. Aborts and pre-arm refusals that remain "
             "are marked in the tables with the monitor's words.")
    L.append("- Peak command = max |u_cmd| (N m, after the torque limit); saturation fraction = share of "
             "closed-loop steps where the limit clipped the command.")
    L.append(f"- Each cell is the mean over the {len(seeds)} seeds (max error and peak command: the worst "
             "seed). Figures show seed 1.")
    L.append(f"- Square wave: `{SQUARE.split()[0]}` for 24 s (period 6 so that the loop closes on the low level, "
             "each level lasting 3 s: the cascade's and the LADRC's tracking error is the whole step at once, and a "
             "loop closing onto a 0.1 rad target would trip the 0.1 rad tracking-error monitor).")
    L.append("- Every row's gains as `--set` overrides, its margins and every figure below: `docs/results.json`.\n")

    L.append("## Tuning: the same search for every controller\n")
    L.append(f"Every tuned row is the best feasible candidate of `axisbench tune --search --budget {budget} --seed 1` "
             "(bench/procedures/include/axisbench/procedures/tune_search.hpp; docs/design.md, \"Model-based gain "
             "search\"): the same budget, the same cost and the same constraints for each, on the nominal "
             "emulated rig with seed 1. **Minimum margins: gain margin >= "
             f"{MIN_GAIN_MARGIN:g} (6 dB), phase margin >= {MIN_PHASE_MARGIN_DEG:g} deg** (the config's "
             "`design.min_*` defaults; a candidate below them is infeasible before any simulation). "
             "Cost J = IAE / 0.01 + peak / 0.01 + quiet-hold command std / 0.01 + 0.5 x the worst (IAE / 0.01 + "
             "peak / 0.01) of the rig with inertia and actuator pole x0.7 and x1.3; constraints: overshoot <= 10 % "
             "and settled (5 %) on a 0.05 rad target step, still after the torque step on the nominal and the four "
             "robustness rigs, and (ADRC-EMC) the reference command of tune's manoeuvre within 0.8 x the torque "
             "limit. Searched: ADRC-EMC's guidance bandwidth, feedback and predictor bandwidths and spreads "
             "(5 dimensions); the cascade's four gains; the LADRC's two bandwidths; all in log-space. "
             "Not tuned (the same for all): `pid.integrator_limit_nm` = 0.6, `pid.d_cutoff_hz` = 15, the torque "
             "limit. The figures in this table are the search's own runs (torque step 3 s after the loop "
             "closes, target step 2 s after), seed 1; margins from `axisbench design`.\n")
    L.append("| controller | gains | gain margin | phase margin (deg) | IAE after 0.2 N m step (rad s) | peak error "
             "(rad) | overshoot 0.05 rad step (%) | settling 5 % (s) | quiet-hold command std (N m) |")
    L.append("|---|---|---|---|---|---|---|---|---|")
    for row in ROWS:
        r = tuning[row]
        m = margin_text(margins[row])
        gm, pm = (m, m) if isinstance(m, str) else m
        L.append(f"| {LABEL[row]} | {gains_text(overrides[row])} | {gm} | {pm} | {r['iae']:.5f} | {r['peak']:.4f} | "
                 f"{r['overshoot']:.2f} | {fmt(r['settling'], '.2f')} | {r['u_quiet_std']:.4f} |")
    L.append("")
    for x in log:
        L.append(f"- {x}")
    L.append("\n![search progress](figures/tuning_search.png)\n")

    L.extend(goal_lines(results, tuning, margins, sw))
    L.extend(front_lines(front_points(searches), searches, budget))
    L.append("## Results per scenario\n")
    for sc in SCENARIOS:
        res = results[sc["key"]]
        L.append(f"### {sc['title']}\n")
        extra = " ".join(f"--fault {f}" for f in sc.get("faults", [])) + " " + " ".join(
            f"--set {s}" for s in sc.get("sets", []))
        L.append(f"`axisbench simulate --profile {sc['profile']} --duration {sc['duration']:g} {extra.strip()}` "
                 "(+ each tuned row's `--set` gains, docs/results.json)\n")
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
        for c in ROWS:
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
            n_ab = sum(1 for m in ms if m.get("aborted"))
            ab = f" (**aborted or refused**, {n_ab}/{len(ms)} seeds)" if n_ab else ""
            line = f"| {LABEL[c]} | {emax:.4f}{ab} | {erms:.5f} | {rec} | {up:.3f} | {sat:.4f} |"
            if sc["kind"] == "track":
                os_, _ = agg(ms, "overshoot", "max")
                line += f" {os_:.1f} |"
            if sc["key"] == "vibration":
                mm, _ = agg(ms, "meas_err_max", "max")
                mr, _ = agg(ms, "meas_err_rms", "mean")
                line += f" {mm:.4f} | {mr:.5f} |"
            L.append(line)
        reasons = sorted({f"{LABEL[c]}: {m['abort_reason']}" for c in ROWS for m in res[c] if m.get("abort_reason")})
        for r_ in reasons:
            L.append(f"\n- {r_}")
        if sc["key"] == "vibration":
            L.append("\nIn the emulator the vibration (`imu.vibration_mps2`) is added to the accelerometer only "
                     "(plant_emulator/src/imu_model.cpp), and the loop is gyro-only (DESIGN.md section 2): it "
                     "changes the accelerometer-measured error, not the true one. A real frame's vibration would "
                     "also reach the gyro; this scenario does not model that.")
        L.append(f"\n![{sc['title']}](figures/compare_{sc['key']}.png)\n")
    L.append("## Robustness margins\n")
    L.append(f"Hold, 0.2 N m torque step at {SWEEP['event']:g} s, {SWEEP['duration']:g} s session, seed 1; the rig's inertia (`--fault inertia:F`) or "
             "actuator pole (`--set rig.actuator_pole=13.8*F`) scaled, every controller's model left at the "
             "nominal values. Stable = in the last 3 s the true error's standard deviation is below "
             f"{BAND_RAD * 1e3:.0f} mrad and the command never saturates.\n")
    for what, title in (("inertia", "inertia factor"), ("actuator_pole", "actuator pole factor")):
        factors = [f for f, _ in sw[what][ROWS[0]]]
        L.append(f"| {title} | " + " | ".join(f"{f:g}" for f in factors) + " |")
        L.append("|---|" + "---|" * len(factors))
        for c in ROWS:
            L.append(f"| {LABEL[c]} max \\|e\\| (rad) | " + " | ".join(
                f"{r['err_max']:.3f}" + ("" if r["stable"] else " **osc**") for _, r in sw[what][c]) + " |")
        L.append("")
        for c in ROWS:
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
