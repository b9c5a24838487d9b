#pragma once
// The one place the control loop meets the live view: a single-producer single-consumer ring of
// rows (Boost.Lockfree spsc_queue, fixed capacity, allocated once at construction). The loop
// pushes every row without waiting; when the live view's thread has not taken the older rows,
// the new one is dropped and counted, never waited for. Nothing the viewer does (a stalled
// browser, a slow network) can reach further back into the loop than this.

#include <atomic>
#include <cstddef>
#include <cstdint>

#include <boost/lockfree/spsc_queue.hpp>

#include "axisbench/record/session_row.hpp"

namespace axisbench::bench {

class LiveRing final : public RowSink {
 public:
  /// `capacity` rows, allocated here (never again).
  explicit LiveRing(std::size_t capacity) : queue_(capacity) {}

  /// Loop side (one producer): wait-free, no allocation. A full ring drops `row` and counts it.
  void on_row(const SessionRow& row) override {
    if (queue_.push(row)) {
      pushed_.fetch_add(1, std::memory_order_relaxed);
    } else {
      dropped_.fetch_add(1, std::memory_order_relaxed);
    }
  }

  /// Reader side (one consumer): moves up to `max` rows, oldest first, into `out` (which holds
  /// `max`); returns how many.
  std::size_t pop(SessionRow* out, std::size_t max) { return queue_.pop(out, max); }

  std::uint64_t pushed() const { return pushed_.load(std::memory_order_relaxed); }
  std::uint64_t dropped() const { return dropped_.load(std::memory_order_relaxed); }

 private:
  boost::lockfree::spsc_queue<SessionRow> queue_;
  std::atomic<std::uint64_t> pushed_{0}, dropped_{0};
};

}  // namespace axisbench::bench
