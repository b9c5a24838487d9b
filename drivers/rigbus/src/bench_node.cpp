#include "axisbench/rigbus/bench_node.hpp"

#include <algorithm>
#include <cmath>

#include "axisbench/dronecan/protocol.hpp"

namespace axisbench::rigbus {
devices::ImuSample to_imu_sample(const dronecan::RawImu& msg, std::uint64_t receive_us) {
  devices::ImuSample s;
  s.t_us = receive_us;
  // 0 from AP_Periph (it never fills the field): the link then times the sample on receipt.
  s.sensor_us = msg.timestamp_us;
  s.integration_interval_s = msg.integration_interval;
  for (std::size_t i = 0; i < 3; ++i) {
    s.rate_rad_s[i] = msg.rate_gyro_latest[i];
    s.rate_integral_rad[i] = msg.rate_gyro_integral[i];
    s.accel_mps2[i] = msg.accelerometer_latest[i];
  }
  return s;
}

namespace {

// What the node reassembles: its own types, the protocol's, and the ones a rig's boards send
// that it only names (so `nodes` lists them by name and their transfers are CRC-checked, not
// counted as unknown).
std::array<dronecan::DataType, 17> node_data_types(const dronecan::MessageIds& ids) {
  std::array<dronecan::DataType, 17> types{};
  const auto bench = dronecan::bench_data_types(ids);
  const auto protocol = dronecan::protocol_data_types();
  const auto named = dronecan::named_data_types();
  auto at = std::copy(bench.begin(), bench.end(), types.begin());
  at = std::copy(protocol.begin(), protocol.end(), at);
  std::copy(named.begin(), named.end(), at);
  return types;
}

dronecan::ReassemblerConfig node_rx_config(const RigBusParams& params) {
  dronecan::ReassemblerConfig c;
  c.local_node = params.bench_node_id;
  return c;
}

dronecan::AllocationServerConfig allocator_config(const RigBusParams& params) {
  dronecan::AllocationServerConfig c;
  c.own_node_id = params.bench_node_id;
  c.static_nodes = static_role_ids(params);
  return c;
}

dronecan::UniqueId unique_id_of(const dronecan::Allocation& a) {
  dronecan::UniqueId id{};
  std::copy_n(a.unique_id.begin(), std::min<std::size_t>(a.unique_id_count, id.size()), id.begin());
  return id;
}

// The allocator listens kListenBeforeAllocatingUs first (bench_node.hpp). The hold then lasts
// while a node heard is not yet known (its GetNodeInfo unanswered), at most
// NodeDirectory::kMaxInfoAttempts timeouts per node (pydronecan's allocator waits for discovery
// the same way, unbounded). The allocatee's requests are simply dropped meanwhile: it repeats
// them every 0.6..1 s.

// The tag of the operator's call in the ServiceCallTable: the discovery's GetNodeInfo calls are
// tagged with their node ID (0..127).
constexpr std::uint32_t kOperatorCallTag = 0x10000;

}  // namespace

BenchNode::BenchNode(const RigBusParams& params, transport::Transport& bus, devices::ImuLink& imu)
    : configured_(params),
      params_(params),
      roles_(params),
      bus_(bus),
      imu_(imu),
      types_(node_data_types(params.ids)),
      reassembler_(types_, node_rx_config(params)),
      allocator_(allocator_config(params), allocation_start_table(params, &set_aside_)),
      transmitter_(params.bench_node_id) {
  static_ids_ = static_role_ids(params);
  granted_ = params.allocation_table;
  granted_.reserve(dronecan::kMaxNodeId + 1U);  // record_grant() never allocates
}

std::size_t BenchNode::poll(std::uint64_t now_us) {
  if (!polled_) {
    polled_ = true;
    first_poll_us_ = now_us;
  }
  auto& frames = rx_frames_;
  std::size_t total = 0;
  for (;;) {
    const std::size_t n = bus_.receive(frames);
    for (std::size_t i = 0; i < n; ++i) {
      if (tap_ != nullptr) tap_->on_frame(frames[i], false);
      const auto result = reassembler_.push(frames[i]);
      if (result.status == dronecan::RxStatus::kTransfer) {
        handle(result.transfer, now_us);
      } else if (result.status == dronecan::RxStatus::kRejected) {
        note_rejected(frames[i], result.reject);
      }
    }
    total += n;
    if (n < frames.size()) break;
  }
  reassembler_.expire(now_us);
  calls_.expire(now_us, [&](const dronecan::PendingCall& c) {
    if (c.tag == kOperatorCallTag) {
      call_state_ = CallState::kTimedOut;
      ++counters_.calls_unanswered;
      return;
    }
    directory_.on_info_timeout(c.server_node, now_us);
    if (directory_.node(c.server_node).info_given_up) last_discovery_us_ = now_us;
  });
  ask_node_info(now_us);
  follow_roles(now_us);
  return total;
}

namespace {
// How often the roles are checked between the events that move them (a node known, allocated,
// restarted): often enough that a node gone silent is let go within a step or two of its
// offline timeout.
constexpr std::uint64_t kRoleCheckUs = 200'000;
// An AP_Periph board answers an Allocation message at once; a response this much later is not
// taken for its answer.
constexpr std::uint64_t kAllocationAnswerUs = 1'000'000;
}  // namespace

void BenchNode::follow_roles(std::uint64_t now_us) {
  if (roles_held_ || (!roles_dirty_ && now_us < next_role_check_us_)) return;
  roles_dirty_ = false;
  next_role_check_us_ = now_us + kRoleCheckUs;
  if (!roles_.resolve(directory_, now_us)) return;
  const std::uint8_t imu_before = params_.imu_node_id;
  const auto esc_before = params_.esc_node_ids;
  roles_.apply(params_);
  ++counters_.role_moves;
  // What was measured of the old node is not the new one's.
  if (params_.imu_node_id != imu_before) {
    imu_rate_ = RateMeter{};
    imu_node_ = RateMeter{};
  }
  for (std::size_t k = 0; k < esc_before.size(); ++k) {
    if (params_.esc_node_ids[k] == esc_before[k]) continue;
    escs_[k] = EscTelemetry{};
    esc_nodes_[k] = RateMeter{};
  }
}

void BenchNode::classify_origin(std::uint8_t id) {
  const NodeRecord& r = directory_.node(id);
  if (r.origin == NodeOrigin::kAllocatedNow) return;
  NodeOrigin origin = NodeOrigin::kUnknown;
  if (static_ids_.test(id & 0x7FU)) {
    origin = NodeOrigin::kStatic;
  } else if (r.unique_id_known) {
    const auto& loaded = configured_.allocation_table;
    const bool earlier = std::any_of(loaded.begin(), loaded.end(), [&](const auto& e) {
      return e.node_id == id && e.unique_id == r.unique_id;
    });
    origin = earlier ? NodeOrigin::kAllocatedEarlier : NodeOrigin::kAllocatedElsewhere;
  }
  directory_.set_origin(id, origin,
                        origin == NodeOrigin::kAllocatedElsewhere ? granted_by_[id & 0x7FU] : 0);
}

void BenchNode::record_grant(const dronecan::UniqueId& uid, std::uint8_t node_id) {
  const dronecan::AllocationEntry entry{uid, node_id};
  if (std::find(granted_.begin(), granted_.end(), entry) != granted_.end()) return;
  std::erase_if(granted_, [&](const dronecan::AllocationEntry& e) {
    return e.unique_id == uid || e.node_id == node_id;
  });
  granted_.push_back(entry);
  ++granted_generation_;
}

void BenchNode::note_allocation(std::uint8_t source, std::uint8_t transfer_id, std::uint64_t t_us) {
  allocations_seen_[allocations_seen_next_] = {source, transfer_id, t_us, true};
  allocations_seen_next_ = (allocations_seen_next_ + 1) % allocations_seen_.size();
}

bool BenchNode::answers_allocation(std::uint8_t destination, std::uint8_t transfer_id,
                                   std::uint64_t t_us) const {
  return std::any_of(allocations_seen_.begin(), allocations_seen_.end(), [&](const auto& a) {
    return a.seen && a.source == destination && a.transfer_id == transfer_id &&
           t_us + kAllocationAnswerUs >= a.t_us && t_us <= a.t_us + kAllocationAnswerUs;
  });
}

void BenchNode::note_rejected(const can::CanFrame& frame, dronecan::RxReject reason) {
  if (reason != dronecan::RxReject::kUnknownService &&
      reason != dronecan::RxReject::kOtherDestination &&
      reason != dronecan::RxReject::kUnknownDataType) {
    return;
  }
  // One event per transfer (its first frame), not per frame; the Reassembler counts frames.
  if (frame.dlc == 0) return;
  const auto tail = dronecan::parse_tail_byte(frame.data[frame.dlc - 1U]);
  if (!tail.start_of_transfer) return;
  const auto f = dronecan::parse_can_id(frame.id);
  if (reason == dronecan::RxReject::kUnknownDataType) {
    // A message the bench does not decode is still what the node publishes (`nodes`).
    if (f.kind == dronecan::TransferKind::kMessage) {
      directory_.on_message(f.source_node, f.data_type_id, frame.timestamp_us);
    }
    return;
  }
  if (f.kind == dronecan::TransferKind::kServiceResponse &&
      f.data_type_id == dronecan::GetNodeInfoRequest::kType.id &&
      answers_allocation(f.destination_node, tail.transfer_id, frame.timestamp_us)) {
    ++counters_.node_info_after_allocation;  // to an allocatee: see the counter
    return;
  }
  directory_.push_event({reason == dronecan::RxReject::kUnknownService
                             ? NodeEventKind::kServiceUnknown
                             : NodeEventKind::kServiceNotForUs,
                         frame.timestamp_us,
                         f.source_node,
                         f.data_type_id,
                         {}});
}

void BenchNode::ask_node_info(std::uint64_t now_us) {
  const auto service = dronecan::GetNodeInfoRequest::kType.id;
  for (int i = 0; i < kInfoRequestsPerPoll; ++i) {
    const auto node = directory_.next_info_request(
        now_us, [&](std::uint8_t n) { return calls_.pending(service, n); });
    if (!node) return;
    directory_.info_requested(*node, now_us);
    std::uint8_t tid = 0;
    const auto split =
        transmitter_.send_request(dronecan::GetNodeInfoRequest::kType, *node,
                                  params_.priority_services, {}, now_us, tx_frames_, &tid);
    const bool split_ok = split.status == dronecan::SplitStatus::kOk;
    if (!split_ok || send_frames(split) != transport::TxStatus::kOk) {
      ++counters_.service_tx_failures;
    }
    // A request not sent whole is still waited on: its timeout counts it as unanswered and
    // paces the retry. A call that cannot be recorded is taken as timed out at once.
    if (!split_ok ||
        !calls_.start(service, *node, tid, now_us, NodeDirectory::kInfoTimeoutUs, *node)) {
      directory_.on_info_timeout(*node, now_us);
    }
  }
}

std::uint32_t BenchNode::lost_imu_transfers(const dronecan::RxTransfer& t) const {
  // Transfer IDs count modulo 32 per (source, type): a step of more than one is transfers that
  // never arrived. A gap longer than the silence could hold (or a sender restart) is not taken
  // for losses: at most one sample per nominal interval since the last one arrived.
  const unsigned gap = (t.transfer_id - last_imu_transfer_id_ - 1U) & 31U;
  if (gap == 0 || gap > 16 || !(params_.imu_rate_hz > 0.0)) return 0;
  const double silence_s =
      static_cast<double>(t.last_frame_us - std::min(t.last_frame_us, last_imu_receive_us_)) * 1e-6;
  const auto plausible = static_cast<unsigned>(std::ceil(silence_s * params_.imu_rate_hz));
  return std::min(gap, plausible);
}

namespace {
// Decodes `t`'s payload into `msg`; a payload that does not decode is counted in `errors`.
template <class Message>
bool decode_counted(const dronecan::RxTransfer& t, Message& msg, std::uint64_t& errors) {
  if (dronecan::decode(t.payload, msg) == dronecan::DecodeStatus::kOk) return true;
  ++errors;
  return false;
}
}  // namespace

void BenchNode::handle(const dronecan::RxTransfer& t, std::uint64_t now_us) {
  if (t.source_node != 0 && t.source_node == params_.bench_node_id) {
    // Two nodes with one ID corrupt each other's transfers; nothing it says can be trusted.
    ++counters_.own_id_claims;
    directory_.push_event(
        {NodeEventKind::kOwnIdClaimed, t.timestamp_us, t.source_node, t.data_type_id, {}});
    return;
  }
  switch (t.kind) {
    case dronecan::TransferKind::kAnonymousMessage:
      if (t.data_type_id == dronecan::Allocation::kType.id) {
        note_allocation(0, t.transfer_id, t.timestamp_us);
        handle_allocation(t, now_us);
      }
      return;
    case dronecan::TransferKind::kServiceRequest:
      handle_request(t, now_us);
      return;
    case dronecan::TransferKind::kServiceResponse:
      handle_response(t, now_us);
      return;
    case dronecan::TransferKind::kMessage:
      handle_message(t);
      return;
  }
}

void BenchNode::handle_message(const dronecan::RxTransfer& t) {
  if (t.source_node != 0) directory_.on_message(t.source_node, t.data_type_id, t.timestamp_us);
  const auto& ids = params_.ids;
  if (t.data_type_id == ids.raw_imu) {
    on_raw_imu(t);
  } else if (t.data_type_id == ids.esc_status) {
    on_esc_status(t);
  } else if (t.data_type_id == ids.node_status) {
    on_node_status(t);
  } else if (t.data_type_id == dronecan::Allocation::kType.id) {
    on_allocation_answer(t);
  }
}

void BenchNode::on_raw_imu(const dronecan::RxTransfer& t) {
  if (t.source_node != params_.imu_node_id) {
    ++counters_.foreign_messages;
    return;
  }
  dronecan::RawImu msg;
  if (!decode_counted(t, msg, counters_.decode_errors)) return;
  ++counters_.raw_imu;
  const bool identical = counters_.raw_imu > 1 &&
                         msg.rate_gyro_integral == last_imu_.rate_gyro_integral &&
                         msg.rate_gyro_latest == last_imu_.rate_gyro_latest &&
                         msg.accelerometer_latest == last_imu_.accelerometer_latest;
  imu_identical_run_ = identical ? imu_identical_run_ + 1 : 0;
  last_imu_ = msg;
  imu_rate_.arrival(t.timestamp_us);
  devices::ImuSample sample = to_imu_sample(msg, t.last_frame_us);
  if (counters_.raw_imu > 1 && t.source_node == imu_source_) {
    sample.lost_before = lost_imu_transfers(t);
  }
  imu_source_ = t.source_node;
  last_imu_transfer_id_ = t.transfer_id;
  last_imu_receive_us_ = t.last_frame_us;
  imu_.push(sample);
}

void BenchNode::on_esc_status(const dronecan::RxTransfer& t) {
  dronecan::EscStatus msg;
  if (!decode_counted(t, msg, counters_.decode_errors)) return;
  for (int k = 0; k < params_.esc_count; ++k) {
    const auto kk = static_cast<std::size_t>(k);
    if (params_.esc_indices[kk] == msg.esc_index && params_.esc_node_ids[kk] == t.source_node) {
      auto& e = escs_[kk];
      e.voltage = msg.voltage;
      e.current = msg.current;
      e.temperature_k = msg.temperature;
      e.rpm = msg.rpm;
      e.error_count = msg.error_count;
      e.status.arrival(t.timestamp_us);
      ++counters_.esc_status;
      return;
    }
  }
  ++counters_.unexpected_esc_index;
}

void BenchNode::on_node_status(const dronecan::RxTransfer& t) {
  dronecan::NodeStatus msg;
  if (!decode_counted(t, msg, counters_.decode_errors)) return;
  ++counters_.node_status;
  const bool known_before = directory_.node(t.source_node).status_seen;
  if (directory_.on_node_status(t.source_node, msg, t.timestamp_us)) {
    ++counters_.restarts_seen;
    roles_dirty_ = true;
  }
  if (!known_before) {
    classify_origin(t.source_node);
    roles_dirty_ = true;
  }
  // An ID the table holds is not "taken" by its own node: only a node of another unique ID
  // there is a conflict, and that is known from its GetNodeInfo (handle_response).
  const auto table = allocator_.table();
  if (std::none_of(table.begin(), table.end(),
                   [&](const auto& e) { return e.node_id == t.source_node; })) {
    allocator_.note_node_seen(t.source_node);
  }
  if (t.source_node == params_.imu_node_id) imu_node_.arrival(t.timestamp_us);
  for (int k = 0; k < params_.esc_count; ++k) {
    if (params_.esc_node_ids[static_cast<std::size_t>(k)] == t.source_node) {
      esc_nodes_[static_cast<std::size_t>(k)].arrival(t.timestamp_us);
    }
  }
}

void BenchNode::on_allocation_answer(const dronecan::RxTransfer& t) {
  // A non-anonymous Allocation is another allocator's answer: the server counts it.
  note_allocation(t.source_node, t.transfer_id, t.timestamp_us);
  dronecan::Allocation msg;
  if (!decode_counted(t, msg, counters_.decode_errors)) return;
  // Its final answer (a whole unique ID and an ID) is how that node got its ID.
  if (msg.node_id != 0 && msg.unique_id_count == dronecan::UniqueId{}.size()) {
    granted_by_[msg.node_id & 0x7FU] = t.source_node;
  }
  (void)allocator_.on_allocation(msg, t.source_node, t.last_frame_us);
}

void BenchNode::handle_allocation(const dronecan::RxTransfer& t, std::uint64_t now_us) {
  ++counters_.allocation_requests;
  if (!params_.allocator) {
    ++counters_.allocation_ignored;
    return;
  }
  dronecan::Allocation msg;
  if (dronecan::decode(t.payload, msg) != dronecan::DecodeStatus::kOk) {
    ++counters_.decode_errors;
    return;
  }
  if (now_us - first_poll_us_ < kListenBeforeAllocatingUs || !directory_.discovery_complete()) {
    ++counters_.allocation_held;
    return;
  }
  const dronecan::AllocationServerCounters before = allocator_.counters();
  const auto reply = allocator_.on_allocation(msg, 0, t.last_frame_us);
  const dronecan::AllocationServerCounters& after = allocator_.counters();
  if (after.unique_id_changed != before.unique_id_changed) {
    directory_.push_event(
        {NodeEventKind::kUniqueIdChanged, t.timestamp_us, 0, 0, unique_id_of(msg)});
  }
  if (after.conflicts != before.conflicts && allocator_.last_conflict()) {
    const auto& c = *allocator_.last_conflict();
    directory_.push_event({NodeEventKind::kAllocationRefused, t.timestamp_us, c.node_id,
                           static_cast<std::uint16_t>(c.is_static ? 1U : 0U), c.unique_id});
  }
  if (!reply) return;
  std::array<std::uint8_t, dronecan::Allocation::kMaxEncodedSize> buffer{};
  const auto size = dronecan::encode(*reply, buffer);
  if (!size || send(dronecan::Allocation::kType, params_.priority_services,
                    std::span(buffer.data(), *size), now_us) != transport::TxStatus::kOk) {
    ++counters_.service_tx_failures;
  } else {
    const can::CanFrame& first = tx_frames_[0];
    note_allocation(params_.bench_node_id,
                    dronecan::parse_tail_byte(first.data[first.dlc - 1U]).transfer_id, now_us);
  }
  ++counters_.allocation_answers;
  if (reply->node_id != 0) {
    ++counters_.allocations;
    const dronecan::UniqueId uid = unique_id_of(*reply);
    directory_.on_allocated(reply->node_id, uid, after.new_entries == before.new_entries,
                            t.timestamp_us);
    record_grant(uid, reply->node_id);
    roles_dirty_ = true;
  }
}

void BenchNode::handle_request(const dronecan::RxTransfer& t, std::uint64_t now_us) {
  if (t.data_type_id != dronecan::GetNodeInfoRequest::kType.id) {
    // A service the bench knows but does not serve (param.GetSet, ExecuteOpcode, RestartNode):
    // no response, as a libuavcan node without that server.
    ++counters_.requests_unserved;
    directory_.push_event(
        {NodeEventKind::kServiceUnknown, t.timestamp_us, t.source_node, t.data_type_id, {}});
    return;
  }
  dronecan::GetNodeInfoResponse info;
  info.status.uptime_sec = last_uptime_s_;
  info.status.health = last_health_;
  info.status.mode = last_mode_;
  info.software_version.major = AXISBENCH_VERSION_MAJOR;
  info.software_version.minor = AXISBENCH_VERSION_MINOR;
  info.hardware_version.unique_id = params_.bench_unique_id;
  info.set_name(kBenchNodeName);
  std::array<std::uint8_t, dronecan::GetNodeInfoResponse::kMaxEncodedSize> buffer{};
  const auto size = dronecan::encode(info, buffer);
  const auto split = size ? transmitter_.send_response(
                                dronecan::GetNodeInfoResponse::kType, t.source_node, t.transfer_id,
                                t.priority, std::span(buffer.data(), *size), now_us, tx_frames_)
                          : dronecan::SplitResult{dronecan::SplitStatus::kBufferTooSmall, 0};
  if (split.status != dronecan::SplitStatus::kOk ||
      send_frames(split) != transport::TxStatus::kOk) {
    ++counters_.service_tx_failures;
    return;
  }
  ++counters_.node_info_served;
}

void BenchNode::handle_response(const dronecan::RxTransfer& t, std::uint64_t now_us) {
  const auto match = calls_.on_response(t.data_type_id, t.source_node, t.transfer_id, now_us);
  if (match.match != dronecan::ResponseMatch::kMatched) {
    if (t.data_type_id == dronecan::GetNodeInfoRequest::kType.id &&
        answers_allocation(params_.bench_node_id, t.transfer_id, t.timestamp_us)) {
      ++counters_.node_info_after_allocation;  // AP_Periph answering our Allocation: see there
      return;
    }
    directory_.push_event({NodeEventKind::kWrongResponder,
                           t.timestamp_us,
                           t.source_node,
                           static_cast<std::uint16_t>(match.match),
                           {}});
    return;
  }
  if (match.call.tag == kOperatorCallTag) {
    call_size_ = std::min(t.payload.size(), call_payload_.size());
    std::copy_n(t.payload.begin(), call_size_, call_payload_.begin());
    call_state_ = CallState::kAnswered;
    ++counters_.calls_answered;
    return;
  }
  if (t.data_type_id != dronecan::GetNodeInfoResponse::kType.id) return;
  dronecan::GetNodeInfoResponse info;
  if (dronecan::decode(t.payload, info) != dronecan::DecodeStatus::kOk) {
    ++counters_.decode_errors;
    directory_.on_info_timeout(t.source_node, now_us);  // an answer not understood is none
    return;
  }
  directory_.on_node_info(t.source_node, info, t.timestamp_us);
  classify_origin(t.source_node);
  roles_dirty_ = true;
  last_discovery_us_ = now_us;
  // A node of another unique ID at an ID the table holds: that ID is taken from now on.
  const auto table = allocator_.table();
  if (std::any_of(table.begin(), table.end(), [&](const auto& e) {
        return e.node_id == t.source_node && e.unique_id != info.hardware_version.unique_id;
      })) {
    allocator_.note_node_seen(t.source_node);
  }
}

const char* to_string(CallState state) noexcept {
  switch (state) {
    case CallState::kIdle:
      return "idle";
    case CallState::kPending:
      return "pending";
    case CallState::kAnswered:
      return "answered";
    case CallState::kTimedOut:
      return "timed out";
    case CallState::kNotSent:
      return "not sent";
  }
  return "?";
}

CallState BenchNode::start_call(const dronecan::DataType& type, std::uint8_t server_node,
                                std::span<const std::uint8_t> payload, std::uint64_t now_us,
                                std::uint64_t timeout_us) {
  if (call_state_ == CallState::kPending) {
    ++counters_.calls_not_sent;
    return CallState::kNotSent;
  }
  call_size_ = 0;
  std::uint8_t tid = 0;
  const auto split = transmitter_.send_request(type, server_node, params_.priority_services,
                                               payload, now_us, tx_frames_, &tid);
  if (split.status != dronecan::SplitStatus::kOk ||
      send_frames(split) != transport::TxStatus::kOk ||
      !calls_.start(type.id, server_node, tid, now_us, timeout_us, kOperatorCallTag)) {
    // A request cut short is not waited on: the caller says it was not sent and may retry.
    ++counters_.service_tx_failures;
    ++counters_.calls_not_sent;
    call_state_ = CallState::kNotSent;
    return call_state_;
  }
  ++counters_.calls_started;
  call_state_ = CallState::kPending;
  return call_state_;
}

transport::TxStatus BenchNode::send(const dronecan::DataType& type, std::uint8_t priority,
                                    std::span<const std::uint8_t> payload, std::uint64_t now_us) {
  const auto split = transmitter_.send(type, priority, payload, now_us, tx_frames_);
  if (split.status != dronecan::SplitStatus::kOk) return transport::TxStatus::kError;
  return send_frames(split);
}

transport::TxStatus BenchNode::send_frames(const dronecan::SplitResult& split) {
  auto& frames = tx_frames_;
  transport::TxStatus first_failure = transport::TxStatus::kOk;
  for (std::size_t i = 0; i < split.frames; ++i) {
    const auto status = bus_.send(frames[i]);
    if (status == transport::TxStatus::kOk) {
      ++counters_.frames_sent;
      if (tap_ != nullptr) tap_->on_frame(frames[i], true);
    } else if (first_failure == transport::TxStatus::kOk) {
      first_failure = status;
    }
  }
  return first_failure;
}

transport::TxStatus BenchNode::send_command(
    const std::array<std::int16_t, devices::kMaxMotors>& raw, std::uint64_t now_us) {
  dronecan::RawCommand msg;
  for (int k = 0; k < params_.esc_count; ++k) {
    const auto kk = static_cast<std::size_t>(k);
    const std::size_t index = params_.esc_indices[kk];
    msg.cmd[index] = raw[kk];
    msg.cmd_count = static_cast<std::uint8_t>(std::max<std::size_t>(msg.cmd_count, index + 1));
  }
  std::array<std::uint8_t, dronecan::RawCommand::kMaxEncodedSize> buffer;
  const auto size = dronecan::encode(msg, buffer);
  if (!size) return transport::TxStatus::kError;
  dronecan::DataType type = dronecan::RawCommand::kType;
  type.id = params_.ids.raw_command;
  const auto status =
      send(type, params_.priority_raw_command, std::span(buffer.data(), *size), now_us);
  ++counters_.commands_sent;
  if (status != transport::TxStatus::kOk) ++counters_.command_tx_failures;
  return status;
}

transport::TxStatus BenchNode::send_node_status(std::uint64_t now_us, std::uint8_t health,
                                                std::uint8_t mode) {
  if (!uptime_set_) {
    uptime_start_s_ = static_cast<std::uint32_t>(now_us / 1'000'000u);
    uptime_set_ = true;
  }
  dronecan::NodeStatus msg;
  msg.uptime_sec = static_cast<std::uint32_t>(now_us / 1'000'000u) - uptime_start_s_;
  msg.health = health;
  msg.mode = mode;
  last_uptime_s_ = msg.uptime_sec;
  last_health_ = health;
  last_mode_ = mode;
  std::array<std::uint8_t, dronecan::NodeStatus::kMaxEncodedSize> buffer;
  const auto size = dronecan::encode(msg, buffer);
  dronecan::DataType type = dronecan::NodeStatus::kType;
  type.id = params_.ids.node_status;
  return send(type, params_.priority_node_status, std::span(buffer.data(), size.value_or(0)),
              now_us);
}

transport::TxStatus BenchNode::send_arming_state(std::uint64_t now_us, bool armed) {
  std::array<std::uint8_t, 1> buffer{};
  dronecan::ArmingStatus arming;
  arming.status =
      armed ? dronecan::ArmingStatus::kStatusFullyArmed : dronecan::ArmingStatus::kStatusDisarmed;
  const auto arming_size = dronecan::encode(arming, buffer);
  const transport::TxStatus first = send(dronecan::ArmingStatus::kType, params_.priority_arming,
                                         std::span(buffer.data(), arming_size.value_or(0)), now_us);
  dronecan::SafetyState safety;
  safety.status =
      armed ? dronecan::SafetyState::kStatusSafetyOff : dronecan::SafetyState::kStatusSafetyOn;
  const auto safety_size = dronecan::encode(safety, buffer);
  const transport::TxStatus second =
      send(dronecan::SafetyState::kType, params_.priority_arming,
           std::span(buffer.data(), safety_size.value_or(0)), now_us);
  return first != transport::TxStatus::kOk ? first : second;
}

}  // namespace axisbench::rigbus
