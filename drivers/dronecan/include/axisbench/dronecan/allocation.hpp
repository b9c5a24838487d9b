// Dynamic node-ID allocation (DroneCAN spec section 6, uavcan.protocol.dynamic_node_id.Allocation):
// the centralized allocator (server) and the allocatee (client). Both pure: Allocation
// messages in (decoded, with their source node and time), Allocation messages out (the caller
// encodes and sends them: the server's from its own node ID, the client's anonymously with
// make_anonymous_frame()); no I/O, no clock, no allocation after construction.
//
// Server: the protocol of pydronecan's CentralizedServer (dronecan/app/dynamic_node_id.py,
// pydronecan 1.0.27 at 08cda37): one query in progress; a first-stage request (anonymous,
// first_part_of_unique_id set, 6 bytes) starts it and is echoed with node_id 0; a second-stage
// request (6 bytes) extends a 6-byte query, a third-stage one (4 bytes) completes a 12-byte
// one; a query older than FOLLOWUP_TIMEOUT_MS (500 ms) when the next request arrives is
// forgotten first. A non-anonymous Allocation is another allocator's: ignored and counted.
// Node-ID choice, in this order:
//  1. the unique ID's entry in the table, if it has one (a node gets its old ID back);
//  2. else the DSDL's findFreeNodeID (uavcan/protocol/dynamic_node_id/1.Allocation.uavcan):
//     from the preferred ID (125 when none) upward to the range's top, then from it downward,
//     the first free ID. pydronecan does the same walk, but its upward loop stops below 125
//     and its fallback is "the highest free ID" (that is the downward walk when nothing above
//     is free). Free: inside [min_node_id, max_node_id], not in the table, not static, not the
//     server's own ID, not seen on the bus (note_node_seen()).
// A table entry whose ID is now static or seen for another node is a conflict: refused (no
// answer), counted, and kept in last_conflict() for the log. pydronecan's "wait until every
// node is discovered" is left to the caller (it can hold requests back).
//
// Client: what ArduPilot's AP_Periph does (Tools/AP_Periph/can.cpp, can_wait_node_id() and
// handle_allocation_response()), following rules A-E of the DSDL: a request timer of
// MIN_REQUEST_PERIOD + random(0..MAX_FOLLOWUP_DELAY); at expiry a request of up to 6 unique-ID
// bytes from the confirmed offset (first stage when the offset is 0), after which the offset
// falls back to 0 unless a response confirms more; any Allocation restarts the timer (rule C);
// an anonymous one (another allocatee) or one not matching our unique ID resets the offset; a
// matching partial echo moves the offset and brings the next request forward to the followup
// delay (rule D); a full match with a node ID ends the exchange (rule E).
#pragma once

#include <bitset>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "axisbench/dronecan/protocol.hpp"

namespace axisbench::dronecan {

/// One row of the allocation table.
struct AllocationEntry {
  UniqueId unique_id{};
  std::uint8_t node_id = 0;
  friend bool operator==(const AllocationEntry&, const AllocationEntry&) noexcept = default;
};

/// The table as text, one entry per line: 32 hex digits, a space, the node ID ("# " lines and
/// blank lines are comments). Allocates the returned string.
std::string allocation_table_to_text(std::span<const AllocationEntry> table);
/// Parses allocation_table_to_text()'s format. Throws std::invalid_argument naming the line on
/// a malformed line, a node ID outside 1..127, or a unique ID or node ID listed twice.
std::vector<AllocationEntry> allocation_table_from_text(std::string_view text);

struct AllocationServerConfig {
  std::uint8_t own_node_id = 0;  ///< The allocator's node ID, 1..127 (never given out).
  std::uint8_t min_node_id = 1;
  std::uint8_t max_node_id = 125;   ///< 126 and 127 are reserved for tools (DSDL).
  std::bitset<128> static_nodes{};  ///< Configured static IDs: never given out.
  std::uint64_t followup_timeout_us = Allocation::kFollowupTimeoutUs;
};

struct AllocationServerCounters {
  std::uint64_t requests = 0;  ///< Anonymous Allocation messages handled.
  std::uint64_t first_stage = 0;
  std::uint64_t second_stage = 0;
  std::uint64_t third_stage = 0;
  std::uint64_t allocated = 0;          ///< IDs granted (new or from the table).
  std::uint64_t new_entries = 0;        ///< Of those, IDs new to the table.
  std::uint64_t query_timeouts = 0;     ///< Queries forgotten after the followup timeout.
  std::uint64_t unique_id_changed = 0;  ///< A first stage of another unique ID mid-exchange.
  std::uint64_t out_of_sequence = 0;    ///< A later stage that does not fit the query.
  std::uint64_t malformed = 0;          ///< Too many unique-ID bytes for its stage.
  std::uint64_t conflicts = 0;          ///< See last_conflict().
  std::uint64_t no_free_id = 0;
  std::uint64_t other_allocator = 0;  ///< Non-anonymous Allocation from another node.
};

/// A refused allocation: `unique_id` has `node_id` in the table, but that ID is static or was
/// seen on the bus as another node.
struct AllocationConflict {
  UniqueId unique_id{};
  std::uint8_t node_id = 0;
  bool is_static = false;  ///< Else it was seen on the bus (note_node_seen()).
};

class AllocationServer {
 public:
  /// Takes the table (copied; the caller persists it). Throws std::invalid_argument for an
  /// own_node_id outside 1..127, an empty or inverted range, or a table that gives one node ID
  /// to two unique IDs or two IDs to one unique ID (the message names both). Reserves room for
  /// 128 entries, so handling requests never allocates.
  AllocationServer(AllocationServerConfig config, std::span<const AllocationEntry> table);

