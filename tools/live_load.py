#!/usr/bin/python3
"""The live view under load: a 1 ms real-time session with N WebSocket clients of
/api/stream against the same session with none, in one run, side by side.

Runs are interleaved A B B A ... (none, clients, clients, none, ...: --rounds pairs) so that a
drift of the machine during the run weighs on both alike. Each run is `axisbench run --live`
at 1 ms on the built-in emulator (`--rt --cpu CPU` with --rt); in a "clients" run, the clients
connect as soon as the console shows the live view's line (the session has started, before its
calibration) and read everything they are sent until the server closes. Lateness is the loop's
`loop_late_us` over the closed-loop rows of session.csv; rows lost are the recorder's
(`rows_dropped`, and `rows_written` against `steps`). The clients run in this process on the
same machine, so they also compete for its CPUs: a heavier case than browsers on another machine.

Writes into --out: each run's session folder, runs.json, live_load.md (the Markdown section)
and live_load.png (the lateness distributions); with --doc FILE, splices the section into FILE
(replacing a section of the same heading, else appending it) and copies the figure beside it
into figures/.
"""

import argparse
import base64
import json
import os
import selectors
import shutil
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

HEADING = "## Live view under load"
SET_1MS = ["--set", "control.step_s=0.001", "--set", "imu.rate_hz=500",
           "--set", "safety.still_rate_limit_rad_s=0.08"]


