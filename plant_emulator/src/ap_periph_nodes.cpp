// The ap_periph profile: the AP_Periph IMU board (FirmwareNodes) and ONE AP_Periph ESC board
// driving every motor (ArduPilot Tools/AP_Periph rc_out.cpp, can.cpp): output n from RawCommand
// index OUTn_FUNCTION - 33, outputs off until SafetyState says SAFETY_OFF, ESC_CMD_TIMO,
// esc.Status only with ESC telemetry. The references ([periph-rc], ...) are listed in
// firmware_node.hpp.

#include <algorithm>

#include "firmware_nodes.hpp"

namespace axisbench::emulator {
namespace {

using ParamKind = FirmwareParam::Kind;

// SRV_Channel::k_rcin1: [periph-rc] rcout_init() defaults output i to RCIN(i+1).
constexpr std::int64_t kFunctionRcin1 = 51;
// [periph-rc] SERVO_OUT_MOTOR_MAX.
constexpr std::int64_t kPeriphMotorMax = 32;

class ApPeriphNodes final : public FirmwareNodes {
 public:
  ApPeriphNodes(NodeContext& context, const EmulatorOptions& options, std::uint64_t seed);

 private:
  void on_raw_command(const dronecan::RawCommand& msg, std::uint64_t now_us) override;
  void on_safety_state(const dronecan::SafetyState& msg) override;
  void update_escs(std::uint64_t now_us) override;
  MotorCommand motor_command(int motor) const override;
  void publish_esc(FirmwareNode& node, std::uint64_t now_us, double t) override;
  void publish_telemetry(FirmwareNode& node, std::uint64_t now_us);

  FirmwareNode& board() { return nodes_[1]; }
  const FirmwareNode& board() const { return nodes_[1]; }
};

ApPeriphNodes::ApPeriphNodes(NodeContext& context, const EmulatorOptions& options,
                             std::uint64_t seed)
    : FirmwareNodes(context, options) {
  FirmwareNode esc = periph_board(FwRole::kPeriphEsc, kRoleApPeriphEsc, "AXBEMU_periph_esc_1");
  // Output n drives motor n-1. The firmware default is RCIN n ([periph-rc] rcout_init()); the
  // emulated rig comes commissioned: OUTn_FUNCTION = Motor(esc index + 1), i.e. 33 + the
  // RawCommand index configured for that motor (can.esc_indices).
  for (int k = 0; k < params_.esc_count; ++k) {
    const auto kk = static_cast<std::size_t>(k);
    esc.params.push_back({"OUT" + std::to_string(k + 1) + "_FUNCTION", ParamKind::kInt16, 0, 200,
                          kFunctionRcin1 + k, kFunctionMotor1 + params_.esc_indices[kk], 0});
  }
  // [periph-par2] ESC_CMD_TIMO default 200 ms, range 0-10000, "To disable zeroing of outputs
  // in event of CAN loss, use 0"; ESC_TELEM_RATE default AP_PERIPH_ESC_TELEM_RATE_DEFAULT
  // 50 Hz (RebootRequired).
  esc.params.push_back({"ESC_CMD_TIMO", ParamKind::kInt16, 0, 10000, 200, 200, 0});
  esc.params.push_back({"ESC_TELEM_RATE", ParamKind::kInt16, 0, 1000, 50, 50, 0});
  nodes_.push_back(std::move(esc));
  start(seed);
}

void ApPeriphNodes::on_raw_command(const dronecan::RawCommand& msg, std::uint64_t now_us) {
  FirmwareNode& n = board();
  if (!n.allocated()) return;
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
}

void ApPeriphNodes::on_safety_state(const dronecan::SafetyState& msg) {
  // [periph-can] onTransferReceived(): nothing but Allocation without a node ID;
  // [periph-rc] rcout_handle_safety_state(): 255 is safety off, anything else on. The
  // state is kept when SafetyState stops coming (no timeout). ArmingStatus only sets the
  // soft-armed flag, which the outputs do not read (see docs/emulator.md).
  FirmwareNode& n = board();
  if (!n.allocated()) return;
  n.safety_off = msg.status == dronecan::SafetyState::kStatusSafetyOff;
  n.new_data = true;
}

void ApPeriphNodes::update_escs(std::uint64_t now_us) {
  // [periph-rc] rcout_update(): ESC_CMD_TIMO (negative taken as 0, 0: never) zeroes the
  // outputs once, until commands come again.
  FirmwareNode& n = board();
  const std::int64_t timeout_ms = n.command_timeout_ms;
  if (timeout_ms != 0 && n.last_num_channels > 0 &&
      now_us - n.last_command_us >= static_cast<std::uint64_t>(timeout_ms) * 1000U) {
    n.output.fill(0);
    n.last_num_channels = 0;
    n.new_data = true;
    ++ctx_.counters.command_timeouts;
  }
}

MotorCommand ApPeriphNodes::motor_command(int motor) const {
  const FirmwareNode& n = board();
  const std::int16_t output = n.output[static_cast<std::size_t>(motor)];
  return {output, n.safety_off ? output : std::int16_t{0}};
}

void ApPeriphNodes::publish_esc(FirmwareNode& n, std::uint64_t now_us, double t) {
  // The ESC board goes silent only when every ESC it carries is silenced.
  bool silent = params_.esc_count > 0;
  for (int k = 0; k < params_.esc_count; ++k) {
    silent = silent &&
             t >= ctx_.faults.esc_silence_at_s[params_.esc_indices[static_cast<std::size_t>(k)]];
  }
  periph_1hz(n, now_us, silent);
  if (n.allocated() && n.new_data) publish_telemetry(n, now_us);
}

void ApPeriphNodes::publish_telemetry(FirmwareNode& n, std::uint64_t now_us) {
  // [periph-rc] rcout_update(): only when new output data came (a RawCommand, a SafetyState,
  // the timeout's zeroing), at most every 1000/ESC_TELEM_RATE ms, and [periph-can]
  // esc_telem_update(): only for ESCs with telemetry, esc_index the motor number of the
  // output's function.
  n.new_data = false;
  if (!options_.esc_telemetry || now_us - n.last_telem_us < n.telem_period_us) return;
  n.last_telem_us = now_us;
  for (int k = 0; k < params_.esc_count; ++k) {
    const std::int64_t index = n.output_index[static_cast<std::size_t>(k)];
    if (index < 0 || index >= kPeriphMotorMax) continue;
    send_esc_status(n, k, static_cast<std::uint8_t>(index), now_us);
  }
}

}  // namespace

std::unique_ptr<NodeSet> make_ap_periph_nodes(NodeContext& context, const EmulatorOptions& options,
                                              std::uint64_t seed) {
  return std::make_unique<ApPeriphNodes>(context, options, seed);
}

}  // namespace axisbench::emulator
