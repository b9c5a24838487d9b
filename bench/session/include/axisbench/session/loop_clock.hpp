#pragma once
// The loop's clock: the one place time enters (STYLE.md 2). The real clock sleeps to absolute
// monotonic deadlines; the virtual clock advances only when the loop sleeps, in fixed ticks,
// calling a hook on every tick (the in-process emulator runs there), so whole sessions run fast
// and deterministically in tests.

#include <cstdint>
#include <functional>

#include "axisbench/transport/clock.hpp"

namespace axisbench::bench {

class LoopClock {
 public:
  virtual ~LoopClock() = default;
  virtual std::uint64_t now_us() = 0;
  /// Returns at (real) or at exactly (virtual) the absolute time `t_us`; at once if past.
  /// Returns now_us() as read the moment the sleep ended (real: the first thing after the
  /// kernel gives the thread back, as cyclictest reads its clock, so the lateness measured is
  /// the wake-up's and not that of the code on the way back to the caller).
  virtual std::uint64_t sleep_until(std::uint64_t t_us) = 0;
  virtual bool is_virtual() const = 0;
  /// Installs `hook`, called with the new time at every tick while the loop sleeps (what runs
  /// behind the bus runs there); an empty hook removes it. False, and nothing installed, on a
  /// clock without ticks (the real clock: whatever runs behind the bus keeps its own time).
  virtual bool set_on_tick(std::function<void(std::uint64_t)> hook) = 0;
};

class RealLoopClock final : public LoopClock {
 public:
  std::uint64_t now_us() override { return transport::monotonic_us(); }
  std::uint64_t sleep_until(std::uint64_t t_us) override {
    transport::sleep_until_us(t_us);
    return transport::monotonic_us();
  }
  bool is_virtual() const override { return false; }
  bool set_on_tick(std::function<void(std::uint64_t)>) override { return false; }
};

class VirtualLoopClock final : public LoopClock {
 public:
  explicit VirtualLoopClock(std::uint64_t start_us = 1'000'000, std::uint64_t tick_us = 500)
      : now_(start_us), tick_us_(tick_us) {}

  std::uint64_t now_us() override { return now_; }
  std::uint64_t sleep_until(std::uint64_t t_us) override {
    while (now_ < t_us) {
      now_ = std::min(now_ + tick_us_, t_us);
      if (on_tick_) on_tick_(now_);
    }
    return now_;
  }
  bool is_virtual() const override { return true; }

  bool set_on_tick(std::function<void(std::uint64_t)> hook) override {
    on_tick_ = std::move(hook);
    return true;
  }
  /// Moves time forward without ticking (a loop step that took `us` of compute: tests' clocks
  /// of a stalled loop).
  void spend(std::uint64_t us) { now_ += us; }

 private:
  std::uint64_t now_;
  std::uint64_t tick_us_;
  std::function<void(std::uint64_t)> on_tick_;
};

}  // namespace axisbench::bench
