// Whole sessions on the virtual clock against each profile of the emulated rig (issue 13): the
// AP_Periph boards, AM32 ESCs, and the static nodes (still the default). Every session
// starts on a cold bus: the firmware nodes have no ID until the bench's allocator gives them the
// one their role is bound to, and their ESCs drive nothing until the bench arms them.

#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "axisbench/config/config.hpp"
#include "session_test_support.hpp"

namespace axisbench::bench {
namespace {

constexpr const char* kSquare = "square:low=0,high=0.1,period=4";
// The emulated boards' unique IDs (docs/emulator.md): "AXBEMU", the role byte, zeros.
constexpr const char* kImuBoard = "415842454d5501000000000000000000";
constexpr const char* kEscBoard = "415842454d5502000000000000000000";
constexpr const char* kAm32Esc0 = "415842454d5510000000000000000000";
constexpr const char* kAm32Esc1 = "415842454d5511000000000000000000";

const nlohmann::json* find_node(const nlohmann::json& session, int node_id) {
  for (const auto& n : session["dronecan"]["nodes"]) {
    if (n["node_id"] == node_id) return &n;
  }
  return nullptr;
}

// The closed loop as good as with the static nodes: the same controller, the same plant; only
// the bus in between behaves like the firmware's.
void expect_tracks(const testing::SessionFiles& s) {
  ASSERT_EQ(s.exit_code, kExitOk) << s.json.dump(2);
  EXPECT_EQ(s.json["end_state"], "disarmed");
  EXPECT_GT(s.json["metrics"]["closed_loop_steps"].get<int>(), 200);
  EXPECT_LT(s.json["metrics"]["err_true_max_rad"].get<double>(), 0.012);
}

// The rig's roles bound to the AP_Periph boards (docs/emulator.md), with time for a cold bus.
std::vector<std::string> ap_periph(std::vector<std::string> more = {}) {
  std::vector<std::string> o{"emulator.profile=ap_periph",
                             fmt::format("can.imu_unique_id=\"{}\"", kImuBoard),
                             fmt::format("can.esc_unique_ids=[\"{0}\", \"{0}\"]", kEscBoard),
                             "can.esc_node_ids=[30, 30]", "safety.checks_timeout_s=10",
                             // In memory only: a table file would carry these boards' IDs into
                             // the other tests' sessions (a static session refuses a table entry
                             // at a static node's ID).
                             "can.allocation_table=\"\""};
  o.insert(o.end(), more.begin(), more.end());
  return o;
}

TEST(SessionProfiles, TwoApPeriphBoardsGetTheirBoundIdsFromTheBenchAndTrack) {
  const auto s = testing::run_virtual("profile_ap_periph", kSquare, 14.0, {}, ap_periph());
  expect_tracks(s);
  const auto* imu = find_node(s.json, 20);
  const auto* esc = find_node(s.json, 30);
  ASSERT_NE(imu, nullptr) << s.json["dronecan"].dump(2);
  ASSERT_NE(esc, nullptr) << s.json["dronecan"].dump(2);
  EXPECT_EQ((*imu)["role"], "imu");
  EXPECT_EQ((*imu)["unique_id"], kImuBoard);
  EXPECT_EQ((*imu)["name"], "org.ardupilot.AXBEMU_IMU");
  EXPECT_EQ((*esc)["role"], "esc 0, esc 1");  // one board, both ESC indices
  EXPECT_EQ((*esc)["info"], "known");
  EXPECT_EQ(s.json["dronecan"]["counters"]["allocations"], 2);
  EXPECT_EQ(s.json["dronecan"]["counters"]["allocation_conflicts"], 0);
  // Nothing else on the bus: no node in no role.
  EXPECT_EQ(s.json["dronecan"]["nodes"].size(), 2u);
}

TEST(SessionProfiles, Am32EscsAllocatedAndArmedByTheBenchTrackTheSquareWave) {
  const auto s = testing::run_virtual(
      "profile_am32", kSquare, 14.0, {},
      ap_periph({"emulator.profile=am32", "can.esc_node_ids=[30, 31]",
                 fmt::format("can.esc_unique_ids=[\"{}\", \"{}\"]", kAm32Esc0, kAm32Esc1)}));
  expect_tracks(s);
  const auto* esc1 = find_node(s.json, 31);
  ASSERT_NE(esc1, nullptr) << s.json["dronecan"].dump(2);
  EXPECT_EQ((*esc1)["role"], "esc 1");
  EXPECT_EQ((*esc1)["unique_id"], kAm32Esc1);
  EXPECT_EQ(s.json["dronecan"]["counters"]["allocations"], 3);
}

TEST(SessionProfiles, AnUnboundFirmwareRigIsRefusedAtPreArmWithItsNodesListed) {
  // The IMU board's binding removed: it is allocated an ID of no role (the highest free), and
  // the pre-arm check names the absent IMU and counts the stranger.
  const auto s = testing::run_virtual("profile_unbound", kSquare, 14.0, {},
                                      ap_periph({"can.imu_unique_id=\"\""}));
  EXPECT_EQ(s.exit_code, kExitPreArm) << s.json.dump(2);
  const std::string reason = s.json["abort_reason"].get<std::string>();
  EXPECT_NE(reason.find("IMU (node 20) not reporting: not present"), std::string::npos) << reason;
  EXPECT_NE(reason.find("1 node(s) on the bus not in the config"), std::string::npos) << reason;
  const auto* stranger = find_node(s.json, 125);
  ASSERT_NE(stranger, nullptr) << s.json["dronecan"].dump(2);
  EXPECT_EQ((*stranger)["unique_id"], kImuBoard);
  EXPECT_TRUE((*stranger)["role"].is_null());
}

TEST(SessionProfiles, TheStaticNodesOfTheFirstRoadStillWork) {
  const Config defaults;
  ASSERT_EQ(defaults.emulator.profile, "static");
  const auto s = testing::run_virtual("profile_static", kSquare, 10.0);
  expect_tracks(s);
  EXPECT_EQ(s.json["dronecan"]["counters"]["allocations"], 0);
}

}  // namespace
}  // namespace axisbench::bench
