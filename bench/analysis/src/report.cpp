#include "axisbench/analysis/report.hpp"

#include <fcntl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <map>
#include <numeric>
#include <set>

#include <fmt/format.h>
#include <spawn.h>

#include "axisbench/can/candump.hpp"
#include "axisbench/dronecan/transport.hpp"
#include "axisbench/record/metrics.hpp"
#include "axisbench/record/session_files.hpp"
#include "axisbench/record/session_reader.hpp"
#include "axisbench/record/session_row.hpp"

extern char** environ;

#ifndef AXISBENCH_SCRIPTS_DIR
#define AXISBENCH_SCRIPTS_DIR "scripts"
#endif

namespace axisbench::bench {
namespace {

nlohmann::json number_or_null(double v) {
  return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr);
}

double percentile(std::vector<double> v, double q) {
  if (v.empty()) return NAN;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<std::size_t>(q * static_cast<double>(v.size())))];
}

std::string fmt_or_dash(const nlohmann::json& v, const char* format = "{:.4f}") {
  if (v.is_null()) return "—";
  if (v.is_number()) return fmt::format(fmt::runtime(format), v.get<double>());
  return v.dump();
}

std::string scripts_dir() {
  const char* env = std::getenv("AXISBENCH_SCRIPTS");
  return env != nullptr ? env : AXISBENCH_SCRIPTS_DIR;
}

std::vector<std::string> run_plotter(const std::vector<std::string>& args) {
  return run_plot_script("plot_session.py", args);
}

// What a child wrote on stderr: its last kStderrKept bytes (a traceback's end is what says why).
constexpr std::size_t kStderrKept = 4096;

void read_tail(int fd, std::string& tail) {
  std::array<char, 1024> buffer{};
  for (;;) {
    const ssize_t n = ::read(fd, buffer.data(), buffer.size());
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) return;
    tail.append(buffer.data(), static_cast<std::size_t>(n));
    if (tail.size() > kStderrKept) tail.erase(0, tail.size() - kStderrKept);
  }
}

// The last non-empty line of `text`, at most 300 characters.
std::string last_line(const std::string& text) {
  const auto end = text.find_last_not_of(" \t\r\n");
  if (end == std::string::npos) return {};
  const auto start = text.find_last_of('\n', end);
  const std::string line = text.substr(start == std::string::npos ? 0 : start + 1,
                                       end - (start == std::string::npos ? 0 : start + 1) + 1);
  return line.size() > 300 ? line.substr(0, 297) + "..." : line;
}

struct ChildExit {
  int status = 0;           ///< waitpid's status
  std::string stderr_tail;  ///< the last kStderrKept bytes of its stderr
  int spawn_error = 0;      ///< errno when it could not be started
};

// Runs `argv` (argv[0] the program's path) with stdout to /dev/null and stderr captured; waits.
ChildExit run_child(const std::vector<std::string>& argv) {
  ChildExit out;
  std::array<int, 2> pipe_fds{};
  if (::pipe2(pipe_fds.data(), O_CLOEXEC) != 0) {
    out.spawn_error = errno;
    return out;
  }
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, STDOUT_FILENO, "/dev/null", O_WRONLY, 0);
  posix_spawn_file_actions_adddup2(&actions, pipe_fds[1], STDERR_FILENO);
  std::vector<char*> args;
  for (const auto& a : argv) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  pid_t pid = -1;
  out.spawn_error = ::posix_spawn(&pid, args[0], &actions, nullptr, args.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  ::close(pipe_fds[1]);
  if (out.spawn_error == 0) read_tail(pipe_fds[0], out.stderr_tail);
  ::close(pipe_fds[0]);
  if (out.spawn_error != 0) return out;
  while (::waitpid(pid, &out.status, 0) < 0 && errno == EINTR) {
  }
  return out;
}

}  // namespace

std::vector<std::string> run_plot_script(const std::string& script_name,
                                         const std::vector<std::string>& args) {
  const std::string script = scripts_dir() + "/" + script_name;
  if (!std::filesystem::exists(script))
    return {"figures skipped: " + script + " not found (set AXISBENCH_SCRIPTS)"};
  std::vector<std::string> argv{"/usr/bin/python3", script};
  argv.insert(argv.end(), args.begin(), args.end());
  const ChildExit child = run_child(argv);
  if (child.spawn_error != 0)
    return {fmt::format("figures skipped: cannot start {}: {}", argv[0],
                        std::strerror(child.spawn_error))};
  if (WIFEXITED(child.status) && WEXITSTATUS(child.status) == 0) return {};
  const std::string said = last_line(child.stderr_tail);
  const std::string how = WIFEXITED(child.status)
                              ? fmt::format("exit {}", WEXITSTATUS(child.status))
                              : fmt::format("signal {}", WTERMSIG(child.status));
  std::string note = fmt::format("figures skipped: {} failed ({})", script_name, how);
  if (!said.empty()) note += ": " + said;
  if (said.find("matplotlib") != std::string::npos) note += " (python3-matplotlib installed?)";
  return {note};
}

