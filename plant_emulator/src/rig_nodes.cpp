// EmulatedRigNodes: the profile's nodes (NodeSet) driven one step at a time, and what happens on
// the bus whatever the profile: the IMU faults, the foreign node's flood, the babbling node, the
// truth log.

#include "axisbench/emulator/rig_nodes.hpp"

#include <limits>

#include "axisbench/dronecan/messages.hpp"
#include "node_messages.hpp"
#include "node_set.hpp"

namespace axisbench::emulator {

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

EmulatedRigNodes::~EmulatedRigNodes() = default;

EmulatedRigNodes::EmulatedRigNodes(EmulatedRig& rig, const rigbus::RigBusParams& params,
                                   transport::Transport& bus, const BusFaults& faults,
                                   std::uint64_t seed, std::uint64_t start_us,
                                   const EmulatorOptions& options)
    : context_(std::make_unique<NodeContext>(rig, params, bus, faults, seed, start_us)),
      profile_(options.profile) {
  nodes_ = profile_ == NodeProfile::kStatic ? make_static_nodes(*context_)
                                            : make_firmware_nodes(*context_, options, seed);
}

const RigNodesCounters& EmulatedRigNodes::counters() const { return context_->counters; }

const dronecan::RxCounters& EmulatedRigNodes::rx_counters() const { return nodes_->rx_counters(); }

const std::array<std::int16_t, devices::kMaxMotors>& EmulatedRigNodes::applied_raw() const {
  return context_->applied;
}

std::vector<EmulatedNodeInfo> EmulatedRigNodes::nodes() const { return nodes_->nodes(); }

void EmulatedRigNodes::step(std::uint64_t now_us) {
  nodes_->take(now_us);
  nodes_->update(now_us);
  const std::uint64_t start_us = context_->start_us;
  const std::uint64_t rig_us = now_us > start_us ? now_us - start_us : 0;
  context_->rig.advance_to(rig_us, [&](const devices::ImuSample& sample) {
    publish_imu(sample);
    if (truth_ != nullptr) record_truth(sample);
  });
  nodes_->publish_periodic(now_us);
  babble(now_us);
}

void EmulatedRigNodes::publish_imu(const devices::ImuSample& fresh) {
  const BusFaults& faults = context_->faults;
  const std::uint64_t bus_us = context_->start_us + fresh.t_us;
  const double t = context_->session_s(bus_us);
  if (t >= faults.imu_silence_at_s) return;
  devices::ImuSample sample = fresh;
  if (t >= faults.imu_stuck_at_s) {
    if (!stuck_captured_) {
      stuck_sample_ = fresh;
      stuck_captured_ = true;
    }
    sample = stuck_sample_;
  }
  if (t >= faults.imu_nan_at_s) {
    sample.rate_rad_s.fill(std::numeric_limits<double>::quiet_NaN());
    sample.rate_integral_rad.fill(std::numeric_limits<double>::quiet_NaN());
  }
  if (nodes_->publish_imu(sample, bus_us)) publish_foreign(sample, bus_us);
}

void EmulatedRigNodes::publish_foreign(const devices::ImuSample& sample, std::uint64_t bus_us) {
  NodeContext& ctx = *context_;
  if (!ctx.foreign_tx || ctx.session_s(bus_us) < ctx.faults.foreign_flood_at_s) return;
  const std::uint64_t before = ctx.counters.frames_sent;
  const auto& ids = ctx.params.ids;
  // What would hurt if it were not ignored: NaN rates, a tilted accelerometer, a stopped ESC.
  ImuReading reading;
  reading.interval_s = sample.integration_interval_s;
  reading.rate_latest.fill(std::numeric_limits<double>::quiet_NaN());
  reading.rate_integral.fill(std::numeric_limits<double>::quiet_NaN());
  reading.accel_latest = {0.0, 9.81, 0.0};
  ctx.bus.send(*ctx.foreign_tx, with_id(dronecan::RawImu::kType, ids.raw_imu),
               ctx.params.priority_raw_imu, Encoded(raw_imu(reading, bus_us)).payload(), bus_us);
  dronecan::EscStatus esc;
  esc.esc_index = ctx.params.esc_count > 0 ? ctx.params.esc_indices[0] : std::uint8_t{0};
  esc.error_count = 999;
  ctx.bus.send(*ctx.foreign_tx, with_id(dronecan::EscStatus::kType, ids.esc_status),
               ctx.params.priority_esc_status, Encoded(esc).payload(), bus_us);
  dronecan::NodeStatus status;
  status.health = dronecan::NodeStatus::kHealthCritical;
  ctx.bus.send(*ctx.foreign_tx, with_id(dronecan::NodeStatus::kType, ids.node_status),
               ctx.params.priority_node_status, Encoded(status).payload(), bus_us);
  ctx.counters.foreign_frames += ctx.counters.frames_sent - before;
}

void EmulatedRigNodes::babble(std::uint64_t now_us) {
  const double t = context_->session_s(now_us);
  if (t < context_->faults.babble_at_s || t >= context_->faults.babble_until_s) return;
  // Node 125, top priority, an unregistered data type: single frames until the bus refuses.
  can::CanFrame f;
  f.id = dronecan::make_message_can_id(0, 1, 125);
  f.dlc = 8;
  for (int i = 0; i < 256; ++i) {
    f.data[7] = static_cast<std::uint8_t>(0xC0U | (babble_tid_ & 0x1FU));
    f.timestamp_us = now_us;
    if (context_->bus.transport().send(f) != transport::TxStatus::kOk) break;
    ++babble_tid_;
    ++context_->counters.babble_frames;
  }
}

void EmulatedRigNodes::record_truth(const devices::ImuSample& sample) {
  const auto& s = context_->rig.state();
  const auto torques = context_->rig.torques();
  TruthRow row;
  row.t_s = static_cast<double>(sample.t_us) * 1e-6;
  row.monotonic_us = context_->start_us + sample.t_us;
  row.angle_rad = s.angle_rad;
  row.rate_rad_s = s.rate_rad_s;
  row.motor_torque_nm = torques.motor_nm;
  row.disturbance_nm = torques.disturbance_nm;
  row.thrust_n = s.thrust_n;
  row.esc_raw = context_->applied;
  row.held = s.held;
  truth_->on_truth(row);
}

}  // namespace axisbench::emulator
