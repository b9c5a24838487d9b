#!/bin/sh
# CAN session tests, run on a host with vcan0 (directly, or inside the qemu VM by
# scripts/vcan-tests.sh): plant-emulator on vcan0 and `axisbench run` against it, once armed
# (20 s square wave) and once without --arm (a dry run); the am32 rig commissioned with
# `nodes` and `param` then run armed; the day-one path on boards that stay powered;
# identification; the fault matrix. The results are checked afterwards by
# build/tests/test_vcan_results. POSIX sh (busybox in the VM).
#   vcan-session-tests.sh [RESULTS_DIR] [CONFIG]
set -e
out="${1:-/tmp/vcan-results}"
config="${2:-/data/vm-session.toml}"
mkdir -p "$out"
# The interface checks: a session on a vcan that is down (vcan2, left down by
# scripts/vcan-tests.sh) or missing (vcan9) is refused with the pre-arm exit status and the
# command that fixes it, before any session folder.
for iface in vcan2 vcan9; do
  status=0
  axisbench run --can "$iface" --config "$config" --out "$out/refused-$iface" --quiet \
    2>"$out/refused-$iface.err" || status=$?
  echo "$status" > "$out/refused-$iface.status"
  echo "vcan-session-tests: refused-$iface exit status $status"
done
# The armed and dry-run sessions: two emulated AP_Periph boards, bound by unique ID, that start
# without a node ID (the bench allocates them) and drive nothing until SafetyState SAFETY_OFF.
# The ESC board's ESC_CMD_TIMO is set to 1 s in its saved parameters, as a lab would for a rig
# whose commands come late: under plain emulation guest stalls exceed the firmware's 200 ms.
# (set -f: the TOML arrays' brackets are not file patterns.)
set -f
# Their allocation table is a file of their own: the static sessions after them refuse a table
# that gives a static node's ID to a board.
firmware="--set can.allocation_table=\"/tmp/axisbench-ap-periph-allocation.toml\" --set emulator.profile=ap_periph --set can.imu_unique_id=\"415842454d5501000000000000000000\" --set can.esc_node_ids=[30,30] --set can.esc_unique_ids=[\"415842454d5502000000000000000000\",\"415842454d5502000000000000000000\"]"
printf '415842454d5502000000000000000000 ESC_CMD_TIMO 1000\n' > "$out/emulator-state.txt"
#   run_against_emulator NAME PROFILE_ARGS [axisbench run options...]
run_against_emulator() {
  name="$1"
  profile_args="$2"
  shift 2
  # Both ask for SCHED_FIFO (the bench above the emulator): under emulation the VM has more
  # busy threads than vCPUs, and plain scheduling stalls the loop for up to ~10 ms.
  plant-emulator --can vcan0 --config "$config" $profile_args --state "$out/emulator-state.txt" \
    --truth "$out/$name-truth.csv" --quiet --rt &
  emulator=$!
  sleep 1
  status=0
  axisbench run --can vcan0 --config "$config" $profile_args --out "$out/$name" --quiet --rt "$@" ||
    status=$?
  kill -TERM "$emulator"
  wait "$emulator" || true
  echo "$status" > "$out/$name.status"
  echo "vcan-session-tests: $name exit status $status"
}
# The armed run: 23 s, of which the cold bus's allocation takes ~3 s (IMU board allocated 2.8 s,
# both boards known 3.7 s after the start over vcan), so that 20 s of square wave remain.
run_against_emulator armed "$firmware" --arm --duration 23 --profile square:low=0,high=0.1,period=4 \
  --set session.calibration_file="$out/none.json"
run_against_emulator dryrun "$firmware" --duration 6 --profile square:low=0,high=0.1,period=4 \
  --set session.calibration_file="$out/none.json"
# Commissioning over the bus: plant-emulator's am32 rig (the AP_Periph IMU board and
# one AM32 ESC per motor, all without a node ID) with its flash in a --state file, as a lab's
# rig: `nodes`, then ESC 0's TELEM_RATE set (AM32 keeps it in RAM), saved, the node restarted
# (it boots from its flash) and read back, then an armed session on the commissioned rig. Each
# command's stdout, stderr and exit status go to NAME.out, NAME.err, NAME.status.
am32="--set can.allocation_table=\"/tmp/axisbench-am32-allocation.toml\" --set emulator.profile=am32 --set can.imu_unique_id=\"415842454d5501000000000000000000\" --set can.esc_node_ids=[30,31] --set can.esc_unique_ids=[\"415842454d5510000000000000000000\",\"415842454d5511000000000000000000\"]"
plant-emulator --can vcan0 --config "$config" $am32 --state "$out/am32-state.txt" \
  --truth "$out/am32-armed-truth.csv" --quiet --rt &
