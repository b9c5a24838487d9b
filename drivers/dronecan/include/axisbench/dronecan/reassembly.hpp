// Receive side of the DroneCAN transport: frames in, complete transfers out (messages, anonymous
// messages, service requests and responses).
//
// One session per (source node, data type id, transfer kind, destination node) tracks the
// transfer in progress, as libcanard's RxState does with its transfer descriptor, so transfers
// from several nodes (and of several types, and a node's requests beside its messages of the
// same id) interleave freely.
// Every frame that does not contribute to a delivered transfer is counted by reason; every
// transfer abandoned half-way (timeout, interrupted by a new start) is counted too. Those
// counters are what the bench reports in session.json.
//
// Rules (libcanard's, made explicit):
//  - only extended data frames with dlc >= 1 are considered;
//  - message frames: registered message types and accepted source nodes only;
//  - anonymous message frames (source 0; only 2 bits of the type id on the wire): a registered
//    message type whose id is exactly that 2-bit value (0..3, e.g. Allocation = 1); single frame
//    only (the spec forbids multi-frame anonymous transfers); the source filter does not apply
//    (an anonymous node has no ID to filter on);
//  - service frames: only when the Reassembler is a node (config.local_node 1..127, else they
//    are counted as service_ignored) and addressed to it (others are counted as
//    other_destination and dropped), or to anyone in promiscuous mode (log decoding); then the
//    source filter and a registered service type (else counted as unknown_service);
//  - a single-frame transfer (start and end set) is delivered at once; its toggle must be 0;
//  - a multi-frame transfer starts with toggle 0, needs dlc >= 4 in its first frame (CRC + at
//    least one byte), alternates the toggle, keeps the transfer ID, must not exceed the data
//    type's max payload, and is delivered only when the CRC seeded with the signature matches;
//  - a start frame repeating the transfer ID of the transfer just completed (or failed) on that
//    session is a duplicate and is rejected as an unexpected transfer ID;
//  - a session idle for more than the timeout (default 2 s, as libcanard) is forgotten; a
//    transfer in progress on it is counted as timed out.
//
// The frame timestamp is the time base: no clock is read. Timestamps going backwards are
// treated as no time passing.
#pragma once

#include <array>
#include <bitset>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <span>
#include <string_view>
#include <utility>
#include <vector>

#include "axisbench/can/frame.hpp"
#include "axisbench/dronecan/transport.hpp"

namespace axisbench::dronecan {

/// Why a frame was not used.
enum class RxReject : std::uint8_t {
  kNone,
  kNotExtended,           ///< Standard (11-bit) frame: not DroneCAN.
  kEmptyFrame,            ///< dlc 0 (no tail byte) or dlc > 8.
  kServiceFrame,          ///< Service frame while no local node ID is set (config.local_node 0).
  kAnonymous,             ///< Anonymous message of no registered type 0..3, or multi-frame.
  kSourceFiltered,        ///< Source node not in the accepted set.
  kUnknownDataType,       ///< Data type id not registered.
  kNoFreeSlot,            ///< Start of transfer while every session holds a transfer in progress.
  kMissedStart,           ///< Middle/end frame without a transfer in progress.
  kWrongToggle,           ///< Toggle bit out of sequence (lost or repeated frame).
  kUnexpectedTransferId,  ///< Transfer ID differs from the transfer in progress, or duplicate.
  kShortFrame,            ///< First frame of a multi-frame transfer with dlc < 4.
  kTooLong,               ///< Payload exceeds the data type's max payload; transfer dropped.
  kBadCrc,                ///< Last frame arrived, CRC mismatch; transfer dropped.
  kOtherDestination,      ///< Service frame addressed to another node.
  kUnknownService,        ///< Service frame (to us) of a service type not registered.
};

const char* to_string(RxReject reason) noexcept;

/// Counters, monotonically increasing from construction (or reset_counters()).
struct RxCounters {
  std::uint64_t frames = 0;     ///< Every frame pushed.
  std::uint64_t transfers = 0;  ///< Transfers delivered.
  std::uint64_t single_frame_transfers = 0;
  std::uint64_t multi_frame_transfers = 0;
  // Frames rejected, by reason (see RxReject).
  std::uint64_t not_extended = 0;
  std::uint64_t empty_frame = 0;
  std::uint64_t service_ignored = 0;
  std::uint64_t anonymous = 0;
  std::uint64_t source_filtered = 0;
  std::uint64_t unknown_data_type = 0;
  std::uint64_t no_free_slot = 0;
  std::uint64_t missed_start = 0;
  std::uint64_t wrong_toggle = 0;
  std::uint64_t unexpected_transfer_id = 0;
  std::uint64_t short_frame = 0;
  std::uint64_t too_long = 0;
  std::uint64_t bad_crc = 0;
  // Transfers abandoned before their last frame.
  std::uint64_t timeout = 0;      ///< Session idle beyond the timeout with a transfer in progress.
  std::uint64_t interrupted = 0;  ///< A new start frame replaced a transfer in progress.
  // Service transfers and anonymous ones: after the message counters, which named() lists
  // first (its first 19 entries).
  std::uint64_t other_destination = 0;
  std::uint64_t unknown_service = 0;
  std::uint64_t anonymous_transfers = 0;  ///< Delivered anonymous transfers (also in transfers).
  std::uint64_t service_requests = 0;     ///< Delivered requests (also in transfers).
  std::uint64_t service_responses = 0;    ///< Delivered responses (also in transfers).

