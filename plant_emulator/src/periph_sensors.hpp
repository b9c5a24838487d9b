#pragma once
// The sensor broadcasts of the emulated AP_Periph IMU board besides RawIMU and NodeStatus:
// what a universal AP_Periph board sends out of the box (magnetometer, barometer, GNSS). Private
// to plant_emulator/src (periph_board.cpp sends them; the tests check the bytes).
//
// Each encoder is a pure function of a struct of values into a caller-owned byte span, with the
// project's BitWriter and float16 conversion (drivers/dronecan: bits.hpp, float16.hpp): no
// allocation. It returns the payload length, or nullopt when `out` is too small or a count is
// beyond its DSDL bound. Layouts from dronecan/DSDL@04e0e818b06c180eb1720fcdf16484d0f12895ee
// (the submodule pin of ArduPilot master; the files are unchanged at b4653c7a, 2026-02-05).
// Each payload is a top-level message, so the tail array optimisation applies: its LAST field,
// when it is a dynamic array of elements of 8 bits or more, has no length prefix (its length is
// what is left of the payload); every other dynamic array has one.
//
// The data types (IDs, signatures, max sizes) are the codec's (dronecan::named_data_types(),
// messages.hpp), which the bench reassembles: the signatures were computed from those DSDL
// files with pydronecan's dsdl parser (dronecan/pydronecan@08cda37a,
// get_data_type_signature()); they match the *_SIGNATURE macros of the dsdlc-generated C
// headers the firmware builds with (e.g. UAVCAN_EQUIPMENT_GNSS_FIX2_SIGNATURE
// 0xCA41E7000F37435F).

#include <array>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <span>

#include "axisbench/dronecan/messages.hpp"
#include "axisbench/dronecan/transport.hpp"

