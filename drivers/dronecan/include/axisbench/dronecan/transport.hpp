// DroneCAN (UAVCAN v0) transport layer on classic CAN: the 29-bit identifier, the tail byte,
// the transfer CRC, and the transmit-side splitting of a payload into frames.
//
//   message frame id:   priority[28:24] | data type id[23:8] | service=0 [7] | source node[6:0]
//   anonymous message:  priority | discriminator[23:10] | data type id low 2 bits[9:8] | 0 | 0
//   service frame id:   priority | type id[23:16] | request[15] | destination[14:8] | 1 | source
//   tail byte:          start of transfer[7] | end of transfer[6] | toggle[5] | transfer id[4:0]
//
// A payload of up to 7 bytes goes in one frame (payload then tail byte). A longer one is split
// into frames of 7 bytes + tail; the first frame starts with the transfer CRC (little-endian):
// CRC-16-CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no final xor) over the data type
// signature's 8 bytes little-endian, then the payload. The toggle starts at 0 and alternates.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <span>
#include <string_view>

#include "axisbench/can/frame.hpp"

namespace axisbench::dronecan {

// Transfer priorities (lower value wins arbitration), as named by libcanard.
inline constexpr std::uint8_t kPriorityHighest = 0;
inline constexpr std::uint8_t kPriorityHigh = 8;
inline constexpr std::uint8_t kPriorityMedium = 16;
inline constexpr std::uint8_t kPriorityLow = 24;
inline constexpr std::uint8_t kPriorityLowest = 31;

inline constexpr std::uint8_t kMaxNodeId = 127;
inline constexpr std::uint8_t kTransferIdMask = 0x1F;
/// Payload bytes per frame of a classic CAN transfer (one byte is the tail).
inline constexpr std::size_t kBytesPerFrame = 7;

/// A data type as the transport needs it: id (from the config), DSDL signature, and the largest
/// payload DSDL allows (ceil(max bit length / 8)). `name` is the DSDL full name (a literal).
/// A service type (`service` true) carries both halves: `max_payload` is the request's,
/// `max_response_payload` the response's; its id is 8 bits on the wire (0..255). Message and
/// service ids are separate spaces (GetNodeInfo is service 1, Allocation message 1).
struct DataType {
  std::uint16_t id = 0;
  std::uint64_t signature = 0;
  std::size_t max_payload = 0;
  std::string_view name{};
  bool service = false;
  std::size_t max_response_payload = 0;

