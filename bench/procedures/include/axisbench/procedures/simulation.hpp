#pragma once
// A whole bench session in memory: the one session engine (BenchSession, every monitor) on the
// virtual clock against the built-in emulator's nodes on the in-process bus, DroneCAN frames and
// all, without files. What `tune` and `identify` check a candidate or an excitation with before
// anything spins; `axisbench simulate` is the same session with its files (run_session).

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "axisbench/config/config.hpp"
#include "axisbench/emulator/fault_spec.hpp"
#include "axisbench/record/metrics.hpp"
#include "axisbench/record/session_row.hpp"
#include "axisbench/session/bench_session.hpp"
#include "axisbench/session/profile.hpp"

namespace axisbench::bench {

struct SimulationRequest {
  Config config;  ///< validated by simulate_in_memory
  std::string profile_spec = "hold:value=0";
  double duration_s = 10.0;  ///< session time at which the loop opens and spool-down starts
  std::vector<std::string> faults;
  double profile_delay_s = 0.0;  ///< the profile starts this late (tune: at the loop's closing)
  /// Torque added to the command in closed loop at session time t (identification), N m.
  std::function<double(double)> command_offset;
};

struct SimulationSummary {
  SessionMetrics metrics;
  SessionState end_state = SessionState::kDisarmed;
  SessionOutcome outcome = SessionOutcome::kCompleted;
  std::string reason;  ///< why the session aborted or was refused (a monitor, a pre-arm check)
  std::uint64_t steps = 0;
  double gyro_bias_estimate_rad_s = 0.0;
  double gyro_bias_true_rad_s = 0.0;
  double level_angle_rad = 0.0;  ///< accelerometer angle at engagement
  std::uint64_t imu_samples = 0;
  std::uint64_t imu_extrapolated_steps = 0;
  std::uint64_t rejected_inputs = 0;
  int motor_count = 0;
  nlohmann::json controller;  ///< name, gains, eigenvalues
};

/// Runs the whole session, handing every row to `sink` (in the calling thread). Throws
/// ConfigError for a bad config and std::invalid_argument for a bad profile or fault spec, before
/// any row is produced. A monitor's abort is an outcome, not an exception.
SimulationSummary simulate_in_memory(const SimulationRequest& request, RowSink& sink);

/// The controller's design for session.json: name, gains and the loops' eigenvalues, computed
/// numerically.
nlohmann::json controller_design_json(const control::AxisController& controller);

}  // namespace axisbench::bench