class StreamClient:
    """A minimal WebSocket client (RFC 6455, text frames from the server, unmasked) that counts
    rows and the server's `dropped` figure; it never writes after the handshake."""

    def __init__(self, host, port, rate):
        self.sock = socket.create_connection((host, port), timeout=10)
        key = base64.b64encode(os.urandom(16)).decode()
        self.sock.sendall((f"GET /api/stream?rate={rate} HTTP/1.1\r\nHost: {host}:{port}\r\n"
                           "Upgrade: websocket\r\nConnection: Upgrade\r\n"
                           f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n")
                          .encode())
        head = b""
        while b"\r\n\r\n" not in head:
            chunk = self.sock.recv(4096)
            if not chunk:
                raise RuntimeError("the server closed during the handshake")
            head += chunk
        status = head.split(b"\r\n", 1)[0]
        if b" 101 " not in status:
            raise RuntimeError(f"handshake refused: {status.decode(errors='replace')}")
        self.buffer = head.split(b"\r\n\r\n", 1)[1]
        self.sock.setblocking(False)
        self.rows = 0
        self.dropped = 0
        self.messages = 0
        self.closed = False
        self.fragments = b""  # a message the server sent in several frames (Beast fragments)

    def on_readable(self):
        try:
            chunk = self.sock.recv(1 << 20)
        except BlockingIOError:
            return
        except OSError:
            chunk = b""
        if not chunk:
            self.closed = True
            return
        self.buffer += chunk
        while True:
            b = self.buffer
            if len(b) < 2:
                return
            fin, opcode, n, at = b[0] & 0x80, b[0] & 0x0F, b[1] & 0x7F, 2
            if n == 126:
                if len(b) < 4:
                    return
                n, at = int.from_bytes(b[2:4], "big"), 4
            elif n == 127:
                if len(b) < 10:
                    return
                n, at = int.from_bytes(b[2:10], "big"), 10
            if len(b) < at + n:
                return
            payload, self.buffer = b[at:at + n], b[at + n:]
            if opcode in (0x0, 0x1):
                self.fragments += payload
                if not fin:
                    continue
                m = json.loads(self.fragments)
                self.fragments = b""
                self.rows += len(m["rows"])
                self.dropped = max(self.dropped, m["dropped"])
                self.messages += 1
            elif opcode == 0x8:
                self.closed = True
                return


def run_clients(host, port, n, rate, stop, result, cpus, niceness):
    # This thread only (Linux: a TID names one thread): the clients stand for viewers elsewhere,
    # so they stay off the loop's CPU and below the session's helpers, as a browser on the rig
    # computer would be asked to; the session itself keeps the CPUs and priority it was given.
    tid = threading.get_native_id()
    if cpus:
        os.sched_setaffinity(tid, cpus)
    os.setpriority(os.PRIO_PROCESS, tid, niceness)
    clients = [StreamClient(host, port, rate) for _ in range(n)]
    result["connected"] = len(clients)
    sel = selectors.DefaultSelector()
    for c in clients:
        sel.register(c.sock, selectors.EVENT_READ, c)
    while not stop.is_set() and not all(c.closed for c in clients):
        for key, _ in sel.select(timeout=0.2):
            c = key.data
            c.on_readable()
            if c.closed:
                # Closing answers the server's close frame, so its last look ends at once.
                sel.unregister(c.sock)
                c.sock.close()
    result["rows"] = [c.rows for c in clients]
    result["dropped"] = [c.dropped for c in clients]
    for c in clients:
        c.sock.close()


def client_cpus(args):
    """The CPUs the clients may use: --client-cpus, or with --rt every CPU but the loop's."""
    if args.client_cpus:
        return sorted(int(c) for c in args.client_cpus.split(","))
    if args.rt:
        others = sorted(os.sched_getaffinity(0) - {args.cpu})
        return others or [args.cpu]
    return []


def wait_for_line(path, process, prefix, bound_s=60.0):
    deadline = time.monotonic() + bound_s
    while time.monotonic() < deadline:
        for line in Path(path).read_text().splitlines():
            if line.startswith(prefix):
                return line
        if process.poll() is not None:
            sys.exit(f"live_load: axisbench exited ({process.returncode}) before serving; "
                     f"see {path}")
        time.sleep(0.05)
    sys.exit(f"live_load: no '{prefix}' line within {bound_s} s; see {path}")


def cpu_counts(cpu):
    """The loop CPU's interrupt counts by name (/proc/interrupts: LOC, CAL, RES, TLB, ...; the
    numbered device lines summed as "devices") and its softirqs (/proc/softirqs: NET_RX, TIMER,
    RCU, SCHED, ...): a run's share is the difference of two readings."""
    counts = {}
    with open("/proc/interrupts") as f:
        f.readline()
        for line in f:
            fields = line.split()
            if len(fields) < cpu + 2 or not fields[cpu + 1].isdigit():
                continue
            name = fields[0].rstrip(":")
            key = "devices" if name.isdigit() else name
            counts[key] = counts.get(key, 0) + int(fields[cpu + 1])
    with open("/proc/softirqs") as f:
        f.readline()
        for line in f:
            fields = line.split()
            if len(fields) >= cpu + 2 and fields[cpu + 1].isdigit():
                counts[fields[0].rstrip(":")] = int(fields[cpu + 1])
    return counts


def one_run(args, kind, index, out):
    sess = out / f"{index:02d}-{kind}"
    with socket.socket() as s:  # a free port (the race with another process is harmless here)
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    cmd = [args.axisbench, "run"]
    if args.rt:
        cmd += ["--rt", "--cpu", str(args.cpu)]
    cmd += ["--live", f"127.0.0.1:{port}", "--profile", "hold:value=0",
            "--duration", str(args.seconds), "--out", str(sess), "--quiet", "--no-report",
            "--set", f"session.calibration_file={out / f'cal-{index:02d}.json'}"] + SET_1MS
    for kv in args.set:
        cmd += ["--set", kv]
    stderr_path = out / f"{index:02d}-{kind}.stderr"
    load1 = os.getloadavg()[0]
    counts_before = cpu_counts(args.cpu)
    with open(stderr_path, "w") as err:
        p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=err)
    clients = {}
    stop = threading.Event()
    thread = None
    wait_for_line(stderr_path, p, "live view: ")
    if kind == "clients":
        thread = threading.Thread(target=run_clients,
                                  args=("127.0.0.1", port, args.clients, args.rate, stop, clients,
                                        client_cpus(args), args.client_nice))
        thread.start()
    p.wait()
    counts_after = cpu_counts(args.cpu)
    stop.set()
    if thread:
        thread.join()
    on_cpu = {k: v - counts_before.get(k, 0) for k, v in counts_after.items()
              if v - counts_before.get(k, 0) > 0}
    return {"kind": kind, "index": index, "dir": str(sess), "exit": p.returncode, "load1": load1,
            "command": cmd, "clients": clients, "cpu_counts": on_cpu}


def analyse(run):
    import numpy as np
    sess = Path(run["dir"])
    j = json.loads((sess / "session.json").read_text())
    c = j["counters"]
    with open(sess / "session.csv") as f:
        header = f.readline().strip().split(",")
        col_state, col_late = header.index("state"), header.index("loop_late_us")
        late = [float(r[col_late]) for r in (line.rstrip("\n").split(",") for line in f)
                if r[col_state] == "closed_loop"]
    late = np.array(late)
    q = np.percentile(late, [50, 90, 99, 99.9]) if late.size else [float("nan")] * 4
    live = c.get("live", {})
    return {
        "steps": c["steps"], "rows_written": c["rows_written"], "rows_dropped": c["rows_dropped"],
        "overruns": c.get("overruns"), "closed_loop_rows": int(late.size),
        "p50": q[0], "p90": q[1], "p99": q[2], "p999": q[3],
        "max": float(late.max()) if late.size else float("nan"),
        "end_state": j.get("end_state"), "ring_dropped": live.get("ring_dropped"),
        "client_rows_sent": live.get("client_rows_sent"),
        "client_rows_dropped": live.get("client_rows_dropped"),
        "late": late,
    }