  /// The largest payload of one transfer of this type (request or response side).
  constexpr std::size_t max_payload_for(bool response) const noexcept {
    return service && response ? max_response_payload : max_payload;
  }
};

// ---------------------------------------------------------------------------------------------
// CAN identifier

enum class TransferKind : std::uint8_t {
  kMessage,
  kAnonymousMessage,  ///< Message with source node 0; only 2 bits of the data type id survive.
  kServiceRequest,
  kServiceResponse,
};

/// Fields of a DroneCAN 29-bit identifier.
struct CanIdFields {
  TransferKind kind = TransferKind::kMessage;
  std::uint8_t priority = 0;
  std::uint16_t data_type_id = 0;     ///< 16 bits (message), 2 bits (anonymous), 8 (service).
  std::uint8_t source_node = 0;       ///< 0 for anonymous messages.
  std::uint8_t destination_node = 0;  ///< Services only.
  std::uint16_t discriminator = 0;    ///< Anonymous messages only (14 bits).
};

/// Identifier of a message frame. Arguments are masked to their widths (priority 5 bits,
/// source 7 bits); callers validate ranges. constexpr, O(1).
constexpr std::uint32_t make_message_can_id(std::uint8_t priority, std::uint16_t data_type_id,
                                            std::uint8_t source_node) noexcept {
  return (static_cast<std::uint32_t>(priority & 0x1FU) << 24U) |
         (static_cast<std::uint32_t>(data_type_id) << 8U) | (source_node & 0x7FU);
}

/// Identifier of a service frame (request when `request`, else response). Masked like
/// make_message_can_id (type id 8 bits, nodes 7 bits). constexpr, O(1).
constexpr std::uint32_t make_service_can_id(std::uint8_t priority, std::uint8_t service_type_id,
                                            bool request, std::uint8_t destination_node,
                                            std::uint8_t source_node) noexcept {
  return (static_cast<std::uint32_t>(priority & 0x1FU) << 24U) |
         (static_cast<std::uint32_t>(service_type_id) << 16U) | (request ? 0x8000U : 0U) |
         (static_cast<std::uint32_t>(destination_node & 0x7FU) << 8U) | 0x80U |
         (source_node & 0x7FU);
}

/// Identifier of an anonymous message frame (source 0): the 14-bit discriminator and the low 2
/// bits of the data type id. constexpr, O(1).
constexpr std::uint32_t make_anonymous_can_id(std::uint8_t priority, std::uint16_t discriminator,
                                              std::uint16_t data_type_id) noexcept {
  return (static_cast<std::uint32_t>(priority & 0x1FU) << 24U) |
         (static_cast<std::uint32_t>(discriminator & 0x3FFFU) << 10U) |
         (static_cast<std::uint32_t>(data_type_id & 0x3U) << 8U);
}

/// Splits an identifier (bits above 28 ignored) into its fields. constexpr, O(1).
constexpr CanIdFields parse_can_id(std::uint32_t id) noexcept {
  CanIdFields f;
  f.priority = static_cast<std::uint8_t>((id >> 24U) & 0x1FU);
  f.source_node = static_cast<std::uint8_t>(id & 0x7FU);
  if ((id & 0x80U) != 0) {
    f.kind = (id & 0x8000U) != 0 ? TransferKind::kServiceRequest : TransferKind::kServiceResponse;
    f.data_type_id = static_cast<std::uint16_t>((id >> 16U) & 0xFFU);
    f.destination_node = static_cast<std::uint8_t>((id >> 8U) & 0x7FU);
  } else if (f.source_node == 0) {
    f.kind = TransferKind::kAnonymousMessage;
    f.data_type_id = static_cast<std::uint16_t>((id >> 8U) & 0x3U);
    f.discriminator = static_cast<std::uint16_t>((id >> 10U) & 0x3FFFU);
  } else {
    f.kind = TransferKind::kMessage;
    f.data_type_id = static_cast<std::uint16_t>((id >> 8U) & 0xFFFFU);
  }
  return f;
}

// ---------------------------------------------------------------------------------------------
// Tail byte

struct TailByte {
  bool start_of_transfer = false;
  bool end_of_transfer = false;
  bool toggle = false;
  std::uint8_t transfer_id = 0;
};

constexpr std::uint8_t make_tail_byte(bool start, bool end, bool toggle,
                                      std::uint8_t transfer_id) noexcept {
  return static_cast<std::uint8_t>((start ? 0x80U : 0U) | (end ? 0x40U : 0U) |
                                   (toggle ? 0x20U : 0U) | (transfer_id & kTransferIdMask));
}

constexpr TailByte parse_tail_byte(std::uint8_t tail) noexcept {
  return TailByte{(tail & 0x80U) != 0, (tail & 0x40U) != 0, (tail & 0x20U) != 0,
                  static_cast<std::uint8_t>(tail & kTransferIdMask)};
}

// ---------------------------------------------------------------------------------------------
// Transfer CRC (CRC-16-CCITT-FALSE)

namespace detail {
// Slicing-by-4 tables: kCrcTables[n][a] is the CRC register, from zero, after byte `a` and then
// n zero bytes; kCrcTables[0] is the classic byte-at-a-time table. The CRC is linear, so four
// bytes b0..b3 fold into a 16-bit register c as
//   c' = T3[(c >> 8) ^ b0] ^ T2[(c & 0xFF) ^ b1] ^ T1[b2] ^ T0[b3],
// four independent loads instead of a chain of four dependent ones (a byte loop takes ~13 % of
// a simulated session: every RawIMU is split and reassembled with its CRC).
constexpr std::array<std::array<std::uint16_t, 256>, 4> make_crc_tables() noexcept {
  std::array<std::array<std::uint16_t, 256>, 4> t{};
  for (unsigned i = 0; i < 256; ++i) {
    unsigned c = i << 8U;  // unsigned throughout: a uint16_t would be promoted to int by <<
    for (int k = 0; k < 8; ++k) c = ((c & 0x8000U) != 0 ? (c << 1U) ^ 0x1021U : c << 1U) & 0xFFFFU;
    t[0][i] = static_cast<std::uint16_t>(c);
  }
  for (std::size_t n = 1; n < 4; ++n) {
    for (unsigned i = 0; i < 256; ++i) {
      const unsigned prev = t[n - 1][i];  // one more zero byte through the byte-wise step
      t[n][i] = static_cast<std::uint16_t>(((prev << 8U) & 0xFFFFU) ^ t[0][prev >> 8U]);
    }
  }
  return t;
}
inline constexpr std::array<std::array<std::uint16_t, 256>, 4> kCrcTables = make_crc_tables();
}  // namespace detail

inline constexpr std::uint16_t kCrcInitial = 0xFFFF;

/// Adds bytes to a running CRC. Table-driven (four bytes a round), O(n), constexpr; the same
/// result as the byte-at-a-time definition for every input.
constexpr std::uint16_t crc16_add(std::uint16_t crc, std::span<const std::uint8_t> bytes) noexcept {
  const auto& t = detail::kCrcTables;
  std::size_t i = 0;
  unsigned c = crc;
  for (; i + 4 <= bytes.size(); i += 4) {
    c = static_cast<unsigned>(t[3][((c >> 8U) ^ bytes[i]) & 0xFFU] ^
                              t[2][(c ^ bytes[i + 1]) & 0xFFU] ^ t[1][bytes[i + 2]] ^
                              t[0][bytes[i + 3]]);
  }
  for (; i < bytes.size(); ++i) {
    c = ((c << 8U) & 0xFFFFU) ^ t[0][((c >> 8U) ^ bytes[i]) & 0xFFU];
  }
  return static_cast<std::uint16_t>(c);
}

/// Adds the 8 signature bytes, least significant first (libcanard crcAddSignature).
constexpr std::uint16_t crc16_add_signature(std::uint16_t crc, std::uint64_t signature) noexcept {
  std::array<std::uint8_t, 8> b{};
  for (unsigned i = 0; i < 8; ++i) b[i] = static_cast<std::uint8_t>(signature >> (8U * i));
  return crc16_add(crc, b);
}

/// The CRC a multi-frame transfer carries. O(payload size).
constexpr std::uint16_t transfer_crc(std::uint64_t signature,
                                     std::span<const std::uint8_t> payload) noexcept {
  return crc16_add(crc16_add_signature(kCrcInitial, signature), payload);
}

/// The discriminator libcanard's canardBroadcast() puts in an anonymous frame: the payload's
/// CRC (seed 0xFFFF, no signature) masked with 0x7FFE, i.e. bits 1..14 of it, so two nodes with
/// different requests rarely collide on the same CAN ID. constexpr, O(payload size).
constexpr std::uint16_t anonymous_discriminator(std::span<const std::uint8_t> payload) noexcept {
  return static_cast<std::uint16_t>((crc16_add(kCrcInitial, payload) & 0x7FFEU) >> 1U);
}

// ---------------------------------------------------------------------------------------------
// Transmit side

/// Frames a payload of `payload_size` bytes needs on classic CAN.
constexpr std::size_t frame_count(std::size_t payload_size) noexcept {
  return payload_size <= kBytesPerFrame ? 1
                                        : (payload_size + 2 + kBytesPerFrame - 1) / kBytesPerFrame;
}

/// Everything but the payload that defines an outgoing transfer (a message by default).
struct OutgoingTransfer {
  std::uint16_t data_type_id = 0;  ///< Messages 0..65535; services 0..255; anonymous 0..3.
  std::uint64_t signature = 0;     ///< Only used for multi-frame transfers.
  std::uint8_t priority = kPriorityMedium;
  std::uint8_t source_node = 0;    ///< 1..127; 0 only for kAnonymousMessage.
  std::uint8_t transfer_id = 0;    ///< Low 5 bits used.
  std::uint64_t timestamp_us = 0;  ///< Copied into every frame (e.g. the transmit deadline base).
  TransferKind kind = TransferKind::kMessage;
  std::uint8_t destination_node = 0;  ///< Services: 1..127, not the source.
  std::uint16_t discriminator = 0;    ///< Anonymous: 14 bits (anonymous_discriminator()).
};

enum class SplitStatus : std::uint8_t {
  kOk,
  kBufferTooSmall,      ///< Fewer output slots than frame_count(payload.size()); nothing written.
  kBadPriority,         ///< priority > 31.
  kBadSourceNode,       ///< source_node is 0 or > 127.
  kTooManyDataTypes,    ///< Transmitter only: its TransferIdCounters table is full.
  kBadDestinationNode,  ///< Service with destination 0, > 127 or equal to the source.
  kBadDataTypeId,       ///< Service id > 255, or anonymous id > 3 (they would be truncated).
  kAnonymousTooLong,    ///< Anonymous transfers must fit one frame (<= 7 bytes; spec 4.2.2).
};

struct SplitResult {
  SplitStatus status = SplitStatus::kOk;
  std::size_t frames = 0;  ///< Frames produced (0 unless kOk).
};

/// The status for_each_frame() would return for `t` and a payload of `payload_size` bytes
/// (kOk when the transfer is well formed). constexpr, O(1).
constexpr SplitStatus validate_transfer(const OutgoingTransfer& t,
                                        std::size_t payload_size) noexcept {
  if (t.priority > kPriorityLowest) return SplitStatus::kBadPriority;
  if (t.kind == TransferKind::kAnonymousMessage) {
    if (t.source_node != 0) return SplitStatus::kBadSourceNode;
    if (t.data_type_id > 3) return SplitStatus::kBadDataTypeId;
    if (payload_size > kBytesPerFrame) return SplitStatus::kAnonymousTooLong;
    return SplitStatus::kOk;
  }
  if (t.source_node == 0 || t.source_node > kMaxNodeId) return SplitStatus::kBadSourceNode;
  if (t.kind == TransferKind::kServiceRequest || t.kind == TransferKind::kServiceResponse) {
    if (t.data_type_id > 0xFF) return SplitStatus::kBadDataTypeId;
    if (t.destination_node == 0 || t.destination_node > kMaxNodeId ||
        t.destination_node == t.source_node) {
      return SplitStatus::kBadDestinationNode;
    }
  }
  return SplitStatus::kOk;
}

/// The CAN identifier of every frame of `t` (after validate_transfer() said kOk).
constexpr std::uint32_t can_id_of(const OutgoingTransfer& t) noexcept {
  switch (t.kind) {
    case TransferKind::kMessage:
      break;
    case TransferKind::kAnonymousMessage:
      return make_anonymous_can_id(t.priority, t.discriminator, t.data_type_id);
    case TransferKind::kServiceRequest:
    case TransferKind::kServiceResponse:
      return make_service_can_id(t.priority, static_cast<std::uint8_t>(t.data_type_id),
                                 t.kind == TransferKind::kServiceRequest, t.destination_node,
                                 t.source_node);
  }
  return make_message_can_id(t.priority, t.data_type_id, t.source_node);
}

/// Splits a transfer (message, anonymous message, service request or response) into frames,
/// calling `sink(const can::CanFrame&)` for each in transmission order. Validates first
/// (validate_transfer()), so on error the sink is never called. No heap; the sink is a template
/// parameter (no std::function). O(payload size).
template <class Sink>
SplitResult for_each_frame(const OutgoingTransfer& t, std::span<const std::uint8_t> payload,
                           Sink&& sink) {
  const SplitStatus valid = validate_transfer(t, payload.size());
  if (valid != SplitStatus::kOk) return {valid, 0};
  can::CanFrame f;
  f.id = can_id_of(t);
  f.extended = true;
  f.timestamp_us = t.timestamp_us;
  const auto tid = static_cast<std::uint8_t>(t.transfer_id & kTransferIdMask);
  if (payload.size() <= kBytesPerFrame) {
    for (std::size_t i = 0; i < payload.size(); ++i) f.data[i] = payload[i];
    f.data[payload.size()] = make_tail_byte(true, true, false, tid);
    f.dlc = static_cast<std::uint8_t>(payload.size() + 1);
    sink(static_cast<const can::CanFrame&>(f));
    return {SplitStatus::kOk, 1};
  }
  const std::uint16_t crc = transfer_crc(t.signature, payload);
  std::size_t frames = 0;
  std::size_t next = 0;
  bool toggle = false;
  while (next < payload.size()) {
    f.data = {};
    std::size_t n = 0;
    if (frames == 0) {
      f.data[0] = static_cast<std::uint8_t>(crc & 0xFFU);
      f.data[1] = static_cast<std::uint8_t>(crc >> 8U);
      n = 2;
    }
    while (n < kBytesPerFrame && next < payload.size()) f.data[n++] = payload[next++];
    f.data[n] = make_tail_byte(frames == 0, next == payload.size(), toggle, tid);
    f.dlc = static_cast<std::uint8_t>(n + 1);
    sink(static_cast<const can::CanFrame&>(f));
    ++frames;
    toggle = !toggle;
  }
  return {SplitStatus::kOk, frames};
}

/// Splits into a caller-provided array of frames. Nothing is written unless the whole transfer
/// fits (out.size() >= frame_count(payload.size())). No heap, O(payload size).
SplitResult split_transfer(const OutgoingTransfer& transfer, std::span<const std::uint8_t> payload,
                           std::span<can::CanFrame> out) noexcept;

/// Next transfer ID per session for one node: a fixed table, no heap.
///
/// The spec (4.2.1.4) wants one counter per (data type, kind, destination) session: for
/// broadcast messages that is one per data type; for service requests one per (service, server
/// node). Responses reuse the request's transfer ID and need no counter. IDs start at 0 and wrap
/// from 31 to 0.
class TransferIdCounters {
 public:
  static constexpr std::size_t kCapacity = 64;

