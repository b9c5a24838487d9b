// The real `axisbench run` process against the built-in emulator in real time: SIGINT spools
// down and exits 0 with complete files; SIGINT twice zeroes at once; kill -9 leaves session.csv
// and can.log parseable up to the last flush. (Waits are bounded but assert nothing about time.)

#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <thread>

#include <gtest/gtest.h>

#include "axisbench/can/candump.hpp"
#include "axisbench/cli/cli.hpp"
#include "process_test_support.hpp"

namespace axisbench::bench {
namespace {

using testing::Child;
using testing::wait_exit;
using testing::wait_for_closed_loop;

Child start_run(const std::string& name) {
  Child c;
  c.dir = testing::fresh_dir(name);
  const std::string out = c.dir.string();
  const std::string cal =
      "session.calibration_file=" + (testing::fresh_dir(name + "_cal") / "c.json").string();
  c.pid = fork();
  if (c.pid == 0) {
    // The widened limits of a slow machine (sanitizers make this run 5-15x slower): these
    // tests are about signals and files, not about the monitors tripping first. That file sets
    // the VM stage's static nodes; these sessions run the default rig, the AP_Periph boards.
    execl(AXISBENCH_BINARY, AXISBENCH_BINARY, "run", "--config", AXISBENCH_SLOW_LIMITS,
          "--duration", "60", "--profile", "square:low=0,high=0.05,period=2", "--out", out.c_str(),
          "--quiet", "--set", "session.calibration_s=0.5", "--set", "session.spool_up_s=0.3",
          "--set", cal.c_str(), "--set", "emulator.profile=ap_periph", "--set",
          "can.imu_unique_id=\"415842454d5501000000000000000000\"", "--set",
          "can.esc_node_ids=[30, 30]", "--set",
          "can.esc_unique_ids=[\"415842454d5502000000000000000000\", "
          "\"415842454d5502000000000000000000\"]",
          static_cast<char*>(nullptr));
    _exit(127);
  }
  return c;
}

TEST(Process, SigintSpoolsDownAndExitsZeroWithCompleteFiles) {
  const Child c = start_run("sigint");
  ASSERT_TRUE(wait_for_closed_loop(c, 50));
  kill(c.pid, SIGINT);
  EXPECT_EQ(wait_exit(c), kExitOk);
  const auto j = testing::read_json(c.dir / "session.json");
  EXPECT_EQ(j["end_state"], "disarmed");
  EXPECT_TRUE(j["operator_stop"].get<bool>());
  const auto csv = testing::read_csv(c.dir / "session.csv");
  EXPECT_EQ(csv.rows.size(), j["counters"]["steps"].get<std::size_t>());
  bool spooled_down = false;
  for (std::size_t r = 0; r < csv.rows.size(); ++r)
    spooled_down |= csv.text(r, "state") == "spool_down";
  EXPECT_TRUE(spooled_down);
  EXPECT_EQ(csv.number(csv.rows.size() - 1, "esc_cmd_0"), 0.0);
  std::ifstream log(c.dir / "can.log");
  const auto frames = can::read_candump(log, "can.log", can::CandumpMode::kStrict);
  EXPECT_EQ(frames.entries.size(), j["counters"]["frames_logged"].get<std::size_t>());
}

TEST(Process, SecondSigintZeroesAtOnce) {
  const Child c = start_run("sigint2");
  ASSERT_TRUE(wait_for_closed_loop(c, 50));
  kill(c.pid, SIGINT);
  std::this_thread::sleep_for(std::chrono::milliseconds(60));
  kill(c.pid, SIGINT);
  EXPECT_EQ(wait_exit(c), kExitAborted);
  const auto j = testing::read_json(c.dir / "session.json");
  EXPECT_EQ(j["end_state"], "aborted");
  EXPECT_NE(j["abort_reason"].get<std::string>().find("second stop signal"), std::string::npos);
  const auto csv = testing::read_csv(c.dir / "session.csv");
  for (std::size_t r = 0; r < csv.rows.size(); ++r) {
    if (csv.text(r, "state") == "aborted") {
      EXPECT_EQ(csv.number(r, "esc_cmd_1"), 0.0);
    }
  }
}

TEST(Process, KillNineLeavesParseableFiles) {
  const Child c = start_run("kill9");
  ASSERT_TRUE(wait_for_closed_loop(c, 100));
  std::this_thread::sleep_for(std::chrono::milliseconds(1200));  // past at least one flush
  kill(c.pid, SIGKILL);
  EXPECT_EQ(wait_exit(c), -SIGKILL);
  // Every complete line parses; only the last one may be torn.
  const auto csv = testing::read_csv(c.dir / "session.csv", true);
  EXPECT_GT(csv.rows.size(), 100u);
  std::ifstream log(c.dir / "can.log");
  const auto frames = can::read_candump(log, "can.log", can::CandumpMode::kLenient);
  EXPECT_LE(frames.errors.size(), 1u);
  if (!frames.errors.empty()) {
    EXPECT_EQ(frames.errors[0].line, frames.lines);
  }
  EXPECT_GT(frames.entries.size(), 1000u);
  const auto j = testing::read_json(c.dir / "session.json");  // the version written at start
  EXPECT_EQ(j["end_state"], "running");
}

}  // namespace
}  // namespace axisbench::bench
