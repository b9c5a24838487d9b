#pragma once
// The process's threads and their scheduling. The control loop is the thread that runs the
// session (it asks for SCHED_FIFO and one CPU with --rt); every other thread (the recorder, the
// built-in emulator, any later helper) is a HelperThread: created with explicit attributes
// (PTHREAD_EXPLICIT_SCHED, SCHED_OTHER, allowed on every CPU of the process but the loop's), so
// it never inherits the loop's policy or CPU, whichever is started first. When the loop
// reserves its CPU after helpers already run, reserve_loop_cpu() moves them off it.
//
// hold_cpu_wakeup_latency() keeps idle CPUs out of deep C-states for --rt, as cyclictest does.
//
// list_threads() measures what the kernel actually applies to each thread of the process
// (/proc/self/task, sched_getscheduler, sched_getparam, sched_getaffinity per TID), for
// session.json.

#include <pthread.h>
#include <sys/types.h>

#include <functional>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json_fwd.hpp>

namespace axisbench::bench {

/// A thread that is not the control loop. Movable, like std::thread; join() before it is
/// destroyed or reassigned (the destructor joins a still-running thread rather than terminate).
class HelperThread {
 public:
  HelperThread() = default;
  /// Starts `body` on a new thread named `name` (at most 15 characters shown, as
  /// pthread_setname_np allows). Returns once the thread runs and is known to reserve_loop_cpu().
  /// Throws std::system_error if the thread cannot be created.
  HelperThread(const std::string& name, std::function<void()> body);
  HelperThread(HelperThread&& other) noexcept;
  HelperThread& operator=(HelperThread&& other) noexcept;
  HelperThread(const HelperThread&) = delete;
  HelperThread& operator=(const HelperThread&) = delete;
  ~HelperThread();

  bool joinable() const { return joinable_; }
  void join();

 private:
  pthread_t handle_{};
  bool joinable_ = false;
};

/// Keeps helper threads off `cpu` (the loop's, once it pinned itself there), now and for every
/// helper created later; -1 releases it. Affinities are taken from the CPUs the process could
/// use at the first call into this module (made before the loop pins itself). If `cpu` is the
/// only one, helpers keep it. Returns the CPUs helpers may use from now on.
std::vector<int> reserve_loop_cpu(int cpu);

/// The CPUs helper threads are allowed on (all of the process's but the reserved one).
std::vector<int> helper_cpus();

/// The CPUs the process could run on as it was started (its affinity: taskset, a cgroup cpuset
/// and isolcpus leave fewer than the machine has online), in increasing order, never empty.
std::vector<int> process_cpus();

/// The CPUs the kernel keeps out of the scheduler's balancing (isolcpus=, read from
/// /sys/devices/system/cpu/isolated), in increasing order; empty when none or unreadable.
std::vector<int> isolated_cpus();

/// The machine's online CPUs (/sys/devices/system/cpu/online; their numbers may have gaps), in
/// increasing order; when unreadable, 0 to sysconf(_SC_NPROCESSORS_ONLN) - 1.
std::vector<int> online_cpus();

/// A kernel CPU list ("0-3,5", "" for none, a trailing newline allowed) as its CPUs in
/// increasing order; nullopt when it is not one.
std::optional<std::vector<int>> parse_cpu_list(std::string_view text);

/// Pins the calling thread to `cpu` alone. False, with errno set, when the kernel refuses (a CPU
/// offline, or outside the process's cgroup cpuset); the affinity is then unchanged.
bool pin_current_thread(int cpu);

/// The CPUs a loop asking for no particular one tries, in order: the isolated CPUs (the ones
/// set apart for it, outside the process's affinity by design), then the process's own, each
/// from the last. The first the kernel lets the loop pin itself to is the loop's.
std::vector<int> loop_cpu_candidates();

struct ThreadInfo {
  pid_t tid = 0;
  std::string name;       ///< /proc/self/task/TID/comm
  std::string policy;     ///< "SCHED_OTHER", "SCHED_FIFO", "SCHED_RR", ... or "?" if unreadable
  int priority = 0;       ///< sched_getparam: the real-time priority (0 for SCHED_OTHER)
  std::vector<int> cpus;  ///< sched_getaffinity
  bool loop = false;      ///< the thread given as the loop
};

/// Every thread of this process as the kernel has it now. `loop_tid` marks the control loop.
std::vector<ThreadInfo> list_threads(pid_t loop_tid);

/// list_threads() as a JSON array for session.json.
nlohmann::json threads_json(pid_t loop_tid);

/// The calling thread's TID (gettid).
pid_t current_tid();

/// Asks the kernel to keep every CPU's wake-up latency at or below `max_us` from now until the
/// process exits (PM QoS: an int32 written to /dev/cpu_dma_latency, held as long as the file
/// stays open; cyclictest does the same with 0 unless --laptop). Without it a CPU idle between
/// two steps may sit in a deep C-state and pay its exit latency at the deadline: at 20 ms far
/// more than at 1 ms. Idempotent: a second call changes the request. Returns a line for the
/// --rt notes: what was set, or why not (no such device, no permission).
std::string hold_cpu_wakeup_latency(int max_us);

}  // namespace axisbench::bench
