#include "axisbench/procedures/session_runner.hpp"

#include <sched.h>
#include <sys/mman.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstring>
#include <fstream>
#include <optional>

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
#include "session_json.hpp"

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
  // Asked for none: an isolated CPU, else the last the process may use, not the machine's last
  // (the loop would leave the CPUs a taskset gave it; a cgroup cpuset refuses it).
  const std::vector<int> candidates = cpu >= 0 ? std::vector<int>{cpu} : loop_cpu_candidates();
  std::optional<int> chosen;
  int refusal = 0;
  for (const int c : candidates) {
    if (pin_current_thread(c)) {
      chosen = c;
      break;
    }
    refusal = errno;
  }
  if (!chosen) {
    notes.push_back(fmt::format("--rt: CPU {} refused ({}); the process may run on CPUs {}",
                                fmt::join(candidates, ","), std::strerror(refusal),
                                fmt::join(process_cpus(), ",")));
  } else if (const auto helpers = reserve_loop_cpu(*chosen); helpers == std::vector<int>{*chosen}) {
    notes.push_back(fmt::format(
        "--rt: pinned to CPU {}, the only one the process may run on: the other threads share it",
        *chosen));
  } else {
    notes.push_back(fmt::format("--rt: pinned to CPU {}; other threads on CPUs {}", *chosen,
                                fmt::join(helpers, ",")));
  }
  return notes;
}

// The profile the session runs: the given one, or the configured controller's default.
std::string profile_of(const RunOptions& o, const Config& config) {
  return !o.profile_spec.empty() ? o.profile_spec
                                 : default_profile_spec(config.control.controller,
                                                        config.safety.tracking_error_limit_rad);
}

// Refuses what the session cannot do (duration, profile, faults, config, options that need
// the built-in emulator) before any folder or motor; the faults, parsed.
std::vector<emulator::FaultSpec> checked_faults(const RunOptions& o, const Config& config,
                                                const std::string& profile) {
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
  check_session_input(config, {profile, o.duration_s, o.faults, o.calibrate_only, !loopback,
                               builtin && allocates_on_cold_bus(config)});
  std::vector<emulator::FaultSpec> faults;
  for (const auto& f : o.faults) faults.push_back(emulator::parse_fault(f));
  return faults;
}

SessionPlan session_plan(const RunOptions& o, const Config& config, const std::string& profile) {
  SessionPlan plan;
  plan.config = config;
  plan.profile_spec = profile;
  plan.duration_s = o.duration_s;
  // The built-in emulator arms by default; loopback has nothing to arm.
  plan.armed = o.can_interface != kLoopbackInterface && (o.can_interface.empty() || o.arm);
  plan.calibrate_only = o.calibrate_only;
  plan.director = o.director;
  if (o.watcher != nullptr) plan.row_sink = &o.watcher->row_sink();
  return plan;
}

// One session per CAN interface: held to the session's end (or the process's, however it
// ends). A dry run takes it too: its zero RawCommands between an armed run's would stop its
// motors. None for the built-in emulator and loopback.
std::unique_ptr<InterfaceLock> lock_interface(const RunOptions& o, bool armed) {
  if (o.can_interface.empty() || o.can_interface == kLoopbackInterface) return nullptr;
  return std::make_unique<InterfaceLock>(
      o.can_interface, o.calibrate_only ? "calibrate" : (armed ? "run --arm" : "run"));
}

// The calibration kept from an earlier `calibrate`, or the problem that refuses the pre-arm
// check (a calibration file that cannot be read).
struct StoredCalibration {
  std::optional<Calibration> calibration;
  std::string problem;
};

StoredCalibration stored_calibration(const RunOptions& o, const Config& config) {
  StoredCalibration stored;
  try {
    if (!o.calibrate_only) stored.calibration = read_calibration(config.session.calibration_file);
  } catch (const std::runtime_error& e) {
    stored.problem = e.what();
  }
  return stored;
}

struct SessionClock {
  std::unique_ptr<LoopClock> clock;
  const RealLoopClock* real = nullptr;  ///< for what its wake-ahead spun; null when virtual
};

