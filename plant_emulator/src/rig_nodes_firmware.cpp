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
//  [am32-can]    am32-firmware/AM32@ea6b5077c554d7f2cfdbc0d47de4a4fb89d4e3ab
//                Src/DroneCAN/DroneCAN.c
//  [am32-main]   am32-firmware/AM32 Src/main.c, tenKhzRoutine() (self-arming)
//  [am32-ver]    am32-firmware/AM32@011a93c4c715a1e360d0ddd06a2ab2d05277efea Inc/version.h
//  [am32-tgt]    am32-firmware/AM32@0047ea85f905c7e400995e636781b114592375a3 Inc/targets.h
// docs/emulator.md lists the behaviours with these references.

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
#include "firmware_node.hpp"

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

dronecan::DataType with_id(dronecan::DataType type, std::uint16_t id) {
  type.id = id;
  return type;
}

std::string hex(const dronecan::UniqueId& id) {
  std::string out;
  char b[3];
  for (auto v : id) {
    std::snprintf(b, sizeof b, "%02x", static_cast<unsigned>(v));
    out += b;
  }
  return out;
}

using Kind = EmulatedRigNodes::FwParam;

}  // namespace

const char* to_string(NodeProfile profile) noexcept {
  switch (profile) {
    case NodeProfile::kStatic:
      return "static";
    case NodeProfile::kApPeriph:
      return "ap_periph";
    case NodeProfile::kAm32:
      return "am32";
  }
  return "static";
}

std::optional<NodeProfile> parse_node_profile(std::string_view text) noexcept {
  if (text == "static") return NodeProfile::kStatic;
  if (text == "ap_periph") return NodeProfile::kApPeriph;
  if (text == "am32") return NodeProfile::kAm32;
  return std::nullopt;
}

dronecan::UniqueId emulated_unique_id(std::uint8_t role) noexcept {
  dronecan::UniqueId id{};
  const char prefix[] = "AXBEMU";
  for (std::size_t i = 0; i < 6; ++i) id[i] = static_cast<std::uint8_t>(prefix[i]);
  id[6] = role;
  return id;
}

// ---------------------------------------------------------------------------------------------
// NodeParamStore

NodeParamStore::NodeParamStore(std::string path) : path_(std::move(path)) {
  std::ifstream in(path_);
  if (!in) return;  // first run: created on the first save
  std::string line;
  int number = 0;
  while (std::getline(in, line)) {
    ++number;
    if (line.empty() || line[0] == '#') continue;
    std::istringstream fields(line);
    std::string uid, name, value, extra;
    fields >> uid >> name >> value;
    const bool hex_ok = uid.size() == 32 && std::all_of(uid.begin(), uid.end(), [](char c) {
                          return std::isxdigit(static_cast<unsigned char>(c)) != 0;
                        });
    std::size_t used = 0;
    std::int64_t v = 0;
    bool number_ok = false;
    try {
      v = std::stoll(value, &used);
      number_ok = used == value.size();
    } catch (const std::exception&) {
      number_ok = false;
    }
    if (!hex_ok || name.empty() || !number_ok || (fields >> extra)) {
      throw std::runtime_error("emulator state file '" + path_ + "' line " +
                               std::to_string(number) +
                               ": expected '<32 hex digits> <NAME> <integer>', got '" + line + "'");
    }
    std::transform(uid.begin(), uid.end(), uid.begin(),
                   [](char c) { return static_cast<char>(std::tolower(c)); });
    values_[uid + " " + name] = v;
  }
}

std::optional<std::int64_t> NodeParamStore::get(const dronecan::UniqueId& node,
                                                std::string_view name) const {
  const auto it = values_.find(hex(node) + " " + std::string(name));
  if (it == values_.end()) return std::nullopt;
  return it->second;
}

void NodeParamStore::set(const dronecan::UniqueId& node, std::string_view name,
                         std::int64_t value) {
  values_[hex(node) + " " + std::string(name)] = value;
  write();
}

void NodeParamStore::set_all(const dronecan::UniqueId& node,
                             std::span<const std::pair<std::string, std::int64_t>> values) {
  const std::string prefix = hex(node) + " ";
  bool changed = false;
  for (const auto& [name, value] : values) {
    auto [it, inserted] = values_.try_emplace(prefix + name, value);
    if (!inserted && it->second != value) {
      it->second = value;
      changed = true;
    }
    changed = changed || inserted;
  }
  if (changed) write();
}

