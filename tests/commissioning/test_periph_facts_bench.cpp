// What the bench makes of the AP_Periph facts the built-in emulator reproduces (docs/emulator.md):
// GetNodeInfo answers to Allocation messages are counted, not warned about; FORMAT_VERSION is set
// only with --force (AP_Periph erases every parameter at the next boot when it differs); the IMU
// board's mag, baro and GNSS broadcasts are listed by name. The command line in this process.

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "../bench/cli_test_support.hpp"
#include "../bench/session_test_support.hpp"
#include "../docs/doc_commands.hpp"
#include "axisbench/cli/cli.hpp"

namespace axisbench::bench {
namespace {

namespace fs = std::filesystem;
using testing::cli;
using testing::with_keys;

// A fresh folder; the keys that keep what the commands write in it. `powered`: the boards stay
// powered between the commands (emulator.state_file).
std::vector<std::string> folder_keys(const fs::path& dir, bool powered) {
  fs::create_directories(dir);
  std::vector<std::string> keys{
      fmt::format("can.allocation_table=\"{}\"", (dir / "allocation.toml").string()),
      fmt::format("session.calibration_file=\"{}\"", (dir / "calibration.json").string())};
  if (powered)
    keys.push_back(
        fmt::format("emulator.state_file=\"{}\"", (dir / "emulator-state.txt").string()));
  return keys;
}

std::vector<std::string> lines_with(const std::vector<std::string>& lines, const std::string& s) {
  std::vector<std::string> found;
  for (const auto& l : lines)
    if (l.find(s) != std::string::npos) found.push_back(l);
  return found;
}

std::string joined(const std::vector<std::string>& lines) {
  std::string all;
  for (const auto& l : lines) all += l + '\n';
  return all;
}

// A default simulate on the ap_periph boards, which boot and ask for their IDs: each board's
// GetNodeInfo answer to the bench's Allocation message is counted, and no "bus:" warning is
// printed or logged for it.
TEST(PeriphFacts, AllocationAnswersAreCountedNotWarnedAbout) {
  const fs::path dir = testing::fresh_dir("periph_facts_simulate");
  const auto keys = folder_keys(dir, false);
  const auto printed = testing::run_captured(
      with_keys({"simulate", "--duration", "8", "--no-report", "--out", (dir / "sim").string()},
                keys),
      dir);
  ASSERT_EQ(printed.code, kExitOk) << joined(printed.err);
  EXPECT_TRUE(lines_with(printed.out, "bus:").empty()) << joined(printed.out);
  EXPECT_TRUE(lines_with(printed.err, "bus:").empty()) << joined(printed.err);
  std::ifstream log_file(dir / "sim" / "session.log");
  std::vector<std::string> log;
  for (std::string l; std::getline(log_file, l);) log.push_back(l);
  ASSERT_FALSE(log.empty());
  EXPECT_TRUE(lines_with(log, "bus:").empty()) << joined(log);
  const auto json = testing::read_json(dir / "sim" / "session.json");
  const auto& dronecan = json["dronecan"]["counters"];
  EXPECT_GT(dronecan["allocations"].get<int>(), 0) << dronecan.dump(2);
  EXPECT_GT(dronecan["node_info_after_allocation"].get<int>(), 0) << dronecan.dump(2);
  const auto& emulator = json["counters"]["emulator"];
  EXPECT_GT(emulator["allocation_quirk_responses"].get<int>(), 0) << emulator.dump(2);
  // The bench sees every answer the emulator sent.
  EXPECT_EQ(dronecan["node_info_after_allocation"], emulator["allocation_quirk_responses"]);
  EXPECT_EQ(json["outcome"], "completed");
}

TEST(PeriphFacts, FormatVersionIsSetOnlyWithForce) {
  const auto keys = folder_keys(testing::fresh_dir("periph_facts_format"), true);
  const auto refused =
      cli(with_keys({"param", "--node", "30", "set", "FORMAT_VERSION", "3"}, keys));
  EXPECT_EQ(refused.code, kExitConfig) << refused.err;
  EXPECT_NE(refused.err.find("--force"), std::string::npos) << refused.err;
  EXPECT_NE(refused.err.find("erase every parameter"), std::string::npos) << refused.err;
  EXPECT_EQ(refused.out, "");
  // Nothing was sent: the board still has its firmware's FORMAT_VERSION.
  const auto before = cli(with_keys({"param", "--node", "30", "get", "FORMAT_VERSION"}, keys));
  ASSERT_EQ(before.code, kExitOk) << before.err;
  EXPECT_NE(testing::squeeze(before.out).find("FORMAT_VERSION integer 2"), std::string::npos)
      << before.out;
  const auto forced =
      cli(with_keys({"param", "--node", "30", "set", "FORMAT_VERSION", "3", "--force"}, keys));
  ASSERT_EQ(forced.code, kExitOk) << forced.err;
  EXPECT_NE(forced.out.find("FORMAT_VERSION was 2"), std::string::npos) << forced.out;
  EXPECT_NE(testing::squeeze(forced.out).find("FORMAT_VERSION integer 3"), std::string::npos)
      << forced.out;
  // --force goes with set only.
  EXPECT_EQ(
      cli(with_keys({"param", "--node", "30", "get", "FORMAT_VERSION", "--force"}, keys)).code,
      kExitConfig);
}

TEST(PeriphFacts, NodesListsTheImuBoardsSensorBroadcastsByName) {
  const auto keys = folder_keys(testing::fresh_dir("periph_facts_nodes"), true);
  const auto r = cli(with_keys({"nodes", "--json", "--listen", "4"}, keys));
  ASSERT_EQ(r.code, kExitOk) << r.err;
  const auto doc = nlohmann::json::parse(r.out);
  const nlohmann::json* imu = nullptr;
  for (const auto& n : doc["nodes"])
    if (n["role"] == "IMU") imu = &n;
  ASSERT_NE(imu, nullptr) << doc.dump(2);
  std::vector<std::string> types;
  for (const auto& p : (*imu)["publishes"]) types.push_back(p["type"]);
  for (const char* name :
       {"uavcan.equipment.ahrs.MagneticFieldStrength", "uavcan.equipment.air_data.StaticPressure",
        "uavcan.equipment.air_data.StaticTemperature", "uavcan.equipment.gnss.Fix2",
        "uavcan.equipment.gnss.Auxiliary", "ardupilot.gnss.Status"}) {
    EXPECT_NE(std::find(types.begin(), types.end(), name), types.end())
        << name << " not in " << (*imu)["publishes"].dump(2);
  }
  for (const auto& t : types) EXPECT_EQ(t.rfind("id ", 0), std::string::npos) << t;
  // The printed table names them too.
  const auto text = cli(with_keys({"nodes", "--listen", "4"}, keys));
  ASSERT_EQ(text.code, kExitOk) << text.err;
  for (const char* name :
       {"uavcan.equipment.ahrs.MagneticFieldStrength", "uavcan.equipment.air_data.StaticPressure",
        "uavcan.equipment.gnss.Fix2"})
    EXPECT_NE(text.out.find(name), std::string::npos) << text.out;
}

// A type heard once in a short listen has no rate: `nodes` says so instead of "0.0 Hz (1)".
// The boards are powered already, so NodeStatus comes once a second from
// the first second on.
TEST(PeriphFacts, NodesGivesNoRateForATypeHeardOnce) {
  const auto keys = folder_keys(testing::fresh_dir("periph_once"), true);
  ASSERT_EQ(cli(with_keys({"nodes"}, keys)).code, kExitOk);
  const auto r = cli(with_keys({"nodes", "--listen", "1"}, keys));
  ASSERT_EQ(r.code, kExitOk) << r.err;
  EXPECT_EQ(r.out.find("NodeStatus 0.0 Hz"), std::string::npos) << r.out;
  const bool once =
      r.out.find("uavcan.protocol.NodeStatus (1 message, no rate yet)") != std::string::npos;
  const bool twice = r.out.find("uavcan.protocol.NodeStatus 1.0 Hz (2)") != std::string::npos;
  EXPECT_TRUE(once || twice) << r.out;  // twice only when a second falls on the window's edge
}

}  // namespace
}  // namespace axisbench::bench