SessionClock session_clock(const RunOptions& o, const Config& config) {
  if (o.virtual_clock) return {std::make_unique<VirtualLoopClock>(), nullptr};
  auto real = std::make_unique<RealLoopClock>(
      static_cast<std::uint64_t>(std::llround(config.session.wake_ahead_s * 1e6)));
  const RealLoopClock* view = real.get();
  return {std::move(real), view};
}

// What a session holds before its recorder, in the order it is made (and unmade backwards).
struct SessionSetup {
  SessionPlan plan;
  std::unique_ptr<InterfaceLock> interface_lock;
  StoredCalibration stored;
  SessionClock clock;
  std::unique_ptr<RigConnection> rig;
  std::filesystem::path dir;
};

SessionSetup set_up_session(const RunOptions& o) {
  Config config = o.config;
  validate(config);
  const std::string profile = profile_of(o, config);
  const std::vector<emulator::FaultSpec> faults = checked_faults(o, config, profile);
  SessionSetup s;
  s.plan = session_plan(o, config, profile);
  s.interface_lock = lock_interface(o, s.plan.armed);
  s.stored = stored_calibration(o, config);
  if (s.stored.calibration) s.plan.accel_level_offset_rad = s.stored.calibration->accel_level_rad;
  s.clock = session_clock(o, config);
  // Before the session folder: a SocketCAN interface that is missing, down, not CAN or at
  // another bitrate is refused (transport::CanInterfaceError) with nothing left behind.
  LoopClock& clock = *s.clock.clock;
  s.rig = o.can_interface.empty()                 ? make_builtin_rig(config, faults, clock)
          : o.can_interface == kLoopbackInterface ? make_loopback_rig(clock)
                                                  : make_socketcan_rig(config, o.can_interface);
  s.dir = make_session_dir(o.out_dir, o.label.empty() && o.calibrate_only ? "calibrate" : o.label,
                           "logs", o.force);
  return s;
}

RecorderOptions recorder_options(const RunOptions& o, const SessionSetup& s) {
  const Config& config = s.plan.config;
  RecorderOptions ro;
  ro.dir = s.dir;
  ro.motor_count = devices::Mixer(mixer_params(config)).motor_count();
  ro.with_truth = s.rig->has_truth();
  ro.can_interface = o.can_interface.empty() ? "inproc" : o.can_interface;
  ro.frame_time_offset_us = static_cast<std::int64_t>(transport::wall_us()) -
                            static_cast<std::int64_t>(s.clock.clock->now_us());
  ro.status_line = !o.quiet;
  ro.status_hz = config.session.status_line_hz;
  ro.wait_when_full = o.virtual_clock;  // no deadline to keep: never lose a row or a frame
  return ro;
}

// The pre-arm problem that refuses the session: the calibration file's, else too little room
// on the disk for the whole planned session (checked before the recorder opens its files).
std::string prearm_problem(const RunOptions& o, const SessionSetup& s, const RecorderOptions& ro) {
  if (!s.stored.problem.empty()) return s.stored.problem;
  const Config& c = s.plan.config;
  const double session_s =
      o.calibrate_only ? c.safety.checks_timeout_s + c.session.calibration_s + c.session.zero_hold_s
                       : o.duration_s + c.session.spool_down_s + c.session.zero_hold_s;
  return disk_space_problem(s.dir, estimate_session_disk(c, session_s, ro.motor_count,
                                                         ro.with_truth, ro.can_interface))
      .value_or("");
}

void warn(Recorder& recorder, ProcedureOutput& output, const std::string& warning) {
  recorder.logger()->warn("{}", warning);
  output.warn(fmt::format("! {}\n", warning));
}

