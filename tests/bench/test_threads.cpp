// Threads that are not the control loop never inherit its policy or CPU: helper
// threads created before or after the loop asked for SCHED_FIFO and pinned itself are
// SCHED_OTHER and off its CPU; and the real `axisbench run --rt` records every thread in
// session.json with the loop FIFO (when the system allows it) and no other thread FIFO or on
// the loop's CPU. Real-time refused (no privilege) skips what needs it and says so.

#include <fcntl.h>
#include <sched.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <optional>
#include <sstream>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include <gtest/gtest.h>

#include "axisbench/platform/threads.hpp"
#include "cli_test_support.hpp"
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

TEST(Threads, CpuListsReadAsTheKernelWritesThem) {
  using Cpus = std::vector<int>;
  EXPECT_EQ(parse_cpu_list(""), Cpus{});
  EXPECT_EQ(parse_cpu_list("\n"), Cpus{});
  EXPECT_EQ(parse_cpu_list("3\n"), (Cpus{3}));
  EXPECT_EQ(parse_cpu_list("0-3,5"), (Cpus{0, 1, 2, 3, 5}));
  EXPECT_EQ(parse_cpu_list("5,0-1"), (Cpus{0, 1, 5}));
  for (const char* bad : {"a", "1-", "-1", "3-1", "1,,2", "1;2", "99999", "1 2"}) {
    EXPECT_EQ(parse_cpu_list(bad), std::nullopt) << bad;
  }
}

// With no CPU asked for, the loop tries the isolated CPUs, then the process's, each from the
// last: never a CPU outside both.
TEST(Threads, TheLoopTriesTheIsolatedCpusFirstThenTheProcesssFromTheLast) {
  const auto order = loop_cpu_candidates();
  const auto isolated = isolated_cpus();
  const auto own = process_cpus();
  ASSERT_FALSE(order.empty());
  for (const int c : own) EXPECT_TRUE(contains(online_cpus(), c)) << c << " is not online";
  std::vector<int> expected(isolated.rbegin(), isolated.rend());
  for (auto c = own.rbegin(); c != own.rend(); ++c) {
    if (!contains(isolated, *c)) expected.push_back(*c);
  }
  EXPECT_EQ(order, expected);
}

