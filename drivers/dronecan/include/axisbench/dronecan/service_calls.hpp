// Bookkeeping of the service requests a node has sent and is waiting on: a fixed table of
// pending calls (service type, server node, transfer ID, deadline), matched against incoming
// responses, expired by deadline. Pure: no I/O, no clock (every call takes now_us), no
// allocation after construction (the table is a std::array).
//
// A response matches the pending call with the same (service type id, server node, transfer
// ID) — the transfer ID of a response is the request's (DroneCAN spec 4.2.1.4). One that does
// not match is counted by why:
//  - wrong_transfer_id: a call of that type to that node is pending, with another transfer ID
//    (a late answer to an earlier, expired call, or a confused server);
//  - wrong_node: a call of that type is pending, but to other nodes only;
//  - unsolicited: no call of that type is pending at all.
// A call whose deadline passes is removed by expire() and counted as unanswered. At most one
// call per (type, node, transfer ID) can be pending; the transfer IDs a Transmitter hands out
// (32 per session) make a clash mean a call is 32 requests stale.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <optional>

namespace axisbench::dronecan {

struct PendingCall {
  std::uint16_t service_id = 0;
  std::uint8_t server_node = 0;
  std::uint8_t transfer_id = 0;
  std::uint64_t sent_us = 0;
  std::uint64_t deadline_us = 0;
  std::uint32_t tag = 0;  ///< The caller's cookie (which parameter, which node record, ...).
};

struct ServiceCallCounters {
  std::uint64_t requests = 0;           ///< Calls started.
  std::uint64_t answered = 0;           ///< Responses matched to a pending call.
  std::uint64_t unanswered = 0;         ///< Calls expired before their response.
  std::uint64_t table_full = 0;         ///< start() refused: every slot in use.
  std::uint64_t duplicate = 0;          ///< start() refused: the same call already pending.
  std::uint64_t wrong_transfer_id = 0;  ///< See the top of this header.
  std::uint64_t wrong_node = 0;
  std::uint64_t unsolicited = 0;
};

enum class ResponseMatch : std::uint8_t {
  kMatched,
  kWrongTransferId,
  kWrongNode,
  kUnsolicited,
};

const char* to_string(ResponseMatch match) noexcept;

struct ResponseResult {
  ResponseMatch match = ResponseMatch::kUnsolicited;
  PendingCall call{};  ///< The call answered (kMatched only); it is no longer pending.
};

/// The table of pending service calls. Capacity fixed at compile time. Not thread-safe.
class ServiceCallTable {
 public:
  static constexpr std::size_t kCapacity = 32;
  static constexpr std::uint64_t kDefaultTimeoutUs = 1'000'000;  ///< libuavcan's default.

  /// Records a request just sent (with the transfer ID the Transmitter used). Returns false,
  /// and counts table_full or duplicate, when it cannot be recorded; the caller should then
  /// not wait for an answer. O(kCapacity).
  bool start(std::uint16_t service_id, std::uint8_t server_node, std::uint8_t transfer_id,
             std::uint64_t now_us, std::uint64_t timeout_us = kDefaultTimeoutUs,
             std::uint32_t tag = 0) noexcept;

  /// Matches a received response (kind kServiceResponse from `source_node`) at `now_us`. A
  /// matched call is removed. A response arriving after its call's deadline but before
  /// expire() ran still matches (the deadline is for giving up, not for rejecting). O(kCapacity).
  ResponseResult on_response(std::uint16_t service_id, std::uint8_t source_node,
                             std::uint8_t transfer_id, std::uint64_t now_us) noexcept;

  /// Removes every call whose deadline is before `now_us`, counting each as unanswered, and
  /// calls `on_timeout(const PendingCall&)` for each (in table order). Returns how many.
  /// O(kCapacity).
  template <class OnTimeout>
  std::size_t expire(std::uint64_t now_us, OnTimeout&& on_timeout) {
    std::size_t n = 0;
    for (std::size_t i = 0; i < used_;) {
      if (calls_[i].deadline_us < now_us) {
        const PendingCall c = calls_[i];
        remove(i);
        ++counters_.unanswered;
        ++n;
        on_timeout(c);
      } else {
        ++i;
      }
    }
    return n;
  }
  std::size_t expire(std::uint64_t now_us) noexcept {
    return expire(now_us, [](const PendingCall&) {});
  }

  /// Whether a call of `service_id` to `server_node` is pending (any transfer ID).
  bool pending(std::uint16_t service_id, std::uint8_t server_node) const noexcept;
  std::size_t size() const noexcept { return used_; }
  /// Drops every pending call without counting it (e.g. the bus was closed).
  void clear() noexcept { used_ = 0; }

  const ServiceCallCounters& counters() const noexcept { return counters_; }

 private:
  void remove(std::size_t i) noexcept;

  std::array<PendingCall, kCapacity> calls_{};
  std::size_t used_ = 0;
  ServiceCallCounters counters_{};
};

}  // namespace axisbench::dronecan
