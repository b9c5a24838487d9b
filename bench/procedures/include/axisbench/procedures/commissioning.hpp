#pragma once
// Commissioning a rig: what `axisbench nodes`, `axisbench param` and
// `axisbench nodes --assign` do, without printing (bench/cli prints the results).
//
// Each procedure opens the bus (the rig on a SocketCAN interface, or the built-in emulator on
// the virtual clock), runs the bench's DroneCAN node with its allocator and the allocation
// table (can.allocation_table, saved when it changed), and talks to the nodes over
// GetNodeInfo, param.GetSet, param.ExecuteOpcode and RestartNode. None of them ever sends
// ArmingStatus, SafetyState or RawCommand: nothing can spin. On a CAN interface each takes
// the interface's lock first (platform/interface_lock.hpp) and refuses (InterfaceBusy) while an
// armed run holds it.

#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "axisbench/config/config.hpp"
#include "axisbench/dronecan/protocol.hpp"
#include "axisbench/session/loop_clock.hpp"
#include "axisbench/session/operator_signals.hpp"
#include "axisbench/session/rig_connection.hpp"

namespace axisbench::bench {

struct CommissioningOptions {
  Config config;
  std::string can_interface;        ///< "": the built-in emulator
  std::vector<std::string> faults;  ///< built-in emulator faults (fault_spec.hpp forms)
  bool real_clock = false;          ///< the built-in emulator on the real clock (--watch)
};

/// Opens the rig a commissioning command talks to, on the command's clock. Each procedure
/// below takes one, open_commissioning_rig unless given another: a test passes its own (e.g.
/// one that wraps that rig to see every frame on its bus).
using RigOpener = std::function<std::unique_ptr<RigConnection>(const CommissioningOptions& options,
                                                               LoopClock& clock)>;

/// The built-in emulator with options.faults (fault_spec.hpp forms; a bad one throws
/// std::invalid_argument) when options.can_interface is "", else the rig on that SocketCAN
/// interface (make_builtin_rig, make_socketcan_rig).
std::unique_ptr<RigConnection> open_commissioning_rig(const CommissioningOptions& options,
                                                      LoopClock& clock);

/// How a procedure ended; the command line maps it to its exit status.
enum class CommissioningStatus : std::uint8_t {
  kOk,
  kBadInput,    ///< an unknown name, a value of the wrong type or out of range, a bad order
  kNodeFailed,  ///< a node did not answer, refused, or kept another value than asked
};

struct PublishedRate {
  std::string type;  ///< the data type's full name, or "id N" for one the bench does not know
  std::uint16_t data_type_id = 0;
  std::uint64_t count = 0;
  double rate_hz = 0.0;
};

struct NodeRow {
  int node_id = 0;
  /// How it got its ID (rigbus::to_string(NodeOrigin)): "static" (a role's configured ID),
  /// "allocated now", "allocated earlier" (this bench's table gives it), "allocated elsewhere"
  /// (not by this bench: its own CAN_NODE or another allocator; "allocated elsewhere (node N)"
  /// when that allocator was heard), "unknown" (its unique ID not known yet).
  std::string origin;
  std::string info;  ///< "known", "unanswered", "pending" (GetNodeInfo)
  std::string name, software_version, hardware_version, unique_id;  ///< "" when unknown
  std::string health, mode;
  std::uint32_t uptime_s = 0;
  std::vector<PublishedRate> publishes;
  std::string role;  ///< "IMU", "ESC 0", "ESC 0, 1" (rigbus::role_label), or "not in the config"
};

struct NodesResult {
  double listened_s = 0.0;
  std::vector<NodeRow> nodes;  ///< by node ID, the bench itself left out
  std::vector<std::string> notes;
  nlohmann::json counters;  ///< the bench node's allocation and service counters
};

/// The "nodes" document of `axisbench nodes --json`.
nlohmann::json nodes_json(const NodesResult& result);

/// Listens `listen_s` seconds (allocating IDs as asked) and returns every node heard.
NodesResult list_nodes(const CommissioningOptions& options, double listen_s,
                       const RigOpener& open_rig = open_commissioning_rig);

/// `--watch`: as list_nodes, calling `on_refresh` every `refresh_s` with everything heard so
/// far, until `signals` asks to stop (SIGINT) or `max_s` (0: no limit) has passed.
void watch_nodes(const CommissioningOptions& options, double refresh_s, double max_s,
                 const OperatorSignals& signals,
                 const std::function<void(const NodesResult&)>& on_refresh,
                 const RigOpener& open_rig = open_commissioning_rig);

enum class ParamAction : std::uint8_t { kList, kGet, kSet, kSave, kErase, kRestart };

struct ParamRequest {
  int node_id = 0;
  ParamAction action = ParamAction::kList;
  std::string name;   ///< get, set
  std::string value;  ///< set: parsed in the parameter's DroneCAN type as the node reports it
  /// set: ExecuteOpcode save after a set that took (AM32 keeps a set in RAM until then).
  bool save = false;
  /// set: allowed to set a parameter that erases the node's storage (FORMAT_VERSION).
  bool force = false;
};

/// Whether setting parameter `name` makes the firmware erase its storage: AP_Periph's
/// load_parameters() (Tools/AP_Periph/AP_Periph.cpp) erases every parameter at boot when the
/// stored FORMAT_VERSION is not the firmware's.
bool erases_storage(std::string_view name) noexcept;

/// One parameter as the node reported it.
struct ParamEntry {
  int index = -1;  ///< list: its index; -1 when got by name
  std::string name;
  dronecan::ParamValue value{}, default_value{};
  dronecan::NumericValue min_value{}, max_value{};
  double t_s = 0.0;  ///< bus time of the answer since the procedure started
};

/// "integer", "real", "boolean", "string" or "empty".
const char* type_name(const dronecan::ParamValue& value) noexcept;
/// The value as text: 42, 0.25, true, "text"; "(empty)".
std::string format_value(const dronecan::ParamValue& value);
std::string format_value(const dronecan::NumericValue& value);

/// How a set came back: what the node reports after the set, against what was asked and what
/// was there before.
enum class SetOutcome : std::uint8_t {
  kApplied,  ///< the node reports the value asked
  kKept,     ///< the node reports its old value: a read-only parameter, or a refused value
  kChanged,  ///< the node reports a third value: clamped or cast by the firmware
};
SetOutcome classify_set(const dronecan::ParamValue& asked, const dronecan::ParamValue& before,
                        const dronecan::ParamValue& after) noexcept;

struct ParamResult {
  CommissioningStatus status = CommissioningStatus::kOk;
  std::string message;  ///< why, when not kOk; the outcome of save/erase/restart when kOk
  std::vector<ParamEntry> entries;   ///< list: every one; get: one; set: the value reported back
  std::optional<ParamEntry> before;  ///< set: the parameter before
  std::optional<SetOutcome> set_outcome;  ///< set
  double ready_s = 0.0;                   ///< bus time at which the node was heard and known
  /// The node the command went to: request.node_id, or the board a role bound there by unique
  /// ID is on now; after `restart`, the ID it came back with.
  int node_id = 0;
  std::vector<std::string> notes;  ///< where a role's board is, for the operator
  nlohmann::json counters;
};

/// One `axisbench param` command against node `request.node_id`. Waits for the node (up to
/// kNodeWaitS), then runs the action; each request is retried once before the node is taken
/// as not answering. `restart` waits for the node to come back (its uptime restarted).
ParamResult param_command(const CommissioningOptions& options, const ParamRequest& request,
                          const RigOpener& open_rig = open_commissioning_rig);

/// How long a command waits for a node to be heard (a cold bus allocates in ~3 s).
inline constexpr double kNodeWaitS = 10.0;
/// How long `nodes` listens by default: a cold bus's allocations and their first GetNodeInfo
/// (~3 s), then one complete rate window (PublishedType::kWindowUs).
inline constexpr double kDefaultListenS = 6.0;

/// Which node drives ESC role `motor` (motor index, can.esc_indices[motor] its RawCommand
/// index), asked of the operator; `nodes` is what is on the bus. Returns the node ID, or
/// nullopt to stop.
using EscChooser = std::function<std::optional<int>(int motor, const NodesResult& nodes)>;

struct AssignStep {
  int motor = 0;
  int node_id = 0;
  std::string firmware;  ///< "am32" or "ap_periph"
  std::string param;     ///< ESC_INDEX or OUTn_FUNCTION
  std::int64_t value = 0;
  std::int64_t before = 0;
  std::int64_t after = 0;  ///< read back after the save and restart (when read_back)
  bool read_back = false;  ///< whether `after` was read (a failure can stop before)
  int back_as = 0;         ///< the node ID the board came back with after its restart
};

struct AssignResult {
  CommissioningStatus status = CommissioningStatus::kOk;
  std::string message;
  std::vector<AssignStep> steps;
  std::vector<std::string> notes;
  nlohmann::json counters;
};

/// `axisbench nodes --assign`: for each ESC role (motor k) the node `esc_order[k]` (or, when
/// `esc_order` is empty, the one `choose` names) gets ESC_INDEX = can.esc_indices[k] (AM32) or
/// OUTn_FUNCTION = 33 + can.esc_indices[k] (AP_Periph: the n-th time the board is named, output
/// n), then every node written is saved, restarted and read back. Spins nothing.
AssignResult assign_escs(const CommissioningOptions& options, const std::vector<int>& esc_order,
                         const EscChooser& choose,
                         const RigOpener& open_rig = open_commissioning_rig);

/// One board `nodes --rebind` moved.
struct RebindStep {
  std::string roles;      ///< "IMU", "ESC 0, 1"
  std::string unique_id;  ///< 32 hex digits
  int from = 0, to = 0;   ///< the node ID before, the preferred ID it came back at
  double back_s = 0.0;    ///< seconds from RestartNode until it was back and known
};

struct RebindResult {
  CommissioningStatus status = CommissioningStatus::kOk;
  std::string message;
  std::vector<RebindStep> steps;  ///< the boards restarted, in role order
  std::vector<std::string> notes;
  nlohmann::json counters;
};

/// `axisbench nodes --rebind`: listens like `nodes`, then restarts (RestartNode) each board
/// bound to a role by unique ID that is not at its role's node ID, and waits until it is back
/// there (the allocator gives a bound board its role's ID). Refused, naming both, when a bound
/// ID is held by another board or two boards report one unique ID. Spins nothing.
RebindResult rebind_roles(const CommissioningOptions& options, double listen_s,
                          const RigOpener& open_rig = open_commissioning_rig);

}  // namespace axisbench::bench
