#!/usr/bin/env bash
# The real-time loop against the machine's floor, as paired, interleaved
# repetitions: for each period (1 ms and 20 ms) and each of LOOP_PAIRS rounds, cyclictest
# (rt-tests), then `axisbench run --rt` in two configurations, all at SCHED_FIFO 80 on the same
# CPU for the same time:
#   emulator  the built-in emulator (its thread SCHED_OTHER on the other CPUs, session.json
#             "threads" shows it) on the in-process bus: what the bench measures on this machine;
#   loopback  `--can loopback`: the bench alone on an in-process bus with no rig and no emulator
#             behind it (nothing answers, so the session is a dry run: no checks, no calibration,
#             the loop idles to the end sending a zero RawCommand every step and NodeStatus at
#             1 Hz, rows and frames recorded by the recorder thread). It is the bench's own floor
#             (the process a rig on SocketCAN would see: the loop and the recorder, no emulator),
#             minus the controller's arithmetic (~0.1 us a step, bench_core) and the decoding of
#             received frames (~0.2 us per RawIMU, bench_codec).
# The order of the two bench runs alternates from round to round (emulator first in odd rounds),
# so neither always follows cyclictest directly. Each pair's p99 ratio is that bench run's p99
# lateness over the same round's cyclictest p99; the report gives every pair, the median
# and spread (min, max) over pairs, and the band the median would fall in (5th-95th percentile)
# for a bench exactly as good as cyclictest, from the spread of cyclictest's own runs in the set.
#
#   scripts/loop-timing.sh [BUILD_DIR] [--doc FILE]    (default build; ~ pairs x 2 x 65 s)
#   LOOP_S=20 LOOP_PAIRS=5 LOOP_PERIODS="1000 20000" LOOP_TIMING_OUT=/tmp/lt scripts/loop-timing.sh
#   (PAIRS=N works as LOOP_PAIRS=N; LOOP_S_20MS sets the 20 ms runs' length apart; LOOP_CPU,
#   LOOP_IRQS=move|leave, LOOP_BALANCE=off|on, LOOP_CT_MAIN=other|same: the measured CPU, its interrupts, the
#   scheduler's load balancing and where cyclictest's main thread runs, see below)
#
# Output: the Markdown section "Real-time loop against the machine's floor" on stdout (with
# --doc FILE, also spliced into FILE in place of that section: docs/performance.md); raw
# cyclictest logs, sessions, runs.tsv and loop_timing.json in $LOOP_TIMING_OUT (default: a new
# /tmp/axisbench-loop-timing.XXXX). Run it on a quiet machine: it prints the load average before
# each run. Not part of CI.
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/campaign-args.sh"
campaign_args loop-timing doc "$@"
secs="${LOOP_S:-20}"
pairs="${LOOP_PAIRS:-${PAIRS:-5}}"  # PAIRS is accepted as a short name for LOOP_PAIRS
periods="${LOOP_PERIODS:-1000 20000}"
[[ $secs =~ ^[0-9]+$ && $secs -ge 1 ]] || { echo "loop-timing: LOOP_S=$secs: whole seconds per run, 1 or more" >&2; exit 2; }
# The 20 ms runs' length apart: at 20 ms a 20 s run has 1 000 wake-ups, so its p99 is its 10th
# worst and one host hiccup moves it; LOOP_S_20MS=100 gives 5 000 (the 1 ms runs' 20 000 take
# 20 s). Default: LOOP_S.
secs_20ms="${LOOP_S_20MS:-$secs}"
[[ $secs_20ms =~ ^[0-9]+$ && $secs_20ms -ge 1 ]] || { echo "loop-timing: LOOP_S_20MS=$secs_20ms: whole seconds per 20 ms run, 1 or more" >&2; exit 2; }
secs_for() { if [[ $1 -eq 1000 ]]; then echo "$secs"; else echo "$secs_20ms"; fi; }
[[ $pairs =~ ^[0-9]+$ && $pairs -ge 1 ]] || { echo "loop-timing: LOOP_PAIRS=$pairs: pairs per period, 1 or more (5 or more for the issue-19 figures)" >&2; exit 2; }
for p in $periods; do
  [[ $p == 1000 || $p == 20000 ]] || { echo "loop-timing: LOOP_PERIODS has $p: each period must be 1000 or 20000 (us; the settings for other steps are not written)" >&2; exit 2; }
done
out="${LOOP_TIMING_OUT:-$(mktemp -d /tmp/axisbench-loop-timing.XXXX)}"
mkdir -p "$out"
py=/usr/bin/python3
"$repo/scripts/install-packages.sh" rt-tests python3-numpy

