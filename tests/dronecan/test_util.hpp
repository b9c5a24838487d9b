// Helpers shared by the DroneCAN tests.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "axisbench/can/frame.hpp"

namespace axisbench::dronecan::testing {

inline std::vector<std::uint8_t> unhex(std::string_view s) {
  std::vector<std::uint8_t> out;
  for (std::size_t i = 0; i + 1 < s.size(); i += 2) {
    out.push_back(static_cast<std::uint8_t>(std::stoul(std::string(s.substr(i, 2)), nullptr, 16)));
  }
  return out;
}

inline std::string hex(std::span<const std::uint8_t> bytes) {
  static constexpr char kHex[] = "0123456789abcdef";
  std::string s;
  for (std::uint8_t b : bytes) {
    s += kHex[b >> 4];
    s += kHex[b & 0xFU];
  }
  return s;
}

/// A frame as the references print it: 29-bit id and data bytes in hex.
struct GoldenFrame {
  std::uint32_t id;
  const char* data;
};

inline can::CanFrame to_frame(const GoldenFrame& g, std::uint64_t timestamp_us = 0) {
  const auto bytes = unhex(g.data);
  return can::CanFrame::make(g.id, bytes, true, timestamp_us);
}

}  // namespace axisbench::dronecan::testing
