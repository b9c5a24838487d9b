// The AP_Periph firmware's behaviours (ArduPilot Tools/AP_Periph): the IMU board, which both
// firmware profiles put on the bus, and what the ESC board (ap_periph_nodes.cpp) shares with it:
// identity, parameters, services, NodeStatus, the Allocation quirk. The references ([periph-can],
// ...) are listed in firmware_node.hpp.

#include <bit>
#include <cmath>
#include <limits>

#include "axisbench/dronecan/messages.hpp"
#include "firmware_nodes.hpp"
#include "node_messages.hpp"
#include "periph_sensors.hpp"

namespace axisbench::emulator {
namespace {

using ParamKind = FirmwareParam::Kind;

// [periph-can] can_update(): "if there is a reboot scheduled, do it 1 second after request to
// allow the acknowledgement to be sent".
constexpr std::uint64_t kPeriphRebootDelayUs = 1'000'000;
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

}  // namespace

FirmwareNode FirmwareNodes::periph_board(FwRole role, std::uint8_t role_byte, const char* board) {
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
}

// ---------------------------------------------------------------------------------------------
// Boot and restore

void FirmwareNodes::load_settings(FirmwareNode& n) {
  if (n.get("FORMAT_VERSION") == kPeriphFormatVersion) return;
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

void FirmwareNodes::schedule_boot(FirmwareNode& n, std::uint64_t now_us) {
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

void FirmwareNodes::schedule_restored(FirmwareNode& n) {
  const std::uint64_t start_us = ctx_.start_us;
  // [periph-can] process1HzTasks() at every whole second of uptime from 1 s on; it has set
  // OPERATIONAL after its first run.
  n.mode = n.uptime_base_us >= kSecondUs ? dronecan::NodeStatus::kModeOperational
                                         : dronecan::NodeStatus::kModeInitialization;
  n.next_1hz_us = n.uptime_base_us < kSecondUs ? start_us + (kSecondUs - n.uptime_base_us)
                                               : next_phase(start_us, n.uptime_base_us, kSecondUs);
  // The IMU thread runs if it was started at the board's boot.
  n.imu_thread = store_->get(n.unique_id, kRecordImuThread).value_or(0) != 0;
  n.periph_vendor_code = n.uptime_base_us >= kSecondUs ? kPeriphFreeMemoryCapped : 0;
  schedule_sensors(n, start_us, n.uptime_base_us);
}

// ---------------------------------------------------------------------------------------------
// Services

bool FirmwareNodes::name_searchable(const FirmwareNode&, std::string_view name) const {
  return name.size() <= kPeriphMaxNameSize;
}

bool FirmwareNodes::set_param(FirmwareNode& n, FirmwareParam& p, const dronecan::GetSetRequest& req,
                              std::uint64_t) {
  // [periph-can] handle_param_getset(): an integer parameter takes an integer value only
  // (otherwise no response at all); AP_Int16::set_and_save_ifchanged() stores it cast to
  // int16, no range check, and saves it at once.
  if (req.value.tag != dronecan::ParamValue::Tag::kInteger) return false;
  p.value = static_cast<std::int16_t>(req.value.integer_value);
  n.params_changed(kFunctionMotor1);
  store_->set(n.unique_id, p.name, p.value);
  write_power(n);
  return true;
}

dronecan::GetSetResponse FirmwareNodes::param_answer(const FirmwareNode&,
                                                     const FirmwareParam& p) const {
  // AP_Periph answers value and name only.
  dronecan::GetSetResponse r;
  r.set_name(p.name);
  r.value = p.kind == FirmwareParam::Kind::kBool ? dronecan::ParamValue::boolean(p.value != 0)
                                                 : dronecan::ParamValue::integer(p.value);
  return r;
}

bool FirmwareNodes::execute_opcode(FirmwareNode& n, const dronecan::ExecuteOpcodeRequest& req) {
  // [periph-can] handle_param_executeopcode(): erase restores every default; any opcode is
  // answered ok (a set was saved already, so save has nothing left to do).
  if (req.opcode == dronecan::ExecuteOpcodeRequest::kOpcodeErase) erase(n);
  return true;
}

void FirmwareNodes::restart_request(FirmwareNode& n, const dronecan::RxTransfer& t,
                                    std::uint64_t now_us) {
  // Neither firmware checks the magic number (the DSDL says a node should): AP_Periph answers
  // ok and reboots 1 s later ([periph-can] onTransferReceived(), can_update()).
  dronecan::RestartNodeResponse r;
  r.ok = true;
  respond(n, t, dronecan::RestartNodeRequest::kType, Encoded(r).payload(), now_us);
  n.reboot_at_us = now_us + kPeriphRebootDelayUs;
}

// ---------------------------------------------------------------------------------------------
// NodeStatus

std::uint16_t FirmwareNodes::vendor_status_code(const FirmwareNode& n) const {
  // The free memory, capped at 65535 ([periph-can] node_status_send()), 0 until the first
  // NodeStatus set it.
  return n.periph_vendor_code;
}

std::uint16_t FirmwareNodes::send_vendor_status_code(FirmwareNode& n) {
  n.periph_vendor_code = kPeriphFreeMemoryCapped;
  return n.periph_vendor_code;
}

void FirmwareNodes::periph_1hz(FirmwareNode& n, std::uint64_t now_us, bool silent) {
  // [periph-can] process1HzTasks(): runs with or without a node ID; canard_broadcast()
  // refuses everything but Allocation until there is one.
  while (now_us >= n.next_1hz_us) {
    if (n.allocated() && !silent) send_node_status(n, now_us);
    n.mode = dronecan::NodeStatus::kModeOperational;
    n.next_1hz_us += kSecondUs;
  }
}

// ---------------------------------------------------------------------------------------------
// The IMU board

void FirmwareNodes::publish_imu_board(FirmwareNode& n, std::uint64_t now_us, bool silent) {
  periph_1hz(n, now_us, silent);
  periph_sensors(n, now_us, n.allocated() && !silent);
}

// The sensor tasks at bus time `now_us`: each due one advances to its next phase and, when
// `on_bus` (the board has its node ID, canard_broadcast() refuses without, and is not
// silenced), sends its message(s). Priority LOW for all: [periph-mag], [periph-baro],
// [periph-gps] canard_broadcast(..., CANARD_TRANSFER_PRIORITY_LOW). Stack buffers only.
void FirmwareNodes::periph_sensors(FirmwareNode& n, std::uint64_t now_us, bool on_bus) {
  const auto send_sensor = [&](const dronecan::DataType& type,
                               std::span<const std::uint8_t> payload) {
    send(n, type, dronecan::kPriorityLow, payload, now_us);
  };

  const auto payload = [](const auto& buffer, std::optional<std::size_t> size) {
    return std::span<const std::uint8_t>(buffer.data(), size.value_or(0));
  };
  if (now_us >= n.next_mag_us) {
    n.next_mag_us = next_deadline(n.next_mag_us, now_us, kMagPeriodUs);
    if (on_bus) {
      std::array<std::uint8_t, periph::MagneticFieldStrength::kMaxEncodedSize> buffer;
      send_sensor(periph::MagneticFieldStrength::kType,
                  payload(buffer, periph::encode(kBoardField, buffer)));
    }
  }
  if (now_us >= n.next_baro_us) {
    n.next_baro_us = next_deadline(n.next_baro_us, now_us, kBaroPeriodUs);
    if (on_bus) {
      std::array<std::uint8_t, periph::StaticPressure::kMaxEncodedSize> pressure;
      send_sensor(periph::StaticPressure::kType,
                  payload(pressure, periph::encode(kBoardPressure, pressure)));
      std::array<std::uint8_t, periph::StaticTemperature::kMaxEncodedSize> temperature;
      send_sensor(periph::StaticTemperature::kType,
                  payload(temperature, periph::encode(kBoardTemperature, temperature)));
    }
  }
  if (now_us >= n.next_gnss_us) {
    n.next_gnss_us = next_deadline(n.next_gnss_us, now_us, kGnssPeriodUs);
    if (on_bus) {
      const std::uint64_t since_boot = now_us > n.boot_us ? now_us - n.boot_us : 0;
      std::array<std::uint8_t, periph::Fix2::kMaxEncodedSize> fix;
      send_sensor(periph::Fix2::kType,
                  payload(fix, periph::encode(board_fix(n.uptime_base_us + since_boot), fix)));
      std::array<std::uint8_t, periph::GnssAuxiliary::kMaxEncodedSize> aux;
      send_sensor(periph::GnssAuxiliary::kType, payload(aux, periph::encode(kBoardGnssAux, aux)));
      std::array<std::uint8_t, periph::GnssStatus::kMaxEncodedSize> status;
      send_sensor(periph::GnssStatus::kType,
                  payload(status, periph::encode(kBoardGnssStatus, status)));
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
    send(n, with_id(dronecan::RawImu::kType, params_.ids.raw_imu), dronecan::kPriorityHigh,
         Encoded(raw_imu(reading, 0)).payload(), bus_us);
    ++ctx_.counters.raw_imu;
  }
  return true;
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
    if (!n.periph() || !n.allocated() || !n.tx) continue;
    if (ctx_.session_s(now_us) >= ctx_.faults.imu_silence_at_s && n.role == FwRole::kImu) continue;
    std::array<std::uint8_t, dronecan::GetNodeInfoResponse::kMaxEncodedSize> buffer;
    const auto size = node_info(n, node_status(n, now_us, vendor_status_code(n)), buffer);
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

}  // namespace axisbench::emulator
