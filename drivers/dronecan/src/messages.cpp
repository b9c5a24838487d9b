#include "axisbench/dronecan/messages.hpp"

#include <algorithm>
#include <bit>

#include "axisbench/dronecan/bits.hpp"
#include "axisbench/dronecan/float16.hpp"
#include "axisbench/dronecan/protocol.hpp"

namespace axisbench::dronecan {
namespace {

constexpr unsigned kCmdBits = 14;
constexpr unsigned kCmdCountBits = 5;         // ceil(log2(20 + 1))
constexpr unsigned kCovarianceCountBits = 6;  // ceil(log2(36 + 1))
constexpr std::size_t kImuFixedBits = 56 + 32 + 3 * 16 + 3 * 32 + 3 * 16 + 3 * 32;  // 376

template <class T>
T clamp_to(std::int64_t v, std::int64_t lo, std::int64_t hi) noexcept {
  return static_cast<T>(std::clamp(v, lo, hi));
}

void write_f16(BitWriter& w, float v) noexcept {
  w.write_unsigned(float16_from_float_saturated(v), 16);
}
float read_f16(BitReader& r) noexcept {
  return float_from_float16(static_cast<std::uint16_t>(r.read_unsigned(16)));
}

bool same_bits(float a, float b) noexcept {
  return std::bit_cast<std::uint32_t>(a) == std::bit_cast<std::uint32_t>(b);
}

template <std::size_t N>
bool same_bits(const std::array<float, N>& a, const std::array<float, N>& b,
               std::size_t n = N) noexcept {
  for (std::size_t i = 0; i < n && i < N; ++i) {
    if (!same_bits(a[i], b[i])) return false;
  }
  return true;
}

DecodeStatus exact_size(std::size_t bits, std::size_t payload_size) noexcept {
  const std::size_t need = (bits + 7U) / 8U;
  if (payload_size < need) return DecodeStatus::kTooShort;
  if (payload_size > need) return DecodeStatus::kTooLong;
  return DecodeStatus::kOk;
}

}  // namespace

const char* to_string(DecodeStatus status) noexcept {
  switch (status) {
    case DecodeStatus::kOk:
      return "ok";
    case DecodeStatus::kTooShort:
      return "payload too short";
    case DecodeStatus::kTooLong:
      return "payload too long";
    case DecodeStatus::kBadArrayLength:
      return "bad array length";
    case DecodeStatus::kBadUnionTag:
      return "bad union tag";
  }
  return "unknown";
}

const char* health_name(std::uint8_t health) noexcept {
  switch (health) {
    case NodeStatus::kHealthOk:
      return "ok";
    case NodeStatus::kHealthWarning:
      return "warning";
    case NodeStatus::kHealthError:
      return "error";
    case NodeStatus::kHealthCritical:
      return "critical";
    default:
      return "?";
  }
}

const char* mode_name(std::uint8_t mode) noexcept {
  switch (mode) {
    case NodeStatus::kModeOperational:
      return "operational";
    case NodeStatus::kModeInitialization:
      return "initialization";
    case NodeStatus::kModeMaintenance:
      return "maintenance";
    case NodeStatus::kModeSoftwareUpdate:
      return "software update";
    case NodeStatus::kModeOffline:
      return "offline";
    default:
      return "?";
  }
}

bool operator==(const RawCommand& a, const RawCommand& b) noexcept {
  return a.cmd_count == b.cmd_count &&
         std::equal(a.commands().begin(), a.commands().end(), b.commands().begin());
}

bool operator==(const RawImu& a, const RawImu& b) noexcept {
  return a.timestamp_us == b.timestamp_us &&
         same_bits(a.integration_interval, b.integration_interval) &&
         same_bits(a.rate_gyro_latest, b.rate_gyro_latest) &&
         same_bits(a.rate_gyro_integral, b.rate_gyro_integral) &&
         same_bits(a.accelerometer_latest, b.accelerometer_latest) &&
         same_bits(a.accelerometer_integral, b.accelerometer_integral) &&
         a.covariance_count == b.covariance_count &&
         same_bits(a.covariance, b.covariance, a.covariance_count);
}

// --- RawCommand -------------------------------------------------------------------------------

std::size_t encoded_size(const RawCommand& msg, bool tao) noexcept {
  return ((tao ? 0U : kCmdCountBits) + kCmdBits * std::size_t{msg.cmd_count} + 7U) / 8U;
}

std::optional<std::size_t> encode(const RawCommand& msg, std::span<std::uint8_t> out,
                                  bool tao) noexcept {
  if (msg.cmd_count > RawCommand::kMaxCommands) return std::nullopt;
  BitWriter w(out);
  if (!tao) w.write_unsigned(msg.cmd_count, kCmdCountBits);
  for (std::int16_t c : msg.commands()) {
    w.write_signed(clamp_to<std::int16_t>(c, RawCommand::kCmdMin, RawCommand::kCmdMax), kCmdBits);
  }
  if (w.overflow()) return std::nullopt;
  return w.byte_length();
}

DecodeStatus decode(std::span<const std::uint8_t> payload, RawCommand& out, bool tao) noexcept {
  BitReader r(payload);
  std::size_t count = 0;
  if (tao) {
    constexpr std::size_t kMaxTaoBytes = (RawCommand::kMaxCommands * kCmdBits + 7U) / 8U;  // 35
    if (payload.size() > kMaxTaoBytes) return DecodeStatus::kTooLong;
    const std::size_t bits = payload.size() * 8U;
    count = bits / kCmdBits;
    // An encoder pads with fewer than 8 bits; more left over means a torn element.
    if (count > RawCommand::kMaxCommands || bits - count * kCmdBits >= 8U) {
      return DecodeStatus::kBadArrayLength;
    }
  } else {
    if (payload.empty()) return DecodeStatus::kTooShort;
    count = r.read_unsigned(kCmdCountBits);
    if (count > RawCommand::kMaxCommands) return DecodeStatus::kBadArrayLength;
    const DecodeStatus s = exact_size(kCmdCountBits + kCmdBits * count, payload.size());
    if (s != DecodeStatus::kOk) return s;
  }
  out.cmd_count = static_cast<std::uint8_t>(count);
  for (std::size_t i = 0; i < count; ++i) {
    out.cmd[i] = static_cast<std::int16_t>(r.read_signed(kCmdBits));
  }
  return DecodeStatus::kOk;
}

// --- EscStatus --------------------------------------------------------------------------------

std::optional<std::size_t> encode(const EscStatus& msg, std::span<std::uint8_t> out) noexcept {
  BitWriter w(out);
  w.write_unsigned(msg.error_count, 32);
  write_f16(w, msg.voltage);
  write_f16(w, msg.current);
  write_f16(w, msg.temperature);
  w.write_signed(clamp_to<std::int32_t>(msg.rpm, -131072, 131071), 18);
  w.write_unsigned(std::min<std::uint8_t>(msg.power_rating_pct, 127), 7);
  w.write_unsigned(std::min<std::uint8_t>(msg.esc_index, 31), 5);
  if (w.overflow()) return std::nullopt;
  return w.byte_length();
}

DecodeStatus decode(std::span<const std::uint8_t> payload, EscStatus& out) noexcept {
  const DecodeStatus s = exact_size(110, payload.size());
  if (s != DecodeStatus::kOk) return s;
  BitReader r(payload);
  out.error_count = static_cast<std::uint32_t>(r.read_unsigned(32));
  out.voltage = read_f16(r);
  out.current = read_f16(r);
  out.temperature = read_f16(r);
  out.rpm = static_cast<std::int32_t>(r.read_signed(18));
  out.power_rating_pct = static_cast<std::uint8_t>(r.read_unsigned(7));
  out.esc_index = static_cast<std::uint8_t>(r.read_unsigned(5));
  return DecodeStatus::kOk;
}

// --- RawImu -----------------------------------------------------------------------------------

std::size_t encoded_size(const RawImu& msg, bool tao) noexcept {
  return (kImuFixedBits + (tao ? 0U : kCovarianceCountBits) +
          16U * std::size_t{msg.covariance_count} + 7U) /
         8U;
}

std::optional<std::size_t> encode(const RawImu& msg, std::span<std::uint8_t> out,
                                  bool tao) noexcept {
  if (msg.covariance_count > RawImu::kMaxCovariance) return std::nullopt;
  BitWriter w(out);
  w.write_unsigned(msg.timestamp_us & RawImu::kTimestampMask, 56);
  w.write_float32(msg.integration_interval);
  for (float v : msg.rate_gyro_latest) write_f16(w, v);
  for (float v : msg.rate_gyro_integral) w.write_float32(v);
  for (float v : msg.accelerometer_latest) write_f16(w, v);
  for (float v : msg.accelerometer_integral) w.write_float32(v);
  if (!tao) w.write_unsigned(msg.covariance_count, kCovarianceCountBits);
  for (std::size_t i = 0; i < msg.covariance_count; ++i) write_f16(w, msg.covariance[i]);
  if (w.overflow()) return std::nullopt;
  return w.byte_length();
}

DecodeStatus decode(std::span<const std::uint8_t> payload, RawImu& out, bool tao) noexcept {
  if (payload.size() * 8U < kImuFixedBits + (tao ? 0U : kCovarianceCountBits)) {
    return DecodeStatus::kTooShort;
  }
  if (payload.size() > RawImu::kMaxEncodedSize) return DecodeStatus::kTooLong;
  BitReader r(payload);
  out.timestamp_us = r.read_unsigned(56);
  out.integration_interval = r.read_float32();
  for (float& v : out.rate_gyro_latest) v = read_f16(r);
  for (float& v : out.rate_gyro_integral) v = r.read_float32();
  for (float& v : out.accelerometer_latest) v = read_f16(r);
  for (float& v : out.accelerometer_integral) v = r.read_float32();
  std::size_t count = 0;
  if (tao) {
    const std::size_t rest = r.bits_remaining();
    count = rest / 16U;
    if (count > RawImu::kMaxCovariance || rest % 16U != 0) return DecodeStatus::kBadArrayLength;
  } else {
    count = r.read_unsigned(kCovarianceCountBits);
    if (count > RawImu::kMaxCovariance) return DecodeStatus::kBadArrayLength;
    const DecodeStatus s =
        exact_size(kImuFixedBits + kCovarianceCountBits + 16U * count, payload.size());
    if (s != DecodeStatus::kOk) return s;
  }
  out.covariance_count = static_cast<std::uint8_t>(count);
  for (std::size_t i = 0; i < count; ++i) out.covariance[i] = read_f16(r);
  return DecodeStatus::kOk;
}

// --- NodeStatus -------------------------------------------------------------------------------

std::optional<std::size_t> encode(const NodeStatus& msg, std::span<std::uint8_t> out) noexcept {
  BitWriter w(out);
  w.write_unsigned(msg.uptime_sec, 32);
  w.write_unsigned(std::min<std::uint8_t>(msg.health, 3), 2);
  w.write_unsigned(std::min<std::uint8_t>(msg.mode, 7), 3);
  w.write_unsigned(std::min<std::uint8_t>(msg.sub_mode, 7), 3);
  w.write_unsigned(msg.vendor_specific_status_code, 16);
  if (w.overflow()) return std::nullopt;
  return w.byte_length();
}

DecodeStatus decode(std::span<const std::uint8_t> payload, NodeStatus& out) noexcept {
  const DecodeStatus s = exact_size(56, payload.size());
  if (s != DecodeStatus::kOk) return s;
  BitReader r(payload);
  out.uptime_sec = static_cast<std::uint32_t>(r.read_unsigned(32));
  out.health = static_cast<std::uint8_t>(r.read_unsigned(2));
  out.mode = static_cast<std::uint8_t>(r.read_unsigned(3));
  out.sub_mode = static_cast<std::uint8_t>(r.read_unsigned(3));
  out.vendor_specific_status_code = static_cast<std::uint16_t>(r.read_unsigned(16));
  return DecodeStatus::kOk;
}

std::array<DataType, 4> bench_data_types(const MessageIds& ids) noexcept {
  std::array<DataType, 4> t{RawCommand::kType, EscStatus::kType, RawImu::kType, NodeStatus::kType};
  t[0].id = ids.raw_command;
  t[1].id = ids.esc_status;
  t[2].id = ids.raw_imu;
  t[3].id = ids.node_status;
  return t;
}

std::array<DataType, 6> named_data_types() noexcept {
  return {kMagneticFieldStrengthType, kStaticPressureType, kStaticTemperatureType, kGnssFix2Type,
          kGnssAuxiliaryType,         kGnssStatusType};
}

std::string_view standard_message_name(std::uint16_t id) noexcept {
  for (const DataType& t : bench_data_types())
    if (t.id == id) return t.name;
  for (const DataType& t : protocol_data_types())
    if (!t.service && t.id == id) return t.name;
  for (const DataType& t : named_data_types())
    if (t.id == id) return t.name;
  return {};
}

}  // namespace axisbench::dronecan
