#!/usr/bin/env python3
"""Analysis for scripts/loop-timing.sh: paired, interleaved cyclictest / `axisbench run` runs.

    tools/loop_timing.py --out DIR --runs RUNS_TSV --commands FILE [--cpu N --seconds S ...]
    tools/loop_timing.py --splice DOC.md --section SECTION.md

The first form prints the Markdown section "Real-time loop against the machine's floor" and
writes DIR/loop_timing.json. RUNS_TSV (written by the script) has one line per run: period_us,
round, kind (cyclictest | emulator | loopback), path, load1, started, exit. Inputs per kind:
- cyclictest: `cyclictest -v` output (one `thread: loop: latency_us` line per wake-up);
- emulator, loopback: an `axisbench run` session folder: session.csv (loop_late_us, compute_us
  per step), can.log (candump -L), session.json (config, counters, threads).

A pair is one bench run and the cyclictest run of the same round and period; its ratio is the
bench run's p99 lateness over cyclictest's. The median and the spread (min, max) are over pairs.

IMU-to-command latency (emulator runs), from can.log timestamps: for each RawCommand (data type
1030 from the bench node), the time since the end frame (tail byte bit 6) of the last RawIMU
transfer (1003 from the IMU node) logged at or before it.

The second form replaces, in DOC.md, the section that starts with the same `## ` heading as
SECTION.md (up to the next `## ` heading) by SECTION.md.
"""

import argparse
import csv
import datetime
import json
import os
import sys

import numpy as np

HEADING = "## Real-time loop against the machine's floor"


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
    with open(os.path.join(d, "session.json")) as f:
        js = json.load(f)
    return late, comp, state, js


def can_latency(path, bench_node, imu_node, id_cmd, id_imu):
    """Per RawCommand: age of the last RawIMU end frame; per RawIMU: time to the next command."""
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
            frames.append((t_us, int(cid, 16), data))
    frames.sort(key=lambda x: x[0])  # stable: equal stamps keep the recorder's order
    last_imu_end = None
    fresh = False
    lat, first = [], []
    for t_us, can_id, data in frames:
        if (can_id >> 7) & 1:
            continue  # service
        source = can_id & 0x7F
        type_id = (can_id >> 8) & 0xFFFF
        if type_id == id_imu and source == imu_node and len(data) >= 2:
            if int(data[-2:], 16) & 0x40:
                last_imu_end = t_us
                fresh = True
        elif type_id == id_cmd and source == bench_node:
            if last_imu_end is not None:
                lat.append(t_us - last_imu_end)
            if fresh:
                first.append(t_us - last_imu_end)
                fresh = False
    return lat, first


def fmt_dist(d):
    if d is None:
        return "0 | – | – | – | –"
    return f"{d['count']} | {d['mean']:.1f} | {d['p50']:.0f} | {d['p99']:.0f} | {d['max']:.0f}"


def summary(values):
    a = np.asarray(values, dtype=float)
    return dict(median=float(np.median(a)), min=float(np.min(a)), max=float(np.max(a)),
                q1=float(np.percentile(a, 25)), q3=float(np.percentile(a, 75)), n=int(a.size))


def null_band(cyclictest_p99s, pairs, draws=20000, seed=1):
    """Where the median of `pairs` ratios falls, 5th to 95th percentile, for a bench run exactly as
    good as cyclictest: each ratio then is the quotient of two independent runs' p99, and cyclictest's
    own runs of the set give that spread (a lognormal with their standard deviation of log p99).
    None with fewer than 3 cyclictest runs (no spread to speak of)."""
    logs = np.log(np.asarray([x for x in cyclictest_p99s if x > 0], dtype=float))
    if logs.size < 3 or pairs < 1:
        return None
    sd = float(np.std(logs, ddof=1))
    rng = np.random.default_rng(seed)
    ratios = np.exp(rng.normal(0.0, sd * np.sqrt(2.0), size=(draws, pairs)))
    medians = np.median(ratios, axis=1)
    return dict(sd_log_p99=sd, pairs=pairs, draws=draws, low=float(np.percentile(medians, 5)),
                high=float(np.percentile(medians, 95)))