void NodeParamStore::erase_parameters(const dronecan::UniqueId& node) {
  const std::string prefix = hex(node) + " ";
  for (auto it = values_.lower_bound(prefix);
       it != values_.end() && it->first.compare(0, prefix.size(), prefix) == 0;) {
    if (is_power_record(std::string_view(it->first).substr(prefix.size()))) {
      ++it;
    } else {
      it = values_.erase(it);
    }
  }
  write();
}

bool NodeParamStore::is_power_record(std::string_view name) noexcept {
  return !name.empty() && std::islower(static_cast<unsigned char>(name[0])) != 0;
}

void NodeParamStore::write() const {
  if (path_.empty()) return;
  std::ofstream out(path_, std::ios::trunc);
  out << "# axisbench plant emulator: saved parameters of the emulated nodes\n"
         "# <unique ID> <parameter> <value>\n";
  for (const auto& [key, value] : values_) out << key << ' ' << value << '\n';
  if (!out) throw std::runtime_error("emulator state file '" + path_ + "': cannot be written");
}

// ---------------------------------------------------------------------------------------------
// Setup and boot

void EmulatedRigNodes::fw_setup(std::uint64_t seed) {
  std::vector<dronecan::DataType> types;
  for (const auto& t : dronecan::bench_data_types(params_.ids)) types.push_back(t);
  for (const auto& t : dronecan::protocol_data_types()) types.push_back(t);
  dronecan::ReassemblerConfig rx;
  // Several nodes behind one endpoint: take every service frame and route it by destination.
  rx.promiscuous = true;
  fw_rx_.emplace(types, rx);

  auto periph_node = [&](FwRole role, std::uint8_t role_byte, const char* board) {
    FwNode n;
    n.role = role;
    n.role_byte = role_byte;
    n.unique_id = emulated_unique_id(role_byte);
    // [periph-can] handle_get_node_info(): CAN_APP_NODE_NAME, "org.ardupilot." CHIBIOS_BOARD_NAME
    // (AP_Periph.h); the emulated boards have their own board names.
    n.name = std::string("org.ardupilot.") + board;
    // [periph-ver] FW_MAJOR 1, FW_MINOR 3. The firmware also sets VCS_COMMIT and IMAGE_CRC from
    // its app descriptor; the emulator has no image, so it gives the commit of [periph-can]
    // (the behaviour it follows) and no image CRC.
    n.software.major = 1;
    n.software.minor = 3;
    n.software.optional_field_flags = dronecan::SoftwareVersion::kFlagVcsCommit;
    n.software.vcs_commit = 0x098928a0U;
    // [periph-can]: APJ_BOARD_ID >> 8 and & 0xFF; no APJ board ID for an emulated board.
    n.hw_major = 0;
    n.hw_minor = 0;
    // [periph-par] CAN_NODE: "Value of 0 requests any ID from a DNA server"; default
    // HAL_CAN_DEFAULT_NODE_ID (0 on the boards without a fixed one). Stored as AP_Int16.
    n.params.push_back({"CAN_NODE", Kind::Kind::kInt16, 0, 127, 0, 0, 0});
    return n;
  };

  fw_nodes_.push_back(periph_node(FwRole::kImu, kRoleApPeriphImu, "AXBEMU_IMU"));
  if (options_.profile == NodeProfile::kApPeriph) {
    FwNode esc = periph_node(FwRole::kPeriphEsc, kRoleApPeriphEsc, "AXBEMU_ESC");
    // Output n drives motor n-1. The firmware default is RCIN n ([periph-rc] rcout_init()); the
    // emulated rig comes commissioned: OUTn_FUNCTION = Motor(esc index + 1), i.e. 33 + the
    // RawCommand index configured for that motor (can.esc_indices).
    for (int k = 0; k < params_.esc_count; ++k) {
      const auto kk = static_cast<std::size_t>(k);
      esc.params.push_back({"OUT" + std::to_string(k + 1) + "_FUNCTION", Kind::Kind::kInt16, 0, 200,
                            kFunctionRcin1 + k, kFunctionMotor1 + params_.esc_indices[kk], 0});
    }
    // [periph-par] ESC_CMD_TIMO default 200 ms (0: never time out), ESC_TELEM_RATE default
    // AP_PERIPH_ESC_TELEM_RATE_DEFAULT 50 Hz (RebootRequired).
    esc.params.push_back({"ESC_CMD_TIMO", Kind::Kind::kInt16, 0, 10000, 200, 200, 0});
    esc.params.push_back({"ESC_TELEM_RATE", Kind::Kind::kInt16, 0, 1000, 50, 50, 0});
    fw_nodes_.push_back(std::move(esc));
  } else {
    for (int k = 0; k < params_.esc_count; ++k) {
      const auto kk = static_cast<std::size_t>(k);
      FwNode n;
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
          {"CAN_NODE", Kind::Kind::kUint8, 0, 127, 0, 0, 0},
          {"ESC_INDEX", Kind::Kind::kUint8, 0, 32, 0, params_.esc_indices[kk], 0},
          {"TELEM_RATE", Kind::Kind::kUint8, 0, 200, 25, 25, 0},
          {"DEBUG_RATE", Kind::Kind::kUint8, 0, 200, 0, 0, 0},
          {"REQUIRE_ARMING", Kind::Kind::kBool, 0, 1, 1, 1, 0},
          {"REQUIRE_ZERO_THROTTLE", Kind::Kind::kBool, 0, 1, 1, 1, 0},
          {"MOTOR_KV", Kind::Kind::kUint16, 20, 10220, 2000, 2000, 0},
          {"MOTOR_POLES", Kind::Kind::kUint8, 2, 64, 14, 14, 0},
      };
      fw_nodes_.push_back(std::move(n));
    }
  }
  for (auto& n : fw_nodes_) {
    n.seed = (seed ^ 0xA5A5F00DULL) * 0x9E3779B97F4A7C15ULL + n.role_byte;
    fw_boot(n, start_us_);
  }
}

