#pragma once
// Who is who on the rig's bus: node IDs, ESC indices, priorities, data type IDs and rates. One
// struct shared by the bench node and the emulated rig nodes so both sides agree.

#include <array>
#include <bitset>
#include <cstdint>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

#include "axisbench/devices/mixer.hpp"
#include "axisbench/dronecan/allocation.hpp"
#include "axisbench/dronecan/messages.hpp"

namespace axisbench::rigbus {

struct RigBusParams {
  std::uint8_t bench_node_id = 100;
  std::uint8_t imu_node_id = 20;
  int esc_count = 2;
  std::array<std::uint8_t, devices::kMaxMotors> esc_node_ids{30, 31, 32, 33};
  /// RawCommand index of each motor's ESC (motor k is mixer motor k).
  std::array<std::uint8_t, devices::kMaxMotors> esc_indices{0, 1, 2, 3};
  /// Several motors may share one ESC node ID (one AP_Periph board carrying several indices).
  /// Role bindings by unique ID: the allocator grants the role's node ID to that unique ID. A
  /// role without one is bound by node ID only; its ID is then reserved (never allocated).
  /// Roles sharing a node ID share the binding.
  std::optional<dronecan::UniqueId> imu_unique_id{};
  std::array<std::optional<dronecan::UniqueId>, devices::kMaxMotors> esc_unique_ids{};
  /// Whether motor k's ESC sends esc.Status; without it, its liveness is its NodeStatus.
  std::array<bool, devices::kMaxMotors> esc_telemetry{true, true, true, true};
  /// Run the dynamic node-ID allocator (DroneCAN spec 6, centralized).
  bool allocator = true;
  /// The allocation table as loaded at start (the caller persists the node's table).
  std::vector<dronecan::AllocationEntry> allocation_table{};
  /// The bench's unique ID in its GetNodeInfo: "AXBBENCH" then zeros; stable across runs.
  dronecan::UniqueId bench_unique_id{'A', 'X', 'B', 'B', 'E', 'N', 'C', 'H'};
  dronecan::MessageIds ids;
  std::uint8_t priority_raw_command = dronecan::kPriorityHigh - 1;  ///< as ArduPilot's
  std::uint8_t priority_raw_imu = dronecan::kPriorityMedium;
  std::uint8_t priority_esc_status = dronecan::kPriorityLow;
  std::uint8_t priority_node_status = dronecan::kPriorityLowest;
  /// ArmingStatus and SafetyState, below RawCommand and the rig's telemetry.
  std::uint8_t priority_arming = dronecan::kPriorityLow;
  /// Allocation answers and the bench's service requests (GetNodeInfo); responses take the
  /// request's priority.
  std::uint8_t priority_services = dronecan::kPriorityLow;
  /// How often the arming state is repeated (it is also sent on every change), as ArduPilot's
  /// AP_DroneCAN does (2 Hz).
  double arming_state_hz = 2.0;
  double imu_rate_hz = 200.0;
  double esc_status_hz = 50.0;
  double node_status_hz = 1.0;
  double esc_command_timeout_s = 0.25;  ///< the ESC firmware's command watchdog: an ESC with no
                                        ///< command for this long stops its motor
};

/// A conflict among the role bindings, the node IDs and the allocation table, found by
/// allocation_start_table(): what() names both sides; field() is the RigBusParams field the
/// operator should change (the later of the two roles, the IMU's when it is one of them).
class RoleBindingError : public std::invalid_argument {
 public:
  enum class Field : std::uint8_t {
    kImuNodeId,
    kEscNodeIds,
    kImuUniqueId,
    kEscUniqueIds,
    kAllocationTable
  };
  RoleBindingError(Field field, const std::string& what)
      : std::invalid_argument(what), field_(field) {}
  Field field() const noexcept { return field_; }

 private:
  Field field_;
};

/// The role bindings, the allocation table and the node IDs taken together: the table the
/// allocator starts from (the loaded table, with each bound unique ID given its role's node ID;
/// a loaded entry for a bound ID or unique ID is replaced, as the config is the operator's
/// word). Throws RoleBindingError with a message naming both sides of a conflict: two
/// unique IDs bound to one node ID, a role at the bench's own ID, a table entry holding the
/// bench's ID.
/// A loaded entry at a static role's ID (a role bound by node ID only) is stale for this config
/// (typically a firmware session's entry, read by a static session sharing the table file): the
/// configured static node wins, the entry is left out of the returned table and appended to
/// `set_aside` (when given) for the caller to name in a warning and keep in the file, so the
/// next session that binds that node by unique ID still finds it.
std::vector<dronecan::AllocationEntry> allocation_start_table(
    const RigBusParams& params, std::vector<dronecan::AllocationEntry>* set_aside = nullptr);

/// The node IDs reserved for roles bound by node ID only (the allocator never gives them out).
std::bitset<128> static_role_ids(const RigBusParams& params);

/// The roles node `node_id` has in `params`, for people: "IMU", "ESC 0", "ESC 0, 1" (one board
/// driving two ESC indices), "IMU, ESC 2"; "" when it has none.
std::string role_label(const RigBusParams& params, std::uint8_t node_id);

/// Whether a role at `node_id` binds it to `unique_id` (imu_unique_id, esc_unique_ids): the
/// allocator then grants that ID from the binding, which it holds as a table entry. O(ESCs).
bool bound_by_unique_id(const RigBusParams& params, std::uint8_t node_id,
                        const dronecan::UniqueId& unique_id) noexcept;

/// 32 lowercase hex digits.
std::string unique_id_hex(const dronecan::UniqueId& id);
/// Parses 32 hex digits (either case); nullopt for anything else.
std::optional<dronecan::UniqueId> parse_unique_id(std::string_view hex);

}  // namespace axisbench::rigbus
