#include "node_set.hpp"

#include <algorithm>

namespace axisbench::emulator {

NodeBus::NodeBus(transport::Transport& bus, const BusFaults& faults, std::uint64_t seed,
                 RigNodesCounters& counters)
    : bus_(bus), faults_(faults), counters_(counters), rng_(seed ^ 0x9E3779B97F4A7C15ULL) {}

void NodeBus::send(dronecan::Transmitter& tx, const dronecan::DataType& type, std::uint8_t priority,
                   std::span<const std::uint8_t> payload, std::uint64_t now_us) {
  const auto split = tx.send(type, priority, payload, now_us, tx_frames_);
  if (split.status != dronecan::SplitStatus::kOk) {
    ++counters_.tx_failures;
    return;
  }
  emit(tx_frames_, split.frames);
}

void NodeBus::emit(std::span<can::CanFrame> frames, std::size_t count) {
  if (count > 1 && faults_.bad_crc_probability > 0.0 &&
      uniform_(rng_) < faults_.bad_crc_probability) {
    frames[0].data[0] ^= 0x5A;  // the CRC's low byte
    ++counters_.injected_bad_crc;
  }
  for (std::size_t i = 0; i < count; ++i) {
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

NodeContext::NodeContext(EmulatedRig& rig_in, const rigbus::RigBusParams& params_in,
                         transport::Transport& bus_in, const BusFaults& faults_in,
                         std::uint64_t seed, std::uint64_t start_us_in)
    : rig(rig_in),
      params(params_in),
      faults(faults_in),
      start_us(start_us_in),
      bus(bus_in, faults, seed, counters) {
  if (faults.foreign_node_id >= 1 && faults.foreign_node_id <= 127) {
    foreign_tx.emplace(static_cast<std::uint8_t>(faults.foreign_node_id));
  }
}

double NodeContext::session_s(std::uint64_t bus_us) const {
  return bus_us > start_us ? static_cast<double>(bus_us - start_us) * 1e-6 : 0.0;
}

}  // namespace axisbench::emulator
