#pragma once
// The state of one emulated firmware node (ap_periph and am32 profiles): private to the
// firmware nodes' sources (firmware_nodes.cpp, periph_board.cpp, ap_periph_nodes.cpp,
// am32_nodes.cpp).
//
// The firmware profiles' nodes (ap_periph, am32) behave as their firmware does: each behaviour is
// taken from the firmware's public source and cites it by these tags (files and commits read):
//  [periph-can]  ArduPilot/ardupilot@098928a050d9a95a97c865c3c77e603dbdd4b483
//                Tools/AP_Periph/can.cpp
//  [periph-rc]   ArduPilot/ardupilot@9810503419f317c2385acfce9e4399b23aaa5f3d
//                Tools/AP_Periph/rc_out.cpp
//  [periph-par]  Tools/AP_Periph/Parameters.cpp (the version with ESC_CMD_TIMO 200 and
//                AP_PERIPH_ESC_TELEM_RATE_DEFAULT 50; find_string "esc_cmd_timo")
//  [periph-imu]  ArduPilot/ardupilot@682ea455eb55d45e7f61fc16f5280b9b0cefbb1e
//                Tools/AP_Periph/imu.cpp
//  [periph-ver]  ArduPilot/ardupilot@0268976dac645ce036dd4372db7ec64ec40c3644
//                Tools/AP_Periph/version.h (AP_Periph 1.3)
//  [periph-imu25] ArduPilot/ardupilot@82c18c1ca890d9d2cdeb239972b96fb9d1337c03
//                Tools/AP_Periph/imu.cpp (the 2025 can_imu_update(): rate_gyro_latest filled,
//                delay 1000/INS_SAMPLE_RATE ms per loop)
//  [periph-mag]  ArduPilot/ardupilot@090d76a47a7fa5e264131f60e0f7d920b0411585
//                Tools/AP_Periph/compass.cpp can_mag_update() (AP_PERIPH_MAG_MAX_RATE 25)
//  [periph-baro] ArduPilot/ardupilot@04dc0b71a37d744b653ff93ac4d02f8e0487a101
//                Tools/AP_Periph/baro.cpp can_baro_update()
//  [periph-gps]  ArduPilot/ardupilot@0000428eda930f5df6fa5abb4d554aa7bf8df4a0
//                Tools/AP_Periph/gps.cpp can_gps_update() (Fix2, Auxiliary, gnss.Status)
//                (these three as the code index labels them, like [periph-can])
//  [dsdl]        dronecan/DSDL@04e0e818b06c180eb1720fcdf16484d0f12895ee: the layouts of
//                periph_sensors.hpp
//  [periph-main] Tools/AP_Periph/AP_Periph.cpp init() of the 2025 tree (AP_PERIPH_IMU_ENABLED:
//                "if (g.imu_sample_rate) { imu.init(...); thread_create(can_imu_update) }")
//  [periph-par2] ArduPilot/ardupilot@9f045c9d8cae315c5d7756081ae3c19bf09f67d3
//                Tools/AP_Periph/Parameters.cpp load_parameters() (FORMAT_VERSION) and
//                ESC_CMD_TIMO; Parameters.h k_format_version = 2
//  [periph-brd]  Tools/ardupilotwaf/boards.py, class sitl_periph_universal (APJ_BOARD_ID 100,
//                CAN_APP_NODE_NAME "org.ardupilot.ap_periph_universal", 33 characters)
//  [canard]      DroneCAN/libcanard canard.c canardRequestOrRespondObj() (no check of the
//                destination) and canardHandleRxFrame() (the CRC of a multi-frame transfer
//                with the signature shouldAcceptTransfer() gave)
//  [am32-can]    am32-firmware/AM32@ea6b5077c554d7f2cfdbc0d47de4a4fb89d4e3ab
//                Src/DroneCAN/DroneCAN.c
//  [am32-main]   am32-firmware/AM32 Src/main.c, tenKhzRoutine() (self-arming)
//  [am32-ver]    am32-firmware/AM32@011a93c4c715a1e360d0ddd06a2ab2d05277efea Inc/version.h
//  [am32-tgt]    am32-firmware/AM32@0047ea85f905c7e400995e636781b114592375a3 Inc/targets.h
// docs/emulator.md lists the behaviours with these references.

#include <algorithm>
#include <array>
#include <cstdint>
#include <limits>
#include <optional>
#include <span>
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
  /// An AP_Periph board (the IMU board or the ESC board), not an AM32 ESC.
  bool periph() const { return role != FwRole::kAm32Esc; }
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

/// The power record's name of the IMU thread's state, and of parameter `param`'s RAM value.
inline const std::string kRecordImuThread =
    std::string(NodeParamStore::kPowerPrefix) + "imu_thread";
inline std::string ram_name(const std::string& param) {
  return std::string(NodeParamStore::kRamPrefix) + param;
}

/// [periph-can] handle_get_node_info(), [am32-can] handle_GetNodeInfo(): the encoded response
/// (its size in `buffer`).
std::size_t node_info(const FirmwareNode& node, const dronecan::NodeStatus& status,
                      std::span<std::uint8_t> buffer);

}  // namespace axisbench::emulator
