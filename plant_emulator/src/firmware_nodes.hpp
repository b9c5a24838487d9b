#pragma once
// The firmware profiles' nodes: boards that behave as their firmware does. FirmwareNodes is what
// both profiles share: the node-ID allocation, the services' routing, boots, restarts and power
// records, and the AP_Periph IMU board that both profiles put on the bus (periph_board.cpp has
// the AP_Periph behaviours, of the IMU board and of the ESC board alike). Each profile adds its
// ESCs: ApPeriphNodes (ap_periph_nodes.cpp) one AP_Periph ESC board for every motor, Am32Nodes
// (am32_nodes.cpp) one AM32 ESC per motor. Private to plant_emulator/src.

#include <array>
#include <cstdint>
#include <span>
#include <vector>

#include "axisbench/dronecan/protocol.hpp"
#include "axisbench/dronecan/reassembly.hpp"
#include "firmware_node.hpp"
#include "node_set.hpp"

namespace axisbench::emulator {

inline constexpr std::uint64_t kSecondUs = 1'000'000;
// SRV_Channel::k_motor1: OUTn_FUNCTION 33 is Motor1 = RawCommand index 0 ([periph-rc]
// rcout_esc() sets SRV_Channels::get_motor_function(i) from rc[i]).
inline constexpr std::int64_t kFunctionMotor1 = 33;

/// The next instant, at or after `from_us`, at which a board `uptime_us` into its life at
/// `from_us` reaches a whole multiple of `period_us` of uptime (its periodic task's phase).
std::uint64_t next_phase(std::uint64_t from_us, std::uint64_t uptime_us, std::uint64_t period_us);

/// What a RawCommand or the outputs' logic gives one motor.
struct MotorCommand {
  std::int16_t wanted = 0;  ///< what the firmware was told
  std::int16_t out = 0;     ///< what reaches the motor
};

class FirmwareNodes : public NodeSet {
 public:
  void take(std::uint64_t now_us) override;
  void update(std::uint64_t now_us) override;
  bool publish_imu(const devices::ImuSample& sample, std::uint64_t bus_us) override;
  void publish_periodic(std::uint64_t now_us) override;
  const dronecan::RxCounters& rx_counters() const override { return rx_.counters(); }
  std::vector<EmulatedNodeInfo> nodes() const override;

 protected:
  /// Puts the IMU board first among the nodes; the profile adds its ESCs, then calls start().
  /// Throws as EmulatedRigNodes.
  FirmwareNodes(NodeContext& context, const EmulatorOptions& options);
  /// Boots every node at context.start_us, or restores it (options.keep_powered).
  void start(std::uint64_t seed);

  // The profile's ESCs.
  virtual void on_raw_command(const dronecan::RawCommand& msg, std::uint64_t now_us) = 0;
  virtual void on_arming_status(const dronecan::ArmingStatus&) {}
  virtual void on_safety_state(const dronecan::SafetyState&) {}
  /// The ESCs' own work at `now_us` (command timeouts, arming), before the outputs are taken.
  virtual void update_escs(std::uint64_t now_us) = 0;
  /// What mixer motor `motor` is told and driven with now.
  virtual MotorCommand motor_command(int motor) const = 0;
  /// The periodic messages of ESC node `node` due by `now_us` (session time `t`).
  virtual void publish_esc(FirmwareNode& node, std::uint64_t now_us, double t) = 0;

  // A node's firmware: AP_Periph's here (periph_board.cpp), Am32Nodes overrides for its ESCs.
  /// After a boot loaded RAM from flash: the firmware's checks of what it loaded.
  virtual void load_settings(FirmwareNode& node);
  /// A booted node's mode and periodic deadlines.
  virtual void schedule_boot(FirmwareNode& node, std::uint64_t now_us);
  /// A restored node's mode and periodic deadlines (uptime node.uptime_base_us at start).
  virtual void schedule_restored(FirmwareNode& node);
  /// param.GetSet: stores the request's value in `param`; false: the firmware does not answer.
  virtual bool set_param(FirmwareNode& node, FirmwareParam& param,
                         const dronecan::GetSetRequest& req, std::uint64_t now_us);
  /// param.GetSet: the answer for `param` (value and name at least).
  virtual dronecan::GetSetResponse param_answer(const FirmwareNode& node,
                                                const FirmwareParam& param) const;
  /// Whether a GetSet by `name` may find a parameter (a firmware's name-length limit).
  virtual bool name_searchable(const FirmwareNode& node, std::string_view name) const;
  /// param.ExecuteOpcode: acts on it; the answer's ok.
  virtual bool execute_opcode(FirmwareNode& node, const dronecan::ExecuteOpcodeRequest& req);
  /// RestartNode: answers it (or not) and restarts the node, at once or later.
  virtual void restart_request(FirmwareNode& node, const dronecan::RxTransfer& t,
                               std::uint64_t now_us);
  /// NodeStatus.vendor_specific_status_code as a GetNodeInfo answer reports it now.
  virtual std::uint16_t vendor_status_code(const FirmwareNode& node) const;
  /// The same for a NodeStatus being sent (which may change it for the next).
  virtual std::uint16_t send_vendor_status_code(FirmwareNode& node);