void EmulatedRigNodes::fw_boot(FwNode& n, std::uint64_t now_us) {
  n.boot_us = now_us;
  n.reboot_at_us = std::numeric_limits<std::uint64_t>::max();
  // RAM from flash: what was saved, else what the rig was commissioned with.
  for (auto& p : n.params) {
    p.value = store_->get(n.unique_id, p.name).value_or(p.commissioned);
    // [am32-can] load_settings(): a T_BOOL or T_UINT8 setting out of its range is reset to its
    // default at boot.
    if (n.role == FwRole::kAm32Esc &&
        (p.kind == Kind::Kind::kUint8 || p.kind == Kind::Kind::kBool) &&
        (p.value < p.min || p.value > p.max)) {
      p.value = p.firmware_default;
    }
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
    n.mode = dronecan::NodeStatus::kModeInitialization;
    n.next_1hz_us = now_us + kSecondUs;
  }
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

// [am32-can] set_input(): the arming gate.
void am32_set_input(EmulatedRigNodes::FwNode& n, std::int16_t input) {
  const bool require_arming = n.get("REQUIRE_ARMING") != 0;
  const bool require_zero = n.get("REQUIRE_ZERO_THROTTLE") != 0;
  if (!n.armed && input != 0 && require_arming && n.dronecan_armed && !require_zero) {
    n.armed = true;  // "allow restart if unexpected ESC reboot in flight"
  }
  n.last_can_input = (n.dronecan_armed || !require_arming) ? input : std::int16_t{0};
  n.input_set = true;
}

}  // namespace

