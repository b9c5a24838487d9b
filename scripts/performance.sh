#!/usr/bin/env bash
# All the performance figures of docs/performance.md in one command: Google Benchmark microbenchmarks
# (bench_core, bench_codec, parsed from --benchmark_format=json), scripts/loop-timing.sh
# (cyclictest vs axisbench run at 1 ms and 20 ms, compute cost, IMU-to-command latency), and
# the peak RSS of a 60 s `axisbench run`; writes docs/performance.md with the machine it ran on.
#
#   scripts/performance.sh [BUILD_DIR]      (default: build; about 3-4 minutes)
#
# Installs rt-tests and time when missing. Not part of CI (slow, machine-dependent).
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/campaign-args.sh"
campaign_args performance nodoc "$@"
py=/usr/bin/python3
"$repo/scripts/install-packages.sh" time python3-numpy

start=$(date +%s)
work="$(mktemp -d /tmp/axisbench-performance.XXXX)"
echo "performance: measurements in $work" >&2

# Machine.
"$py" - "$work/machine.json" "$build" <<'PY'
import json, os, platform, subprocess, sys, datetime
cpu = "?"
with open("/proc/cpuinfo") as f:
    for line in f:
        if line.startswith("model name"):
            cpu = line.split(":", 1)[1].strip(); break
def sh(c):
    try: return subprocess.run(c, shell=True, capture_output=True, text=True).stdout.strip()
    except Exception: return "?"
osname = "?"
if os.path.exists("/etc/os-release"):
    for line in open("/etc/os-release"):
        if line.startswith("PRETTY_NAME="): osname = line.split("=", 1)[1].strip().strip('"')
ver = sh("uname -v")
m = dict(date=datetime.datetime.now().astimezone().strftime("%Y-%m-%d %H:%M:%S %Z"), cpu_model=cpu,
         nproc=os.cpu_count(), kernel=f"{platform.release()} ({ver})", os=osname,
         preempt="PREEMPT_RT" if "PREEMPT_RT" in ver else ("PREEMPT" if "PREEMPT" in ver else "none (voluntary/server)"),
         virt=sh("systemd-detect-virt 2>/dev/null || echo unknown") or "unknown",
         load=open("/proc/loadavg").read().split()[:3], build=sys.argv[2])
json.dump(m, open(sys.argv[1], "w"))
PY

# Microbenchmarks.
for b in bench_core bench_codec; do
  exe="$build/benchmarks/$b"
  if [[ -x "$exe" ]]; then
    echo "performance: $b" >&2
    "$exe" --benchmark_format=json --benchmark_min_time=0.2s >"$work/$b.json" 2>"$work/$b.err" ||
      "$exe" --benchmark_format=json --benchmark_min_time=0.2 >"$work/$b.json" 2>"$work/$b.err" ||
      { echo "performance: $b failed:" >&2; cat "$work/$b.err" >&2; rm -f "$work/$b.json"; }
  else
    echo "performance: $exe not built (configure with benchmarks on)" >&2
  fi
done

# Loop timing.
echo "performance: loop timing" >&2
LOOP_TIMING_OUT="$work/loop_timing" "$repo/scripts/loop-timing.sh" "$build" >"$work/loop_timing.md"

# The live view under load: 20 clients vs none on a 1 ms run.
echo "performance: live view under load" >&2
LIVE_LOAD_OUT="$work/live_load" "$repo/scripts/live-load.sh" "$build" >"$work/live_load.md" ||
  echo "performance: live-load failed (see $work/live_load)" >&2

# Peak RSS of a 60 s run (built-in emulator, real time, default config and profile).
echo "performance: 60 s axisbench run under /usr/bin/time -v" >&2
rss_args="--rt --duration 60 --quiet --no-report"  # --rt: without it a loaded machine can starve the loop into an abort
rc=0
/usr/bin/time -v "$axisbench" run $rss_args --out "$work/rss-session" >"$work/rss.stdout" 2>"$work/rss.txt" || rc=$?
"$py" - "$work" "$rc" "$rss_args" "$repo" <<'PY'
import json, re, sys
work, rc, args = sys.argv[1], int(sys.argv[2]), sys.argv[3]
t = open(f"{work}/rss.txt").read()
def grab(p):
    m = re.search(p, t)
    return m.group(1).strip() if m else "?"
s = json.load(open(f"{work}/rss-session/session.json"))
json.dump(dict(args=args, exit=rc, max_rss_kb=int(grab(r"Maximum resident set size \(kbytes\): (\d+)")),
               wall=grab(r"Elapsed \(wall clock\) time.*?: (\S+)"), user_s=grab(r"User time \(seconds\): (\S+)"),
               sys_s=grab(r"System time \(seconds\): (\S+)"), end_state=s.get("end_state"),
               steps=s.get("counters", {}).get("steps"), abort_reason=s.get("abort_reason")),
          open(f"{work}/rss.json", "w"))
sw = s.get("software_version")
m = json.load(open(f"{work}/machine.json"))
import subprocess
head = subprocess.run(["git", "-C", sys.argv[4], "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
m["software"] = f"{sw} (repository HEAD at measurement: {head or '?'})"
json.dump(m, open(f"{work}/machine.json", "w"))
PY

"$py" - "$work/machine.json" "$(( $(date +%s) - start ))" <<'PY'
import json, sys
m = json.load(open(sys.argv[1])); m["elapsed_s"] = int(sys.argv[2]); json.dump(m, open(sys.argv[1], "w"))
PY
"$py" "$repo/tools/performance_report.py" --dir "$work" --out "$repo/docs/performance.md"
[[ -f "$work/live_load/live_load.png" ]] && cp "$work/live_load/live_load.png" "$repo/docs/figures/live-load.png"
echo "performance: wrote $repo/docs/performance.md in $(( $(date +%s) - start )) s (raw data: $work)"