def analyse(args):
    runs = []
    with open(args.runs) as f:
        for row in csv.DictReader(f, delimiter="\t"):
            row["period_us"] = int(row["period_us"])
            row["round"] = int(row["round"])
            runs.append(row)
    periods = sorted({r["period_us"] for r in runs})
    kinds = ("emulator", "loopback")
    result = dict(cpu=args.cpu, seconds=args.seconds, commit=args.commit, periods=[])
    md = []
    loads = [float(r["load1"]) for r in runs]
    day = datetime.datetime.fromtimestamp(os.path.getmtime(args.runs), datetime.timezone.utc).strftime("%Y-%m-%d")
    wake = args.wake_ahead_us
    md.append(f"{heading_for(wake)}\n")
    md.append(f"Generated by `{args.invocation}` (repository HEAD {args.commit}) on {day}, runs from "
              f"{runs[0]['started']} to {runs[-1]['started']} UTC; 1-minute load average before each run "
              f"{min(loads):.2f} to {max(loads):.2f} (per run below). Do not edit by hand.\n")
    if max(loads) >= 1.0:
        md.append(f"**Not measured on a quiet machine**: the 1-minute load average stayed between {min(loads):.2f} "
                  f"and {max(loads):.2f} on this {os.cpu_count()}-CPU machine (other jobs running at normal priority on "
                  "both CPUs). The FIFO loop and cyclictest preempt them, but their wake-ups still pay for it, and "
                  "the emulator's SCHED_OTHER thread competes with them for the other CPU. These figures are what the "
                  "shared machine gave at the time, not its floor.\n")
    md.append(f"Paired, interleaved repetitions at SCHED_FIFO 80 on CPU {args.cpu}, {args.seconds} s each: "
              "per period and round, `cyclictest` (rt-tests), then `axisbench run --rt` in two configurations, "
              "in an order that alternates from round to round (emulator first in odd rounds):\n")
    md.append("- **emulator**: the built-in emulator on the in-process bus. Its thread and the recorder's are "
              "SCHED_OTHER on the other CPU (`session.json` \"threads\", measured; listed below), and the bus "
              "hand-off is lock-free, so nothing the emulator does can hold the loop.")
    md.append("- **loopback**: `--can loopback`, the bench alone on an in-process bus with no rig and no "
              "emulator: nothing answers, so the session runs dry (no checks, no calibration; the loop idles "
              "to the end, sending a zero RawCommand every step and NodeStatus at 1 Hz, its rows and frames "
              "written by the recorder thread). The bench's own floor: the process a rig on SocketCAN sees "
              "(loop and recorder, no emulator), without the controller's arithmetic (~0.1 µs a step) and the "
              "decoding of received frames.\n")
    md.append("Lateness = wake-up time minus the deadline (cyclictest: its latency; axisbench: `loop_late_us` "
              "of every step in session.csv). A pair = one bench run and the cyclictest run of its round; its "
              "ratio = the bench run's p99 over cyclictest's p99. The goal (issue 19) is a median ratio ≤ 1.0.\n")
    if wake > 0:
        md.append(f"**The bench runs here wake {wake} µs ahead** (`session.wake_ahead_s = {wake / 1e6:g}`): the "
                  "loop asks the kernel to wake it that long before each deadline and spins on the clock to it, "
                  "so its lateness is the step's start after the spin: the kernel's wake-up latency, paid before "
                  "the deadline, shows only where it exceeded the margin. cyclictest sleeps all the way, as the "
                  "bench does by default: the ratios below compare a spinning loop with the machine's sleeping "
                  "floor, not like with like (the section above is the like-for-like one). The price, the share "
                  "of each bench run's wall time the loop spent spinning (session.json timing.spin_fraction), "
                  "is given per period.\n")
    md.append("Commands:\n")
    with open(args.commands) as f:
        md.append(f.read().rstrip() + "\n")

    for period in periods:
        label = f"{period / 1000:g} ms"
        rows = [r for r in runs if r["period_us"] == period]
        rounds = sorted({r["round"] for r in rows})
        per = dict(period_us=period, pairs=[], summary={})
        md.append(f"### {label}\n")
        md.append("| round | load | cyclictest p99 (µs) | emulator p99 (µs) | **ratio** | end | "
                  "loopback p99 (µs) | **ratio** | end |")
        md.append("|---|---|---|---|---|---|---|---|---|")
        ratios = {k: [] for k in kinds}
        pooled = {k: dict(late=[], comp=[], lat=[], first=[]) for k in kinds}
        pooled_ct = []
        threads_seen = {}
        notes = []
        spin = {k: [] for k in kinds}
        for rnd in rounds:
            by_kind = {r["kind"]: r for r in rows if r["round"] == rnd}
            ct_run = by_kind.get("cyclictest")
            ct = dist(read_cyclictest(ct_run["path"])) if ct_run and os.path.exists(ct_run["path"]) else None
            if ct_run and os.path.exists(ct_run["path"]):
                pooled_ct += read_cyclictest(ct_run["path"])
            pair = dict(round=rnd, cyclictest=ct, load1=float(ct_run["load1"]) if ct_run else None)
            cells = []
            for k in kinds:
                run = by_kind.get(k)
                if run is None or not os.path.exists(os.path.join(run["path"], "session.csv")):
                    cells += ["–", "–", "did not run"]
                    continue
                late, comp, state, js = read_session(run["path"])
                d = dist(late)
                c = js.get("counters", {})
                end = js.get("outcome", "?") + (f" ({js.get('abort_reason')})" if js.get("abort_reason") else "")
                r = d["p99"] / ct["p99"] if ct and d and ct["p99"] > 0 else None
                if r is not None:
                    ratios[k].append(r)
                pair[k] = dict(lateness=d, ratio_p99=r, outcome=js.get("outcome"),
                               abort_reason=js.get("abort_reason"), steps=c.get("steps"),
                               overruns=c.get("overruns"), skipped_steps=c.get("skipped_steps"),
                               load1=float(run["load1"]), exit=int(run["exit"]),
                               cpu_irqs=int(run["cpu_irqs"]) if run.get("cpu_irqs") else None)
                pooled[k]["late"] += late
                pooled[k]["comp"] += [x for x, s in zip(comp, state) if s in ("closed_loop", "idle")]
                if k == "emulator":
                    cfg = js.get("config", {})
                    can = cfg.get("can", {})
                    lat, first = can_latency(os.path.join(run["path"], "can.log"), can.get("bench_node_id", 100),
                                             can.get("imu_node_id", 20), can.get("id_raw_command", 1030),
                                             can.get("id_raw_imu", 1003))
                    pooled[k]["lat"] += lat
                    pooled[k]["first"] += first
                if "spin_fraction" in js.get("timing", {}):
                    spin[k].append(js["timing"]["spin_fraction"])
                if k not in threads_seen and "threads" in js:
                    threads_seen[k] = js["threads"]
                if js.get("outcome") != "completed":
                    notes.append(f"round {rnd} {k}: {end}, {c.get('steps')} steps")
                cells += [f"{d['p99']:.0f}" if d else "–", f"**{r:.2f}**" if r is not None else "–",
                          f"{js.get('outcome', '?')}, {c.get('steps')} steps, {c.get('overruns')} overruns"]
            per["pairs"].append(pair)
            md.append(f"| {rnd} | {pair['load1']:.2f} | {ct['p99']:.0f} | " if ct else f"| {rnd} | – | – | ")
            md[-1] += " | ".join(cells) + " |"
        md.append("")
        for k in kinds:
            if ratios[k]:
                s = summary(ratios[k])
                per["summary"][k] = s
                md.append(f"- **{k}, {label}: median p99 ratio {s['median']:.2f}** over {s['n']} pairs "
                          f"(min {s['min']:.2f}, max {s['max']:.2f}; quartiles {s['q1']:.2f}–{s['q3']:.2f}); "
                          f"ratios in round order: {', '.join(f'{x:.2f}' for x in ratios[k])}.")
        ct_p99s = [p["cyclictest"]["p99"] for p in per["pairs"] if p.get("cyclictest")]
        n_pairs = max((len(v) for v in ratios.values()), default=0)
        band = null_band(ct_p99s, n_pairs)
        if band:
            per["null_band"] = band
            md.append(f"- what {band['pairs']} pairs can resolve: cyclictest's own p99 varies from run to run "
                      f"(standard deviation of log p99 {band['sd_log_p99']:.2f} over its {len(ct_p99s)} runs "
                      f"here), so for a bench run exactly as good as cyclictest the median ratio would fall "
                      f"between **{band['low']:.2f} and {band['high']:.2f}** (5th–95th percentile; "
                      f"independent lognormal runs, {band['draws']:,} draws). A median inside that band is at the "
                      f"floor as closely as this set can tell.")
        if wake > 0:
            for k in kinds:
                if spin[k]:
                    md.append(f"- {k}: the loop spun {100 * min(spin[k]):.1f}–{100 * max(spin[k]):.1f} % of each "
                              f"run's wall time ({len(spin[k])} runs; {wake} µs ahead of a {period} µs step "
                              f"is at most {100 * wake / period:.1f} %).")
        for n in notes:
            md.append(f"- not completed: {n}.")
        for column, what in (("cpu_irqs", "device interrupts"),
                             ("cpu_calls", "function-call IPIs (CAL: idle-balance kicks among them)")):
            if not rows or rows[0].get(column) in (None, ""):
                continue
            per_round = []
            for rnd in rounds:
                got = {r["kind"]: r[column] for r in rows if r["round"] == rnd}
                per_round.append(f"round {rnd}: " + ", ".join(f"{k} {got[k]}" for k in ("cyclictest", *kinds)
                                                              if k in got))
            md.append(f"- {what} taken by CPU {args.cpu} during each run (/proc/interrupts): "
                      + "; ".join(per_round) + ".")
        md.append("")
        md.append("All runs of the period pooled (lateness: every wake-up; compute_us: steps in the closed loop "
                  "for the emulator, idle for the loopback):\n")
        md.append("| source | samples | mean (µs) | p50 (µs) | p99 (µs) | max (µs) |")
        md.append("|---|---|---|---|---|---|")
        md.append(f"| cyclictest: latency | {fmt_dist(dist(pooled_ct))} |")
        for k in kinds:
            md.append(f"| {k}: lateness | {fmt_dist(dist(pooled[k]['late']))} |")
            md.append(f"| {k}: compute_us | {fmt_dist(dist(pooled[k]['comp']))} |")
        md.append(f"| emulator: each RawIMU end frame -> the first RawCommand after it (can.log) | "
                  f"{fmt_dist(dist(pooled['emulator']['first']))} |")
        md.append(f"| emulator: each RawCommand <- the last RawIMU end frame before it (can.log) | "
                  f"{fmt_dist(dist(pooled['emulator']['lat']))} |")
        md.append("")
        for k, threads in threads_seen.items():
            desc = "; ".join(f"`{t['name']}` {'(loop) ' if t.get('loop') else ''}{t['policy']}"
                             f"{' ' + str(t['priority']) if t['priority'] else ''} on CPU "
                             f"{','.join(str(c) for c in t['cpus'])}" for t in threads)
            md.append(f"- threads of the first {k} session at its start (session.json): {desc}.")
        md.append("")
        per["pooled"] = {k: dict(lateness=dist(v["late"]), compute_us=dist(v["comp"])) for k, v in pooled.items()}
        per["pooled"]["cyclictest"] = dist(pooled_ct)
        result["periods"].append(per)

    md.append("The IMU-to-command rows come from log timestamps, not a probe: the RawIMU stamps are the "
              "in-process bus's modelled wire arrival times (the frame's end on a 1 Mbit/s wire) and the "
              "RawCommand is stamped with the step's wake-up time, before the step's computation, so the "
              "command leaves up to compute_us later. Both are dominated by the phase between the IMU's and the "
              "loop's periods (500 Hz vs 1 ms; 200 Hz vs 20 ms), not by computation.")
    os.makedirs(args.out, exist_ok=True)
    with open(os.path.join(args.out, "loop_timing.json"), "w") as f:
        json.dump(result, f, indent=1)
    print("\n".join(md))


