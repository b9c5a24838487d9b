// Encoders of the AP_Periph sensor broadcasts (periph_sensors.hpp has the DSDL layouts and the
// files they come from). Float16 fields go through dronecan::float16_from_float_saturated, the
// conversion drivers/dronecan/src/messages.cpp uses for RawIMU (DSDL's default "saturated" cast;
// bit-exact with libcanard's canardConvertNativeFloatToFloat16 below 65504).

#include "periph_sensors.hpp"

#include "axisbench/dronecan/bits.hpp"
#include "axisbench/dronecan/float16.hpp"

namespace axisbench::emulator::periph {
namespace {

constexpr std::uint64_t kMask56 = (std::uint64_t{1} << 56U) - 1U;  // uavcan.Timestamp: truncated

std::optional<std::size_t> finish(const dronecan::BitWriter& w) noexcept {
  if (w.overflow()) return std::nullopt;
  return w.byte_length();
}

}  // namespace

std::optional<std::size_t> encode(const MagneticFieldStrength& msg,
                                  std::span<std::uint8_t> out) noexcept {
  if (msg.covariance_count > MagneticFieldStrength::kMaxCovariance) return std::nullopt;
  dronecan::BitWriter w(out);
  for (const float v : msg.magnetic_field_ga) {
    w.write_unsigned(dronecan::float16_from_float_saturated(v), 16);
  }
  // Tail array optimisation: the covariance is the last field, float16 elements: no length.
  for (std::size_t i = 0; i < msg.covariance_count; ++i) {
    w.write_unsigned(dronecan::float16_from_float_saturated(msg.covariance[i]), 16);
  }
  return finish(w);
}

std::optional<std::size_t> encode(const StaticPressure& msg, std::span<std::uint8_t> out) noexcept {
  dronecan::BitWriter w(out);
  // float32: 101325 Pa needs 17 significant bits; float16 has 11 (and tops out at 65504).
  w.write_float32(msg.static_pressure_pa);
  w.write_unsigned(dronecan::float16_from_float_saturated(msg.static_pressure_variance), 16);
  return finish(w);
}

std::optional<std::size_t> encode(const StaticTemperature& msg,
                                  std::span<std::uint8_t> out) noexcept {
  dronecan::BitWriter w(out);
  w.write_unsigned(dronecan::float16_from_float_saturated(msg.static_temperature_k), 16);
  w.write_unsigned(dronecan::float16_from_float_saturated(msg.static_temperature_variance), 16);
  return finish(w);
}

std::optional<std::size_t> encode(const Fix2& msg, std::span<std::uint8_t> out) noexcept {
  if (msg.covariance_count > Fix2::kMaxCovariance) return std::nullopt;
  dronecan::BitWriter w(out);
  w.write_unsigned(msg.timestamp_us & kMask56, 56);
  w.write_unsigned(msg.gnss_timestamp_us & kMask56, 56);
  w.write_unsigned(msg.gnss_time_standard, 3);
  w.write_unsigned(0, 13);  // void13
  w.write_unsigned(msg.num_leap_seconds, 8);
  w.write_signed(msg.longitude_deg_1e8, 37);
  w.write_signed(msg.latitude_deg_1e8, 37);
  w.write_signed(msg.height_ellipsoid_mm, 27);
  w.write_signed(msg.height_msl_mm, 27);
  for (const float v : msg.ned_velocity) w.write_float32(v);
  w.write_unsigned(msg.sats_used, 6);
  w.write_unsigned(msg.status, 2);
  w.write_unsigned(msg.mode, 4);
  w.write_unsigned(msg.sub_mode, 6);
  // Not the last field: its length goes first, in ceil(log2(36 + 1)) = 6 bits.
  w.write_unsigned(msg.covariance_count, 6);
  for (std::size_t i = 0; i < msg.covariance_count; ++i) {
    w.write_unsigned(dronecan::float16_from_float_saturated(msg.covariance[i]), 16);
  }
  w.write_unsigned(dronecan::float16_from_float_saturated(msg.pdop), 16);
  // ecef_position_velocity[<=1] is the last field: with the tail array optimisation an empty
  // array is no bits at all (AP_Periph's gps.cpp never fills it).
  return finish(w);
}

std::optional<std::size_t> encode(const GnssAuxiliary& msg, std::span<std::uint8_t> out) noexcept {
  dronecan::BitWriter w(out);
  for (const float v : {msg.gdop, msg.pdop, msg.hdop, msg.vdop, msg.tdop, msg.ndop, msg.edop}) {
    w.write_unsigned(dronecan::float16_from_float_saturated(v), 16);
  }
  w.write_unsigned(msg.sats_visible, 7);
  w.write_unsigned(msg.sats_used, 6);
  return finish(w);
}

std::optional<std::size_t> encode(const GnssStatus& msg, std::span<std::uint8_t> out) noexcept {
  dronecan::BitWriter w(out);
  w.write_unsigned(msg.error_codes, 32);
  w.write_bool(msg.healthy);
  w.write_unsigned(msg.status, 23);
  return finish(w);
}

}  // namespace axisbench::emulator::periph
