#include "axisbench/dronecan/service_calls.hpp"

namespace axisbench::dronecan {

const char* to_string(ResponseMatch match) noexcept {
  switch (match) {
    case ResponseMatch::kMatched:
      return "matched";
    case ResponseMatch::kWrongTransferId:
      return "wrong_transfer_id";
    case ResponseMatch::kWrongNode:
      return "wrong_node";
    case ResponseMatch::kUnsolicited:
      return "unsolicited";
  }
  return "unknown";
}

bool ServiceCallTable::start(std::uint16_t service_id, std::uint8_t server_node,
                             std::uint8_t transfer_id, std::uint64_t now_us,
                             std::uint64_t timeout_us, std::uint32_t tag) noexcept {
  for (std::size_t i = 0; i < used_; ++i) {
    const PendingCall& c = calls_[i];
    if (c.service_id == service_id && c.server_node == server_node &&
        c.transfer_id == transfer_id) {
      ++counters_.duplicate;
      return false;
    }
  }
  if (used_ == kCapacity) {
    ++counters_.table_full;
    return false;
  }
  // Saturate: a huge timeout means "never", not a deadline wrapped into the past.
  const std::uint64_t deadline =
      timeout_us > UINT64_MAX - now_us ? UINT64_MAX : now_us + timeout_us;
  calls_[used_++] = PendingCall{service_id, server_node, transfer_id, now_us, deadline, tag};
  ++counters_.requests;
  return true;
}

ResponseResult ServiceCallTable::on_response(std::uint16_t service_id, std::uint8_t source_node,
                                             std::uint8_t transfer_id, std::uint64_t) noexcept {
  bool same_type = false;
  bool same_node = false;
  for (std::size_t i = 0; i < used_; ++i) {
    const PendingCall& c = calls_[i];
    if (c.service_id != service_id) continue;
    same_type = true;
    if (c.server_node != source_node) continue;
    same_node = true;
    if (c.transfer_id != transfer_id) continue;
    ResponseResult r{ResponseMatch::kMatched, c};
    remove(i);
    ++counters_.answered;
    return r;
  }
  ResponseResult r;
  if (same_node) {
    r.match = ResponseMatch::kWrongTransferId;
    ++counters_.wrong_transfer_id;
  } else if (same_type) {
    r.match = ResponseMatch::kWrongNode;
    ++counters_.wrong_node;
  } else {
    r.match = ResponseMatch::kUnsolicited;
    ++counters_.unsolicited;
  }
  return r;
}

bool ServiceCallTable::pending(std::uint16_t service_id, std::uint8_t server_node) const noexcept {
  for (std::size_t i = 0; i < used_; ++i) {
    if (calls_[i].service_id == service_id && calls_[i].server_node == server_node) return true;
  }
  return false;
}

void ServiceCallTable::remove(std::size_t i) noexcept {
  // Order is kept, so expire() reports timeouts oldest-started first.
  for (std::size_t k = i + 1; k < used_; ++k) calls_[k - 1] = calls_[k];
  --used_;
}

}  // namespace axisbench::dronecan