std::vector<StepResponse> step_responses(const std::vector<double>& t,
                                         const std::vector<double>& target,
                                         const std::vector<double>& y,
                                         const std::vector<bool>& active, double band,
                                         double min_step) {
  std::vector<StepResponse> out;
  const std::size_t n = std::min({t.size(), target.size(), y.size(), active.size()});
  std::size_t i = 1;
  while (i < n) {
    if (!(active[i] && active[i - 1] && std::abs(target[i] - target[i - 1]) > min_step)) {
      ++i;
      continue;
    }
    const std::size_t begin = i;
    std::size_t end = i + 1;  // one past the segment's last row
    while (end < n && active[end] && std::abs(target[end] - target[end - 1]) <= min_step) ++end;
    StepResponse s;
    s.t_s = t[begin];
    s.from = target[begin - 1];
    s.to = target[begin];
    const double span = s.to - s.from;
    const double direction = span > 0 ? 1.0 : -1.0;
    double t10 = NAN, t90 = NAN, peak = 0.0, last_out = NAN;
    for (std::size_t k = begin; k < end; ++k) {
      const double progress = (y[k] - s.from) / span;  // 0 at the old value, 1 at the new
      if (std::isnan(t10) && progress >= 0.1) t10 = t[k];
      if (std::isnan(t90) && progress >= 0.9) t90 = t[k];
      peak = std::max(peak, direction * (y[k] - s.to));
      if (std::abs(y[k] - s.to) > band * std::abs(span)) last_out = t[k];
    }
    s.rise_time_s = std::isfinite(t10) && std::isfinite(t90) ? t90 - t10 : NAN;
    s.overshoot_pct = 100.0 * peak / std::abs(span);
    // Settled when the response ends inside the band: the settling time is when it entered it
    // for good (the row after its last exit), 0 if it never left.
    const bool settled = std::abs(y[end - 1] - s.to) <= band * std::abs(span);
    if (settled) {
      s.settling_time_s = 0.0;
      for (std::size_t k = begin; k < end && std::isfinite(last_out); ++k) {
        if (t[k] > last_out) {
          s.settling_time_s = t[k] - s.t_s;
          break;
        }
      }
    }
    const std::size_t tail = std::max<std::size_t>(1, (end - begin) / 10);
    double sum = 0.0;
    for (std::size_t k = end - tail; k < end; ++k) sum += s.to - y[k];
    s.steady_state_error = sum / static_cast<double>(tail);
    out.push_back(s);
    i = end;
  }
  return out;
}

