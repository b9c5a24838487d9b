# Sourced by the timing scripts (scripts/loop-timing.sh, scripts/live-load.sh): the
# scheduler's load balancing off while they measure, and the function-call IPIs a CPU takes.
#
# With load balancing on, an idle CPU is a candidate for nohz idle balancing: whenever another
# CPU has two runnable tasks (the bench's recorder and emulator threads, a kworker writing the
# session's files, a live-view client) the kernel kicks the idle one with a function-call IPI
# to pull work, and a kick that lands as the loop wakes delays it. Measured on this machine at
# 20 ms, 40 s each: cyclictest took 10 such IPIs on its CPU, a loopback `run --rt` 131;
# cyclictest with two threads busy 3 ms in 20 on the other CPU took 2 025 (one a wake-up).
# With the root cpuset's sched_load_balance at 0 every CPU is its own domain, no CPU joins idle
# balancing (kernel/sched/fair.c nohz_balance_enter_idle: "a completely isolated CPU ... don't
# play"), and the count fell to 26: what `isolcpus=domain,N` does at boot on a rig computer.
# Every thread the scripts start is pinned (cyclictest -a; axisbench --rt pins the loop and puts
# its other threads on the other CPUs), so nothing needs moving.
#
#   balance_off MODE CPU   MODE off (turn it off, put back by restore_balance) or on (leave it);
#                          sets balance_note to a sentence for the report
#   restore_balance        puts the saved value back (call it from an EXIT trap)
#   cpu_calls CPU          function-call IPIs (the CAL line of /proc/interrupts) taken so far
#   unmovable_on CPU       interrupts CPU has taken so far from devices whose affinity cannot be
#                          changed (managed interrupts, e.g. virtio-blk's: read-only
#                          smp_affinity_list)
#   quietest_cpu           the CPU that has taken the fewest of those, the last CPU on a tie
#                          (axisbench --rt's own default): the one to measure a loop on
balance_file=/sys/fs/cgroup/cpuset/cpuset.sched_load_balance
balance_was=""
balance_note=""
balance_off() {
  local mode=$1 cpu=$2
  balance_note="Scheduler load balancing left on (on)."
  [[ $mode == off ]] || return 0
  if [[ -w $balance_file ]]; then
    balance_was=$(cat "$balance_file")
    echo 0 >"$balance_file"
    balance_note="Scheduler load balancing off for the runs (the root cpuset's sched_load_balance 0, put back afterwards), so the idle measured CPU is never kicked to balance the other threads, as \`isolcpus=domain,$cpu\` would do."
  else
    balance_note="Scheduler load balancing could not be turned off (no writable $balance_file: cgroup v1 cpuset not mounted): the idle measured CPU may be kicked to balance the other threads."
  fi
}
restore_balance() {
  [[ -n $balance_was ]] && echo "$balance_was" >"$balance_file" 2>/dev/null
  balance_was=""
}
cpu_calls() { awk -v col=$(( $1 + 2 )) '$1 == "CAL:" { print $col + 0; f = 1 } END { if (!f) print 0 }' /proc/interrupts; }
unmovable_on() {
  local c=$1 n=0 d irq
  for d in /proc/irq/[0-9]*; do
    [[ $(stat -c %A "$d/smp_affinity_list" 2>/dev/null) == *w* ]] && continue
    irq=${d##*/}
    n=$(( n + $(awk -v irq="$irq:" -v col=$(( c + 2 )) '$1 == irq { print $col + 0; f = 1 } END { if (!f) print 0 }' /proc/interrupts) ))
  done
  echo "$n"
}
quietest_cpu() {
  local ncpu c n best cpu
  ncpu=$(nproc)
  cpu=$(( ncpu - 1 )); best=$(unmovable_on "$cpu")
  for (( c = ncpu - 2; c >= 0; c-- )); do
    n=$(unmovable_on "$c"); if (( n < best )); then cpu=$c; best=$n; fi
  done
  echo "$cpu"
}
