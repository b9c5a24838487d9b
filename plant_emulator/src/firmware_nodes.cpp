// The firmware profiles of the emulated rig nodes (ap_periph, am32). Each behaviour is taken
// from the firmware's public source; the files and commits read:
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

#include "firmware_nodes.hpp"

#include <algorithm>
#include <bit>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <stdexcept>

#include "axisbench/dronecan/messages.hpp"
#include "axisbench/emulator/rig_nodes.hpp"
#include "node_messages.hpp"
#include "periph_sensors.hpp"

namespace axisbench::emulator {
namespace {

constexpr std::uint64_t kSecondUs = 1'000'000;
// [periph-can] can_update(): "if there is a reboot scheduled, do it 1 second after request to
// allow the acknowledgement to be sent".
constexpr std::uint64_t kPeriphRebootDelayUs = 1'000'000;
// [am32-can] DroneCAN_update(): "we have stopped getting CAN RawCommand, zero input".
constexpr std::uint64_t kAm32CommandTimeoutUs = 250'000;
// [am32-main] tenKhzRoutine(): armed once adjusted_input has been 0 for LOOP_FREQUENCY_HZ ticks
// ("one second") with zero_input_count > 30.
constexpr std::uint64_t kAm32ZeroToArmUs = 1'000'000;
// SRV_Channel::k_motor1: OUTn_FUNCTION 33 is Motor1 = RawCommand index 0 ([periph-rc]
// rcout_esc() sets SRV_Channels::get_motor_function(i) from rc[i]).
constexpr std::int64_t kFunctionMotor1 = 33;
// SRV_Channel::k_rcin1: [periph-rc] rcout_init() defaults output i to RCIN(i+1).
constexpr std::int64_t kFunctionRcin1 = 51;
// [periph-rc] SERVO_OUT_MOTOR_MAX.
constexpr std::int64_t kPeriphMotorMax = 32;
// AP_Param's AP_MAX_NAME_SIZE: [periph-can] handle_param_getset() finds nothing for a longer name.
constexpr std::size_t kPeriphMaxNameSize = 16;
// [periph-par2] Parameters::k_format_version.
constexpr std::int64_t kPeriphFormatVersion = 2;
// [periph-can] node_status_send(): MIN(hal.util->available_memory(), UINT16_MAX); a board has
// more than 64 KiB free.
constexpr std::uint16_t kPeriphFreeMemoryCapped = 65535;
// [periph-brd] APJ_BOARD_ID of sitl_periph_universal, the universal board the emulated boards
// are modelled on: [periph-can] handle_get_node_info() sends APJ_BOARD_ID >> 8, & 0xFF.
constexpr std::uint16_t kPeriphBoardId = 100;
// The image CRC of the emulated firmware's app descriptor (image_crc1, image_crc2): fixed.
constexpr std::uint64_t kPeriphImageCrc = 0x41584245'4d553238ULL;  // "AXBEMU28"

// The IMU board's other sensors, each on a fixed phase from the board's boot (so runs are
// deterministic), the offsets keeping them off NodeStatus's whole seconds (7 + 40k, 20 + 100k
// and 130 + 200k ms never are) and off each other.
// [periph-mag] can_mag_update(): "don't flood the bus", at most AP_PERIPH_MAG_MAX_RATE = 25 Hz
// (now_ms - last_mag_update_ms < 1000U / 25 returns); the compass samples faster, so 25 Hz.
constexpr std::uint64_t kMagPeriodUs = 40'000;
constexpr std::uint64_t kMagPhaseUs = 7'000;
// [periph-baro] can_baro_update(): one StaticPressure + StaticTemperature per new healthy baro
// sample, so the rate is the baro driver's. SITL's AP_Baro_SITL samples every 10 ms (100 Hz);
// a real board's rate depends on its sensor and is not confirmed, so the emulator takes a
// modest 10 Hz (nobody decodes them; a tenth of the frames of 100 Hz).
constexpr std::uint64_t kBaroPeriodUs = 100'000;
constexpr std::uint64_t kBaroPhaseUs = 20'000;
// [periph-gps] can_gps_update(): Fix2, Auxiliary and gnss.Status once per new GPS message; the
// receiver reports at 5 Hz (AP_GPS GPS_RATE_MS 200; SITL's SIM_GPS1_HZ 5).
constexpr std::uint64_t kGnssPeriodUs = 200'000;
constexpr std::uint64_t kGnssPhaseUs = 130'000;

using ParamKind = FirmwareParam::Kind;

const std::string kRecordNodeId = std::string(NodeParamStore::kPowerPrefix) + "node_id";
const std::string kRecordBoot = std::string(NodeParamStore::kPowerPrefix) + "boot_unix_ms";
const std::string kRecordImuThread = std::string(NodeParamStore::kPowerPrefix) + "imu_thread";

std::string ram_name(const std::string& param) {
  return std::string(NodeParamStore::kRamPrefix) + param;
}

}  // namespace

dronecan::UniqueId emulated_unique_id(std::uint8_t role) noexcept {
  dronecan::UniqueId id{};
  const char prefix[] = "AXBEMU";
  for (std::size_t i = 0; i < 6; ++i) id[i] = static_cast<std::uint8_t>(prefix[i]);
  id[6] = role;
  return id;
}

// ---------------------------------------------------------------------------------------------
// Setup and boot

namespace {

// Every data type the firmware nodes take, the bench's and the protocol's.
std::vector<dronecan::DataType> firmware_data_types(const dronecan::MessageIds& ids) {
  std::vector<dronecan::DataType> types;
  for (const auto& t : dronecan::bench_data_types(ids)) types.push_back(t);
  for (const auto& t : dronecan::protocol_data_types()) types.push_back(t);
  return types;
}

dronecan::ReassemblerConfig firmware_rx_config() {
  dronecan::ReassemblerConfig rx;
  // Several nodes behind one endpoint: take every service frame and route it by destination.
  rx.promiscuous = true;
  return rx;
}

}  // namespace

FirmwareNodes::FirmwareNodes(NodeContext& context, const EmulatorOptions& options,
                             std::uint64_t seed)
    : ctx_(context),
      options_(options),
      store_(options.store != nullptr ? options.store : &own_store_),
      rx_(firmware_data_types(context.params.ids), firmware_rx_config()) {
  setup(seed);
}

void FirmwareNodes::setup(std::uint64_t seed) {
  auto periph_node = [&](FwRole role, std::uint8_t role_byte, const char* board) {
    FirmwareNode n;
    n.role = role;
    n.role_byte = role_byte;
    n.unique_id = emulated_unique_id(role_byte);
    // [periph-can] handle_get_node_info(): CAN_APP_NODE_NAME, "org.ardupilot." CHIBIOS_BOARD_NAME
    // (AP_Periph.h); the emulated boards have their own board names.
    n.name = std::string("org.ardupilot.") + board;
    // [periph-ver] FW_MAJOR 1, FW_MINOR 3. [periph-can] handle_get_node_info(): flags
    // VCS_COMMIT | IMAGE_CRC (3), git_hash and image_crc1/2 of the app descriptor: the commit of
    // [periph-can] (the behaviour followed) and a fixed image CRC.
    n.software.major = 1;
    n.software.minor = 3;
    n.software.optional_field_flags =
        dronecan::SoftwareVersion::kFlagVcsCommit | dronecan::SoftwareVersion::kFlagImageCrc;
    n.software.vcs_commit = 0x098928a0U;
    n.software.image_crc = kPeriphImageCrc;
    n.hw_major = static_cast<std::uint8_t>(kPeriphBoardId >> 8);
    n.hw_minor = static_cast<std::uint8_t>(kPeriphBoardId & 0xFF);
    // [periph-par2] FORMAT_VERSION: GSCALAR default 0, load_parameters() saves k_format_version
    // (2) after a wipe, so the commissioned flash holds 2. AP_Int16.
    n.params.push_back({"FORMAT_VERSION", ParamKind::kInt16, 0, 32767, 0, kPeriphFormatVersion, 0});
    // [periph-par] CAN_NODE: "Value of 0 requests any ID from a DNA server"; default
    // HAL_CAN_DEFAULT_NODE_ID (0 on the boards without a fixed one). Stored as AP_Int16.
    n.params.push_back({"CAN_NODE", ParamKind::kInt16, 0, 127, 0, 0, 0});
    return n;
  };

  // 33 characters, as the universal board's "org.ardupilot.ap_periph_universal" [periph-brd].
  FirmwareNode imu = periph_node(FwRole::kImu, kRoleApPeriphImu, "AXBEMU_periph_imu_1");
  // [periph-main] INS_SAMPLE_RATE: firmware default 0 (no IMU thread, no RawIMU); the emulated
  // rig comes commissioned with its IMU rate.
  imu.params.push_back({"INS_SAMPLE_RATE", ParamKind::kInt16, 0, 1000, 0,
                        static_cast<std::int64_t>(std::lround(ctx_.params.imu_rate_hz)), 0});
  nodes_.push_back(std::move(imu));
  if (options_.profile == NodeProfile::kApPeriph) {
    FirmwareNode esc = periph_node(FwRole::kPeriphEsc, kRoleApPeriphEsc, "AXBEMU_periph_esc_1");
    // Output n drives motor n-1. The firmware default is RCIN n ([periph-rc] rcout_init()); the
    // emulated rig comes commissioned: OUTn_FUNCTION = Motor(esc index + 1), i.e. 33 + the
    // RawCommand index configured for that motor (can.esc_indices).
    for (int k = 0; k < ctx_.params.esc_count; ++k) {
      const auto kk = static_cast<std::size_t>(k);
      esc.params.push_back({"OUT" + std::to_string(k + 1) + "_FUNCTION", ParamKind::kInt16, 0, 200,
                            kFunctionRcin1 + k, kFunctionMotor1 + ctx_.params.esc_indices[kk], 0});
    }
    // [periph-par2] ESC_CMD_TIMO default 200 ms, range 0-10000, "To disable zeroing of outputs
    // in event of CAN loss, use 0"; ESC_TELEM_RATE default AP_PERIPH_ESC_TELEM_RATE_DEFAULT
    // 50 Hz (RebootRequired).
    esc.params.push_back({"ESC_CMD_TIMO", ParamKind::kInt16, 0, 10000, 200, 200, 0});
    esc.params.push_back({"ESC_TELEM_RATE", ParamKind::kInt16, 0, 1000, 50, 50, 0});
    nodes_.push_back(std::move(esc));
  } else {
    for (int k = 0; k < ctx_.params.esc_count; ++k) {
      const auto kk = static_cast<std::size_t>(k);
      FirmwareNode n;
      n.role = FwRole::kAm32Esc;
      n.motor = k;
      n.role_byte = static_cast<std::uint8_t>(kRoleAm32EscBase + k);
      n.unique_id = emulated_unique_id(n.role_byte);
      // [am32-can] handle_GetNodeInfo(): FIRMWARE_NAME, VERSION_MAJOR/MINOR, flags 0, hardware
      // 2.3. FIRMWARE_NAME of the reference CAN target REF_L431_CAN is "L431 CAN" ([am32-tgt]);
      // VERSION 2.16 ([am32-ver]).
      n.name = "L431 CAN";
      n.software.major = 2;
      n.software.minor = 16;
      n.hw_major = 2;
      n.hw_minor = 3;
      // [am32-can] parameters[]: the DroneCAN ones and the two motor ones telemetry uses (the
      // motor-tuning rest of the table is not emulated). {name, type, min, max, default}.
      // ESC_INDEX: firmware default 0; the emulated rig comes commissioned, ESC k with the
      // RawCommand index of motor k (can.esc_indices).
      n.params = {
          {"CAN_NODE", ParamKind::kUint8, 0, 127, 0, 0, 0},
          {"ESC_INDEX", ParamKind::kUint8, 0, 32, 0, ctx_.params.esc_indices[kk], 0},
          {"TELEM_RATE", ParamKind::kUint8, 0, 200, 25, 25, 0},
          {"DEBUG_RATE", ParamKind::kUint8, 0, 200, 0, 0, 0},
          {"REQUIRE_ARMING", ParamKind::kBool, 0, 1, 1, 1, 0},
          {"REQUIRE_ZERO_THROTTLE", ParamKind::kBool, 0, 1, 1, 1, 0},
          {"MOTOR_KV", ParamKind::kUint16, 20, 10220, 2000, 2000, 0},
          {"MOTOR_POLES", ParamKind::kUint8, 2, 64, 14, 14, 0},
      };
      nodes_.push_back(std::move(n));
    }
  }
  for (auto& n : nodes_) {
    n.seed = (seed ^ 0xA5A5F00DULL) * 0x9E3779B97F4A7C15ULL + n.role_byte;
    if (!(options_.keep_powered && restore(n))) boot(n, ctx_.start_us);
  }
}

namespace {

// What a board's RAM holds after a boot, and what a restored board starts with besides its
// node ID, uptime and parameters: safety on, outputs 0, not armed, no command seen.
void reset_outputs(FirmwareNode& n, std::uint64_t now_us) {
  n.reboot_at_us = std::numeric_limits<std::uint64_t>::max();
  n.commands_since_status = 0;
  // [periph-rc] rcout_init(): "start up with safety enabled"; telemetry period from
  // ESC_TELEM_RATE, constrained to 1..1000 Hz, in whole ms.
  n.safety_off = false;
  n.new_data = false;
  n.last_num_channels = 0;
  n.last_command_us = now_us;
  n.last_telem_us = now_us;
  const std::int64_t rate = std::clamp<std::int64_t>(n.get("ESC_TELEM_RATE"), 1, 1000);
  n.telem_period_us = static_cast<std::uint64_t>(1000 / rate) * 1000U;
  n.output.fill(0);
  n.dronecan_armed = false;
  n.armed = false;
  n.input_set = false;
  n.last_can_input = 0;
  n.last_raw_command_us = 0;
  n.zero_running = false;
  n.imu_sent = false;
  n.gyro_integral.fill(0.0);
  n.accel_integral.fill(0.0);
  n.interval_s = 0.0;
}

// The next instant, at or after `from_us`, at which a board `uptime_us` into its life at
// `from_us` reaches a whole multiple of `period_us` of uptime (its periodic task's phase).
std::uint64_t next_phase(std::uint64_t from_us, std::uint64_t uptime_us, std::uint64_t period_us) {
  return from_us + (period_us - uptime_us % period_us) % period_us;
}

// The first bus time from `from_us` on at which the board's uptime (`uptime_us` at `from_us`)
// is `phase_us` (< period_us) plus a whole multiple of `period_us`.
std::uint64_t sensor_deadline(std::uint64_t from_us, std::uint64_t uptime_us,
                              std::uint64_t period_us, std::uint64_t phase_us) {
  return next_phase(from_us, uptime_us + period_us - phase_us, period_us);
}

// The IMU board's sensor tasks, on their fixed phases from its boot (uptime `uptime_us` at
// `from_us`): at a boot, and for a board restored as running.
void schedule_sensors(FirmwareNode& n, std::uint64_t from_us, std::uint64_t uptime_us) {
  n.next_mag_us = sensor_deadline(from_us, uptime_us, kMagPeriodUs, kMagPhaseUs);
  n.next_baro_us = sensor_deadline(from_us, uptime_us, kBaroPeriodUs, kBaroPhaseUs);
  n.next_gnss_us = sensor_deadline(from_us, uptime_us, kGnssPeriodUs, kGnssPhaseUs);
}

// A sensor task is due at `deadline_us` <= `now_us`: its next deadline on the same phase after
// `now_us` (one message per update at most: missed ones are skipped, not sent in a burst).
std::uint64_t next_deadline(std::uint64_t deadline_us, std::uint64_t now_us,
                            std::uint64_t period_us) {
  return deadline_us + ((now_us - deadline_us) / period_us + 1U) * period_us;
}

// What the IMU board's sensors read: constant, a level board at rest at sea level, facing
// magnetic north, its GPS receiver attached but without a fix.
// [periph-mag]: compass.get_field() (body frame FRD, mG) * 0.001; level and facing north, FRD is
// NED: 0.25 G north, 0.4375 G down (|B| 0.50 G, inclination 60 degrees: mid-latitudes), both
// exact in float16. No covariance.
constexpr periph::MagneticFieldStrength kBoardField{{0.25F, 0.0F, 0.4375F}, {}, 0};
// [periph-baro]: the ISA sea-level 101325 Pa and 15 degC, sent as C_TO_KELVIN(temp) = 288.15 K;
// both variances 0 ("should we make this a parameter?").
constexpr periph::StaticPressure kBoardPressure{101325.0F, 0.0F};
constexpr periph::StaticTemperature kBoardTemperature{288.15F, 0.0F};
// [periph-gps] Auxiliary: only hdop and vdop are set, get_hdop() * 0.01 and get_vdop() * 0.01;
// AP_GPS reports GPS_UNKNOWN_DOP (UINT16_MAX) until the receiver gives one: 655.35.
constexpr periph::GnssAuxiliary kBoardGnssAux{0.0F, 0.0F, 655.35F, 655.35F, 0.0F, 0.0F, 0.0F, 0, 0};
// [periph-gps] gnss.Status: healthy (a receiver that reports at its rate, fix or not), ARMABLE
// (healthy and configured), no LOGGING (no raw-data logging by default), no error codes.
constexpr periph::GnssStatus kBoardGnssStatus{0, true, periph::GnssStatus::kStatusArmable};

// [periph-gps] Fix2 without a fix: timestamp.usec = AP_HAL::micros64() (before the first 2D
// lock), gnss_timestamp 0 so gnss_time_standard NONE, position, heights and velocity 0 (no
// location yet), sats_used 0, status NO_FIX, mode SINGLE, sub_mode DGPS_OTHER; covariance.len
// = 6, left 0 (the receiver reports no accuracy); pdop and the ECEF element not filled.
periph::Fix2 board_fix(std::uint64_t uptime_us) {
  periph::Fix2 fix;
  fix.timestamp_us = uptime_us;
  fix.covariance_count = 6;
  return fix;
}

// The IMU board's sensor tasks at bus time `now_us`: each due one advances to its next phase
// and, when `on_bus` (the board has its node ID, canard_broadcast() refuses without, and is not
// silenced), hands its encoded message(s) to `send(type, payload)`. Priority LOW for all:
// [periph-mag], [periph-baro], [periph-gps] canard_broadcast(..., CANARD_TRANSFER_PRIORITY_LOW).
// Stack buffers only.
template <class Send>
void periph_sensors(FirmwareNode& n, std::uint64_t now_us, bool on_bus, Send&& send) {
  const auto payload = [](const auto& buffer, std::optional<std::size_t> size) {
    return std::span<const std::uint8_t>(buffer.data(), size.value_or(0));
  };
  if (now_us >= n.next_mag_us) {
    n.next_mag_us = next_deadline(n.next_mag_us, now_us, kMagPeriodUs);
    if (on_bus) {
      std::array<std::uint8_t, periph::MagneticFieldStrength::kMaxEncodedSize> buffer;
      send(periph::MagneticFieldStrength::kType,
           payload(buffer, periph::encode(kBoardField, buffer)));
    }
  }
  if (now_us >= n.next_baro_us) {
    n.next_baro_us = next_deadline(n.next_baro_us, now_us, kBaroPeriodUs);
    if (on_bus) {
      std::array<std::uint8_t, periph::StaticPressure::kMaxEncodedSize> pressure;
      send(periph::StaticPressure::kType,
           payload(pressure, periph::encode(kBoardPressure, pressure)));
      std::array<std::uint8_t, periph::StaticTemperature::kMaxEncodedSize> temperature;
      send(periph::StaticTemperature::kType,
           payload(temperature, periph::encode(kBoardTemperature, temperature)));
    }
  }
  if (now_us >= n.next_gnss_us) {
    n.next_gnss_us = next_deadline(n.next_gnss_us, now_us, kGnssPeriodUs);
    if (on_bus) {
      const std::uint64_t since_boot = now_us > n.boot_us ? now_us - n.boot_us : 0;
      std::array<std::uint8_t, periph::Fix2::kMaxEncodedSize> fix;
      send(periph::Fix2::kType,
           payload(fix, periph::encode(board_fix(n.uptime_base_us + since_boot), fix)));
      std::array<std::uint8_t, periph::GnssAuxiliary::kMaxEncodedSize> aux;
      send(periph::GnssAuxiliary::kType, payload(aux, periph::encode(kBoardGnssAux, aux)));
      std::array<std::uint8_t, periph::GnssStatus::kMaxEncodedSize> status;
      send(periph::GnssStatus::kType, payload(status, periph::encode(kBoardGnssStatus, status)));
    }
  }
}

// The Unix time (ms) at bus time `now_us`: the caller's wall clock at start_us, plus the time
// since.
std::uint64_t unix_ms_at(const EmulatorOptions& options, std::uint64_t start_us,
                         std::uint64_t now_us) {
  const std::uint64_t since_start = now_us > start_us ? now_us - start_us : 0;
  return (options.wall_clock_us + since_start) / 1000U;
}

}  // namespace

void FirmwareNodes::write_power(const FirmwareNode& n, std::uint64_t now_us) {
  (void)now_us;
  std::vector<std::pair<std::string, std::int64_t>> record;
  record.reserve(n.params.size() + 3);
  record.emplace_back(kRecordNodeId, n.node_id);
  record.emplace_back(kRecordBoot, static_cast<std::int64_t>(n.boot_unix_ms));
  if (n.role == FwRole::kImu) record.emplace_back(kRecordImuThread, n.imu_thread ? 1 : 0);
  for (const auto& p : n.params) record.emplace_back(ram_name(p.name), p.value);
  store_->set_all(n.unique_id, record);
}

bool FirmwareNodes::restore(FirmwareNode& n) {
  const auto boot_ms = store_->get(n.unique_id, kRecordBoot);
  if (!boot_ms || *boot_ms < 0) return false;
  // RAM as the last command left it: each parameter's RAM value, else its flash.
  for (auto& p : n.params) {
    p.value = store_->get(n.unique_id, ram_name(p.name))
                  .value_or(store_->get(n.unique_id, p.name).value_or(p.commissioned));
  }
  n.params_changed(kFunctionMotor1);
  n.boot_unix_ms = static_cast<std::uint64_t>(*boot_ms);
  // Uptime continues from the boot: wall clock now minus the boot time, never negative, kept as
  // an offset so that a small start_us cannot underflow.
  const std::uint64_t boot_us = n.boot_unix_ms * 1000U;
  n.uptime_base_us = options_.wall_clock_us > boot_us ? options_.wall_clock_us - boot_us : 0;
  n.boot_us = ctx_.start_us;
  n.tx.reset();
  n.allocation.reset();
  n.anonymous_tid = 0;
  n.node_id = 0;
  const std::int64_t id = store_->get(n.unique_id, kRecordNodeId).value_or(0);
  if (id >= 1 && id <= 127) {
    // A running board keeps its ID until it reboots: no Allocation request.
    n.node_id = static_cast<std::uint8_t>(id);
    n.tx.emplace(n.node_id);
  } else {
    // Still without one: it keeps asking.
    n.allocation.emplace(dronecan::AllocationClientConfig{n.unique_id, 0, n.seed + n.restarts},
                         ctx_.start_us);
  }
  if (n.role == FwRole::kAm32Esc) {
    n.mode = dronecan::NodeStatus::kModeOperational;
    n.next_1hz_us = next_phase(ctx_.start_us, n.uptime_base_us, kSecondUs);
    const std::int64_t rate = n.get("TELEM_RATE");
    n.next_telem_us = rate > 0 ? next_phase(ctx_.start_us, n.uptime_base_us,
                                            kSecondUs / static_cast<std::uint64_t>(rate))
                               : ctx_.start_us;
  } else {
    // [periph-can] process1HzTasks() at every whole second of uptime from 1 s on; it has set
    // OPERATIONAL after its first run.
    n.mode = n.uptime_base_us >= kSecondUs ? dronecan::NodeStatus::kModeOperational
                                           : dronecan::NodeStatus::kModeInitialization;
    n.next_1hz_us = n.uptime_base_us < kSecondUs
                        ? ctx_.start_us + (kSecondUs - n.uptime_base_us)
                        : next_phase(ctx_.start_us, n.uptime_base_us, kSecondUs);
    // The IMU thread runs if it was started at the board's boot.
    n.imu_thread = store_->get(n.unique_id, kRecordImuThread).value_or(0) != 0;
    n.periph_vendor_code = n.uptime_base_us >= kSecondUs ? kPeriphFreeMemoryCapped : 0;
    schedule_sensors(n, ctx_.start_us, n.uptime_base_us);
  }
  reset_outputs(n, ctx_.start_us);
  n.restored = true;
  ++ctx_.counters.restored;
  write_power(n, ctx_.start_us);
  return true;
}

void FirmwareNodes::restart(FirmwareNode& n, std::uint64_t now_us) {
  ++n.restarts;
  ++ctx_.counters.restarts;
  boot(n, now_us);
}

void FirmwareNodes::boot(FirmwareNode& n, std::uint64_t now_us) {
  n.boot_us = now_us;
  n.uptime_base_us = 0;
  n.restored = false;
  n.boot_unix_ms = unix_ms_at(options_, ctx_.start_us, now_us);
  // RAM from flash: what was saved, else what the rig was commissioned with.
  for (auto& p : n.params) {
    p.value = store_->get(n.unique_id, p.name).value_or(p.commissioned);
    // [am32-can] load_settings(): a T_BOOL or T_UINT8 setting out of its range is reset to its
    // default at boot.
    if (n.role == FwRole::kAm32Esc && (p.kind == ParamKind::kUint8 || p.kind == ParamKind::kBool) &&
        (p.value < p.min || p.value > p.max)) {
      p.value = p.firmware_default;
    }
  }
  if (n.role != FwRole::kAm32Esc && n.get("FORMAT_VERSION") != kPeriphFormatVersion) {
    // [periph-par2] load_parameters(): a stored FORMAT_VERSION other than k_format_version
    // erases the storage and every parameter (StorageManager::erase(), AP_Param::erase_all():
    // the firmware defaults, not the commissioning), then saves k_format_version.
    store_->erase_parameters(n.unique_id);
    for (auto& p : n.params) {
      p.value = p.firmware_default;
      store_->set(n.unique_id, p.name, p.value);
    }
    n.find("FORMAT_VERSION")->value = kPeriphFormatVersion;
    store_->set(n.unique_id, "FORMAT_VERSION", kPeriphFormatVersion);
  }
  n.params_changed(kFunctionMotor1);
  n.tx.reset();
  n.allocation.reset();
  n.node_id = 0;
  n.anonymous_tid = 0;
  const std::int64_t can_node = n.get("CAN_NODE");
  // [periph-can] can_start(): CAN_NODE 0..127 is the ID (0: none, ask the allocator); [am32-can]
  // DroneCAN_Startup(): can_node != 0 sets it.
  if (can_node >= 1 && can_node <= 127) {
    n.node_id = static_cast<std::uint8_t>(can_node);
    n.tx.emplace(n.node_id);
  } else {
    // Both firmwares ask for any ID: [periph-can] can_do_dna() "request any ID",
    // [am32-can] PREFERRED_NODE_ID 0.
    n.allocation.emplace(dronecan::AllocationClientConfig{n.unique_id, 0, n.seed + n.restarts},
                         now_us);
  }
  if (n.role == FwRole::kAm32Esc) {
    // [am32-can] send_NodeStatus() always says OPERATIONAL; next_1hz_service_at and
    // next_telem_service_at start at 0 (boot) and advance one period per update.
    n.mode = dronecan::NodeStatus::kModeOperational;
    n.next_1hz_us = now_us;
    n.next_telem_us = now_us;
  } else {
    // [periph-can] can_start(): MODE_INITIALIZATION until the first process1HzTasks(), which
    // runs 1 s after boot (last_1Hz_ms starts at 0), sends NodeStatus, then sets OPERATIONAL.
    // A board allocated later than 1 s after its boot so says OPERATIONAL in its first one.
    n.mode = dronecan::NodeStatus::kModeInitialization;
    n.next_1hz_us = now_us + kSecondUs;
    n.periph_vendor_code = 0;
    // [periph-main] init(): the IMU thread is created only when INS_SAMPLE_RATE is non-zero.
    n.imu_thread = n.role == FwRole::kImu && n.get("INS_SAMPLE_RATE") != 0;
    schedule_sensors(n, now_us, 0);
  }
  reset_outputs(n, now_us);
  write_power(n, now_us);
}

// ---------------------------------------------------------------------------------------------
// Receive

namespace {

// AM32 reads the request's value union through the member its parameter type wants
// ([am32-can] handle_param_GetSet(): integer_value for T_UINT8/T_UINT16, boolean_value for
// T_BOOL, whatever the tag); the union's bytes, as the C layout has them.
std::int64_t union_integer(const dronecan::ParamValue& v) {
  switch (v.tag) {
    case dronecan::ParamValue::Tag::kInteger:
      return v.integer_value;
    case dronecan::ParamValue::Tag::kReal:
      return static_cast<std::int64_t>(std::bit_cast<std::uint32_t>(v.real_value));
    case dronecan::ParamValue::Tag::kBoolean:
      return v.boolean_value;
    case dronecan::ParamValue::Tag::kString: {
      std::int64_t out = v.string_count;
      for (std::size_t i = 0; i < 7 && i < v.string_count; ++i) {
        out |= static_cast<std::int64_t>(static_cast<std::uint8_t>(v.string_value[i]))
               << (8U * (i + 1U));
      }
      return out;
    }
    case dronecan::ParamValue::Tag::kEmpty:
      break;
  }
  return 0;
}

// [periph-can] handle_get_node_info(), [am32-can] handle_GetNodeInfo(): the encoded response.
std::size_t node_info(const FirmwareNode& n, const dronecan::NodeStatus& status,
                      std::span<std::uint8_t> buffer) {
  dronecan::GetNodeInfoResponse r;
  r.status = status;
  r.software_version = n.software;
  r.hardware_version.major = n.hw_major;
  r.hardware_version.minor = n.hw_minor;
  r.hardware_version.unique_id = n.unique_id;
  r.set_name(n.name);
  return dronecan::encode(r, buffer).value_or(0);
}

// [am32-can] set_input(): the arming gate.
void am32_set_input(FirmwareNode& n, std::int16_t input) {
  const bool require_arming = n.get("REQUIRE_ARMING") != 0;
  const bool require_zero = n.get("REQUIRE_ZERO_THROTTLE") != 0;
  if (!n.armed && input != 0 && require_arming && n.dronecan_armed && !require_zero) {
    n.armed = true;  // "allow restart if unexpected ESC reboot in flight"
  }
  n.last_can_input = (n.dronecan_armed || !require_arming) ? input : std::int16_t{0};
  n.input_set = true;
}

}  // namespace

void FirmwareNodes::take(std::uint64_t now_us) {
  ctx_.bus.receive([&](const can::CanFrame& frame) {
    const auto result = rx_.push(frame);
    if (result.status == dronecan::RxStatus::kTransfer) on_transfer(result.transfer, now_us);
  });
  rx_.expire(now_us);
}

void FirmwareNodes::on_transfer(const dronecan::RxTransfer& t, std::uint64_t now_us) {
  if (t.kind == dronecan::TransferKind::kServiceRequest) {
    for (auto& n : nodes_) {
      if (n.allocated() && n.node_id == t.destination_node) {
        ++ctx_.counters.service_requests;
        on_service(n, t, now_us);
        return;
      }
    }
    return;
  }
  if (t.kind == dronecan::TransferKind::kServiceResponse) return;
  if (t.data_type_id == dronecan::Allocation::kType.id) {
    allocation_quirk(t, now_us);
    if (dronecan::Allocation msg; decoded(t, msg)) on_allocation(msg, t.source_node, now_us);
  } else if (t.data_type_id == ctx_.params.ids.raw_command) {
    dronecan::RawCommand msg;
    if (!decoded(t, msg)) return;
    ++ctx_.counters.commands;
    // Stamped with the node's own clock as it handles the command, as the firmware does
    // (AP_Periph handle_esc_rawcommand(): last_esc_raw_command_ms = AP_HAL::millis()), not
    // with the frame's receive time: on a real bus that can be later than this step's now,
    // and ESC_CMD_TIMO's unsigned age then wrapped and zeroed the outputs (seen over vcan:
    // both outputs at zero for ~25 ms every 0.15-0.3 s).
    on_raw_command(msg, now_us);
  } else if (t.data_type_id == dronecan::ArmingStatus::kType.id) {
    if (dronecan::ArmingStatus msg; decoded(t, msg)) on_arming_status(msg);
  } else if (t.data_type_id == dronecan::SafetyState::kType.id) {
    if (dronecan::SafetyState msg; decoded(t, msg)) on_safety_state(msg);
  }
}

template <class Msg>
bool FirmwareNodes::decoded(const dronecan::RxTransfer& t, Msg& msg) {
  if (dronecan::decode(t.payload, msg) == dronecan::DecodeStatus::kOk) return true;
  ++ctx_.counters.decode_errors;
  return false;
}

void FirmwareNodes::on_allocation(const dronecan::Allocation& msg, std::uint8_t source,
                                  std::uint64_t now_us) {
  for (auto& n : nodes_) {
    if (n.allocated() || !n.allocation) continue;
    // The node's own clock, as for RawCommand (AP_Periph's allocation handler reads
    // AP_HAL::millis()).
    n.allocation->on_allocation(msg, source, now_us);
    if (const auto id = n.allocation->node_id()) {
      n.node_id = *id;
      n.tx.emplace(*id);
      write_power(n, now_us);
    }
  }
}

void FirmwareNodes::on_arming_status(const dronecan::ArmingStatus& msg) {
  for (auto& n : nodes_) {
    if (n.role != FwRole::kAm32Esc) continue;  // AP_Periph: soft-armed only, see the doc
    // [am32-can] handle_ArmingStatus(): taken with or without a node ID (the frame
    // filter accepts it), zero input on disarm once commands have come.
    n.dronecan_armed = msg.status == dronecan::ArmingStatus::kStatusFullyArmed;
    if (!n.dronecan_armed && n.get("REQUIRE_ARMING") != 0 && n.last_raw_command_us != 0) {
      am32_set_input(n, 0);
    }
  }
}

void FirmwareNodes::on_safety_state(const dronecan::SafetyState& msg) {
  for (auto& n : nodes_) {
    // [periph-can] onTransferReceived(): nothing but Allocation without a node ID;
    // [periph-rc] rcout_handle_safety_state(): 255 is safety off, anything else on. The
    // state is kept when SafetyState stops coming (no timeout).
    if (n.role != FwRole::kPeriphEsc || !n.allocated()) continue;
    n.safety_off = msg.status == dronecan::SafetyState::kStatusSafetyOff;
    n.new_data = true;
  }
}

void FirmwareNodes::on_raw_command(const dronecan::RawCommand& msg, std::uint64_t now_us) {
  for (auto& n : nodes_) {
    if (n.role == FwRole::kPeriphEsc) {
      if (!n.allocated()) continue;
      // [periph-rc] rcout_esc(): channel i < min(len, 32) sets every output whose function is
      // Motor(i+1), "MAX(0,rc[i])" (no reversal); outputs of higher indices keep their value.
      // [periph-can] handle_esc_rawcommand(): last_esc_num_channels, last_esc_raw_command_ms.
      const std::int64_t channels = std::min<std::int64_t>(msg.cmd_count, kPeriphMotorMax);
      for (int k = 0; k < ctx_.params.esc_count; ++k) {
        const std::int64_t index = n.output_index[static_cast<std::size_t>(k)];
        if (index < 0 || index >= channels) continue;
        n.output[static_cast<std::size_t>(k)] =
            std::max<std::int16_t>(0, msg.cmd[static_cast<std::size_t>(index)]);
      }
      n.last_num_channels = msg.cmd_count;
      n.last_command_us = now_us;
      n.new_data = true;
    } else if (n.role == FwRole::kAm32Esc) {
      // [am32-can] handle_RawCommand(): "see if it is for us" (len > ESC_INDEX); negative
      // values are reverse thrust, 0 unless BI_DIRECTIONAL (not emulated: off by default).
      const std::int64_t index = n.esc_index;
      if (msg.cmd_count <= index) continue;
      const std::int16_t value = msg.cmd[static_cast<std::size_t>(index)];
      ++n.commands_since_status;
      n.last_raw_command_us = now_us;
      am32_set_input(n, std::max<std::int16_t>(value, 0));
    }
  }
}

// ---------------------------------------------------------------------------------------------
// Services

void FirmwareNodes::on_service(FirmwareNode& n, const dronecan::RxTransfer& t,
                               std::uint64_t now_us) {
  const bool am32 = n.role == FwRole::kAm32Esc;
  if (t.data_type_id == dronecan::GetNodeInfoRequest::kType.id) {
    std::array<std::uint8_t, dronecan::GetNodeInfoResponse::kMaxEncodedSize> buffer;
    const auto size = node_info(n, node_status(n, now_us), buffer);
    respond(n, t, dronecan::GetNodeInfoRequest::kType, std::span(buffer.data(), size), now_us);
    return;
  }
  if (t.data_type_id == dronecan::GetSetRequest::kType.id) {
    dronecan::GetSetRequest req;
    if (dronecan::decode(t.payload, req) != dronecan::DecodeStatus::kOk) {
      ++ctx_.counters.decode_errors;
      return;  // both firmwares return on a decode error: no response
    }
    FirmwareParam* p = nullptr;
    const std::string_view name = req.name_view();
    if (!name.empty()) {
      if (am32 || name.size() <= kPeriphMaxNameSize) p = n.find(name);
    } else if (req.index < n.params.size()) {
      p = &n.params[req.index];
    }
    const bool set =
        p != nullptr && !name.empty() && req.value.tag != dronecan::ParamValue::Tag::kEmpty;
    if (set && !am32) {
      // [periph-can] handle_param_getset(): an integer parameter takes an integer value only
      // (otherwise no response at all); AP_Int16::set_and_save_ifchanged() stores it cast to
      // int16, no range check, and saves it at once.
      if (req.value.tag != dronecan::ParamValue::Tag::kInteger) return;
      p->value = static_cast<std::int16_t>(req.value.integer_value);
      n.params_changed(kFunctionMotor1);
      store_->set(n.unique_id, p->name, p->value);
      write_power(n, now_us);
    } else if (set) {
      // [am32-can]: T_UINT8 stores integer_value cast to uint8, T_UINT16 to uint16, T_BOOL
      // boolean_value ? 1 : 0; no range check (load_settings() resets out-of-range T_UINT8 and
      // T_BOOL values at the next boot); in RAM until ExecuteOpcode save.
      const std::int64_t raw = union_integer(req.value);
      switch (p->kind) {
        case ParamKind::kUint8:
          p->value = static_cast<std::uint8_t>(raw);
          break;
        case ParamKind::kUint16:
          p->value = static_cast<std::uint16_t>(raw);
          break;
        case ParamKind::kBool:
          p->value = (raw & 0xFF) != 0 ? 1 : 0;
          break;
        case ParamKind::kInt16:
          p->value = static_cast<std::int16_t>(raw);
          break;
      }
      n.params_changed(kFunctionMotor1);
      write_power(n, now_us);
    }
    dronecan::GetSetResponse r;  // all empty: "no such parameter"
    if (p != nullptr) {
      r.set_name(p->name);
      if (p->kind == ParamKind::kBool) {
        r.value = dronecan::ParamValue::boolean(p->value != 0);
        r.default_value = dronecan::ParamValue::boolean(p->firmware_default != 0);
      } else {
        r.value = dronecan::ParamValue::integer(p->value);
        // AP_Periph answers value and name only; AM32 adds default, max and min.
        if (am32) {
          r.default_value = dronecan::ParamValue::integer(p->firmware_default);
          r.max_value.tag = dronecan::NumericValue::Tag::kInteger;
          r.max_value.integer_value = p->max;
          r.min_value.tag = dronecan::NumericValue::Tag::kInteger;
          r.min_value.integer_value = p->min;
        }
      }
      if (!am32 && p->kind == ParamKind::kBool) r.default_value = {};
    }
    std::array<std::uint8_t, dronecan::GetSetResponse::kMaxEncodedSize> buffer;
    const auto size = dronecan::encode(r, buffer);
    respond(n, t, dronecan::GetSetRequest::kType, std::span(buffer.data(), size.value_or(0)),
            now_us);
    return;
  }
  if (t.data_type_id == dronecan::ExecuteOpcodeRequest::kType.id) {
    dronecan::ExecuteOpcodeRequest req;
    if (dronecan::decode(t.payload, req) != dronecan::DecodeStatus::kOk) {
      ++ctx_.counters.decode_errors;
      return;
    }
    dronecan::ExecuteOpcodeResponse r;
    if (!am32) {
      // [periph-can] handle_param_executeopcode(): erase restores every default; any opcode is
      // answered ok (a set was saved already, so save has nothing left to do).
      if (req.opcode == dronecan::ExecuteOpcodeRequest::kOpcodeErase) erase(n);
      r.ok = true;
    } else {
      // [am32-can] handle_param_ExecuteOpcode(): save and erase only when safe_to_write_settings()
      // (!running || newinput == 0); other opcodes are not ok.
      const bool safe = !(n.armed && n.last_can_input != 0);
      if (req.opcode == dronecan::ExecuteOpcodeRequest::kOpcodeErase && safe) {
        erase(n);
        r.ok = true;
      } else if (req.opcode == dronecan::ExecuteOpcodeRequest::kOpcodeSave && safe) {
        save(n);
        r.ok = true;
      }
    }
    std::array<std::uint8_t, dronecan::ExecuteOpcodeResponse::kMaxEncodedSize> buffer;
    const auto size = dronecan::encode(r, buffer);
    respond(n, t, dronecan::ExecuteOpcodeRequest::kType, std::span(buffer.data(), size.value_or(0)),
            now_us);
    return;
  }
  if (t.data_type_id == dronecan::RestartNodeRequest::kType.id) {
    dronecan::RestartNodeRequest req;
    if (dronecan::decode(t.payload, req) != dronecan::DecodeStatus::kOk) {
      ++ctx_.counters.decode_errors;
      return;
    }
    // Neither firmware checks the magic number (the DSDL says a node should): AP_Periph answers
    // ok and reboots 1 s later ([periph-can] onTransferReceived(), can_update()); AM32 turns
    // its outputs off and resets at once, without an answer ([am32-can] handle_RestartNode()).
    if (am32) {
      restart(n, now_us);
      return;
    }
    dronecan::RestartNodeResponse r;
    r.ok = true;
    std::array<std::uint8_t, dronecan::RestartNodeResponse::kMaxEncodedSize> buffer;
    const auto size = dronecan::encode(r, buffer);
    respond(n, t, dronecan::RestartNodeRequest::kType, std::span(buffer.data(), size.value_or(0)),
            now_us);
    n.reboot_at_us = now_us + kPeriphRebootDelayUs;
  }
}

void FirmwareNodes::save(FirmwareNode& n) {
  for (const auto& p : n.params) store_->set(n.unique_id, p.name, p.value);
}

void FirmwareNodes::erase(FirmwareNode& n) {
  // AP_Periph: StorageManager::erase() and the defaults; AM32: the default block written to
  // flash and loaded (the CAN settings, 0xFF there, reset to their defaults by load_settings()).
  for (auto& p : n.params) {
    p.value = p.firmware_default;
  }
  n.params_changed(kFunctionMotor1);
  for (const auto& p : n.params) store_->set(n.unique_id, p.name, p.value);
  write_power(n, 0);
}

// ---------------------------------------------------------------------------------------------
// Per step

void FirmwareNodes::update(std::uint64_t now_us) {
  const double t = ctx_.session_s(now_us);
  for (std::size_t target = 0; target < 2; ++target) {
    if (restart_done_[target] || t < ctx_.faults.node_restart_at_s[target]) continue;
    restart_done_[target] = true;
    for (auto& n : nodes_) {
      if ((n.role == FwRole::kImu) != (target == 0)) continue;
      restart(n, now_us);
    }
  }
  // power-cycle@T: every board loses power and boots (RAM lost, flash kept).
  if (!power_cycle_done_ && t >= ctx_.faults.power_cycle_at_s) {
    power_cycle_done_ = true;
    for (auto& n : nodes_) restart(n, now_us);
  }
  for (auto& n : nodes_) {
    if (now_us >= n.reboot_at_us) restart(n, now_us);
  }
  // Allocation requests: anonymous, one frame each ([periph-can] can_do_dna(), [am32-can]
  // request_DNA(), both at CANARD_TRANSFER_PRIORITY_LOW).
  for (auto& n : nodes_) {
    if (n.allocated() || !n.allocation) continue;
    const auto request = n.allocation->poll(now_us);
    if (!request) continue;
    std::array<std::uint8_t, dronecan::Allocation::kMaxEncodedSize> buffer;
    const auto size = dronecan::encode(*request, buffer);
    can::CanFrame frame;
    const auto status = dronecan::make_anonymous_frame(
        dronecan::Allocation::kType, dronecan::kPriorityLow, n.anonymous_tid++,
        std::span(buffer.data(), size.value_or(0)), now_us, frame);
    if (status != dronecan::SplitStatus::kOk) {
      ++ctx_.counters.tx_failures;
      continue;
    }
    ++ctx_.counters.allocation_requests;
    std::array<can::CanFrame, 1> one{frame};
    ctx_.bus.emit(one, 1);
    // On a real bus the other allocatees hear it too (they share one endpoint here): rule C,
    // "Allocation request from another allocatee" resets their exchange.
    for (auto& other : nodes_) {
      if (&other == &n || other.allocated() || !other.allocation) continue;
      other.allocation->on_allocation(*request, 0, now_us);
    }
    // ... and the allocated AP_Periph boards answer it (allocation_quirk()).
    dronecan::RxTransfer heard;
    heard.data_type_id = dronecan::Allocation::kType.id;
    heard.kind = dronecan::TransferKind::kAnonymousMessage;
    heard.source_node = 0;
    heard.priority = dronecan::kPriorityLow;
    heard.transfer_id = static_cast<std::uint8_t>((n.anonymous_tid - 1U) & 31U);
    heard.frame_count = 1;
    allocation_quirk(heard, now_us);
  }
  // The ESCs.
  for (auto& n : nodes_) {
    if (n.role == FwRole::kPeriphEsc) {
      // [periph-rc] rcout_update(): ESC_CMD_TIMO (negative taken as 0, 0: never) zeroes the
      // outputs once, until commands come again.
      const std::int64_t timeout_ms = n.command_timeout_ms;
      if (timeout_ms != 0 && n.last_num_channels > 0 &&
          now_us - n.last_command_us >= static_cast<std::uint64_t>(timeout_ms) * 1000U) {
        n.output.fill(0);
        n.last_num_channels = 0;
        n.new_data = true;
        ++ctx_.counters.command_timeouts;
      }
    } else if (n.role == FwRole::kAm32Esc && n.allocated()) {
      // [am32-can] DroneCAN_update(), only once the node has its ID: the 250 ms command
      // timeout, then the 1 kHz re-injection of the last input (which feeds main.c even without
      // commands). At ea6b5077 the re-injection also refreshes last_raw_command_us, so the
      // timeout can never fire while the loop runs; later code stops that (the comment at the
      // failsafe there: "the 1kHz re-injection below is disabled once last_raw_command_us is
      // cleared"). The emulator keeps the timeout working, as intended.
      if (n.last_raw_command_us != 0 && now_us - n.last_raw_command_us > kAm32CommandTimeoutUs) {
        n.last_raw_command_us = 0;
        am32_set_input(n, 0);
        ++ctx_.counters.command_timeouts;
      }
      n.input_set = true;
    }
    if (n.role == FwRole::kAm32Esc && n.input_set) {
      // [am32-main] tenKhzRoutine(), with or without a node ID once an input was set: not
      // armed until the input has been 0 for one second.
      if (!n.armed) {
        if (n.last_can_input == 0) {
          if (!n.zero_running) {
            n.zero_running = true;
            n.zero_since_us = now_us;
          } else if (now_us - n.zero_since_us > kAm32ZeroToArmUs) {
            n.armed = true;
          }
        } else {
          n.zero_running = false;
        }
      }
    }
  }
  for (int k = 0; k < ctx_.params.esc_count; ++k) {
    const auto kk = static_cast<std::size_t>(k);
    std::int16_t wanted = 0;  // what the firmware was told
    std::int16_t out = 0;     // what reaches the motor
    for (const auto& n : nodes_) {
      if (n.role == FwRole::kPeriphEsc) {
        wanted = n.output[kk];
        out = n.safety_off ? n.output[kk] : std::int16_t{0};
      } else if (n.role == FwRole::kAm32Esc && n.motor == k) {
        wanted = n.last_can_input;
        out = n.armed && n.input_set ? n.last_can_input : std::int16_t{0};
      }
    }
    if (t >= ctx_.faults.esc_refuse_at_s[ctx_.params.esc_indices[kk]]) out = 0;
    if (wanted != 0 && out == 0) ++ctx_.counters.refused_commands;
    ctx_.applied[kk] = out;
  }
  ctx_.rig.command(ctx_.applied);
}

dronecan::NodeStatus FirmwareNodes::node_status(const FirmwareNode& n, std::uint64_t now_us) const {
  dronecan::NodeStatus s;
  const std::uint64_t since_boot = now_us > n.boot_us ? now_us - n.boot_us : 0;
  s.uptime_sec = static_cast<std::uint32_t>((n.uptime_base_us + since_boot) / kSecondUs);
  s.mode = n.mode;
  const std::size_t target = n.role == FwRole::kImu ? 0U : 1U;
  if (ctx_.session_s(now_us) >= ctx_.faults.node_health_at_s[target]) {
    s.health = ctx_.faults.node_health_level[target];
  }
  // AM32: RawCommands since the last NodeStatus; AP_Periph: the free memory, capped at 65535
  // ([periph-can] node_status_send()), 0 until the first NodeStatus set it.
  s.vendor_specific_status_code =
      n.role == FwRole::kAm32Esc ? n.commands_since_status : n.periph_vendor_code;
  return s;
}

void FirmwareNodes::send_node_status(FirmwareNode& n, std::uint64_t now_us) {
  if (n.role != FwRole::kAm32Esc) n.periph_vendor_code = kPeriphFreeMemoryCapped;
  const dronecan::NodeStatus s = node_status(n, now_us);
  std::array<std::uint8_t, dronecan::NodeStatus::kMaxEncodedSize> buffer;
  const auto size = dronecan::encode(s, buffer);
  // [periph-can] node_status_send() and [am32-can] send_NodeStatus(): priority LOW.
  send(n, with_id(dronecan::NodeStatus::kType, ctx_.params.ids.node_status), dronecan::kPriorityLow,
       std::span(buffer.data(), size.value_or(0)), now_us);
  ++ctx_.counters.node_status;
  if (n.role == FwRole::kAm32Esc) n.commands_since_status = 0;
}

void FirmwareNodes::send_esc_status(FirmwareNode& n, int motor, std::uint8_t esc_index,
                                    std::uint64_t now_us) {
  if (ctx_.session_s(now_us) >= ctx_.faults.esc_silence_at_s[esc_index]) return;
  dronecan::EscStatus msg = esc_status(ctx_.rig, motor, esc_index);
  // The same synthetic sensor values as the static profile (the rig's thrust through the motor
  // model); power_rating_pct 0: AM32 leaves it 0, AP_Periph fills it only with extended
  // telemetry.
  msg.power_rating_pct = 0;
  // An ESC driving zero is not commutating: it measures no speed ([am32-can] send_ESCStatus()
  // reports e_rpm, which only commutation updates), so a refusing ESC says 0 rpm at once while
  // the rotor coasts down in the physics.
  if (ctx_.applied[static_cast<std::size_t>(motor)] == 0) msg.rpm = 0;
  send(n, with_id(dronecan::EscStatus::kType, ctx_.params.ids.esc_status), dronecan::kPriorityLow,
       Encoded(msg).payload(), now_us);
  ++ctx_.counters.esc_status;
}

void FirmwareNodes::publish_periodic(std::uint64_t now_us) {
  const double t = ctx_.session_s(now_us);
  for (auto& n : nodes_) {
    bool silent = false;
    if (n.role == FwRole::kImu) {
      silent = t >= ctx_.faults.imu_silence_at_s;
    } else if (n.role == FwRole::kAm32Esc) {
      silent = t >= ctx_.faults.esc_silence_at_s[static_cast<std::size_t>(n.esc_index & 31)];
    } else {
      // The ESC board goes silent only when every ESC it carries is silenced.
      silent = ctx_.params.esc_count > 0;
      for (int k = 0; k < ctx_.params.esc_count; ++k) {
        silent =
            silent &&
            t >= ctx_.faults.esc_silence_at_s[ctx_.params.esc_indices[static_cast<std::size_t>(k)]];
      }
    }
    if (n.role != FwRole::kAm32Esc) {
      // [periph-can] process1HzTasks(): runs with or without a node ID; canard_broadcast()
      // refuses everything but Allocation until there is one.
      while (now_us >= n.next_1hz_us) {
        if (n.allocated() && !silent) send_node_status(n, now_us);
        n.mode = dronecan::NodeStatus::kModeOperational;
        n.next_1hz_us += kSecondUs;
      }
    }
    if (n.role == FwRole::kImu) {
      periph_sensors(n, now_us, n.allocated() && !silent,
                     [&](const dronecan::DataType& type, std::span<const std::uint8_t> payload) {
                       send(n, type, dronecan::kPriorityLow, payload, now_us);
                     });
    }
    if (!n.allocated()) continue;
    if (n.role == FwRole::kAm32Esc) {
      // [am32-can] DroneCAN_update(): at most one of each per update, each deadline advanced
      // by one period (a node allocated late catches up on the missed ones, one per update).
      if (now_us >= n.next_1hz_us) {
        n.next_1hz_us += kSecondUs;
        if (!silent) send_node_status(n, now_us);
      }
      const std::int64_t rate = n.get("TELEM_RATE");
      if (rate > 0 && now_us >= n.next_telem_us) {
        n.next_telem_us += kSecondUs / static_cast<std::uint64_t>(rate);
        send_esc_status(n, n.motor, static_cast<std::uint8_t>(n.esc_index & 31), now_us);
      }
    } else if (n.role == FwRole::kPeriphEsc && n.new_data) {
      // [periph-rc] rcout_update(): only when new output data came (a RawCommand, a
      // SafetyState, the timeout's zeroing), at most every 1000/ESC_TELEM_RATE ms, and
      // [periph-can] esc_telem_update(): only for ESCs with telemetry, esc_index the motor
      // number of the output's function.
      n.new_data = false;
      if (options_.esc_telemetry && now_us - n.last_telem_us >= n.telem_period_us) {
        n.last_telem_us = now_us;
        for (int k = 0; k < ctx_.params.esc_count; ++k) {
          const std::int64_t index = n.output_index[static_cast<std::size_t>(k)];
          if (index < 0 || index >= kPeriphMotorMax) continue;
          send_esc_status(n, k, static_cast<std::uint8_t>(index), now_us);
        }
      }
    }
  }
}

bool FirmwareNodes::publish_imu(const devices::ImuSample& sample, std::uint64_t bus_us) {
  for (auto& n : nodes_) {
    // [periph-main] no IMU thread unless INS_SAMPLE_RATE was non-zero at boot.
    if (n.role != FwRole::kImu || !n.imu_thread) continue;
    // The INS accumulates every sample until the thread's next imu.update() (delta angle and
    // velocity over the whole interval).
    for (std::size_t i = 0; i < 3; ++i) {
      n.gyro_integral[i] += sample.rate_integral_rad[i];
      n.accel_integral[i] += sample.accel_mps2[i] * sample.integration_interval_s;
    }
    n.interval_s += sample.integration_interval_s;
    // [periph-imu25] can_imu_update(): each loop first sleeps 1000U / g.imu_sample_rate ms
    // (read on every loop, so a set takes effect at once; 0 or negative: no sleep, as the
    // unsigned division gives 0 on the board's core), then takes what the INS has.
    const std::int64_t rate = n.get("INS_SAMPLE_RATE");
    const std::uint64_t period_us =
        rate > 0 ? (1000U / static_cast<std::uint64_t>(rate)) * 1000U : 0;
    // Half a sample of slack: the samples arrive at the IMU rate, the sleep is in whole ms.
    const auto half_sample_us = static_cast<std::uint64_t>(sample.integration_interval_s * 0.5e6);
    if (n.imu_sent && bus_us - n.last_imu_us + half_sample_us < period_us) continue;
    n.imu_sent = true;
    n.last_imu_us = bus_us;
    // [periph-imu25]: timestamp left 0; the integrals, the latest acceleration and (new in the
    // 2025 imu.cpp) the latest gyro rate filled; priority HIGH. canard_broadcast() refuses it
    // without a node ID, but the INS's interval is consumed all the same.
    ImuReading reading;
    reading.interval_s = n.interval_s;
    reading.rate_latest = sample.rate_rad_s;
    reading.rate_integral = n.gyro_integral;
    reading.accel_latest = sample.accel_mps2;
    reading.accel_integral = n.accel_integral;
    n.gyro_integral.fill(0.0);
    n.accel_integral.fill(0.0);
    n.interval_s = 0.0;
    if (!n.allocated()) continue;
    send(n, with_id(dronecan::RawImu::kType, ctx_.params.ids.raw_imu), dronecan::kPriorityHigh,
         Encoded(raw_imu(reading, 0)).payload(), bus_us);
    ++ctx_.counters.raw_imu;
  }
  return true;
}

// ---------------------------------------------------------------------------------------------
// Send

void FirmwareNodes::send(FirmwareNode& n, const dronecan::DataType& type, std::uint8_t priority,
                         std::span<const std::uint8_t> payload, std::uint64_t now_us) {
  if (n.tx) ctx_.bus.send(*n.tx, type, priority, payload, now_us);
}

void FirmwareNodes::respond(FirmwareNode& n, const dronecan::RxTransfer& request,
                            const dronecan::DataType& type, std::span<const std::uint8_t> payload,
                            std::uint64_t now_us) {
  if (!n.tx) return;
  // Both firmwares answer with the request's transfer ID and priority (canard_respond(),
  // canardRequestOrRespond(..., transfer->priority, CanardResponse, ...)).
  const auto split = n.tx->send_response(type, request.source_node, request.transfer_id,
                                         request.priority, payload, now_us, ctx_.bus.tx_frames());
  if (split.status != dronecan::SplitStatus::kOk) {
    ++ctx_.counters.tx_failures;
    return;
  }
  ++ctx_.counters.service_responses;
  ctx_.bus.emit(ctx_.bus.tx_frames(), split.frames);
}

void FirmwareNodes::allocation_quirk(const dronecan::RxTransfer& t, std::uint64_t now_us) {
  // [periph-can] once a board has its node ID, shouldAcceptTransfer() and onTransferReceived()
  // switch on the data type ID alone, whatever the transfer kind: Allocation's ID 1 is
  // GetNodeInfo's, so the board takes the message for a GetNodeInfo request and
  // handle_get_node_info() answers it with canard_respond(): a GetNodeInfo response to the
  // message's source node (0 for an anonymous allocatee's request), with its transfer ID and
  // priority ([canard] canardRequestOrRespondObj() does not check the destination).
  // shouldAcceptTransfer() gives GetNodeInfo's signature, and [canard] canardHandleRxFrame()
  // checks a multi-frame transfer's CRC with it: a multi-frame Allocation (an allocator's
  // answer with 12 or 16 unique-ID bytes) fails (CANARD_ERROR_RX_BAD_CRC) and gets nothing.
  // A single frame has no CRC. AM32 is not affected: it checks the transfer kind ([am32-can]
  // shouldAcceptTransfer(), onTransferReceived()) and handle_DNA_Allocation() returns once
  // allocated.
  if (t.frame_count > 1) return;
  for (auto& n : nodes_) {
    if (n.role == FwRole::kAm32Esc || !n.allocated() || !n.tx) continue;
    if (ctx_.session_s(now_us) >= ctx_.faults.imu_silence_at_s && n.role == FwRole::kImu) continue;
    std::array<std::uint8_t, dronecan::GetNodeInfoResponse::kMaxEncodedSize> buffer;
    const auto size = node_info(n, node_status(n, now_us), buffer);
    // The project's transmitter refuses destination 0 (the DSDL has no such response); the
    // firmware sends it. Split to a stand-in destination, then clear the destination field
    // (bits 8-14 of a service frame's ID; the transfer CRC does not cover the ID).
    const std::uint8_t destination = t.source_node;
    const std::uint8_t stand_in = destination != 0 ? destination : (n.node_id == 1 ? 2 : 1);
    const auto split = n.tx->send_response(
        dronecan::GetNodeInfoRequest::kType, stand_in, t.transfer_id, t.priority,
        std::span(buffer.data(), size), now_us, ctx_.bus.tx_frames());
    if (split.status != dronecan::SplitStatus::kOk) {
      ++ctx_.counters.tx_failures;
      continue;
    }
    if (destination == 0) {
      for (std::size_t i = 0; i < split.frames; ++i) ctx_.bus.tx_frames()[i].id &= ~(0x7FU << 8U);
    }
    ++ctx_.counters.service_responses;
    ++ctx_.counters.allocation_quirk_responses;
    ctx_.bus.emit(ctx_.bus.tx_frames(), split.frames);
  }
}

std::unique_ptr<NodeSet> make_firmware_nodes(NodeContext& context, const EmulatorOptions& options,
                                             std::uint64_t seed) {
  return std::make_unique<FirmwareNodes>(context, options, seed);
}

std::vector<EmulatedNodeInfo> FirmwareNodes::nodes() const {
  std::vector<EmulatedNodeInfo> out;
  for (const auto& n : nodes_) {
    out.push_back({n.role_byte, n.unique_id, n.name, n.node_id, n.restarts, n.restored});
  }
  return out;
}

}  // namespace axisbench::emulator