namespace {

// One node's stream of one message type in can.log: its transfers, its first and last, and
// the transfers its transfer IDs skipped (never on the bus as the bench saw it).
struct Stream {
  std::uint64_t transfers = 0, skipped = 0;
  std::uint64_t first_us = 0, last_us = 0;
  unsigned last_transfer_id = 0;
  double window_s() const { return static_cast<double>(last_us - first_us) * 1e-6; }
  double rate_hz() const {
    return window_s() > 0 ? static_cast<double>(transfers - 1) / window_s() : 0.0;
  }
};
using StreamKey = std::pair<std::uint16_t, std::uint8_t>;  ///< data type ID, source node

void add_transfer(Stream& s, std::uint64_t t_us, unsigned transfer_id) {
  if (s.transfers == 0) s.first_us = t_us;
  // Transfer IDs count modulo 32: a step of more than one is transfers that never arrived; a
  // step of more than 16 is a restart or a repeat, not losses.
  const unsigned gap = (transfer_id - s.last_transfer_id - 1U) & 31U;
  if (s.transfers > 0 && gap <= 16) s.skipped += gap;
  ++s.transfers;
  s.last_us = std::max(s.last_us, t_us);
  s.last_transfer_id = transfer_id;
}

// The message streams of `types` in the candump log `path` (none when there is no log).
std::map<StreamKey, Stream> message_streams(const std::filesystem::path& path,
                                            const std::set<std::uint16_t>& types) {
  std::map<StreamKey, Stream> out;
  std::ifstream in(path);
  if (!in) return out;
  can::CandumpReader reader(in, path.string());
  reader.set_max_errors_kept(0);
  reader.set_give_up_after(100);
  can::CandumpEntry entry;
  while (reader.next(entry)) {
    const can::CanFrame& f = entry.frame;
    if (!f.extended || f.dlc == 0) continue;
    const auto id = dronecan::parse_can_id(f.id);
    if (id.kind != dronecan::TransferKind::kMessage || types.count(id.data_type_id) == 0) continue;
    const auto tail = dronecan::parse_tail_byte(f.data[f.dlc - 1U]);
    if (tail.start_of_transfer)
      add_transfer(out[{id.data_type_id, id.source_node}], f.timestamp_us, tail.transfer_id);
  }
  return out;
}

// Transfers the bench rejected while decoding (the delivered ones are counted beside them).
std::uint64_t rx_rejections(const nlohmann::json& counters) {
  std::uint64_t rejected = 0;
  if (!counters.contains("rx")) return 0;
  for (const auto& [name, value] : counters["rx"].items()) {
    if (name != "frames" && name != "transfers" && name != "single_frame_transfers" &&
        name != "multi_frame_transfers" && name != "anonymous_transfers" &&
        name != "service_requests" && name != "service_responses") {
      rejected += value.get<std::uint64_t>();
    }
  }
  return rejected;
}

// What the bench received of some nodes' streams of one message type: `accepted` of the
// transfers sent over their publishing windows (each node's first message to its last).
struct Received {
  bool in_log = false;  ///< every node's stream is in can.log
  double rate_hz = 0.0, window_s = 0.0;
  std::uint64_t lost = 0;
};

Received received(const std::map<StreamKey, Stream>& streams, std::uint16_t type,
                  const std::set<std::uint8_t>& nodes, double accepted) {
  Received r;
  double on_bus_rate = 0.0, seen = 0.0, sent = 0.0;
  for (const auto node : nodes) {
    const auto s = streams.find({type, node});
    if (s == streams.end() || s->second.transfers < 2) return r;
    on_bus_rate += s->second.rate_hz();
    r.window_s = std::max(r.window_s, s->second.window_s());
    seen += static_cast<double>(s->second.transfers);
    sent += static_cast<double>(s->second.transfers + s->second.skipped);
  }
  r.in_log = !nodes.empty();
  // Frames on the bus that the bench could not reassemble or decode count as lost too.
  r.rate_hz = on_bus_rate * std::min(1.0, accepted / seen);
  r.lost = static_cast<std::uint64_t>(std::max(0.0, sent - accepted));
  return r;
}

// What the rates of message_rates() are over, in words.
std::string messages_window(bool imu_in_log, bool esc_in_log) {
  const std::string window =
      "each node's publishing window (its first to its last message in "
      "can.log)";
  const std::string steps = "the session's steps (no stream in a whole can.log)";
  if (imu_in_log && esc_in_log) return window;
  if (!imu_in_log && !esc_in_log) return steps;
  return fmt::format("{} for {}, {} for {}", window, imu_in_log ? "RawIMU" : "ESC Status", steps,
                     imu_in_log ? "ESC Status" : "RawIMU");
}

// RawIMU and ESC Status: rate and losses over each node's publishing window, so the seconds
// before a node had its ID are not taken for losses. Without a whole can.log: the rates over
// the session's steps, and only the losses the bench counted itself.
nlohmann::json message_rates(const std::filesystem::path& dir, const nlohmann::json& session,
                             const SessionTable& csv) {
  const auto& c = session["counters"];
  const auto& can = session["config"]["can"];
  const auto imu_type = can.value("id_raw_imu", std::uint16_t{1003});
  const auto esc_type = can.value("id_esc_status", std::uint16_t{1034});
  const bool log_whole =
      c.value("frames_dropped_by_recorder", 0) == 0 && c.value("frames_not_written", 0) == 0;
  const auto streams = log_whole ? message_streams(dir / "can.log", {imu_type, esc_type})
                                 : std::map<StreamKey, Stream>{};
  std::set<std::uint8_t> esc_nodes;
  for (const auto& id : can["esc_node_ids"]) esc_nodes.insert(id.get<std::uint8_t>());
  const double escs = std::max(1.0, static_cast<double>(can["esc_node_ids"].size()));
  const Received imu = received(streams, imu_type, {can.value("imu_node_id", std::uint8_t{0})},
                                c.value("raw_imu", 0.0));
  const Received esc = received(streams, esc_type, esc_nodes, c.value("esc_status", 0.0));
  // Without the log: over the steps' time (the counters cover every step, whatever part of
  // session.csv is left), the CSV's span only without a step count.
  const auto& config = session["config"];
  const double step_s = config.contains("control") ? config["control"].value("step_s", 0.0) : 0.0;
  const double steps = c.value("steps", 0.0);
  const double span_s = steps > 0 && step_s > 0 ? steps * step_s
                        : csv.rows > 1          ? csv.at("t_s").back() - csv.at("t_s").front()
                                                : 0.0;
  const auto per_s = [span_s](double n) { return span_s > 0 ? n / span_s : 0.0; };
  nlohmann::json m;
  m["imu_nominal_hz"] = config["imu"].value("rate_hz", 200.0);
  m["imu_rate_hz"] = imu.in_log ? imu.rate_hz : per_s(c.value("raw_imu", 0.0));
  m["imu_window_s"] = imu.in_log ? imu.window_s : span_s;
  m["imu_lost"] = imu.in_log ? imu.lost : c.value("imu_lost_samples", std::uint64_t{0});
  m["esc_status_nominal_hz"] = can.value("esc_status_hz", 50.0);
  m["esc_status_rate_hz"] =
      esc.in_log ? esc.rate_hz / escs : per_s(c.value("esc_status", 0.0)) / escs;
  m["esc_status_window_s"] = esc.in_log ? esc.window_s : span_s;
  m["esc_status_lost"] = esc.in_log ? nlohmann::json(esc.lost) : nlohmann::json(nullptr);
  m["window"] = messages_window(imu.in_log, esc.in_log);
  m["decode_rejections"] = rx_rejections(c);
  m["decode_errors"] = c.value("decode_errors", 0);
  return m;
}

// session.json as an object; an empty one when there is none.
nlohmann::json read_session_object(const std::filesystem::path& dir) {
  nlohmann::json session = nlohmann::json::object();
  if (std::filesystem::exists(dir / "session.json")) session = read_json_file(dir / "session.json");
  if (!session.is_object())
    throw SessionFileError((dir / "session.json").string() + ": not a JSON object (" +
                           std::string(session.type_name()) + ")");
  return session;
}

// What the rows give: the closed loop's metrics by the session's own code (so both give the
// same figures), the disturbance estimate (against the truth when there is one), and every
// row's lateness.
struct RowFigures {
  SessionMetrics metrics;
  nlohmann::json disturbance;
  std::vector<double> lateness;
};

RowFigures row_figures(const SessionTable& csv, const std::vector<bool>& closed, bool truth) {
  RowFigures f;
  MaxRms dist, dist_error;
  double dist_sum = 0.0, dist_error_sum = 0.0;
  for (std::size_t r = 0; r < csv.rows; ++r) {
    if (csv.has("loop_late_us")) f.lateness.push_back(csv.at("loop_late_us")[r]);
    if (!closed[r]) continue;
    SessionRow row;
    row.state = SessionState::kClosedLoop;
    row.err_est_rad = csv.at("err_est_rad")[r];
    row.err_meas_rad = csv.at("err_meas_rad")[r];
    row.u_cmd_nm = csv.at("u_cmd_nm")[r];
    row.u_ref_nm = csv.at("u_ref_nm")[r];
    row.u_sat = csv.at("u_sat")[r] != 0.0;
    row.ref_angle_rad = csv.at("ref_angle_rad")[r];
    if (truth) row.true_angle_rad = csv.at("true_angle_rad")[r];
    f.metrics.add(row, truth);
    const double d = csv.at("dist_est_nm")[r];
    dist.add(d);
    dist_sum += d;
    if (truth) {
      const double e = d - csv.at("true_dist_nm")[r];
      dist_error.add(e);
      dist_error_sum += e;
    }
  }
  const double n = static_cast<double>(std::max<std::uint64_t>(f.metrics.closed_loop_steps, 1));
  f.disturbance = {{"mean_nm", dist_sum / n}, {"rms_nm", dist.rms()}};
  if (truth)
    f.disturbance["error_vs_truth"] = {{"mean_nm", dist_error_sum / n},
                                       {"rms_nm", dist_error.rms()},
                                       {"max_nm", dist_error.max_abs}};
  return f;
}

// A missing session.json, a truncated session.csv, a session that never finished, and files
// that disagree on the end state.
nlohmann::json record_warnings(const nlohmann::json& session, const SessionTable& csv,
                               std::uint64_t rows_recorded, const std::string& json_end_state,
                               const std::string& csv_last_state) {
  nlohmann::json warnings = nlohmann::json::array();
  if (session.empty()) warnings.push_back("no session.json: end state taken from session.csv");
  if (csv.torn_last_line || rows_recorded > csv.rows) {
    const auto& t = csv.at("t_s");
    std::string w = csv.rows ? fmt::format("session.csv is truncated at t = {:.3f} s (row {})",
                                           t.back(), csv.rows)
                             : std::string("session.csv is truncated before its first row");
    if (csv.torn_last_line) w += ", its last line cut mid-line and skipped";
    if (rows_recorded > csv.rows)
      w += fmt::format("; session.json counts {} rows written, {} are there", rows_recorded,
                       csv.rows);
    warnings.push_back(w + ": figures are over the rows present");
  }
  if (json_end_state == "running") {
    warnings.push_back(
        "the session never finished (killed?): session.json still says end state 'running', "
        "with no end-of-session counters; figures are over the rows present");
  } else if (!json_end_state.empty() && json_end_state != csv_last_state) {
    warnings.push_back(fmt::format(
        "session.json and session.csv disagree: end state '{}' in session.json, '{}' in the last "
        "row of session.csv",
        json_end_state, csv_last_state));
  }
  return warnings;
}

// What the files say of how the session ended. The end state is session.json's (the session's
// own word); the CSV's last row is checked against it, and a session cut short is said plainly.
nlohmann::json record_state_json(const nlohmann::json& session, const SessionTable& csv) {
  nlohmann::json j;
  const std::string csv_last_state = csv.rows ? csv.state.back() : "empty";
  const auto json_end = session.find("end_state");
  const std::string json_end_state =
      json_end != session.end() && json_end->is_string() ? json_end->get<std::string>() : "";
  j["end_state"] = json_end_state.empty() ? csv_last_state : json_end_state;
  j["csv_last_state"] = csv_last_state;
  const auto abort_reason = session.find("abort_reason");
  j["abort_reason"] = abort_reason != session.end() && abort_reason->is_string()
                          ? *abort_reason
                          : nlohmann::json(nullptr);
  j["torn_last_line"] = csv.torn_last_line;
  j["rows"] = csv.rows;
  const std::uint64_t rows_recorded =
      session.contains("counters") && session["counters"].is_object()
          ? session["counters"].value("rows_written", std::uint64_t{0})
          : 0;
  j["rows_recorded"] = rows_recorded;
  j["truncated"] = csv.torn_last_line || rows_recorded > csv.rows;
  j["last_row_t_s"] = csv.rows ? number_or_null(csv.at("t_s").back()) : nlohmann::json(nullptr);
  j["never_finished"] = json_end_state == "running";
  j["warnings"] = record_warnings(session, csv, rows_recorded, json_end_state, csv_last_state);
  return j;
}

// The steps of the target and the response to each (the true angle when there is one).
nlohmann::json steps_json(const SessionTable& csv, const std::vector<bool>& closed,
                          const std::string& response) {
  nlohmann::json steps = nlohmann::json::array();
  for (const auto& s :
       step_responses(csv.at("t_s"), csv.at("target_rad"), csv.at(response), closed)) {
    steps.push_back({{"t_s", s.t_s},
                     {"from_rad", s.from},
                     {"to_rad", s.to},
                     {"rise_time_s", number_or_null(s.rise_time_s)},
                     {"overshoot_pct", s.overshoot_pct},
                     {"settling_time_s", number_or_null(s.settling_time_s)},
                     {"steady_state_error_rad", s.steady_state_error}});
  }
  return steps;
}

nlohmann::json lateness_json(const std::vector<double>& lateness, const nlohmann::json& session) {
  return {
      {"lateness_p50_us", number_or_null(percentile(lateness, 0.5))},
      {"lateness_p99_us", number_or_null(percentile(lateness, 0.99))},
      {"lateness_max_us",
       number_or_null(lateness.empty() ? NAN
                                       : *std::max_element(lateness.begin(), lateness.end()))},
      {"overruns", session.contains("counters") ? session["counters"].value("overruns", 0) : 0}};
}

nlohmann::json build_report(const std::filesystem::path& dir) {
  const SessionTable csv = read_session_csv(dir / "session.csv", true);
  const nlohmann::json session = read_session_object(dir);
  const bool truth = csv.has("true_angle_rad");
  std::vector<bool> closed(csv.rows);
  for (std::size_t r = 0; r < csv.rows; ++r)
    closed[r] = csv.state[r] == state_name(SessionState::kClosedLoop);
  const RowFigures figures = row_figures(csv, closed, truth);

  nlohmann::json j;
  j["session"] = dir.filename().string();
  j["kind"] = session.value("kind", "?");
  j["label"] = dir.filename().string();
  j["controller"] =
      session.contains("controller") ? session["controller"] : nlohmann::json::object();
  j.update(record_state_json(session, csv));
  j["metrics"] = figures.metrics.to_json();
  j["disturbance_estimate"] = figures.disturbance;
  const std::string response = truth ? "true_angle_rad" : "est_angle_rad";
  j["steps"] = steps_json(csv, closed, response);
  j["step_response_of"] = response;
  // The bench as a DroneCAN node: the nodes on the bus and the allocation / service counters.
  if (session.contains("dronecan")) j["dronecan"] = session["dronecan"];
  j["timing"] = lateness_json(figures.lateness, session);
  // Message rates and losses (sessions on a bus only).
  if (session.contains("counters") && session["counters"].contains("raw_imu"))
    j["messages"] = message_rates(dir, session, csv);
  return j;
}

}  // namespace

