#pragma once
// Stop requests that reach a session from outside its loop: POSIX signals (SIGINT, SIGTERM,
// SIGHUP from a dropped SSH session, SIGQUIT, a SIGPIPE sent by another process). Written from
// signal handlers, so only lock-free atomics; the loop reads them once per step. A closed output
// pipe is not a stop request: the console stops printing and the session carries on.
//
// The rule (DESIGN.md section 5): the first stop spools down, a second zeroes at once.

#include <atomic>

namespace axisbench::bench {

struct OperatorSignals {
  std::atomic<int> stops{0};        ///< stop requests so far
  std::atomic<int> last_signal{0};  ///< signal number of the latest request (0: not a signal)

  /// Async-signal-safe. `signo` 0 is a programmatic stop (tests, a director).
  void request_stop(int signo = 0) noexcept {
    last_signal.store(signo, std::memory_order_relaxed);
    stops.fetch_add(1, std::memory_order_release);
  }
};
static_assert(std::atomic<int>::is_always_lock_free, "signal handlers need lock-free atomics");

/// What a stop signal means to the operator, e.g. "SIGHUP (the terminal hung up)"; "stop request"
/// for 0. Never allocates: safe in the loop.
const char* stop_signal_description(int signo) noexcept;

}  // namespace axisbench::bench