def figure(runs, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for r in runs:
        late = np.sort(r["a"]["late"])
        if not late.size:
            continue
        tail = 1.0 - np.arange(late.size) / late.size
        style = "-" if r["kind"] == "clients" else "--"
        ax.semilogy(late, tail, style, label=f"run {r['index']}: {r['kind']}")
    ax.set_xlabel("loop lateness (us), closed-loop steps")
    ax.set_ylabel("fraction of steps later than x")
    ax.set_title("1 ms loop with and without live-view clients")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def section(args, runs, quiet):
    lines = [HEADING, ""]
    lines.append(
        f"Measured by `scripts/live-load.sh` on {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}"
        f" (commit {args.commit}): a {args.seconds} s real-time `run` at 1 ms "
        f"({'`--rt --cpu ' + str(args.cpu) + '`' if args.rt else 'no --rt'}, the built-in emulator, "
        f"`--profile hold:value=0`, the 1 ms settings above"
        f"{''.join(', `--set ' + kv + '`' for kv in args.set)}) with `--live`, with {args.clients} "
        f"WebSocket clients of `/api/stream?rate={args.rate}` and with none, interleaved "
        f"({', '.join(r['kind'] for r in runs)}). The clients run on the same machine, "
        f"{('on CPU ' + ','.join(map(str, client_cpus(args)))) if client_cpus(args) else 'on any CPU'}"
        f", nice {args.client_nice} (as a browser on the rig computer should be; from another "
        "machine only the network stack's share would be left). "
        "Lateness over the closed-loop steps." + (f" {args.note}" if args.note else ""))
    if not quiet:
        lines += ["", "**Not a figure for this page: the machine was not quiet** (load average "
                  f"{max(r['load1'] for r in runs):.2f} at a run's start, above 0.5)."]
    lines += ["", "| run | clients | load | closed-loop steps | p50 (us) | p90 | p99 | p99.9 | max | "
              "overruns | rows written / steps | rows lost | rows to clients / dropped for them | "
              "ring dropped |", "|" + "---|" * 14]
    for r in runs:
        a = r["a"]
        sent = (f"{sum(r['clients'].get('rows', []))} / {a['client_rows_dropped']}"
                if r["kind"] == "clients" else "-")
        lines.append(
            f"| {r['index']} | {args.clients if r['kind'] == 'clients' else 0} | {r['load1']:.2f} | "
            f"{a['closed_loop_rows']} | {a['p50']:.1f} | {a['p90']:.1f} | {a['p99']:.1f} | "
            f"{a['p999']:.1f} | {a['max']:.1f} | {a['overruns']} | {a['rows_written']} / "
            f"{a['steps']} | {a['rows_dropped']} | {sent} | {a['ring_dropped']} |")
    for kind in ("none", "clients"):
        sel = [r["a"] for r in runs if r["kind"] == kind]
        if sel:
            import numpy as np
            late = np.concatenate([s["late"] for s in sel])
            p = np.percentile(late, [50, 99, 99.9]) if late.size else [float("nan")] * 3
            lines.append("")
            lines.append(f"- **{kind}**: over {late.size} closed-loop steps, p50 {p[0]:.1f} us, "
                         f"p99 {p[1]:.1f} us, p99.9 {p[2]:.1f} us; rows lost "
                         f"{sum(s['rows_dropped'] for s in sel)}.")
    # Each round is a pair (none, clients or clients, none): its p99 ratio clients/none is
    # measured minutes apart on the same machine, so the median over pairs says more than the
    # pooled figures when the host's own noise moves the p99 from run to run.
    ratios = pair_ratios(runs)
    if ratios:
        import numpy as np
        lines.append("")
        lines.append(
            "- **p99 ratio clients / none, per pair** (round by round): "
            + ", ".join(f"{x:.2f}" for x in ratios)
            + f"; median **{float(np.median(ratios)):.2f}** (min {min(ratios):.2f}, "
            f"max {max(ratios):.2f}) over {len(ratios)} pairs.")
    # Whatever the kernel did on the loop's CPU during each run (start to exit of the process):
    # a run whose wake-ups are held there shows what held them beside the runs that were not.
    lines.append("")
    lines.append(
        f"- interrupts and softirqs taken by CPU {args.cpu} during each run (/proc/interrupts, "
        "/proc/softirqs; \"devices\" = the numbered device lines): " + "; ".join(
            f"run {r['index']} ({r['kind']}): "
            + ", ".join(f"{k} {v}" for k, v in sorted(r.get("cpu_counts", {}).items()))
            for r in runs) + ".")
    lines += ["", "![lateness with and without clients](figures/live-load.png)", ""]
    return "\n".join(lines)


def pair_ratios(runs):
    """p99 clients / p99 none of each complete round (runs 2k and 2k+1)."""
    ratios = []
    for k in range(0, len(runs) - 1, 2):
        by_kind = {r["kind"]: r["a"]["p99"] for r in runs[k:k + 2]}
        if set(by_kind) == {"none", "clients"} and by_kind["none"] > 0:
            ratios.append(by_kind["clients"] / by_kind["none"])
    return ratios


def splice(doc, text):
    lines = Path(doc).read_text().splitlines(keepends=True)
    start = next((i for i, l in enumerate(lines) if l.rstrip() == HEADING), None)
    if start is None:
        body = "".join(lines).rstrip("\n") + "\n\n" + text
    else:
        end = next((i for i in range(start + 1, len(lines)) if lines[i].startswith("## ")),
                   len(lines))
        body = "".join(lines[:start]) + text + "\n" + "".join(lines[end:])
    # The page's first line says every figure came from one performance.sh run; this section is not.
    claim = "every figure below was measured in that run"
    note = ' (and the section "Live view under load", by `scripts/live-load.sh --doc`)'
    if claim in body and note not in body:
        body = body.replace(claim, claim + note, 1)
    Path(doc).write_text(body)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--axisbench", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--seconds", type=int, default=60)
    ap.add_argument("--clients", type=int, default=20)
    ap.add_argument("--rate", type=float, default=50.0, help="rows/s each client asks for")
    ap.add_argument("--rounds", type=int, default=1, help="pairs: none+clients, clients+none, ...")
    ap.add_argument("--rt", action="store_true")
    ap.add_argument("--cpu", type=int, default=max(0, (os.cpu_count() or 1) - 1))
    ap.add_argument("--client-cpus", default="",
                    help="CPUs for the clients, e.g. 0 (default: with --rt all but --cpu)")
    ap.add_argument("--client-nice", type=int, default=10)
    ap.add_argument("--commit", default="?")
    ap.add_argument("--set", action="append", default=[],
                    help="KEY=VALUE for every run (e.g. widened limits for a trial on a busy machine)")
    ap.add_argument("--note", default="", help="a sentence on how the machine was set up")
    ap.add_argument("--doc")
    ap.add_argument("--force", action="store_true", help="--doc even on a busy machine")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    order = []
    for r in range(args.rounds):
        order += ["none", "clients"] if r % 2 == 0 else ["clients", "none"]
    runs = []
    for i, kind in enumerate(order):
        print(f"live_load: run {i} ({kind}), load {os.getloadavg()[0]:.2f}", file=sys.stderr)
        run = one_run(args, kind, i, out)
        if run["exit"] != 0:
            sys.exit(f"live_load: run {i} exited {run['exit']}: see {out}")
        if kind == "clients" and run["clients"].get("connected") != args.clients:
            sys.exit(f"live_load: run {i}: only {run['clients'].get('connected')} clients")
        run["a"] = analyse(run)
        runs.append(run)
    quiet = all(r["load1"] < 0.5 for r in runs)
    figure(runs, out / "live_load.png")
    text = section(args, runs, quiet)
    (out / "live_load.md").write_text(text)
    (out / "runs.json").write_text(json.dumps(
        [{k: v for k, v in r.items() if k != "a"} | {"a": {k: v for k, v in r["a"].items()
                                                            if k != "late"}} for r in runs],
        indent=2))
    print(text)
    lost = sum(r["a"]["rows_dropped"] for r in runs) + sum(
        r["a"]["steps"] - r["a"]["rows_written"] for r in runs)
    if args.doc:
        if not quiet and not args.force:
            sys.exit("live_load: the machine was not quiet (load >= 0.5): not spliced into "
                     f"{args.doc} (--force to do it anyway); the section is in {out}")
        splice(args.doc, text)
        figures = Path(args.doc).parent / "figures"
        figures.mkdir(exist_ok=True)
        shutil.copyfile(out / "live_load.png", figures / "live-load.png")
    if lost:
        sys.exit(f"live_load: {lost} rows lost in the recorder")


if __name__ == "__main__":
    main()
