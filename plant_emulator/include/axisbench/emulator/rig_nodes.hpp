#pragma once
// The emulated rig on the bus: the IMU node and one node per ESC, so that the bench sees the
// same DroneCAN traffic as from the real rig. The ESC nodes consume RawCommand (an ESC that
// hears no command for its timeout stops its motor, as real ESCs do) and publish Status; the IMU
// node publishes RawIMU at the IMU rate; every node publishes NodeStatus. Bus-side faults
// (silence, stuck IMU, drops, bad CRCs, shortened DLCs, a foreign node's flood, a babbling
// node) are injected here.

#include <array>
#include <cstdint>
#include <optional>
#include <random>
#include <vector>

#include "axisbench/dronecan/reassembly.hpp"
#include "axisbench/emulator/emulated_rig.hpp"
#include "axisbench/emulator/fault_spec.hpp"
#include "axisbench/rigbus/rig_bus_params.hpp"
#include "axisbench/transport/transport.hpp"

namespace axisbench::emulator {

/// One row of the emulator's truth log, at every IMU sample.
struct TruthRow {
  double t_s = 0.0;                ///< emulator time since start
  std::uint64_t monotonic_us = 0;  ///< the same instant on the bus clock (start + t_s)
  double angle_rad = 0.0;
  double rate_rad_s = 0.0;
  double motor_torque_nm = 0.0;
  double disturbance_nm = 0.0;
  std::array<double, devices::kMaxMotors> thrust_n{};
  std::array<std::int16_t, devices::kMaxMotors> esc_raw{};
  bool held = true;
};

class TruthSink {
 public:
  virtual ~TruthSink() = default;
  virtual void on_truth(const TruthRow& row) = 0;
};

struct RigNodesCounters {
  std::uint64_t commands = 0;          ///< RawCommand transfers taken
  std::uint64_t command_timeouts = 0;  ///< ESCs that stopped their motor for want of commands
  std::uint64_t raw_imu = 0, esc_status = 0, node_status = 0;  ///< messages published
  std::uint64_t frames_sent = 0;
  std::uint64_t tx_failures = 0;       ///< frames the transport refused
  std::uint64_t injected_drops = 0;    ///< frames not sent by the drop fault
  std::uint64_t injected_bad_crc = 0;  ///< transfers corrupted by the bad-crc fault
  std::uint64_t injected_bad_dlc = 0;  ///< frames sent with a shortened DLC (bad-dlc fault)
  std::uint64_t foreign_frames = 0;    ///< frames sent by the foreign-flood node
  std::uint64_t babble_frames = 0;     ///< frames the babbling node got onto the bus
  std::uint64_t decode_errors = 0;
};

class EmulatedRigNodes {
 public:
  /// `rig` and `bus` must outlive the nodes. `start_us` is the bus time of session time 0.
  EmulatedRigNodes(EmulatedRig& rig, const rigbus::RigBusParams& params, transport::Transport& bus,
                   const BusFaults& faults, std::uint64_t seed, std::uint64_t start_us);

  /// Takes the commands that arrived, runs the rig up to bus time `now_us` and publishes what is
  /// due on the way.
  void step(std::uint64_t now_us);

  void set_truth_sink(TruthSink* sink) { truth_ = sink; }
  const RigNodesCounters& counters() const { return counters_; }
  const dronecan::RxCounters& rx_counters() const { return reassembler_.counters(); }
  /// The raw command each motor's ESC is applying now.
  const std::array<std::int16_t, devices::kMaxMotors>& applied_raw() const { return applied_; }

 private:
  void take_commands(std::uint64_t now_us);
  void apply_timeouts(std::uint64_t now_us);
  void publish_imu(const devices::ImuSample& sample);
  void publish_periodic(std::uint64_t now_us);
  void publish_foreign(const devices::ImuSample& sample, std::uint64_t bus_us);
  void babble(std::uint64_t now_us);
  void send(std::uint8_t source, const dronecan::DataType& type, std::uint8_t priority,
            std::span<const std::uint8_t> payload, std::uint64_t now_us);
  double session_s(std::uint64_t bus_us) const;

  EmulatedRig& rig_;
  rigbus::RigBusParams params_;
  transport::Transport& bus_;
  BusFaults faults_;
  std::uint64_t start_us_;
  std::array<dronecan::DataType, 4> types_;
  dronecan::Reassembler reassembler_;
  // Kept between calls: on the stack they were cleared on every receive and send.
  std::array<can::CanFrame, 64> rx_frames_{};
  std::array<can::CanFrame, 24> tx_frames_{};
  dronecan::Transmitter imu_tx_;
  std::optional<dronecan::Transmitter> foreign_tx_;
  std::uint8_t babble_tid_ = 0;
  std::vector<dronecan::Transmitter> esc_tx_;
  std::array<std::int16_t, devices::kMaxMotors> commanded_{};
  std::array<std::int16_t, devices::kMaxMotors> applied_{};
  std::array<std::uint64_t, devices::kMaxMotors> last_command_us_{};
  std::array<bool, devices::kMaxMotors> timed_out_{};
  std::uint64_t next_esc_status_us_ = 0;
  std::uint64_t next_node_status_us_ = 0;
  devices::ImuSample stuck_sample_{};
  bool stuck_captured_ = false;
  std::mt19937_64 rng_;
  std::uniform_real_distribution<double> uniform_{0.0, 1.0};
  TruthSink* truth_ = nullptr;
  RigNodesCounters counters_;
};

}  // namespace axisbench::emulator
