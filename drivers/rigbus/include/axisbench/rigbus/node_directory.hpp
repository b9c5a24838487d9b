#pragma once
// What the bench knows of every other node on the rig's bus: a fixed registry per node ID
// (NodeStatus: health, mode, uptime, vendor status, last seen, restarts; GetNodeInfo: name,
// versions, unique ID; how the node got its ID), the bookkeeping of the GetNodeInfo requests
// the bench sends (each node is asked once, again after a restart, retries bounded), and a
// small ring of notable events (bad input, restarts, health changes) for the session's log.
//
// Pure: no I/O, no clock (every call takes now_us), no heap (std::array throughout). The
// BenchNode owns one and does the sending.

#include <array>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <string_view>

#include "axisbench/dronecan/protocol.hpp"
#include "axisbench/dronecan/service_calls.hpp"

namespace axisbench::rigbus {

/// How a node got its ID, as far as the bench can tell. A board keeps its ID until it reboots
/// and asks for one only at boot (AP_Periph can.cpp can_start()), so a command after the one
/// that allocated it meets it with its ID already: the bench tells from its table.
enum class NodeOrigin : std::uint8_t {
  kUnknown,             ///< Heard, its unique ID not known yet.
  kStatic,              ///< A role's configured ID, bound by node ID only.
  kAllocatedNow,        ///< The bench's allocator gave it in this command.
  kAllocatedEarlier,    ///< The bench's table (as loaded) gives its unique ID this ID.
  kAllocatedElsewhere,  ///< Not given by this bench: the board's own CAN_NODE, or another
                        ///< allocator (NodeRecord::allocator_node when heard granting it).
};
/// For people and session files alike: "unknown", "static", "allocated now", "allocated
/// earlier", "allocated elsewhere".
const char* to_string(NodeOrigin origin) noexcept;

/// One message type a node publishes, as heard (for `axisbench nodes`).
struct PublishedType {
  /// The rate is measured over windows of at least this long: the mean since the first message
  /// would count a node's catch-up burst after its allocation (AM32 sends the periods it
  /// missed, one per update) as its rate.
  static constexpr std::uint64_t kWindowUs = 2'000'000;
  std::uint16_t data_type_id = 0;
  std::uint64_t count = 0;
  std::uint64_t first_us = 0, last_us = 0;
  std::uint64_t window_first_us = 0;  ///< the current window's first message
  std::uint64_t window_count = 0;     ///< messages in the current window, its first included
  double window_rate_hz = 0.0;        ///< the last complete window's rate; 0 before one

  /// The last complete window's rate, or before one the mean over the messages heard
  /// ((count - 1) / (last - first); 0 below two messages).
  double rate_hz() const noexcept {
    if (window_rate_hz > 0.0) return window_rate_hz;
    return count > 1 && last_us > first_us
               ? static_cast<double>(count - 1) * 1e6 / static_cast<double>(last_us - first_us)
               : 0.0;
  }
};

struct NodeRecord {
  /// A universal AP_Periph board sends about ten types out of the box.
  static constexpr std::size_t kMaxPublished = 16;
  bool seen = false;  ///< At least one NodeStatus (or an allocation) from this ID.
  bool status_seen = false;
  NodeOrigin origin = NodeOrigin::kUnknown;
  std::uint8_t allocator_node = 0;  ///< kAllocatedElsewhere: the allocator heard granting it
  dronecan::NodeStatus status{};    ///< The last NodeStatus.
  std::uint64_t first_seen_us = 0;
  std::uint64_t last_seen_us = 0;  ///< Last NodeStatus.
  std::uint64_t status_count = 0;
  std::uint32_t restarts = 0;  ///< Times the uptime went back.
  std::uint64_t last_restart_us = 0;
  std::uint64_t last_allocated_us = 0;  ///< When the allocator last gave it this ID, 0: never
  // From GetNodeInfo (or, for the unique ID, from the allocation exchange).
  bool info_known = false;
  bool info_given_up = false;  ///< Every attempt went unanswered.
  bool unique_id_known = false;
  dronecan::UniqueId unique_id{};
  dronecan::SoftwareVersion software_version{};
  std::uint8_t hardware_major = 0, hardware_minor = 0;
  std::array<char, dronecan::GetNodeInfoResponse::kMaxName> name{};
  std::uint8_t name_count = 0;
  std::uint8_t info_attempts = 0;
  std::uint64_t next_info_us = 0;  ///< When the next GetNodeInfo may be sent.
  /// The message types heard from the node, in the order first heard (the first
  /// kMaxPublished; later ones are counted in published_dropped).
  std::array<PublishedType, kMaxPublished> published{};
  std::uint8_t published_count = 0;
  std::uint64_t published_dropped = 0;

