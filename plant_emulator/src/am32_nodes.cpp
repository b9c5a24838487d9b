// The am32 profile: the AP_Periph IMU board (FirmwareNodes) and one AM32 ESC per motor (AM32
// Src/DroneCAN/DroneCAN.c, Src/main.c): ESC_INDEX, REQUIRE_ARMING (ArmingStatus FULLY_ARMED),
// the self-arming after 1 s of zero input (REQUIRE_ZERO_THROTTLE), TELEM_RATE, the 250 ms
// command timeout, AM32's parameter table and services. The references ([am32-can], ...) are
// listed in firmware_node.hpp.

#include <algorithm>
#include <bit>

#include "firmware_nodes.hpp"

namespace axisbench::emulator {
namespace {

using ParamKind = FirmwareParam::Kind;

// [am32-can] DroneCAN_update(): "we have stopped getting CAN RawCommand, zero input".
constexpr std::uint64_t kAm32CommandTimeoutUs = 250'000;
// [am32-main] tenKhzRoutine(): armed once adjusted_input has been 0 for LOOP_FREQUENCY_HZ ticks
// ("one second") with zero_input_count > 30.
constexpr std::uint64_t kAm32ZeroToArmUs = 1'000'000;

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
void am32_set_input(FirmwareNode& n, std::int16_t input) {
  const bool require_arming = n.get("REQUIRE_ARMING") != 0;
  const bool require_zero = n.get("REQUIRE_ZERO_THROTTLE") != 0;
  if (!n.armed && input != 0 && require_arming && n.dronecan_armed && !require_zero) {
    n.armed = true;  // "allow restart if unexpected ESC reboot in flight"
  }
  n.last_can_input = (n.dronecan_armed || !require_arming) ? input : std::int16_t{0};
  n.input_set = true;
}

// The AM32 ESC of mixer motor `motor`, taking RawCommand index `esc_index` (commissioned).
FirmwareNode am32_esc(int motor, std::int64_t esc_index) {
  FirmwareNode n;
  n.role = FwRole::kAm32Esc;
  n.motor = motor;
  n.role_byte = static_cast<std::uint8_t>(kRoleAm32EscBase + motor);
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
      {"ESC_INDEX", ParamKind::kUint8, 0, 32, 0, esc_index, 0},
      {"TELEM_RATE", ParamKind::kUint8, 0, 200, 25, 25, 0},
      {"DEBUG_RATE", ParamKind::kUint8, 0, 200, 0, 0, 0},
      {"REQUIRE_ARMING", ParamKind::kBool, 0, 1, 1, 1, 0},
      {"REQUIRE_ZERO_THROTTLE", ParamKind::kBool, 0, 1, 1, 1, 0},
      {"MOTOR_KV", ParamKind::kUint16, 20, 10220, 2000, 2000, 0},
      {"MOTOR_POLES", ParamKind::kUint8, 2, 64, 14, 14, 0},
  };
  return n;
}

class Am32Nodes final : public FirmwareNodes {
 public:
  Am32Nodes(NodeContext& context, const EmulatorOptions& options, std::uint64_t seed);

 private:
  void on_raw_command(const dronecan::RawCommand& msg, std::uint64_t now_us) override;
  void on_arming_status(const dronecan::ArmingStatus& msg) override;
  void update_escs(std::uint64_t now_us) override;
  MotorCommand motor_command(int motor) const override;
  void publish_esc(FirmwareNode& node, std::uint64_t now_us, double t) override;

  // AM32's firmware for its ESCs; the IMU board's (AP_Periph) for the IMU board.
  void load_settings(FirmwareNode& node) override;
  void schedule_boot(FirmwareNode& node, std::uint64_t now_us) override;
  void schedule_restored(FirmwareNode& node) override;
  bool set_param(FirmwareNode& node, FirmwareParam& param, const dronecan::GetSetRequest& req,
                 std::uint64_t now_us) override;
  dronecan::GetSetResponse param_answer(const FirmwareNode& node,
                                        const FirmwareParam& param) const override;
  bool name_searchable(const FirmwareNode& node, std::string_view name) const override;
  bool execute_opcode(FirmwareNode& node, const dronecan::ExecuteOpcodeRequest& req) override;
  void restart_request(FirmwareNode& node, const dronecan::RxTransfer& t,
                       std::uint64_t now_us) override;
  std::uint16_t vendor_status_code(const FirmwareNode& node) const override;
  std::uint16_t send_vendor_status_code(FirmwareNode& node) override;