  // AP_Periph behaviours the ESC board shares with the IMU board (periph_board.cpp).
  /// An AP_Periph board of `role` named "org.ardupilot." + `board`, with FORMAT_VERSION and
  /// CAN_NODE.
  static FirmwareNode periph_board(FwRole role, std::uint8_t role_byte, const char* board);
  /// [periph-can] process1HzTasks(): NodeStatus (once allocated and not `silent`) and mode.
  void periph_1hz(FirmwareNode& node, std::uint64_t now_us, bool silent);

  // For the profiles.
  void boot(FirmwareNode& node, std::uint64_t now_us);
  void restart(FirmwareNode& node, std::uint64_t now_us);
  void write_power(const FirmwareNode& node);
  void save(FirmwareNode& node);
  void erase(FirmwareNode& node);
  dronecan::NodeStatus node_status(const FirmwareNode& node, std::uint64_t now_us,
                                   std::uint16_t vendor_code) const;
  void send_node_status(FirmwareNode& node, std::uint64_t now_us);
  void send_esc_status(FirmwareNode& node, int motor, std::uint8_t esc_index, std::uint64_t now_us);
  void send(FirmwareNode& node, const dronecan::DataType& type, std::uint8_t priority,
            std::span<const std::uint8_t> payload, std::uint64_t now_us);
  void respond(FirmwareNode& node, const dronecan::RxTransfer& request,
               const dronecan::DataType& type, std::span<const std::uint8_t> payload,
               std::uint64_t now_us);

  NodeContext& ctx_;
  const rigbus::RigBusParams& params_;
  EmulatorOptions options_;
  std::vector<FirmwareNode> nodes_;  ///< the IMU board first, then the ESC node(s)

 private:
  bool restore(FirmwareNode& node);
  void assign_node_id(FirmwareNode& node, std::int64_t id, std::uint64_t now_us);
  void restarts(std::uint64_t now_us);
  void request_allocations(std::uint64_t now_us);
  void request_allocation(FirmwareNode& node, std::uint64_t now_us);
  void take_outputs(std::uint64_t now_us);

  void on_transfer(const dronecan::RxTransfer& t, std::uint64_t now_us);
  /// Decodes `t` into `msg`; a decode error is counted.
  template <class Msg>
  bool decoded(const dronecan::RxTransfer& t, Msg& msg);
  void on_allocation(const dronecan::Allocation& msg, std::uint8_t source, std::uint64_t now_us);
  void on_service(FirmwareNode& node, const dronecan::RxTransfer& t, std::uint64_t now_us);
  void on_get_set(FirmwareNode& node, const dronecan::RxTransfer& t, std::uint64_t now_us);
  void on_execute_opcode(FirmwareNode& node, const dronecan::RxTransfer& t, std::uint64_t now_us);
  void respond_node_info(FirmwareNode& node, const dronecan::RxTransfer& t, std::uint64_t now_us);

  // The IMU board (periph_board.cpp).
  void publish_imu_board(FirmwareNode& node, std::uint64_t now_us, bool silent);
  void periph_sensors(FirmwareNode& node, std::uint64_t now_us, bool on_bus);
  void allocation_quirk(const dronecan::RxTransfer& t, std::uint64_t now_us);

  NodeParamStore own_store_;
  NodeParamStore* store_ = nullptr;
  dronecan::Reassembler rx_;
  std::array<bool, 2> restart_done_{};  ///< node-restart: [0] the IMU board, [1] the ESCs
  bool power_cycle_done_ = false;
};

/// The ap_periph profile (ap_periph_nodes.cpp) and the am32 profile (am32_nodes.cpp).
std::unique_ptr<NodeSet> make_ap_periph_nodes(NodeContext& context, const EmulatorOptions& options,
                                              std::uint64_t seed);
std::unique_ptr<NodeSet> make_am32_nodes(NodeContext& context, const EmulatorOptions& options,
                                         std::uint64_t seed);

}  // namespace axisbench::emulator
