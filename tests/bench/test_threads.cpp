// Threads that are not the control loop never inherit its policy or CPU (issue 19): helper
// threads created before or after the loop asked for SCHED_FIFO and pinned itself are
// SCHED_OTHER and off its CPU; and the real `axisbench run --rt` records every thread in
// session.json with the loop FIFO (when the system allows it) and no other thread FIFO or on
// the loop's CPU. Real-time refused (no privilege) skips what needs it and says so.

#include <sched.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cstring>
#include <thread>

#include <gtest/gtest.h>

#include "axisbench/platform/threads.hpp"
#include "session_test_support.hpp"

namespace axisbench::bench {
namespace {

bool contains(const std::vector<int>& cpus, int cpu) {
  return std::find(cpus.begin(), cpus.end(), cpu) != cpus.end();
}

TEST(Threads, ListsEveryThreadWithItsSchedulingAndMarksTheLoop) {
  std::atomic<bool> stop{false};
  HelperThread helper("ab-test-helper", [&] {
    while (!stop) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  });
  const auto threads = list_threads(current_tid());
  stop = true;
  helper.join();
  ASSERT_GE(threads.size(), 2u);
  int loops = 0;
  bool found_helper = false;
  for (const auto& t : threads) {
    loops += t.loop;
    EXPECT_FALSE(t.cpus.empty()) << t.name;
    EXPECT_NE(t.policy, "?") << t.name;
    if (t.name == "ab-test-helper") {
      found_helper = true;
      EXPECT_EQ(t.policy, "SCHED_OTHER");
      EXPECT_EQ(t.priority, 0);
    }
  }
  EXPECT_EQ(loops, 1);
  EXPECT_TRUE(found_helper);
}

// A stand-in loop on its own std::thread (so this test process's main thread keeps its policy):
// helpers started before and after it takes SCHED_FIFO and a CPU.
TEST(Threads, HelpersNeitherInheritTheLoopsPolicyNorShareItsCpu) {
  if (sysconf(_SC_NPROCESSORS_ONLN) < 2) GTEST_SKIP() << "one CPU: nothing to keep apart";
  std::string skipped;
  std::vector<ThreadInfo> seen;
  std::thread loop([&] {
    std::atomic<bool> stop{false};
    auto idle = [&stop] {
      while (!stop) std::this_thread::sleep_for(std::chrono::milliseconds(1));
    };
    HelperThread before("ab-before", idle);
    sched_param sp{};
    sp.sched_priority = 10;
    if (sched_setscheduler(0, SCHED_FIFO, &sp) != 0) {
      skipped = std::string("SCHED_FIFO refused: ") + std::strerror(errno);
      stop = true;
      return;
    }
    const int cpu = static_cast<int>(sysconf(_SC_NPROCESSORS_ONLN)) - 1;
    cpu_set_t one;
    CPU_ZERO(&one);
    CPU_SET(static_cast<unsigned>(cpu), &one);
    if (sched_setaffinity(0, sizeof one, &one) != 0) {
      skipped = std::string("CPU pinning refused: ") + std::strerror(errno);
      stop = true;
      return;
    }
    reserve_loop_cpu(cpu);
    HelperThread after("ab-after", idle);
    seen = list_threads(current_tid());
    stop = true;
    before.join();
    after.join();
    reserve_loop_cpu(-1);
  });
  loop.join();
  if (!skipped.empty()) GTEST_SKIP() << skipped;
  const auto loop_it = std::find_if(seen.begin(), seen.end(), [](auto& t) { return t.loop; });
  ASSERT_NE(loop_it, seen.end());
  EXPECT_EQ(loop_it->policy, "SCHED_FIFO");
  ASSERT_EQ(loop_it->cpus.size(), 1u);
  int helpers = 0;
  for (const auto& t : seen) {
    if (t.name != "ab-before" && t.name != "ab-after") continue;
    ++helpers;
    EXPECT_EQ(t.policy, "SCHED_OTHER") << t.name;
    EXPECT_FALSE(contains(t.cpus, loop_it->cpus[0])) << t.name << " on the loop's CPU";
  }
  EXPECT_EQ(helpers, 2);
}

// The real process: `axisbench run --rt`, against the built-in emulator and the loopback rig.
nlohmann::json run_rt(const std::string& name, std::vector<std::string> extra) {
  const auto dir = testing::fresh_dir(name);
  const std::string cal =
      "session.calibration_file=" + (testing::fresh_dir(name + "_cal") / "c.json").string();
  std::vector<std::string> args = {
      AXISBENCH_BINARY, "run",   "--rt", "--quiet",  "--no-report",        "--out",
      dir.string(),     "--set", cal,    "--config", AXISBENCH_SLOW_LIMITS};
  args.insert(args.end(), extra.begin(), extra.end());
  const pid_t pid = fork();
  if (pid == 0) {
    std::vector<char*> argv;
    for (auto& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);
    execv(AXISBENCH_BINARY, argv.data());
    _exit(127);
  }
  int status = 0;
  waitpid(pid, &status, 0);
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) != 127);
  return testing::read_json(dir / "session.json");
}