emulator=$!
sleep 1
#   commission NAME AXISBENCH_ARGS...
commission() {
  name="$1"
  shift
  status=0
  axisbench "$@" --can vcan0 --config "$config" $am32 >"$out/$name.out" 2>"$out/$name.err" ||
    status=$?
  echo "$status" > "$out/$name.status"
  echo "vcan-session-tests: $name exit status $status"
}
# 12 s: the cold bus's allocation takes ~4-5 s of them (docs/emulator.md), more in the VM.
commission am32-nodes nodes --json --listen 12
commission am32-set param --node 30 set TELEM_RATE 50
commission am32-save param --node 30 save
commission am32-restart param --node 30 restart
commission am32-get param --node 30 get TELEM_RATE
status=0
axisbench run --can vcan0 --config "$config" $am32 --out "$out/am32-armed" --quiet --rt --arm \
  --duration 23 --profile square:low=0,high=0.1,period=4 \
  --set session.calibration_file="$out/none.json" || status=$?
kill -TERM "$emulator"
wait "$emulator" || true
echo "$status" > "$out/am32-armed.status"
echo "vcan-session-tests: am32-armed exit status $status"
# The day-one path against ONE plant-emulator that stays up between the commands, as
# a lab's boards stay powered: `nodes` on factory boards (no role bound: allocated 124 and 125),
# then with the roles bound to those boards: `nodes` meets them where they are (allocated
# earlier), `param --node 20` reaches the IMU board at its current ID, `--assign` reads the ESC
# board back at 30 after its restart, `--rebind` moves the IMU board to 20, then an armed run. No
# power cycle. Each command's stdout, stderr and exit status go to NAME.out, NAME.err,
# NAME.status; test_vcan_results checks them.
dayone="--set can.allocation_table=\"/tmp/axisbench-dayone-allocation.toml\" --set emulator.profile=ap_periph"
unbound="--set can.imu_unique_id=\"\" --set can.esc_unique_ids=[]"
bound="--set can.imu_unique_id=\"415842454d5501000000000000000000\" --set can.esc_node_ids=[30,30] --set can.esc_unique_ids=[\"415842454d5502000000000000000000\",\"415842454d5502000000000000000000\"]"
printf '415842454d5502000000000000000000 ESC_CMD_TIMO 1000\n' > "$out/dayone-state.txt"
plant-emulator --can vcan0 --config "$config" $dayone --state "$out/dayone-state.txt" --quiet \
  --rt &
emulator=$!
sleep 1
#   day_one NAME AXISBENCH_ARGS...
day_one() {
  name="$1"
  shift
  status=0
  axisbench "$@" --can vcan0 --config "$config" >"$out/$name.out" 2>"$out/$name.err" ||
    status=$?
  echo "$status" > "$out/$name.status"
  echo "vcan-session-tests: $name exit status $status"
}
day_one dayone-factory nodes --json --listen 12 $dayone $unbound
day_one dayone-bound nodes --json --listen 8 $dayone $bound
day_one dayone-param param --node 20 get INS_SAMPLE_RATE $dayone $bound
day_one dayone-assign nodes --assign --esc-order 30,30 $dayone $bound
day_one dayone-rebind nodes --rebind --listen 8 $dayone $bound
status=0
axisbench run --can vcan0 --config "$config" $dayone $bound --out "$out/dayone-armed" --quiet --rt \
  --arm --duration 12 --profile square:low=0,high=0.1,period=4 \
  --set session.calibration_file="$out/none.json" || status=$?
kill -TERM "$emulator"
wait "$emulator" || true
echo "$status" > "$out/dayone-armed.status"
echo "vcan-session-tests: dayone-armed exit status $status"
# Identification over the bus: `axisbench identify` against plant-emulator (J 0.04,
# p 13.8 unless the config says otherwise); the estimates are checked by test_vcan_results.
plant-emulator --can vcan0 --config "$config" --quiet --rt &
emulator=$!
sleep 1
status=0
axisbench identify --can vcan0 --arm --config "$config" --out "$out/identify" --quiet --rt \
  --set session.calibration_file="$out/none.json" || status=$?