void EmulatedRigNodes::fw_take(std::uint64_t now_us) {
  auto& frames = rx_frames_;
  for (;;) {
    const std::size_t count = bus_.receive(frames);
    for (std::size_t i = 0; i < count; ++i) {
      const auto result = fw_rx_->push(frames[i]);
      if (result.status != dronecan::RxStatus::kTransfer) continue;
      const auto& t = result.transfer;
      if (t.kind == dronecan::TransferKind::kServiceRequest) {
        for (auto& n : fw_nodes_) {
          if (n.allocated() && n.node_id == t.destination_node) {
            ++counters_.service_requests;
            fw_on_service(n, t, now_us);
            break;
          }
        }
        continue;
      }
      if (t.kind == dronecan::TransferKind::kServiceResponse) continue;
      if (t.data_type_id == dronecan::Allocation::kType.id) {
        dronecan::Allocation msg;
        if (dronecan::decode(t.payload, msg) != dronecan::DecodeStatus::kOk) {
          ++counters_.decode_errors;
          continue;
        }
        for (auto& n : fw_nodes_) {
          if (n.allocated() || !n.allocation) continue;
          // The node's own clock, as for RawCommand below (AP_Periph's allocation handler
          // reads AP_HAL::millis()).
          n.allocation->on_allocation(msg, t.source_node, now_us);
          if (const auto id = n.allocation->node_id()) {
            n.node_id = *id;
            n.tx.emplace(*id);
          }
        }
      } else if (t.data_type_id == params_.ids.raw_command) {
        dronecan::RawCommand msg;
        if (dronecan::decode(t.payload, msg) != dronecan::DecodeStatus::kOk) {
          ++counters_.decode_errors;
          continue;
        }
        ++counters_.commands;
        // Stamped with the node's own clock as it handles the command, as the firmware does
        // (AP_Periph handle_esc_rawcommand(): last_esc_raw_command_ms = AP_HAL::millis()), not
        // with the frame's receive time: on a real bus that can be later than this step's now,
        // and ESC_CMD_TIMO's unsigned age then wrapped and zeroed the outputs (seen over vcan:
        // both outputs at zero for ~25 ms every 0.15-0.3 s).
        fw_on_raw_command(msg, now_us);
      } else if (t.data_type_id == dronecan::ArmingStatus::kType.id) {
        dronecan::ArmingStatus msg;
        if (dronecan::decode(t.payload, msg) != dronecan::DecodeStatus::kOk) {
          ++counters_.decode_errors;
          continue;
        }
        for (auto& n : fw_nodes_) {
          if (n.role != FwRole::kAm32Esc) continue;  // AP_Periph: soft-armed only, see the doc
          // [am32-can] handle_ArmingStatus(): taken with or without a node ID (the frame
          // filter accepts it), zero input on disarm once commands have come.
          n.dronecan_armed = msg.status == dronecan::ArmingStatus::kStatusFullyArmed;
          if (!n.dronecan_armed && n.get("REQUIRE_ARMING") != 0 && n.last_raw_command_us != 0) {
            am32_set_input(n, 0);
          }
        }
      } else if (t.data_type_id == dronecan::SafetyState::kType.id) {
        dronecan::SafetyState msg;
        if (dronecan::decode(t.payload, msg) != dronecan::DecodeStatus::kOk) {
          ++counters_.decode_errors;
          continue;
        }
        for (auto& n : fw_nodes_) {
          // [periph-can] onTransferReceived(): nothing but Allocation without a node ID;
          // [periph-rc] rcout_handle_safety_state(): 255 is safety off, anything else on. The
          // state is kept when SafetyState stops coming (no timeout).
          if (n.role != FwRole::kPeriphEsc || !n.allocated()) continue;
          n.safety_off = msg.status == dronecan::SafetyState::kStatusSafetyOff;
          n.new_data = true;
        }
      }
    }
    if (count < frames.size()) break;
  }
  fw_rx_->expire(now_us);
}

