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
struct DataType {
  std::uint16_t id = 0;
  std::uint64_t signature = 0;
  std::size_t max_payload = 0;
  std::string_view name{};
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
constexpr std::array<std::uint16_t, 256> make_crc_table() noexcept {
  std::array<std::uint16_t, 256> t{};
  for (unsigned i = 0; i < 256; ++i) {
    unsigned c = i << 8U;  // unsigned throughout: a uint16_t would be promoted to int by <<
    for (int k = 0; k < 8; ++k) c = ((c & 0x8000U) != 0 ? (c << 1U) ^ 0x1021U : c << 1U) & 0xFFFFU;
    t[i] = static_cast<std::uint16_t>(c);
  }
  return t;
}
inline constexpr std::array<std::uint16_t, 256> kCrcTable = make_crc_table();
}  // namespace detail

inline constexpr std::uint16_t kCrcInitial = 0xFFFF;

/// Adds bytes to a running CRC. Table-driven, O(n), constexpr.
constexpr std::uint16_t crc16_add(std::uint16_t crc, std::span<const std::uint8_t> bytes) noexcept {
  for (std::uint8_t b : bytes) {
    crc = static_cast<std::uint16_t>((crc << 8U) ^ detail::kCrcTable[((crc >> 8U) ^ b) & 0xFFU]);
  }
  return crc;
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

// ---------------------------------------------------------------------------------------------
// Transmit side

/// Frames a payload of `payload_size` bytes needs on classic CAN.
constexpr std::size_t frame_count(std::size_t payload_size) noexcept {
  return payload_size <= kBytesPerFrame ? 1
                                        : (payload_size + 2 + kBytesPerFrame - 1) / kBytesPerFrame;
}

/// Everything but the payload that defines an outgoing message transfer.
struct OutgoingTransfer {
  std::uint16_t data_type_id = 0;
  std::uint64_t signature = 0;  ///< Only used for multi-frame transfers.
  std::uint8_t priority = kPriorityMedium;
  std::uint8_t source_node = 0;    ///< 1..127 (anonymous transfers are not produced).
  std::uint8_t transfer_id = 0;    ///< Low 5 bits used.
  std::uint64_t timestamp_us = 0;  ///< Copied into every frame (e.g. the transmit deadline base).
};

enum class SplitStatus : std::uint8_t {
  kOk,
  kBufferTooSmall,    ///< Fewer output slots than frame_count(payload.size()); nothing written.
  kBadPriority,       ///< priority > 31.
  kBadSourceNode,     ///< source_node is 0 or > 127.
  kTooManyDataTypes,  ///< Transmitter only: its TransferIdCounters table is full.
};

struct SplitResult {
  SplitStatus status = SplitStatus::kOk;
  std::size_t frames = 0;  ///< Frames produced (0 unless kOk).
};

/// Splits a message transfer into frames, calling `sink(const can::CanFrame&)` for each in
/// transmission order. Validates first, so on error the sink is never called. No heap; the sink
/// is a template parameter (no std::function). O(payload size).
template <class Sink>
SplitResult for_each_frame(const OutgoingTransfer& t, std::span<const std::uint8_t> payload,
                           Sink&& sink) {
  if (t.priority > kPriorityLowest) return {SplitStatus::kBadPriority, 0};
  if (t.source_node == 0 || t.source_node > kMaxNodeId) return {SplitStatus::kBadSourceNode, 0};
  can::CanFrame f;
  f.id = make_message_can_id(t.priority, t.data_type_id, t.source_node);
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

/// Next transfer ID per data type for one publishing node: a fixed table, no heap.
///
/// The spec wants one counter per (data type, destination) session; for broadcast messages that
/// is one per data type. IDs start at 0 and wrap from 31 to 0.
class TransferIdCounters {
 public:
  static constexpr std::size_t kCapacity = 16;

  /// Returns the ID to use for the next transfer of `data_type_id` and advances its counter.
  /// nullopt (and no change) when kCapacity other data types are already tracked. O(kCapacity).
  std::optional<std::uint8_t> next(std::uint16_t data_type_id) noexcept;

  /// The ID the next call to next() would return (0 for an untracked type). O(kCapacity).
  std::uint8_t peek(std::uint16_t data_type_id) const noexcept;

  /// Forgets all counters (e.g. after a node restart).
  void reset() noexcept { used_ = 0; }

 private:
  struct Entry {
    std::uint16_t data_type_id;
    std::uint8_t next_id;
  };
  std::array<Entry, kCapacity> entries_{};
  std::size_t used_ = 0;
};

/// A publishing node: its node ID and transfer-ID counters; encode a message (messages.hpp),
/// then `send` splits it with the right transfer ID. Value type, no heap, not thread-safe.
class Transmitter {
 public:
  /// Throws std::invalid_argument unless 1 <= source_node <= 127 (a construction-time error).
  explicit Transmitter(std::uint8_t source_node);

  /// Splits `payload` of `type` into `out` with the next transfer ID of that type; the counter
  /// advances only when the frames were produced. `timestamp_us` is stamped on each frame.
  /// No heap, O(payload size).
  SplitResult send(const DataType& type, std::uint8_t priority,
                   std::span<const std::uint8_t> payload, std::uint64_t timestamp_us,
                   std::span<can::CanFrame> out) noexcept;

  std::uint8_t source_node() const noexcept { return source_node_; }
  const TransferIdCounters& counters() const noexcept { return counters_; }
  /// Calls of send() that produced no frames (any status but kOk).
  std::uint64_t failures() const noexcept { return failures_; }

 private:
  std::uint8_t source_node_;
  TransferIdCounters counters_;
  std::uint64_t failures_ = 0;
};

}  // namespace axisbench::dronecan