def heading_for(wake_ahead_us):
    """The section's heading: the sleeping loop's, or its own one for a run woken ahead."""
    return HEADING if wake_ahead_us <= 0 else f"{HEADING}, woken ahead ({wake_ahead_us} µs)"


def splice(doc, section):
    with open(section) as f:
        new = f.read().strip() + "\n"
    heading = new.splitlines()[0]
    with open(doc) as f:
        lines = f.read().splitlines(keepends=True)
    def section_end(start):
        return next((i for i in range(start + 1, len(lines)) if lines[i].startswith("## ")), len(lines))

    start = next((i for i, l in enumerate(lines) if l.rstrip() == heading), None)
    if start is not None:
        end = section_end(start)  # the section is replaced
    else:
        # A woken-ahead run's section the first time: inserted right after the sleeping loop's.
        base = next((i for i, l in enumerate(lines) if l.rstrip() == HEADING), None)
        if base is None or not heading.startswith(HEADING + ","):
            sys.exit(f"loop_timing: {heading!r} not found in {doc}")
        start = end = section_end(base)
    text = "".join(lines[:start]) + new + "\n" + "".join(lines[end:])
    # The page's first line says every figure came from one performance.sh run; this section is not.
    claim = "every figure below was measured in that run"
    note = (" (but the section \"Real-time loop against the machine's floor\", regenerated on its own by "
            "`scripts/loop-timing.sh --doc`, which gives its own date and load)")
    if claim in text and note not in text:
        text = text.replace(claim, claim + note, 1)
    with open(doc, "w") as f:
        f.write(text)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--out")
    ap.add_argument("--runs")
    ap.add_argument("--commands")
    ap.add_argument("--cpu", default="?")
    ap.add_argument("--seconds", default="?")
    ap.add_argument("--commit", default="?")
    ap.add_argument("--invocation", default="scripts/loop-timing.sh")
    ap.add_argument("--wake-ahead-us", type=int, default=0)
    ap.add_argument("--splice")
    ap.add_argument("--section")
    args = ap.parse_args()
    if args.splice:
        splice(args.splice, args.section)
    else:
        analyse(args)


if __name__ == "__main__":
    sys.exit(main())
