// The static profile: the bench's own assumptions of a rig, no firmware's. Configured node IDs
// (can.imu_node_id, can.esc_node_ids), one node per ESC that spins on any RawCommand
// (negative values clamped, can.esc_command_timeout_s watchdog) and publishes esc.Status at
// can.esc_status_hz, a RawIMU stamped with its sample instant and the latest rate, NodeStatus at
// can.node_status_hz from every node; the configured priorities.

#include <algorithm>
#include <bitset>
#include <cmath>

#include "axisbench/dronecan/messages.hpp"
#include "node_messages.hpp"
#include "node_set.hpp"

namespace axisbench::emulator {
namespace {

// The static profile's stand-in for a reboot (node-restart fault): silent this long.
constexpr std::uint64_t kStaticRebootUs = 1'000'000;

std::uint64_t period_us(double hz) {
  return static_cast<std::uint64_t>(std::llround(1e6 / std::max(hz, 1e-3)));
}

// The nodes a fault targets: [0] the IMU node, [1] the ESC nodes.
constexpr std::size_t kImuNodes = 0;
constexpr std::size_t kEscNodes = 1;

class StaticNodes final : public NodeSet {
 public:
  explicit StaticNodes(NodeContext& context);

  void take(std::uint64_t now_us) override;
  void update(std::uint64_t now_us) override;
  bool publish_imu(const devices::ImuSample& sample, std::uint64_t bus_us) override;
  void publish_periodic(std::uint64_t now_us) override;
  const dronecan::RxCounters& rx_counters() const override { return reassembler_.counters(); }
  std::vector<EmulatedNodeInfo> nodes() const override { return {}; }

 private:
  void on_raw_command(const dronecan::RxTransfer& transfer);
  void restarts_and_refusals(std::uint64_t now_us);
  void restart(std::size_t target, std::uint64_t now_us);
  void publish_esc_status(std::uint64_t now_us);
  void publish_node_status(std::uint64_t now_us);
  bool esc_silent(std::size_t esc, std::uint64_t now_us) const;
  void send(std::uint8_t source, const dronecan::DataType& type, std::uint8_t priority,
            std::span<const std::uint8_t> payload, std::uint64_t now_us);

