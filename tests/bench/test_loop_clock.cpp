// The real loop clock's wake-ahead (session.wake_ahead_s) driven by a fake time: where it
// sleeps to, that it never returns before the deadline, and what it counts as spun. The virtual
// clock's ticks, and the time a step takes on it (a StepTime given at construction).
#include <cstdint>
#include <vector>

#include <gtest/gtest.h>

#include "axisbench/session/loop_clock.hpp"

namespace axisbench::bench {
namespace {

// A fake CLOCK_MONOTONIC: every read advances it by `read_cost_us`; a sleep jumps to its
// target plus `wake_latency_us` (the kernel's lateness) and is recorded.
struct FakeTime {
  static inline std::uint64_t now = 0;
  static inline std::uint64_t read_cost_us = 1;
  static inline std::uint64_t wake_latency_us = 0;
  static inline std::vector<std::uint64_t> sleeps;
  static std::uint64_t read() {
    now += read_cost_us;
    return now;
  }
  static void sleep_until(std::uint64_t t) {
    sleeps.push_back(t);
    if (t > now) now = t;
    now += wake_latency_us;
  }
  static void reset(std::uint64_t start, std::uint64_t latency) {
    now = start;
    read_cost_us = 1;
    wake_latency_us = latency;
    sleeps.clear();
  }
};

RealLoopClock fake_clock(std::uint64_t wake_ahead_us) {
  return RealLoopClock(wake_ahead_us, {&FakeTime::read, &FakeTime::sleep_until});
}

TEST(RealLoopClock, WithoutWakeAheadItSleepsToTheDeadlineAndReturnsTheKernelsLateness) {
  FakeTime::reset(1000, 60);
  auto clock = fake_clock(0);
  const std::uint64_t woke = clock.sleep_until(20'000);
  EXPECT_EQ(FakeTime::sleeps, std::vector<std::uint64_t>{20'000});
  EXPECT_EQ(woke, 20'061u);  // 60 us late, plus the one clock read after the sleep
  EXPECT_EQ(clock.spun_us(), 0u);
}

TEST(RealLoopClock, WakeAheadSleepsShortOfTheDeadlineAndSpinsOntoIt) {
  // The kernel is 60 us late; 200 us ahead covers it: the step starts on the deadline.
  FakeTime::reset(1000, 60);
  auto clock = fake_clock(200);
  const std::uint64_t woke = clock.sleep_until(20'000);
  EXPECT_EQ(FakeTime::sleeps, std::vector<std::uint64_t>{19'800});
  EXPECT_EQ(woke, 20'000u);
  // Woken at 19 860 (+1 for the read): the rest to 20 000 was spun.
  EXPECT_EQ(clock.spun_us(), 20'000u - 19'861u);
}

TEST(RealLoopClock, AWakeUpLaterThanTheMarginIsLateAndSpinsNothing) {
  FakeTime::reset(1000, 500);
  auto clock = fake_clock(200);
  const std::uint64_t woke = clock.sleep_until(20'000);
  EXPECT_EQ(FakeTime::sleeps, std::vector<std::uint64_t>{19'800});
  EXPECT_EQ(woke, 20'301u);  // the lateness the margin could not hide is still measured
  EXPECT_EQ(clock.spun_us(), 0u);
}

TEST(RealLoopClock, ADeadlineInsideTheMarginIsSpunToWithoutSleeping) {
  FakeTime::reset(19'900, 60);
  auto clock = fake_clock(200);
  EXPECT_EQ(clock.sleep_until(20'000), 20'000u);
  EXPECT_TRUE(FakeTime::sleeps.empty());
  // A deadline already past: no sleep, no spin, at once.
  EXPECT_EQ(clock.sleep_until(10'000), 20'001u);
  EXPECT_TRUE(FakeTime::sleeps.empty());
}

// A step time that gives every step `us` and records the wake-ups it was asked about.
struct FixedStep final : StepTime {
  explicit FixedStep(std::uint64_t step) : us(step) {}
  std::uint64_t step_us(std::uint64_t wake_us) override {
    wakes.push_back(wake_us);
    return us;
  }
  std::uint64_t us;
  std::vector<std::uint64_t> wakes;
};

TEST(VirtualLoopClock, WithoutAStepTimeItTicksToTheDeadlineAndAStepTakesNoTime) {
  VirtualLoopClock clock;
  std::vector<std::uint64_t> ticks;
  clock.set_on_tick([&](std::uint64_t t) { ticks.push_back(t); });
  const std::uint64_t t0 = clock.now_us();
  EXPECT_EQ(t0, VirtualLoopClock::kStartUs);
  EXPECT_EQ(clock.sleep_until(t0 + 1'200), t0 + 1'200);
  EXPECT_EQ(ticks, (std::vector<std::uint64_t>{t0 + 500, t0 + 1'000, t0 + 1'200}));
  EXPECT_EQ(clock.now_us(), t0 + 1'200);
}

TEST(VirtualLoopClock, AStepTakesItsTimeWithoutATickBetweenTheWakeUpAndTheNextReading) {
  FixedStep step(1'200);
  VirtualLoopClock clock(step);
  std::vector<std::uint64_t> ticks;
  clock.set_on_tick([&](std::uint64_t t) { ticks.push_back(t); });
  const std::uint64_t t0 = clock.now_us();
  EXPECT_EQ(clock.sleep_until(t0 + 1'000), t0 + 1'000);  // the wake-up time
  EXPECT_EQ(ticks, (std::vector<std::uint64_t>{t0 + 500, t0 + 1'000}));
  EXPECT_EQ(clock.now_us(), t0 + 2'200);  // the step's time found spent
  EXPECT_EQ(clock.now_us(), t0 + 2'200);  // once
  // The next deadline passed during the step: back at once, no tick.
  ticks.clear();
  EXPECT_EQ(clock.sleep_until(t0 + 2'000), t0 + 2'200);
  EXPECT_TRUE(ticks.empty());
  // A step not read before the next sleep is spent before it.
  EXPECT_EQ(clock.sleep_until(t0 + 4'000), t0 + 4'000);
  EXPECT_EQ(ticks, (std::vector<std::uint64_t>{t0 + 3'900, t0 + 4'000}));
  EXPECT_EQ(step.wakes, (std::vector<std::uint64_t>{t0 + 1'000, t0 + 2'200, t0 + 4'000}));
}

}  // namespace
}  // namespace axisbench::bench
