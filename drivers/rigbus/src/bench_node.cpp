#include "axisbench/rigbus/bench_node.hpp"

#include <algorithm>
#include <cmath>

#include "axisbench/dronecan/protocol.hpp"

namespace axisbench::rigbus {
namespace {}

devices::ImuSample to_imu_sample(const dronecan::RawImu& msg, std::uint64_t receive_us) {
  devices::ImuSample s;
  s.t_us = receive_us;
  s.integration_interval_s = msg.integration_interval;
  for (std::size_t i = 0; i < 3; ++i) {
    s.rate_rad_s[i] = msg.rate_gyro_latest[i];
    s.rate_integral_rad[i] = msg.rate_gyro_integral[i];
    s.accel_mps2[i] = msg.accelerometer_latest[i];
  }
  return s;
}

BenchNode::BenchNode(const RigBusParams& params, transport::Transport& bus, devices::ImuLink& imu)
    : params_(params),
      bus_(bus),
      imu_(imu),
      types_(dronecan::bench_data_types(params.ids)),
      reassembler_(types_),
      transmitter_(params.bench_node_id) {
  std::bitset<128> accepted;
  accepted.set(params.imu_node_id);
  for (int k = 0; k < params.esc_count; ++k)
    accepted.set(params.esc_node_ids[static_cast<std::size_t>(k)]);
  reassembler_.set_source_filter(accepted);
}

std::size_t BenchNode::poll(std::uint64_t now_us) {
  auto& frames = rx_frames_;
  std::size_t total = 0;
  for (;;) {
    const std::size_t n = bus_.receive(frames);
    for (std::size_t i = 0; i < n; ++i) {
      if (tap_ != nullptr) tap_->on_frame(frames[i], false);
      const auto result = reassembler_.push(frames[i]);
      if (result.status == dronecan::RxStatus::kTransfer) handle(result.transfer);
    }
    total += n;
    if (n < frames.size()) break;
  }
  reassembler_.expire(now_us);
  return total;
}

std::uint32_t BenchNode::lost_imu_transfers(const dronecan::RxTransfer& t) const {
  // Transfer IDs count modulo 32 per (source, type): a step of more than one is transfers that
  // never arrived. A gap longer than the silence could hold (or a sender restart) is not taken
  // for losses: at most one sample per nominal interval since the last one arrived.
  const unsigned gap = (t.transfer_id - last_imu_transfer_id_ - 1U) & 31U;
  if (gap == 0 || gap > 16 || !(params_.imu_rate_hz > 0.0)) return 0;
  const double silence_s =
      static_cast<double>(t.last_frame_us - std::min(t.last_frame_us, last_imu_receive_us_)) * 1e-6;
  const auto plausible = static_cast<unsigned>(std::ceil(silence_s * params_.imu_rate_hz));
  return std::min(gap, plausible);
}

void BenchNode::handle(const dronecan::RxTransfer& t) {
  const auto& ids = params_.ids;
  if (t.data_type_id == ids.raw_imu && t.source_node == params_.imu_node_id) {
    dronecan::RawImu msg;
    if (dronecan::decode(t.payload, msg) != dronecan::DecodeStatus::kOk) {
      ++counters_.decode_errors;
      return;
    }
    ++counters_.raw_imu;
    const bool identical = counters_.raw_imu > 1 &&
                           msg.rate_gyro_integral == last_imu_.rate_gyro_integral &&
                           msg.rate_gyro_latest == last_imu_.rate_gyro_latest &&
                           msg.accelerometer_latest == last_imu_.accelerometer_latest;
    imu_identical_run_ = identical ? imu_identical_run_ + 1 : 0;
    last_imu_ = msg;
    imu_rate_.arrival(t.timestamp_us);
    devices::ImuSample sample = to_imu_sample(msg, t.last_frame_us);
    if (counters_.raw_imu > 1) sample.lost_before = lost_imu_transfers(t);
    last_imu_transfer_id_ = t.transfer_id;
    last_imu_receive_us_ = t.last_frame_us;
    imu_.push(sample);
  } else if (t.data_type_id == ids.esc_status) {
    dronecan::EscStatus msg;
    if (dronecan::decode(t.payload, msg) != dronecan::DecodeStatus::kOk) {
      ++counters_.decode_errors;
      return;
    }
    for (int k = 0; k < params_.esc_count; ++k) {
      const auto kk = static_cast<std::size_t>(k);
      if (params_.esc_indices[kk] == msg.esc_index && params_.esc_node_ids[kk] == t.source_node) {
        auto& e = escs_[kk];
        e.voltage = msg.voltage;
        e.current = msg.current;
        e.temperature_k = msg.temperature;
        e.rpm = msg.rpm;
        e.error_count = msg.error_count;
        e.status.arrival(t.timestamp_us);
        ++counters_.esc_status;
        return;
      }
    }
    ++counters_.unexpected_esc_index;
  } else if (t.data_type_id == ids.node_status) {
    dronecan::NodeStatus msg;
    if (dronecan::decode(t.payload, msg) != dronecan::DecodeStatus::kOk) {
      ++counters_.decode_errors;
      return;
    }
    ++counters_.node_status;
    if (t.source_node == params_.imu_node_id) imu_node_.arrival(t.timestamp_us);
    for (int k = 0; k < params_.esc_count; ++k) {
      if (params_.esc_node_ids[static_cast<std::size_t>(k)] == t.source_node) {
        esc_nodes_[static_cast<std::size_t>(k)].arrival(t.timestamp_us);
      }
    }
  }
}

transport::TxStatus BenchNode::send(const dronecan::DataType& type, std::uint8_t priority,
                                    std::span<const std::uint8_t> payload, std::uint64_t now_us) {
  auto& frames = tx_frames_;
  const auto split = transmitter_.send(type, priority, payload, now_us, frames);
  if (split.status != dronecan::SplitStatus::kOk) return transport::TxStatus::kError;
  transport::TxStatus first_failure = transport::TxStatus::kOk;
  for (std::size_t i = 0; i < split.frames; ++i) {
    const auto status = bus_.send(frames[i]);
    if (status == transport::TxStatus::kOk) {
      ++counters_.frames_sent;
      if (tap_ != nullptr) tap_->on_frame(frames[i], true);
    } else if (first_failure == transport::TxStatus::kOk) {
      first_failure = status;
    }
  }
  return first_failure;
}

transport::TxStatus BenchNode::send_command(
    const std::array<std::int16_t, devices::kMaxMotors>& raw, std::uint64_t now_us) {
  dronecan::RawCommand msg;
  for (int k = 0; k < params_.esc_count; ++k) {
    const auto kk = static_cast<std::size_t>(k);
    const std::size_t index = params_.esc_indices[kk];
    msg.cmd[index] = raw[kk];
    msg.cmd_count = static_cast<std::uint8_t>(std::max<std::size_t>(msg.cmd_count, index + 1));
  }
  std::array<std::uint8_t, dronecan::RawCommand::kMaxEncodedSize> buffer;
  const auto size = dronecan::encode(msg, buffer);
  if (!size) return transport::TxStatus::kError;
  dronecan::DataType type = dronecan::RawCommand::kType;
  type.id = params_.ids.raw_command;
  const auto status =
      send(type, params_.priority_raw_command, std::span(buffer.data(), *size), now_us);
  ++counters_.commands_sent;
  if (status != transport::TxStatus::kOk) ++counters_.command_tx_failures;
  return status;
}

transport::TxStatus BenchNode::send_node_status(std::uint64_t now_us, std::uint8_t health,
                                                std::uint8_t mode) {
  if (!uptime_set_) {
    uptime_start_s_ = static_cast<std::uint32_t>(now_us / 1'000'000u);
    uptime_set_ = true;
  }
  dronecan::NodeStatus msg;
  msg.uptime_sec = static_cast<std::uint32_t>(now_us / 1'000'000u) - uptime_start_s_;
  msg.health = health;
  msg.mode = mode;
  std::array<std::uint8_t, dronecan::NodeStatus::kMaxEncodedSize> buffer;
  const auto size = dronecan::encode(msg, buffer);
  dronecan::DataType type = dronecan::NodeStatus::kType;
  type.id = params_.ids.node_status;
  return send(type, params_.priority_node_status, std::span(buffer.data(), size.value_or(0)),
              now_us);
}

transport::TxStatus BenchNode::send_arming_state(std::uint64_t now_us, bool armed) {
  std::array<std::uint8_t, 1> buffer{};
  dronecan::ArmingStatus arming;
  arming.status =
      armed ? dronecan::ArmingStatus::kStatusFullyArmed : dronecan::ArmingStatus::kStatusDisarmed;
  const auto arming_size = dronecan::encode(arming, buffer);
  const transport::TxStatus first = send(dronecan::ArmingStatus::kType, params_.priority_arming,
                                         std::span(buffer.data(), arming_size.value_or(0)), now_us);
  dronecan::SafetyState safety;
  safety.status =
      armed ? dronecan::SafetyState::kStatusSafetyOff : dronecan::SafetyState::kStatusSafetyOn;
  const auto safety_size = dronecan::encode(safety, buffer);
  const transport::TxStatus second =
      send(dronecan::SafetyState::kType, params_.priority_arming,
           std::span(buffer.data(), safety_size.value_or(0)), now_us);
  return first != transport::TxStatus::kOk ? first : second;
}

}  // namespace axisbench::rigbus
