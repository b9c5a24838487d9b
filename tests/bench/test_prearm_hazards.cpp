// Hazards the bench refuses before anything spins: an ESC
// whose own command watchdog is off or too short (AP_Periph ESC_CMD_TIMO, read at pre-arm), a
// rig node already reporting CRITICAL, a stuck IMU, a static ESC watchdog below two command
// periods, and an empty `--can` that would otherwise mean the built-in emulator. Each would have
// armed and aborted in its first armed step (or run against the wrong rig) before.

#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "axisbench/cli/cli.hpp"
#include "cli_test_support.hpp"
#include "session_test_support.hpp"

namespace axisbench::bench {
namespace {

constexpr const char* kEscBoard = "415842454d5502000000000000000000";

// The emulated AP_Periph ESC board powered with ESC_CMD_TIMO `ms` in its flash.
std::string esc_timeout_state(const std::string& name, int ms) {
  const auto dir = testing::fresh_dir("prearm_state_" + name);
  std::filesystem::create_directories(dir);
  const auto file = dir / "emulator-state.txt";
  std::ofstream(file) << kEscBoard << " ESC_CMD_TIMO " << ms << '\n';
  return "emulator.state_file=\"" + file.string() + "\"";
}

void expect_refused_before_arming(const testing::SessionFiles& f, const std::string& words) {
  EXPECT_EQ(f.exit_code, kExitPreArm) << f.json.dump(2);
  const std::string reason = f.json["abort_reason"].get<std::string>();
  EXPECT_NE(reason.find("pre-arm check refused"), std::string::npos) << reason;
  EXPECT_NE(reason.find(words), std::string::npos) << reason;
  for (std::size_t r = 0; r < f.csv.rows.size(); ++r) {
    const std::string state = f.csv.text(r, "state");
    ASSERT_TRUE(state == "checks" || state == "calibrating" || state == "disarmed")
        << "row " << r << " is " << state;
  }
}

TEST(PreArmHazards, AnEscWithoutItsOwnCommandTimeoutIsRefusedNamingTheParameter) {
  const auto f = testing::run_virtual("prearm_timo0", "hold:value=0", 8.0, {},
                                      {esc_timeout_state("timo0", 0)});
  expect_refused_before_arming(f, "ESC 0 (node 30) has ESC_CMD_TIMO 0: no command timeout");
  EXPECT_NE(
      f.json["abort_reason"].get<std::string>().find("axisbench param --node 30 set ESC_CMD_TIMO"),
      std::string::npos);
  // Refused as soon as the value is read: the checks' timeout is not waited for.
  EXPECT_LT(f.json["abort_time_s"].get<double>(), 6.0);
}

TEST(PreArmHazards, AnEscTimeoutBelowTwoCommandPeriodsIsRefused) {
  const auto f = testing::run_virtual("prearm_timo30", "hold:value=0", 8.0, {},
                                      {esc_timeout_state("timo30", 30)});
  expect_refused_before_arming(f, "ESC_CMD_TIMO 30 ms, below two command periods (40 ms");
}

// OUT1_FUNCTION 34 (Motor2) on the ESC board: both outputs drive index 1, index 0 is on none
// and silent; the refusal names the mapping, not only the silence.
TEST(PreArmHazards, AnEscIndexOnNoOutputIsRefusedNamingTheOutputMapping) {
  const auto dir = testing::fresh_dir("prearm_state_out1");
  std::filesystem::create_directories(dir);
  const auto file = dir / "emulator-state.txt";
  std::ofstream(file) << kEscBoard << " OUT1_FUNCTION 34\n";
  const auto f = testing::run_virtual("prearm_out1", "hold:value=0", 8.0, {},
                                      {"emulator.state_file=\"" + file.string() + "\""});
  expect_refused_before_arming(f, "ESC 0 (node 30) not reporting esc.Status");
  const std::string reason = f.json["abort_reason"].get<std::string>();
  EXPECT_NE(reason.find("OUTn_FUNCTION is 33 (Motor1)"), std::string::npos) << reason;
  EXPECT_NE(reason.find("axisbench param --node 30 get OUT1_FUNCTION"), std::string::npos)
      << reason;
}

TEST(PreArmHazards, AnEscTimeoutOfTwoCommandPeriodsOrMoreArms) {
  const auto f = testing::run_virtual("prearm_timo40", "hold:value=0", 9.0, {},
                                      {esc_timeout_state("timo40", 40)});
  EXPECT_EQ(f.exit_code, kExitOk) << f.json["abort_reason"];
  EXPECT_EQ(f.json["outcome"], "completed");
}

TEST(PreArmHazards, ARigNodeInCriticalHealthOrAStuckImuIsRefusedNotArmed) {
  const auto critical =
      testing::run_virtual("prearm_critical", "hold:value=0", 9.0, {"node-health:esc:critical@1"});
  expect_refused_before_arming(critical, "ESC 0 (node 30) reports health critical");
  const auto stuck = testing::run_virtual("prearm_stuck", "hold:value=0", 9.0, {"imu-stuck@1"});
  expect_refused_before_arming(stuck, "IMU (node 20) stuck:");
}

TEST(PreArmHazards, AStaticEscWatchdogBelowTwoCommandPeriodsIsAConfigError) {
  Config c;
  apply_override(c, "can.esc_command_timeout_s=0.005");
  try {
    validate(c);
    FAIL() << "accepted";
  } catch (const ConfigError& e) {
    EXPECT_EQ(e.key(), "can.esc_command_timeout_s");
    EXPECT_NE(std::string(e.what()).find("2 x control.step_s = 0.04 s"), std::string::npos)
        << e.what();
  }
}

TEST(PreArmHazards, AnEmptyOrBlankInterfaceNameIsRefusedEverywhere) {
  const auto dir = testing::fresh_dir("prearm_empty_can");
  std::filesystem::create_directories(dir);
  const std::string out = (dir / "session").string();
  for (const std::vector<std::string>& args :
       std::vector<std::vector<std::string>>{{"run", "--can", "", "--virtual-clock", "--out", out},
                                             {"calibrate", "--can", " ", "--virtual-clock"},
                                             {"nodes", "--can", ""},
                                             {"param", "--can", "\t", "--node", "30", "list"},
                                             {"identify", "--can", ""}}) {
    const auto r = testing::cli(args);
    EXPECT_EQ(r.code, kExitConfig) << args[0] << ": " << r.err;
    EXPECT_NE(r.err.find("an empty or blank interface name"), std::string::npos)
        << args[0] << ": " << r.err;
  }
  EXPECT_FALSE(std::filesystem::exists(out));  // nothing ran
}

// `nodes` and `param` on the loopback pseudo-interface (the bench alone, for loop timing) say
// so, instead of advising `ip link add dev loopback type vcan`.
TEST(PreArmHazards, CommissioningOnTheLoopbackBusSaysItHasNoRig) {
  for (const std::vector<std::string>& args : std::vector<std::vector<std::string>>{
           {"nodes", "--can", "loopback"},
           {"param", "--can", "loopback", "--node", "30", "list"}}) {
    const auto r = testing::cli(args);
    EXPECT_EQ(r.code, kExitConfig) << args[0] << ": " << r.err;
    EXPECT_NE(r.err.find("--can loopback has no rig behind it"), std::string::npos) << r.err;
    EXPECT_EQ(r.err.find("type vcan"), std::string::npos) << r.err;
  }
}

}  // namespace
}  // namespace axisbench::bench
