#pragma once
// The bench's DroneCAN node: per control step it takes what arrived (RawIMU into the IMU link,
// ESC Status into per-ESC telemetry, NodeStatus into node liveness) and sends the RawCommand.
// RawIMU and ESC Status from node IDs not in the configuration are counted and ignored.
//
// It is also a full node for the rest of the bus: the dynamic node-ID allocator on
// anonymous Allocation frames (answers broadcast from the bench's ID), a registry of every
// node seen (NodeDirectory), GetNodeInfo answered about itself and asked once of every node,
// and bad input (a unique ID changing mid-exchange, a response from the wrong node, a service
// frame of an unknown type or for another node, a node claiming the bench's ID) counted,
// dropped, and queued as NodeEvents for the log.
//
// Roles bound by unique ID follow their boards (RoleMap): params() holds each role's node ID
// as it is now, which is the configured (preferred) one until a board that reports a role's
// unique ID is found at another ID.
//
// Every frame in and out can be copied to a tap (the can.log recorder). No heap after
// construction.

#include <array>
#include <bitset>
#include <cstdint>

#include "axisbench/devices/imu_link.hpp"
#include "axisbench/dronecan/allocation.hpp"
#include "axisbench/dronecan/reassembly.hpp"
#include "axisbench/dronecan/service_calls.hpp"
#include "axisbench/rigbus/node_directory.hpp"
#include "axisbench/rigbus/rate_meter.hpp"
#include "axisbench/rigbus/rig_bus_params.hpp"
#include "axisbench/rigbus/role_map.hpp"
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
  // The node's other traffic and its bad input.
  std::uint64_t foreign_messages = 0;     ///< RawIMU from a node that is not the IMU
  std::uint64_t allocation_requests = 0;  ///< Anonymous Allocation messages received
  std::uint64_t allocation_held = 0;      ///< Of those, dropped while discovery was running
  std::uint64_t allocation_ignored = 0;   ///< Received while the allocator is off
  std::uint64_t allocation_answers = 0;   ///< Allocation messages broadcast
  std::uint64_t allocations = 0;          ///< Node IDs granted
  std::uint64_t node_info_served = 0;     ///< GetNodeInfo requests answered
  std::uint64_t requests_unserved = 0;    ///< Requests of a known type the bench does not serve
  std::uint64_t own_id_claims = 0;        ///< Frames from the bench's own node ID
  std::uint64_t service_tx_failures = 0;  ///< Requests, responses, Allocations not sent whole
  std::uint64_t restarts_seen = 0;        ///< Other nodes' uptime going back
  /// GetNodeInfo responses that answer an Allocation message: AP_Periph's onTransferReceived()
  /// (Tools/AP_Periph/can.cpp) switches on the data type ID without looking at the transfer
  /// kind, and Allocation's ID 1 is GetNodeInfo's, so an allocated board answers every
  /// single-frame Allocation on the bus with a GetNodeInfo response to its source (0 for an
  /// allocatee's request). Known behaviour: counted here, not reported as bad input.
  std::uint64_t node_info_after_allocation = 0;
  std::uint64_t role_moves = 0;  ///< Times a bound role was put on another node ID
  // The operator's service calls (start_call).
  std::uint64_t calls_started = 0;     ///< Requests sent whole and waited on
  std::uint64_t calls_answered = 0;    ///< Of those, answered in time
  std::uint64_t calls_unanswered = 0;  ///< Of those, timed out
  std::uint64_t calls_not_sent = 0;    ///< Requests refused (one pending, or not sent whole)
};

/// GetNodeInfo requests BenchNode::poll() sends at most: a bus full of new nodes is asked over a
/// few steps rather than in one burst (the tx queue's length is checked against it).
inline constexpr int kInfoRequestsPerPoll = 2;

/// How long the allocator listens after the bench starts before it answers any allocation
/// request: every node already on the bus sends NodeStatus at least once a second (DSDL
/// NodeStatus MAX_BROADCASTING_PERIOD_MS = 1000), so after this each one has been heard and no
/// ID it holds is given out again. On a cold bus no role has an ID before it.
inline constexpr std::uint64_t kListenBeforeAllocatingUs = 1'100'000;