  NodeContext& ctx_;
  const rigbus::RigBusParams& params_;
  std::array<dronecan::DataType, 4> types_;
  dronecan::Reassembler reassembler_;
  dronecan::Transmitter imu_tx_;
  std::vector<dronecan::Transmitter> esc_tx_;
  std::array<std::int16_t, devices::kMaxMotors> commanded_{};
  std::array<std::uint64_t, devices::kMaxMotors> last_command_us_{};
  std::array<bool, devices::kMaxMotors> timed_out_{};
  std::uint64_t next_esc_status_us_ = 0;
  std::uint64_t next_node_status_us_ = 0;
  std::array<std::uint64_t, 2> restart_until_us_{};  ///< node-restart: silent until then
  std::array<std::uint64_t, 2> boot_us_{};
  std::array<bool, 2> restart_done_{};
  bool power_cycle_done_ = false;
};

StaticNodes::StaticNodes(NodeContext& context)
    : ctx_(context),
      params_(context.params),
      types_(dronecan::bench_data_types(params_.ids)),
      reassembler_(types_),
      imu_tx_(params_.imu_node_id) {
  std::bitset<128> accepted;
  accepted.set(params_.bench_node_id);
  reassembler_.set_source_filter(accepted);
  for (int k = 0; k < params_.esc_count; ++k) {
    esc_tx_.emplace_back(params_.esc_node_ids[static_cast<std::size_t>(k)]);
    last_command_us_[static_cast<std::size_t>(k)] = ctx_.start_us;
  }
  next_esc_status_us_ = ctx_.start_us + period_us(params_.esc_status_hz);
  next_node_status_us_ = ctx_.start_us;
  timed_out_.fill(true);  // no motor runs before its first command
  boot_us_.fill(ctx_.start_us);
}

void StaticNodes::take(std::uint64_t now_us) {
  ctx_.bus.receive([&](const can::CanFrame& frame) {
    const auto result = reassembler_.push(frame);
    if (result.status == dronecan::RxStatus::kTransfer &&
        result.transfer.data_type_id == params_.ids.raw_command) {
      on_raw_command(result.transfer);
    }
  });
  reassembler_.expire(now_us);
}

void StaticNodes::on_raw_command(const dronecan::RxTransfer& transfer) {
  dronecan::RawCommand msg;
  if (dronecan::decode(transfer.payload, msg) != dronecan::DecodeStatus::kOk) {
    ++ctx_.counters.decode_errors;
    return;
  }
  ++ctx_.counters.commands;
  for (int k = 0; k < params_.esc_count; ++k) {
    const auto kk = static_cast<std::size_t>(k);
    const std::size_t index = params_.esc_indices[kk];
    // A RawCommand shorter than an ESC's index does not address it.
    if (index >= msg.cmd_count) continue;
    // Negative values would mean reverse thrust; these ESCs do not reverse.
    commanded_[kk] = std::max<std::int16_t>(msg.cmd[index], 0);
    last_command_us_[kk] = transfer.last_frame_us;
    timed_out_[kk] = false;
  }
}

void StaticNodes::update(std::uint64_t now_us) {
  const auto timeout_us = static_cast<std::uint64_t>(params_.esc_command_timeout_s * 1e6);
  for (int k = 0; k < params_.esc_count; ++k) {
    const auto kk = static_cast<std::size_t>(k);
    if (!timed_out_[kk] && now_us > last_command_us_[kk] + timeout_us) {
      timed_out_[kk] = true;
      ++ctx_.counters.command_timeouts;
    }
    ctx_.applied[kk] = timed_out_[kk] ? std::int16_t{0} : commanded_[kk];
  }
  restarts_and_refusals(now_us);
  ctx_.rig.command(ctx_.applied);
}

void StaticNodes::restart(std::size_t target, std::uint64_t now_us) {
  boot_us_[target] = now_us;
  restart_until_us_[target] = now_us + kStaticRebootUs;
  ++ctx_.counters.restarts;
}

void StaticNodes::restarts_and_refusals(std::uint64_t now_us) {
  const double t = ctx_.session_s(now_us);
  for (std::size_t target = 0; target < 2; ++target) {
    if (!restart_done_[target] && t >= ctx_.faults.node_restart_at_s[target]) {
      restart_done_[target] = true;
      restart(target, now_us);
    }
  }
  // power-cycle@T: the static nodes have no RAM worth the name; both restart as node-restart.
  if (!power_cycle_done_ && t >= ctx_.faults.power_cycle_at_s) {
    power_cycle_done_ = true;
    for (std::size_t target = 0; target < 2; ++target) restart(target, now_us);
  }
  for (int k = 0; k < params_.esc_count; ++k) {
    const auto kk = static_cast<std::size_t>(k);
    const bool rebooting = now_us < restart_until_us_[kEscNodes];
    if (rebooting) {
      // A rebooting ESC forgets its command: it needs a new one after the reboot.
      commanded_[kk] = 0;
      timed_out_[kk] = true;
    }
    if (rebooting || t >= ctx_.faults.esc_refuse_at_s[params_.esc_indices[kk]]) {
      if (ctx_.applied[kk] != 0) ++ctx_.counters.refused_commands;
      ctx_.applied[kk] = 0;
    }
  }
}

bool StaticNodes::publish_imu(const devices::ImuSample& sample, std::uint64_t bus_us) {
  if (bus_us < restart_until_us_[kImuNodes]) return false;
  // A sensor that fills the stamp: the sample instant on the bus clock.
  const Encoded imu(raw_imu(reading_of(sample), bus_us));
  send(params_.imu_node_id, with_id(dronecan::RawImu::kType, params_.ids.raw_imu),
       params_.priority_raw_imu, imu.payload(), bus_us);
  ++ctx_.counters.raw_imu;
  return true;
}

void StaticNodes::publish_periodic(std::uint64_t now_us) {
  publish_esc_status(now_us);
  publish_node_status(now_us);
}

bool StaticNodes::esc_silent(std::size_t esc, std::uint64_t now_us) const {
  return ctx_.session_s(now_us) >= ctx_.faults.esc_silence_at_s[params_.esc_indices[esc]] ||
         now_us < restart_until_us_[kEscNodes];
}

void StaticNodes::publish_esc_status(std::uint64_t now_us) {
  while (now_us >= next_esc_status_us_) {
    for (int k = 0; k < params_.esc_count; ++k) {
      const auto kk = static_cast<std::size_t>(k);
      if (esc_silent(kk, now_us)) continue;
      const Encoded msg(esc_status(ctx_.rig, k, params_.esc_indices[kk]));
      send(params_.esc_node_ids[kk], with_id(dronecan::EscStatus::kType, params_.ids.esc_status),
           params_.priority_esc_status, msg.payload(), now_us);
      ++ctx_.counters.esc_status;
    }
    next_esc_status_us_ += period_us(params_.esc_status_hz);
  }
}

void StaticNodes::publish_node_status(std::uint64_t now_us) {
  const double t = ctx_.session_s(now_us);
  while (now_us >= next_node_status_us_) {
    const auto type = with_id(dronecan::NodeStatus::kType, params_.ids.node_status);
    // The IMU node and the ESC nodes: each with its own uptime (restarts) and health.
    std::array<dronecan::NodeStatus, 2> status{};
    for (std::size_t target = 0; target < 2; ++target) {
      status[target].uptime_sec = static_cast<std::uint32_t>(t - ctx_.session_s(boot_us_[target]));
      if (t >= ctx_.faults.node_health_at_s[target]) {
        status[target].health = ctx_.faults.node_health_level[target];
      }
    }
    const Encoded imu(status[kImuNodes]);
    const Encoded esc(status[kEscNodes]);
    if (t < ctx_.faults.imu_silence_at_s && now_us >= restart_until_us_[kImuNodes]) {
      send(params_.imu_node_id, type, params_.priority_node_status, imu.payload(), now_us);
      ++ctx_.counters.node_status;
    }
    for (int k = 0; k < params_.esc_count; ++k) {
      if (esc_silent(static_cast<std::size_t>(k), now_us)) continue;
      send(params_.esc_node_ids[static_cast<std::size_t>(k)], type, params_.priority_node_status,
           esc.payload(), now_us);
      ++ctx_.counters.node_status;
    }
    next_node_status_us_ += period_us(params_.node_status_hz);
  }
}

void StaticNodes::send(std::uint8_t source, const dronecan::DataType& type, std::uint8_t priority,
                       std::span<const std::uint8_t> payload, std::uint64_t now_us) {
  // One transmitter per node ID: the last ESC on an ID, or the foreign node on it.
  dronecan::Transmitter* tx = &imu_tx_;
  for (auto& t : esc_tx_) {
    if (t.source_node() == source) tx = &t;
  }
  if (ctx_.foreign_tx && ctx_.foreign_tx->source_node() == source) tx = &*ctx_.foreign_tx;
  ctx_.bus.send(*tx, type, priority, payload, now_us);
}

}  // namespace

std::unique_ptr<NodeSet> make_static_nodes(NodeContext& context) {
  return std::make_unique<StaticNodes>(context);
}

}  // namespace axisbench::emulator