  void timeout_and_arm(FirmwareNode& node, std::uint64_t now_us);
};

Am32Nodes::Am32Nodes(NodeContext& context, const EmulatorOptions& options, std::uint64_t seed)
    : FirmwareNodes(context, options) {
  for (int k = 0; k < params_.esc_count; ++k) {
    nodes_.push_back(am32_esc(k, params_.esc_indices[static_cast<std::size_t>(k)]));
  }
  start(seed);
}

void Am32Nodes::on_raw_command(const dronecan::RawCommand& msg, std::uint64_t now_us) {
  for (auto& n : nodes_) {
    if (n.periph()) continue;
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

void Am32Nodes::on_arming_status(const dronecan::ArmingStatus& msg) {
  for (auto& n : nodes_) {
    if (n.periph()) continue;  // AP_Periph: soft-armed only, see the doc
    // [am32-can] handle_ArmingStatus(): taken with or without a node ID (the frame
    // filter accepts it), zero input on disarm once commands have come.
    n.dronecan_armed = msg.status == dronecan::ArmingStatus::kStatusFullyArmed;
    if (!n.dronecan_armed && n.get("REQUIRE_ARMING") != 0 && n.last_raw_command_us != 0) {
      am32_set_input(n, 0);
    }
  }
}

void Am32Nodes::update_escs(std::uint64_t now_us) {
  for (auto& n : nodes_) {
    if (!n.periph()) timeout_and_arm(n, now_us);
  }
}

void Am32Nodes::timeout_and_arm(FirmwareNode& n, std::uint64_t now_us) {
  if (n.allocated()) {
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
  // [am32-main] tenKhzRoutine(), with or without a node ID once an input was set: not
  // armed until the input has been 0 for one second.
  if (!n.input_set || n.armed) return;
  if (n.last_can_input != 0) {
    n.zero_running = false;
  } else if (!n.zero_running) {
    n.zero_running = true;
    n.zero_since_us = now_us;
  } else if (now_us - n.zero_since_us > kAm32ZeroToArmUs) {
    n.armed = true;
  }
}

MotorCommand Am32Nodes::motor_command(int motor) const {
  MotorCommand c;
  for (const auto& n : nodes_) {
    if (n.periph() || n.motor != motor) continue;
    c.wanted = n.last_can_input;
    c.out = n.armed && n.input_set ? n.last_can_input : std::int16_t{0};
  }
  return c;
}

void Am32Nodes::publish_esc(FirmwareNode& n, std::uint64_t now_us, double t) {
  if (!n.allocated()) return;
  const auto esc_index = static_cast<std::uint8_t>(n.esc_index & 31);
  const bool silent = t >= ctx_.faults.esc_silence_at_s[esc_index];
  // [am32-can] DroneCAN_update(): at most one of each per update, each deadline advanced
  // by one period (a node allocated late catches up on the missed ones, one per update).
  if (now_us >= n.next_1hz_us) {
    n.next_1hz_us += kSecondUs;
    if (!silent) send_node_status(n, now_us);
  }
  const std::int64_t rate = n.get("TELEM_RATE");
  if (rate > 0 && now_us >= n.next_telem_us) {
    n.next_telem_us += kSecondUs / static_cast<std::uint64_t>(rate);
    send_esc_status(n, n.motor, esc_index, now_us);
  }
}

// ---------------------------------------------------------------------------------------------
// Boot and restore

void Am32Nodes::load_settings(FirmwareNode& n) {
  if (n.periph()) return FirmwareNodes::load_settings(n);
  // [am32-can] load_settings(): a T_BOOL or T_UINT8 setting out of its range is reset to its
  // default at boot.
  for (auto& p : n.params) {
    if ((p.kind == ParamKind::kUint8 || p.kind == ParamKind::kBool) &&
        (p.value < p.min || p.value > p.max)) {
      p.value = p.firmware_default;
    }
  }
}

void Am32Nodes::schedule_boot(FirmwareNode& n, std::uint64_t now_us) {
  if (n.periph()) return FirmwareNodes::schedule_boot(n, now_us);
  // [am32-can] send_NodeStatus() always says OPERATIONAL; next_1hz_service_at and
  // next_telem_service_at start at 0 (boot) and advance one period per update.
  n.mode = dronecan::NodeStatus::kModeOperational;
  n.next_1hz_us = now_us;
  n.next_telem_us = now_us;
}

void Am32Nodes::schedule_restored(FirmwareNode& n) {
  if (n.periph()) return FirmwareNodes::schedule_restored(n);
  const std::uint64_t start_us = ctx_.start_us;
  n.mode = dronecan::NodeStatus::kModeOperational;
  n.next_1hz_us = next_phase(start_us, n.uptime_base_us, kSecondUs);
  const std::int64_t rate = n.get("TELEM_RATE");
  n.next_telem_us = rate > 0 ? next_phase(start_us, n.uptime_base_us,
                                          kSecondUs / static_cast<std::uint64_t>(rate))
                             : start_us;
}

// ---------------------------------------------------------------------------------------------
// Services

bool Am32Nodes::name_searchable(const FirmwareNode& n, std::string_view name) const {
  return n.periph() ? FirmwareNodes::name_searchable(n, name) : true;
}

bool Am32Nodes::set_param(FirmwareNode& n, FirmwareParam& p, const dronecan::GetSetRequest& req,
                          std::uint64_t now_us) {
  if (n.periph()) return FirmwareNodes::set_param(n, p, req, now_us);
  // [am32-can]: T_UINT8 stores integer_value cast to uint8, T_UINT16 to uint16, T_BOOL
  // boolean_value ? 1 : 0; no range check (load_settings() resets out-of-range T_UINT8 and
  // T_BOOL values at the next boot); in RAM until ExecuteOpcode save.
  const std::int64_t raw = union_integer(req.value);
  switch (p.kind) {
    case ParamKind::kUint8:
      p.value = static_cast<std::uint8_t>(raw);
      break;
    case ParamKind::kUint16:
      p.value = static_cast<std::uint16_t>(raw);
      break;
    case ParamKind::kBool:
      p.value = (raw & 0xFF) != 0 ? 1 : 0;
      break;
    case ParamKind::kInt16:
      p.value = static_cast<std::int16_t>(raw);
      break;
  }
  n.params_changed(kFunctionMotor1);
  write_power(n);
  return true;
}

dronecan::GetSetResponse Am32Nodes::param_answer(const FirmwareNode& n,
                                                 const FirmwareParam& p) const {
  if (n.periph()) return FirmwareNodes::param_answer(n, p);
  // Value, default, max and min (a bool's default only).
  dronecan::GetSetResponse r;
  r.set_name(p.name);
  if (p.kind == ParamKind::kBool) {
    r.value = dronecan::ParamValue::boolean(p.value != 0);
    r.default_value = dronecan::ParamValue::boolean(p.firmware_default != 0);
    return r;
  }
  r.value = dronecan::ParamValue::integer(p.value);
  r.default_value = dronecan::ParamValue::integer(p.firmware_default);
  r.max_value.tag = dronecan::NumericValue::Tag::kInteger;
  r.max_value.integer_value = p.max;
  r.min_value.tag = dronecan::NumericValue::Tag::kInteger;
  r.min_value.integer_value = p.min;
  return r;
}

bool Am32Nodes::execute_opcode(FirmwareNode& n, const dronecan::ExecuteOpcodeRequest& req) {
  if (n.periph()) return FirmwareNodes::execute_opcode(n, req);
  // [am32-can] handle_param_ExecuteOpcode(): save and erase only when safe_to_write_settings()
  // (!running || newinput == 0); other opcodes are not ok.
  const bool safe = !(n.armed && n.last_can_input != 0);
  if (!safe) return false;
  if (req.opcode == dronecan::ExecuteOpcodeRequest::kOpcodeErase) {
    erase(n);
    return true;
  }
  if (req.opcode == dronecan::ExecuteOpcodeRequest::kOpcodeSave) {
    save(n);
    return true;
  }
  return false;
}

void Am32Nodes::restart_request(FirmwareNode& n, const dronecan::RxTransfer& t,
                                std::uint64_t now_us) {
  if (n.periph()) return FirmwareNodes::restart_request(n, t, now_us);
  // Neither firmware checks the magic number (the DSDL says a node should): AM32 turns its
  // outputs off and resets at once, without an answer ([am32-can] handle_RestartNode()).
  restart(n, now_us);
}

std::uint16_t Am32Nodes::vendor_status_code(const FirmwareNode& n) const {
  // [am32-can] send_NodeStatus(): the RawCommands since the last NodeStatus.
  return n.periph() ? FirmwareNodes::vendor_status_code(n) : n.commands_since_status;
}

std::uint16_t Am32Nodes::send_vendor_status_code(FirmwareNode& n) {
  if (n.periph()) return FirmwareNodes::send_vendor_status_code(n);
  const std::uint16_t code = n.commands_since_status;
  n.commands_since_status = 0;
  return code;
}

}  // namespace

std::unique_ptr<NodeSet> make_am32_nodes(NodeContext& context, const EmulatorOptions& options,
                                         std::uint64_t seed) {
  return std::make_unique<Am32Nodes>(context, options, seed);
}

}  // namespace axisbench::emulator