# The measured CPU (cyclictest -a and axisbench --rt --cpu alike): LOOP_CPU, or by default the
# CPU that takes the fewest interrupts of the devices whose affinity cannot be changed (managed
# interrupts, e.g. virtio-blk's here: read-only smp_affinity_list; counts so far in
# /proc/interrupts), the last CPU on a tie (axisbench's own default).
source "$repo/scripts/lib/rt-tuning.sh"
ncpu=$(nproc)
if [[ -n ${LOOP_CPU:-} ]]; then
  cpu=$LOOP_CPU
  [[ $cpu =~ ^[0-9]+$ && $cpu -lt $ncpu ]] || { echo "loop-timing: LOOP_CPU=$cpu: a CPU number from 0 to $(( ncpu - 1 ))" >&2; exit 2; }
else
  cpu=$(quietest_cpu)
fi
echo "loop-timing: CPU $cpu (interrupts so far from unmovable devices there: $(unmovable_on "$cpu")), SCHED_FIFO 80, ${secs} s per 1 ms run and ${secs_20ms} s per 20 ms run, $pairs pairs per period, raw data in $out" >&2

# 1 ms needs more than control.step_s (the config refuses or the session aborts otherwise):
#  - imu.rate_hz: 1000 Hz RawIMU does not fit a 1 Mbit/s bus (7 frames, ~1.1 ms of wire time per
#    transfer: pre-arm refuses at ~100 Hz received); 500 Hz is the fastest whole multiple of
#    rig.plant_step_s (0.5 ms) that fits with margin;
#  - safety.still_rate_limit_rad_s: the gyro-noise spread during calibration grows with the rate
#    (0.044 rad/s at 500 Hz against the 0.04 limit);
#  - nothing else: the ADRC-EMC eigenvalues are bandwidths (control.*_bandwidth, rad/s: Table 1's
#    at 20 ms, the same continuous-time loop at 1 ms), and the overrun and tx-failure budgets are
#    in seconds (safety.overrun_budget_s 0.1 s = 100 steps at 1 ms, safety.tx_failure_budget_s
#    0.06 s = 60 steps), the values this script once computed by hand.
set_1ms=(--set control.step_s=0.001 --set imu.rate_hz=500 --set safety.still_rate_limit_rad_s=0.08)
set_20ms=(--set control.step_s=0.02)
# LOOP_WAKE_AHEAD_US: the bench runs wake that long before each deadline and spin onto it
# (session.wake_ahead_s; 0, the default, sleeps all the way as cyclictest does). Its section in
# the report is its own ("..., woken ahead (N us)"), beside the sleeping loop's.
wake_ahead_us="${LOOP_WAKE_AHEAD_US:-0}"
[[ $wake_ahead_us =~ ^[0-9]+$ && $wake_ahead_us -le 500 ]] || { echo "loop-timing: LOOP_WAKE_AHEAD_US=$wake_ahead_us: whole microseconds, 0 to 500 (half the 1 ms step)" >&2; exit 2; }
if [[ $wake_ahead_us -gt 0 ]]; then
  wake_s=$(awk -v us="$wake_ahead_us" 'BEGIN { printf "%g", us / 1e6 }')
  set_1ms+=(--set "session.wake_ahead_s=$wake_s")
  set_20ms+=(--set "session.wake_ahead_s=$wake_s")
fi
# Said where the figures go too (stderr, and the report's command list): the budgets are
# given in seconds, so nothing is scaled between the step sizes.
budgets_note="Budgets in seconds (safety.overrun_budget_s, safety.tx_failure_budget_s, their defaults): the same time at 1 ms and at 20 ms, nothing scaled by hand."
echo "loop-timing: $budgets_note" >&2

# Device interrupts off the measured CPU (LOOP_IRQS=move, the default; LOOP_IRQS=leave measures
# the machine as it is). The bench writes session.csv and can.log all along and cyclictest
# writes nothing, so wherever the disk's interrupt lands, its handler and BLOCK softirq run
# there. On this virtual machine virtio-blk's interrupt is managed (cannot be moved) and lands on
# CPU 1, the default loop CPU: an ftrace of a 5 s `run --rt` at 1 ms there found that handler
# between the loop's wake-up and its run in 11 of the 130 slowest wake-ups (none in
# cyclictest's), hence the choice of CPU above. The movable ones are moved: ordinary RT tuning
# (as isolating the CPU is), for cyclictest's runs and the bench's alike, every affinity put
# back on exit. Each run's count of device interrupts on the CPU is reported.
irqs_mode="${LOOP_IRQS:-move}"
[[ $irqs_mode == move || $irqs_mode == leave ]] || { echo "loop-timing: LOOP_IRQS=$irqs_mode: move or leave" >&2; exit 2; }
irq_saved=()
moved=()
restore_irqs() {
  local e
  for e in "${irq_saved[@]}"; do echo "${e#*=}" >"${e%%=*}/smp_affinity_list" 2>/dev/null || true; done
  irq_saved=()
}
trap restore_irqs EXIT
others=$(seq 0 $(( $(nproc) - 1 )) | grep -vx "$cpu" | paste -sd, -)
if [[ $irqs_mode == move && -n $others ]]; then
  for d in /proc/irq/[0-9]*; do
    # Managed interrupts (multi-queue devices) are read-only: they stay where they are (the
    # measured CPU was chosen to take the fewest of them). Root passes -w, hence the mode.
    [[ $(stat -c %A "$d/smp_affinity_list") == *w* ]] || continue
    was=$(cat "$d/smp_affinity_list")
    [[ $was == "$others" ]] && continue
    if echo "$others" >"$d/smp_affinity_list" 2>/dev/null; then irq_saved+=("$d=$was"); moved+=("${d##*/}"); fi
  done
  echo "loop-timing: LOOP_IRQS=move: ${#moved[@]} interrupts set to CPUs $others for the runs (put back on exit): ${moved[*]}" >&2
