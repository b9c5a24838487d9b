#include "node_messages.hpp"

#include <algorithm>
#include <cmath>

namespace axisbench::emulator {

dronecan::DataType with_id(dronecan::DataType type, std::uint16_t id) {
  type.id = id;
  return type;
}

ImuReading reading_of(const devices::ImuSample& sample) {
  ImuReading r;
  r.interval_s = sample.integration_interval_s;
  r.rate_latest = sample.rate_rad_s;
  r.rate_integral = sample.rate_integral_rad;
  r.accel_latest = sample.accel_mps2;
  for (std::size_t i = 0; i < 3; ++i) {
    r.accel_integral[i] = sample.accel_mps2[i] * sample.integration_interval_s;
  }
  return r;
}

dronecan::RawImu raw_imu(const ImuReading& reading, std::uint64_t timestamp_us) {
  dronecan::RawImu msg;
  msg.timestamp_us = timestamp_us & dronecan::RawImu::kTimestampMask;
  msg.integration_interval = static_cast<float>(reading.interval_s);
  for (std::size_t i = 0; i < 3; ++i) {
    msg.rate_gyro_latest[i] = static_cast<float>(reading.rate_latest[i]);
    msg.rate_gyro_integral[i] = static_cast<float>(reading.rate_integral[i]);
    msg.accelerometer_latest[i] = static_cast<float>(reading.accel_latest[i]);
    msg.accelerometer_integral[i] = static_cast<float>(reading.accel_integral[i]);
  }
  return msg;
}

dronecan::EscStatus esc_status(const EmulatedRig& rig, int motor, std::uint8_t esc_index) {
  const double thrust = std::max(rig.state().thrust_n[static_cast<std::size_t>(motor)], 0.0);
  const double fraction = thrust / rig.model().motors().params().curve.max_thrust_n;
  dronecan::EscStatus msg;
  msg.esc_index = esc_index;
  msg.rpm = static_cast<std::int32_t>(std::lround(9000.0 * std::sqrt(fraction)));
  msg.current = static_cast<float>(0.3 + 2.0 * thrust);
  msg.voltage = static_cast<float>(16.4 - 0.02 * msg.current);
  msg.temperature = static_cast<float>(300.0 + 10.0 * fraction);
  msg.power_rating_pct = static_cast<std::uint8_t>(std::lround(100.0 * fraction));
  return msg;
}

}  // namespace axisbench::emulator
