#pragma once
// The DSDL messages the emulated nodes of every profile send, built in one place: RawIMU from
// what an IMU measured, esc.Status from the rig's motor model, and any message's encoded payload
// on the stack. Private to plant_emulator/src. Layouts: drivers/dronecan (messages.hpp).

#include <array>
#include <cstddef>
#include <cstdint>
#include <span>

#include "axisbench/devices/imu_link.hpp"
#include "axisbench/dronecan/messages.hpp"
#include "axisbench/dronecan/transport.hpp"
#include "axisbench/emulator/emulated_rig.hpp"

namespace axisbench::emulator {

/// `type` with the data type ID the config gives it (can.*_id keys).
dronecan::DataType with_id(dronecan::DataType type, std::uint16_t id);

/// A message's encoded payload, on the stack (no allocation). Found by argument-dependent
/// lookup, `encode(msg, bytes)` is the codec's (dronecan::) or the AP_Periph sensors' (periph::).
template <class Msg>
struct Encoded {
  explicit Encoded(const Msg& msg)
      : size(encode(msg, std::span<std::uint8_t>(bytes)).value_or(0)) {}
  std::span<const std::uint8_t> payload() const { return {bytes.data(), size}; }
  std::array<std::uint8_t, Msg::kMaxEncodedSize> bytes;
  std::size_t size;
};

/// What an IMU hands to its RawIMU: the latest rate and acceleration, and the integrals over
/// `interval_s` (one sample's, or the sum over several).
struct ImuReading {
  double interval_s = 0.0;
  devices::Vec3 rate_latest{};
  devices::Vec3 rate_integral{};
  devices::Vec3 accel_latest{};
  devices::Vec3 accel_integral{};
};

/// One sample's reading: its integrals, the acceleration integrated over its interval.
ImuReading reading_of(const devices::ImuSample& sample);

/// uavcan.equipment.ahrs.RawIMU of `reading`, stamped `timestamp_us` (bus time, kept to its 56
/// bits; 0: no stamp), no covariance.
dronecan::RawImu raw_imu(const ImuReading& reading, std::uint64_t timestamp_us);

/// uavcan.equipment.esc.Status of mixer motor `motor` as RawCommand index `esc_index`: voltage,
/// current, temperature, rpm and power rating from the rig's thrust through a synthetic motor
/// model (the emulated ESCs' sensors).
dronecan::EscStatus esc_status(const EmulatedRig& rig, int motor, std::uint8_t esc_index);

}  // namespace axisbench::emulator
