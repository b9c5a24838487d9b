#!/usr/bin/env python3
"""Analysis for scripts/loop-timing.sh: cyclictest against `axisbench run` at the same period.

    tools/loop_timing.py --out DIR PERIOD_US:CYCLICTEST_LOG:SESSION_DIR ...

Prints a Markdown report to stdout and writes DIR/loop_timing.json. Inputs:
- CYCLICTEST_LOG: `cyclictest -v` output (one `thread: loop: latency_us` line per wake-up).
- SESSION_DIR: an `axisbench run` session: session.csv (loop_late_us, compute_us per step),
  can.log (candump -L, written by the recorder), session.json (config, counters, timing).

IMU-to-command latency, from can.log timestamps: for each RawCommand (data type 1030 from the
bench node), the time since the end frame (tail byte bit 6) of the last RawIMU transfer (1003
from the IMU node) logged at or before it.
"""

import argparse
import csv
import json
import os
import sys

import numpy as np


def dist(values):
    a = np.asarray(values, dtype=float)
    if a.size == 0:
        return None
    return dict(count=int(a.size), mean=float(np.mean(a)), p50=float(np.percentile(a, 50)),
                p99=float(np.percentile(a, 99)), max=float(np.max(a)), min=float(np.min(a)))


def read_cyclictest(path):
    lat = []
    with open(path) as f:
        for line in f:
            parts = line.strip().split(":")
            if len(parts) == 3 and all(p.strip().lstrip("-").isdigit() for p in parts):
                lat.append(int(parts[2]))
    # cyclictest -v prints one line per loop; the first wake-up is often an outlier (page-in), kept.
    return lat


def read_session(d):
    with open(os.path.join(d, "session.csv"), newline="") as f:
        r = csv.reader(f)
        header = next(r)
        rows = list(r)
    col = {n: i for i, n in enumerate(header)}
    late = [float(x[col["loop_late_us"]]) for x in rows]
    comp = [float(x[col["compute_us"]]) for x in rows] if "compute_us" in col else []
    state = [x[col["state"]] for x in rows]
    t_s = np.array([float(x[col["t_s"]]) for x in rows])
    with open(os.path.join(d, "session.json")) as f:
        js = json.load(f)
    return late, comp, state, js, t_s


def can_latency(path, bench_node, imu_node, id_cmd, id_imu):
    """IMU end frame -> RawCommand, from the log's timestamps (us), one per RawCommand."""
    frames = []
    with open(path) as f:
        for line in f:
            parts = line.split()
            if len(parts) < 3 or "#" not in parts[2]:
                continue
            t_us = int(round(float(parts[0].strip("()")) * 1e6))
            cid, data = parts[2].split("#", 1)
            if len(cid) != 8:
                continue
            can_id = int(cid, 16)
            frames.append((t_us, can_id, data))
    frames.sort(key=lambda x: x[0])  # stable: equal stamps keep the recorder's order
    last_imu_end = None
    fresh = False
    lat = []  # per RawCommand: (its stamp, age of the last RawIMU or None before the first)
    first = []  # per RawIMU transfer: to the first RawCommand after it
    for t_us, can_id, data in frames:
        service = (can_id >> 7) & 1
        source = can_id & 0x7F
        type_id = (can_id >> 8) & 0xFFFF
        if service:
            continue
        if type_id == id_imu and source == imu_node and len(data) >= 2:
            tail = int(data[-2:], 16)
            if tail & 0x40:
                last_imu_end = t_us
                fresh = True
        elif type_id == id_cmd and source == bench_node:
            lat.append((t_us, None if last_imu_end is None else t_us - last_imu_end))
            if fresh:
                first.append(t_us - last_imu_end)
                fresh = False
    return lat, first