  std::string_view name_view() const noexcept { return {name.data(), name_count}; }
};

/// Where GetNodeInfo stands with the node: "known" (answered), "unanswered" (every attempt
/// went unanswered), "pending"; the one text for `axisbench nodes` and session.json alike.
const char* info_state(const NodeRecord& r) noexcept;

enum class NodeEventKind : std::uint8_t {
  kNewNode,            ///< First NodeStatus from an ID.
  kRestart,            ///< Uptime went back.
  kHealthChanged,      ///< Health differs from the last NodeStatus.
  kInfoKnown,          ///< GetNodeInfo answered.
  kInfoGivenUp,        ///< GetNodeInfo unanswered kMaxInfoAttempts times.
  kAllocated,          ///< The allocator gave `node_id` to `unique_id`.
  kAllocationRefused,  ///< A conflict (AllocationServer::last_conflict()).
  kUniqueIdChanged,    ///< An Allocation of another unique ID arrived mid-exchange.
  kOwnIdClaimed,       ///< A frame from the bench's own node ID.
  kWrongResponder,     ///< A service response that matched no call (see `detail`).
  kServiceUnknown,     ///< A service frame to us of a type the bench does not serve.
  kServiceNotForUs,    ///< A service frame addressed to another node.
};
const char* to_string(NodeEventKind kind) noexcept;

struct NodeEvent {
  NodeEventKind kind = NodeEventKind::kNewNode;
  std::uint64_t t_us = 0;
  std::uint8_t node_id = 0;
  std::uint16_t detail = 0;        ///< Health (kHealthChanged), service id (service events),
                                   ///< dronecan::ResponseMatch (kWrongResponder).
  dronecan::UniqueId unique_id{};  ///< kAllocated, kAllocationRefused, kUniqueIdChanged.
};

class NodeDirectory {
 public:
  static constexpr std::uint8_t kMaxInfoAttempts = 3;
  static constexpr std::uint64_t kInfoTimeoutUs = dronecan::ServiceCallTable::kDefaultTimeoutUs;
  static constexpr std::size_t kEventCapacity = 64;

  /// A NodeStatus from `node_id` at `now_us`. Returns true when the uptime went back (a restart),
  /// which also makes the node's info be asked again. O(1).
  bool on_node_status(std::uint8_t node_id, const dronecan::NodeStatus& status,
                      std::uint64_t now_us) noexcept;
  /// A broadcast message of `data_type_id` from `node_id` (any type, known or not). O(8).
  void on_message(std::uint8_t node_id, std::uint16_t data_type_id, std::uint64_t now_us) noexcept;
  /// The allocator granted `node_id` to `unique_id` (`from_table`: the ID was in the table).
  void on_allocated(std::uint8_t node_id, const dronecan::UniqueId& unique_id, bool from_table,
                    std::uint64_t now_us) noexcept;
  /// How `node_id` got its ID (the BenchNode tells, from its table and config).
  void set_origin(std::uint8_t node_id, NodeOrigin origin,
                  std::uint8_t allocator_node = 0) noexcept;
  /// A GetNodeInfo response from `node_id` (already matched to our call).
  void on_node_info(std::uint8_t node_id, const dronecan::GetNodeInfoResponse& info,
                    std::uint64_t now_us) noexcept;
  /// A GetNodeInfo call to `node_id` went unanswered: retry later, or give up after
  /// kMaxInfoAttempts.
  void on_info_timeout(std::uint8_t node_id, std::uint64_t now_us) noexcept;

  /// The next node (lowest ID) whose info should be requested now, if any; `pending` says
  /// whether a call to a node is already in flight. The caller sends the request and calls
  /// info_requested(). O(128).
  template <class Pending>
  std::optional<std::uint8_t> next_info_request(std::uint64_t now_us, Pending&& pending) const {
    for (std::size_t id = 1; id < nodes_.size(); ++id) {
      const NodeRecord& r = nodes_[id];
      if (!r.status_seen || r.info_known || r.info_given_up || r.next_info_us > now_us) continue;
      const auto node = static_cast<std::uint8_t>(id);
      if (!pending(node)) return node;
    }
    return std::nullopt;
  }
  void info_requested(std::uint8_t node_id, std::uint64_t now_us) noexcept;

  /// Whether every node heard on the bus is known (its GetNodeInfo answered) or given up on:
  /// pydronecan's allocator answers no allocation request before that ("wait for discovery"),
  /// so an allocation never races a node whose unique ID is not yet known. Bounded: each node
  /// is asked at most kMaxInfoAttempts times, kInfoTimeoutUs apart.
  bool discovery_complete() const noexcept;

  const NodeRecord& node(std::uint8_t node_id) const noexcept { return nodes_[node_id & 0x7FU]; }
  std::size_t nodes_seen() const noexcept;

  /// Appends an event (the oldest is overwritten when full; overwritten ones are counted).
  void push_event(const NodeEvent& event) noexcept;
  /// Calls `sink(const NodeEvent&)` for each event since the last call, oldest first, and
  /// forgets them. O(events).
  template <class Sink>
  void drain_events(Sink&& sink) {
    while (event_count_ > 0) {
      sink(static_cast<const NodeEvent&>(events_[event_head_]));
      event_head_ = (event_head_ + 1) % kEventCapacity;
      --event_count_;
    }
  }
  std::uint64_t events_lost() const noexcept { return events_lost_; }

 private:
  NodeRecord& mark_seen(std::uint8_t node_id, std::uint64_t now_us) noexcept;

  std::array<NodeRecord, 128> nodes_{};
  std::array<NodeEvent, kEventCapacity> events_{};
  std::size_t event_head_ = 0;
  std::size_t event_count_ = 0;
  std::uint64_t events_lost_ = 0;
};

}  // namespace axisbench::rigbus
