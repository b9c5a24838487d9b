// What both firmware profiles share: the node-ID allocation (the DSDL's rules, both firmwares),
// the routing of services, boots, restarts and power records. The references ([periph-can],
// [am32-can], ...) are listed in firmware_node.hpp.

#include "firmware_nodes.hpp"

#include <algorithm>
#include <limits>

#include "axisbench/dronecan/messages.hpp"
#include "node_messages.hpp"

namespace axisbench::emulator {
namespace {

const std::string kRecordNodeId = std::string(NodeParamStore::kPowerPrefix) + "node_id";
const std::string kRecordBoot = std::string(NodeParamStore::kPowerPrefix) + "boot_unix_ms";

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

// The Unix time (ms) at bus time `now_us`: the caller's wall clock at start_us, plus the time
// since.
std::uint64_t unix_ms_at(const EmulatorOptions& options, std::uint64_t start_us,
                         std::uint64_t now_us) {
  const std::uint64_t since_start = now_us > start_us ? now_us - start_us : 0;
  return (options.wall_clock_us + since_start) / 1000U;
}

}  // namespace

dronecan::UniqueId emulated_unique_id(std::uint8_t role) noexcept {
  dronecan::UniqueId id{};
  const char prefix[] = "AXBEMU";
  for (std::size_t i = 0; i < 6; ++i) id[i] = static_cast<std::uint8_t>(prefix[i]);
  id[6] = role;
  return id;
}

std::uint64_t next_phase(std::uint64_t from_us, std::uint64_t uptime_us, std::uint64_t period_us) {
  return from_us + (period_us - uptime_us % period_us) % period_us;
}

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

std::unique_ptr<NodeSet> make_firmware_nodes(NodeContext& context, const EmulatorOptions& options,
                                             std::uint64_t seed) {
  return options.profile == NodeProfile::kApPeriph ? make_ap_periph_nodes(context, options, seed)
                                                   : make_am32_nodes(context, options, seed);
}

FirmwareNodes::FirmwareNodes(NodeContext& context, const EmulatorOptions& options)
    : ctx_(context),
      params_(context.params),
      options_(options),
      store_(options.store != nullptr ? options.store : &own_store_),
      rx_(firmware_data_types(context.params.ids), firmware_rx_config()) {
  // 33 characters, as the universal board's "org.ardupilot.ap_periph_universal" [periph-brd].
  FirmwareNode imu = periph_board(FwRole::kImu, kRoleApPeriphImu, "AXBEMU_periph_imu_1");
  // [periph-main] INS_SAMPLE_RATE: firmware default 0 (no IMU thread, no RawIMU); the emulated
  // rig comes commissioned with its IMU rate.
  imu.params.push_back({"INS_SAMPLE_RATE", FirmwareParam::Kind::kInt16, 0, 1000, 0,
                        static_cast<std::int64_t>(std::lround(params_.imu_rate_hz)), 0});
  nodes_.push_back(std::move(imu));
}

void FirmwareNodes::start(std::uint64_t seed) {
  for (auto& n : nodes_) {
    n.seed = (seed ^ 0xA5A5F00DULL) * 0x9E3779B97F4A7C15ULL + n.role_byte;
    if (!(options_.keep_powered && restore(n))) boot(n, ctx_.start_us);
  }
}

std::vector<EmulatedNodeInfo> FirmwareNodes::nodes() const {
  std::vector<EmulatedNodeInfo> out;
  for (const auto& n : nodes_) {
    out.push_back({n.role_byte, n.unique_id, n.name, n.node_id, n.restarts, n.restored});
  }
  return out;
}

// ---------------------------------------------------------------------------------------------
// Boot, restore, power records

void FirmwareNodes::write_power(const FirmwareNode& n) {
  std::vector<std::pair<std::string, std::int64_t>> record;
  record.reserve(n.params.size() + 3);
  record.emplace_back(kRecordNodeId, n.node_id);
  record.emplace_back(kRecordBoot, static_cast<std::int64_t>(n.boot_unix_ms));
  if (n.role == FwRole::kImu) record.emplace_back(kRecordImuThread, n.imu_thread ? 1 : 0);
  for (const auto& p : n.params) record.emplace_back(ram_name(p.name), p.value);
  store_->set_all(n.unique_id, record);
}

void FirmwareNodes::assign_node_id(FirmwareNode& n, std::int64_t id, std::uint64_t now_us) {
  n.tx.reset();
  n.allocation.reset();
  n.anonymous_tid = 0;
  n.node_id = 0;
  // [periph-can] can_start(): CAN_NODE 0..127 is the ID (0: none, ask the allocator); [am32-can]
  // DroneCAN_Startup(): can_node != 0 sets it. A restored board keeps the ID it had.
  if (id >= 1 && id <= 127) {
    n.node_id = static_cast<std::uint8_t>(id);
    n.tx.emplace(n.node_id);
  } else {
    // Both firmwares ask for any ID: [periph-can] can_do_dna() "request any ID",
    // [am32-can] PREFERRED_NODE_ID 0.
    n.allocation.emplace(dronecan::AllocationClientConfig{n.unique_id, 0, n.seed + n.restarts},
                         now_us);
  }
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
  // A running board keeps its ID until it reboots (no Allocation request); still without one,
  // it keeps asking.
  assign_node_id(n, store_->get(n.unique_id, kRecordNodeId).value_or(0), ctx_.start_us);
  schedule_restored(n);
  reset_outputs(n, ctx_.start_us);
  n.restored = true;
  ++ctx_.counters.restored;
  write_power(n);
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
  for (auto& p : n.params) p.value = store_->get(n.unique_id, p.name).value_or(p.commissioned);
  load_settings(n);
  n.params_changed(kFunctionMotor1);
  assign_node_id(n, n.get("CAN_NODE"), now_us);
  schedule_boot(n, now_us);
  reset_outputs(n, now_us);
  write_power(n);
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
  write_power(n);
}

// ---------------------------------------------------------------------------------------------
// Receive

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
  } else if (t.data_type_id == params_.ids.raw_command) {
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
      write_power(n);
    }
  }
}