def ratio(a, b):
    return a / b if b else float("inf")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", required=True)
    ap.add_argument("runs", nargs="+", help="PERIOD_US:CYCLICTEST_LOG:SESSION_DIR")
    args = ap.parse_args()
    summary = []
    md = []
    md.append("| period | source | samples | mean (µs) | p50 (µs) | p99 (µs) | max (µs) |")
    md.append("|---|---|---|---|---|---|---|")
    details = []
    for spec in args.runs:
        period, ct_log, sess = spec.split(":", 2)
        period = int(period)
        ct = dist(read_cyclictest(ct_log)) if os.path.exists(ct_log) else None
        late, comp, state, js, t_s = read_session(sess)
        cfg = js.get("config", {})
        can = cfg.get("can", {})
        run_late = dist(late)
        closed = dist([x for x, s in zip(late, state) if s == "closed_loop"])
        compute = dist(comp)
        compute_cl = dist([x for x, s in zip(comp, state) if s == "closed_loop"])
        lat, first = can_latency(os.path.join(sess, "can.log"), can.get("bench_node_id", 100),
                                     can.get("imu_node_id", 20), can.get("id_raw_command", 1030),
                                     can.get("id_raw_imu", 1003))
        lat_d = dist([x for _, x in lat if x is not None])
        first_d = dist(first)
        # Upper bound on the true IMU->transmit time: the RawCommand frame is stamped with the step's
        # wake time (now_us) but sent after the step's computation; compute_us is the whole step.
        # One RawCommand per step (a failed send is not logged), one CSV row per step: matched by
        # time, the stamp being the step's now_us and t_s = now_us - t0 (first command = step 0).
        bound = None
        if lat and len(t_s):
            t_first = lat[0][0]
            pairs = []
            for t_us, x in lat:
                if x is None:
                    continue
                k = int(np.argmin(np.abs(t_s - (t_s[0] + (t_us - t_first) * 1e-6))))
                pairs.append(x + comp[k])
            bound = dist(pairs)
        entry = dict(period_us=period, cyclictest=ct, axisbench_lateness=run_late,
                     axisbench_lateness_closed_loop=closed, compute_us=compute,
                     compute_us_closed_loop=compute_cl, imu_to_command_us=lat_d, imu_to_first_command_us=first_d,
                     imu_to_command_plus_compute_us=bound,
                     end_state=js.get("end_state"), abort_reason=js.get("abort_reason"),
                     overruns=js.get("counters", {}).get("overruns"),
                     skipped_steps=js.get("counters", {}).get("skipped_steps"),
                     steps=js.get("counters", {}).get("steps"),
                     imu_rate_hz=cfg.get("imu", {}).get("rate_hz"))
        if ct and run_late:
            entry["ratio_axisbench_over_cyclictest"] = {k: ratio(run_late[k], ct[k]) for k in ("mean", "p99", "max")}
        summary.append(entry)
        label = f"{period / 1000:g} ms"
        for name, d in (("cyclictest -p 80", ct), ("axisbench run --rt: lateness, all steps", run_late),
                        ("axisbench: lateness, closed loop only", closed),
                        ("**ratio axisbench / cyclictest**", None)):
            if name.startswith("**"):
                r = entry.get("ratio_axisbench_over_cyclictest")
                if r:
                    md.append(f"| {label} | {name} | | {r['mean']:.2f} | | {r['p99']:.2f} | {r['max']:.2f} |")
                continue
            if d is None:
                md.append(f"| {label} | {name} | 0 | – | – | – | – |")
            else:
                md.append(f"| {label} | {name} | {d['count']} | {d['mean']:.1f} | {d['p50']:.0f} | {d['p99']:.0f} "
                          f"| {d['max']:.0f} |")
        details.append((label, entry))
    md.append("")
    md.append("| period | per-step cost / latency | samples | mean (µs) | p50 (µs) | p99 (µs) | max (µs) |")
    md.append("|---|---|---|---|---|---|---|")
    for label, e in details:
        for name, d in (("compute_us, all steps", e["compute_us"]), ("compute_us, closed loop", e["compute_us_closed_loop"]),
                        ("each RawIMU end frame -> the first RawCommand after it (can.log)", e["imu_to_first_command_us"]),
                        ("each RawCommand <- the last RawIMU end frame before it (can.log)", e["imu_to_command_us"]),
                        ("  the same + that step's compute_us (upper bound)", e["imu_to_command_plus_compute_us"])):
            if d is None:
                md.append(f"| {label} | {name} | 0 | – | – | – | – |")
            else:
                md.append(f"| {label} | {name} | {d['count']} | {d['mean']:.1f} | {d['p50']:.0f} | {d['p99']:.0f} "
                          f"| {d['max']:.0f} |")
    md.append("")
    for label, e in details:
        md.append(f"- {label}: {e['steps']} steps, IMU at {e['imu_rate_hz']:g} Hz, end state `{e['end_state']}`"
                  + (f" ({e['abort_reason']})" if e["abort_reason"] else "")
                  + f", {e['overruns']} overruns (late by more than half a period or past the next deadline), "
                  f"{e['skipped_steps']} skipped deadlines.")
    os.makedirs(args.out, exist_ok=True)
    with open(os.path.join(args.out, "loop_timing.json"), "w") as f:
        json.dump(summary, f, indent=1)
    print("\n".join(md))


if __name__ == "__main__":
    sys.exit(main())
