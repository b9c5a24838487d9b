#!/usr/bin/env bash
# The live view under load: a 1 ms real-time session with 20 WebSocket clients of
# the live view against the same session with none, in one run side by side (interleaved:
# none, clients[, clients, none ...]); the loop's lateness distribution of each and the rows the
# recorder lost (must be 0). tools/live_load.py does the work; this installs what it needs.
#
#   scripts/live-load.sh [BUILD_DIR] [--doc FILE]
#   LIVE_LOAD_S=60 LIVE_LOAD_CLIENTS=20 LIVE_LOAD_RATE=50 LIVE_LOAD_ROUNDS=1 LIVE_LOAD_RT=1 \
#     LIVE_LOAD_CLIENT_CPUS=0 LIVE_LOAD_CLIENT_NICE=10 LIVE_LOAD_BALANCE=off \
#     LIVE_LOAD_OUT=/tmp/ll scripts/live-load.sh build --doc docs/performance.md
#
# LIVE_LOAD_RT=1 (the default when root) runs the sessions with --rt --cpu LIVE_LOAD_CPU
# (default: the CPU taking the fewest unmovable device interrupts, as loop-timing.sh); the clients run niced (LIVE_LOAD_CLIENT_NICE, default 10) on
# LIVE_LOAD_CLIENT_CPUS (default: every CPU but the loop's). Output in $LIVE_LOAD_OUT (default a new /tmp/axisbench-live-load.XXXX):
# the sessions, runs.json, live_load.md, live_load.png; with --doc FILE the section "Live view
# under load" is spliced into FILE and the figure copied to figures/live-load.png beside it,
# only when every run started with a load average below 0.5 (LIVE_LOAD_FORCE=1 overrides).
# LIVE_LOAD_SET="KEY=VALUE ..." adds config overrides to every run (a trial on a busy machine
# needs the widened limits of tests/vcan/vm-session.toml, or the sessions abort before the
# figures mean anything). Run it on a quiet machine. Not part of CI. Exit status 1 when any row
# was lost.
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/campaign-args.sh"
campaign_args live-load doc "$@"
"$repo/scripts/install-packages.sh" python3-numpy python3-matplotlib
out="${LIVE_LOAD_OUT:-$(mktemp -d /tmp/axisbench-live-load.XXXX)}"
source "$repo/scripts/lib/rt-tuning.sh"
# The loop's CPU: LIVE_LOAD_CPU, or the one taking the fewest unmovable device interrupts (as
# loop-timing.sh chooses; here the last CPU takes virtio-blk's).
loop_cpu="${LIVE_LOAD_CPU:-$(quietest_cpu)}"
rt=()
if [[ ${LIVE_LOAD_RT:-$([[ $(id -u) -eq 0 ]] && echo 1 || echo 0)} == 1 ]]; then
  rt=(--rt --cpu "$loop_cpu")
fi
force=()
[[ ${LIVE_LOAD_FORCE:-0} == 1 ]] && force=(--force)
sets=()
for kv in ${LIVE_LOAD_SET:-}; do sets+=(--set "$kv"); done
# Load balancing off while it measures (LIVE_LOAD_BALANCE=off, the default; =on leaves it): the
# clients keep the other CPU busy, and with balancing on the kernel kicks the loop's idle CPU
# with an IPI to pull their work (scripts/lib/rt-tuning.sh).
balance_mode="${LIVE_LOAD_BALANCE:-off}"
[[ $balance_mode == off || $balance_mode == on ]] || { echo "live-load: LIVE_LOAD_BALANCE=$balance_mode: off or on" >&2; exit 2; }
balance_off "$balance_mode" "$loop_cpu"
trap restore_balance EXIT
echo "live-load: $balance_note (LIVE_LOAD_BALANCE=$balance_mode)" >&2
echo "live-load: load average now $(cut -d' ' -f1-3 /proc/loadavg); output in $out" >&2
/usr/bin/python3 "$repo/tools/live_load.py" --axisbench "$axisbench" --out "$out" \
  --seconds "${LIVE_LOAD_S:-60}" --clients "${LIVE_LOAD_CLIENTS:-20}" \
  --rate "${LIVE_LOAD_RATE:-50}" --rounds "${LIVE_LOAD_ROUNDS:-1}" \
  --client-cpus "${LIVE_LOAD_CLIENT_CPUS:-}" --client-nice "${LIVE_LOAD_CLIENT_NICE:-10}" \
  --commit "$(git -C "$repo" rev-parse --short HEAD 2>/dev/null || echo '?')" \
  --note "$balance_note" "${rt[@]}" "${force[@]}" "${sets[@]}" "${doc[@]}"