// ---------------------------------------------------------------------------------------------
// Services

void FirmwareNodes::on_service(FirmwareNode& n, const dronecan::RxTransfer& t,
                               std::uint64_t now_us) {
  if (t.data_type_id == dronecan::GetNodeInfoRequest::kType.id) {
    respond_node_info(n, t, now_us);
  } else if (t.data_type_id == dronecan::GetSetRequest::kType.id) {
    on_get_set(n, t, now_us);
  } else if (t.data_type_id == dronecan::ExecuteOpcodeRequest::kType.id) {
    on_execute_opcode(n, t, now_us);
  } else if (t.data_type_id == dronecan::RestartNodeRequest::kType.id) {
    if (dronecan::RestartNodeRequest req; decoded(t, req)) restart_request(n, t, now_us);
  }
}

void FirmwareNodes::respond_node_info(FirmwareNode& n, const dronecan::RxTransfer& t,
                                      std::uint64_t now_us) {
  std::array<std::uint8_t, dronecan::GetNodeInfoResponse::kMaxEncodedSize> buffer;
  const auto size = node_info(n, node_status(n, now_us, vendor_status_code(n)), buffer);
  respond(n, t, dronecan::GetNodeInfoRequest::kType, std::span(buffer.data(), size), now_us);
}

void FirmwareNodes::on_get_set(FirmwareNode& n, const dronecan::RxTransfer& t,
                               std::uint64_t now_us) {
  dronecan::GetSetRequest req;
  if (!decoded(t, req)) return;  // both firmwares return on a decode error: no response
  FirmwareParam* p = nullptr;
  const std::string_view name = req.name_view();
  if (!name.empty()) {
    if (name_searchable(n, name)) p = n.find(name);
  } else if (req.index < n.params.size()) {
    p = &n.params[req.index];
  }
  const bool set =
      p != nullptr && !name.empty() && req.value.tag != dronecan::ParamValue::Tag::kEmpty;
  if (set && !set_param(n, *p, req, now_us)) return;
  // No such parameter: the empty answer.
  const auto answer = p != nullptr ? param_answer(n, *p) : dronecan::GetSetResponse{};
  respond(n, t, dronecan::GetSetRequest::kType, Encoded(answer).payload(), now_us);
}

void FirmwareNodes::on_execute_opcode(FirmwareNode& n, const dronecan::RxTransfer& t,
                                      std::uint64_t now_us) {
  dronecan::ExecuteOpcodeRequest req;
  if (!decoded(t, req)) return;
  dronecan::ExecuteOpcodeResponse r;
  r.ok = execute_opcode(n, req);
  respond(n, t, dronecan::ExecuteOpcodeRequest::kType, Encoded(r).payload(), now_us);
}

