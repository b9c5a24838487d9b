#pragma once
// The emulated rig on the bus: the IMU node and the ESC nodes, so that the bench sees the
// same DroneCAN traffic as from the real rig. Three profiles (emulator.profile):
//  - static: the bench's own assumptions, no firmware's: configured node IDs, one node per
//    ESC that spins on any RawCommand (negative values clamped, can.esc_command_timeout_s
//    watchdog) and publishes Status at can.esc_status_hz, RawIMU with its timestamp and
//    latest rate, NodeStatus at can.node_status_hz from every node.
//  - ap_periph: ArduPilot AP_Periph firmware: an IMU board and ONE ESC board driving every motor
//    (output n from RawCommand index OUTn_FUNCTION - 33), both asking for a node ID (CAN_NODE
//    0), outputs off until SafetyState says SAFETY_OFF, ESC_CMD_TIMO, esc.Status only with ESC
//    telemetry, RawIMU with timestamp 0 and rate_gyro_latest 0.
//  - am32: AM32 firmware: one ESC node per motor (ESC_INDEX), REQUIRE_ARMING (ArmingStatus
//    FULLY_ARMED), the self-arming after 1 s of zero input (REQUIRE_ZERO_THROTTLE), TELEM_RATE,
//    250 ms timeout; the IMU node as in ap_periph.
// The firmware profiles answer GetNodeInfo, param.GetSet, param.ExecuteOpcode and RestartNode
// as their firmware does. Every behaviour and the file it comes from: docs/emulator.md.
// Bus-side faults (silence, stuck IMU, drops, bad CRCs, shortened DLCs, a foreign node's flood,
// a babbling node, restarts, health, an ESC that disarms itself) are injected here.

#include <array>
#include <cstdint>
#include <map>
#include <optional>
#include <random>
#include <span>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "axisbench/dronecan/allocation.hpp"
#include "axisbench/dronecan/protocol.hpp"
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

/// How the emulated nodes behave (emulator.profile).
enum class NodeProfile : std::uint8_t { kStatic, kApPeriph, kAm32 };
const char* to_string(NodeProfile profile) noexcept;
/// "static", "ap_periph" or "am32"; nullopt for anything else.
std::optional<NodeProfile> parse_node_profile(std::string_view text) noexcept;

// Role bytes of the emulated nodes' unique IDs. A contract with the bench's config and its node
// registry: keep them exactly.
inline constexpr std::uint8_t kRoleApPeriphImu = 0x01;  ///< the IMU board (both profiles)
inline constexpr std::uint8_t kRoleApPeriphEsc = 0x02;  ///< the AP_Periph ESC board
inline constexpr std::uint8_t kRoleAm32EscBase = 0x10;  ///< + k: the AM32 ESC of motor k

/// The fixed unique ID of an emulated node: the ASCII bytes "AXBEMU", the role byte, then 9
/// zero bytes (16 in all). The same after every restart and in every run.
dronecan::UniqueId emulated_unique_id(std::uint8_t role) noexcept;

/// The emulated nodes' saved parameters (their "flash"), by unique ID and parameter name: what
/// ExecuteOpcode save (AM32) or a GetSet (AP_Periph saves on set) stored, and what a restart
/// loads. Lives as long as the emulator (the built-in target keeps one for its life); with a
/// path, also in that file (`plant-emulator --state FILE`), rewritten on every change.
/// File format: one `<32 hex digits of the unique ID> <NAME> <integer>` per line; '#' lines
/// and blank lines are comments.
///
/// Besides the flash, each firmware board keeps its power record here (EmulatorOptions::
/// keep_powered): names beginning with a lowercase letter, which no firmware parameter has
/// (both firmwares' names are upper case):
///   `power.node_id`       the node ID it runs with (0: still without one)
///   `power.boot_unix_ms`  the Unix time (ms) of its last boot
///   `ram.<NAME>`          the value of parameter NAME in its RAM (AM32 sets live in RAM until
///                         ExecuteOpcode save)
/// A board writes its record whenever one of these changes (boot, allocation, a RAM value).
class NodeParamStore {
 public:
  /// Prefixes of the power-record names (reserved: lower case).
  static constexpr std::string_view kPowerPrefix = "power.";
  static constexpr std::string_view kRamPrefix = "ram.";

