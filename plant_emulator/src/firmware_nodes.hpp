#pragma once
// The firmware profiles' nodes (ap_periph, am32): boards that behave as their firmware does.
// Private to plant_emulator/src.

#include <array>
#include <cstdint>
#include <span>
#include <vector>

#include "axisbench/dronecan/protocol.hpp"
#include "axisbench/dronecan/reassembly.hpp"
#include "firmware_node.hpp"
#include "node_set.hpp"

namespace axisbench::emulator {

class FirmwareNodes : public NodeSet {
 public:
  /// Builds the profile's boards and boots them at context.start_us (or restores them:
  /// options.keep_powered). Throws as EmulatedRigNodes.
  FirmwareNodes(NodeContext& context, const EmulatorOptions& options, std::uint64_t seed);

  void take(std::uint64_t now_us) override;
  void update(std::uint64_t now_us) override;
  bool publish_imu(const devices::ImuSample& sample, std::uint64_t bus_us) override;
  void publish_periodic(std::uint64_t now_us) override;
  const dronecan::RxCounters& rx_counters() const override { return rx_.counters(); }
  std::vector<EmulatedNodeInfo> nodes() const override;

 private:
  void setup(std::uint64_t seed);
  void boot(FirmwareNode& node, std::uint64_t now_us);
  void restart(FirmwareNode& node, std::uint64_t now_us);
  // Power records (keep_powered): written on every change, read once at construction.
  void write_power(const FirmwareNode& node, std::uint64_t now_us);
  bool restore(FirmwareNode& node);
  void save(FirmwareNode& node);
  void erase(FirmwareNode& node);

  void on_transfer(const dronecan::RxTransfer& t, std::uint64_t now_us);
  /// Decodes `t` into `msg`; a decode error is counted.
  template <class Msg>
  bool decoded(const dronecan::RxTransfer& t, Msg& msg);
  void on_allocation(const dronecan::Allocation& msg, std::uint8_t source, std::uint64_t now_us);
  void on_arming_status(const dronecan::ArmingStatus& msg);
  void on_safety_state(const dronecan::SafetyState& msg);
  void on_raw_command(const dronecan::RawCommand& msg, std::uint64_t now_us);
  void on_service(FirmwareNode& node, const dronecan::RxTransfer& t, std::uint64_t now_us);
  void allocation_quirk(const dronecan::RxTransfer& t, std::uint64_t now_us);

  dronecan::NodeStatus node_status(const FirmwareNode& node, std::uint64_t now_us) const;
  void send_node_status(FirmwareNode& node, std::uint64_t now_us);
  void send_esc_status(FirmwareNode& node, int motor, std::uint8_t esc_index, std::uint64_t now_us);
  void send(FirmwareNode& node, const dronecan::DataType& type, std::uint8_t priority,
            std::span<const std::uint8_t> payload, std::uint64_t now_us);
  void respond(FirmwareNode& node, const dronecan::RxTransfer& request,
               const dronecan::DataType& type, std::span<const std::uint8_t> payload,
               std::uint64_t now_us);

  NodeContext& ctx_;
  EmulatorOptions options_;
  NodeParamStore own_store_;
  NodeParamStore* store_ = nullptr;
  std::vector<FirmwareNode> nodes_;  ///< the IMU board first, then the ESC node(s)
  dronecan::Reassembler rx_;
  std::array<bool, 2> restart_done_{};  ///< node-restart: [0] the IMU board, [1] the ESCs
  bool power_cycle_done_ = false;
};

}  // namespace axisbench::emulator