namespace axisbench::emulator::periph {

// --- uavcan.equipment.ahrs.MagneticFieldStrength (1001) -------------------------------------
// uavcan/equipment/ahrs/1001.MagneticFieldStrength.uavcan:
//   float16[3] magnetic_field_ga
//   float16[<=9] magnetic_field_covariance      (last field: no length prefix)
struct MagneticFieldStrength {
  static constexpr dronecan::DataType kType = dronecan::kMagneticFieldStrengthType;
  static constexpr std::size_t kMaxCovariance = 9;
  static constexpr std::size_t kMaxEncodedSize = 25;  // (48 + 9 * 16) / 8 = 24, DSDL max 196 bits
  std::array<float, 3> magnetic_field_ga{};
  std::array<float, kMaxCovariance> covariance{};
  std::uint8_t covariance_count = 0;
};

// --- uavcan.equipment.air_data.StaticPressure (1028) ----------------------------------------
// uavcan/equipment/air_data/1028.StaticPressure.uavcan:
//   float32 static_pressure                 # Pascal
//   float16 static_pressure_variance        # Pascal^2
struct StaticPressure {
  static constexpr dronecan::DataType kType = dronecan::kStaticPressureType;
  static constexpr std::size_t kMaxEncodedSize = 6;
  float static_pressure_pa = 0.0F;
  float static_pressure_variance = 0.0F;
};

// --- uavcan.equipment.air_data.StaticTemperature (1029) -------------------------------------
// uavcan/equipment/air_data/1029.StaticTemperature.uavcan:
//   float16 static_temperature              # Kelvin
//   float16 static_temperature_variance     # Kelvin^2
struct StaticTemperature {
  static constexpr dronecan::DataType kType = dronecan::kStaticTemperatureType;
  static constexpr std::size_t kMaxEncodedSize = 4;
  float static_temperature_k = 0.0F;
  float static_temperature_variance = 0.0F;
};

// --- uavcan.equipment.gnss.Fix2 (1063) ------------------------------------------------------
// uavcan/equipment/gnss/1063.Fix2.uavcan (uavcan.Timestamp is "truncated uint56 usec"):
//   uavcan.Timestamp timestamp, gnss_timestamp; uint3 gnss_time_standard; void13;
//   uint8 num_leap_seconds; int37 longitude_deg_1e8, latitude_deg_1e8;
//   int27 height_ellipsoid_mm, height_msl_mm; float32[3] ned_velocity; uint6 sats_used;
//   uint2 status; uint4 mode; uint6 sub_mode;
//   float16[<=36] covariance                    (not last: 6-bit length prefix)
//   float16 pdop
//   ECEFPositionVelocity[<=1] ecef_position_velocity   (last: no prefix; never sent here)
// 400 bits with no covariance; AP_Periph sends 6 covariance entries: 496 bits, 62 bytes.
struct Fix2 {
  static constexpr dronecan::DataType kType = dronecan::kGnssFix2Type;
  static constexpr std::uint8_t kTimeStandardNone = 0;
  static constexpr std::uint8_t kTimeStandardUtc = 2;
  static constexpr std::uint8_t kStatusNoFix = 0;
  static constexpr std::uint8_t kStatus3dFix = 3;
  static constexpr std::uint8_t kModeSingle = 0;
  static constexpr std::size_t kMaxCovariance = 36;
  /// Without the ECEF element (the encoder writes none): (400 + 36 * 16) / 8.
  static constexpr std::size_t kMaxEncodedSize = 122;
  std::uint64_t timestamp_us = 0;       ///< 56 bits kept
  std::uint64_t gnss_timestamp_us = 0;  ///< 56 bits kept
  std::uint8_t gnss_time_standard = kTimeStandardNone;
  std::uint8_t num_leap_seconds = 0;
  std::int64_t longitude_deg_1e8 = 0;  ///< 37 bits kept (two's complement)
  std::int64_t latitude_deg_1e8 = 0;
  std::int32_t height_ellipsoid_mm = 0;  ///< 27 bits kept
  std::int32_t height_msl_mm = 0;
  std::array<float, 3> ned_velocity{};
  std::uint8_t sats_used = 0;
  std::uint8_t status = kStatusNoFix;
  std::uint8_t mode = kModeSingle;
  std::uint8_t sub_mode = 0;
  std::array<float, kMaxCovariance> covariance{};
  std::uint8_t covariance_count = 0;
  float pdop = 0.0F;
};

// --- uavcan.equipment.gnss.Auxiliary (1061) -------------------------------------------------
// uavcan/equipment/gnss/1061.Auxiliary.uavcan:
//   float16 gdop, pdop, hdop, vdop, tdop, ndop, edop; uint7 sats_visible; uint6 sats_used
// 125 bits: 16 bytes, the last 3 bits padding (so two frames plus a third: multi-frame).
struct GnssAuxiliary {
  static constexpr dronecan::DataType kType = dronecan::kGnssAuxiliaryType;
  static constexpr std::size_t kMaxEncodedSize = 16;
  float gdop = 0.0F, pdop = 0.0F, hdop = 0.0F, vdop = 0.0F, tdop = 0.0F, ndop = 0.0F, edop = 0.0F;
  std::uint8_t sats_visible = 0;
  std::uint8_t sats_used = 0;
};

// --- ardupilot.gnss.Status (20003) ----------------------------------------------------------
// ardupilot/gnss/20003.Status.uavcan:
//   uint32 error_codes; bool healthy; uint23 status (STATUS_LOGGING = 1, STATUS_ARMABLE = 2)
struct GnssStatus {
  static constexpr dronecan::DataType kType = dronecan::kGnssStatusType;
  static constexpr std::size_t kMaxEncodedSize = 7;
  static constexpr std::uint32_t kStatusLogging = 1;
  static constexpr std::uint32_t kStatusArmable = 2;
  std::uint32_t error_codes = 0;
  bool healthy = false;
  std::uint32_t status = 0;  ///< 23 bits kept
};

std::optional<std::size_t> encode(const MagneticFieldStrength& msg,
                                  std::span<std::uint8_t> out) noexcept;
std::optional<std::size_t> encode(const StaticPressure& msg, std::span<std::uint8_t> out) noexcept;
std::optional<std::size_t> encode(const StaticTemperature& msg,
                                  std::span<std::uint8_t> out) noexcept;
std::optional<std::size_t> encode(const Fix2& msg, std::span<std::uint8_t> out) noexcept;
std::optional<std::size_t> encode(const GnssAuxiliary& msg, std::span<std::uint8_t> out) noexcept;
std::optional<std::size_t> encode(const GnssStatus& msg, std::span<std::uint8_t> out) noexcept;

}  // namespace axisbench::emulator::periph
