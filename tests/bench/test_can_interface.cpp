// The SocketCAN interface checks at the command line (issue 14), on this machine's kernel: a
// session on `--can lo` or on a missing name is refused with the pre-arm exit status and the
// reason, before any session folder; can.bitrate out of range is refused as bad input; the
// busiest step's frame count the tx queue is checked against. The netlink parser and the
// verdicts on recorded replies: tests/transport/test_can_link.cpp; on vcan: tests/vcan.

#include <filesystem>
#include <iostream>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "axisbench/cli/cli.hpp"
#include "axisbench/session/session_budget.hpp"
#include "session_test_support.hpp"

namespace axisbench::bench {
namespace {

namespace fs = std::filesystem;

struct CliResult {
  int code = -1;
  std::string err;
};

// Runs `axisbench ARGS...` in this process, capturing std::cerr.
CliResult cli(std::vector<std::string> args) {
  args.insert(args.begin(), "axisbench");
  std::vector<char*> argv;
  for (auto& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  std::ostringstream err;
  auto* old_err = std::cerr.rdbuf(err.rdbuf());
  CliResult r;
  try {
    r.code = run_cli(static_cast<int>(args.size()), argv.data());
  } catch (...) {
    std::cerr.rdbuf(old_err);
    throw;
  }
  std::cerr.rdbuf(old_err);
  r.err = err.str();
  return r;
}

TEST(CanInterface, ASessionOnANonCanInterfaceIsRefusedBeforeItsFolder) {
  for (const std::string command : {"run", "calibrate"}) {
    const fs::path out = testing::fresh_dir("can_interface_lo_" + command);
    const auto r = cli({command, "--can", "lo", "--out", out.string(), "--quiet"});
    EXPECT_EQ(r.code, kExitPreArm) << command << ": " << r.err;
    EXPECT_NE(r.err.find("'lo' is not a CAN interface"), std::string::npos) << r.err;
    EXPECT_FALSE(fs::exists(out)) << "a session folder was created for a refused interface";
  }
}

TEST(CanInterface, AMissingInterfaceIsRefusedWithHowToBringOneUp) {
  const fs::path out = testing::fresh_dir("can_interface_missing");
  const auto r = cli({"run", "--can", "axb-none0", "--arm", "--out", out.string(), "--quiet"});
  EXPECT_EQ(r.code, kExitPreArm) << r.err;
  EXPECT_NE(r.err.find("no such interface 'axb-none0'"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("sudo ip link add dev axb-none0 type vcan"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(out));
}

TEST(CanInterface, BitrateOutOfRangeIsBadInputNamingTheKey) {
  const fs::path out = testing::fresh_dir("can_interface_bitrate");
  const auto r = cli({"run", "--can", "lo", "--set", "can.bitrate=2000000", "--out",
                      out.string(), "--quiet"});
  EXPECT_EQ(r.code, kExitConfig) << r.err;
  EXPECT_NE(r.err.find("can.bitrate"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("1000000"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(out));
}

TEST(CanInterface, TheBusiestStepCountsEveryFrameTheBenchMayQueue) {
  Config c;  // two ESCs at indices 0, 1: a RawCommand of 4 bytes, one frame
  TxBurst b = busiest_step_tx_burst(c);
  EXPECT_EQ(b.frames, 9u);
  EXPECT_EQ(b.detail,
            "RawCommand 1, NodeStatus 1, ArmingStatus 1, SafetyState 1, GetNodeInfo requests 2, "
            "Allocation answer 3");
  // Index 4: five 14-bit commands, 9 bytes: a two-frame transfer (9 + 2 CRC bytes, 7 a frame).
  c.can.esc_indices = {0, 4};
  c.can.allocator = false;
  b = busiest_step_tx_burst(c);
  EXPECT_EQ(b.frames, 2u + 1 + 1 + 1 + 2);
  EXPECT_EQ(b.detail.find("Allocation"), std::string::npos) << b.detail;
  EXPECT_EQ(b.detail.rfind("RawCommand 2, ", 0), 0u) << b.detail;
}

}  // namespace
}  // namespace axisbench::bench