nlohmann::json session_report(const std::filesystem::path& dir) {
  try {
    return build_report(dir);
  } catch (const nlohmann::json::exception& e) {
    // Valid JSON of the wrong shape (a key of the wrong type): bad input, named.
    throw SessionFileError((dir / "session.json").string() +
                           ": unexpected content (edited or from another program?): " + e.what());
  }
}

namespace {

// The title, what the session was and how it ended, and the warnings of its files.
std::string header_md(const nlohmann::json& r) {
  std::string md = fmt::format("# Session {}\n\n", r["session"].get<std::string>());
  md += fmt::format(
      "- kind: {}, controller: {}\n- end state: **{}**{}\n- closed-loop steps: {}\n\n",
      r["kind"].get<std::string>(), r["controller"].value("name", "?"),
      r["end_state"].get<std::string>(),
      r["abort_reason"].is_null() ? "" : ", reason: " + r["abort_reason"].get<std::string>(),
      r["metrics"]["closed_loop_steps"].get<std::uint64_t>());
  if (r.contains("warnings") && !r["warnings"].empty()) {
    for (const auto& w : r["warnings"]) md += "> **Warning:** " + w.get<std::string>() + "\n>\n";
    md += "\n";
  }
  return md;
}

std::string tracking_md(const nlohmann::json& m) {
  std::string md =
      "## Tracking errors (closed loop)\n\n| error | max (rad) | RMS (rad) |\n|---|---|---|\n";
  md += fmt::format("| estimated `err_est` | {:.5f} | {:.5f} |\n",
                    m["err_est_max_rad"].get<double>(), m["err_est_rms_rad"].get<double>());
  md += fmt::format("| measured `err_meas` | {:.5f} | {:.5f} |\n",
                    m["err_meas_max_rad"].get<double>(), m["err_meas_rms_rad"].get<double>());
  if (m.contains("err_true_max_rad")) {
    md += fmt::format("| true (emulator) | {:.5f} | {:.5f} |\n",
                      m["err_true_max_rad"].get<double>(), m["err_true_rms_rad"].get<double>());
  }
  return md;
}

std::string steps_md(const nlohmann::json& r) {
  std::string md = fmt::format("\n## Steps of the target (response: `{}`)\n\n",
                               r["step_response_of"].get<std::string>());
  md +=
      "| t (s) | from → to (rad) | rise 10–90 % (s) | overshoot (%) | settling 2 % (s) | "
      "steady-state error (rad) |\n|---|---|---|---|---|---|\n";
  for (const auto& s : r["steps"]) {
    md += fmt::format("| {:.2f} | {:+.3f} → {:+.3f} | {} | {:.1f} | {} | {:+.5f} |\n",
                      s["t_s"].get<double>(), s["from_rad"].get<double>(),
                      s["to_rad"].get<double>(), fmt_or_dash(s["rise_time_s"], "{:.3f}"),
                      s["overshoot_pct"].get<double>(), fmt_or_dash(s["settling_time_s"], "{:.3f}"),
                      s["steady_state_error_rad"].get<double>());
  }
  return md;
}

std::string command_md(const nlohmann::json& m, const nlohmann::json& d) {
  std::string md = "\n## Command and disturbance\n\n| figure | value |\n|---|---|\n";
  md += fmt::format(
      "| peak command (N·m) | {:.4f} |\n| RMS command (N·m) | {:.4f} |\n| saturated fraction | "
      "{:.4f} |\n",
      m["u_cmd_peak_nm"].get<double>(), m["u_cmd_rms_nm"].get<double>(),
      m["u_sat_fraction"].get<double>());
  md += fmt::format(
      "| disturbance estimate mean (N·m) | {:+.4f} |\n| disturbance estimate RMS (N·m) | {:.4f} "
      "|\n",
      d["mean_nm"].get<double>(), d["rms_nm"].get<double>());
  if (d.contains("error_vs_truth")) {
    md += fmt::format("| estimate − truth, mean / RMS (N·m) | {:+.4f} / {:.4f} |\n",
                      d["error_vs_truth"]["mean_nm"].get<double>(),
                      d["error_vs_truth"]["rms_nm"].get<double>());
  }
  return md;
}

// The message rates and losses (report.json's "messages").
std::string messages_md(const nlohmann::json& msg) {
  std::string md = fmt::format(
      "\n## Bus\n\nRates and losses over {}; lost: transfers sent (transfer IDs seen and "
      "skipped) that the bench did not receive whole.\n\n| figure | value |\n|---|---|\n",
      msg["window"].get<std::string>());
  md += fmt::format(
      "| RawIMU rate (Hz) / nominal / lost, over (s) | {:.1f} / {:g} / {} over {:.2f} |\n"
      "| ESC Status rate per ESC (Hz) / nominal / lost, over (s) | {:.1f} / {:g} / {} over "
      "{:.2f} |\n| decode rejections / undecodable | {} / {} |\n",
      msg["imu_rate_hz"].get<double>(), msg["imu_nominal_hz"].get<double>(),
      fmt_or_dash(msg["imu_lost"], "{:.0f}"), msg["imu_window_s"].get<double>(),
      msg["esc_status_rate_hz"].get<double>(), msg["esc_status_nominal_hz"].get<double>(),
      fmt_or_dash(msg["esc_status_lost"], "{:.0f}"), msg["esc_status_window_s"].get<double>(),
      msg["decode_rejections"].get<std::uint64_t>(), msg["decode_errors"].dump());
  return md;
}

// The bench node's allocation and service counters, as rows of the Bus table.
std::string dronecan_counters_md(const nlohmann::json& dc) {
  const auto n = [&](const char* key) { return dc.value(key, std::uint64_t{0}); };
  return fmt::format(
      "| allocations / requests / held for discovery | {} / {} / {} |\n"
      "| service calls sent / answered / unanswered | {} / {} / {} |\n"
      "| responses from the wrong node / unsolicited / wrong transfer ID | {} / {} / {} |\n"
      "| requests served (GetNodeInfo) / not served | {} / {} |\n"
      "| service frames of unknown type / for other nodes | {} / {} |\n"
      "| allocation unique ID changed mid-exchange / conflicts | {} / {} |\n"
      "| frames claiming the bench's node ID | {} |\n",
      n("allocations"), n("allocation_requests"), n("allocation_held"), n("service_requests_sent"),
      n("service_answered"), n("service_unanswered"), n("service_wrong_node"),
      n("service_unsolicited"), n("service_wrong_transfer_id"), n("node_info_served"),
      n("requests_unserved"), n("service_unknown_type"), n("service_not_for_us"),
      n("allocation_unique_id_changed"), n("allocation_conflicts"), n("own_id_claims"));
}

// Every node seen on the bus, a row each (nothing when there was none).
std::string nodes_md(const nlohmann::json& nodes) {
  if (nodes.empty()) return "";
  std::string md =
      "\n| node | ID from | role | name | sw / hw | unique ID | health | restarts |\n"
      "|---|---|---|---|---|---|---|---|\n";
  const auto text = [](const nlohmann::json& v) {
    return v.is_null() ? std::string("—") : v.is_string() ? v.get<std::string>() : v.dump();
  };
  for (const auto& node : nodes) {
    md += fmt::format("| {} | {} | {} | {} | {} / {} | {} | {} | {} |\n", node["node_id"].dump(),
                      text(node["origin"]), text(node["role"]), text(node["name"]),
                      text(node["software_version"]), text(node["hardware_version"]),
                      text(node["unique_id"]), text(node["health"]), node["restarts"].dump());
  }
  return md;
}

std::string timing_md(const nlohmann::json& tm) {
  return fmt::format(
      "\n## Loop timing\n\n| lateness p50 (µs) | p99 (µs) | max (µs) | overruns "
      "|\n|---|---|---|---|\n| {} | {} | {} | {} |\n",
      fmt_or_dash(tm["lateness_p50_us"], "{:.0f}"), fmt_or_dash(tm["lateness_p99_us"], "{:.0f}"),
      fmt_or_dash(tm["lateness_max_us"], "{:.0f}"), tm["overruns"].dump());
}

// report.md: report.json's sections as tables, then the figures.
std::string markdown(const nlohmann::json& r) {
  std::string md = header_md(r) + tracking_md(r["metrics"]) + steps_md(r) +
                   command_md(r["metrics"], r["disturbance_estimate"]);
  if (r.contains("messages")) md += messages_md(r["messages"]);
  if (r.contains("dronecan")) {
    if (!r.contains("messages")) md += "\n## Bus\n\n| figure | value |\n|---|---|\n";
    md += dronecan_counters_md(r["dronecan"]["counters"]) + nodes_md(r["dronecan"]["nodes"]);
  }
  md += timing_md(r["timing"]);
  md +=
      "\n![tracking](tracking.png)\n![disturbance](disturbance.png)\n![command](command.png)\n!["
      "lateness](lateness.png)\n";
  return md;
}

void write_text(const std::filesystem::path& path, const std::string& text) {
  std::ofstream out(path);
  out << text;
  if (!out) throw std::runtime_error("cannot write " + path.string());
}

}  // namespace