  /// Returns the ID to use for the next message transfer of `data_type_id` and advances its
  /// counter. nullopt (and no change) when kCapacity other sessions are tracked. O(kCapacity).
  std::optional<std::uint8_t> next(std::uint16_t data_type_id) noexcept {
    return next(data_type_id, TransferKind::kMessage, 0);
  }
  /// The same for any session: `peer` is the destination of a service request (0 for
  /// messages). O(kCapacity).
  std::optional<std::uint8_t> next(std::uint16_t data_type_id, TransferKind kind,
                                   std::uint8_t peer) noexcept;

  /// The ID the next call to next() would return (0 for an untracked session). O(kCapacity).
  std::uint8_t peek(std::uint16_t data_type_id) const noexcept {
    return peek(data_type_id, TransferKind::kMessage, 0);
  }
  std::uint8_t peek(std::uint16_t data_type_id, TransferKind kind,
                    std::uint8_t peer) const noexcept;

  /// Forgets all counters (e.g. after a node restart).
  void reset() noexcept { used_ = 0; }

 private:
  struct Entry {
    std::uint16_t data_type_id;
    TransferKind kind;
    std::uint8_t peer;
    std::uint8_t next_id;
  };
  std::array<Entry, kCapacity> entries_{};
  std::size_t used_ = 0;
};

/// A node with an ID: its node ID and transfer-ID counters; encode a message (messages.hpp,
/// protocol.hpp), then `send` (broadcast), `send_request` or `send_response` splits it with the
/// right transfer ID. Value type, no heap, not thread-safe.
class Transmitter {
 public:
  /// Throws std::invalid_argument unless 1 <= source_node <= 127 (a construction-time error).
  explicit Transmitter(std::uint8_t source_node);