// A stand-in loop on its own std::thread (so this test process's main thread keeps its policy):
// helpers started before and after it takes SCHED_FIFO and a CPU.
TEST(Threads, HelpersNeitherInheritTheLoopsPolicyNorShareItsCpu) {
  if (process_cpus().size() < 2) GTEST_SKIP() << "one CPU: nothing to keep apart";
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
    const int cpu = process_cpus().back();
    if (!pin_current_thread(cpu)) {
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

// What the kernel reports through /proc, read independently of list_threads()'s syscalls:
// /proc/self/task/TID/stat (field 40 rt_priority, field 41 policy, numbered as proc(5) does)
// and Cpus_allowed_list in .../status ("0-3,5").
struct ProcView {
  int policy = -1;
  int rt_priority = -1;
  std::vector<int> cpus;
};

ProcView read_proc(pid_t tid) {
  ProcView v;
  const std::string base = "/proc/self/task/" + std::to_string(tid);
  std::ifstream stat(base + "/stat");
  std::string line;
  std::getline(stat, line);
  // The name (field 2) may hold spaces and parentheses: the fields resume after the last ')'.
  std::istringstream rest(line.substr(line.rfind(')') + 2));
  std::vector<std::string> fields;
  for (std::string f; rest >> f;) fields.push_back(f);
  if (fields.size() >= 39) {  // fields[0] is field 3 (state)
    v.rt_priority = std::stoi(fields[40 - 3]);
    v.policy = std::stoi(fields[41 - 3]);
  }
  std::ifstream status(base + "/status");
  while (std::getline(status, line)) {
    if (line.rfind("Cpus_allowed_list:", 0) != 0) continue;
    std::istringstream list(line.substr(line.find(':') + 1));
    for (std::string range; std::getline(list, range, ',');) {
      const auto dash = range.find('-');
      const int lo = std::stoi(range.substr(0, dash));
      const int hi = dash == std::string::npos ? lo : std::stoi(range.substr(dash + 1));
      for (int c = lo; c <= hi; ++c) v.cpus.push_back(c);
    }
  }
  return v;
}

std::string policy_of(int policy) {
  switch (policy) {
    case SCHED_OTHER:
      return "SCHED_OTHER";
    case SCHED_FIFO:
      return "SCHED_FIFO";
    case SCHED_RR:
      return "SCHED_RR";
    case SCHED_BATCH:
      return "SCHED_BATCH";
    case SCHED_IDLE:
      return "SCHED_IDLE";
    default:
      return "policy " + std::to_string(policy);
  }
}

// The record is what /proc shows, thread by thread, including a real-time one pinned to one CPU
// (when the system grants it) beside a helper that is neither.
TEST(Threads, TheRecordMatchesProcForEveryThread) {
  std::vector<ThreadInfo> listed;
  std::vector<std::pair<pid_t, ProcView>> proc;
  std::string fifo_refused;
  bool pinned = false;
  std::thread loop([&] {
    sched_param sp{};
    sp.sched_priority = 11;
    if (sched_setscheduler(0, SCHED_FIFO, &sp) != 0) fifo_refused = std::strerror(errno);
    const int cpu = process_cpus().back();
    pinned = pin_current_thread(cpu);
    reserve_loop_cpu(cpu);
    std::atomic<bool> stop{false};
    HelperThread helper("ab-proc-check", [&stop] {
      while (!stop) std::this_thread::sleep_for(std::chrono::milliseconds(1));
    });
    listed = list_threads(current_tid());
    for (const auto& t : listed) proc.emplace_back(t.tid, read_proc(t.tid));
    stop = true;
    helper.join();
    reserve_loop_cpu(-1);
  });
  loop.join();
  ASSERT_EQ(listed.size(), proc.size());
  ASSERT_GE(listed.size(), 3u);  // this test's main thread, the stand-in loop, the helper
  bool saw_helper = false;
  for (std::size_t i = 0; i < listed.size(); ++i) {
    const auto& t = listed[i];
    const auto& p = proc[i].second;
    ASSERT_EQ(t.tid, proc[i].first);
    EXPECT_EQ(t.policy, policy_of(p.policy)) << t.name;
    EXPECT_EQ(t.priority, p.rt_priority) << t.name;
    EXPECT_EQ(t.cpus, p.cpus) << t.name;
    if (t.loop && fifo_refused.empty()) {
      EXPECT_EQ(t.policy, "SCHED_FIFO");
      EXPECT_EQ(t.priority, 11);
    }
    if (t.name == "ab-proc-check") {
      saw_helper = true;
      EXPECT_EQ(p.policy, SCHED_OTHER);
      EXPECT_EQ(p.rt_priority, 0);
      if (pinned && process_cpus().size() > 1) {
        const auto loop_it =
            std::find_if(listed.begin(), listed.end(), [](auto& x) { return x.loop; });
        ASSERT_NE(loop_it, listed.end());
        ASSERT_EQ(loop_it->cpus.size(), 1u);
        EXPECT_FALSE(contains(p.cpus, loop_it->cpus[0])) << "helper on the loop's CPU";
      }
    }
  }
  EXPECT_TRUE(saw_helper);
}

// The real process: `axisbench run --rt`, against the built-in emulator and the loopback rig.
// `only_cpu`: the child starts with that one CPU as its affinity (taskset -c N), as under a
// cgroup cpuset.
nlohmann::json run_rt(const std::string& name, std::vector<std::string> extra,
                      std::optional<int> only_cpu = std::nullopt) {
  const auto dir = testing::fresh_dir(name);
  const std::string cal =
      "session.calibration_file=" + (testing::fresh_dir(name + "_cal") / "c.json").string();
  std::vector<std::string> args = {
      AXISBENCH_BINARY, "run",   "--rt", "--quiet",  "--no-report",        "--out",
      dir.string(),     "--set", cal,    "--config", AXISBENCH_SLOW_LIMITS};
  args.insert(args.end(), extra.begin(), extra.end());
  const pid_t pid = fork();
  if (pid == 0) {
    if (only_cpu && !pin_current_thread(*only_cpu)) _exit(126);
    std::vector<char*> argv;
    for (auto& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);
    execv(AXISBENCH_BINARY, argv.data());
    _exit(127);
  }
  int status = 0;
  waitpid(pid, &status, 0);
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) != 127 && WEXITSTATUS(status) != 126);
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
    if (process_cpus().size() > 1) {
      EXPECT_FALSE(contains(t["cpus"].get<std::vector<int>>(), loop_cpus[0]))
          << "on the loop's CPU: " << t.dump();
    }
  }
}

// The PM QoS request is the aggregate /dev/cpu_dma_latency reads back (the smallest of all
// held): held at 7 us it reads 7 (or less if another process holds less), and a second call
// moves the same request to 0.
std::optional<std::int32_t> read_cpu_latency_limit() {
  const int fd = ::open("/dev/cpu_dma_latency", O_RDONLY | O_CLOEXEC);
  if (fd < 0) return std::nullopt;
  std::int32_t v = -1;
  const bool ok = ::read(fd, &v, sizeof v) == static_cast<ssize_t>(sizeof v);
  ::close(fd);
  return ok ? std::optional<std::int32_t>(v) : std::nullopt;
}