std::vector<std::string> write_session_report(const std::filesystem::path& dir,
                                              const std::filesystem::path& out_dir, bool figures) {
  const auto out = out_dir.empty() ? dir : out_dir;
  std::filesystem::create_directories(out);
  const auto r = session_report(dir);
  write_json_atomically(out / "report.json", r);
  write_text(out / "report.md", markdown(r));
  if (!figures) return {};
  return run_plotter({dir.string(), "--figures", out.string()});
}

std::vector<std::string> write_comparison_report(const std::vector<std::filesystem::path>& dirs,
                                                 const std::filesystem::path& out_dir,
                                                 bool figures) {
  std::filesystem::create_directories(out_dir);
  std::vector<std::string> notes;
  nlohmann::json all = nlohmann::json::array();
  std::string md =
      "# Session comparison\n\n| session | controller | gains | err_est max / RMS (rad) | err_meas "
      "RMS (rad) | err_true max / RMS (rad) | peak u (N·m) | saturated | end "
      "|\n|---|---|---|---|---|---|---|---|---|\n";
  for (const auto& dir : dirs) {
    for (auto& n : write_session_report(dir, dir, figures)) notes.push_back(n);
    const auto r = session_report(dir);
    all.push_back(r);
    const auto& c = r["controller"];
    std::string gains;
    if (c.contains("feedback")) {
      gains = fmt::format("pred {} fb {} guid {}", c["predictor"]["gamma"].dump(),
                          c["feedback"]["gamma"].dump(), c["guidance"]["gamma"].dump());
    } else if (c.contains("gains")) {
      gains = c["gains"].dump();
    }
    const auto& m = r["metrics"];
    md += fmt::format("| {} | {} | {} | {:.5f} / {:.5f} | {:.5f} | {} | {:.3f} | {:.3f} | {} |\n",
                      r["label"].get<std::string>(), c.value("name", "?"), gains,
                      m["err_est_max_rad"].get<double>(), m["err_est_rms_rad"].get<double>(),
                      m["err_meas_rms_rad"].get<double>(),
                      m.contains("err_true_max_rad")
                          ? fmt::format("{:.5f} / {:.5f}", m["err_true_max_rad"].get<double>(),
                                        m["err_true_rms_rad"].get<double>())
                          : "—",
                      m["u_cmd_peak_nm"].get<double>(), m["u_sat_fraction"].get<double>(),
                      r["end_state"].get<std::string>());
  }
  md += "\n![errors](errors_overlay.png)\n";
  write_json_atomically(out_dir / "report.json", {{"sessions", all}});
  write_text(out_dir / "report.md", md);
  if (figures) {
    std::vector<std::string> args{"--compare", out_dir.string()};
    for (const auto& d : dirs) args.push_back(d.string());
    for (auto& n : run_plotter(args)) notes.push_back(n);
  }
  return notes;
}

}  // namespace axisbench::bench