// ---------------------------------------------------------------------------------------------
// Per step

void FirmwareNodes::update(std::uint64_t now_us) {
  restarts(now_us);
  request_allocations(now_us);
  update_escs(now_us);
  take_outputs(now_us);
}

void FirmwareNodes::restarts(std::uint64_t now_us) {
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
}

void FirmwareNodes::request_allocations(std::uint64_t now_us) {
  for (auto& n : nodes_) {
    if (!n.allocated() && n.allocation) request_allocation(n, now_us);
  }
}

void FirmwareNodes::request_allocation(FirmwareNode& n, std::uint64_t now_us) {
  const auto request = n.allocation->poll(now_us);
  if (!request) return;
  // Anonymous, one frame each ([periph-can] can_do_dna(), [am32-can] request_DNA(), both at
  // CANARD_TRANSFER_PRIORITY_LOW).
  std::array<can::CanFrame, 1> one{};
  const auto status = dronecan::make_anonymous_frame(dronecan::Allocation::kType,
                                                     dronecan::kPriorityLow, n.anonymous_tid++,
                                                     Encoded(*request).payload(), now_us, one[0]);
  if (status != dronecan::SplitStatus::kOk) {
    ++ctx_.counters.tx_failures;
    return;
  }
  ++ctx_.counters.allocation_requests;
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

void FirmwareNodes::take_outputs(std::uint64_t now_us) {
  const double t = ctx_.session_s(now_us);
  for (int k = 0; k < params_.esc_count; ++k) {
    const auto kk = static_cast<std::size_t>(k);
    MotorCommand c = motor_command(k);
    if (t >= ctx_.faults.esc_refuse_at_s[params_.esc_indices[kk]]) c.out = 0;
    if (c.wanted != 0 && c.out == 0) ++ctx_.counters.refused_commands;
    ctx_.applied[kk] = c.out;
  }
  ctx_.rig.command(ctx_.applied);
}

void FirmwareNodes::publish_periodic(std::uint64_t now_us) {
  const double t = ctx_.session_s(now_us);
  for (auto& n : nodes_) {
    if (n.role == FwRole::kImu) {
      publish_imu_board(n, now_us, t >= ctx_.faults.imu_silence_at_s);
    } else {
      publish_esc(n, now_us, t);
    }
  }
}

// ---------------------------------------------------------------------------------------------
// Send

dronecan::NodeStatus FirmwareNodes::node_status(const FirmwareNode& n, std::uint64_t now_us,
                                                std::uint16_t vendor_code) const {
  dronecan::NodeStatus s;
  const std::uint64_t since_boot = now_us > n.boot_us ? now_us - n.boot_us : 0;
  s.uptime_sec = static_cast<std::uint32_t>((n.uptime_base_us + since_boot) / kSecondUs);
  s.mode = n.mode;
  const std::size_t target = n.role == FwRole::kImu ? 0U : 1U;
  if (ctx_.session_s(now_us) >= ctx_.faults.node_health_at_s[target]) {
    s.health = ctx_.faults.node_health_level[target];
  }
  s.vendor_specific_status_code = vendor_code;
  return s;
}

void FirmwareNodes::send_node_status(FirmwareNode& n, std::uint64_t now_us) {
  const std::uint16_t code = send_vendor_status_code(n);
  // [periph-can] node_status_send() and [am32-can] send_NodeStatus(): priority LOW.
  send(n, with_id(dronecan::NodeStatus::kType, params_.ids.node_status), dronecan::kPriorityLow,
       Encoded(node_status(n, now_us, code)).payload(), now_us);
  ++ctx_.counters.node_status;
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
  send(n, with_id(dronecan::EscStatus::kType, params_.ids.esc_status), dronecan::kPriorityLow,
       Encoded(msg).payload(), now_us);
  ++ctx_.counters.esc_status;
}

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
  const auto frames = ctx_.bus.tx_frames();
  const auto split = n.tx->send_response(type, request.source_node, request.transfer_id,
                                         request.priority, payload, now_us, frames);
  if (split.status != dronecan::SplitStatus::kOk) {
    ++ctx_.counters.tx_failures;
    return;
  }
  ++ctx_.counters.service_responses;
  ctx_.bus.emit(frames, split.frames);
}

}  // namespace axisbench::emulator
