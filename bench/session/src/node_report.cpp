#include "axisbench/session/node_report.hpp"

#include <string>

#include "axisbench/dronecan/messages.hpp"

namespace axisbench::bench {
namespace {

std::string role_of(const rigbus::RigBusParams& p, std::uint8_t node_id) {
  if (node_id == p.bench_node_id) return "bench";
  std::string role = node_id == p.imu_node_id ? "imu" : "";
  for (int k = 0; k < p.esc_count; ++k) {
    if (p.esc_node_ids[static_cast<std::size_t>(k)] != node_id) continue;
    role += (role.empty() ? "esc " : ", esc ") +
            std::to_string(p.esc_indices[static_cast<std::size_t>(k)]);
  }
  return role;
}

// One node seen on the bus: its ID and how it got it, its role, what GetNodeInfo and NodeStatus
// said of it.
nlohmann::json node_json(const rigbus::RigBusParams& p, unsigned id, const rigbus::NodeRecord& r) {
  const std::string role = role_of(p, static_cast<std::uint8_t>(id));
  return {
      {"node_id", id},
      {"origin", rigbus::to_string(r.origin)},
      {"allocated_by", r.allocator_node != 0 ? nlohmann::json(r.allocator_node) : nullptr},
      {"role", role.empty() ? nlohmann::json(nullptr) : nlohmann::json(role)},
      {"name", r.info_known ? nlohmann::json(std::string(r.name_view())) : nullptr},
      {"software_version", r.info_known
                               ? nlohmann::json(std::to_string(r.software_version.major) + "." +
                                                std::to_string(r.software_version.minor))
                               : nullptr},
      {"hardware_version", r.info_known ? nlohmann::json(std::to_string(r.hardware_major) + "." +
                                                         std::to_string(r.hardware_minor))
                                        : nullptr},
      {"unique_id",
       r.unique_id_known ? nlohmann::json(rigbus::unique_id_hex(r.unique_id)) : nullptr},
      {"health", r.status_seen ? nlohmann::json(dronecan::health_name(r.status.health)) : nullptr},
      {"mode", r.status.mode},
      {"uptime_s", r.status.uptime_sec},
      {"vendor_status", r.status.vendor_specific_status_code},
      {"node_status_count", r.status_count},
      {"restarts", r.restarts},
      {"info", rigbus::info_state(r)},
  };
}

// The bench node's allocator, service and discovery counters.
nlohmann::json node_counters_json(const rigbus::BenchNode& node) {
  const auto& p = node.params();
  const auto& dir = node.directory();
  const auto& c = node.counters();
  const auto& a = node.allocator().counters();
  const auto& s = node.service_calls();
  const auto& rx = node.rx_counters();
  return {
      {"allocator", p.allocator},
      {"allocation_requests", c.allocation_requests},
      {"allocation_held", c.allocation_held},
      {"allocation_ignored", c.allocation_ignored},
      {"allocations", c.allocations},
      {"allocation_table_entries", node.allocator().table().size()},
      {"allocation_new_entries", a.new_entries},
      {"allocation_query_timeouts", a.query_timeouts},
      {"allocation_unique_id_changed", a.unique_id_changed},
      {"allocation_out_of_sequence", a.out_of_sequence},
      {"allocation_conflicts", a.conflicts},
      {"allocation_no_free_id", a.no_free_id},
      {"other_allocator", a.other_allocator},
      {"service_requests_sent", s.requests},
      {"service_answered", s.answered},
      {"service_unanswered", s.unanswered},
      {"service_wrong_node", s.wrong_node},
      {"service_wrong_transfer_id", s.wrong_transfer_id},
      {"service_unsolicited", s.unsolicited},
      {"service_requests_received", rx.service_requests},
      {"node_info_served", c.node_info_served},
      {"requests_unserved", c.requests_unserved},
      {"service_unknown_type", rx.unknown_service},
      {"service_not_for_us", rx.other_destination},
      {"own_id_claims", c.own_id_claims},
      {"foreign_messages", c.foreign_messages},
      {"service_tx_failures", c.service_tx_failures},
      {"restarts_seen", c.restarts_seen},
      {"node_info_after_allocation", c.node_info_after_allocation},
      {"role_moves", c.role_moves},
      {"events_lost", dir.events_lost()},
      {"discovery_complete_s",
       node.last_discovery_us() > 0
           ? nlohmann::json(static_cast<double>(node.last_discovery_us()) * 1e-6)
           : nullptr},
  };
}

}  // namespace

nlohmann::json dronecan_json(const rigbus::BenchNode& node) {
  const auto& dir = node.directory();
  nlohmann::json nodes = nlohmann::json::array();
  for (unsigned id = 1; id < 128; ++id) {
    const auto& r = dir.node(static_cast<std::uint8_t>(id));
    if (r.seen) nodes.push_back(node_json(node.params(), id, r));
  }
  nlohmann::json roles = nlohmann::json::array();
  for (const rigbus::RoleSlot& r : node.roles().roles()) {
    roles.push_back(
        {{"role", r.name},
         {"preferred_node_id", r.preferred_id},
         {"node_id", r.node_id},
         {"unique_id", r.unique_id ? nlohmann::json(rigbus::unique_id_hex(*r.unique_id)) : nullptr},
         {"identity_confirmed", r.identity_confirmed},
         {"problem", rigbus::to_string(r.problem)}});
  }
  return {{"nodes", nodes}, {"counters", node_counters_json(node)}, {"roles", roles}};
}

}  // namespace axisbench::bench
