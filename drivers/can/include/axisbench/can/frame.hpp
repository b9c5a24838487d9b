// Classic CAN frame: the unit every transport, log and codec in axisbench exchanges.
#pragma once

#include <algorithm>
#include <array>
#include <cstddef>
#include <cstdint>
#include <span>

namespace axisbench::can {

inline constexpr std::uint32_t kStandardIdMask = 0x7FFU;
inline constexpr std::uint32_t kExtendedIdMask = 0x1FFFFFFFU;
inline constexpr std::size_t kMaxDataLength = 8;

/// One classic CAN data frame (no CAN FD, no remote or error frames).
///
/// A plain value type: no heap, trivially copyable, 24 bytes. Bytes of `data` at index >= `dlc`
/// carry no meaning and are ignored by `operator==`; builders keep them zero.
/// `timestamp_us` is the receive (or transmit) time in monotonic microseconds, as stamped by the
/// transport; logs may carry wall-clock microseconds in the same field (see candump.hpp).
struct CanFrame {
  std::uint32_t id = 0;  ///< 11-bit (standard) or 29-bit (extended) identifier, no flags.
  bool extended = true;  ///< true: 29-bit identifier. DroneCAN uses extended frames only.
  std::uint8_t dlc = 0;  ///< Number of valid bytes in `data`, 0..8.
  std::array<std::uint8_t, kMaxDataLength> data{};
  std::uint64_t timestamp_us = 0;

  /// Builds a frame from `bytes`. Precondition: bytes.size() <= 8; extra bytes are dropped (dlc is
  /// clamped to 8) rather than overrunning `data`. O(dlc), no heap.
  static constexpr CanFrame make(std::uint32_t id, std::span<const std::uint8_t> bytes,
                                 bool extended = true, std::uint64_t timestamp_us = 0) noexcept {
    CanFrame f;
    f.id = id;
    f.extended = extended;
    f.dlc = static_cast<std::uint8_t>(std::min(bytes.size(), kMaxDataLength));
    std::copy_n(bytes.begin(), f.dlc, f.data.begin());
    f.timestamp_us = timestamp_us;
    return f;
  }

  /// The valid bytes, a view into this frame (lives as long as the frame).
  constexpr std::span<const std::uint8_t> payload() const noexcept {
    return {data.data(), std::min<std::size_t>(dlc, kMaxDataLength)};
  }

  /// True when the identifier fits its width and dlc <= 8.
  constexpr bool valid() const noexcept {
    return dlc <= kMaxDataLength && (id & ~(extended ? kExtendedIdMask : kStandardIdMask)) == 0;
  }

  /// Equal identifiers, widths, lengths, valid bytes and timestamps.
  friend constexpr bool operator==(const CanFrame& a, const CanFrame& b) noexcept {
    return a.id == b.id && a.extended == b.extended && a.dlc == b.dlc &&
           a.timestamp_us == b.timestamp_us &&
           std::equal(a.payload().begin(), a.payload().end(), b.payload().begin());
  }
};

/// Same as `==` but ignoring timestamps: what "the same frame on the wire" means.
constexpr bool same_content(const CanFrame& a, const CanFrame& b) noexcept {
  return a.id == b.id && a.extended == b.extended && a.dlc == b.dlc &&
         std::equal(a.payload().begin(), a.payload().end(), b.payload().begin());
}

}  // namespace axisbench::can
