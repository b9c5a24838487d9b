#include "axisbench/rigbus/role_map.hpp"

#include <fmt/format.h>

namespace axisbench::rigbus {
namespace {

bool live(const NodeRecord& r, std::uint64_t now_us) noexcept {
  return r.status_seen && (now_us <= r.last_seen_us || now_us - r.last_seen_us <= kNodeOfflineUs);
}

bool reports(const NodeRecord& r, const dronecan::UniqueId& id) noexcept {
  return r.unique_id_known && r.unique_id == id;
}

}  // namespace

const char* to_string(RoleProblem problem) noexcept {
  switch (problem) {
    case RoleProblem::kNone:
      return "none";
    case RoleProblem::kDuplicateUniqueId:
      return "duplicate_unique_id";
    case RoleProblem::kPreferredIdTaken:
      return "preferred_id_taken";
  }
  return "?";
}

RoleMap::RoleMap(const RigBusParams& configured) {
  roles_[0].name = "IMU";
  roles_[0].preferred_id = configured.imu_node_id;
  roles_[0].unique_id = configured.imu_unique_id;
  count_ = 1;
  for (int k = 0; k < configured.esc_count && k < devices::kMaxMotors; ++k) {
    const auto kk = static_cast<std::size_t>(k);
    RoleSlot& r = roles_[count_++];
    r.name = "ESC " + std::to_string(configured.esc_indices[kk]);
    r.preferred_id = configured.esc_node_ids[kk];
    r.unique_id = configured.esc_unique_ids[kk];
  }
  for (std::size_t i = 0; i < count_; ++i) {
    roles_[i].node_id = roles_[i].preferred_id;
    roles_[i].identity_confirmed = !roles_[i].unique_id.has_value();
  }
}

bool RoleMap::resolve(const NodeDirectory& dir, std::uint64_t now_us) noexcept {
  bool changed = false;
  for (std::size_t i = 0; i < count_; ++i) {
    RoleSlot& role = roles_[i];
    if (!role.unique_id) continue;
    const dronecan::UniqueId& uid = *role.unique_id;
    // The live nodes that report the role's unique ID, less those superseded: silent since
    // before another of them was first heard (the board rebooted and came back elsewhere).
    std::array<std::uint8_t, 128> found{};
    std::size_t n = 0;
    for (unsigned id = 1; id < 128; ++id) {
      const NodeRecord& r = dir.node(static_cast<std::uint8_t>(id));
      if (live(r, now_us) && reports(r, uid)) found[n++] = static_cast<std::uint8_t>(id);
    }
    std::array<std::uint8_t, 2> kept{};
    std::size_t k = 0;
    for (std::size_t a = 0; a < n; ++a) {
      const NodeRecord& ra = dir.node(found[a]);
      bool superseded = false;
      for (std::size_t b = 0; b < n && !superseded; ++b) {
        superseded = b != a && dir.node(found[b]).first_seen_us > ra.last_seen_us;
      }
      if (!superseded && k < kept.size()) kept[k++] = found[a];
    }
    const std::uint8_t before = role.node_id;
    role.problem = RoleProblem::kNone;
    role.other_node = 0;
    if (k >= 2) {
      // Keep the role where it was: nothing it receives can be trusted to be its board.
      role.problem = RoleProblem::kDuplicateUniqueId;
      role.node_id = kept[0] == before ? kept[0] : (kept[1] == before ? kept[1] : kept[0]);
      role.other_node = kept[0] == role.node_id ? kept[1] : kept[0];
    } else {
      role.node_id = k == 1 ? kept[0] : role.preferred_id;
    }
    const NodeRecord& preferred = dir.node(role.preferred_id);
    if (role.problem == RoleProblem::kNone && live(preferred, now_us) &&
        preferred.unique_id_known && preferred.unique_id != uid) {
      role.problem = RoleProblem::kPreferredIdTaken;
      role.other_node = role.preferred_id;
      role.other_unique_id = preferred.unique_id;
      if (k == 0) role.node_id = role.preferred_id;
    }
    role.identity_confirmed = reports(dir.node(role.node_id), uid);
    if (role.node_id != before) changed = true;
  }
  if (changed) ++generation_;
  return changed;
}

void RoleMap::apply(RigBusParams& effective) const noexcept {
  effective.imu_node_id = roles_[0].node_id;
  for (std::size_t i = 1; i < count_; ++i) effective.esc_node_ids[i - 1] = roles_[i].node_id;
}

std::string roles_of_board(std::span<const RoleSlot> roles, const dronecan::UniqueId& unique_id) {
  std::string label;
  bool esc = false;
  for (const RoleSlot& r : roles) {
    if (r.unique_id != unique_id) continue;
    if (r.name == "IMU") {
      label = label.empty() ? "IMU" : "IMU, " + label;
      continue;
    }
    // "ESC 0, 1": one board driving several ESC indices.
    label += esc ? ", " + r.name.substr(4) : (label.empty() ? "" : ", ") + r.name;
    esc = true;
  }
  return label;
}

std::string moved_role_note(const RoleSlot& role, const std::string& label) {
  return fmt::format(
      "{} board {} is node {}, not the preferred {}: it takes {} at its next boot, or now with "
      "`axisbench nodes --rebind`",
      label, role.unique_id ? unique_id_hex(*role.unique_id) : "?", role.node_id, role.preferred_id,
      role.preferred_id);
}

std::string role_problem_text(const RoleSlot& role, const NodeDirectory& dir) {
  const std::string uid = role.unique_id ? unique_id_hex(*role.unique_id) : "?";
  const auto name_of = [&](std::uint8_t id) {
    const NodeRecord& r = dir.node(id);
    return r.info_known ? fmt::format(" '{}'", r.name_view()) : std::string();
  };
  switch (role.problem) {
    case RoleProblem::kNone:
      return {};
    case RoleProblem::kDuplicateUniqueId:
      return fmt::format(
          "{}: nodes {}{} and {}{} both report its bound unique ID {}: two boards with one "
          "identity (the role cannot tell which is its board; power one off or change its ID)",
          role.name, role.node_id, name_of(role.node_id), role.other_node, name_of(role.other_node),
          uid);
    case RoleProblem::kPreferredIdTaken:
      return fmt::format(
          "{}: its node ID {} is held by another board{}, unique ID {}, while the {} is bound to "
          "{}{}: give one of them another ID (can.{} or the other board's CAN_NODE)",
          role.name, role.other_node, name_of(role.other_node), unique_id_hex(role.other_unique_id),
          role.name, uid,
          role.node_id != role.preferred_id && role.node_id != 0
              ? fmt::format(" (now node {})", role.node_id)
              : std::string(" (not heard)"),
          role.name == "IMU" ? "imu_node_id" : "esc_node_ids");
  }
  return {};
}

}  // namespace axisbench::rigbus