// What the set-up found that the operator should know, in session.log (and on the console).
void log_setup_warnings(const RunOptions& o, const SessionSetup& s, Recorder& recorder,
                        ProcedureOutput& output) {
  // Old key names and the like: the command line printed them when it loaded the config.
  for (const auto& warning : s.plan.config.warnings) recorder.logger()->warn("{}", warning);
  // The interface's set-up, and at pre-arm what in it may stop the session later (a bus-off
  // that never recovers, a tx queue too short for the step's burst).
  if (const transport::CanLinkVerdict* link = s.rig->interface_check()) {
    recorder.logger()->info("interface {}", link->summary);
    for (const auto& warning : link->warnings) warn(recorder, output, warning);
  }
  // The built-in emulator's IMU noise is the config's; a rig's is measured by its calibration
  // (BenchSession warns then).
  if (o.calibrate_only || !o.can_interface.empty()) return;
  if (auto warning = gyro_drift_warning(s.plan.config, o.duration_s))
    warn(recorder, output, *warning);
}

SessionAsked session_asked(const RunOptions& o, const SessionPlan& plan) {
  return {!o.kind.empty() ? o.kind : (o.calibrate_only ? "calibrate" : "run"),
          plan.profile_spec,
          o.duration_s,
          o.faults,
          plan.armed,
          o.virtual_clock};
}

struct SessionRun {
  SessionResult result;
  double wall_s = 0.0;  ///< wall time of session.run(); 0 when refused
};

// The session, unless a pre-arm problem refuses it before anything spins.
SessionRun run_unless_refused(BenchSession& session, const std::string& problem,
                              const RunOptions& o, const SessionSetup& s, Recorder& recorder,
                              ProcedureOutput& output) {
  SessionRun run;
  if (!problem.empty()) {
    run.result.outcome = SessionOutcome::kRefused;
    run.result.end_state = SessionState::kDisarmed;
    run.result.reason = "pre-arm check refused: " + problem;
    run.result.reason_t_s = 0.0;
    recorder.logger()->error("{}", run.result.reason);
    output.warn(fmt::format("! {}\n", run.result.reason));
    return run;
  }
  if (!s.stored.calibration && !o.calibrate_only) {
    recorder.event(0, EventLevel::kInfo, "no calibration file at {}: accelerometer level offset 0",
                   s.plan.config.session.calibration_file);
  }
  const auto wall_start = std::chrono::steady_clock::now();
  run.result = session.run();
  run.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall_start).count();
  return run;
}

// Stops the recorder; a last flush that failed (after the loop's last check) leaves the record
// incomplete, and a completed session aborted.
void stop_recording(Recorder& recorder, const BenchSession& session, SessionResult& result,
                    ProcedureOutput& output) {
  recorder.stop();
  if (!recorder.write_failed() || result.outcome != SessionOutcome::kCompleted) return;
  result.outcome = SessionOutcome::kAborted;
  result.reason = "the recorder cannot write the session files (disk full?)";
  result.reason_t_s = session.session_time_s();
  output.warn(fmt::format("! {}\n", result.reason));
}

// The final session.json, into the room reserved for it. False when it could not be written:
// the motors are already stopped, and the session.json written at the start stays readable.
bool write_final_json(const std::filesystem::path& dir, const SessionJson& json,
                      DiskReserve& reserve, ProcedureOutput& output) {
  try {
    reserve.release();
    write_json_atomically(dir / "session.json", json.json());
    return true;
  } catch (const std::runtime_error& e) {
    output.warn(fmt::format("! {}: session.json keeps its start-of-session content\n", e.what()));
    return false;
  }
}

// `calibrate`: the bias and level it measured, kept for the runs that follow.
void keep_calibration(const std::string& path, const SessionResult& result,
                      ProcedureOutput& output) {
  const Calibration c{result.gyro_bias_rad_s, result.raw_level_rad, utc_now()};
  write_calibration(path, c);
  output.say(fmt::format(
      "calibration written to {}: gyro bias {:+.6f} rad/s, accelerometer level {:+.5f} rad\n", path,
      c.gyro_bias_rad_s, c.accel_level_rad));
}

