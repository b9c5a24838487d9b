#pragma once
// Which node on the bus holds each of the rig's roles (the IMU, ESC k) right now.
//
// A role bound by unique ID (can.imu_unique_id, can.esc_unique_ids) follows its board: a real
// AP_Periph or AM32 board keeps the node ID it was given until it reboots, and asks for
// allocation only at boot (Tools/AP_Periph/can.cpp can_start(): can_do_dna() runs only while
// the node ID is unset), so the board can hold another ID than the role's configured one (its
// preferred ID) for as long as it stays powered: an ID an earlier allocation gave, one another
// allocator (a flight controller) gave, or its own CAN_NODE. The map puts the role on the node
// whose GetNodeInfo reports the bound unique ID, wherever it is; the allocator gives the board
// the preferred ID at its next boot. A role bound by node ID only stays on that ID.
//
// Pure: reads a NodeDirectory and a time, no I/O, no heap after construction.

#include <array>
#include <cstdint>
#include <optional>
#include <span>
#include <string>

#include "axisbench/rigbus/node_directory.hpp"
#include "axisbench/rigbus/rig_bus_params.hpp"

namespace axisbench::rigbus {

/// Why a bound role cannot be put on a node.
enum class RoleProblem : std::uint8_t {
  kNone,
  /// Two live nodes report the role's unique ID (`node_id` and `other_node`): two boards with
  /// one identity, or one board answering twice.
  kDuplicateUniqueId,
  /// The role's preferred ID is held by a live node of another unique ID (`other_node` is that
  /// ID, `other_unique_id` its unique ID); `node_id` is where the bound board is (0: not heard).
  kPreferredIdTaken,
};
const char* to_string(RoleProblem problem) noexcept;

/// One role and where it is.
struct RoleSlot {
  std::string name;                             ///< "IMU", "ESC 0" (ESC k by its RawCommand index)
  std::uint8_t preferred_id = 0;                ///< the config's node ID for the role
  std::optional<dronecan::UniqueId> unique_id;  ///< the binding, if the role has one
  std::uint8_t node_id = 0;  ///< where the role is now (the preferred ID until found elsewhere)
  RoleProblem problem = RoleProblem::kNone;
  std::uint8_t other_node = 0;
  dronecan::UniqueId other_unique_id{};
  /// Bound roles: the node at node_id reported the bound unique ID (GetNodeInfo, or it was
  /// allocated to it). Roles bound by node ID only: always true.
  bool identity_confirmed = false;

  bool moved() const noexcept { return node_id != 0 && node_id != preferred_id; }
};

/// A node is live while its last NodeStatus is younger than this (DSDL
/// uavcan.protocol.NodeStatus OFFLINE_TIMEOUT_MS = 3000).
inline constexpr std::uint64_t kNodeOfflineUs = 3'000'000;

class RoleMap {
 public:
  /// Role 0 is the IMU, role 1 + k motor k's ESC (`configured.esc_count` of them).
  explicit RoleMap(const RigBusParams& configured);

  /// Puts every bound role on the live node that reports its unique ID, at `now_us`: the
  /// preferred ID when no live node does. A node that went silent before another node with the
  /// same unique ID was first heard has moved there (a reboot that came back at another ID), not
  /// duplicated. Returns true when a role's node ID changed. O(roles x 128).
  bool resolve(const NodeDirectory& directory, std::uint64_t now_us) noexcept;

  /// Writes each role's current node ID into `effective` (imu_node_id, esc_node_ids).
  void apply(RigBusParams& effective) const noexcept;

  std::span<const RoleSlot> roles() const noexcept { return {roles_.data(), count_}; }
  const RoleSlot& imu() const noexcept { return roles_[0]; }
  const RoleSlot& esc(int motor) const noexcept {
    return roles_[static_cast<std::size_t>(motor) + 1U];
  }
  /// Increments whenever a role's node ID changes.
  std::uint64_t generation() const noexcept { return generation_; }

 private:
  std::array<RoleSlot, 1 + devices::kMaxMotors> roles_{};
  std::size_t count_ = 0;
  std::uint64_t generation_ = 0;
};

/// The roles (of `roles`) a board with `unique_id` holds, for people: "IMU", "ESC 0, 1".
std::string roles_of_board(std::span<const RoleSlot> roles, const dronecan::UniqueId& unique_id);

/// "IMU board 4158… is node 124, not the preferred 20: it takes 20 at its next boot, or now
/// with `axisbench nodes --rebind`" for a moved role (`label`: the roles on that board).
std::string moved_role_note(const RoleSlot& role, const std::string& label);

/// The message for a role with a problem, naming both nodes (and both unique IDs).
std::string role_problem_text(const RoleSlot& role, const NodeDirectory& directory);

}  // namespace axisbench::rigbus