kill -TERM "$emulator"
wait "$emulator" || true
echo "$status" > "$out/identify.status"
echo "vcan-session-tests: identify exit status $status"

# The fault matrix on vcan (docs/safety.md): one short armed session per fault, holding
# at 0. Emulator faults (--fault) act 7 s after the emulator started (~6 s into the bench's
# session, ~3 s into the closed loop); faults on the bench's process or on the interface are
# done by this script 6 s after the bench started, and their time is written to NAME.action_us
# (CLOCK_BOOTTIME from /proc/uptime, 10 ms resolution: the VM never suspends, so it is the
# bench's CLOCK_MONOTONIC). build/tests/test_vcan_results reads each session's files back
# and prints the matrix's rows.
uptime_us() { awk '{ printf "%d\n", $1 * 1000000 }' /proc/uptime; }
#   fault_case NAME DURATION EMULATOR_FAULT ACTION [axisbench run options...]
fault_case() {
  name="$1"
  duration="$2"
  emulator_fault="$3"
  action="$4"
  shift 4
  if [ -n "$emulator_fault" ]; then
    plant-emulator --can vcan0 --config "$config" --quiet --rt --truth "$out/$name-truth.csv" \
      --fault "$emulator_fault" &
  else
    plant-emulator --can vcan0 --config "$config" --quiet --rt --truth "$out/$name-truth.csv" &
  fi
  emulator=$!
  sleep 1
  axisbench run --can vcan0 --config "$config" --out "$out/$name" --quiet --rt --arm \
    --duration "$duration" --profile hold:value=0 --set session.calibration_file="$out/none.json" "$@" &
  bench=$!
  if [ -n "$action" ]; then
    sleep 6
    uptime_us > "$out/$name.action_us"
    # A bench that already ended (an earlier abort) makes a kill fail: say so and go on, so that
    # the cases after this one still run (test_vcan_results then reports this case's outcome).
    eval "$action" || echo "vcan-session-tests: $name: the action failed (the bench had ended?)"
  fi
  status=0
  wait "$bench" || status=$?
  kill -TERM "$emulator"
  wait "$emulator" || true
  ip link set vcan0 up 2>/dev/null || true
  echo "$status" > "$out/$name.status"
  echo "vcan-session-tests: $name exit status $status"
}
fault_case fault-imu-silence 10 imu-silence@7 ""
fault_case fault-imu-stuck 10 imu-stuck@7 ""
fault_case fault-imu-nan 10 imu-nan@7 ""
fault_case fault-esc-silence 10 esc-silence:1@7 ""
fault_case fault-tilt 10 torque-step:3@7 "" --set safety.tracking_error_limit_rad=1
fault_case fault-tracking 10 torque-step:0.6@7 "" --set safety.tracking_error_limit_rad=0.01
# The bench stopped for 1.2 s (as by a starved CPU): its deadlines pass while it sleeps (the VM's
# limit is 50 overruns, 1 s; the emulated ESCs stop on their own after 1 s without a command).
fault_case fault-stall 10 "" 'kill -STOP $bench; sleep 1.2; kill -CONT $bench'
# Bus-off and recovery as SocketCAN shows them to the application (vcan itself has no error
# states): a BUSOFF error frame, every write refused (ENETDOWN) while the controller is off the
# bus for 0.6 s, then a RESTARTED error frame. Zeros are held for 3 s after the abort, so that
# they are seen to reach the bus once it is back (each `ip`/`cansend` costs ~0.1-0.3 s here).
fault_case fault-bus-off 10 "" 'cansend vcan0 20000040#0000000000000000; ip link set vcan0 down;
  sleep 0.6; ip link set vcan0 up; cansend vcan0 20000100#0000000000000000' \
  --set session.zero_hold_s=3
fault_case fault-sigint 10 "" 'kill -INT $bench'
# A spool-down of 3 s: on a loaded host the VM has taken over 1 s between the two kills, and a
# second signal after the disarm is (rightly) nothing.
fault_case fault-sigint-twice 10 "" \
  'kill -INT $bench; sleep 0.05; uptime_us > "$out/$name.action_us"; kill -INT $bench' \
  --set session.spool_down_s=3
# Faults that must not abort: a foreign node flooding, shortened frames.
fault_case fault-foreign-flood 8 foreign-flood:77@0 ""
fault_case fault-bad-dlc 8 bad-dlc:0.01 ""

