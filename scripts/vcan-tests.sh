#!/usr/bin/env bash
# The real-SocketCAN stage: runs build/tests/test_socketcan (and the CAN session tests) on
# vcan0/vcan1 -- directly when this kernel has vcan, otherwise inside the qemu VM
# (scripts/vcan-vm.sh). Never skipped: without vcan and without a working VM it fails.
#   scripts/vcan-tests.sh [BUILD_DIR]
set -euo pipefail
cd "$(dirname "$0")/.."
build="${1:-build}"
tests="$build/tests/test_socketcan"
emulator="$build/bench/plant-emulator"
axisbench="$build/bench/axisbench"
for f in "$tests" "$emulator" "$axisbench"; do
  [ -x "$f" ] || { echo "vcan-tests: $f is not built (run scripts/setup.sh first)" >&2; exit 1; }
done
started=$(date +%s%N)

# The commands run on the vcan host (here or in the VM). tbf on vcan1 makes a flood of writes
# fail with ENOBUFS, as on a congested bus (DESIGN.md section 4); vcan2 is left down, for the
# interface checks' refusal.
results=$(mktemp -d)
stage='tc qdisc add dev vcan1 root tbf rate 100kbit burst 1600 limit 3000 && { ip link show vcan2 >/dev/null 2>&1 || ip link add dev vcan2 type vcan; } && ip link set vcan2 down && test_socketcan && vcan-session-tests.sh'

have_local_vcan() {
  ip link show vcan0 >/dev/null 2>&1 && ip link show vcan1 >/dev/null 2>&1 && return 0
  [ "$(id -u)" -eq 0 ] || return 1
  modprobe vcan 2>/dev/null || return 1
  ip link add dev vcan0 type vcan 2>/dev/null || true
  ip link add dev vcan1 type vcan 2>/dev/null || true
  ip link set up vcan0 && ip link set up vcan1
}

if have_local_vcan; then
  echo "vcan-tests: this kernel has vcan: running directly"
  tc qdisc del dev vcan1 root 2>/dev/null || true
  export PATH="$PWD/$build/tests:$PWD/$build/bench:$PWD/scripts:$PATH"
  status=0
  top=$PWD
  (cd "$(mktemp -d)" && bash -c "$stage '$results' '$top/tests/vcan/vm-session.toml'") || status=$?
else
  echo "vcan-tests: no vcan in this kernel: running in the qemu VM (scripts/vcan-vm.sh)"
  export AXISBENCH_VCAN_IN_VM=1
  status=0
  scripts/vcan-vm.sh --timeout 1500 --file "$tests" --file "$emulator" --file "$axisbench" \
    --file /usr/bin/cansend \
    --file scripts/vcan-session-tests.sh --file tests/vcan/vm-session.toml \
    --collect "/tmp/vcan-results:$results" -- "$stage" || status=$?
fi
if [ "$status" -eq 0 ]; then
  echo "vcan-tests: checking the CAN session results in $results"
  AXISBENCH_VCAN_RESULTS="$results" "$build/tests/test_vcan_results" || status=$?
fi
elapsed_ms=$((($(date +%s%N) - started) / 1000000))
echo "vcan-tests: stage took $((elapsed_ms / 1000)).$(printf %03d $((elapsed_ms % 1000))) s, exit status $status"
exit "$status"