void EmulatedRigNodes::fw_on_raw_command(const dronecan::RawCommand& msg, std::uint64_t now_us) {
  for (auto& n : fw_nodes_) {
    if (n.role == FwRole::kPeriphEsc) {
      if (!n.allocated()) continue;
      // [periph-rc] rcout_esc(): channel i < min(len, 32) sets every output whose function is
      // Motor(i+1), "MAX(0,rc[i])" (no reversal); outputs of higher indices keep their value.
      // [periph-can] handle_esc_rawcommand(): last_esc_num_channels, last_esc_raw_command_ms.
      const std::int64_t channels = std::min<std::int64_t>(msg.cmd_count, kPeriphMotorMax);
      for (int k = 0; k < params_.esc_count; ++k) {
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

void EmulatedRigNodes::fw_on_service(FwNode& n, const dronecan::RxTransfer& t,
                                     std::uint64_t now_us) {
  const bool am32 = n.role == FwRole::kAm32Esc;
  if (t.data_type_id == dronecan::GetNodeInfoRequest::kType.id) {
    dronecan::GetNodeInfoResponse r;
    r.status = fw_node_status(n, now_us);
    r.software_version = n.software;
    r.hardware_version.major = n.hw_major;
    r.hardware_version.minor = n.hw_minor;
    r.hardware_version.unique_id = n.unique_id;
    r.set_name(n.name);
    std::array<std::uint8_t, dronecan::GetNodeInfoResponse::kMaxEncodedSize> buffer;
    const auto size = dronecan::encode(r, buffer);
    fw_respond(n, t, dronecan::GetNodeInfoRequest::kType,
               std::span(buffer.data(), size.value_or(0)), now_us);
    return;
  }
  if (t.data_type_id == dronecan::GetSetRequest::kType.id) {
    dronecan::GetSetRequest req;
    if (dronecan::decode(t.payload, req) != dronecan::DecodeStatus::kOk) {
      ++counters_.decode_errors;
      return;  // both firmwares return on a decode error: no response
    }
    FwParam* p = nullptr;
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
    } else if (set) {
      // [am32-can]: T_UINT8 stores integer_value cast to uint8, T_UINT16 to uint16, T_BOOL
      // boolean_value ? 1 : 0; no range check (load_settings() resets out-of-range T_UINT8 and
      // T_BOOL values at the next boot); in RAM until ExecuteOpcode save.
      const std::int64_t raw = union_integer(req.value);
      switch (p->kind) {
        case Kind::Kind::kUint8:
          p->value = static_cast<std::uint8_t>(raw);
          break;
        case Kind::Kind::kUint16:
          p->value = static_cast<std::uint16_t>(raw);
          break;
        case Kind::Kind::kBool:
          p->value = (raw & 0xFF) != 0 ? 1 : 0;
          break;
        case Kind::Kind::kInt16:
          p->value = static_cast<std::int16_t>(raw);
          break;
      }
      n.params_changed(kFunctionMotor1);
    }
    dronecan::GetSetResponse r;  // all empty: "no such parameter"
    if (p != nullptr) {
      r.set_name(p->name);
      if (p->kind == Kind::Kind::kBool) {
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
      if (!am32 && p->kind == Kind::Kind::kBool) r.default_value = {};
    }
    std::array<std::uint8_t, dronecan::GetSetResponse::kMaxEncodedSize> buffer;
    const auto size = dronecan::encode(r, buffer);
    fw_respond(n, t, dronecan::GetSetRequest::kType, std::span(buffer.data(), size.value_or(0)),
               now_us);
    return;
  }
  if (t.data_type_id == dronecan::ExecuteOpcodeRequest::kType.id) {
    dronecan::ExecuteOpcodeRequest req;
    if (dronecan::decode(t.payload, req) != dronecan::DecodeStatus::kOk) {
      ++counters_.decode_errors;
      return;
    }
    dronecan::ExecuteOpcodeResponse r;
    if (!am32) {
      // [periph-can] handle_param_executeopcode(): erase restores every default; any opcode is
      // answered ok (a set was saved already, so save has nothing left to do).
      if (req.opcode == dronecan::ExecuteOpcodeRequest::kOpcodeErase) fw_erase(n);
      r.ok = true;
    } else {
      // [am32-can] handle_param_ExecuteOpcode(): save and erase only when safe_to_write_settings()
      // (!running || newinput == 0); other opcodes are not ok.
      const bool safe = !(n.armed && n.last_can_input != 0);
      if (req.opcode == dronecan::ExecuteOpcodeRequest::kOpcodeErase && safe) {
        fw_erase(n);
        r.ok = true;
      } else if (req.opcode == dronecan::ExecuteOpcodeRequest::kOpcodeSave && safe) {
        fw_save(n);
        r.ok = true;
      }
    }
    std::array<std::uint8_t, dronecan::ExecuteOpcodeResponse::kMaxEncodedSize> buffer;
    const auto size = dronecan::encode(r, buffer);
    fw_respond(n, t, dronecan::ExecuteOpcodeRequest::kType,
               std::span(buffer.data(), size.value_or(0)), now_us);
    return;
  }
  if (t.data_type_id == dronecan::RestartNodeRequest::kType.id) {
    dronecan::RestartNodeRequest req;
    if (dronecan::decode(t.payload, req) != dronecan::DecodeStatus::kOk) {
      ++counters_.decode_errors;
      return;
    }
    // Neither firmware checks the magic number (the DSDL says a node should): AP_Periph answers
    // ok and reboots 1 s later ([periph-can] onTransferReceived(), can_update()); AM32 turns
    // its outputs off and resets at once, without an answer ([am32-can] handle_RestartNode()).
    if (am32) {
      ++n.restarts;
      ++counters_.restarts;
      fw_boot(n, now_us);
      return;
    }
    dronecan::RestartNodeResponse r;
    r.ok = true;
    std::array<std::uint8_t, dronecan::RestartNodeResponse::kMaxEncodedSize> buffer;
    const auto size = dronecan::encode(r, buffer);
    fw_respond(n, t, dronecan::RestartNodeRequest::kType,
               std::span(buffer.data(), size.value_or(0)), now_us);
    n.reboot_at_us = now_us + kPeriphRebootDelayUs;
  }
}

void EmulatedRigNodes::fw_save(FwNode& n) {
  for (const auto& p : n.params) store_->set(n.unique_id, p.name, p.value);
}

void EmulatedRigNodes::fw_erase(FwNode& n) {
  // AP_Periph: StorageManager::erase() and the defaults; AM32: the default block written to
  // flash and loaded (the CAN settings, 0xFF there, reset to their defaults by load_settings()).
  for (auto& p : n.params) {
    p.value = p.firmware_default;
  }
  n.params_changed(kFunctionMotor1);
  for (const auto& p : n.params) store_->set(n.unique_id, p.name, p.value);
}

// ---------------------------------------------------------------------------------------------
// Per step

void EmulatedRigNodes::fw_update(std::uint64_t now_us) {
  const double t = session_s(now_us);
  for (std::size_t target = 0; target < 2; ++target) {
    if (restart_done_[target] || t < faults_.node_restart_at_s[target]) continue;
    restart_done_[target] = true;
    for (auto& n : fw_nodes_) {
      if ((n.role == FwRole::kImu) != (target == 0)) continue;
      ++n.restarts;
      ++counters_.restarts;
      fw_boot(n, now_us);
    }
  }
  for (auto& n : fw_nodes_) {
    if (now_us >= n.reboot_at_us) {
      ++n.restarts;
      ++counters_.restarts;
      fw_boot(n, now_us);
    }
  }
  // Allocation requests: anonymous, one frame each ([periph-can] can_do_dna(), [am32-can]
  // request_DNA(), both at CANARD_TRANSFER_PRIORITY_LOW).
  for (auto& n : fw_nodes_) {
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
      ++counters_.tx_failures;
      continue;
    }
    ++counters_.allocation_requests;
    std::array<can::CanFrame, 1> one{frame};
    emit(one, 1);
    // On a real bus the other allocatees hear it too (they share one endpoint here): rule C,
    // "Allocation request from another allocatee" resets their exchange.
    for (auto& other : fw_nodes_) {
      if (&other == &n || other.allocated() || !other.allocation) continue;
      other.allocation->on_allocation(*request, 0, now_us);
    }
  }
  // The ESCs.
  for (auto& n : fw_nodes_) {
    if (n.role == FwRole::kPeriphEsc) {
      // [periph-rc] rcout_update(): ESC_CMD_TIMO (negative taken as 0, 0: never) zeroes the
      // outputs once, until commands come again.
      const std::int64_t timeout_ms = n.command_timeout_ms;
      if (timeout_ms != 0 && n.last_num_channels > 0 &&
          now_us - n.last_command_us >= static_cast<std::uint64_t>(timeout_ms) * 1000U) {
        n.output.fill(0);
        n.last_num_channels = 0;
        n.new_data = true;
        ++counters_.command_timeouts;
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
        ++counters_.command_timeouts;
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
  for (int k = 0; k < params_.esc_count; ++k) {
    const auto kk = static_cast<std::size_t>(k);
    std::int16_t wanted = 0;  // what the firmware was told
    std::int16_t out = 0;     // what reaches the motor
    for (const auto& n : fw_nodes_) {
      if (n.role == FwRole::kPeriphEsc) {
        wanted = n.output[kk];
        out = n.safety_off ? n.output[kk] : std::int16_t{0};
      } else if (n.role == FwRole::kAm32Esc && n.motor == k) {
        wanted = n.last_can_input;
        out = n.armed && n.input_set ? n.last_can_input : std::int16_t{0};
      }
    }
    if (t >= faults_.esc_refuse_at_s[params_.esc_indices[kk]]) out = 0;
    if (wanted != 0 && out == 0) ++counters_.refused_commands;
    commanded_[kk] = wanted;
    applied_[kk] = out;
  }
  rig_.command(applied_);
}

dronecan::NodeStatus EmulatedRigNodes::fw_node_status(const FwNode& n, std::uint64_t now_us) const {
  dronecan::NodeStatus s;
  s.uptime_sec = static_cast<std::uint32_t>((now_us - n.boot_us) / kSecondUs);
  s.mode = n.mode;
  const std::size_t target = n.role == FwRole::kImu ? 0U : 1U;
  if (session_s(now_us) >= faults_.node_health_at_s[target]) {
    s.health = faults_.node_health_level[target];
  }
  // AM32: RawCommands since the last NodeStatus; AP_Periph: the free memory, not emulated (0).
  if (n.role == FwRole::kAm32Esc) s.vendor_specific_status_code = n.commands_since_status;
  return s;
}

void EmulatedRigNodes::fw_status(FwNode& n, std::uint64_t now_us) {
  const dronecan::NodeStatus s = fw_node_status(n, now_us);
  std::array<std::uint8_t, dronecan::NodeStatus::kMaxEncodedSize> buffer;
  const auto size = dronecan::encode(s, buffer);
  // [periph-can] node_status_send() and [am32-can] send_NodeStatus(): priority LOW.
  fw_send(n, with_id(dronecan::NodeStatus::kType, params_.ids.node_status), dronecan::kPriorityLow,
          std::span(buffer.data(), size.value_or(0)), now_us);
  ++counters_.node_status;
  if (n.role == FwRole::kAm32Esc) n.commands_since_status = 0;
}

void EmulatedRigNodes::fw_esc_status(FwNode& n, int motor, std::uint8_t esc_index,
                                     std::uint64_t now_us) {
  if (session_s(now_us) >= faults_.esc_silence_at_s[esc_index]) return;
  const auto& state = rig_.state();
  const auto& mixer = rig_.model().motors();
  const double thrust = std::max(state.thrust_n[static_cast<std::size_t>(motor)], 0.0);
  const double fraction = thrust / mixer.params().curve.max_thrust_n;
  dronecan::EscStatus msg;
  msg.esc_index = esc_index;
  // The same synthetic sensor values as the static profile (the rig's thrust through the motor
  // model); power_rating_pct 0: AM32 leaves it 0, AP_Periph fills it only with extended
  // telemetry.
  // An ESC driving zero is not commutating: it measures no speed ([am32-can] send_ESCStatus()
  // reports e_rpm, which only commutation updates), so a refusing ESC says 0 rpm at once while
  // the rotor coasts down in the physics.
  msg.rpm = applied_[static_cast<std::size_t>(motor)] == 0
                ? 0
                : static_cast<std::int32_t>(std::lround(9000.0 * std::sqrt(fraction)));
  msg.current = static_cast<float>(0.3 + 2.0 * thrust);
  msg.voltage = static_cast<float>(16.4 - 0.02 * msg.current);
  msg.temperature = static_cast<float>(300.0 + 10.0 * fraction);
  std::array<std::uint8_t, dronecan::EscStatus::kMaxEncodedSize> buffer;
  const auto size = dronecan::encode(msg, buffer);
  fw_send(n, with_id(dronecan::EscStatus::kType, params_.ids.esc_status), dronecan::kPriorityLow,
          std::span(buffer.data(), size.value_or(0)), now_us);
  ++counters_.esc_status;
}

void EmulatedRigNodes::fw_periodic(std::uint64_t now_us) {
  const double t = session_s(now_us);
  for (auto& n : fw_nodes_) {
    bool silent = false;
    if (n.role == FwRole::kImu) {
      silent = t >= faults_.imu_silence_at_s;
    } else if (n.role == FwRole::kAm32Esc) {
      silent = t >= faults_.esc_silence_at_s[static_cast<std::size_t>(n.esc_index & 31)];
    } else {
      // The ESC board goes silent only when every ESC it carries is silenced.
      silent = params_.esc_count > 0;
      for (int k = 0; k < params_.esc_count; ++k) {
        silent = silent &&
                 t >= faults_.esc_silence_at_s[params_.esc_indices[static_cast<std::size_t>(k)]];
      }
    }
    if (n.role != FwRole::kAm32Esc) {
      // [periph-can] process1HzTasks(): runs with or without a node ID; canard_broadcast()
      // refuses everything but Allocation until there is one.
      while (now_us >= n.next_1hz_us) {
        if (n.allocated() && !silent) fw_status(n, now_us);
        n.mode = dronecan::NodeStatus::kModeOperational;
        n.next_1hz_us += kSecondUs;
      }
    }
    if (!n.allocated()) continue;
    if (n.role == FwRole::kAm32Esc) {
      // [am32-can] DroneCAN_update(): at most one of each per update, each deadline advanced
      // by one period (a node allocated late catches up on the missed ones, one per update).
      if (now_us >= n.next_1hz_us) {
        n.next_1hz_us += kSecondUs;
        if (!silent) fw_status(n, now_us);
      }
      const std::int64_t rate = n.get("TELEM_RATE");
      if (rate > 0 && now_us >= n.next_telem_us) {
        n.next_telem_us += kSecondUs / static_cast<std::uint64_t>(rate);
        fw_esc_status(n, n.motor, static_cast<std::uint8_t>(n.esc_index & 31), now_us);
      }
    } else if (n.role == FwRole::kPeriphEsc && n.new_data) {
      // [periph-rc] rcout_update(): only when new output data came (a RawCommand, a
      // SafetyState, the timeout's zeroing), at most every 1000/ESC_TELEM_RATE ms, and
      // [periph-can] esc_telem_update(): only for ESCs with telemetry, esc_index the motor
      // number of the output's function.
      n.new_data = false;
      if (options_.esc_telemetry && now_us - n.last_telem_us >= n.telem_period_us) {
        n.last_telem_us = now_us;
        for (int k = 0; k < params_.esc_count; ++k) {
          const std::int64_t index = n.output_index[static_cast<std::size_t>(k)];
          if (index < 0 || index >= kPeriphMotorMax) continue;
          fw_esc_status(n, k, static_cast<std::uint8_t>(index), now_us);
        }
      }
    }
  }
}

void EmulatedRigNodes::fw_publish_imu(const devices::ImuSample& sample, std::uint64_t bus_us) {
  for (auto& n : fw_nodes_) {
    if (n.role != FwRole::kImu || !n.allocated()) continue;
    // [periph-imu] can_imu_update(): timestamp left 0, rate_gyro_latest left 0, the integrals
    // and the latest acceleration filled, priority HIGH.
    dronecan::RawImu msg;
    msg.timestamp_us = 0;
    msg.integration_interval = static_cast<float>(sample.integration_interval_s);
    for (std::size_t i = 0; i < 3; ++i) {
      msg.rate_gyro_latest[i] = 0.0F;
      msg.rate_gyro_integral[i] = static_cast<float>(sample.rate_integral_rad[i]);
      msg.accelerometer_latest[i] = static_cast<float>(sample.accel_mps2[i]);
      msg.accelerometer_integral[i] =
          static_cast<float>(sample.accel_mps2[i] * sample.integration_interval_s);
    }
    std::array<std::uint8_t, dronecan::RawImu::kMaxEncodedSize> buffer;
    const auto size = dronecan::encode(msg, buffer);
    fw_send(n, with_id(dronecan::RawImu::kType, params_.ids.raw_imu), dronecan::kPriorityHigh,
            std::span(buffer.data(), size.value_or(0)), bus_us);
    ++counters_.raw_imu;
  }
}

// ---------------------------------------------------------------------------------------------
// Send

void EmulatedRigNodes::fw_send(FwNode& n, const dronecan::DataType& type, std::uint8_t priority,
                               std::span<const std::uint8_t> payload, std::uint64_t now_us) {
  if (!n.tx) return;
  const auto split = n.tx->send(type, priority, payload, now_us, fw_tx_frames_);
  if (split.status != dronecan::SplitStatus::kOk) {
    ++counters_.tx_failures;
    return;
  }
  emit(fw_tx_frames_, split.frames);
}

void EmulatedRigNodes::fw_respond(FwNode& n, const dronecan::RxTransfer& request,
                                  const dronecan::DataType& type,
                                  std::span<const std::uint8_t> payload, std::uint64_t now_us) {
  if (!n.tx) return;
  // Both firmwares answer with the request's transfer ID and priority (canard_respond(),
  // canardRequestOrRespond(..., transfer->priority, CanardResponse, ...)).
  const auto split = n.tx->send_response(type, request.source_node, request.transfer_id,
                                         request.priority, payload, now_us, fw_tx_frames_);
  if (split.status != dronecan::SplitStatus::kOk) {
    ++counters_.tx_failures;
    return;
  }
  ++counters_.service_responses;
  emit(fw_tx_frames_, split.frames);
}

std::vector<EmulatedNodeInfo> EmulatedRigNodes::nodes() const {
  std::vector<EmulatedNodeInfo> out;
  for (const auto& n : fw_nodes_) {
    out.push_back({n.role_byte, n.unique_id, n.name, n.node_id, n.restarts});
  }
  return out;
}

}  // namespace axisbench::emulator
