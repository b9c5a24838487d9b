// RoleMap (roles bound by unique ID follow their boards) against a NodeDirectory fed by hand:
// NodeStatus and GetNodeInfo at explicit times, no bus and no clock. Checks: a bound role follows
// its board and confirms its identity; before the board's unique ID is known it waits at its
// preferred ID; a board that went silent and came back elsewhere has moved; two live boards
// with one unique ID and a preferred ID held by another board are problems naming both; a
// silent board is let go; roles bound by node ID never move; apply(), generation(), the texts.

#include <cstdint>
#include <string>

#include <gtest/gtest.h>

#include "axisbench/rigbus/node_directory.hpp"
#include "axisbench/rigbus/rig_bus_params.hpp"
#include "axisbench/rigbus/role_map.hpp"

namespace axisbench::rigbus {
namespace {

using dronecan::UniqueId;

constexpr std::uint64_t kS = 1'000'000;
constexpr const char* kImuHex = "415842454d5501000000000000000000";
constexpr const char* kEscHex = "415842454d5502000000000000000000";

UniqueId uid(const char* hex) { return *parse_unique_id(hex); }

// The rig of the emulator's AP_Periph profile: the IMU role at 20, both ESC roles at 30 on one
// board, each bound to its board's unique ID.
RigBusParams bound_rig() {
  RigBusParams p;
  p.imu_node_id = 20;
  p.esc_count = 2;
  p.esc_node_ids = {30, 30, 32, 33};
  p.imu_unique_id = uid(kImuHex);
  p.esc_unique_ids[0] = uid(kEscHex);
  p.esc_unique_ids[1] = uid(kEscHex);
  return p;
}

// Node `id` sends a NodeStatus at `t_us` (uptime from `boot_us`).
void status(NodeDirectory& dir, std::uint8_t id, std::uint64_t t_us, std::uint64_t boot_us = 0) {
  dronecan::NodeStatus s;
  s.uptime_sec = static_cast<std::uint32_t>((t_us - boot_us) / kS);
  dir.on_node_status(id, s, t_us);
}

// Node `id` answers GetNodeInfo at `t_us` with `unique_id` and `name`.
void info(NodeDirectory& dir, std::uint8_t id, const UniqueId& unique_id, std::uint64_t t_us,
          const char* name) {
  dronecan::GetNodeInfoResponse r;
  r.hardware_version.unique_id = unique_id;
  r.set_name(name);
  dir.on_node_info(id, r, t_us);
}

// A board heard at `id` from `from_us` to `to_us` (NodeStatus each second), its GetNodeInfo
// answered just after its first NodeStatus.
void board(NodeDirectory& dir, std::uint8_t id, const UniqueId& unique_id, std::uint64_t from_us,
           std::uint64_t to_us, const char* name = "org.ardupilot.AXBEMU_periph_imu_1") {
  for (std::uint64_t t = from_us; t <= to_us; t += kS) {
    status(dir, id, t, from_us);
    if (t == from_us) info(dir, id, unique_id, t + 10'000, name);
  }
}

TEST(RoleMap, ABoundRoleFollowsItsBoardToAnotherIdAndConfirmsIt) {
  RoleMap map(bound_rig());
  ASSERT_EQ(map.roles().size(), 3u);
  EXPECT_EQ(map.imu().node_id, 20);
  EXPECT_FALSE(map.imu().identity_confirmed);  // bound, nothing heard yet
  NodeDirectory dir;
  board(dir, 124, uid(kImuHex), 0, 2 * kS);
  EXPECT_TRUE(map.resolve(dir, 2 * kS));
  EXPECT_EQ(map.imu().node_id, 124);
  EXPECT_EQ(map.imu().preferred_id, 20);
  EXPECT_TRUE(map.imu().moved());
  EXPECT_TRUE(map.imu().identity_confirmed);
  EXPECT_EQ(map.imu().problem, RoleProblem::kNone);
  // The ESC roles, whose board is not heard, stay where they were.
  EXPECT_EQ(map.esc(0).node_id, 30);
  EXPECT_FALSE(map.esc(0).identity_confirmed);
  EXPECT_FALSE(map.esc(0).moved());
}

TEST(RoleMap, BeforeTheBoardsUniqueIdIsKnownTheRoleWaitsAtItsPreferredId) {
  RoleMap map(bound_rig());
  NodeDirectory dir;
  // NodeStatus only, from the board's current ID and from the preferred one: no GetNodeInfo.
  status(dir, 124, 0);
  status(dir, 20, 0);
  EXPECT_FALSE(map.resolve(dir, kS / 2));
  EXPECT_EQ(map.imu().node_id, 20);
  EXPECT_FALSE(map.imu().identity_confirmed);
  EXPECT_EQ(map.imu().problem, RoleProblem::kNone);  // whose board 20 is, is not known yet
  // Its answer comes: the role moves.
  info(dir, 124, uid(kImuHex), kS, "imu");
  EXPECT_TRUE(map.resolve(dir, kS));
  EXPECT_EQ(map.imu().node_id, 124);
  EXPECT_TRUE(map.imu().identity_confirmed);
}

TEST(RoleMap, ABoardSilentBeforeItReappearedElsewhereHasMovedAndTheRoleFollows) {
  RoleMap map(bound_rig());
  NodeDirectory dir;
  board(dir, 20, uid(kImuHex), 0, 5 * kS);
  EXPECT_FALSE(map.resolve(dir, 5 * kS));  // at its preferred ID: no change
  EXPECT_EQ(map.imu().node_id, 20);
  EXPECT_TRUE(map.imu().identity_confirmed);
  EXPECT_FALSE(map.imu().moved());
  // It reboots and another allocator gives it 124, first heard 1.5 s after its last NodeStatus
  // at 20, which is still younger than the offline timeout there.
  board(dir, 124, uid(kImuHex), 6 * kS + kS / 2, 7 * kS + kS / 2);
  const std::uint64_t now = 7 * kS + kS / 2;
  ASSERT_LT(now - dir.node(20).last_seen_us, kNodeOfflineUs);
  EXPECT_TRUE(map.resolve(dir, now));
  EXPECT_EQ(map.imu().problem, RoleProblem::kNone);  // moved, not duplicated
  EXPECT_EQ(map.imu().node_id, 124);
  EXPECT_TRUE(map.imu().identity_confirmed);
}

TEST(RoleMap, TwoLiveNodesWithOneUniqueIdAreADuplicateNamingBoth) {
  RoleMap map(bound_rig());
  NodeDirectory dir;
  board(dir, 20, uid(kImuHex), 0, 3 * kS, "board A");
  board(dir, 124, uid(kImuHex), kS / 2, 3 * kS + kS / 2, "board B");
  map.resolve(dir, 3 * kS + kS / 2);
  const RoleSlot& imu = map.imu();
  EXPECT_EQ(imu.problem, RoleProblem::kDuplicateUniqueId);
  EXPECT_EQ(imu.node_id, 20);  // kept where it was
  EXPECT_EQ(imu.other_node, 124);
  EXPECT_STREQ(to_string(imu.problem), "duplicate_unique_id");
  const std::string text = role_problem_text(imu, dir);
  EXPECT_EQ(text,
            "IMU: nodes 20 'board A' and 124 'board B' both report its bound unique ID "
            "415842454d5501000000000000000000: two boards with one identity (the role cannot "
            "tell which is its board; power one off or change its ID)");
}

TEST(RoleMap, ThePreferredIdHeldByAnotherBoardIsTakenNamingBothUniqueIds) {
  RoleMap map(bound_rig());
  NodeDirectory dir;
  // The ESC board sits at 20, the IMU role's ID; the IMU board is not heard.
  board(dir, 20, uid(kEscHex), 0, 2 * kS, "org.ardupilot.AXBEMU_periph_esc_1");
  map.resolve(dir, 2 * kS);
  {
    const RoleSlot& imu = map.imu();
    EXPECT_EQ(imu.problem, RoleProblem::kPreferredIdTaken);
    EXPECT_STREQ(to_string(imu.problem), "preferred_id_taken");
    EXPECT_EQ(imu.node_id, 20);
    EXPECT_EQ(imu.other_node, 20);
    EXPECT_EQ(imu.other_unique_id, uid(kEscHex));
    EXPECT_FALSE(imu.identity_confirmed);
    const std::string text = role_problem_text(imu, dir);
    EXPECT_NE(text.find(kEscHex), std::string::npos) << text;
    EXPECT_NE(text.find(kImuHex), std::string::npos) << text;
    EXPECT_NE(text.find("its node ID 20 is held by another board "
                        "'org.ardupilot.AXBEMU_periph_esc_1'"),
              std::string::npos)
        << text;
    EXPECT_NE(text.find("(not heard)"), std::string::npos) << text;
    EXPECT_NE(text.find("can.imu_node_id"), std::string::npos) << text;
  }
  // The IMU board comes up at 124: the role is there, the problem stays, the text says where.
  board(dir, 124, uid(kImuHex), 2 * kS, 3 * kS);
  map.resolve(dir, 3 * kS);
  const RoleSlot& imu = map.imu();
  EXPECT_EQ(imu.problem, RoleProblem::kPreferredIdTaken);
  EXPECT_EQ(imu.node_id, 124);
  EXPECT_TRUE(imu.identity_confirmed);
  const std::string text = role_problem_text(imu, dir);
  EXPECT_NE(text.find("(now node 124)"), std::string::npos) << text;
  EXPECT_NE(text.find(kEscHex), std::string::npos) << text;
  EXPECT_NE(text.find(kImuHex), std::string::npos) << text;
  // The ESC roles see their own board at 20, not at their 30, and follow it there.
  EXPECT_EQ(map.esc(0).node_id, 20);
  EXPECT_EQ(map.esc(1).node_id, 20);
  EXPECT_EQ(map.esc(0).problem, RoleProblem::kNone);
}

TEST(RoleMap, ANodeSilentLongerThanTheOfflineTimeoutIsLetGo) {
  RoleMap map(bound_rig());
  NodeDirectory dir;
  board(dir, 124, uid(kImuHex), 0, 2 * kS);
  ASSERT_TRUE(map.resolve(dir, 2 * kS));
  ASSERT_EQ(map.imu().node_id, 124);
  // Exactly the timeout after its last NodeStatus it is still live.
  EXPECT_FALSE(map.resolve(dir, 2 * kS + kNodeOfflineUs));
  EXPECT_EQ(map.imu().node_id, 124);
  // Beyond it the role goes back to its preferred ID, unconfirmed.
  EXPECT_TRUE(map.resolve(dir, 2 * kS + kNodeOfflineUs + 1));
  EXPECT_EQ(map.imu().node_id, 20);
  EXPECT_FALSE(map.imu().identity_confirmed);
  EXPECT_FALSE(map.imu().moved());
  EXPECT_EQ(map.imu().problem, RoleProblem::kNone);
}

TEST(RoleMap, RolesBoundByNodeIdOnlyNeverMove) {
  RigBusParams p = bound_rig();
  p.imu_unique_id.reset();
  p.esc_unique_ids = {};
  RoleMap map(p);
  for (const RoleSlot& r : map.roles()) {
    EXPECT_TRUE(r.identity_confirmed) << r.name;
    EXPECT_FALSE(r.unique_id.has_value()) << r.name;
  }
  NodeDirectory dir;
  board(dir, 124, uid(kImuHex), 0, 2 * kS);
  board(dir, 20, uid(kEscHex), 0, 2 * kS);  // another board at the IMU's ID: not the map's say
  EXPECT_FALSE(map.resolve(dir, 2 * kS));
  EXPECT_EQ(map.imu().node_id, 20);
  EXPECT_EQ(map.imu().problem, RoleProblem::kNone);
  EXPECT_TRUE(map.imu().identity_confirmed);
  EXPECT_EQ(map.esc(0).node_id, 30);
  EXPECT_EQ(map.generation(), 0u);
}

TEST(RoleMap, ApplyWritesTheRolesIdsIntoTheParams) {
  RoleMap map(bound_rig());
  NodeDirectory dir;
  board(dir, 124, uid(kImuHex), 0, kS);
  board(dir, 125, uid(kEscHex), 0, kS, "org.ardupilot.AXBEMU_periph_esc_1");
  ASSERT_TRUE(map.resolve(dir, kS));
  RigBusParams effective = bound_rig();
  map.apply(effective);
  EXPECT_EQ(effective.imu_node_id, 124);
  EXPECT_EQ(effective.esc_node_ids[0], 125);
  EXPECT_EQ(effective.esc_node_ids[1], 125);
  EXPECT_EQ(effective.esc_node_ids[2], 32);  // beyond esc_count: untouched
  EXPECT_EQ(effective.bench_node_id, 100);
}

TEST(RoleMap, GenerationMovesOnlyOnAChange) {
  RoleMap map(bound_rig());
  NodeDirectory dir;
  EXPECT_FALSE(map.resolve(dir, 0));
  EXPECT_EQ(map.generation(), 0u);
  board(dir, 124, uid(kImuHex), 0, kS);
  EXPECT_TRUE(map.resolve(dir, kS));
  EXPECT_EQ(map.generation(), 1u);
  // The same directory, later but within the timeout: nothing changed.
  status(dir, 124, 2 * kS);
  EXPECT_FALSE(map.resolve(dir, 2 * kS));
  EXPECT_FALSE(map.resolve(dir, 2 * kS + 1));
  EXPECT_EQ(map.generation(), 1u);
  // The ESC board found: one change for both its roles.
  board(dir, 125, uid(kEscHex), 2 * kS, 2 * kS, "esc");
  EXPECT_TRUE(map.resolve(dir, 2 * kS + kS / 2));
  EXPECT_EQ(map.generation(), 2u);
}

TEST(RoleMap, RolesOfBoardAndTheMovedRoleNote) {
  RoleMap map(bound_rig());
  EXPECT_EQ(roles_of_board(map.roles(), uid(kEscHex)), "ESC 0, 1");
  EXPECT_EQ(roles_of_board(map.roles(), uid(kImuHex)), "IMU");
  EXPECT_EQ(roles_of_board(map.roles(), UniqueId{}), "");
  // One board carrying the IMU and an ESC.
  RigBusParams both = bound_rig();
  both.esc_unique_ids[1] = uid(kImuHex);
  const RoleMap shared(both);
  EXPECT_EQ(roles_of_board(shared.roles(), uid(kImuHex)), "IMU, ESC 1");
  EXPECT_EQ(roles_of_board(shared.roles(), uid(kEscHex)), "ESC 0");

  NodeDirectory dir;
  board(dir, 124, uid(kImuHex), 0, kS);
  board(dir, 125, uid(kEscHex), 0, kS, "esc");
  map.resolve(dir, kS);
  EXPECT_EQ(moved_role_note(map.imu(), roles_of_board(map.roles(), uid(kImuHex))),
            "IMU board 415842454d5501000000000000000000 is node 124, not the preferred 20: it "
            "takes 20 at its next boot, or now with `axisbench nodes --rebind`");
  EXPECT_EQ(moved_role_note(map.esc(0), roles_of_board(map.roles(), uid(kEscHex))),
            "ESC 0, 1 board 415842454d5502000000000000000000 is node 125, not the preferred 30: "
            "it takes 30 at its next boot, or now with `axisbench nodes --rebind`");
  EXPECT_EQ(role_problem_text(map.imu(), dir), "");  // no problem: no text
}

}  // namespace
}  // namespace axisbench::rigbus
