#include "axisbench/dronecan/transport.hpp"

#include <stdexcept>
#include <string>

namespace axisbench::dronecan {

SplitResult split_transfer(const OutgoingTransfer& transfer, std::span<const std::uint8_t> payload,
                           std::span<can::CanFrame> out) noexcept {
  if (out.size() < frame_count(payload.size())) return {SplitStatus::kBufferTooSmall, 0};
  std::size_t i = 0;
  return for_each_frame(transfer, payload, [&](const can::CanFrame& f) { out[i++] = f; });
}

std::optional<std::uint8_t> TransferIdCounters::next(std::uint16_t data_type_id, TransferKind kind,
                                                     std::uint8_t peer) noexcept {
  for (std::size_t i = 0; i < used_; ++i) {
    Entry& e = entries_[i];
    if (e.data_type_id == data_type_id && e.kind == kind && e.peer == peer) {
      const std::uint8_t id = e.next_id;
      e.next_id = static_cast<std::uint8_t>((id + 1U) & kTransferIdMask);
      return id;
    }
  }
  if (used_ == kCapacity) return std::nullopt;
  entries_[used_++] = Entry{data_type_id, kind, peer, 1};
  return std::uint8_t{0};
}

std::uint8_t TransferIdCounters::peek(std::uint16_t data_type_id, TransferKind kind,
                                      std::uint8_t peer) const noexcept {
  for (std::size_t i = 0; i < used_; ++i) {
    const Entry& e = entries_[i];
    if (e.data_type_id == data_type_id && e.kind == kind && e.peer == peer) return e.next_id;
  }
  return 0;
}

Transmitter::Transmitter(std::uint8_t source_node) : source_node_(source_node) {
  if (source_node == 0 || source_node > kMaxNodeId) {
    throw std::invalid_argument("dronecan: source node id must be 1..127, got " +
                                std::to_string(source_node));
  }
}

SplitResult Transmitter::send_kind(const DataType& type, TransferKind kind,
                                   std::uint8_t destination, std::optional<std::uint8_t> fixed_tid,
                                   std::uint8_t priority, std::span<const std::uint8_t> payload,
                                   std::uint64_t timestamp_us, std::span<can::CanFrame> out,
                                   std::uint8_t* tid_out) noexcept {
  OutgoingTransfer t;
  t.data_type_id = type.id;
  t.signature = type.signature;
  t.priority = priority;
  t.source_node = source_node_;
  t.timestamp_us = timestamp_us;
  t.kind = kind;
  t.destination_node = destination;
  // Check everything before taking a transfer ID, so a failed send does not burn one.
  SplitStatus status = out.size() < frame_count(payload.size())
                           ? SplitStatus::kBufferTooSmall
                           : validate_transfer(t, payload.size());
  if (status == SplitStatus::kOk && !fixed_tid) {
    const std::uint8_t peer = kind == TransferKind::kMessage ? 0 : destination;
    fixed_tid = counters_.next(type.id, kind, peer);
    if (!fixed_tid) status = SplitStatus::kTooManyDataTypes;
  }
  if (status != SplitStatus::kOk) {
    ++failures_;
    return {status, 0};
  }
  t.transfer_id = *fixed_tid;
  if (tid_out != nullptr) *tid_out = static_cast<std::uint8_t>(*fixed_tid & kTransferIdMask);
  return split_transfer(t, payload, out);
}

SplitResult Transmitter::send(const DataType& type, std::uint8_t priority,
                              std::span<const std::uint8_t> payload, std::uint64_t timestamp_us,
                              std::span<can::CanFrame> out) noexcept {
  return send_kind(type, TransferKind::kMessage, 0, std::nullopt, priority, payload, timestamp_us,
                   out, nullptr);
}

SplitResult Transmitter::send_request(const DataType& type, std::uint8_t destination,
                                      std::uint8_t priority, std::span<const std::uint8_t> payload,
                                      std::uint64_t timestamp_us, std::span<can::CanFrame> out,
                                      std::uint8_t* transfer_id_out) noexcept {
  return send_kind(type, TransferKind::kServiceRequest, destination, std::nullopt, priority,
                   payload, timestamp_us, out, transfer_id_out);
}

SplitResult Transmitter::send_response(const DataType& type, std::uint8_t destination,
                                       std::uint8_t transfer_id, std::uint8_t priority,
                                       std::span<const std::uint8_t> payload,
                                       std::uint64_t timestamp_us,
                                       std::span<can::CanFrame> out) noexcept {
  return send_kind(type, TransferKind::kServiceResponse, destination, transfer_id, priority,
                   payload, timestamp_us, out, nullptr);
}

SplitStatus make_anonymous_frame(const DataType& type, std::uint8_t priority,
                                 std::uint8_t transfer_id, std::span<const std::uint8_t> payload,
                                 std::uint64_t timestamp_us, can::CanFrame& out) noexcept {
  OutgoingTransfer t;
  t.kind = TransferKind::kAnonymousMessage;
  t.data_type_id = type.id;
  t.signature = type.signature;
  t.priority = priority;
  t.transfer_id = transfer_id;
  t.timestamp_us = timestamp_us;
  t.discriminator = anonymous_discriminator(payload);
  return for_each_frame(t, payload, [&](const can::CanFrame& f) { out = f; }).status;
}

}  // namespace axisbench::dronecan
