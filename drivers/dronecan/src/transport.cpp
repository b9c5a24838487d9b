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

std::optional<std::uint8_t> TransferIdCounters::next(std::uint16_t data_type_id) noexcept {
  for (std::size_t i = 0; i < used_; ++i) {
    if (entries_[i].data_type_id == data_type_id) {
      const std::uint8_t id = entries_[i].next_id;
      entries_[i].next_id = static_cast<std::uint8_t>((id + 1U) & kTransferIdMask);
      return id;
    }
  }
  if (used_ == kCapacity) return std::nullopt;
  entries_[used_++] = Entry{data_type_id, 1};
  return std::uint8_t{0};
}

std::uint8_t TransferIdCounters::peek(std::uint16_t data_type_id) const noexcept {
  for (std::size_t i = 0; i < used_; ++i) {
    if (entries_[i].data_type_id == data_type_id) return entries_[i].next_id;
  }
  return 0;
}

Transmitter::Transmitter(std::uint8_t source_node) : source_node_(source_node) {
  if (source_node == 0 || source_node > kMaxNodeId) {
    throw std::invalid_argument("dronecan: source node id must be 1..127, got " +
                                std::to_string(source_node));
  }
}

SplitResult Transmitter::send(const DataType& type, std::uint8_t priority,
                              std::span<const std::uint8_t> payload, std::uint64_t timestamp_us,
                              std::span<can::CanFrame> out) noexcept {
  // Check room before taking a transfer ID, so a failed send does not burn one.
  if (out.size() < frame_count(payload.size()) || priority > kPriorityLowest) {
    ++failures_;
    return {out.size() < frame_count(payload.size()) ? SplitStatus::kBufferTooSmall
                                                     : SplitStatus::kBadPriority,
            0};
  }
  const std::optional<std::uint8_t> tid = counters_.next(type.id);
  if (!tid) {
    ++failures_;
    return {SplitStatus::kTooManyDataTypes, 0};
  }
  OutgoingTransfer t;
  t.data_type_id = type.id;
  t.signature = type.signature;
  t.priority = priority;
  t.source_node = source_node_;
  t.transfer_id = *tid;
  t.timestamp_us = timestamp_us;
  return split_transfer(t, payload, out);
}

}  // namespace axisbench::dronecan
