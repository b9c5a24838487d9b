#!/usr/bin/env python3
"""The figures of docs/identification.md's "Results on the built-in emulator" section.

Runs `axisbench identify --virtual-clock` on rigs of known inertia J and actuator pole p (the
controller stays on its configured model, whatever the rig), on several seeds at the nominal
rig, with a PRBS excitation and with the noise off, and writes the section: each estimate
against the truth in % and in its own reported sigma. With --doc FILE the section replaces the
one in FILE (from its heading to the next "## ").

    tools/identification_table.py --axisbench build/bench/axisbench --out /tmp/id [--doc FILE]
"""
import argparse
import json
import math
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

HEADING = "## Results on the built-in emulator (virtual clock)"
RIGS = [(0.03, 10.0), (0.03, 13.8), (0.03, 20.0), (0.04, 10.0), (0.04, 13.8), (0.04, 20.0),
        (0.05, 10.0), (0.05, 13.8), (0.05, 20.0)]
NOMINAL = (0.04, 13.8)
SEEDS = [1, 2, 3, 4, 5, 6]
PRBS = "prbs:amp=0.3,band=5"
# Without noise consecutive gyro samples can be identical: the stuck-IMU monitor is widened.
NOISE_OFF = ["imu.gyro_noise_density=0", "imu.gyro_bias_walk=0", "imu.accel_noise_density=0",
             "safety.imu_stuck_samples=100000"]


def identify(args, name, sets, excitation=None):
    out = Path(args.out) / name
    cmd = [args.axisbench, "identify", "--virtual-clock", "--quiet", "--out", str(out), "--force"]
    for kv in sets:
        cmd += ["--set", kv]
    if excitation:
        cmd += ["--excitation", excitation]
    p = subprocess.run(cmd, capture_output=True, text=True)
    result = {"name": name, "sets": sets, "excitation": excitation, "exit": p.returncode,
              "stderr": p.stderr.strip().splitlines()[-3:]}
    if (out / "identify.json").exists():
        result["json"] = json.loads((out / "identify.json").read_text())
    return result


def rig_sets(j, p, seed=None):
    sets = [f"rig.inertia={j}", f"rig.actuator_pole={p}"]
    if seed is not None:
        sets.append(f"session.seed={seed}")
    return sets


def est(r, key):
    e = r["json"]["estimates"][key]
    return e["value"], e["sigma"]


def err(value, sigma, truth):
    pct = 100.0 * (value - truth) / truth
    z = (value - truth) / sigma if sigma > 0 else float("nan")
    return pct, z


def fmt_err(pct, z):
    return f"{pct:+.1f} % ({z:+.1f}σ)" if math.isfinite(z) else f"{pct:+.1f} %"


