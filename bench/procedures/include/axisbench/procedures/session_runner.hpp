#pragma once
// `axisbench run` and `axisbench calibrate`: set up the rig (built-in emulator or SocketCAN),
// the clock, the recorder and the session folder, run the session, finalise session.json on
// every exit path, and map the outcome to the exit status.

#include <atomic>
#include <filesystem>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json_fwd.hpp>

#include "axisbench/config/config.hpp"
#include "axisbench/procedures/procedure_result.hpp"
#include "axisbench/session/operator_signals.hpp"
#include "axisbench/session/session_watcher.hpp"

namespace axisbench::bench {

class SessionDirector;
class Recorder;

struct RunOptions {
  Config config;
  std::string can_interface;  ///< empty: the built-in emulator
  std::string profile_spec;   ///< empty: default_profile_spec() of the configured controller
  double duration_s = 20.0;
  bool arm = false;            ///< required on CAN; implied with the built-in emulator
  bool realtime = false;       ///< SCHED_FIFO, mlockall, CPU affinity
  int cpu = -1;                ///< CPU for --rt (-1: the last one)
  bool virtual_clock = false;  ///< built-in emulator only: as fast as possible, deterministic
  std::vector<std::string> faults;
  std::string out_dir, label;
  bool force = false;  ///< an existing non-empty out_dir (a session) is cleared, not refused
  bool quiet = false;
  bool calibrate_only = false;          ///< `axisbench calibrate`
  SessionDirector* director = nullptr;  ///< `axisbench tune`: steers the closed loop
  std::string kind;                     ///< session.json "kind" (default run / calibrate)
  SessionWatcher* watcher = nullptr;    ///< `--live`: optional, outlives the session
  ProcedureOutput* output = nullptr;    ///< the operator's words; null: say nothing
};

/// Runs the session; returns its folder, outcome and reason. `signals` carries the
/// operator's stop requests (the caller installs the signal handlers).
/// `on_recorder`, when given, is called with the session's recorder before the session starts.
ProcedureResult run_session(const RunOptions& options, const OperatorSignals& signals,
                            const std::function<void(Recorder&)>& on_recorder = {});

/// The calibration kept between runs (session.calibration_file).
struct Calibration {
  double gyro_bias_rad_s = 0.0;
  double accel_level_rad = 0.0;
  std::string written_at;
};

/// Reads a calibration file. nullopt when it does not exist; throws std::runtime_error naming
/// the file and the problem when it is unreadable, not JSON, or misses a key.
std::optional<Calibration> read_calibration(const std::string& path);
void write_calibration(const std::string& path, const Calibration& calibration);

}  // namespace axisbench::bench