  /// The counter for one rejection reason (0 for kNone).
  std::uint64_t count(RxReject reason) const noexcept;
  /// Sum of all frame rejections.
  std::uint64_t rejected() const noexcept;
  /// Every counter with its snake_case name, in declaration order, for reports and JSON.
  std::array<std::pair<std::string_view, std::uint64_t>, 24> named() const noexcept;
};

/// A complete transfer. `payload` views the Reassembler's storage: valid until the next call of
/// push(), expire() or reset() on that Reassembler; copy it to keep it.
struct RxTransfer {
  std::uint64_t timestamp_us = 0;   ///< First frame's timestamp.
  std::uint64_t last_frame_us = 0;  ///< Last frame's timestamp.
  std::uint16_t data_type_id = 0;   ///< Full id of the registered type (also for anonymous).
  std::uint8_t source_node = 0;     ///< 0 for anonymous transfers.
  std::uint8_t priority = 0;
  std::uint8_t transfer_id = 0;
  TransferKind kind = TransferKind::kMessage;
  std::uint8_t destination_node = 0;  ///< Services only.
  std::size_t frame_count = 0;
  const DataType* type = nullptr;  ///< The registered type (points into the Reassembler).
  std::span<const std::uint8_t> payload{};
};

enum class RxStatus : std::uint8_t {
  kAccepted,  ///< Frame taken; its transfer is not complete yet.
  kTransfer,  ///< Frame completed a transfer: see RxResult::transfer.
  kRejected,  ///< Frame not used: see RxResult::reject (and the counters).
};

struct RxResult {
  RxStatus status = RxStatus::kAccepted;
  RxReject reject = RxReject::kNone;
  RxTransfer transfer{};
};

struct ReassemblerConfig {
  std::uint64_t transfer_timeout_us = 2'000'000;  ///< libcanard's TRANSFER_TIMEOUT_USEC.
  std::size_t max_sessions = 32;                  ///< Concurrent sessions (see the top).
  /// Our node ID (1..127) for service frames; 0: not a node, service frames are not taken.
  std::uint8_t local_node = 0;
  /// Take service frames whatever their destination (a bus monitor / log decoder).
  bool promiscuous = false;
};

/// Reassembles message transfers of registered data types. All memory is allocated in the
/// constructor (sessions and payload buffers); push() and expire() never allocate, and cost
/// O(max_sessions + registered types + frame size). Not thread-safe.
class Reassembler {
 public:
  /// Registers `types` (copied; ids distinct among messages and among services). Throws
  /// std::invalid_argument on duplicate ids, an empty list, max_sessions == 0, a message type
  /// with max_payload == 0, a service id > 255 or config.local_node > 127.
  Reassembler(std::span<const DataType> types, ReassemblerConfig config = {});

  /// Feeds one received frame; `frame.timestamp_us` is the current time (monotonic us).
  RxResult push(const can::CanFrame& frame) noexcept;

  /// Forgets sessions idle for more than the timeout at `now_us`, counting transfers in progress
  /// on them as timed out. Call periodically so stale transfers are counted even when their
  /// sender went silent; push() also applies the timeout to the session it touches.
  /// O(1) while no session can have gone stale since the last scan, else O(max_sessions).
  void expire(std::uint64_t now_us) noexcept;

