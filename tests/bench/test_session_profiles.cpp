// Whole sessions on the virtual clock against each profile of the emulated rig: the
// AP_Periph boards, AM32 ESCs, and the static nodes (still the default). Every session
// starts on a cold bus: the firmware nodes have no ID until the bench's allocator gives them the
// one their role is bound to, and their ESCs drive nothing until the bench arms them.

#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <tuple>
#include <vector>

#include <gtest/gtest.h>

#include "axisbench/config/config.hpp"
#include "axisbench/rigbus/rig_bus_params.hpp"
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

// The default rig: the AP_Periph boards, bound by the default config. The table in memory
// only: these sessions must not depend on what other tests left in build/test-home.
std::vector<std::string> ap_periph(std::vector<std::string> more = {}) {
  std::vector<std::string> o{"can.allocation_table=\"\""};
  o.insert(o.end(), more.begin(), more.end());
  return o;
}

TEST(SessionProfiles, TwoApPeriphBoardsGetTheirBoundIdsFromTheBenchAndTrack) {
  // The defaults alone: profile, bindings and the pre-arm timeout fit the emulated boards.
  const Config defaults;
  ASSERT_EQ(defaults.emulator.profile, "ap_periph");
  ASSERT_EQ(defaults.can.imu_unique_id, kImuBoard);
  const auto s = testing::run_virtual("profile_ap_periph", kSquare, 14.0, {}, ap_periph());
  expect_tracks(s);
  const auto* imu = find_node(s.json, 20);
  const auto* esc = find_node(s.json, 30);
  ASSERT_NE(imu, nullptr) << s.json["dronecan"].dump(2);
  ASSERT_NE(esc, nullptr) << s.json["dronecan"].dump(2);
  EXPECT_EQ((*imu)["role"], "imu");
  EXPECT_EQ((*imu)["unique_id"], kImuBoard);
  EXPECT_EQ((*imu)["name"], "org.ardupilot.AXBEMU_periph_imu_1");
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

// Static profile: its subject is the static nodes themselves.
TEST(SessionProfiles, TheStaticNodesOfTheFirstRoadStillWork) {
  const auto s = testing::run_virtual("profile_static", kSquare, 10.0, {}, testing::static_nodes());
  expect_tracks(s);
  EXPECT_EQ(s.json["dronecan"]["counters"]["allocations"], 0);
}

std::string read_text(const std::filesystem::path& path) {
  std::ifstream in(path);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// Static and firmware sessions sharing one HOME: a firmware session's table (here the ESC
// board at 30 and an AM32 ESC at 31, as sessions on unbound boards leave it) read by a static
// session whose config gives both IDs to static ESCs. The static nodes win, each entry is named
// in a warning and kept in the file for the next firmware session.
// Static profile: the subject is a static session reading a firmware session's table.
TEST(SessionProfiles, AStaleTableEntryAtAStaticNodesIdIsNamedAndKeptNotRefused) {
  const auto dir = testing::fresh_dir("profile_stale_table");
  std::filesystem::create_directories(dir);
  const auto table = (dir / "allocation.toml").string();
  const std::vector<dronecan::AllocationEntry> written{{*rigbus::parse_unique_id(kEscBoard), 30},
                                                       {*rigbus::parse_unique_id(kAm32Esc1), 31}};
  save_allocation_table(table, written);
  const auto table_key = fmt::format("can.allocation_table=\"{}\"", table);

  const auto s = testing::run_virtual("profile_stale_static", kSquare, 12.0, {},
                                      testing::static_nodes({table_key}));
  expect_tracks(s);
  const std::string log = read_text(s.dir / "session.log");
  for (const auto& [node, uid, role] :
       {std::tuple{30, kEscBoard, "ESC 0"}, std::tuple{31, kAm32Esc1, "ESC 1"}}) {
    EXPECT_NE(log.find(fmt::format("allocation table {}: its entry node {} = {} is stale here: {} "
                                   "has node ID {} as a static node",
                                   table, node, uid, role, node)),
              std::string::npos)
        << log;
  }
  EXPECT_EQ(load_allocation_table(table), written);  // kept
  // The next firmware session (the default AP_Periph boards, bound) is not disturbed by them,
  // and records its bindings in the file beside them (the IMU board at 20).
  const auto again = testing::run_virtual("profile_stale_fw", kSquare, 12.0, {}, {table_key});
  expect_tracks(again);
  auto after = load_allocation_table(table);
  for (const auto& e : written) EXPECT_NE(std::find(after.begin(), after.end(), e), after.end());
  const dronecan::AllocationEntry imu_bound{*rigbus::parse_unique_id(kImuBoard), 20};
  EXPECT_NE(std::find(after.begin(), after.end(), imu_bound), after.end());
  EXPECT_EQ(after.size(), 3u);
}

// The ESC-refuses-to-spin monitor's floor: a refusing ESC whose rotor still coasts reports a
// falling, non-zero speed for over a second; with the floor it is caught as the speed drops
// below it, not only once it reads exactly 0. Static profile: only the static ESC reports its
// rotor's coasting speed; the firmware ESCs report 0 rpm as soon as they drive zero.
TEST(SessionProfiles, TheSpinFloorCatchesARefusingEscWhoseRotorStillCoasts) {
  auto refuse = [](const std::string& name, const std::string& floor) {
    return testing::run_virtual(name, "hold:value=0", 12.0, {"esc-refuse:1@6"},
                                testing::static_nodes({"safety.esc_spin_timeout_s=0.1",
                                                       "safety.esc_spin_min_rpm=" + floor}));
  };
  const auto exact = refuse("spin_floor_0", "0");
  const auto floored = refuse("spin_floor_300", "300");
  for (const auto* s : {&exact, &floored}) {
    ASSERT_EQ(s->exit_code, kExitAborted) << s->json.dump(2);
    EXPECT_NE(s->json["abort_reason"].get<std::string>().find("ESC 1 (node 31) refuses to spin"),
              std::string::npos)
        << s->json["abort_reason"];
  }
  const double exact_s = exact.json["abort_time_s"].get<double>() - 6.0;
  const double floored_s = floored.json["abort_time_s"].get<double>() - 6.0;
  RecordProperty("detect_exact_0_rpm_s", std::to_string(exact_s));
  RecordProperty("detect_floor_300_rpm_s", std::to_string(floored_s));
  EXPECT_GT(exact_s, 1.3);  // the coast to exactly 0 rpm, then the 0.1 s
  EXPECT_LT(floored_s, exact_s - 0.5);
  EXPECT_GT(floored_s, 0.1);
}

}  // namespace
}  // namespace axisbench::bench
