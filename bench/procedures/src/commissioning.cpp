#include "axisbench/procedures/commissioning.hpp"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <map>
#include <memory>
#include <set>
#include <variant>

#include <fmt/format.h>

#include "axisbench/devices/imu_link.hpp"
#include "axisbench/dronecan/messages.hpp"
#include "axisbench/emulator/fault_spec.hpp"
#include "axisbench/platform/interface_lock.hpp"
#include "axisbench/rigbus/bench_node.hpp"
#include "axisbench/session/loop_clock.hpp"
#include "axisbench/session/rig_connection.hpp"

namespace axisbench::bench {
namespace {

constexpr std::uint64_t kSecondUs = 1'000'000;
// How often the commissioning loop polls the bus: fine enough that a response is taken within
// a few ms, coarse enough that the virtual clock's emulator ticks dominate the cost.
constexpr std::uint64_t kPollUs = 2'000;
// A request is sent twice before the node is taken as not answering (one frame lost on a real
// bus is not a dead node); each waits libuavcan's default 1 s.
constexpr int kAttempts = 2;
// See restart_node().
constexpr double kSettleAfterRestartS = 0.5;
// SRV_Channel::k_motor1: AP_Periph output function Motor1 takes RawCommand index 0
// (docs/emulator.md, [periph-rc] rcout_esc()).
constexpr std::int64_t kFunctionMotor1 = 33;

std::uint64_t seconds_us(double s) { return static_cast<std::uint64_t>(std::llround(s * 1e6)); }

enum class AnswerStatus { kUnanswered, kOk, kUndecodable };
// A service call's outcome: `response` holds the decoded answer when `status` is kOk.
template <class Response>
struct Answer {
  AnswerStatus status = AnswerStatus::kUnanswered;
  Response response{};
  bool ok() const { return status == AnswerStatus::kOk; }
};

// The bus, the bench node and the clock of one commissioning command.
class Link {
 public:
  Link(const CommissioningOptions& o, const std::string& purpose, const RigOpener& open_rig)
      : config_(o.config), imu_(imu_mapping(o.config), 1.0 / o.config.imu.rate_hz) {
    validate(config_);
    const bool builtin = o.can_interface.empty();
    if (o.can_interface == kLoopbackInterface) {
      throw std::invalid_argument(
          "--can loopback has no rig behind it: only `run` (a dry run); give the rig's CAN "
          "interface, or leave out --can for the built-in emulator");
    }
    if (!builtin && !o.faults.empty()) {
      throw std::invalid_argument(
          "--fault acts on the built-in emulator; with --can, give the faults to plant-emulator");
    }
    // The lock before the socket: nothing goes on a bus an armed run holds.
    if (!builtin) lock_ = std::make_unique<InterfaceLock>(o.can_interface, purpose);
    if (builtin && !o.real_clock) {
      clock_ = std::make_unique<VirtualLoopClock>();
    } else {
      clock_ = std::make_unique<RealLoopClock>();
    }
    rig_ = open_rig(o, *clock_);
    rigbus::RigBusParams bus = rig_bus_params(config_);
    table_path_ = allocation_table_path(config_);
    bus.allocation_table = load_allocation_table(table_path_);
    try {
      node_ = std::make_unique<rigbus::BenchNode>(bus, rig_->bus(), imu_);
    } catch (const std::invalid_argument& e) {
      throw ConfigError("can.allocation_table",
                        fmt::format("can.allocation_table {}: {}", table_path_, e.what()));
    }
    generation_ = node_->allocation_record_generation();
    start_us_ = clock_->now_us();
    rig_->start(start_us_);
    next_status_us_ = start_us_;
  }
  ~Link() { rig_->stop(); }
  Link(const Link&) = delete;
  Link& operator=(const Link&) = delete;

  /// One poll period: sleep, take what arrived, publish the bench's NodeStatus once a second.
  void step() {
    const std::uint64_t now = clock_->sleep_until(clock_->now_us() + kPollUs);
    node_->poll(now);
    if (now >= next_status_us_) {
      // Maintenance: the bench is setting the bus up, not flying anything.
      node_->send_node_status(now, dronecan::NodeStatus::kHealthOk,
                              dronecan::NodeStatus::kModeMaintenance);
      next_status_us_ += kSecondUs;
    }
    // Events are for session logs; here the directory itself is read.
    node_->directory().drain_events([](const rigbus::NodeEvent&) {});
  }
  void run_for(double s) {
    const std::uint64_t until = clock_->now_us() + seconds_us(s);
    while (clock_->now_us() < until) step();
  }
  /// Steps until `done()` or `s` seconds; returns done().
  template <class Done>
  bool run_until(Done&& done, double s) {
    const std::uint64_t until = clock_->now_us() + seconds_us(s);
    while (!done()) {
      if (clock_->now_us() >= until) return false;
      step();
    }
    return true;
  }

  /// One service call, retried once (`attempts`), its answer decoded as `Response`.
  template <class Response, class Request>
  Answer<Response> call(const Request& request, std::uint8_t server, int attempts = kAttempts) {
    std::array<std::uint8_t, 400> buffer{};
    const auto size = dronecan::encode(request, buffer);
    if (!size) throw std::logic_error("a request did not encode");
    for (int attempt = 0; attempt < attempts; ++attempt) {
      if (node_->start_call(Request::kType, server, std::span(buffer.data(), *size),
                            clock_->now_us()) != rigbus::CallState::kPending) {
        step();  // the tx queue may drain
        continue;
      }
      while (node_->call_state() == rigbus::CallState::kPending) step();
      if (node_->call_state() == rigbus::CallState::kAnswered) {
        Answer<Response> a;
        a.status =
            dronecan::decode(node_->call_response(), a.response) == dronecan::DecodeStatus::kOk
                ? AnswerStatus::kOk
                : AnswerStatus::kUndecodable;
        return a;
      }
    }
    return {};
  }

