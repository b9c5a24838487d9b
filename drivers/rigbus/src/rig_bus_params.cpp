#include "axisbench/rigbus/rig_bus_params.hpp"

#include <algorithm>
#include <stdexcept>
#include <string>

namespace axisbench::rigbus {
namespace {

struct Role {
  std::string name;
  std::uint8_t node_id;
  const std::optional<dronecan::UniqueId>* unique_id;
};

// The binding to blame in a conflict between role j and a later role (roles() lists the IMU
// first): the IMU's when it is role j, the ESCs' otherwise.
RoleBindingError::Field unique_id_field(std::size_t j) {
  return j == 0 ? RoleBindingError::Field::kImuUniqueId : RoleBindingError::Field::kEscUniqueIds;
}

std::vector<Role> roles(const RigBusParams& p) {
  std::vector<Role> out{{"the IMU", p.imu_node_id, &p.imu_unique_id}};
  for (int k = 0; k < p.esc_count; ++k) {
    const auto kk = static_cast<std::size_t>(k);
    out.push_back(
        {"ESC " + std::to_string(p.esc_indices[kk]), p.esc_node_ids[kk], &p.esc_unique_ids[kk]});
  }
  return out;
}

// The unique ID bound to `node_id` by any role there (roles sharing an ID share the binding).
const std::optional<dronecan::UniqueId>* binding_of(const std::vector<Role>& rs,
                                                    std::uint8_t node_id) {
  for (const Role& r : rs) {
    if (r.node_id == node_id && r.unique_id->has_value()) return r.unique_id;
  }
  return nullptr;
}

}  // namespace

std::string role_label(const RigBusParams& p, std::uint8_t node_id) {
  std::string label = node_id == p.imu_node_id ? "IMU" : "";
  bool esc = false;
  for (int k = 0; k < p.esc_count; ++k) {
    const auto kk = static_cast<std::size_t>(k);
    if (p.esc_node_ids[kk] != node_id) continue;
    label += esc ? ", " : (label.empty() ? "ESC " : ", ESC ");
    label += std::to_string(p.esc_indices[kk]);
    esc = true;
  }
  return label;
}

bool bound_by_unique_id(const RigBusParams& p, std::uint8_t node_id,
                        const dronecan::UniqueId& unique_id) noexcept {
  if (node_id == p.imu_node_id && p.imu_unique_id == unique_id) return true;
  for (int k = 0; k < p.esc_count; ++k) {
    const auto kk = static_cast<std::size_t>(k);
    if (p.esc_node_ids[kk] == node_id && p.esc_unique_ids[kk] == unique_id) return true;
  }
  return false;
}

std::string unique_id_hex(const dronecan::UniqueId& id) {
  constexpr char kHex[] = "0123456789abcdef";
  std::string s;
  s.reserve(32);
  for (std::uint8_t b : id) {
    s += kHex[b >> 4U];
    s += kHex[b & 0xFU];
  }
  return s;
}

std::optional<dronecan::UniqueId> parse_unique_id(std::string_view hex) {
  if (hex.size() != 32) return std::nullopt;
  const auto digit = [](char c) -> int {
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    return -1;
  };
  dronecan::UniqueId id{};
  for (std::size_t i = 0; i < id.size(); ++i) {
    const int hi = digit(hex[2 * i]);
    const int lo = digit(hex[2 * i + 1]);
    if (hi < 0 || lo < 0) return std::nullopt;
    id[i] = static_cast<std::uint8_t>(hi * 16 + lo);
  }
  return id;
}

std::bitset<128> static_role_ids(const RigBusParams& params) {
  const auto rs = roles(params);
  std::bitset<128> ids;
  for (const Role& r : rs) {
    if (binding_of(rs, r.node_id) == nullptr) ids.set(r.node_id & 0x7FU);
  }
  return ids;
}

namespace {

// No role has the bench's own node ID, and one node ID is bound to one unique ID only.
void check_node_id_bindings(const std::vector<Role>& rs, std::uint8_t bench_node_id) {
  for (std::size_t i = 0; i < rs.size(); ++i) {
    if (rs[i].node_id == bench_node_id) {
      throw RoleBindingError(
          i == 0 ? RoleBindingError::Field::kImuNodeId : RoleBindingError::Field::kEscNodeIds,
          rs[i].name + " has node ID " + std::to_string(rs[i].node_id) +
              ", the bench's own ID (can.bench_node_id)");
    }
    for (std::size_t j = 0; j < i; ++j) {
      if (rs[i].node_id != rs[j].node_id || !rs[i].unique_id->has_value() ||
          !rs[j].unique_id->has_value() || **rs[i].unique_id == **rs[j].unique_id) {
        continue;
      }
      throw RoleBindingError(unique_id_field(j),
                             "node ID " + std::to_string(rs[i].node_id) + " is bound to " +
                                 unique_id_hex(**rs[j].unique_id) + " for " + rs[j].name +
                                 " and to " + unique_id_hex(**rs[i].unique_id) + " for " +
                                 rs[i].name + ": one node ID can be one node only");
    }
  }
}

// One unique ID bound to two node IDs is two nodes claiming one identity.
void check_unique_id_bindings(const std::vector<Role>& rs) {
  for (std::size_t i = 0; i < rs.size(); ++i) {
    for (std::size_t j = 0; j < i; ++j) {
      if (rs[i].node_id != rs[j].node_id && rs[i].unique_id->has_value() &&
          rs[j].unique_id->has_value() && **rs[i].unique_id == **rs[j].unique_id) {
        throw RoleBindingError(unique_id_field(j),
                               "unique ID " + unique_id_hex(**rs[i].unique_id) +
                                   " is bound to node " + std::to_string(rs[j].node_id) + " for " +
                                   rs[j].name + " and to node " + std::to_string(rs[i].node_id) +
                                   " for " + rs[i].name);
      }
    }
  }
}

// The saved table's entries that still hold: not the bench's ID (refused), not replaced by a
// binding, not a statically configured role's ID (those go to `set_aside`).
std::vector<dronecan::AllocationEntry> saved_entries(
    const RigBusParams& params, const std::vector<Role>& rs,
    std::vector<dronecan::AllocationEntry>* set_aside) {
  const std::bitset<128> statics = static_role_ids(params);
  std::vector<dronecan::AllocationEntry> table;
  for (const dronecan::AllocationEntry& e : params.allocation_table) {
    if (e.node_id == params.bench_node_id) {
      throw RoleBindingError(RoleBindingError::Field::kAllocationTable,
                             "allocation table gives the bench's own node ID " +
                                 std::to_string(e.node_id) + " to " + unique_id_hex(e.unique_id) +
                                 "; remove that entry");
    }
    const bool bound_here = binding_of(rs, e.node_id) != nullptr;
    const bool uid_bound = std::any_of(rs.begin(), rs.end(), [&](const Role& r) {
      return r.unique_id->has_value() && **r.unique_id == e.unique_id;
    });
    if (bound_here || uid_bound) continue;  // replaced by the binding below
    if (statics.test(e.node_id & 0x7FU)) {
      if (set_aside != nullptr) set_aside->push_back(e);
      continue;
    }
    table.push_back(e);
  }
  return table;
}

}  // namespace

std::vector<dronecan::AllocationEntry> allocation_start_table(
    const RigBusParams& params, std::vector<dronecan::AllocationEntry>* set_aside) {
  const auto rs = roles(params);
  check_node_id_bindings(rs, params.bench_node_id);
  check_unique_id_bindings(rs);
  std::vector<dronecan::AllocationEntry> table = saved_entries(params, rs, set_aside);
  // Every role bound by unique ID, at its node ID, unless the saved table has that ID already.
  for (const Role& r : rs) {
    if (!r.unique_id->has_value()) continue;
    const bool present = std::any_of(table.begin(), table.end(),
                                     [&](const auto& e) { return e.node_id == r.node_id; });
    if (!present) table.push_back({**r.unique_id, r.node_id});
  }
  return table;
}

}  // namespace axisbench::rigbus
