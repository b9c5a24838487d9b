#include "axisbench/procedures/session_runner.hpp"

#include <sched.h>
#include <sys/mman.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstring>
#include <fstream>

#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <spdlog/spdlog.h>

#include "axisbench/platform/interface_lock.hpp"
#include "axisbench/platform/threads.hpp"
#include "axisbench/procedures/simulation.hpp"
#include "axisbench/record/session_files.hpp"
#include "axisbench/session/bench_session.hpp"
#include "axisbench/session/node_report.hpp"
#include "axisbench/session/profile.hpp"
#include "axisbench/session/session_budget.hpp"
#include "axisbench/session/session_checks.hpp"
#include "axisbench/transport/socketcan.hpp"

namespace axisbench::bench {
namespace {

// Asks for real-time scheduling; says plainly what the system refused.
std::vector<std::string> request_realtime(int cpu) {
  std::vector<std::string> notes;
  if (mlockall(MCL_CURRENT | MCL_FUTURE) != 0) {
    notes.push_back(fmt::format("--rt: mlockall refused ({}): page faults may delay steps",
                                std::strerror(errno)));
  } else {
    notes.push_back("--rt: memory locked (mlockall)");
  }
  sched_param sp{};
  sp.sched_priority = 80;
  if (sched_setscheduler(0, SCHED_FIFO, &sp) != 0) {
    notes.push_back(
        fmt::format("--rt: SCHED_FIFO priority 80 refused ({}): running with normal "
                    "scheduling (needs root or CAP_SYS_NICE / rtprio in limits.conf)",
                    std::strerror(errno)));
  } else {
    notes.push_back("--rt: SCHED_FIFO priority 80");
  }
  // The deadline's wake-up from idle, as cyclictest has it by default (see threads.hpp).
  notes.push_back(hold_cpu_wakeup_latency(0));
  const long cpus = sysconf(_SC_NPROCESSORS_ONLN);
  const int chosen = cpu >= 0 ? cpu : static_cast<int>(cpus - 1);
  cpu_set_t set;
  CPU_ZERO(&set);
  CPU_SET(static_cast<unsigned>(chosen), &set);
  if (sched_setaffinity(0, sizeof set, &set) != 0) {
    notes.push_back(fmt::format("--rt: CPU {} refused ({})", chosen, std::strerror(errno)));
  } else {
    notes.push_back(fmt::format("--rt: pinned to CPU {}; other threads on CPUs {}", chosen,
                                fmt::join(reserve_loop_cpu(chosen), ",")));
  }
  return notes;
}

class ThreadsAtStart final : public SessionStartObserver {
 public:
  explicit ThreadsAtStart(nlohmann::json& out) : out_(out) {}
  void rig_started() override { out_ = threads_json(current_tid()); }