  /// Whether node `id` has been heard and its GetNodeInfo answered (or given up on).
  bool node_ready(std::uint8_t id) const {
    const auto& r = node_->directory().node(id);
    return r.status_seen && (r.info_known || r.info_given_up);
  }

  /// The role bound by unique ID whose preferred node ID is `id`, if any.
  const rigbus::RoleSlot* bound_role_at(int id) const {
    for (const auto& r : node_->roles().roles()) {
      if (r.unique_id && r.preferred_id == id) return &r;
    }
    return nullptr;
  }

  /// What the operator should know of the roles' boards, each once a command: a board not at
  /// its role's ID, two boards with one unique ID, a bound ID held by another board. With
  /// `only`, of the roles that `only` says yes to.
  std::vector<std::string> role_notes(
      const std::function<bool(const rigbus::RoleSlot&)>& only = {}) {
    std::vector<std::string> notes;
    const auto roles = node_->roles().roles();
    for (const auto& r : roles) {
      if (!r.unique_id || (only && !only(r))) continue;
      std::string note;
      if (r.problem != rigbus::RoleProblem::kNone) {
        note = rigbus::role_problem_text(r, node_->directory());
      } else if (r.moved() && r.identity_confirmed) {
        note = rigbus::moved_role_note(r, rigbus::roles_of_board(roles, *r.unique_id));
      }
      if (note.empty() || !told_.insert(note).second) continue;
      notes.push_back(std::move(note));
    }
    return notes;
  }

  double elapsed_s() const { return static_cast<double>(clock_->now_us() - start_us_) * 1e-6; }
  double since_start_s(std::uint64_t t_us) const {
    return static_cast<double>(t_us - std::min(t_us, start_us_)) * 1e-6;
  }

  /// Saves the allocation table when it changed; a note for the operator, or "".
  std::string save_table() {
    if (table_path_.empty() || node_->allocation_record_generation() == generation_) return {};
    save_allocation_table(table_path_, node_->allocation_record());
    generation_ = node_->allocation_record_generation();
    return fmt::format("allocation table saved to {} ({} entries)", table_path_,
                       node_->allocation_record().size());
  }

  NodesResult snapshot() const;
  nlohmann::json counters() const;
  rigbus::BenchNode& node() { return *node_; }
  const Config& config() const { return config_; }