void expect_loop_alone(const nlohmann::json& j, const std::vector<std::string>& names) {
  ASSERT_TRUE(j.contains("threads")) << j.dump(1);
  const auto& threads = j["threads"];
  const nlohmann::json* loop = nullptr;
  for (const auto& t : threads) {
    if (t["loop"].get<bool>()) {
      ASSERT_EQ(loop, nullptr) << "two loop threads";
      loop = &t;
    }
  }
  ASSERT_NE(loop, nullptr);
  for (const auto& name : names) {
    EXPECT_TRUE(std::any_of(threads.begin(), threads.end(),
                            [&](const auto& t) { return t["name"] == name; }))
        << name << " missing: " << threads.dump();
  }
  if ((*loop)["policy"] != "SCHED_FIFO") {
    GTEST_SKIP() << "SCHED_FIFO refused here (loop thread " << loop->dump() << ")";
  }
  EXPECT_EQ((*loop)["priority"], 80);
  const auto loop_cpus = (*loop)["cpus"].get<std::vector<int>>();
  ASSERT_EQ(loop_cpus.size(), 1u) << "the loop is not pinned: " << loop->dump();
  for (const auto& t : threads) {
    if (t["loop"].get<bool>()) continue;
    EXPECT_NE(t["policy"], "SCHED_FIFO") << t.dump();
    EXPECT_NE(t["policy"], "SCHED_RR") << t.dump();
    if (sysconf(_SC_NPROCESSORS_ONLN) > 1) {
      EXPECT_FALSE(contains(t["cpus"].get<std::vector<int>>(), loop_cpus[0]))
          << "on the loop's CPU: " << t.dump();
    }
  }
}

TEST(Threads, RunRtWithTheBuiltInEmulatorKeepsTheLoopAlone) {
  const auto j =
      run_rt("threads_builtin", {"--duration", "0.5", "--set", "session.calibration_s=0.3", "--set",
                                 "session.spool_up_s=0.1", "--set", "session.spool_down_s=0.1"});
  expect_loop_alone(j, {"ab-recorder", "ab-emulator"});
}

TEST(Threads, RunRtOnTheLoopbackRigKeepsTheLoopAloneAndRunsDry) {
  const auto j = run_rt("threads_loopback", {"--can", "loopback", "--duration", "0.5"});
  EXPECT_EQ(j["armed"], false);
  EXPECT_EQ(j["outcome"], "completed");
  EXPECT_GT(j["counters"]["steps"].get<int>(), 0);
  EXPECT_GT(j["counters"]["bus"]["tx_frames"].get<int>(), 0);
  expect_loop_alone(j, {"ab-recorder"});
  for (const auto& t : j["threads"]) EXPECT_NE(t["name"], "ab-emulator");
}

}  // namespace
}  // namespace axisbench::bench