  /// Splits `payload` of message `type` into `out` with the next transfer ID of that type; the
  /// counter advances only when the frames were produced. `timestamp_us` is stamped on each
  /// frame. No heap, O(payload size).
  SplitResult send(const DataType& type, std::uint8_t priority,
                   std::span<const std::uint8_t> payload, std::uint64_t timestamp_us,
                   std::span<can::CanFrame> out) noexcept;

  /// A service request of `type` to `destination` with the next transfer ID of (type,
  /// destination); that ID is in `*transfer_id_out` (when not null) on kOk, for the caller's
  /// ServiceCallTable. The counter advances only when the frames were produced.
  SplitResult send_request(const DataType& type, std::uint8_t destination, std::uint8_t priority,
                           std::span<const std::uint8_t> payload, std::uint64_t timestamp_us,
                           std::span<can::CanFrame> out,
                           std::uint8_t* transfer_id_out = nullptr) noexcept;

  /// A service response of `type` to `destination`, with the transfer ID (and, by convention,
  /// the priority) of the request it answers. No counter is involved.
  SplitResult send_response(const DataType& type, std::uint8_t destination,
                            std::uint8_t transfer_id, std::uint8_t priority,
                            std::span<const std::uint8_t> payload, std::uint64_t timestamp_us,
                            std::span<can::CanFrame> out) noexcept;