 private:
  nlohmann::json& out_;
};

std::string outcome_name(SessionOutcome o) {
  switch (o) {
    case SessionOutcome::kCompleted:
      return "completed";
    case SessionOutcome::kAborted:
      return "aborted";
    case SessionOutcome::kRefused:
      return "refused";
  }
  return "?";
}

std::string utc_now() {
  const std::time_t now = std::time(nullptr);
  std::tm utc{};
  gmtime_r(&now, &utc);
  char text[32];
  std::strftime(text, sizeof text, "%Y-%m-%dT%H:%M:%SZ", &utc);
  return text;
}

}  // namespace

std::optional<Calibration> read_calibration(const std::string& path) {
  std::error_code ec;
  if (std::filesystem::exists(path, ec) && !std::filesystem::is_regular_file(path, ec)) {
    throw std::runtime_error(
        "calibration file " + path +
        " is not a regular file (a directory?); give session.calibration_file a file path");
  }
  std::ifstream in(path);
  if (!in) {
    if (!std::filesystem::exists(path)) return std::nullopt;
    throw std::runtime_error("calibration file " + path + " exists but cannot be read");
  }
  nlohmann::json j;
  try {
    in >> j;
  } catch (const nlohmann::json::exception& e) {
    throw std::runtime_error("calibration file " + path + " is not valid JSON (half-written?): " +
                             e.what() + "; run `axisbench calibrate` again or remove it");
  }
  Calibration c;
  for (const char* key : {"gyro_bias_rad_s", "accel_level_rad"}) {
    if (!j.contains(key) || !j[key].is_number() || !std::isfinite(j[key].get<double>())) {
      throw std::runtime_error("calibration file " + path + " lacks a finite number '" + key +
                               "'; run `axisbench calibrate` again or remove it");
    }
  }
  c.gyro_bias_rad_s = j["gyro_bias_rad_s"].get<double>();
  c.accel_level_rad = j["accel_level_rad"].get<double>();
  c.written_at = j.value("written_at", "");
  return c;
}

void write_calibration(const std::string& path, const Calibration& c) {
  const std::filesystem::path p(path);
  if (p.has_parent_path()) std::filesystem::create_directories(p.parent_path());
  write_json_atomically(p, {{"gyro_bias_rad_s", c.gyro_bias_rad_s},
                            {"accel_level_rad", c.accel_level_rad},
                            {"written_at", c.written_at},
                            {"software_version", software_version()}});
}

ProcedureResult run_session(const RunOptions& o, const OperatorSignals& signals,
                            const std::function<void(Recorder&)>& on_recorder) {
  ProcedureOutput& output = output_or_silent(o.output);
  Config config = o.config;
  validate(config);
  const bool builtin = o.can_interface.empty();
  const bool loopback = o.can_interface == kLoopbackInterface;
  if (loopback && (o.calibrate_only || o.director != nullptr)) {
    throw std::invalid_argument("--can loopback has no rig behind it: only `run` (a dry run)");
  }
  if (!builtin && !o.faults.empty()) {
    throw std::invalid_argument(
        "--fault acts on the built-in emulator; with --can, give the faults "
        "to plant-emulator");
  }
  if (!builtin && o.virtual_clock) {
    throw std::invalid_argument("--virtual-clock needs the built-in emulator (no --can)");
  }
  const std::string profile_spec =
      !o.profile_spec.empty()
          ? o.profile_spec
          : default_profile_spec(config.control.controller, config.safety.tracking_error_limit_rad);
  // Refuse bad input (duration, profile, faults, config) before any folder or motor.
  check_session_input(config, {profile_spec, o.duration_s, o.faults, o.calibrate_only, !loopback,
                               builtin && allocates_on_cold_bus(config)});
  std::vector<emulator::FaultSpec> faults;
  for (const auto& f : o.faults) faults.push_back(emulator::parse_fault(f));

  SessionPlan plan;
  plan.config = config;
  plan.profile_spec = profile_spec;
  plan.duration_s = o.duration_s;
  plan.armed = !loopback && (builtin || o.arm);  // the built-in emulator arms by default
  // One session per CAN interface: held to the return (or the process's end, however it ends).
  // A dry run takes it too: its zero RawCommands between an armed run's would stop its motors.
  std::unique_ptr<InterfaceLock> interface_lock;
  if (!builtin && !loopback) {
    interface_lock = std::make_unique<InterfaceLock>(
        o.can_interface, o.calibrate_only ? "calibrate" : (plan.armed ? "run --arm" : "run"));
  }
  plan.calibrate_only = o.calibrate_only;
  plan.director = o.director;
  if (o.watcher != nullptr) plan.row_sink = &o.watcher->row_sink();

  std::optional<Calibration> calibration;
  std::string prearm_problem;
  try {
    if (!o.calibrate_only) calibration = read_calibration(config.session.calibration_file);
  } catch (const std::runtime_error& e) {
    prearm_problem = e.what();
  }
  if (calibration) plan.accel_level_offset_rad = calibration->accel_level_rad;

  std::unique_ptr<LoopClock> clock;
  const RealLoopClock* real_clock = nullptr;  // for what its wake-ahead spun, in session.json
  if (o.virtual_clock) {
    clock = std::make_unique<VirtualLoopClock>();
  } else {
    auto real = std::make_unique<RealLoopClock>(
        static_cast<std::uint64_t>(std::llround(config.session.wake_ahead_s * 1e6)));
    real_clock = real.get();
    clock = std::move(real);
  }
  // Before the session folder: a SocketCAN interface that is missing, down, not CAN or at
  // another bitrate is refused (transport::CanInterfaceError) with nothing left behind.
  std::unique_ptr<RigConnection> rig = builtin    ? make_builtin_rig(config, faults, *clock)
                                       : loopback ? make_loopback_rig(*clock)
                                                  : make_socketcan_rig(config, o.can_interface);
  const auto dir = make_session_dir(
      o.out_dir, o.label.empty() && o.calibrate_only ? "calibrate" : o.label, "logs", o.force);
  const devices::Mixer mixer(mixer_params(config));

  RecorderOptions ro;
  ro.dir = dir;
  ro.motor_count = mixer.motor_count();
  ro.with_truth = rig->has_truth();
  ro.can_interface = builtin ? "inproc" : o.can_interface;
  ro.frame_time_offset_us =
      static_cast<std::int64_t>(transport::wall_us()) - static_cast<std::int64_t>(clock->now_us());
  ro.status_line = !o.quiet;
  ro.status_hz = config.session.status_line_hz;
  ro.wait_when_full = o.virtual_clock;  // no deadline to keep: never lose a row or a frame
  // Pre-arm: room on the disk for the whole planned session (checked before the recorder
  // opens its files).
  const double session_s =
      o.calibrate_only ? config.safety.checks_timeout_s + config.session.calibration_s +
                             config.session.zero_hold_s
                       : o.duration_s + config.session.spool_down_s + config.session.zero_hold_s;
  if (auto problem =
          disk_space_problem(dir, estimate_session_disk(config, session_s, ro.motor_count,
                                                        ro.with_truth, ro.can_interface));
      problem && prearm_problem.empty())
    prearm_problem = *problem;
  Recorder recorder(ro);
  if (on_recorder) on_recorder(recorder);
  // Old key names and the like: the command line printed them when it loaded the config.
  for (const auto& warning : config.warnings) recorder.logger()->warn("{}", warning);
  // The interface's set-up, and at pre-arm what in it may stop the session later (a bus-off
  // that never recovers, a tx queue too short for the step's burst).
  if (const transport::CanLinkVerdict* link = rig->interface_check()) {
    recorder.logger()->info("interface {}", link->summary);
    for (const auto& warning : link->warnings) {
      recorder.logger()->warn("{}", warning);
      output.warn(fmt::format("! {}\n", warning));
    }
  }
  // The built-in emulator's IMU noise is the config's; a rig's is measured by its calibration
  // (BenchSession warns then).
  if (auto warning =
          o.calibrate_only || !builtin ? std::nullopt : gyro_drift_warning(config, o.duration_s)) {
    recorder.logger()->warn("{}", *warning);
    output.warn(fmt::format("! {}\n", *warning));
  }

  nlohmann::json j;
  j["kind"] = !o.kind.empty() ? o.kind : (o.calibrate_only ? "calibrate" : "run");
  j["software_version"] = software_version();
  j["started_at"] = utc_now();
  j["rig"] = rig->description();
  if (const transport::CanLinkVerdict* link = rig->interface_check())
    j["can_interface"] = {{"summary", link->summary}, {"warnings", link->warnings}};
  j["armed"] = plan.armed;
  j["profile"] = profile_spec;
  j["duration_s"] = o.duration_s;
  j["faults"] = o.faults;
  j["seed"] = config.session.seed;
  j["virtual_clock"] = o.virtual_clock;
  j["config"] = config_to_json(config);
  // The keys whose values above were derived (the other form of each eigenvalue set), not given.
  j["config_derived"] = derived_config_keys(config);
  j["end_state"] = "running";
  j["abort_reason"] = nullptr;
  j["calibration_file"] = {{"path", config.session.calibration_file},
                           {"loaded", calibration.has_value()},
                           {"accel_level_rad", calibration ? calibration->accel_level_rad : 0.0}};

  // Every thread of the process as the kernel schedules it, once all are running.
  ThreadsAtStart threads_at_start(j["threads"]);
  plan.on_started = &threads_at_start;
  BenchSession session(plan, *clock, *rig, &recorder, &signals);
  j["controller"] = controller_design_json(session.controller());
  // Written now, so a killed session still leaves a parseable session.json.
  write_json_atomically(dir / "session.json", j);
  // Room for the final session.json (8x its start size), whatever the recorder does to the disk.
  DiskReserve json_reserve(dir / ".session.json.reserve", 8 * j.dump(2).size() + 4096);
  if (o.watcher != nullptr) o.watcher->session_started(dir, config);

  if (o.realtime) {
    for (const auto& note : request_realtime(o.cpu)) {
      recorder.logger()->warn("{}", note);
      output.warn(note + '\n');
    }
  }
  SessionResult result;
  double wall_s = 0.0;
  if (!prearm_problem.empty()) {
    result.outcome = SessionOutcome::kRefused;
    result.end_state = SessionState::kDisarmed;
    result.reason = "pre-arm check refused: " + prearm_problem;
    result.reason_t_s = 0.0;
    recorder.logger()->error("{}", result.reason);
    output.warn(fmt::format("! {}\n", result.reason));
  } else {
    if (!calibration && !o.calibrate_only) {
      recorder.event(0, EventLevel::kInfo,
                     "no calibration file at {}: accelerometer level offset 0",
                     config.session.calibration_file);
    }
    const auto wall_start = std::chrono::steady_clock::now();
    result = session.run();
    wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall_start).count();
  }
  recorder.stop();
  if (recorder.write_failed() && result.outcome == SessionOutcome::kCompleted) {
    // The last flush (after the loop's last check) failed: the record is incomplete.
    result.outcome = SessionOutcome::kAborted;
    result.reason = "the recorder cannot write the session files (disk full?)";
    result.reason_t_s = session.session_time_s();
    output.warn(fmt::format("! {}\n", result.reason));
  }

