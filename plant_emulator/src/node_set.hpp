#pragma once
// The emulated rig's nodes behind one interface (NodeSet), one implementation per
// emulator.profile, and what they all share (NodeContext: the rig, the one bus endpoint with its
// injected frame faults, the counters). Private to plant_emulator/src; EmulatedRigNodes
// (rig_nodes.hpp) is the public face.

#include <array>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <optional>
#include <random>
#include <span>
#include <vector>

#include "axisbench/dronecan/transport.hpp"
#include "axisbench/emulator/rig_nodes.hpp"

namespace axisbench::emulator {

/// The emulated nodes' one endpoint on the bus (several nodes behind one transport, as the
/// in-process bus and a SocketCAN socket give them): it receives every frame and sends the
/// nodes' frames with the injected frame faults (drop, bad CRC, short DLC), counting.
class NodeBus {
 public:
  NodeBus(transport::Transport& bus, const BusFaults& faults, std::uint64_t seed,
          RigNodesCounters& counters);

  /// Hands every frame received since the last call to `on_frame(const can::CanFrame&)`.
  template <class OnFrame>
  void receive(OnFrame&& on_frame) {
    for (;;) {
      const std::size_t count = bus_.receive(rx_frames_);
      for (std::size_t i = 0; i < count; ++i) on_frame(rx_frames_[i]);
      if (count < rx_frames_.size()) break;
    }
  }
  /// Splits one message of `tx`'s node into frames and emits them; a refused split counts a
  /// tx failure.
  void send(dronecan::Transmitter& tx, const dronecan::DataType& type, std::uint8_t priority,
            std::span<const std::uint8_t> payload, std::uint64_t now_us);
  /// Sends frames[0, count) through the frame faults; the transport's refusals are counted.
  void emit(std::span<can::CanFrame> frames, std::size_t count);
  /// Room for one transfer's frames (a node splits into it, then emit()s).
  std::span<can::CanFrame> tx_frames() { return tx_frames_; }
  /// The transport itself, for frames no node's transmitter makes (the babbling node).
  transport::Transport& transport() { return bus_; }

 private:
  transport::Transport& bus_;
  const BusFaults& faults_;
  RigNodesCounters& counters_;
  // Members, not locals: a local array would be cleared on every receive and send.
  std::array<can::CanFrame, 64> rx_frames_{};
  std::array<can::CanFrame, 64> tx_frames_{};
  std::mt19937_64 rng_;
  std::uniform_real_distribution<double> uniform_{0.0, 1.0};
};

/// What every profile's nodes share.
struct NodeContext {
  NodeContext(EmulatedRig& rig_in, const rigbus::RigBusParams& params_in,
              transport::Transport& bus_in, const BusFaults& faults_in, std::uint64_t seed,
              std::uint64_t start_us_in);

  /// Session time (s) at bus time `bus_us`; 0 before the start.
  double session_s(std::uint64_t bus_us) const;

  EmulatedRig& rig;
  const rigbus::RigBusParams params;
  const BusFaults faults;
  const std::uint64_t start_us;  ///< bus time of session time 0
  RigNodesCounters counters;
  NodeBus bus;
  /// The raw command each motor's ESC applies now: what the nodes last gave the rig.
  std::array<std::int16_t, devices::kMaxMotors> applied{};
  /// The foreign-flood fault's node (faults.foreign_node_id), when there is one.
  std::optional<dronecan::Transmitter> foreign_tx;
};

/// One profile's nodes on the bus. EmulatedRigNodes::step() calls, in this order: take(),
/// update(), publish_imu() for every IMU sample while the rig advances, publish_periodic().
class NodeSet {
 public:
  virtual ~NodeSet() = default;
  /// Acts on the transfers that arrived by bus time `now_us` (commands, services, allocation).
  virtual void take(std::uint64_t now_us) = 0;
  /// The nodes' own work at `now_us` (timeouts, restarts, allocation requests, arming), then
  /// the rig commanded with what the ESCs apply (NodeContext::applied).
  virtual void update(std::uint64_t now_us) = 0;
  /// The IMU node's share of one IMU sample (the IMU faults applied) at bus time `bus_us`.
  /// false while the IMU node is down (rebooting): nothing paced by it goes out either.
  virtual bool publish_imu(const devices::ImuSample& sample, std::uint64_t bus_us) = 0;
  /// The periodic messages due by `now_us` (NodeStatus, esc.Status, the boards' sensors).
  virtual void publish_periodic(std::uint64_t now_us) = 0;
  /// What the nodes' receiver counted.
  virtual const dronecan::RxCounters& rx_counters() const = 0;
  /// The firmware nodes (none for the static profile).
  virtual std::vector<EmulatedNodeInfo> nodes() const = 0;
};

/// The static profile (static_nodes.cpp).
std::unique_ptr<NodeSet> make_static_nodes(NodeContext& context);
/// The firmware profiles, ap_periph and am32 (firmware_nodes.cpp). Throws as EmulatedRigNodes.
std::unique_ptr<NodeSet> make_firmware_nodes(NodeContext& context, const EmulatorOptions& options,
                                             std::uint64_t seed);

}  // namespace axisbench::emulator
