// The DroneCAN messages the bench uses, as plain structs with encode/decode, laid out as the
// public DSDL (github.com/dronecan/DSDL) defines them. Signatures are the DSDL data type
// signatures (as computed by pydronecan from the definitions). Data type IDs here are the
// defaults; the config may choose others, so every API takes the id from a `DataType`.
//
// Encoding follows the DSDL defaults: integer and float16 fields use the "saturated" cast mode
// (values are clamped to the field's range; float16 keeps inf/NaN, see float16.hpp); the
// uint56 timestamp is "truncated" (masked). On classic CAN the last dynamic array of a message
// uses tail array optimization (no length prefix, the length follows from the payload size),
// hence the `tao` parameters, true by default; pass false for the non-TAO layout (CAN FD, or a
// message nested inside another).
//
// Decoding checks lengths exactly: a payload must be exactly as long as its fields (rounded up
// to a byte), as libcanard's generated decoders require.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <span>

#include "axisbench/dronecan/transport.hpp"

namespace axisbench::dronecan {

enum class DecodeStatus : std::uint8_t {
  kOk,
  kTooShort,        ///< Fewer bytes than the fields need.
  kTooLong,         ///< More bytes than the fields use.
  kBadArrayLength,  ///< A dynamic array longer than its DSDL bound, or a TAO payload whose size
                    ///< is not a whole number of elements plus padding.
  kBadUnionTag,     ///< A union tag with no field (protocol.hpp).
};

const char* to_string(DecodeStatus status) noexcept;

/// uavcan.equipment.esc.RawCommand (default id 1030): `int14[<=20] cmd`, one setpoint per ESC
/// index, normalized into [-8192, 8191].
struct RawCommand {
  static constexpr DataType kType{1030, 0x217F5C87D7EC951DULL, 36,
                                  "uavcan.equipment.esc.RawCommand"};
  static constexpr std::size_t kMaxCommands = 20;
  static constexpr std::int16_t kCmdMin = -8192;
  static constexpr std::int16_t kCmdMax = 8191;
  /// Buffer size that always suffices for encode().
  static constexpr std::size_t kMaxEncodedSize = 36;

  std::array<std::int16_t, kMaxCommands> cmd{};
  std::uint8_t cmd_count = 0;  ///< Valid entries of `cmd`.

  std::span<const std::int16_t> commands() const noexcept { return {cmd.data(), cmd_count}; }
  friend bool operator==(const RawCommand& a, const RawCommand& b) noexcept;
};

/// uavcan.equipment.esc.Status (default id 1034), 14 bytes.
struct EscStatus {
  static constexpr DataType kType{1034, 0xA9AF28AEA2FBB254ULL, 14, "uavcan.equipment.esc.Status"};
  static constexpr std::size_t kMaxEncodedSize = 14;

  std::uint32_t error_count = 0;
  float voltage = 0;                  ///< V (float16 on the wire)
  float current = 0;                  ///< A, negative when braking regeneratively (float16)
  float temperature = 0;              ///< K (float16)
  std::int32_t rpm = 0;               ///< int18: [-131072, 131071]
  std::uint8_t power_rating_pct = 0;  ///< uint7: 0..127
  std::uint8_t esc_index = 0;         ///< uint5: 0..31, index into RawCommand::cmd

  friend bool operator==(const EscStatus&, const EscStatus&) noexcept = default;
};

/// uavcan.equipment.ahrs.RawIMU (default id 1003): 47 bytes + 2 per covariance entry.
struct RawImu {
  static constexpr DataType kType{1003, 0x8280632C40E574B5ULL, 120, "uavcan.equipment.ahrs.RawIMU"};
  static constexpr std::size_t kMaxCovariance = 36;
  static constexpr std::size_t kMaxEncodedSize = 120;
  static constexpr std::uint64_t kTimestampMask = (std::uint64_t{1} << 56U) - 1U;

  std::uint64_t timestamp_us = 0;  ///< uavcan.Timestamp: uint56, bus time base; 0 = unknown
  float integration_interval = 0;  ///< s; <= 0 when the integrals are not valid
  std::array<float, 3> rate_gyro_latest{};         ///< rad/s (float16)
  std::array<float, 3> rate_gyro_integral{};       ///< rad
  std::array<float, 3> accelerometer_latest{};     ///< m/s^2 (float16)
  std::array<float, 3> accelerometer_integral{};   ///< m/s
  std::array<float, kMaxCovariance> covariance{};  ///< float16[<=36]
  std::uint8_t covariance_count = 0;

  friend bool operator==(const RawImu& a, const RawImu& b) noexcept;
};

/// uavcan.protocol.NodeStatus (default id 341), 7 bytes, sent by every node at 1 Hz or more.
struct NodeStatus {
  static constexpr DataType kType{341, 0x0F0868D0C1A7C6F1ULL, 7, "uavcan.protocol.NodeStatus"};
  static constexpr std::size_t kMaxEncodedSize = 7;

  static constexpr std::uint8_t kHealthOk = 0;
  static constexpr std::uint8_t kHealthWarning = 1;
  static constexpr std::uint8_t kHealthError = 2;
  static constexpr std::uint8_t kHealthCritical = 3;
  static constexpr std::uint8_t kModeOperational = 0;
  static constexpr std::uint8_t kModeInitialization = 1;
  static constexpr std::uint8_t kModeMaintenance = 2;
  static constexpr std::uint8_t kModeSoftwareUpdate = 3;
  static constexpr std::uint8_t kModeOffline = 7;

