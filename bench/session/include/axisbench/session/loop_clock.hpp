#pragma once
// The loop's clock: the one place time enters (STYLE.md 2). The real clock sleeps to absolute
// monotonic deadlines; the virtual clock advances when the loop sleeps, in fixed ticks, calling
// a hook on every tick (the in-process emulator runs there), so whole sessions run fast and
// deterministically in tests. Each takes what it depends on at construction: the real clock its
// two platform calls, the virtual clock the time a step takes (none by default).

#include <algorithm>
#include <cstdint>
#include <functional>
#include <utility>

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

/// The real clock: absolute CLOCK_MONOTONIC deadlines.
///
/// With `wake_ahead_us` > 0 (session.wake_ahead_s) the thread asks the kernel to wake it that
/// long before each deadline and spins on the clock for the rest: the kernel's wake-up latency
/// (on a VM, a halted vCPU woken by the host: 50-100 us p99 at a 20 ms period here,
/// docs/performance.md) is then paid before the deadline instead of after it, and the step
/// starts within a clock read of it unless the wake-up itself was later than the margin. The
/// price is the spin: up to `wake_ahead_us` of the loop's CPU every period (spun_us() counts
/// it). 0 (the default) sleeps all the way, as cyclictest does.
class RealLoopClock final : public LoopClock {
 public:
  /// The two calls the clock makes (injected so tests can drive the spin with a fake time).
  struct Platform {
    std::uint64_t (*now_us)();
    void (*sleep_until_us)(std::uint64_t);
  };

  explicit RealLoopClock(std::uint64_t wake_ahead_us = 0)
      : RealLoopClock(wake_ahead_us, {transport::monotonic_us, transport::sleep_until_us}) {}
  RealLoopClock(std::uint64_t wake_ahead_us, Platform platform)
      : wake_ahead_us_(wake_ahead_us), platform_(platform) {}

  std::uint64_t now_us() override { return platform_.now_us(); }
  /// Never returns before `t_us`. Without wake-ahead: one sleep, then one clock read. With
  /// it: a sleep to `t_us - wake_ahead_us` when that is still ahead, then clock reads until
  /// one reaches `t_us` (returned, so the lateness is the spin's end, not the sleep's).
  std::uint64_t sleep_until(std::uint64_t t_us) override {
    if (wake_ahead_us_ == 0) {
      platform_.sleep_until_us(t_us);
      return platform_.now_us();
    }
    std::uint64_t now = platform_.now_us();
    if (t_us > now + wake_ahead_us_) {
      platform_.sleep_until_us(t_us - wake_ahead_us_);
      now = platform_.now_us();
    }
    const std::uint64_t spin_from = now;
    while (now < t_us) {
      spin_pause();
      now = platform_.now_us();
    }
    spun_us_ += now - spin_from;
    return now;
  }
  bool is_virtual() const override { return false; }
  bool set_on_tick(std::function<void(std::uint64_t)>) override { return false; }

  std::uint64_t wake_ahead_us() const { return wake_ahead_us_; }
  /// Microseconds spent spinning to deadlines so far (0 without wake-ahead).
  std::uint64_t spun_us() const { return spun_us_; }

 private:
  // Tells the core this is a spin (x86 PAUSE, arm64 YIELD): the sibling hyperthread gets the
  // pipeline and the loop leaves the spin without a memory-order mis-speculation penalty.
  static void spin_pause() {
#if defined(__x86_64__) || defined(__i386__)
    __builtin_ia32_pause();
#elif defined(__aarch64__)
    asm volatile("yield");
#endif
  }

  std::uint64_t wake_ahead_us_;
  Platform platform_;
  std::uint64_t spun_us_ = 0;
};

/// How long a loop step takes on the virtual clock: the virtual time the loop's own work uses
/// between a wake-up and what the clock reads next. The virtual clock's default takes none (a
/// step costs no virtual time); a test passes its own to model a stalled or starved loop.
class StepTime {
 public:
  virtual ~StepTime() = default;
  /// Microseconds the step that woke at `wake_us` takes.
  virtual std::uint64_t step_us(std::uint64_t wake_us) = 0;
};

/// The virtual clock: time advances in ticks of `tick_us` while the loop sleeps, calling the
/// tick hook at each, and (with a StepTime) by the step's time, without a tick, between a
/// wake-up and the next reading: sleep_until() returns the wake-up time, every reading after
/// it finds the step's time spent (as a real clock read at the end of a step that long would).
class VirtualLoopClock final : public LoopClock {
 public:
  static constexpr std::uint64_t kStartUs = 1'000'000;
  static constexpr std::uint64_t kTickUs = 500;

  explicit VirtualLoopClock(std::uint64_t start_us = kStartUs, std::uint64_t tick_us = kTickUs,
                            StepTime* step_time = nullptr)
      : now_(start_us), tick_us_(tick_us), step_time_(step_time) {}
  /// The default start and tick, steps taking `step_time`.
  explicit VirtualLoopClock(StepTime& step_time)
      : VirtualLoopClock(kStartUs, kTickUs, &step_time) {}

  std::uint64_t now_us() override {
    spend_step();
    return now_;
  }
  std::uint64_t sleep_until(std::uint64_t t_us) override {
    spend_step();
    while (now_ < t_us) {
      now_ = std::min(now_ + tick_us_, t_us);
      if (on_tick_) on_tick_(now_);
    }
    if (step_time_ != nullptr) step_left_us_ = step_time_->step_us(now_);
    return now_;
  }
  bool is_virtual() const override { return true; }

  bool set_on_tick(std::function<void(std::uint64_t)> hook) override {
    on_tick_ = std::move(hook);
    return true;
  }

 private:
  void spend_step() {
    now_ += step_left_us_;
    step_left_us_ = 0;
  }

  std::uint64_t now_;
  std::uint64_t tick_us_;
  StepTime* step_time_;
  std::uint64_t step_left_us_ = 0;  ///< the step's time not yet read
  std::function<void(std::uint64_t)> on_tick_;
};

}  // namespace axisbench::bench