// The console's closing lines: the folder, the outcome, the loop's figures, the tracking
// errors of the closed loop and, on the virtual clock, how fast it ran.
std::string session_summary(const std::filesystem::path& dir, const SessionResult& result,
                            const Recorder& recorder, const SessionTiming& timing,
                            bool virtual_clock) {
  std::string summary = fmt::format("session   {}\n", dir.string());
  const auto to = std::back_inserter(summary);
  fmt::format_to(to, "outcome   {} (end state {}){}{}{}\n", outcome_name(result.outcome),
                 state_name(result.end_state), result.reason.empty() ? "" : ": ", result.reason,
                 result.operator_stop && result.outcome == SessionOutcome::kCompleted
                     ? fmt::format(": stopped by the operator ({})", result.stop_signal)
                     : std::string());
  const auto& rc = recorder.counters();
  fmt::format_to(to, "steps {}  overruns {}  max lateness {:.0f} us  rows {}  frames logged {}\n",
                 result.counters.steps, result.counters.overruns, result.counters.max_lateness_us,
                 rc.rows_written, rc.frames_written);
  if (const auto& m = recorder.metrics(); m.closed_loop_steps > 0) {
    fmt::format_to(to, "closed loop: err_est max {:.5f} RMS {:.5f}; err_meas max {:.5f} RMS {:.5f}",
                   m.err_est.max_abs, m.err_est.rms(), m.err_meas.max_abs, m.err_meas.rms());
    if (m.has_truth)
      fmt::format_to(to, "; err_true max {:.5f} RMS {:.5f}", m.err_true.max_abs, m.err_true.rms());
    fmt::format_to(to, "; u peak {:.3f} N m\n", m.u_cmd.max_abs);
  }
  if (virtual_clock) {
    fmt::format_to(to, "virtual clock: {:.1f} s in {:.2f} s of CPU time, {:.0f}x real time\n",
                   timing.simulated_s, timing.wall_s, timing.real_time_factor());
  }
  return summary;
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
  SessionSetup s = set_up_session(o);
  const Config& config = s.plan.config;
  const RecorderOptions ro = recorder_options(o, s);
  const std::string problem = prearm_problem(o, s, ro);
  Recorder recorder(ro);
  if (on_recorder) on_recorder(recorder);
  log_setup_warnings(o, s, recorder, output);

  SessionJson json(session_asked(o, s.plan), config, *s.rig, s.stored.calibration);
  s.plan.on_started = &json;  // the process's threads, once all are running
  BenchSession session(s.plan, *s.clock.clock, *s.rig, &recorder, &signals);
  json.set_controller(session.controller());
  // Written now, so a killed session still leaves a parseable session.json.
  write_json_atomically(s.dir / "session.json", json.json());
  // Room for the final session.json (8x its start size), whatever the recorder does to the disk.
  DiskReserve json_reserve(s.dir / ".session.json.reserve", 8 * json.json().dump(2).size() + 4096);
  if (o.watcher != nullptr) o.watcher->session_started(s.dir, config);
  if (o.realtime) {
    for (const auto& note : request_realtime(o.cpu)) {
      recorder.logger()->warn("{}", note);
      output.warn(note + '\n');
    }
  }

  auto [result, wall_s] = run_unless_refused(session, problem, o, s, recorder, output);
  stop_recording(recorder, session, result, output);
  const SessionTiming timing{
      wall_s, static_cast<double>(result.counters.steps) * config.control.step_s, s.clock.real};
  json.set_end(result, recorder, session, *s.rig, timing, o.watcher);
  const bool json_written = write_final_json(s.dir, json, json_reserve, output);
  if (o.watcher != nullptr) o.watcher->session_finished();
  if (o.calibrate_only && result.outcome == SessionOutcome::kCompleted)
    keep_calibration(config.session.calibration_file, result, output);
  output.say(o.quiet ? s.dir.string() + '\n'
                     : session_summary(s.dir, result, recorder, timing, o.virtual_clock));

  ProcedureResult out{s.dir, result.outcome, result.reason};
  if (!json_written && out.outcome == SessionOutcome::kCompleted) {
    out.outcome = SessionOutcome::kAborted;
    out.reason = "session.json could not be finalised";
  }
  return out;
}

}  // namespace axisbench::bench
