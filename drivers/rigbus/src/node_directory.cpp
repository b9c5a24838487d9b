#include "axisbench/rigbus/node_directory.hpp"

#include <algorithm>

namespace axisbench::rigbus {

const char* to_string(NodeOrigin origin) noexcept {
  switch (origin) {
    case NodeOrigin::kUnknown:
      return "unknown";
    case NodeOrigin::kStatic:
      return "static";
    case NodeOrigin::kAllocatedNow:
      return "allocated now";
    case NodeOrigin::kAllocatedEarlier:
      return "allocated earlier";
    case NodeOrigin::kAllocatedElsewhere:
      return "allocated elsewhere";
  }
  return "?";
}

const char* to_string(NodeEventKind kind) noexcept {
  switch (kind) {
    case NodeEventKind::kNewNode:
      return "new_node";
    case NodeEventKind::kRestart:
      return "restart";
    case NodeEventKind::kHealthChanged:
      return "health_changed";
    case NodeEventKind::kInfoKnown:
      return "info_known";
    case NodeEventKind::kInfoGivenUp:
      return "info_given_up";
    case NodeEventKind::kAllocated:
      return "allocated";
    case NodeEventKind::kAllocationRefused:
      return "allocation_refused";
    case NodeEventKind::kUniqueIdChanged:
      return "unique_id_changed";
    case NodeEventKind::kOwnIdClaimed:
      return "own_id_claimed";
    case NodeEventKind::kWrongResponder:
      return "wrong_responder";
    case NodeEventKind::kServiceUnknown:
      return "service_unknown";
    case NodeEventKind::kServiceNotForUs:
      return "service_not_for_us";
  }
  return "?";
}

const char* info_state(const NodeRecord& r) noexcept {
  if (r.info_known) return "known";
  return r.info_given_up ? "unanswered" : "pending";
}

NodeRecord& NodeDirectory::mark_seen(std::uint8_t node_id, std::uint64_t now_us) noexcept {
  NodeRecord& r = nodes_[node_id & 0x7FU];
  if (!r.seen) {
    r.seen = true;
    r.first_seen_us = now_us;
  }
  return r;
}

namespace {
// See on_message(): longer than a catch-up burst (tens of messages, 1 ms apart).
constexpr std::uint64_t kRateSkipUs = 500'000;
}  // namespace

void NodeDirectory::on_message(std::uint8_t node_id, std::uint16_t data_type_id,
                               std::uint64_t now_us) noexcept {
  NodeRecord& r = nodes_[node_id & 0x7FU];
  for (std::size_t i = 0; i < r.published_count; ++i) {
    PublishedType& p = r.published[i];
    if (p.data_type_id != data_type_id) continue;
    ++p.count;
    p.last_us = now_us;
    if (p.window_count == 0) {
      // The first window opens kRateSkipUs after the first message: a node just allocated
      // first sends the periods it missed, one per update (AM32), a burst no window may hold.
      if (now_us - p.first_us >= kRateSkipUs) {
        p.window_first_us = now_us;
        p.window_count = 1;
      }
      return;
    }
    ++p.window_count;
    if (now_us - p.window_first_us >= PublishedType::kWindowUs) {
      p.window_rate_hz = static_cast<double>(p.window_count - 1) * 1e6 /
                         static_cast<double>(now_us - p.window_first_us);
      p.window_first_us = now_us;
      p.window_count = 1;
    }
    return;
  }
  if (r.published_count == r.published.size()) {
    ++r.published_dropped;
    return;
  }
  PublishedType& p = r.published[r.published_count++];
  p = PublishedType{};
  p.data_type_id = data_type_id;
  p.count = 1;
  p.first_us = p.last_us = now_us;
}

bool NodeDirectory::on_node_status(std::uint8_t node_id, const dronecan::NodeStatus& status,
                                   std::uint64_t now_us) noexcept {
  NodeRecord& r = mark_seen(node_id, now_us);
  bool restarted = false;
  if (!r.status_seen) {
    push_event({NodeEventKind::kNewNode, now_us, node_id, status.health, {}});
  } else {
    if (status.uptime_sec < r.status.uptime_sec) {
      restarted = true;
      ++r.restarts;
      r.last_restart_us = now_us;
      // A restarted node may come back with other firmware: ask again, from the first attempt.
      r.info_known = false;
      r.info_given_up = false;
      r.info_attempts = 0;
      r.next_info_us = now_us;
      push_event({NodeEventKind::kRestart, now_us, node_id, status.health, {}});
    }
    if (status.health != r.status.health) {
      push_event({NodeEventKind::kHealthChanged, now_us, node_id, status.health, {}});
    }
  }
  r.status_seen = true;
  r.status = status;
  r.last_seen_us = now_us;
  ++r.status_count;
  return restarted;
}

void NodeDirectory::on_allocated(std::uint8_t node_id, const dronecan::UniqueId& unique_id,
                                 bool from_table, std::uint64_t now_us) noexcept {
  NodeRecord& r = mark_seen(node_id, now_us);
  r.origin = NodeOrigin::kAllocatedNow;
  r.last_allocated_us = now_us;
  r.unique_id = unique_id;
  r.unique_id_known = true;
  push_event({NodeEventKind::kAllocated, now_us, node_id,
              static_cast<std::uint16_t>(from_table ? 1 : 0), unique_id});
}

void NodeDirectory::set_origin(std::uint8_t node_id, NodeOrigin origin,
                               std::uint8_t allocator_node) noexcept {
  NodeRecord& r = nodes_[node_id & 0x7FU];
  r.origin = origin;
  r.allocator_node = allocator_node;
}

void NodeDirectory::on_node_info(std::uint8_t node_id, const dronecan::GetNodeInfoResponse& info,
                                 std::uint64_t now_us) noexcept {
  NodeRecord& r = mark_seen(node_id, now_us);
  r.info_known = true;
  r.info_given_up = false;
  r.unique_id = info.hardware_version.unique_id;
  r.unique_id_known = true;
  r.software_version = info.software_version;
  r.hardware_major = info.hardware_version.major;
  r.hardware_minor = info.hardware_version.minor;
  r.name_count = std::min<std::uint8_t>(info.name_count, static_cast<std::uint8_t>(r.name.size()));
  std::copy_n(info.name.begin(), r.name_count, r.name.begin());
  push_event({NodeEventKind::kInfoKnown, now_us, node_id, 0, r.unique_id});
}

void NodeDirectory::on_info_timeout(std::uint8_t node_id, std::uint64_t now_us) noexcept {
  NodeRecord& r = nodes_[node_id & 0x7FU];
  if (r.info_known) return;
  if (r.info_attempts >= kMaxInfoAttempts) {
    r.info_given_up = true;
    push_event({NodeEventKind::kInfoGivenUp, now_us, node_id, r.info_attempts, {}});
  }
  // Else the retry waits for next_info_us, which info_requested() set to this call's deadline.
}

void NodeDirectory::info_requested(std::uint8_t node_id, std::uint64_t now_us) noexcept {
  NodeRecord& r = nodes_[node_id & 0x7FU];
  ++r.info_attempts;
  // Not before this call's timeout: the ServiceCallTable's expiry brings it forward again.
  r.next_info_us = now_us + kInfoTimeoutUs;
}

bool NodeDirectory::discovery_complete() const noexcept {
  return std::none_of(nodes_.begin(), nodes_.end(), [](const NodeRecord& r) {
    return r.status_seen && !r.info_known && !r.info_given_up;
  });
}

std::size_t NodeDirectory::nodes_seen() const noexcept {
  return static_cast<std::size_t>(
      std::count_if(nodes_.begin(), nodes_.end(), [](const NodeRecord& r) { return r.seen; }));
}

void NodeDirectory::push_event(const NodeEvent& event) noexcept {
  if (event_count_ == kEventCapacity) {
    event_head_ = (event_head_ + 1) % kEventCapacity;
    --event_count_;
    ++events_lost_;
  }
  events_[(event_head_ + event_count_) % kEventCapacity] = event;
  ++event_count_;
}

}  // namespace axisbench::rigbus