 private:
  Config config_;
  devices::ImuLink imu_;
  std::unique_ptr<InterfaceLock> lock_;
  std::unique_ptr<LoopClock> clock_;
  std::unique_ptr<RigConnection> rig_;
  std::unique_ptr<rigbus::BenchNode> node_;
  std::string table_path_;
  std::uint64_t generation_ = 0;
  std::uint64_t start_us_ = 0;
  std::uint64_t next_status_us_ = 0;
  std::set<std::string> told_;  // role_notes() already given
};

// A command's early return: its status and message, the bus counters, the table saved.
template <class Result>
auto failing(Link& link, Result& result) {
  return [&link, &result](CommissioningStatus status, std::string message) {
    result.status = status;
    result.message = std::move(message);
    result.counters = link.counters();
    (void)link.save_table();
    return result;
  };
}

std::string role_text(const rigbus::RigBusParams& p, int id) {
  const std::string role = rigbus::role_label(p, static_cast<std::uint8_t>(id));
  return role.empty() ? "not in the config" : role;
}

// A type by its DSDL name: the configured IDs of the bench's own types first, then the
// standard IDs; "id N" for one the bench does not know.
std::string type_label(const rigbus::RigBusParams& p, std::uint16_t id) {
  for (const auto& t : dronecan::bench_data_types(p.ids))
    if (!t.service && t.id == id) return std::string(t.name);
  if (const auto name = dronecan::standard_message_name(id); !name.empty())
    return std::string(name);
  return fmt::format("id {}", id);
}

std::string origin_text(const rigbus::NodeRecord& r) {
  if (r.origin == rigbus::NodeOrigin::kAllocatedElsewhere && r.allocator_node != 0)
    return fmt::format("{} (node {})", rigbus::to_string(r.origin), r.allocator_node);
  return rigbus::to_string(r.origin);
}

NodesResult Link::snapshot() const {
  NodesResult result;
  result.listened_s = elapsed_s();
  const auto& p = node_->params();
  const auto& dir = node_->directory();
  for (int id = 1; id < 128; ++id) {
    const auto& r = dir.node(static_cast<std::uint8_t>(id));
    if (!r.seen || id == p.bench_node_id) continue;
    NodeRow row;
    row.node_id = id;
    row.origin = origin_text(r);
    row.info = rigbus::info_state(r);
    if (r.info_known) {
      row.name = std::string(r.name_view());
      row.software_version =
          fmt::format("{}.{}", r.software_version.major, r.software_version.minor);
      row.hardware_version = fmt::format("{}.{}", r.hardware_major, r.hardware_minor);
    }
    if (r.unique_id_known) row.unique_id = rigbus::unique_id_hex(r.unique_id);
    row.health = r.status_seen ? dronecan::health_name(r.status.health) : "";
    row.mode = r.status_seen ? dronecan::mode_name(r.status.mode) : "";
    row.uptime_s = r.status.uptime_sec;
    for (std::size_t i = 0; i < r.published_count; ++i) {
      const auto& t = r.published[i];
      row.publishes.push_back(
          {type_label(p, t.data_type_id), t.data_type_id, t.count, t.rate_hz()});
    }
    row.role = role_text(p, id);
    result.nodes.push_back(std::move(row));
  }
  result.counters = counters();
  return result;
}

nlohmann::json Link::counters() const {
  const auto& c = node_->counters();
  const auto& s = node_->service_calls();
  return {{"allocation_requests", c.allocation_requests},
          {"allocations", c.allocations},
          {"allocation_table_entries", node_->allocator().table().size()},
          {"allocation_conflicts", node_->allocator().counters().conflicts},
          {"service_requests_sent", s.requests},
          {"service_answered", s.answered},
          {"service_unanswered", s.unanswered},
          {"calls_started", c.calls_started},
          {"calls_answered", c.calls_answered},
          {"calls_unanswered", c.calls_unanswered},
          {"calls_not_sent", c.calls_not_sent},
          {"restarts_seen", c.restarts_seen},
          {"frames_sent", c.frames_sent},
          {"commands_sent", c.commands_sent}};
}

ParamEntry entry_of(const dronecan::GetSetResponse& r, int index, double t_s) {
  ParamEntry e;
  e.index = index;
  e.name = std::string(r.name_view());
  e.value = r.value;
  e.default_value = r.default_value;
  e.min_value = r.min_value;
  e.max_value = r.max_value;
  e.t_s = t_s;
  return e;
}

// A GetSet by name (get, or set with `value` non-empty). nullopt: unanswered or undecodable.
std::optional<dronecan::GetSetResponse> getset(Link& link, std::uint8_t node, std::string_view name,
                                               const dronecan::ParamValue& value = {}) {
  dronecan::GetSetRequest req;
  req.set_name(name);
  req.value = value;
  auto answer = link.call<dronecan::GetSetResponse>(req, node);
  if (!answer.ok()) return std::nullopt;
  return answer.response;
}

std::optional<double> parse_double(const std::string& text) {
  char* end = nullptr;
  errno = 0;
  const double v = std::strtod(text.c_str(), &end);
  if (text.empty() || end != text.c_str() + text.size() || errno != 0 || !std::isfinite(v))
    return std::nullopt;
  return v;
}

std::optional<std::int64_t> parse_integer(const std::string& text) {
  char* end = nullptr;
  errno = 0;
  const long long v = std::strtoll(text.c_str(), &end, 10);
  if (text.empty() || end != text.c_str() + text.size() || errno != 0) return std::nullopt;
  return static_cast<std::int64_t>(v);
}

// The text of `set NAME VALUE` in the type the node reports for NAME; an error message when it
// is not one of that type or outside the range the node reports.
std::variant<dronecan::ParamValue, std::string> value_for(const ParamEntry& p,
                                                          const std::string& text) {
  using Tag = dronecan::ParamValue::Tag;
  const auto range_error = [&](const std::string& shown) -> std::optional<std::string> {
    const auto as_double = [](const dronecan::NumericValue& n) {
      return n.tag == dronecan::NumericValue::Tag::kInteger ? static_cast<double>(n.integer_value)
                                                            : static_cast<double>(n.real_value);
    };
    const bool has_min = p.min_value.tag != dronecan::NumericValue::Tag::kEmpty;
    const bool has_max = p.max_value.tag != dronecan::NumericValue::Tag::kEmpty;
    const double v = *parse_double(shown);
    if ((has_min && v < as_double(p.min_value)) || (has_max && v > as_double(p.max_value))) {
      return fmt::format("{} = {} is out of range: the node takes [{}, {}]", p.name, shown,
                         has_min ? format_value(p.min_value) : "-inf",
                         has_max ? format_value(p.max_value) : "+inf");
    }
    return std::nullopt;
  };
  switch (p.value.tag) {
    case Tag::kInteger: {
      const auto v = parse_integer(text);
      if (!v)
        return fmt::format("{} is an integer parameter: '{}' is not an integer", p.name, text);
      if (auto e = range_error(text)) return *e;
      return dronecan::ParamValue::integer(*v);
    }
    case Tag::kReal: {
      const auto v = parse_double(text);
      if (!v)
        return fmt::format("{} is a real parameter: '{}' is not a finite number", p.name, text);
      if (auto e = range_error(text)) return *e;
      return dronecan::ParamValue::real(static_cast<float>(*v));
    }
    case Tag::kBoolean:
      if (text == "true" || text == "1") return dronecan::ParamValue::boolean(true);
      if (text == "false" || text == "0") return dronecan::ParamValue::boolean(false);
      return fmt::format("{} is a boolean parameter: give true or false (or 1, 0), not '{}'",
                         p.name, text);
    case Tag::kString:
      if (text.size() > dronecan::ParamValue::kMaxString)
        return fmt::format("{} is a string parameter of at most {} bytes: '{}' has {}", p.name,
                           dronecan::ParamValue::kMaxString, text, text.size());
      return dronecan::ParamValue::string(text);
    case Tag::kEmpty:
      break;
  }
  return fmt::format("{} reports an empty value: the node gives no type to set it in", p.name);
}

// Where a command to node `id` goes: `id` itself, or, when a role bound by unique ID has `id`
// as its node ID and its board is known elsewhere, that board's node ID now.
struct Target {
  int node_id = 0;
  std::optional<std::string> problem;  ///< why there is none
};

// Waits for node `id` (or the board of the role bound at `id`); the node to talk to, or a
// message when none comes.
Target wait_for_node(Link& link, int id) {
  const auto node = static_cast<std::uint8_t>(id);
  const rigbus::RoleSlot* role = link.bound_role_at(id);
  const auto found = [&]() -> bool {
    if (role != nullptr && role->problem != rigbus::RoleProblem::kNone) return true;
    if (role != nullptr && role->moved() && role->identity_confirmed) return true;
    return link.node_ready(node) &&
           (role == nullptr || link.node().directory().node(node).info_given_up ||
            role->identity_confirmed);
  };
  const bool came = link.run_until(found, kNodeWaitS);
  if (came && role != nullptr && role->problem != rigbus::RoleProblem::kNone)
    return {0, rigbus::role_problem_text(*role, link.node().directory())};
  if (came && role != nullptr && role->moved()) return {role->node_id, std::nullopt};
  if (came) return {id, std::nullopt};
  const auto& r = link.node().directory().node(node);
  if (!r.status_seen) {
    return {0,
            fmt::format(
                "node {} was not heard within {:g} s (axisbench nodes lists the nodes on the bus)",
                id, kNodeWaitS)};
  }
  return {0, fmt::format("node {} does not answer GetNodeInfo within {:g} s", id, kNodeWaitS)};
}

// Sends RestartNode and waits for the board to be back, by its unique ID when known: a board
// that asks for allocation at boot can come back at another ID (its role's, from a binding).
// AM32 resets without an answer, AP_Periph answers then reboots 1 s later. Returns the node ID
// it is back at, or a message.
std::variant<int, std::string> restart_node(Link& link, int id) {
  const auto node = static_cast<std::uint8_t>(id);
  const auto& dir = link.node().directory();
  const auto& record = dir.node(node);
  const std::optional<dronecan::UniqueId> uid =
      record.unique_id_known ? std::optional(record.unique_id) : std::nullopt;
  const std::uint32_t restarts_before = record.restarts;
  const std::uint32_t uptime_before = record.status.uptime_sec;
  const double t0 = link.elapsed_s();
  const auto answer =
      link.call<dronecan::RestartNodeResponse>(dronecan::RestartNodeRequest{}, node, 1);
  if (answer.ok() && !answer.response.ok)
    return fmt::format("node {} refused RestartNode (ok = false)", id);
  // Back at `at`: heard after the request, known, and restarted by one of the signs a reboot
  // leaves: the directory saw its uptime go back, the allocator gave an ID again (a node with
  // CAN_NODE 0 asks for one after every boot), or its uptime is short of what it would be
  // without a reboot (a node restarted a second or two after its boot can come back with an
  // uptime no lower than before: then only the other two tell). At another ID: a node first
  // heard after the request, reporting the board's unique ID.
  const auto back_at = [&](int at) {
    const auto& r = dir.node(static_cast<std::uint8_t>(at));
    const double heard_s = link.since_start_s(r.last_seen_us);
    if (heard_s <= t0 || !link.node_ready(static_cast<std::uint8_t>(at))) return false;
    const bool allocated_since =
        r.last_allocated_us != 0 && link.since_start_s(r.last_allocated_us) > t0;
    if (at != id) {
      return uid && r.info_known && r.unique_id == *uid &&
             (link.since_start_s(r.first_seen_us) > t0 || allocated_since ||
              static_cast<double>(r.status.uptime_sec) < heard_s - t0 + 1.5);
    }
    if (uid && r.info_known && r.unique_id != *uid) return false;  // another board took it
    return r.restarts > restarts_before || allocated_since ||
           static_cast<double>(r.status.uptime_sec) + 1.5 <
               static_cast<double>(uptime_before) + (heard_s - t0);
  };
  int back = 0;
  const auto came_back = [&] {
    for (int at = 1; at < 128; ++at) {
      if ((at == id || uid) && back_at(at)) {
        back = at;
        return true;
      }
    }
    return false;
  };
  if (!link.run_until(came_back, kNodeWaitS)) {
    return fmt::format(
        "node {} did not come back within {:g} s of RestartNode{}{}", id, kNodeWaitS,
        answer.status == AnswerStatus::kUnanswered ? " (it gave no answer)" : "",
        uid ? fmt::format(" (no node reported its unique ID {})", rigbus::unique_id_hex(*uid))
            : std::string());
  }
  // A node just back sends the periodic messages it missed, one per update (AM32): on the
  // bus a burst in which requests and their answers can be refused. Let it pass first.
  link.run_for(kSettleAfterRestartS);
  return back;
}

std::optional<std::string> execute_opcode(Link& link, int id, std::uint8_t opcode) {
  dronecan::ExecuteOpcodeRequest req;
  req.opcode = opcode;
  const char* what = opcode == dronecan::ExecuteOpcodeRequest::kOpcodeSave ? "save" : "erase";
  const auto answer =
      link.call<dronecan::ExecuteOpcodeResponse>(req, static_cast<std::uint8_t>(id));
  if (answer.status == AnswerStatus::kUnanswered)
    return fmt::format("node {} did not answer ExecuteOpcode {} ({} attempts)", id, what,
                       kAttempts);
  if (answer.status == AnswerStatus::kUndecodable)
    return fmt::format("node {}: its ExecuteOpcode answer did not decode", id);
  if (!answer.response.ok) {
    return fmt::format(
        "node {} answered ExecuteOpcode {} with ok = false (AM32 refuses while its "
        "motor runs)",
        id, what);
  }
  return std::nullopt;
}

void check_node_id(int id) {
  if (id < 1 || id > 127)
    throw std::invalid_argument(fmt::format("--node {} is not a node ID: 1..127", id));
}

}  // namespace

const char* type_name(const dronecan::ParamValue& value) noexcept {
  switch (value.tag) {
    case dronecan::ParamValue::Tag::kEmpty:
      return "empty";
    case dronecan::ParamValue::Tag::kInteger:
      return "integer";
    case dronecan::ParamValue::Tag::kReal:
      return "real";
    case dronecan::ParamValue::Tag::kBoolean:
      return "boolean";
    case dronecan::ParamValue::Tag::kString:
      return "string";
  }
  return "?";
}

std::string format_value(const dronecan::ParamValue& v) {
  switch (v.tag) {
    case dronecan::ParamValue::Tag::kEmpty:
      return "(empty)";
    case dronecan::ParamValue::Tag::kInteger:
      return std::to_string(v.integer_value);
    case dronecan::ParamValue::Tag::kReal:
      return fmt::format("{:g}", v.real_value);
    case dronecan::ParamValue::Tag::kBoolean:
      return v.boolean_value != 0 ? "true" : "false";
    case dronecan::ParamValue::Tag::kString:
      return fmt::format("\"{}\"", v.string_view());
  }
  return "?";
}

std::string format_value(const dronecan::NumericValue& v) {
  switch (v.tag) {
    case dronecan::NumericValue::Tag::kEmpty:
      return "(empty)";
    case dronecan::NumericValue::Tag::kInteger:
      return std::to_string(v.integer_value);
    case dronecan::NumericValue::Tag::kReal:
      return fmt::format("{:g}", v.real_value);
  }
  return "?";
}

bool erases_storage(std::string_view name) noexcept { return name == "FORMAT_VERSION"; }

SetOutcome classify_set(const dronecan::ParamValue& asked, const dronecan::ParamValue& before,
                        const dronecan::ParamValue& after) noexcept {
  if (after == asked) return SetOutcome::kApplied;
  if (after == before) return SetOutcome::kKept;
  return SetOutcome::kChanged;
}

nlohmann::json nodes_json(const NodesResult& r) {
  nlohmann::json nodes = nlohmann::json::array();
  const auto or_null = [](const std::string& s) {
    return s.empty() ? nlohmann::json(nullptr) : nlohmann::json(s);
  };
  for (const auto& n : r.nodes) {
    nlohmann::json publishes = nlohmann::json::array();
    for (const auto& p : n.publishes) {
      publishes.push_back({{"type", p.type},
                           {"data_type_id", p.data_type_id},
                           {"count", p.count},
                           {"rate_hz", std::round(p.rate_hz * 10.0) / 10.0}});
    }
    nodes.push_back({{"node_id", n.node_id},
                     {"origin", n.origin},
                     {"info", n.info},
                     {"name", or_null(n.name)},
                     {"software_version", or_null(n.software_version)},
                     {"hardware_version", or_null(n.hardware_version)},
                     {"unique_id", or_null(n.unique_id)},
                     {"health", or_null(n.health)},
                     {"mode", or_null(n.mode)},
                     {"uptime_s", n.uptime_s},
                     {"publishes", publishes},
                     {"role", n.role}});
  }
  return {
      {"listened_s", r.listened_s}, {"nodes", nodes}, {"notes", r.notes}, {"counters", r.counters}};
}

std::unique_ptr<RigConnection> open_commissioning_rig(const CommissioningOptions& options,
                                                      LoopClock& clock) {
  if (!options.can_interface.empty())
    return make_socketcan_rig(options.config, options.can_interface);
  std::vector<emulator::FaultSpec> faults;
  for (const auto& f : options.faults) faults.push_back(emulator::parse_fault(f));
  return make_builtin_rig(options.config, faults, clock);
}

NodesResult list_nodes(const CommissioningOptions& options, double listen_s,
                       const RigOpener& open_rig) {
  Link link(options, "nodes", open_rig);
  link.run_for(listen_s);
  NodesResult result = link.snapshot();
  result.notes = link.role_notes();
  if (auto note = link.save_table(); !note.empty()) result.notes.push_back(note);
  return result;
}

void watch_nodes(const CommissioningOptions& options, double refresh_s, double max_s,
                 const OperatorSignals& signals,
                 const std::function<void(const NodesResult&)>& on_refresh,
                 const RigOpener& open_rig) {
  Link link(options, "nodes --watch", open_rig);
  const int stops_before = signals.stops.load(std::memory_order_acquire);
  const auto stopped = [&] {
    return signals.stops.load(std::memory_order_acquire) != stops_before;
  };
  while (!stopped() && (max_s <= 0.0 || link.elapsed_s() < max_s)) {
    link.run_until(stopped, refresh_s);
    NodesResult result = link.snapshot();
    result.notes = link.role_notes();
    if (auto note = link.save_table(); !note.empty()) result.notes.push_back(note);
    on_refresh(result);
  }
}

namespace {

// Why a commissioning step failed: the result's status and message.
struct Failure {
  CommissioningStatus status;
  std::string message;
};

// A request refused before the bus is touched: a name out of length, a FORMAT_VERSION set
// without --force.
void check_param_request(const ParamRequest& request) {
  check_node_id(request.node_id);
  if ((request.action == ParamAction::kGet || request.action == ParamAction::kSet) &&
      (request.name.empty() || request.name.size() > dronecan::GetSetRequest::kMaxName)) {
    throw std::invalid_argument(fmt::format("a parameter name is 1..{} characters, not '{}'",
                                            dronecan::GetSetRequest::kMaxName, request.name));
  }
  if (request.action == ParamAction::kSet && erases_storage(request.name) && !request.force) {
    throw std::invalid_argument(fmt::format(
        "param set {}: a FORMAT_VERSION other than the firmware's makes AP_Periph erase every "
        "parameter at its next boot (load_parameters()); give --force to set it anyway",
        request.name));
  }
}

// Every parameter of the node by index, until the first without a name (the end of the list).
std::optional<Failure> list_params(Link& link, std::uint8_t node, ParamResult& result) {
  const int id = node;
  for (std::uint16_t index = 0; index <= dronecan::GetSetRequest::kMaxIndex; ++index) {
    dronecan::GetSetRequest req;
    req.index = index;
    const auto answer = link.call<dronecan::GetSetResponse>(req, node);
    if (answer.status == AnswerStatus::kUnanswered) {
      return Failure{CommissioningStatus::kNodeFailed,
                     fmt::format("node {} stopped answering at parameter index {} (GetSet "
                                 "unanswered {} times, 1 s each; {} parameters listed before)",
                                 id, index, kAttempts, result.entries.size())};
    }
    if (answer.status == AnswerStatus::kUndecodable) {
      return Failure{
          CommissioningStatus::kNodeFailed,
          fmt::format("node {}: its GetSet answer for index {} did not decode", id, index)};
    }
    if (answer.response.name_count == 0) break;
    result.entries.push_back(entry_of(answer.response, index, link.elapsed_s()));
  }
  return std::nullopt;
}

// Sets the parameter from its `current` entry, checks what the node stored, saves on request.
std::optional<Failure> set_param(Link& link, std::uint8_t node, const ParamRequest& request,
                                 const ParamEntry& current, ParamResult& result) {
  const int id = node;
  const auto value = value_for(current, request.value);
  if (const auto* error = std::get_if<std::string>(&value))
    return Failure{CommissioningStatus::kBadInput, *error};
  const auto& asked = std::get<dronecan::ParamValue>(value);
  result.before = current;
  const auto after = getset(link, node, request.name, asked);
  if (!after) {
    return Failure{CommissioningStatus::kNodeFailed,
                   fmt::format("node {} did not answer the set of {} (AP_Periph gives no "
                               "answer to a value of another type)",
                               id, request.name)};
  }
  result.entries.push_back(entry_of(*after, -1, link.elapsed_s()));
  const SetOutcome outcome = classify_set(asked, current.value, after->value);
  result.set_outcome = outcome;
  if (outcome == SetOutcome::kKept) {
    return Failure{CommissioningStatus::kNodeFailed,
                   fmt::format("node {} kept {} = {}, not {}: the parameter is read-only or the "
                               "node refused the value",
                               id, request.name, format_value(after->value), format_value(asked))};
  }
  if (outcome == SetOutcome::kChanged) {
    return Failure{CommissioningStatus::kNodeFailed,
                   fmt::format("node {} stored {} = {}, not {}: the firmware clamped or cast the "
                               "value (it was {})",
                               id, request.name, format_value(after->value), format_value(asked),
                               format_value(current.value))};
  }
  if (request.save) {
    if (auto problem = execute_opcode(link, id, dronecan::ExecuteOpcodeRequest::kOpcodeSave))
      return Failure{CommissioningStatus::kNodeFailed, *problem};
    result.message = fmt::format("node {}: parameters saved", id);
  }
  return std::nullopt;
}

// Reads the named parameter; `set` goes on to set it.
std::optional<Failure> get_or_set_param(Link& link, std::uint8_t node, const ParamRequest& request,
                                        ParamResult& result) {
  const int id = node;
  const auto r = getset(link, node, request.name);
  if (!r) {
    return Failure{CommissioningStatus::kNodeFailed,
                   fmt::format("node {} did not answer GetSet for {}", id, request.name)};
  }
  if (r->name_count == 0) {
    return Failure{CommissioningStatus::kBadInput,
                   fmt::format("node {} has no parameter '{}' (axisbench param --node {} "
                               "list shows its names)",
                               id, request.name, id)};
  }
  const ParamEntry current = entry_of(*r, -1, link.elapsed_s());
  if (request.action == ParamAction::kSet) return set_param(link, node, request, current, result);
  result.entries.push_back(current);
  return std::nullopt;
}

// Save or erase: the node's ExecuteOpcode.
std::optional<Failure> save_or_erase(Link& link, int id, bool save, ParamResult& result) {
  if (auto problem = execute_opcode(link, id,
                                    save ? dronecan::ExecuteOpcodeRequest::kOpcodeSave
                                         : dronecan::ExecuteOpcodeRequest::kOpcodeErase))
    return Failure{CommissioningStatus::kNodeFailed, *problem};
  result.message = save ? fmt::format("node {}: parameters saved", id)
                        : fmt::format(
                              "node {}: parameters erased to their defaults (from the "
                              "next restart on some firmware)",
                              id);
  return std::nullopt;
}

// RestartNode, then the node back (perhaps at another ID).
std::optional<Failure> restart(Link& link, int id, ParamResult& result) {
  const auto back = restart_node(link, id);
  if (const auto* problem = std::get_if<std::string>(&back))
    return Failure{CommissioningStatus::kNodeFailed, *problem};
  const int at = std::get<int>(back);
  result.node_id = at;
  result.message =
      fmt::format("node {} restarted and is back{} (uptime {} s)", id,
                  at == id ? std::string() : fmt::format(" as node {}", at),
                  link.node().directory().node(static_cast<std::uint8_t>(at)).status.uptime_sec);
  return std::nullopt;
}

std::optional<Failure> run_param_action(Link& link, std::uint8_t node, const ParamRequest& request,
                                        ParamResult& result) {
  switch (request.action) {
    case ParamAction::kList:
      return list_params(link, node, result);
    case ParamAction::kGet:
    case ParamAction::kSet:
      return get_or_set_param(link, node, request, result);
    case ParamAction::kSave:
    case ParamAction::kErase:
      return save_or_erase(link, node, request.action == ParamAction::kSave, result);
    case ParamAction::kRestart:
      return restart(link, node, result);
  }
  return std::nullopt;
}

}  // namespace

ParamResult param_command(const CommissioningOptions& options, const ParamRequest& request,
                          const RigOpener& open_rig) {
  check_param_request(request);
  static constexpr const char* kPurpose[] = {"param list", "param get",   "param set",
                                             "param save", "param erase", "param restart"};
  Link link(options, kPurpose[static_cast<int>(request.action)], open_rig);
  ParamResult result;
  const auto fail = failing(link, result);
  const Target target = wait_for_node(link, request.node_id);
  for (auto& note : link.role_notes([&](const rigbus::RoleSlot& r) {
         return r.preferred_id == request.node_id || r.node_id == target.node_id;
       })) {
    result.notes.push_back(std::move(note));
  }
  if (target.problem) return fail(CommissioningStatus::kNodeFailed, *target.problem);
  result.node_id = target.node_id;
  result.ready_s = link.elapsed_s();
  // The node talked to (and named in the messages).
  const auto node = static_cast<std::uint8_t>(target.node_id);
  if (auto failure = run_param_action(link, node, request, result))
    return fail(failure->status, std::move(failure->message));
  result.counters = link.counters();
  if (auto note = link.save_table(); !note.empty())
    result.message += (result.message.empty() ? "" : "; ") + note;
  return result;
}

namespace {

// The ESC firmware of node `id`, from the parameter it has: "am32" (ESC_INDEX) or "ap_periph"
// (OUT1_FUNCTION).
std::variant<std::string, Failure> esc_firmware(Link& link, int id) {
  const auto node = static_cast<std::uint8_t>(id);
  const auto am32 = getset(link, node, "ESC_INDEX");
  if (!am32)
    return Failure{CommissioningStatus::kNodeFailed,
                   fmt::format("node {} did not answer GetSet", id)};
  if (am32->name_count != 0) return std::string("am32");
  const auto periph = getset(link, node, "OUT1_FUNCTION");
  if (!periph)
    return Failure{CommissioningStatus::kNodeFailed,
                   fmt::format("node {} did not answer GetSet", id)};
  if (periph->name_count == 0) {
    return Failure{CommissioningStatus::kBadInput,
                   fmt::format("node {} has neither ESC_INDEX (AM32) nor OUT1_FUNCTION "
                               "(AP_Periph): not an ESC this bench knows",
                               id)};
  }
  return std::string("ap_periph");
}

// Every node of the order found and known for what it is before anything is written: which
// firmware it runs, the parameter that gives each motor its ESC index and its value now.
std::optional<Failure> plan_assignment(Link& link, const std::vector<int>& order,
                                       std::vector<AssignStep>& planned) {
  const auto& params = link.node().params();
  std::map<int, std::string> firmware;
  std::map<int, int> outputs_used;
  for (std::size_t k = 0; k < order.size(); ++k) {
    const int id = order[k];
    if (!firmware.count(id)) {
      auto found = esc_firmware(link, id);
      if (auto* failure = std::get_if<Failure>(&found)) return std::move(*failure);
      firmware[id] = std::get<std::string>(found);
    } else if (firmware[id] == "am32") {
      return Failure{
          CommissioningStatus::kBadInput,
          fmt::format("node {} (AM32) is named for two ESCs: an AM32 drives one motor", id)};
    }
    AssignStep step;
    step.motor = static_cast<int>(k);
    step.node_id = id;
    step.firmware = firmware[id];
    const std::int64_t index = params.esc_indices[k];
    if (step.firmware == "am32") {
      step.param = "ESC_INDEX";
      step.value = index;
    } else {
      step.param = fmt::format("OUT{}_FUNCTION", ++outputs_used[id]);
      step.value = kFunctionMotor1 + index;
    }
    const auto before = getset(link, static_cast<std::uint8_t>(id), step.param);
    if (!before || before->name_count == 0) {
      return Failure{CommissioningStatus::kNodeFailed,
                     fmt::format("node {} has no {} (or did not answer)", id, step.param)};
    }
    step.before = before->value.integer_value;
    planned.push_back(step);
  }
  return std::nullopt;
}

// The planned writes, each checked; a step is in the result once written.
std::optional<Failure> write_assignment(Link& link, const std::vector<AssignStep>& planned,
                                        AssignResult& result) {
  for (const AssignStep& step : planned) {
    const auto node = static_cast<std::uint8_t>(step.node_id);
    const auto asked = dronecan::ParamValue::integer(step.value);
    const auto after = getset(link, node, step.param, asked);
    if (!after)
      return Failure{CommissioningStatus::kNodeFailed,
                     fmt::format("node {} did not answer the set of {}", step.node_id, step.param)};
    if (classify_set(asked, dronecan::ParamValue::integer(step.before), after->value) !=
        SetOutcome::kApplied) {
      return Failure{CommissioningStatus::kNodeFailed,
                     fmt::format("node {} reports {} = {} after the set of {}", step.node_id,
                                 step.param, format_value(after->value), step.value)};
    }
    result.steps.push_back(step);
  }
  return std::nullopt;
}

// Save, restart and read back each node written, once; a board that comes back at another
// ID (its role's, from a binding) is read back there.
std::optional<Failure> save_and_read_back(Link& link, AssignResult& result) {
  std::map<int, int> back_as;
  for (const auto& step : result.steps) {
    if (back_as.count(step.node_id)) continue;
    if (auto problem =
            execute_opcode(link, step.node_id, dronecan::ExecuteOpcodeRequest::kOpcodeSave))
      return Failure{CommissioningStatus::kNodeFailed, *problem};
    const auto back = restart_node(link, step.node_id);
    if (const auto* problem = std::get_if<std::string>(&back))
      return Failure{CommissioningStatus::kNodeFailed, *problem};
    back_as[step.node_id] = std::get<int>(back);
  }
  for (auto& step : result.steps) {
    step.back_as = back_as[step.node_id];
    const auto back = getset(link, static_cast<std::uint8_t>(step.back_as), step.param);
    if (!back) {
      const auto& rec = link.node().directory().node(static_cast<std::uint8_t>(step.back_as));
      return Failure{CommissioningStatus::kNodeFailed,
                     fmt::format("node {} did not answer GetSet for {} after its restart (last "
                                 "NodeStatus {:.1f} s ago, uptime {} s)",
                                 step.back_as, step.param,
                                 link.elapsed_s() - link.since_start_s(rec.last_seen_us),
                                 rec.status.uptime_sec)};
    }
    step.after = back->value.integer_value;
    step.read_back = true;
    if (step.after != step.value) {
      return Failure{CommissioningStatus::kNodeFailed,
                     fmt::format("node {}: {} is {} after the save and restart, not {} (not saved)",
                                 step.node_id, step.param, step.after, step.value)};
    }
  }
  return std::nullopt;
}

// The run finds each ESC by can.esc_node_ids, or by its board's unique ID when bound: a note
// when the config names another board.
void note_config_mismatches(Link& link, int escs, AssignResult& result) {
  for (int k = 0; k < escs; ++k) {
    const auto kk = static_cast<std::size_t>(k);
    const int configured = link.node().configured().esc_node_ids[kk];
    const auto& bound = link.node().configured().esc_unique_ids[kk];
    const auto& rec =
        link.node().directory().node(static_cast<std::uint8_t>(result.steps[kk].back_as));
    const bool same_board = bound && rec.unique_id_known && rec.unique_id == *bound;
    if (!same_board && configured != result.steps[kk].back_as) {
      result.notes.push_back(fmt::format(
          "ESC {} is node {}, but can.esc_node_ids[{}] is {}: set can.esc_node_ids (or bind the "
          "node's unique ID in can.esc_unique_ids) before a run",
          k, result.steps[kk].back_as, k, configured));
    }
  }
}

}  // namespace

AssignResult assign_escs(const CommissioningOptions& options, const std::vector<int>& esc_order,
                         const EscChooser& choose, const RigOpener& open_rig) {
  const int escs = rig_bus_params(options.config).esc_count;
  if (!esc_order.empty() && static_cast<int>(esc_order.size()) != escs) {
    throw std::invalid_argument(fmt::format(
        "--esc-order names {} nodes; the config has {} ESC roles (one node ID per ESC, in "
        "motor order)",
        esc_order.size(), escs));
  }
  for (const int id : esc_order) check_node_id(id);
  Link link(options, "nodes --assign", open_rig);
  AssignResult result;
  const auto fail = failing(link, result);
  // Listen first when the operator chooses: among the nodes heard.
  if (esc_order.empty()) link.run_for(kDefaultListenS);
  std::vector<int> order = esc_order;
  for (int k = 0; order.size() < static_cast<std::size_t>(escs); ++k) {
    const auto id = choose ? choose(k, link.snapshot()) : std::nullopt;
    if (!id)
      return fail(CommissioningStatus::kBadInput, fmt::format("no node given for ESC {}", k));
    check_node_id(*id);
    order.push_back(*id);
  }
  // A node ID that is a bound role's goes to that role's board wherever it is now.
  for (int& id : order) {
    const Target target = wait_for_node(link, id);
    if (target.problem) return fail(CommissioningStatus::kNodeFailed, *target.problem);
    id = target.node_id;
  }
  for (auto& note : link.role_notes([](const rigbus::RoleSlot& r) { return r.name != "IMU"; }))
    result.notes.push_back(std::move(note));
  std::vector<AssignStep> planned;
  auto failure = plan_assignment(link, order, planned);
  if (!failure) failure = write_assignment(link, planned, result);
  if (!failure) failure = save_and_read_back(link, result);
  if (failure) return fail(failure->status, std::move(failure->message));
  note_config_mismatches(link, escs, result);
  result.counters = link.counters();
  if (auto note = link.save_table(); !note.empty()) result.notes.push_back(note);
  return result;
}

RebindResult rebind_roles(const CommissioningOptions& options, double listen_s,
                          const RigOpener& open_rig) {
  Link link(options, "nodes --rebind", open_rig);
  RebindResult result;
  const auto fail = failing(link, result);
  link.run_for(listen_s);
  const auto roles = link.node().roles().roles();
  for (const auto& r : roles) {
    if (r.problem != rigbus::RoleProblem::kNone)
      return fail(CommissioningStatus::kBadInput,
                  rigbus::role_problem_text(r, link.node().directory()));
  }
  std::set<int> done;
  for (const auto& r : roles) {
    if (!r.unique_id || !r.moved() || !r.identity_confirmed || done.count(r.node_id)) continue;
    done.insert(r.node_id);
    RebindStep step;
    step.roles = rigbus::roles_of_board(roles, *r.unique_id);
    step.unique_id = rigbus::unique_id_hex(*r.unique_id);
    step.from = r.node_id;
    const double t0 = link.elapsed_s();
    const auto back = restart_node(link, r.node_id);
    if (const auto* problem = std::get_if<std::string>(&back))
      return fail(CommissioningStatus::kNodeFailed, *problem);
    step.to = std::get<int>(back);
    step.back_s = link.elapsed_s() - t0;
    result.steps.push_back(step);
    if (step.to != r.preferred_id) {
      return fail(CommissioningStatus::kNodeFailed,
                  fmt::format("the {} board {} came back as node {}, not {}: another allocator "
                              "on the bus, or CAN_NODE set on the board (axisbench param --node "
                              "{} get CAN_NODE)",
                              step.roles, step.unique_id, step.to, r.preferred_id, step.to));
    }
  }
  if (result.steps.empty()) result.message = "every bound board is at its role's node ID";
  result.counters = link.counters();
  if (auto note = link.save_table(); !note.empty()) result.notes.push_back(note);
  return result;
}

}  // namespace axisbench::bench
