#pragma once
// What a planned session needs before it starts: the disk space its files will take, and how
// far the gyro-only angle estimate may drift in its duration. Both are estimates from the
// config alone (rates, noise parameters), checked or warned about before anything spins.

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>

#include "axisbench/config/config.hpp"

namespace axisbench::bench {

/// The bytes a session of `session_s` seconds writes, from the config's rates.
struct DiskEstimate {
  double session_s = 0.0;
  double rows_per_s = 0.0;    ///< one session.csv row per control step
  double row_bytes = 0.0;     ///< a row with every number at its widest usual form
  double frames_per_s = 0.0;  ///< can.log: RawIMU, ESC Status, RawCommand, NodeStatus, safety
  double frame_bytes = 0.0;   ///< one candump -L line of a full 8-byte frame
  std::uint64_t csv_bytes = 0;
  std::uint64_t can_log_bytes = 0;
  std::uint64_t fixed_bytes = 0;   ///< session.json (and its reserve), session.log
  std::uint64_t needed_bytes = 0;  ///< (csv + can.log) x kMargin + fixed
  static constexpr double kMargin = 1.25;
};

/// Estimate for a session of `session_s` s (the whole session: checks, calibration, spool-up,
/// closed loop, spool-down, zero hold) with `motor_count` ESC columns, the truth columns when
/// `with_truth`, and frames logged with interface name `can_interface`. O(1).
DiskEstimate estimate_session_disk(const Config& config, double session_s, int motor_count,
                                   bool with_truth, const std::string& can_interface);

/// The frames the bench may queue in its busiest control step, for the tx queue check of a
/// SocketCAN interface (its txqueuelen): a step where everything falls due together, the
/// RawCommand (its frames for the highest configured ESC index), NodeStatus, ArmingStatus and
/// SafetyState (each rate is at most one per step), the GetNodeInfo requests of one poll
/// (rigbus::kInfoRequestsPerPoll) and, with can.allocator, one Allocation answer. Answers to
/// other nodes' GetNodeInfo requests are left out: only a tool on the bus asks, never the
/// rig's nodes. O(1).
struct TxBurst {
  std::uint32_t frames = 0;
  std::string detail;  ///< "RawCommand 1, NodeStatus 1, ...", for the warning
};
TxBurst busiest_step_tx_burst(const Config& config);

/// Bytes an unprivileged writer may still use on the file system of `path` (statvfs
/// f_bavail x f_frsize); nullopt when statvfs fails.
std::optional<std::uint64_t> available_bytes(const std::filesystem::path& path);

/// The pre-arm free-space check: a sentence giving needed against available bytes when the
/// file system of `dir` has less room than `estimate.needed_bytes`; nullopt when it has enough
/// (or cannot be asked).
std::optional<std::string> disk_space_problem(const std::filesystem::path& dir,
                                              const DiskEstimate& estimate);

/// The residual gyro bias after calibrating for `calibration_s` seconds: the calibration
/// averages white rate noise of `noise_density` (rad/s/sqrt(Hz)), so its mean is off by about
/// noise_density / sqrt(calibration_s) rad/s (1 sigma).
double residual_gyro_bias_rad_s(double noise_density, double calibration_s);

/// 1-sigma drift of a gyro-only angle after `t_s` seconds: a constant residual bias
/// `residual_rad_s` gives residual * t; a bias random walk of `walk` rad/s/sqrt(s) adds
/// walk * t^1.5 / sqrt(3); the two are independent, so they add in quadrature.
double gyro_drift_rad(double residual_rad_s, double walk, double t_s);

/// The warning for a `--duration` longer than the bias residual allows: when the drift over
/// `duration_s` (from the config's IMU noise parameters and calibration time) exceeds
/// kDriftFractionOfTiltLimit x safety.tilt_limit_rad. nullopt when it does not, and always with
/// control.angle_aiding on (the accelerometer then bounds the estimate).
std::optional<std::string> gyro_drift_warning(const Config& config, double duration_s);
inline constexpr double kDriftFractionOfTiltLimit = 0.5;

}  // namespace axisbench::bench