fi
# The scheduler's load balancing off for the runs (LOOP_BALANCE=off, the default; =on leaves it):
# why, in scripts/lib/rt-tuning.sh. Function-call IPIs taken by the measured CPU are counted per run.
balance_mode="${LOOP_BALANCE:-off}"
[[ $balance_mode == off || $balance_mode == on ]] || { echo "loop-timing: LOOP_BALANCE=$balance_mode: off or on" >&2; exit 2; }
balance_off "$balance_mode" "$cpu"
echo "loop-timing: $balance_note (LOOP_BALANCE=$balance_mode)" >&2
trap 'restore_irqs; restore_balance' EXIT

# Device interrupts (the numbered lines of /proc/interrupts) the measured CPU has taken so far.
cpu_irqs() { awk -v col=$(( cpu + 2 )) '$1 ~ /^[0-9]+:$/ { n += $col } END { print n + 0 }' /proc/interrupts; }

# cyclictest's main thread: by default on the other CPUs (--mainaffinity), so that its measured
# CPU holds one thread that sleeps a whole period, as the bench's loop CPU does. With -a alone
# rt-tests pins the main thread to the measured CPU too, and it wakes there every 10 ms (measured:
# 99 wake-ups/s; in 40 s at 20 ms the CPU took 11 402 local-timer interrupts under cyclictest
# against 4 368 under a loopback `run --rt`): at 20 ms its measured thread then never wakes a CPU
# that has idled more than 10 ms, the bench's always does, and the floor it gives is not the one
# the bench's loop can reach (p50 44-49 us against 52-53 with the main thread elsewhere, one
# 60 s run each). LOOP_CT_MAIN=same keeps rt-tests' default, for comparison with older figures.
ct_main_mode="${LOOP_CT_MAIN:-other}"
[[ $ct_main_mode == other || $ct_main_mode == same ]] || { echo "loop-timing: LOOP_CT_MAIN=$ct_main_mode: other or same" >&2; exit 2; }
ct_main=()
if [[ $ct_main_mode == other && -n $others ]]; then ct_main=(--mainaffinity="$others"); fi
if [[ ${#ct_main[@]} -gt 0 ]]; then
  ct_main_note="cyclictest's main thread on CPUs $others (--mainaffinity; LOOP_CT_MAIN=other): its measured CPU holds only the measured thread, which sleeps a whole period, as the bench's loop CPU holds only the loop. rt-tests' default (-a alone) puts the main thread on the measured CPU as well, where it wakes every 10 ms and keeps that CPU from idling more than 10 ms: at 20 ms a lower floor than a loop sleeping 20 ms can reach."
else
  ct_main_note="cyclictest's main thread on the measured CPU (rt-tests' default; LOOP_CT_MAIN=same or one CPU): it wakes there every 10 ms, so at 20 ms the measured CPU never idles more than 10 ms, while the bench's loop CPU idles the whole period."
fi
echo "loop-timing: $ct_main_note" >&2

runs="$out/runs.tsv"
printf 'period_us\tround\tkind\tpath\tload1\tstarted\texit\tcpu_irqs\tcpu_calls\n' >"$runs"
load1() { cut -d' ' -f1 /proc/loadavg; }
record() { printf '%s\t%s\t%s\t%s\t%s\t%s\t%s\t%s\t%s\n' "$@" >>"$runs"; }

bench_run() {  # period round kind
  local period=$1 round=$2 kind=$3 sess="$out/$3-${1}us-$2" rc=0 l started
  local extra=() target=()
  if [[ $period -eq 1000 ]]; then extra=("${set_1ms[@]}"); else extra=("${set_20ms[@]}"); fi
  [[ $kind == loopback ]] && target=(--can loopback)
  rm -rf "$sess"
  l=$(load1); started=$(date -u +%H:%M:%S); irq0=$(cpu_irqs); cal0=$(cpu_calls "$cpu")
  echo "loop-timing: ${period} us round $round: $kind (load $l)" >&2
  "$axisbench" run --rt --cpu "$cpu" "${target[@]}" --profile hold:value=0 --duration "$(secs_for "$period")" --quiet --no-report \
    --out "$sess" "${extra[@]}" >"$sess.stdout" 2>"$sess.stderr" || rc=$?
  grep -- "--rt" "$sess.stderr" | sed "s/^/loop-timing:   /" >&2 || true
  [[ $rc -eq 0 ]] || { echo "loop-timing: $kind at ${period} us exited $rc:" >&2; grep -E '^(!|error)' "$sess.stderr" >&2 || tail -n 3 "$sess.stderr" >&2; }
  record "$period" "$round" "$kind" "$sess" "$l" "$started" "$rc" $(( $(cpu_irqs) - irq0 )) $(( $(cpu_calls "$cpu") - cal0 ))
}

for period in $periods; do
  loops=$(( $(secs_for "$period") * 1000000 / period ))
  for round in $(seq 1 "$pairs"); do
    ct="$out/cyclictest-${period}us-$round.log"
    l=$(load1); started=$(date -u +%H:%M:%S); rc=0; irq0=$(cpu_irqs); cal0=$(cpu_calls "$cpu")
    echo "loop-timing: ${period} us round $round: cyclictest (load $l)" >&2
    cyclictest -m -p 80 --policy=fifo -a "$cpu" "${ct_main[@]}" -t 1 -i "$period" -l "$loops" -v >"$ct" 2>"$ct.err" || rc=$?
    [[ $rc -eq 0 ]] || { echo "loop-timing: cyclictest failed at ${period} us (no RT privilege?):" >&2; cat "$ct.err" >&2; }
    record "$period" "$round" cyclictest "$ct" "$l" "$started" "$rc" $(( $(cpu_irqs) - irq0 )) $(( $(cpu_calls "$cpu") - cal0 ))
    if (( round % 2 )); then order=(emulator loopback); else order=(loopback emulator); fi
    for kind in "${order[@]}"; do bench_run "$period" "$round" "$kind"; done
  done
done

commands="$out/commands.md"
{
  echo "    cyclictest -m -p 80 --policy=fifo -a $cpu ${ct_main[*]} -t 1 -v -i 1000 -l $(( secs * 1000 ))   # and -i 20000 -l $(( secs_20ms * 50 ))"
  echo "    axisbench run --rt --cpu $cpu [--can loopback] --profile hold:value=0 --duration $secs ${set_1ms[*]}   # 1 ms"
  echo "    axisbench run --rt --cpu $cpu [--can loopback] --profile hold:value=0 --duration $secs_20ms ${set_20ms[*]}   # 20 ms"
  echo
  echo "$budgets_note"
  echo
  cpu_why="LOOP_CPU"
  [[ -n ${LOOP_CPU:-} ]] || cpu_why="the one taking the fewest interrupts from devices whose affinity cannot be changed (managed interrupts, as virtio-blk's on a virtual machine)"
  if [[ $irqs_mode == move ]]; then
    echo "Measured CPU $cpu: $cpu_why. Device interrupts moved off it for the runs (LOOP_IRQS=move; put back afterwards): ${moved[*]:-none could be moved}. The bench writes its session files all along and cyclictest writes nothing, so the disk's interrupt on the measured CPU would count against the bench only."
  else
    echo "Measured CPU $cpu: $cpu_why. Device interrupts left where the machine routes them (LOOP_IRQS=leave)."
  fi
  echo
  echo "$balance_note (LOOP_BALANCE=$balance_mode)"
  echo
  echo "$ct_main_note"
} >"$commands"
head=$(git -C "$repo" rev-parse --short HEAD 2>/dev/null || echo "?")
"$py" "$repo/tools/loop_timing.py" --out "$out" --runs "$runs" --commands "$commands" --cpu "$cpu" \
  --seconds "$([[ $secs == "$secs_20ms" ]] && echo "$secs" || echo "$secs (1 ms) or $secs_20ms (20 ms)")" --commit "$head" \
  --wake-ahead-us "$wake_ahead_us" \
  --invocation "LOOP_S=$secs$([[ $secs == "$secs_20ms" ]] || echo " LOOP_S_20MS=$secs_20ms") LOOP_PAIRS=$pairs$([[ $wake_ahead_us -eq 0 ]] || echo " LOOP_WAKE_AHEAD_US=$wake_ahead_us") scripts/loop-timing.sh" \
  >"$out/loop_timing.md"
cat "$out/loop_timing.md"
if [[ ${#doc[@]} -gt 0 ]]; then
  "$py" "$repo/tools/loop_timing.py" --splice "${doc[1]}" --section "$out/loop_timing.md"
  echo "loop-timing: section replaced in ${doc[1]}" >&2
fi