  /// Handles one received Allocation from `source_node` (0: anonymous) at `now_us`. Returns the
  /// Allocation to broadcast from own_node_id, if any. O(table size).
  std::optional<Allocation> on_allocation(const Allocation& msg, std::uint8_t source_node,
                                          std::uint64_t now_us) noexcept;

  /// A node with an ID was seen on the bus (NodeStatus): its ID is not free from now on.
  void note_node_seen(std::uint8_t node_id) noexcept;

  std::span<const AllocationEntry> table() const noexcept { return table_; }
  /// Increments whenever the table changes (the caller saves it when this moved).
  std::uint64_t table_generation() const noexcept { return generation_; }
  /// The node ID the table holds for `unique_id`, if any.
  std::optional<std::uint8_t> lookup(const UniqueId& unique_id) const noexcept;
  const std::optional<AllocationConflict>& last_conflict() const noexcept { return conflict_; }
  const AllocationServerCounters& counters() const noexcept { return counters_; }
  /// Unique-ID bytes of the query in progress (0, 6 or 12).
  std::size_t query_length() const noexcept { return query_len_; }

 private:
  bool is_free(std::uint8_t id) const noexcept;
  std::optional<std::uint8_t> find_free(std::uint8_t preferred) const noexcept;
  std::optional<std::uint8_t> allocate(std::uint8_t preferred) noexcept;
  Allocation echo(std::uint8_t node_id) const noexcept;

  AllocationServerConfig config_;
  std::vector<AllocationEntry> table_;
  std::bitset<128> seen_{};
  UniqueId query_{};
  std::size_t query_len_ = 0;
  std::uint64_t query_us_ = 0;
  std::uint64_t generation_ = 0;
  std::optional<AllocationConflict> conflict_{};
  AllocationServerCounters counters_{};
};

struct AllocationClientConfig {
  UniqueId unique_id{};
  std::uint8_t preferred_node_id = 0;  ///< 0: no preference (CAN_NODE 0 on AP_Periph).
  std::uint64_t random_seed = 1;       ///< For the randomized intervals (any value).
};

struct AllocationClientCounters {
  std::uint64_t requests = 0;          ///< Requests returned by poll().
  std::uint64_t confirmations = 0;     ///< Matching partial echoes.
  std::uint64_t mismatches = 0;        ///< Echoes of another unique ID.
  std::uint64_t other_allocatees = 0;  ///< Anonymous Allocations seen (another node asking).
};

class AllocationClient {
 public:
  /// Starts the request timer at `now_us` (rule A). Throws std::invalid_argument when
  /// preferred_node_id > 127.
  AllocationClient(AllocationClientConfig config, std::uint64_t now_us);

  /// The request to broadcast anonymously now, if the request timer expired (rule B / D.2);
  /// nullopt otherwise or once allocated. O(1).
  std::optional<Allocation> poll(std::uint64_t now_us) noexcept;

  /// Handles a received Allocation (rules C-E). O(unique-ID length).
  void on_allocation(const Allocation& msg, std::uint8_t source_node,
                     std::uint64_t now_us) noexcept;

  /// The allocated node ID once the exchange is complete.
  std::optional<std::uint8_t> node_id() const noexcept { return node_id_; }
  std::uint64_t next_request_us() const noexcept { return next_request_us_; }
  std::size_t confirmed_bytes() const noexcept { return offset_; }
  const AllocationClientCounters& counters() const noexcept { return counters_; }

 private:
  std::uint64_t random_below(std::uint64_t bound) noexcept;
  void restart_timer(std::uint64_t now_us) noexcept;

  AllocationClientConfig config_;
  std::uint64_t rng_;
  std::uint64_t next_request_us_ = 0;
  std::size_t offset_ = 0;
  std::optional<std::uint8_t> node_id_{};
  AllocationClientCounters counters_{};
};

}  // namespace axisbench::dronecan
