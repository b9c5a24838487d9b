#include "axisbench/emulator/rig_nodes.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "axisbench/dronecan/messages.hpp"
#include "firmware_node.hpp"
#include "node_messages.hpp"

namespace axisbench::emulator {
namespace {

// The static profile's stand-in for a reboot (node-restart fault): silent this long.
constexpr std::uint64_t kStaticRebootUs = 1'000'000;

std::uint64_t period_us(double hz) {
  return static_cast<std::uint64_t>(std::llround(1e6 / std::max(hz, 1e-3)));
}

}  // namespace

EmulatedRigNodes::~EmulatedRigNodes() = default;

EmulatedRigNodes::EmulatedRigNodes(EmulatedRig& rig, const rigbus::RigBusParams& params,
                                   transport::Transport& bus, const BusFaults& faults,
                                   std::uint64_t seed, std::uint64_t start_us,
                                   const EmulatorOptions& options)
    : rig_(rig),
      params_(params),
      bus_(bus),
      faults_(faults),
      start_us_(start_us),
      types_(dronecan::bench_data_types(params.ids)),
      reassembler_(types_),
      imu_tx_(params.imu_node_id),
      rng_(seed ^ 0x9E3779B97F4A7C15ULL),
      options_(options),
      store_(options.store != nullptr ? options.store : &own_store_) {
  std::bitset<128> accepted;
  accepted.set(params.bench_node_id);
  reassembler_.set_source_filter(accepted);
  for (int k = 0; k < params.esc_count; ++k) {
    esc_tx_.emplace_back(params.esc_node_ids[static_cast<std::size_t>(k)]);
    last_command_us_[static_cast<std::size_t>(k)] = start_us;
  }
  next_esc_status_us_ = start_us + period_us(params.esc_status_hz);
  next_node_status_us_ = start_us;
  timed_out_.fill(true);  // no motor runs before its first command
  if (faults.foreign_node_id >= 1 && faults.foreign_node_id <= 127) {
    foreign_tx_.emplace(static_cast<std::uint8_t>(faults.foreign_node_id));
  }
  static_boot_us_.fill(start_us);
  if (options_.profile != NodeProfile::kStatic) fw_setup(seed);
}

double EmulatedRigNodes::session_s(std::uint64_t bus_us) const {
  return bus_us > start_us_ ? static_cast<double>(bus_us - start_us_) * 1e-6 : 0.0;
}

void EmulatedRigNodes::take_commands(std::uint64_t now_us) {
  auto& frames = rx_frames_;
  for (;;) {
    const std::size_t n = bus_.receive(frames);
    for (std::size_t i = 0; i < n; ++i) {
      const auto result = reassembler_.push(frames[i]);
      if (result.status != dronecan::RxStatus::kTransfer ||
          result.transfer.data_type_id != params_.ids.raw_command) {
        continue;
      }
      dronecan::RawCommand msg;
      if (dronecan::decode(result.transfer.payload, msg) != dronecan::DecodeStatus::kOk) {
        ++counters_.decode_errors;
        continue;
      }
      ++counters_.commands;
      for (int k = 0; k < params_.esc_count; ++k) {
        const auto kk = static_cast<std::size_t>(k);
        const std::size_t index = params_.esc_indices[kk];
        // A RawCommand shorter than an ESC's index does not address it.
        if (index >= msg.cmd_count) continue;
        // Negative values would mean reverse thrust; these ESCs do not reverse.
        commanded_[kk] = std::max<std::int16_t>(msg.cmd[index], 0);
        last_command_us_[kk] = result.transfer.last_frame_us;
        timed_out_[kk] = false;
      }
    }
    if (n < frames.size()) break;
  }
  reassembler_.expire(now_us);
}

void EmulatedRigNodes::apply_timeouts(std::uint64_t now_us) {
  const auto timeout_us = static_cast<std::uint64_t>(params_.esc_command_timeout_s * 1e6);
  for (int k = 0; k < params_.esc_count; ++k) {
    const auto kk = static_cast<std::size_t>(k);
    if (!timed_out_[kk] && now_us > last_command_us_[kk] + timeout_us) {
      timed_out_[kk] = true;
      ++counters_.command_timeouts;
    }
    applied_[kk] = timed_out_[kk] ? std::int16_t{0} : commanded_[kk];
  }
  static_restarts_and_refusals(now_us);
  rig_.command(applied_);
}

void EmulatedRigNodes::static_restarts_and_refusals(std::uint64_t now_us) {
  const double t = session_s(now_us);
  for (std::size_t target = 0; target < 2; ++target) {
    if (!restart_done_[target] && t >= faults_.node_restart_at_s[target]) {
      restart_done_[target] = true;
      static_boot_us_[target] = now_us;
      static_restart_until_us_[target] = now_us + kStaticRebootUs;
      ++counters_.restarts;
    }
  }
  // power-cycle@T: the static nodes have no RAM worth the name; both restart as node-restart.
  if (!power_cycle_done_ && t >= faults_.power_cycle_at_s) {
    power_cycle_done_ = true;
    for (std::size_t target = 0; target < 2; ++target) {
      static_boot_us_[target] = now_us;
      static_restart_until_us_[target] = now_us + kStaticRebootUs;
      ++counters_.restarts;
    }
  }
  for (int k = 0; k < params_.esc_count; ++k) {
    const auto kk = static_cast<std::size_t>(k);
    const bool rebooting = now_us < static_restart_until_us_[1];
    if (rebooting) {
      // A rebooting ESC forgets its command: it needs a new one after the reboot.
      commanded_[kk] = 0;
      timed_out_[kk] = true;
    }
    if (rebooting || t >= faults_.esc_refuse_at_s[params_.esc_indices[kk]]) {
      if (applied_[kk] != 0) ++counters_.refused_commands;
      applied_[kk] = 0;
    }
  }
}

void EmulatedRigNodes::send(std::uint8_t source, const dronecan::DataType& type,
                            std::uint8_t priority, std::span<const std::uint8_t> payload,
                            std::uint64_t now_us) {
  dronecan::Transmitter* tx = &imu_tx_;
  for (auto& t : esc_tx_) {
    if (t.source_node() == source) tx = &t;
  }
  if (foreign_tx_ && foreign_tx_->source_node() == source) tx = &*foreign_tx_;
  auto& frames = tx_frames_;
  const auto split = tx->send(type, priority, payload, now_us, frames);
  if (split.status != dronecan::SplitStatus::kOk) {
    ++counters_.tx_failures;
    return;
  }
  emit(frames, split.frames);
}

void EmulatedRigNodes::emit(std::span<can::CanFrame> frames, std::size_t count) {
  const dronecan::SplitResult split{dronecan::SplitStatus::kOk, count};
  if (split.frames > 1 && faults_.bad_crc_probability > 0.0 &&
      uniform_(rng_) < faults_.bad_crc_probability) {
    frames[0].data[0] ^= 0x5A;  // the CRC's low byte
    ++counters_.injected_bad_crc;
  }
  for (std::size_t i = 0; i < split.frames; ++i) {
    if (faults_.drop_probability > 0.0 && uniform_(rng_) < faults_.drop_probability) {
      ++counters_.injected_drops;
      continue;
    }
    if (faults_.bad_dlc_probability > 0.0 && uniform_(rng_) < faults_.bad_dlc_probability) {
      // The frame arrives shorter than sent (0 .. dlc-1 bytes): the tail byte is lost.
      frames[i].dlc = static_cast<std::uint8_t>(
          std::min<double>(uniform_(rng_) * frames[i].dlc, frames[i].dlc - 1.0));
      ++counters_.injected_bad_dlc;
    }
    if (bus_.send(frames[i]) == transport::TxStatus::kOk) {
      ++counters_.frames_sent;
    } else {
      ++counters_.tx_failures;
    }
  }
}

void EmulatedRigNodes::publish_imu(const devices::ImuSample& fresh) {
  const std::uint64_t bus_us = start_us_ + fresh.t_us;
  const double t = session_s(bus_us);
  if (t >= faults_.imu_silence_at_s) return;
  devices::ImuSample sample = fresh;
  if (t >= faults_.imu_stuck_at_s) {
    if (!stuck_captured_) {
      stuck_sample_ = fresh;
      stuck_captured_ = true;
    }
    sample = stuck_sample_;
  }
  if (t >= faults_.imu_nan_at_s) {
    sample.rate_rad_s.fill(std::numeric_limits<double>::quiet_NaN());
    sample.rate_integral_rad.fill(std::numeric_limits<double>::quiet_NaN());
  }
  if (options_.profile != NodeProfile::kStatic) {
    fw_publish_imu(sample, bus_us);
    publish_foreign(sample, bus_us);
    return;
  }
  if (bus_us < static_restart_until_us_[0]) return;
  const Encoded imu(raw_imu(reading_of(sample), bus_us));
  send(params_.imu_node_id, with_id(dronecan::RawImu::kType, params_.ids.raw_imu),
       params_.priority_raw_imu, imu.payload(), bus_us);
  ++counters_.raw_imu;
  publish_foreign(sample, bus_us);
}

void EmulatedRigNodes::publish_foreign(const devices::ImuSample& sample, std::uint64_t bus_us) {
  if (!foreign_tx_ || session_s(bus_us) < faults_.foreign_flood_at_s) return;
  const std::uint64_t before = counters_.frames_sent;
  const std::uint8_t node = foreign_tx_->source_node();
  // What would hurt if it were not ignored: NaN rates, a tilted accelerometer, a stopped ESC.
  ImuReading reading;
  reading.interval_s = sample.integration_interval_s;
  reading.rate_latest.fill(std::numeric_limits<double>::quiet_NaN());
  reading.rate_integral.fill(std::numeric_limits<double>::quiet_NaN());
  reading.accel_latest = {0.0, 9.81, 0.0};
  send(node, with_id(dronecan::RawImu::kType, params_.ids.raw_imu), params_.priority_raw_imu,
       Encoded(raw_imu(reading, bus_us)).payload(), bus_us);
  dronecan::EscStatus esc;
  esc.esc_index = params_.esc_count > 0 ? params_.esc_indices[0] : std::uint8_t{0};
  esc.error_count = 999;
  send(node, with_id(dronecan::EscStatus::kType, params_.ids.esc_status),
       params_.priority_esc_status, Encoded(esc).payload(), bus_us);
  dronecan::NodeStatus status;
  status.health = dronecan::NodeStatus::kHealthCritical;
  send(node, with_id(dronecan::NodeStatus::kType, params_.ids.node_status),
       params_.priority_node_status, Encoded(status).payload(), bus_us);
  counters_.foreign_frames += counters_.frames_sent - before;
}

void EmulatedRigNodes::babble(std::uint64_t now_us) {
  const double t = session_s(now_us);
  if (t < faults_.babble_at_s || t >= faults_.babble_until_s) return;
  // Node 125, top priority, an unregistered data type: single frames until the bus refuses.
  can::CanFrame f;
  f.id = dronecan::make_message_can_id(0, 1, 125);
  f.dlc = 8;
  for (int i = 0; i < 256; ++i) {
    f.data[7] = static_cast<std::uint8_t>(0xC0U | (babble_tid_ & 0x1FU));
    f.timestamp_us = now_us;
    if (bus_.send(f) != transport::TxStatus::kOk) break;
    ++babble_tid_;
    ++counters_.babble_frames;
  }
}

void EmulatedRigNodes::publish_periodic(std::uint64_t now_us) {
  const double t = session_s(now_us);
  while (now_us >= next_esc_status_us_) {
    for (int k = 0; k < params_.esc_count; ++k) {
      const auto kk = static_cast<std::size_t>(k);
      if (t >= faults_.esc_silence_at_s[params_.esc_indices[kk]]) continue;
      if (now_us < static_restart_until_us_[1]) continue;
      const Encoded msg(esc_status(rig_, k, params_.esc_indices[kk]));
      send(params_.esc_node_ids[kk], with_id(dronecan::EscStatus::kType, params_.ids.esc_status),
           params_.priority_esc_status, msg.payload(), now_us);
      ++counters_.esc_status;
    }
    next_esc_status_us_ += period_us(params_.esc_status_hz);
  }
  while (now_us >= next_node_status_us_) {
    const auto type = with_id(dronecan::NodeStatus::kType, params_.ids.node_status);
    // [0] the IMU node, [1] the ESC nodes: each with its own uptime (restarts) and health.
    std::array<std::array<std::uint8_t, dronecan::NodeStatus::kMaxEncodedSize>, 2> buffers{};
    std::array<std::span<const std::uint8_t>, 2> payloads;
    for (std::size_t target = 0; target < 2; ++target) {
      dronecan::NodeStatus msg;
      msg.uptime_sec = static_cast<std::uint32_t>(t - session_s(static_boot_us_[target]));
      if (t >= faults_.node_health_at_s[target]) msg.health = faults_.node_health_level[target];
      const auto size = dronecan::encode(msg, buffers[target]);
      payloads[target] = std::span<const std::uint8_t>(buffers[target].data(), size.value_or(0));
    }
    if (t < faults_.imu_silence_at_s && now_us >= static_restart_until_us_[0]) {
      send(params_.imu_node_id, type, params_.priority_node_status, payloads[0], now_us);
      ++counters_.node_status;
    }
    for (int k = 0; k < params_.esc_count; ++k) {
      const auto kk = static_cast<std::size_t>(k);
      if (t >= faults_.esc_silence_at_s[params_.esc_indices[kk]]) continue;
      if (now_us < static_restart_until_us_[1]) continue;
      send(params_.esc_node_ids[kk], type, params_.priority_node_status, payloads[1], now_us);
      ++counters_.node_status;
    }
    next_node_status_us_ += period_us(params_.node_status_hz);
  }
}

void EmulatedRigNodes::step(std::uint64_t now_us) {
  const bool firmware = options_.profile != NodeProfile::kStatic;
  if (firmware) {
    fw_take(now_us);
    fw_update(now_us);
  } else {
    take_commands(now_us);
    apply_timeouts(now_us);
  }
  const std::uint64_t rig_us = now_us > start_us_ ? now_us - start_us_ : 0;
  rig_.advance_to(rig_us, [&](const devices::ImuSample& sample) {
    publish_imu(sample);
    if (truth_ != nullptr) {
      TruthRow row;
      const auto& s = rig_.state();
      const auto torques = rig_.torques();
      row.t_s = static_cast<double>(sample.t_us) * 1e-6;
      row.monotonic_us = start_us_ + sample.t_us;
      row.angle_rad = s.angle_rad;
      row.rate_rad_s = s.rate_rad_s;
      row.motor_torque_nm = torques.motor_nm;
      row.disturbance_nm = torques.disturbance_nm;
      row.thrust_n = s.thrust_n;
      row.esc_raw = applied_;
      row.held = s.held;
      truth_->on_truth(row);
    }
  });
  if (firmware) {
    fw_periodic(now_us);
  } else {
    publish_periodic(now_us);
  }
  babble(now_us);
}

}  // namespace axisbench::emulator