  NodeParamStore() = default;
  /// Reads `path` when it exists (a missing file is an empty store, created on the first
  /// save). Throws std::runtime_error naming the file and line on a malformed line.
  explicit NodeParamStore(std::string path);

  std::optional<std::int64_t> get(const dronecan::UniqueId& node, std::string_view name) const;
  /// Stores one value (and rewrites the file, if any). Throws std::runtime_error naming the
  /// file when it cannot be written.
  void set(const dronecan::UniqueId& node, std::string_view name, std::int64_t value);
  /// Stores several values of one node with one rewrite of the file (values equal to the
  /// stored ones cost no write). Throws as set().
  void set_all(const dronecan::UniqueId& node,
               std::span<const std::pair<std::string, std::int64_t>> values);
  /// Removes every saved firmware parameter of `node` (the names not reserved above), as a
  /// firmware's storage erase does; its power record stays. Rewrites the file; throws as set().
  void erase_parameters(const dronecan::UniqueId& node);
  /// True when `name` is a reserved power-record name (begins with a lowercase letter).
  static bool is_power_record(std::string_view name) noexcept;
  const std::string& path() const noexcept { return path_; }
  std::size_t size() const noexcept { return values_.size(); }

 private:
  void write() const;
  std::map<std::string, std::int64_t> values_;  ///< key: "<hex uid> <NAME>"
  std::string path_;
};

struct EmulatorOptions {
  NodeProfile profile = NodeProfile::kStatic;
  /// The ESC board has ESC telemetry (AP_Periph sends esc.Status only then). AM32 always
  /// measures its own; its rate is TELEM_RATE.
  bool esc_telemetry = true;
  /// Saved parameters; null: the nodes keep their own store for their life.
  NodeParamStore* store = nullptr;
  /// The boards stay powered between emulators (one per `axisbench` command): a firmware board
  /// with a power record in `store` is restored as running (its node ID, uptime, RAM
  /// parameters, mode, 1 Hz phase; safety on, outputs 0, ESCs not armed) instead of booting.
  /// A board boots only without a record, on RestartNode, node-restart or power-cycle@T.
  /// false: every board boots at `start_us` (a new process is a power-on).
  bool keep_powered = false;
  /// The Unix time in us at `start_us`, given by the caller (the emulator reads no clock): a
  /// restored board's uptime is this minus its recorded boot time; boot times are recorded
  /// from it. 0 with keep_powered: a restored board's uptime starts at 0.
  std::uint64_t wall_clock_us = 0;
};

/// What an emulated firmware node is, for logs and tests.
struct EmulatedNodeInfo {
  std::uint8_t role = 0;  ///< kRole* (for am32 ESCs kRoleAm32EscBase + motor)
  dronecan::UniqueId unique_id{};
  std::string name;          ///< as GetNodeInfo reports it
  std::uint8_t node_id = 0;  ///< 0 while it has none
  std::uint32_t restarts = 0;
  bool restored = false;  ///< kept powered from an earlier emulator (keep_powered), not booted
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
  // Firmware profiles.
  std::uint64_t allocation_requests = 0;  ///< anonymous Allocation requests sent
  std::uint64_t service_requests = 0;     ///< requests addressed to an emulated node
  std::uint64_t service_responses = 0;    ///< responses sent
  std::uint64_t restarts = 0;  ///< node restarts (RestartNode, node-restart, power-cycle)
  std::uint64_t restored = 0;  ///< boards restored as powered (keep_powered)
  /// AP_Periph: GetNodeInfo responses sent to Allocation messages (the data type ID quirk)
  std::uint64_t allocation_quirk_responses = 0;
  std::uint64_t refused_commands = 0;  ///< steps with a non-zero command held at zero
};