def section(args, runs, seconds):
    by = {r["name"]: r for r in runs}
    lines = [HEADING, "",
             f"Made by `scripts/identification-table.sh` on "
             f"{time.strftime('%Y-%m-%d', time.gmtime())} (commit {args.commit}, {seconds:.0f} s "
             f"for {len(runs)} runs): `axisbench identify --virtual-clock --set rig.inertia=J "
             "--set rig.actuator_pole=P`, the built-in emulator's defaults otherwise (its "
             "AP_Periph boards, gyro noise and bias walk, viscous 0.002 N·m·s/rad and Coulomb "
             "0.004 N·m friction), the controller on its configured model (J 0.04, p 13.8) "
             "whatever the rig. Error in % of the truth and in the reported σ:", "",
             "| rig J, p | J estimate | error | p estimate | error | b | c | command delay |",
             "|---|---|---|---|---|---|---|---|"]
    zj, zp = [], []
    for j, p in RIGS:
        r = by[f"rig-{j}-{p}"]
        if "json" not in r or r["exit"] != 0:
            why = r["stderr"][-1] if r["stderr"] else f"exit {r['exit']}"
            lines.append(f"| {j}, {p} | refused or failed: {why} | | | | | | |")
            continue
        jv, js = est(r, "inertia_kgm2")
        pv, ps = est(r, "actuator_pole_rad_s")
        bv, bs = est(r, "viscous_nms")
        cv, cs = est(r, "coulomb_nm")
        ej, ep = err(jv, js, j), err(pv, ps, p)
        zj.append(ej[1])
        zp.append(ep[1])
        delay = r["json"]["fit"].get("command_delay_s", float("nan")) * 1e3
        lines.append(f"| {j}, {p} | {jv:.4f} ± {js:.4f} | {fmt_err(*ej)} | {pv:.2f} ± {ps:.2f} | "
                     f"{fmt_err(*ep)} | {bv:.4f} ± {bs:.4f} | {cv:.4f} ± {cs:.4f} | "
                     f"{delay:.1f} ms |")
    friction = []  # |error| / sigma of b and c, each run
    for r in runs:
        if "json" in r and r["exit"] == 0:
            truth = r["json"]["truth"]
            for key, true_key in (("viscous_nms", "viscous_nms"), ("coulomb_nm", "coulomb_nm")):
                v, s_ = est(r, key)
                friction.append((key, abs(v - truth[true_key]) / s_ if s_ > 0 else 0.0))
    seeds_j, seeds_p = [], []
    for s in SEEDS:
        r = by[f"seed-{s}"]
        if "json" not in r or r["exit"] != 0:
            continue
        jv, js = est(r, "inertia_kgm2")
        pv, ps = est(r, "actuator_pole_rad_s")
        ej, ep = err(jv, js, NOMINAL[0]), err(pv, ps, NOMINAL[1])
        seeds_j.append(ej[0])
        seeds_p.append(ep[0])
        zj.append(ej[1])
        zp.append(ep[1])
    rms = lambda zs: math.sqrt(sum(z * z for z in zs) / len(zs)) if zs else float("nan")
    lines += ["", f"Seeds {SEEDS[0]}–{SEEDS[-1]} at ({NOMINAL[0]}, {NOMINAL[1]}): J errors "
              f"{min(seeds_j):+.1f} … {max(seeds_j):+.1f} %, p {min(seeds_p):+.1f} … "
              f"{max(seeds_p):+.1f} %; over all {len(zj)} runs the RMS of the error in σ is "
              f"{rms(zj):.2f} for J and {rms(zp):.2f} for p (1 means the reported σ is right)."]
    within = sum(1 for _, z in friction if z <= 3.0)
    worst = max(friction, key=lambda f: f[1]) if friction else ("-", float("nan"))
    lines.append(f"Friction (b, c): {within} of {len(friction)} estimates within 3σ of the truth "
                 f"(the worst {worst[0]} at {worst[1]:.1f}σ); its sign information comes mostly "
                 "from the few zero crossings of the rate.")
    delays = [r["json"]["fit"]["command_delay_s"] * 1e3 for r in runs
              if "json" in r and r["exit"] == 0 and "command_delay_s" in r["json"]["fit"]]
    if delays:
        lines.append(f"The command delay found is {min(delays):.1f}–{max(delays):.1f} ms in every "
                     "run (in-process bus, the emulated firmware's 1 kHz tick, ESC).")
    for name, label in (("prbs", f"PRBS (`{PRBS}`)"), ("noise-off", "Noise off")):
        r = by[name]
        if "json" in r and r["exit"] == 0:
            jv, js = est(r, "inertia_kgm2")
            pv, ps = est(r, "actuator_pole_rad_s")
            lines.append(f"{label}: J {jv:.4f} ± {js:.4f}, p {pv:.2f} ± {ps:.2f}"
                         + (" (the stuck-IMU monitor widened)." if name == "noise-off" else "."))
        else:
            lines.append(f"{label}: failed ({r['stderr'][-1] if r['stderr'] else r['exit']}).")
    lines += ["", "Tests: `tests/bench/test_identify.cpp` (four rigs, J within 5 %, p within 10 %, "
              "the truth within 3σ of J, p, b and c), `tests/control/test_identification.cpp` "
              "(synthetic data).", ""]
    return "\n".join(lines)


def splice(doc, text):
    lines = Path(doc).read_text().splitlines(keepends=True)
    start = next((i for i, l in enumerate(lines) if l.rstrip() == HEADING), None)
    if start is None:
        sys.exit(f"identification_table: no '{HEADING}' in {doc}")
    end = next((i for i in range(start + 1, len(lines)) if lines[i].startswith("## ")),
               len(lines))
    Path(doc).write_text("".join(lines[:start]) + text + "\n" + "".join(lines[end:]))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--axisbench", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--commit", default="?")
    ap.add_argument("--doc")
    args = ap.parse_args()
    Path(args.out).mkdir(parents=True, exist_ok=True)
    jobs = [(f"rig-{j}-{p}", rig_sets(j, p), None) for j, p in RIGS]
    jobs += [(f"seed-{s}", rig_sets(*NOMINAL, s), None) for s in SEEDS]
    jobs += [("prbs", rig_sets(*NOMINAL), PRBS), ("noise-off", rig_sets(*NOMINAL) + NOISE_OFF, None)]
    start = time.monotonic()
    with ThreadPoolExecutor(max_workers=args.jobs) as pool:
        runs = list(pool.map(lambda job: identify(args, *job), jobs))
    text = section(args, runs, time.monotonic() - start)
    (Path(args.out) / "identification.md").write_text(text)
    (Path(args.out) / "runs.json").write_text(json.dumps(runs, indent=1))
    print(text)
    if args.doc:
        splice(args.doc, text)


if __name__ == "__main__":
    main()