  std::uint8_t source_node() const noexcept { return source_node_; }
  const TransferIdCounters& counters() const noexcept { return counters_; }
  /// Calls of send*() that produced no frames (any status but kOk).
  std::uint64_t failures() const noexcept { return failures_; }

 private:
  SplitResult send_kind(const DataType& type, TransferKind kind, std::uint8_t destination,
                        std::optional<std::uint8_t> fixed_tid, std::uint8_t priority,
                        std::span<const std::uint8_t> payload, std::uint64_t timestamp_us,
                        std::span<can::CanFrame> out, std::uint8_t* tid_out) noexcept;

  std::uint8_t source_node_;
  TransferIdCounters counters_;
  std::uint64_t failures_ = 0;
};

/// One anonymous single-frame message (a node without an ID asking for one: Allocation). The
/// discriminator is anonymous_discriminator(payload), as libcanard. kOk with the frame in
/// `*out`, or the reason (kAnonymousTooLong, kBadDataTypeId, kBadPriority) and `*out` untouched.
SplitStatus make_anonymous_frame(const DataType& type, std::uint8_t priority,
                                 std::uint8_t transfer_id, std::span<const std::uint8_t> payload,
                                 std::uint64_t timestamp_us, can::CanFrame& out) noexcept;

}  // namespace axisbench::dronecan
