#pragma once
// Who is who on the rig's bus: node IDs, ESC indices, priorities, data type IDs and rates. One
// struct shared by the bench node and the emulated rig nodes so both sides agree.

#include <array>
#include <cstdint>

#include "axisbench/devices/mixer.hpp"
#include "axisbench/dronecan/messages.hpp"

namespace axisbench::rigbus {

struct RigBusParams {
  std::uint8_t bench_node_id = 100;
  std::uint8_t imu_node_id = 20;
  int esc_count = 2;
  std::array<std::uint8_t, devices::kMaxMotors> esc_node_ids{30, 31, 32, 33};
  /// RawCommand index of each motor's ESC (motor k is mixer motor k).
  std::array<std::uint8_t, devices::kMaxMotors> esc_indices{0, 1, 2, 3};
  dronecan::MessageIds ids;
  std::uint8_t priority_raw_command = dronecan::kPriorityHigh - 1;  ///< as ArduPilot's
  std::uint8_t priority_raw_imu = dronecan::kPriorityMedium;
  std::uint8_t priority_esc_status = dronecan::kPriorityLow;
  std::uint8_t priority_node_status = dronecan::kPriorityLowest;
  /// ArmingStatus and SafetyState, below RawCommand and the rig's telemetry.
  std::uint8_t priority_arming = dronecan::kPriorityLow;
  /// How often the arming state is repeated (it is also sent on every change), as ArduPilot's
  /// AP_DroneCAN does (2 Hz).
  double arming_state_hz = 2.0;
  double imu_rate_hz = 200.0;
  double esc_status_hz = 50.0;
  double node_status_hz = 1.0;
  double esc_command_timeout_s = 0.25;  ///< the ESC firmware's command watchdog: an ESC with no
                                        ///< command for this long stops its motor
};

}  // namespace axisbench::rigbus
