// No heap allocation in a running control step: a counting global operator new (per thread,
// so the recorder's own thread does not count) around many steps of a closed-loop session.

#include <cstdlib>
#include <new>

#include <gtest/gtest.h>

#include "axisbench/session/bench_session.hpp"
#include "session_test_support.hpp"

namespace {
thread_local std::uint64_t g_allocations = 0;
}

// The replacements pair malloc with free; GCC 12 still flags the free() as mismatched once a
// delete is inlined into a caller that got its pointer from operator new.
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"
void* operator new(std::size_t size) {
  ++g_allocations;
  if (void* p = std::malloc(size == 0 ? 1 : size)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t size) { return operator new(size); }
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }
#pragma GCC diagnostic pop

namespace axisbench::bench {
namespace {

void expect_no_allocation_in_steps(control::ControllerKind controller) {
  Config config;
  config.control.controller = controller;
  VirtualLoopClock clock;
  auto rig = make_builtin_rig(config, {}, clock);
  const RecorderOptions ro =
      testing::quiet_recorder_options("noalloc_" + std::string(control::to_string(controller)));
  Recorder recorder(ro);
  SessionPlan plan;
  plan.config = config;
  // 0.05 rad: the baselines have no reference generator, their error jumps by the target step.
  plan.profile_spec = "square:low=0,high=0.05,period=2";
  plan.duration_s = 20.0;
  plan.armed = true;
  BenchSession session(plan, clock, *rig, &recorder, nullptr);
  session.start();
  while (session.state() != SessionState::kClosedLoop) ASSERT_TRUE(session.tick());
  for (int i = 0; i < 50; ++i) session.tick();  // warm up
  const std::uint64_t before = g_allocations;
  for (int i = 0; i < 500; ++i) ASSERT_TRUE(session.tick());  // 10 s: five target steps
  const std::uint64_t during = g_allocations - before;
  EXPECT_EQ(session.state(), SessionState::kClosedLoop);
  EXPECT_EQ(during, 0u) << control::to_string(controller) << ": " << during
                        << " allocations in 500 control steps";
  while (session.tick()) {
  }
  session.finish();
  recorder.stop();
  EXPECT_EQ(recorder.counters().rows_dropped, 0u);
}

TEST(NoAllocation, RunningControlStepsDoNotAllocate) {
  for (const auto controller : control::kControllerKinds) expect_no_allocation_in_steps(controller);
}

TEST(NoAllocation, TheCounterSeesAllocations) {
  const std::uint64_t before = g_allocations;
  auto* p = new int(3);
  delete p;
  EXPECT_EQ(g_allocations - before, 1u);
}

}  // namespace
}  // namespace axisbench::bench