  const auto& rc = recorder.counters();
  const auto& node = session.node();
  nlohmann::json rx = nlohmann::json::object();
  for (const auto& [name, value] : node.rx_counters().named()) rx[std::string(name)] = value;
  const auto& bus = node.bus().counters();
  const auto& nc = node.counters();
  j["end_state"] = std::string(state_name(result.end_state));
  j["outcome"] = outcome_name(result.outcome);
  j["abort_reason"] =
      result.reason.empty() ? nlohmann::json(nullptr) : nlohmann::json(result.reason);
  j["abort_time_s"] =
      result.reason.empty() ? nlohmann::json(nullptr) : nlohmann::json(result.reason_t_s);
  j["operator_stop"] = result.operator_stop;
  j["stop_signal"] =
      result.stop_signal.empty() ? nlohmann::json(nullptr) : nlohmann::json(result.stop_signal);
  j["finished_at"] = utc_now();
  j["calibration"] = {{"gyro_bias_estimate_rad_s", result.gyro_bias_rad_s},
                      {"rest_angle_rad", result.rest_angle_rad},
                      {"raw_accel_level_rad", result.raw_level_rad}};
  j["metrics"] = recorder.metrics().to_json();
  j["drift_watch"] = recorder.metrics().drift_json();
  j["timing"] = recorder.timing_json();
  j["timing"]["clock_start_us"] = result.clock_start_us;
  if (real_clock != nullptr) {
    // What the wake-ahead cost: the share of the session's wall time the loop spun.
    j["timing"]["wake_ahead_us"] = real_clock->wake_ahead_us();
    j["timing"]["spun_us"] = real_clock->spun_us();
    j["timing"]["spin_fraction"] =
        wall_s > 0.0 ? static_cast<double>(real_clock->spun_us()) * 1e-6 / wall_s : 0.0;
  }
  const double simulated_s = static_cast<double>(result.counters.steps) * config.control.step_s;
  const double real_time_factor = wall_s > 0.0 ? simulated_s / wall_s : 0.0;
  if (o.virtual_clock) j["real_time_factor"] = real_time_factor;
  j["counters"] = {{"steps", result.counters.steps},
                   {"rows_written", rc.rows_written},
                   {"rows_not_written", rc.rows_not_written},
                   {"frames_not_written", rc.frames_not_written},
                   {"rows_dropped", rc.rows_dropped + result.counters.rows_not_queued},
                   {"frames_logged", rc.frames_written},
                   {"frames_dropped_by_recorder", rc.frames_dropped},
                   {"events_dropped", rc.events_dropped},
                   {"overruns", result.counters.overruns},
                   {"skipped_steps", result.counters.skipped_steps},
                   {"max_lateness_us", result.counters.max_lateness_us},
                   {"max_compute_us", result.counters.max_compute_us},
                   {"command_tx_failures", result.counters.command_tx_failures},
                   {"raw_imu", nc.raw_imu},
                   {"esc_status", nc.esc_status},
                   {"node_status", nc.node_status},
                   {"decode_errors", nc.decode_errors},
                   {"unexpected_esc_index", nc.unexpected_esc_index},
                   {"commands_sent", nc.commands_sent},
                   {"imu_samples", session.imu().counters().samples},
                   {"imu_extrapolated_steps", session.imu().counters().extrapolated_steps},
                   {"imu_non_finite", session.imu().counters().non_finite},
                   {"imu_out_of_order", session.imu().counters().out_of_order},
                   {"imu_late_samples", session.imu().counters().late_samples},
                   {"imu_lost_samples", session.imu().counters().lost_samples},
                   {"imu_written_off_s", session.imu().counters().written_off_s},
                   {"imu_timestamped_samples", session.imu().counters().timestamped_samples},
                   {"imu_timestamp_jitter_max_s", session.imu().counters().timestamp_jitter_max_s},
                   {"imu_timestamp_jitter_mean_s",
                    session.imu().counters().timestamped_samples > 0
                        ? session.imu().counters().timestamp_jitter_sum_s /
                              static_cast<double>(session.imu().counters().timestamped_samples)
                        : 0.0},
                   {"imu_clock_resyncs", session.imu().counters().clock_resyncs},
                   {"rx", rx},
                   {"bus",
                    {{"tx_frames", bus.tx_frames},
                     {"tx_queue_full", bus.tx_queue_full},
                     {"tx_retries", bus.tx_retries},
                     {"tx_bus_off", bus.tx_bus_off},
                     {"tx_errors", bus.tx_errors},
                     {"rx_frames", bus.rx_frames},
                     {"rx_dropped", bus.rx_dropped},
                     {"rx_errors", bus.rx_errors},
                     {"error_frames", bus.error_frames},
                     {"bus_off_events", bus.bus_off_events},
                     {"error_passive_events", bus.error_passive_events},
                     {"restarts", bus.restarts},
                     {"state", std::string(transport::to_string(node.bus().bus_state()))}}},
                   {"emulator", rig->counters_json()}};
  if (o.watcher != nullptr) j["counters"]["live"] = o.watcher->counters_json();
  j["dronecan"] = dronecan_json(node);
  bool json_written = true;
  try {
    json_reserve.release();
    write_json_atomically(dir / "session.json", j);
  } catch (const std::runtime_error& e) {
    // The motors are already stopped; the session.json written at the start stays readable.
    json_written = false;
    output.warn(fmt::format("! {}: session.json keeps its start-of-session content\n", e.what()));
  }
  if (o.watcher != nullptr) o.watcher->session_finished();