TEST(Threads, TheWakeUpLatencyRequestIsHeldAndCanBeChanged) {
  const auto before = read_cpu_latency_limit();
  const int probe = ::open("/dev/cpu_dma_latency", O_RDWR | O_CLOEXEC);
  if (!before || probe < 0) {
    const std::string why = std::strerror(errno);
    const std::string note = hold_cpu_wakeup_latency(0);
    EXPECT_NE(note.find("not held"), std::string::npos) << note;
    GTEST_SKIP() << "/dev/cpu_dma_latency not usable here (" << why << "): " << note;
  }
  ::close(probe);
  const std::string seven = hold_cpu_wakeup_latency(7);
  EXPECT_NE(seven.find("held at 7 us"), std::string::npos) << seven;
  const auto at7 = read_cpu_latency_limit();
  ASSERT_TRUE(at7);
  EXPECT_LE(*at7, 7);
  if (*before > 7) {
    EXPECT_EQ(*at7, 7);
  }
  const std::string zero = hold_cpu_wakeup_latency(0);
  EXPECT_NE(zero.find("held at 0 us"), std::string::npos) << zero;
  EXPECT_EQ(read_cpu_latency_limit(), std::optional<std::int32_t>(0));
}

// The emulator's, the recorder's and the live view's threads: all started by the session's
// own code, before or after the loop asks for SCHED_FIFO and its CPU.
TEST(Threads, RunRtWithTheBuiltInEmulatorAndTheLiveViewKeepsTheLoopAlone) {
  const auto j =
      run_rt("threads_builtin", {"--duration", "0.5", "--set", "session.calibration_s=0.3", "--set",
                                 "session.spool_up_s=0.1", "--set", "session.spool_down_s=0.1",
                                 "--live", "127.0.0.1:" + testing::free_port()});
  expect_loop_alone(j, {"ab-recorder", "ab-emulator", "axisbench-live"});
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

// Under an affinity of one CPU that is not the machine's last (taskset, a cgroup cpuset), the
// loop pins itself to that CPU (not to the machine's last, which leaves the taskset and which a
// cpuset refuses), and the helpers share it.
TEST(Threads, RunRtUnderAOneCpuAffinityPinsTheLoopToThatCpu) {
  const int only = process_cpus().front();
  if (only == static_cast<int>(sysconf(_SC_NPROCESSORS_ONLN)) - 1)
    GTEST_SKIP() << "one CPU here: the machine's last is the process's";
  const auto j = run_rt("threads_one_cpu", {"--can", "loopback", "--duration", "0.5"}, only);
  ASSERT_TRUE(j.contains("threads")) << j.dump(1);
  for (const auto& t : j["threads"]) {
    EXPECT_EQ(t["cpus"].get<std::vector<int>>(), std::vector<int>{only}) << t.dump();
  }
  EXPECT_EQ(std::count_if(j["threads"].begin(), j["threads"].end(),
                          [](const nlohmann::json& t) { return t["loop"].get<bool>(); }),
            1);
  EXPECT_EQ(j["outcome"], "completed");
}

// session.wake_ahead_s reaches the real clock and session.json says what it cost; without it
// the loop never spins. (How the spin itself behaves: test_loop_clock.cpp, on a fake time.)
TEST(Threads, ARealClockSessionRecordsItsWakeAheadAndWhatItSpun) {
  const auto sleeping = run_rt("threads_sleeping", {"--can", "loopback", "--duration", "0.5"});
  ASSERT_TRUE(sleeping.contains("timing")) << sleeping.dump(1);
  EXPECT_EQ(sleeping["timing"]["wake_ahead_us"], 0);
  EXPECT_EQ(sleeping["timing"]["spun_us"], 0);
  EXPECT_EQ(sleeping["timing"]["spin_fraction"], 0.0);
  const auto woken = run_rt("threads_woken", {"--can", "loopback", "--duration", "0.5", "--set",
                                              "session.wake_ahead_s=0.0002"});
  EXPECT_EQ(woken["outcome"], "completed");
  EXPECT_EQ(woken["timing"]["wake_ahead_us"], 200);
  const double fraction = woken["timing"]["spin_fraction"].get<double>();
  EXPECT_GE(fraction, 0.0);
  EXPECT_LE(fraction, 1.0);
}

}  // namespace
}  // namespace axisbench::bench
