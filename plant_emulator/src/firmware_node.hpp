#pragma once
// The state of one emulated firmware node (ap_periph and am32 profiles): private to the
// firmware nodes' sources (firmware_nodes.cpp).

#include <algorithm>
#include <array>
#include <cstdint>
#include <limits>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "axisbench/dronecan/allocation.hpp"
#include "axisbench/dronecan/protocol.hpp"
#include "axisbench/dronecan/transport.hpp"
#include "axisbench/emulator/rig_nodes.hpp"

namespace axisbench::emulator {

enum class FwRole : std::uint8_t {
  kImu,        ///< the AP_Periph IMU board (both firmware profiles)
  kPeriphEsc,  ///< the AP_Periph ESC board, every motor on one node
  kAm32Esc,    ///< one AM32 ESC, one motor
};

struct FirmwareParam {
  /// The firmware's storage type: AP_Periph's AP_Int16 (no range check on set), AM32's
  /// T_UINT8 / T_UINT16 / T_BOOL.
  enum class Kind : std::uint8_t { kInt16, kUint8, kUint16, kBool };
  std::string name;
  Kind kind = Kind::kInt16;
  std::int64_t min = 0;  ///< AM32's table: reported in GetSet, checked by load_settings()
  std::int64_t max = 0;
  std::int64_t firmware_default = 0;  ///< what ExecuteOpcode erase restores
  std::int64_t commissioned = 0;      ///< the emulated rig's flash before anything was saved
  std::int64_t value = 0;             ///< in RAM, what the node runs with
};

struct FirmwareNode {
  FwRole role = FwRole::kImu;
  std::uint8_t role_byte = 0;
  int motor = -1;  ///< the AM32 ESC's motor (mixer motor index); -1 otherwise
  dronecan::UniqueId unique_id{};
  std::string name;
  dronecan::SoftwareVersion software{};
  std::uint8_t hw_major = 0, hw_minor = 0;
  std::vector<FirmwareParam> params;
  std::uint64_t seed = 1;

  // Bus identity.
  std::optional<dronecan::AllocationClient> allocation;
  std::optional<dronecan::Transmitter> tx;
  std::uint8_t node_id = 0;
  std::uint8_t anonymous_tid = 0;
  std::uint64_t boot_us = 0;         ///< bus time at which `uptime_base_us` of uptime had passed
  std::uint64_t uptime_base_us = 0;  ///< 0 after a boot; a restored board's uptime at start
  std::uint64_t boot_unix_ms = 0;    ///< power.boot_unix_ms
  bool restored = false;
  std::uint64_t reboot_at_us = std::numeric_limits<std::uint64_t>::max();
  std::uint32_t restarts = 0;
  std::uint8_t mode = dronecan::NodeStatus::kModeOperational;
  std::uint64_t next_1hz_us = 0;
  std::uint64_t next_telem_us = 0;
  std::uint16_t commands_since_status = 0;
  /// AP_Periph: node_status.vendor_specific_status_code, 0 (static storage) until the first
  /// node_status_send() sets the capped free memory.
  std::uint16_t periph_vendor_code = 0;

  // AP_Periph IMU board (AP_Periph.cpp init(), imu.cpp can_imu_update()).
  bool imu_thread = false;  ///< INS_SAMPLE_RATE was non-zero at boot: the IMU thread runs
  std::uint64_t last_imu_us = 0;
  bool imu_sent = false;
  std::array<double, 3> gyro_integral{};  ///< accumulated over the samples not yet sent
  std::array<double, 3> accel_integral{};
  double interval_s = 0.0;
  /// The board's other sensors (compass.cpp, baro.cpp, gps.cpp): bus time of the next
  /// MagneticFieldStrength, StaticPressure + StaticTemperature, Fix2 + Auxiliary + gnss.Status.
  std::uint64_t next_mag_us = 0;
  std::uint64_t next_baro_us = 0;
  std::uint64_t next_gnss_us = 0;

  // AP_Periph ESC board (rc_out.cpp): per motor output (output n drives motor n-1).
  bool safety_off = false;
  bool new_data = false;  ///< rcout_has_new_data_to_update
  std::uint8_t last_num_channels = 0;
  std::uint64_t last_command_us = 0;
  std::uint64_t last_telem_us = 0;
  std::uint64_t telem_period_us = 0;  ///< from ESC_TELEM_RATE at boot (RebootRequired)
  std::array<std::int16_t, devices::kMaxMotors> output{};

  // AM32 (DroneCAN.c set_input(), main.c tenKhzRoutine()).
  bool dronecan_armed = false;
  bool armed = false;               ///< main.c's own arming, after 1 s of zero input
  bool input_set = false;           ///< main.c inputSet: set_input() has run since boot
  std::int16_t last_can_input = 0;  ///< the RawCommand value, after the arming gate
  std::uint64_t last_raw_command_us = 0;
  std::uint64_t zero_since_us = 0;
  bool zero_running = false;

  // What the RawCommand path reads, cached from `params` by params_changed() (the hot path
  // must not build "OUTn_FUNCTION" names and search for them per command).
  /// AP_Periph ESC board: the RawCommand index output n+1 takes (OUTn_FUNCTION - Motor1), -1
  /// for an output that is no motor (or beyond the table).
  std::array<std::int64_t, devices::kMaxMotors> output_index{};
  std::int64_t esc_index = 0;  ///< AM32: ESC_INDEX
  /// AP_Periph ESC board: ESC_CMD_TIMO in ms, negative taken as 0 (never), read every tick.
  std::int64_t command_timeout_ms = 0;

  bool allocated() const { return node_id != 0; }
  /// Call after any change to a parameter's value (boot, GetSet, erase): refreshes the cache
  /// above. `function_motor1` is the function number of Motor1 (SRV_Channel::k_motor1).
  void params_changed(std::int64_t function_motor1) {
    for (std::size_t k = 0; k < output_index.size(); ++k) {
      const FirmwareParam* p = find_const("OUT" + std::to_string(k + 1) + "_FUNCTION");
      output_index[k] = p != nullptr ? p->value - function_motor1 : -1;
    }
    esc_index = get("ESC_INDEX");
    command_timeout_ms = std::max<std::int64_t>(get("ESC_CMD_TIMO"), 0);
  }
  const FirmwareParam* find_const(std::string_view param_name) const {
    for (const auto& p : params) {
      if (p.name == param_name) return &p;
    }
    return nullptr;
  }
  FirmwareParam* find(std::string_view param_name) {
    for (auto& p : params) {
      if (p.name == param_name) return &p;
    }
    return nullptr;
  }
  std::int64_t get(std::string_view param_name) const {
    for (const auto& p : params) {
      if (p.name == param_name) return p.value;
    }
    return 0;
  }
};

}  // namespace axisbench::emulator
