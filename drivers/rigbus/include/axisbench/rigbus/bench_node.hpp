#pragma once
// The bench's DroneCAN node: per control step it takes what arrived (RawIMU into the IMU link,
// ESC Status into per-ESC telemetry, NodeStatus into node liveness) and sends the RawCommand.
// Frames from node IDs not in the configuration are counted and ignored. Every frame in and out
// can be copied to a tap (the can.log recorder). No heap after construction.

#include <array>
#include <cstdint>

#include "axisbench/devices/imu_link.hpp"
#include "axisbench/dronecan/reassembly.hpp"
#include "axisbench/rigbus/rate_meter.hpp"
#include "axisbench/rigbus/rig_bus_params.hpp"
#include "axisbench/transport/transport.hpp"

namespace axisbench::rigbus {

/// Receives a copy of every frame the node sends or receives.
class FrameTap {
 public:
  virtual ~FrameTap() = default;
  virtual void on_frame(const can::CanFrame& frame, bool transmitted) = 0;
};

struct EscTelemetry {
  float voltage = 0, current = 0, temperature_k = 0;
  std::int32_t rpm = 0;
  std::uint32_t error_count = 0;
  RateMeter status;
};

struct BenchNodeCounters {
  std::uint64_t raw_imu = 0;
  std::uint64_t esc_status = 0;
  std::uint64_t node_status = 0;
  std::uint64_t decode_errors = 0;  ///< complete transfers whose payload did not decode
  std::uint64_t unexpected_esc_index =
      0;  ///< Status for an index not configured, or from the wrong node
  std::uint64_t commands_sent = 0;
  std::uint64_t command_tx_failures = 0;  ///< RawCommand transfers with a frame not sent
  std::uint64_t frames_sent = 0;
};

class BenchNode {
 public:
  /// `imu` receives every RawIMU sample; both references must outlive the node.
  BenchNode(const RigBusParams& params, transport::Transport& bus, devices::ImuLink& imu);

  /// Takes every frame waiting on the bus. `now_us` is the loop's monotonic time (used for
  /// reassembly timeouts). Returns the number of frames taken.
  std::size_t poll(std::uint64_t now_us);

  /// Sends one RawCommand with `raw[k]` at motor k's ESC index (others zero). Returns the first
  /// failure, or kOk.
  transport::TxStatus send_command(const std::array<std::int16_t, devices::kMaxMotors>& raw,
                                   std::uint64_t now_us);
  /// Sends zero to every ESC (abort path).
  transport::TxStatus send_zero(std::uint64_t now_us) { return send_command({}, now_us); }
  /// Publishes this node's NodeStatus.
  transport::TxStatus send_node_status(std::uint64_t now_us, std::uint8_t health,
                                       std::uint8_t mode);
  /// Publishes uavcan.equipment.safety.ArmingStatus and ardupilot.indication.SafetyState:
  /// FULLY_ARMED and SAFETY_OFF when `armed`, else DISARMED and SAFETY_ON. Real ESC firmware
  /// holds its output at zero until it hears them armed (AM32 REQUIRE_ARMING waits for
  /// FULLY_ARMED; AP_Periph's ESC outputs wait for SAFETY_OFF). Returns the first failure.
  transport::TxStatus send_arming_state(std::uint64_t now_us, bool armed);

  void set_tap(FrameTap* tap) { tap_ = tap; }

  const EscTelemetry& esc(int motor) const { return escs_[static_cast<std::size_t>(motor)]; }
  const RateMeter& imu_rate() const { return imu_rate_; }
  /// Last NodeStatus seen from the IMU node and from motor k's ESC node.
  const RateMeter& imu_node_status() const { return imu_node_; }
  const RateMeter& esc_node_status(int motor) const {
    return esc_nodes_[static_cast<std::size_t>(motor)];
  }
  const dronecan::RxCounters& rx_counters() const { return reassembler_.counters(); }
  const BenchNodeCounters& counters() const { return counters_; }
  const RigBusParams& params() const { return params_; }
  transport::Transport& bus() { return bus_; }
  const transport::Transport& bus() const { return bus_; }
  /// Consecutive RawIMU messages with exactly the same gyro and accelerometer values as the one
  /// before: a live sensor's noise never repeats, a stuck one does.
  std::uint64_t imu_identical_run() const { return imu_identical_run_; }
  /// Time of the last RawIMU's first frame (monotonic us), 0 before any.
  std::uint64_t last_imu_frame_us() const { return imu_rate_.last_us(); }

 private:
  void handle(const dronecan::RxTransfer& transfer);
  transport::TxStatus send(const dronecan::DataType& type, std::uint8_t priority,
                           std::span<const std::uint8_t> payload, std::uint64_t now_us);

  RigBusParams params_;
  transport::Transport& bus_;
  devices::ImuLink& imu_;
  std::array<dronecan::DataType, 4> types_;
  dronecan::Reassembler reassembler_;
  dronecan::Transmitter transmitter_;
  // Frame buffers kept between calls: built on the stack they were cleared on every poll and
  // send, the largest cost of the in-process bus in a simulation.
  std::array<can::CanFrame, 64> rx_frames_{};
  std::array<can::CanFrame, 24> tx_frames_{};
  std::array<EscTelemetry, devices::kMaxMotors> escs_{};
  std::array<RateMeter, devices::kMaxMotors> esc_nodes_{};
  RateMeter imu_rate_, imu_node_;
  std::uint32_t lost_imu_transfers(const dronecan::RxTransfer& t) const;

  BenchNodeCounters counters_;
  FrameTap* tap_ = nullptr;
  dronecan::RawImu last_imu_{};
  std::uint8_t last_imu_transfer_id_ = 0;
  std::uint64_t last_imu_receive_us_ = 0;
  std::uint64_t imu_identical_run_ = 0;
  std::uint32_t uptime_start_s_ = 0;
  bool uptime_set_ = false;
};

/// The IMU sample a RawIMU message carries, stamped with its receive time.
devices::ImuSample to_imu_sample(const dronecan::RawImu& msg, std::uint64_t receive_us);

}  // namespace axisbench::rigbus