class EmulatedRigNodes {
 public:
  /// `rig` and `bus` must outlive the nodes. `start_us` is the bus time of session time 0.
  /// With options.profile kStatic the nodes are the static profile above.
  /// The firmware profiles use params.bench_node_id, ids, esc_count, esc_indices (the rig comes
  /// commissioned: OUTn_FUNCTION / ESC_INDEX set to them) and imu_rate_hz; the node IDs are
  /// allocated, the rates, priorities and timeouts are the firmware's. Throws
  /// std::invalid_argument for a bad `options.store` file.
  EmulatedRigNodes(EmulatedRig& rig, const rigbus::RigBusParams& params, transport::Transport& bus,
                   const BusFaults& faults, std::uint64_t seed, std::uint64_t start_us,
                   const EmulatorOptions& options = {});
  ~EmulatedRigNodes();

  /// Takes the commands that arrived, runs the rig up to bus time `now_us` and publishes what is
  /// due on the way.
  void step(std::uint64_t now_us);

  void set_truth_sink(TruthSink* sink) { truth_ = sink; }
  const RigNodesCounters& counters() const { return counters_; }
  /// What the nodes' receiver counted (the firmware profiles have their own receiver).
  const dronecan::RxCounters& rx_counters() const {
    return fw_rx_ ? fw_rx_->counters() : reassembler_.counters();
  }
  /// The raw command each motor's ESC is applying now.
  const std::array<std::int16_t, devices::kMaxMotors>& applied_raw() const { return applied_; }
  NodeProfile profile() const { return options_.profile; }
  /// The firmware nodes (empty for the static profile).
  std::vector<EmulatedNodeInfo> nodes() const;

  // A firmware node's state and parameters: defined in src/firmware_node.hpp, for the
  // implementation only.
  struct FwParam;
  struct FwNode;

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
  void emit(std::span<can::CanFrame> frames, std::size_t count);
  void static_restarts_and_refusals(std::uint64_t now_us);

  // Firmware profiles (rig_nodes_firmware.cpp).
  void fw_setup(std::uint64_t seed);
  void fw_boot(FwNode& node, std::uint64_t now_us);
  void fw_take(std::uint64_t now_us);
  void fw_on_service(FwNode& node, const dronecan::RxTransfer& t, std::uint64_t now_us);
  void fw_on_raw_command(const dronecan::RawCommand& msg, std::uint64_t now_us);
  void fw_update(std::uint64_t now_us);
  void fw_periodic(std::uint64_t now_us);
  void fw_publish_imu(const devices::ImuSample& sample, std::uint64_t bus_us);
  void fw_send(FwNode& node, const dronecan::DataType& type, std::uint8_t priority,
               std::span<const std::uint8_t> payload, std::uint64_t now_us);
  void fw_respond(FwNode& node, const dronecan::RxTransfer& request, const dronecan::DataType& type,
                  std::span<const std::uint8_t> payload, std::uint64_t now_us);
  void fw_status(FwNode& node, std::uint64_t now_us);
  void fw_esc_status(FwNode& node, int motor, std::uint8_t esc_index, std::uint64_t now_us);
  dronecan::NodeStatus fw_node_status(const FwNode& node, std::uint64_t now_us) const;
  void fw_save(FwNode& node);
  void fw_erase(FwNode& node);
  // Power records (keep_powered): written on every change, read once at construction.
  void fw_write_power(const FwNode& node, std::uint64_t now_us);
  bool fw_restore(FwNode& node);
  void fw_restart(FwNode& node, std::uint64_t now_us);
  void fw_allocation_quirk(const dronecan::RxTransfer& t, std::uint64_t now_us);

  EmulatedRig& rig_;
  rigbus::RigBusParams params_;
  transport::Transport& bus_;
  BusFaults faults_;
  std::uint64_t start_us_;
  std::array<dronecan::DataType, 4> types_;
  dronecan::Reassembler reassembler_;
  // Kept between calls: on the stack they would be cleared on every receive and send.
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

  EmulatorOptions options_;
  NodeParamStore own_store_;
  NodeParamStore* store_ = nullptr;
  std::vector<FwNode> fw_nodes_;
  std::optional<dronecan::Reassembler> fw_rx_;
  std::array<can::CanFrame, 64> fw_tx_frames_{};
  std::array<std::uint64_t, 2> static_restart_until_us_{};  ///< node-restart, static profile
  std::array<std::uint64_t, 2> static_boot_us_{};
  std::array<bool, 2> restart_done_{};
  bool power_cycle_done_ = false;
};

}  // namespace axisbench::emulator