  /// Sets our node ID for service frames (0: none), e.g. once the bench has one. Sessions of
  /// services addressed to the old ID are dropped (not counted). 0..127, else ignored.
  void set_local_node(std::uint8_t node) noexcept;

  /// Accept only frames from these source nodes (bit n = node n); all accepted by default.
  void set_source_filter(const std::bitset<128>& accepted) noexcept { accepted_ = accepted; }

  /// Sessions with a multi-frame transfer in progress.
  std::size_t transfers_in_progress() const noexcept;

  const RxCounters& counters() const noexcept { return counters_; }
  void reset_counters() noexcept { counters_ = {}; }
  /// Drops all sessions (transfers in progress are not counted).
  void reset() noexcept;

  const ReassemblerConfig& config() const noexcept { return config_; }
  std::span<const DataType> types() const noexcept { return types_; }

 private:
  struct Session {
    bool used = false;
    bool in_progress = false;
    bool has_last_tid = false;
    bool next_toggle = false;
    std::uint8_t source_node = 0;
    std::uint8_t transfer_id = 0;  ///< Transfer in progress, or the last one finished.
    std::uint8_t priority = 0;
    std::uint16_t data_type_id = 0;
    TransferKind kind = TransferKind::kMessage;
    std::uint8_t destination = 0;
    std::uint16_t crc_expected = 0;
    std::uint16_t crc_running = 0;
    std::size_t type_index = 0;
    std::size_t length = 0;
    std::size_t frames = 0;
    std::uint64_t start_us = 0;
    std::uint64_t last_us = 0;
  };

  /// One frame that passed the filters: its id and tail byte, its registered type and the
  /// payload bytes before the tail byte.
  struct Incoming {
    CanIdFields id;
    TailByte tail;
    bool anonymous = false;
    std::size_t type_index = 0;
    std::size_t max_payload = 0;  ///< Of the type, for this kind (request or response).
    std::span<const std::uint8_t> payload;
    std::uint64_t now_us = 0;
  };

  /// Parses `frame` into `in` and says why it is not taken (kNone: taken; the caller counts).
  RxReject route(const can::CanFrame& frame, Incoming& in) const noexcept;
  /// The session of `in`'s transfer, nullptr for none or anonymous; a stale one is forgotten
  /// (a transfer in progress on it counted as timed out).
  Session* live_session(const Incoming& in) noexcept;
  /// A free (or reclaimed) session set to `in`'s source, type, kind and destination; nullptr
  /// when every session holds a transfer in progress.
  Session* open_session(const Incoming& in) noexcept;
  /// kAccepted with `in`'s transfer fields.
  RxResult accepted(const Incoming& in) const noexcept;
  /// The frame kinds: single-frame transfer, first frame, middle or last frame.
  RxResult single_frame(const Incoming& in, Session* s) noexcept;
  RxResult start_frame(const Incoming& in, Session* s) noexcept;
  RxResult next_frame(const Incoming& in, Session* s) noexcept;
  RxResult reject(RxReject reason) noexcept;
  void count_kind(TransferKind kind) noexcept;
  bool stale(const Session& s, std::uint64_t now_us) const noexcept;
  Session* find(std::uint8_t source, std::uint16_t data_type_id, TransferKind kind,
                std::uint8_t destination) noexcept;
  std::size_t find_type(std::uint16_t id, bool service) const noexcept;
  Session* allocate(std::uint64_t now_us) noexcept;
  std::uint8_t* buffer(const Session& s) noexcept;

  ReassemblerConfig config_;
  std::vector<DataType> types_;
  std::vector<Session> sessions_;
  std::vector<std::uint8_t> storage_;  ///< max_payload bytes per session.
  std::size_t slot_size_ = 0;
  std::array<std::uint8_t, can::kMaxDataLength> single_{};  ///< Payload of the last single frame.
  std::bitset<128> accepted_;
  RxCounters counters_;
  /// No session can be stale at or before this time: a lower bound of every used session's
  /// last_us + timeout, lowered whenever a last_us is set, recomputed by a full expire() scan.
  /// It lets expire(), called on every poll, return without scanning the sessions.
  std::uint64_t fresh_until_us_ = std::numeric_limits<std::uint64_t>::max();
  void touch(Session& s, std::uint64_t now_us) noexcept;
};

}  // namespace axisbench::dronecan