/// Where the operator's service call is (BenchNode::start_call).
enum class CallState : std::uint8_t {
  kIdle,      ///< None started yet.
  kPending,   ///< Sent, waiting for its response.
  kAnswered,  ///< Its response arrived: call_response() holds the payload.
  kTimedOut,  ///< No response before the deadline.
  kNotSent,   ///< The request could not be sent whole (or recorded): nothing to wait for.
};
const char* to_string(CallState state) noexcept;

/// The name the bench gives in its GetNodeInfo response.
inline constexpr std::string_view kBenchNodeName = "org.axisbench.bench";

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

  /// The operator's generic service call (param.GetSet, ExecuteOpcode, RestartNode, ...):
  /// sends a request of `type` with `payload` to `server_node`, and later polls take its
  /// response (matched by service, node and transfer ID) or time it out after `timeout_us`.
  /// One such call at a time, beside the node's own GetNodeInfo discovery. Returns the call's
  /// state right after sending: kPending, or kNotSent (a call still pending, the frames not
  /// all sent, or the call table full). No heap.
  CallState start_call(const dronecan::DataType& type, std::uint8_t server_node,
                       std::span<const std::uint8_t> payload, std::uint64_t now_us,
                       std::uint64_t timeout_us = dronecan::ServiceCallTable::kDefaultTimeoutUs);
  CallState call_state() const { return call_state_; }
  /// The response payload of the last call (empty unless call_state() is kAnswered).
  std::span<const std::uint8_t> call_response() const {
    return call_state_ == CallState::kAnswered
               ? std::span<const std::uint8_t>(call_payload_.data(), call_size_)
               : std::span<const std::uint8_t>();
  }

  /// Where each role is (its board's node ID now, problems). RoleMap::generation() moves when a
  /// role's node ID changed (params() then has the new one).
  const RoleMap& roles() const { return roles_; }
  /// The roles as configured (each role's preferred node ID).
  const RigBusParams& configured() const { return configured_; }
  /// Stops roles from moving (the session holds them from arming on: a board that comes back
  /// elsewhere while armed is a restart, which the monitors abort on).
  void hold_roles(bool held) { roles_held_ = held; }
  /// What the table file should hold: the table as loaded, with every ID this bench's
  /// allocator has given since (an entry of the same unique ID or node ID replaced). A role's
  /// binding enters it only once the allocator has granted it, so that a board this bench
  /// allocated earlier, which kept that ID, is still known as allocated earlier by the next
  /// command. The caller saves it when allocation_record_generation() moved.
  const std::vector<dronecan::AllocationEntry>& allocation_record() const { return granted_; }
  std::uint64_t allocation_record_generation() const { return granted_generation_; }

  /// Every node seen on the bus, and the events to log (drain them off the control loop or
  /// once per step: NodeDirectory::drain_events does not allocate).
  const NodeDirectory& directory() const { return directory_; }
  NodeDirectory& directory() { return directory_; }
  /// The allocator (its table and counters). The caller persists the table when
  /// table_generation() moved.
  const dronecan::AllocationServer& allocator() const { return allocator_; }
  /// Loaded table entries left out of the allocator because their node ID is a static role's
  /// (allocation_start_table()): the session warns about them and keeps them in the file.
  const std::vector<dronecan::AllocationEntry>& set_aside_entries() const { return set_aside_; }
  /// The GetNodeInfo calls the bench made: requests, answered, unanswered, and responses that
  /// matched no call (wrong node, wrong transfer ID, unsolicited).
  const dronecan::ServiceCallCounters& service_calls() const { return calls_.counters(); }
  /// The time the last node became known (GetNodeInfo answered or given up), 0 before any.
  std::uint64_t last_discovery_us() const { return last_discovery_us_; }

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
  void handle(const dronecan::RxTransfer& transfer, std::uint64_t now_us);
  void handle_allocation(const dronecan::RxTransfer& transfer, std::uint64_t now_us);
  void handle_request(const dronecan::RxTransfer& transfer, std::uint64_t now_us);
  void handle_response(const dronecan::RxTransfer& transfer, std::uint64_t now_us);
  // One handler per message the bench takes (handle_message dispatches by data type id).
  void handle_message(const dronecan::RxTransfer& transfer);
  void on_raw_imu(const dronecan::RxTransfer& transfer);
  void on_esc_status(const dronecan::RxTransfer& transfer);
  void on_node_status(const dronecan::RxTransfer& transfer);
  void on_allocation_answer(const dronecan::RxTransfer& transfer);
  void note_rejected(const can::CanFrame& frame, dronecan::RxReject reason);
  void classify_origin(std::uint8_t node_id);
  void record_grant(const dronecan::UniqueId& unique_id, std::uint8_t node_id);
  void follow_roles(std::uint64_t now_us);
  bool answers_allocation(std::uint8_t destination, std::uint8_t transfer_id,
                          std::uint64_t t_us) const;
  void ask_node_info(std::uint64_t now_us);
  transport::TxStatus send(const dronecan::DataType& type, std::uint8_t priority,
                           std::span<const std::uint8_t> payload, std::uint64_t now_us);
  transport::TxStatus send_frames(const dronecan::SplitResult& split);

  RigBusParams configured_;
  RigBusParams params_;  // configured_ with each role's node ID as it is now
  RoleMap roles_;
  bool roles_held_ = false;
  bool roles_dirty_ = false;
  std::uint64_t next_role_check_us_ = 0;
  std::vector<dronecan::AllocationEntry> granted_;  // allocation_record()
  std::uint64_t granted_generation_ = 0;
  /// The allocator heard granting each node ID (another allocator's answers), 0: none.
  std::array<std::uint8_t, 128> granted_by_{};
  // The last Allocation messages on the bus (sent by the bench, source its ID; or an
  // allocatee's, source 0): their source and transfer ID tell AP_Periph's GetNodeInfo answers
  // to them (node_info_after_allocation).
  struct AllocationSeen {
    std::uint8_t source = 0;
    std::uint8_t transfer_id = 0;
    std::uint64_t t_us = 0;
    bool seen = false;
  };
  void note_allocation(std::uint8_t source, std::uint8_t transfer_id, std::uint64_t t_us);
  std::array<AllocationSeen, 8> allocations_seen_{};
  std::size_t allocations_seen_next_ = 0;
  std::bitset<128> static_ids_{};
  std::uint8_t imu_source_ = 0;  // the node of the last RawIMU taken
  transport::Transport& bus_;
  devices::ImuLink& imu_;
  std::array<dronecan::DataType, 17> types_;
  dronecan::Reassembler reassembler_;
  std::vector<dronecan::AllocationEntry> set_aside_;  // before allocator_: filled by its init
  dronecan::AllocationServer allocator_;
  dronecan::ServiceCallTable calls_;
  NodeDirectory directory_;
  std::uint64_t first_poll_us_ = 0;
  bool polled_ = false;
  std::uint64_t last_discovery_us_ = 0;
  dronecan::Transmitter transmitter_;
  // Frame buffers kept between calls: built on the stack they would be cleared on every poll
  // and send, the largest cost of the in-process bus in a simulation.
  std::array<can::CanFrame, 64> rx_frames_{};
  std::array<can::CanFrame, 24> tx_frames_{};  // the bench's largest transfer: its node info
  std::array<EscTelemetry, devices::kMaxMotors> escs_{};
  std::array<RateMeter, devices::kMaxMotors> esc_nodes_{};
  RateMeter imu_rate_, imu_node_;
  std::uint32_t lost_imu_transfers(const dronecan::RxTransfer& t) const;

  BenchNodeCounters counters_;
  FrameTap* tap_ = nullptr;
  CallState call_state_ = CallState::kIdle;
  std::array<std::uint8_t, 384> call_payload_{};  // the largest response: GetSet's 370 bytes
  std::size_t call_size_ = 0;
  dronecan::RawImu last_imu_{};
  std::uint8_t last_imu_transfer_id_ = 0;
  std::uint64_t last_imu_receive_us_ = 0;
  std::uint64_t imu_identical_run_ = 0;
  std::uint32_t uptime_start_s_ = 0;
  // What the last NodeStatus said, repeated in the GetNodeInfo response.
  std::uint32_t last_uptime_s_ = 0;
  std::uint8_t last_health_ = dronecan::NodeStatus::kHealthOk;
  std::uint8_t last_mode_ = dronecan::NodeStatus::kModeInitialization;
  bool uptime_set_ = false;
};

/// The IMU sample a RawIMU message carries, stamped with its receive time and the sender's
/// `timestamp` (0 when the sender leaves it unset).
devices::ImuSample to_imu_sample(const dronecan::RawImu& msg, std::uint64_t receive_us);

}  // namespace axisbench::rigbus