  if (o.calibrate_only && result.outcome == SessionOutcome::kCompleted) {
    Calibration c{result.gyro_bias_rad_s, result.raw_level_rad, utc_now()};
    write_calibration(config.session.calibration_file, c);
    output.say(fmt::format(
        "calibration written to {}: gyro bias {:+.6f} rad/s, accelerometer level {:+.5f} rad\n",
        config.session.calibration_file, c.gyro_bias_rad_s, c.accel_level_rad));
  }

  const auto& m = recorder.metrics();
  if (o.quiet) {
    output.say(dir.string() + '\n');
  } else {
    std::string summary = fmt::format("session   {}\n", dir.string());
    fmt::format_to(std::back_inserter(summary), "outcome   {} (end state {}){}{}{}\n",
                   outcome_name(result.outcome), state_name(result.end_state),
                   result.reason.empty() ? "" : ": ", result.reason,
                   result.operator_stop && result.outcome == SessionOutcome::kCompleted
                       ? fmt::format(": stopped by the operator ({})", result.stop_signal)
                       : std::string());
    fmt::format_to(std::back_inserter(summary),
                   "steps {}  overruns {}  max lateness {:.0f} us  rows {}  frames logged {}\n",
                   result.counters.steps, result.counters.overruns, result.counters.max_lateness_us,
                   rc.rows_written, rc.frames_written);
    if (m.closed_loop_steps > 0) {
      fmt::format_to(std::back_inserter(summary),
                     "closed loop: err_est max {:.5f} RMS {:.5f}; err_meas max {:.5f} RMS {:.5f}",
                     m.err_est.max_abs, m.err_est.rms(), m.err_meas.max_abs, m.err_meas.rms());
      if (m.has_truth)
        fmt::format_to(std::back_inserter(summary), "; err_true max {:.5f} RMS {:.5f}",
                       m.err_true.max_abs, m.err_true.rms());
      fmt::format_to(std::back_inserter(summary), "; u peak {:.3f} N m\n", m.u_cmd.max_abs);
    }
    if (o.virtual_clock) {
      fmt::format_to(std::back_inserter(summary),
                     "virtual clock: {:.1f} s in {:.2f} s of CPU time, {:.0f}x real time\n",
                     simulated_s, wall_s, real_time_factor);
    }
    output.say(summary);
  }
  ProcedureResult out{dir, result.outcome, result.reason};
  if (!json_written && out.outcome == SessionOutcome::kCompleted) {
    out.outcome = SessionOutcome::kAborted;
    out.reason = "session.json could not be finalised";
  }
  return out;
}

}  // namespace axisbench::bench
