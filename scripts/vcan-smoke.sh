#!/usr/bin/env bash
# First CI check of the virtual CAN VM (scripts/vcan-vm.sh, DESIGN.md §4): in the qemu VM,
# shows vcan0's details, does a candump/cansend round trip of one frame on vcan0, and checks
# that a tbf qdisc (module sch_tbf) makes a write flood fail with ENOBUFS (cangen on vcan1).
# Exit 0 when all of it worked.   scripts/vcan-smoke.sh [--timeout SECONDS]
set -euo pipefail
cd "$(dirname "$0")/.."
timeout_s=300
if [[ ${1:-} == --timeout ]]; then timeout_s=${2:?--timeout needs SECONDS}; fi

out=$(mktemp)
trap 'rm -f "$out"' EXIT

# candump gets 1 s to start (the VM is ~20x slower than the host) and 20 s for the frame.
# shellcheck disable=SC2016  # expanded by the VM's shell
vm_command='ip -details link show vcan0
candump -T 20000 -n 1 vcan0 & dump=$!
sleep 1
cansend vcan0 123#DEADBEEF
wait $dump; echo "candump exit=$?"
tc qdisc add dev vcan1 root tbf rate 100kbit burst 1600 limit 3000 && tc qdisc show dev vcan1
cangen vcan1 -g 0 -I 42 -L 8 -D i -n 5000; echo "cangen exit=$?"'

status=0
scripts/vcan-vm.sh --timeout "$timeout_s" \
  --file /usr/bin/cansend --file /usr/bin/candump --file /usr/bin/cangen \
  -- "$vm_command" 2>&1 | tee "$out" || status=$?

fail() { echo "vcan-smoke: FAIL: $*" >&2; exit 1; }
[[ $status -eq 0 ]] || fail "scripts/vcan-vm.sh exited with $status"
grep -qE '^[0-9]+: vcan0: <.*UP' "$out" || fail "vcan0 is not up"
grep -qE '^ +vcan ' "$out" || fail "ip -details does not show vcan0 as a vcan device"
grep -qE 'vcan0 +123 +\[4\] +DE AD BE EF' "$out" || fail "candump did not receive 123#DEADBEEF"
grep -q '^candump exit=0' "$out" || fail "candump did not exit 0"
grep -q '^qdisc tbf .* root' "$out" || fail "no tbf qdisc on vcan1 (module sch_tbf)"
grep -qi 'no buffer space available' "$out" || fail "a write flood through tbf did not fail with ENOBUFS"
echo "vcan-smoke: OK (vcan0 up, round trip of 123#DEADBEEF, ENOBUFS through tbf)"