  std::uint32_t uptime_sec = 0;
  std::uint8_t health = kHealthOk;       ///< uint2
  std::uint8_t mode = kModeOperational;  ///< uint3
  std::uint8_t sub_mode = 0;             ///< uint3
  std::uint16_t vendor_specific_status_code = 0;

  friend bool operator==(const NodeStatus&, const NodeStatus&) noexcept = default;
};

/// "ok", "warning", "error", "critical" (NodeStatus health), "?" beyond: the one text of a
/// health, for the console, session.log and session.json alike.
const char* health_name(std::uint8_t health) noexcept;
/// "operational", "initialization", "maintenance", "software update", "offline" (NodeStatus
/// mode), "?" beyond.
const char* mode_name(std::uint8_t mode) noexcept;

// Encoders write the payload into `out` and return its size in bytes, or nullopt (with `out`
// partly written) when `out` is too small or an array count exceeds its bound. A buffer of
// T::kMaxEncodedSize always suffices. No heap, O(payload size).
std::optional<std::size_t> encode(const RawCommand& msg, std::span<std::uint8_t> out,
                                  bool tao = true) noexcept;
std::optional<std::size_t> encode(const EscStatus& msg, std::span<std::uint8_t> out) noexcept;
std::optional<std::size_t> encode(const RawImu& msg, std::span<std::uint8_t> out,
                                  bool tao = true) noexcept;
std::optional<std::size_t> encode(const NodeStatus& msg, std::span<std::uint8_t> out) noexcept;

/// Payload size encode() would produce. O(1).
std::size_t encoded_size(const RawCommand& msg, bool tao = true) noexcept;
std::size_t encoded_size(const RawImu& msg, bool tao = true) noexcept;

// Decoders fill `out` from a complete transfer payload. On any status but kOk `out` is
// unspecified. No heap, O(payload size).
DecodeStatus decode(std::span<const std::uint8_t> payload, RawCommand& out,
                    bool tao = true) noexcept;
DecodeStatus decode(std::span<const std::uint8_t> payload, EscStatus& out) noexcept;
DecodeStatus decode(std::span<const std::uint8_t> payload, RawImu& out, bool tao = true) noexcept;
DecodeStatus decode(std::span<const std::uint8_t> payload, NodeStatus& out) noexcept;

/// The four data types with the given ids (defaults: the DSDL ones), for registration with the
/// Reassembler. The ids come from the config.
struct MessageIds {
  std::uint16_t raw_command = RawCommand::kType.id;
  std::uint16_t esc_status = EscStatus::kType.id;
  std::uint16_t raw_imu = RawImu::kType.id;
  std::uint16_t node_status = NodeStatus::kType.id;
};

std::array<DataType, 4> bench_data_types(const MessageIds& ids = {}) noexcept;

/// Broadcast types a rig's boards send that the bench reassembles (CRC checked) and names but
/// does not decode: what a universal AP_Periph board sends out of the box besides NodeStatus
/// and RawIMU (magnetometer, barometer, GNSS; Tools/AP_Periph compass.cpp, baro.cpp, gps.cpp).
/// IDs and max sizes from dronecan/DSDL@04e0e818 (uavcan/equipment/ahrs/
/// 1001.MagneticFieldStrength.uavcan, air_data/1028.StaticPressure, 1029.StaticTemperature,
/// gnss/1063.Fix2, 1061.Auxiliary, ardupilot/gnss/20003.Status); signatures computed from them
/// with pydronecan's parser, equal to the firmware's generated *_SIGNATURE macros.
inline constexpr DataType kMagneticFieldStrengthType{1001, 0xE2A7D4A9460BC2F2ULL, 25,
                                                     "uavcan.equipment.ahrs.MagneticFieldStrength"};
inline constexpr DataType kStaticPressureType{1028, 0xCDC7C43412BDC89AULL, 6,
                                              "uavcan.equipment.air_data.StaticPressure"};
inline constexpr DataType kStaticTemperatureType{1029, 0x49272A6477D96271ULL, 4,
                                                 "uavcan.equipment.air_data.StaticTemperature"};
inline constexpr DataType kGnssFix2Type{1063, 0xCA41E7000F37435FULL, 222,
                                        "uavcan.equipment.gnss.Fix2"};
inline constexpr DataType kGnssAuxiliaryType{1061, 0x9BE8BDC4C3DBBFD2ULL, 16,
                                             "uavcan.equipment.gnss.Auxiliary"};
inline constexpr DataType kGnssStatusType{20003, 0xBA3CB4ABBB007F69ULL, 7, "ardupilot.gnss.Status"};
std::array<DataType, 6> named_data_types() noexcept;

/// The DSDL full name of a broadcast message by its default data type ID: the types the bench
/// decodes (bench_data_types(), protocol_data_types()) and named_data_types(); "" for another
/// ID. O(types).
std::string_view standard_message_name(std::uint16_t data_type_id) noexcept;

}  // namespace axisbench::dronecan
