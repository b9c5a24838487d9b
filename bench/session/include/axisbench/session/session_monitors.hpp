#pragma once
// The monitors of an armed session (DESIGN.md section 5): loop overruns, IMU silence and stuck
// samples, ESC silence (an ESC without telemetry: its NodeStatus), a rig node that restarted or
// reports health ERROR/CRITICAL, an ESC that refuses to spin, non-finite values, the tilt
// limit, CAN tx failures, the recorder and, in closed loop, a non-finite controller output, the
// tracking-error limit and the drift watch. Given one step's inputs, check() names the first
// monitor that trips, in that order of precedence, with its reason. No I/O, no clock; the one
// state kept between checks is the drift watch's filter (so check() is called once per step);
// check() never allocates or throws (the reason is formatted into a fixed buffer).

#include <array>
#include <cstdint>
#include <optional>

#include "axisbench/config/config.hpp"
#include "axisbench/devices/mixer.hpp"
#include "axisbench/transport/transport.hpp"

namespace axisbench::bench {

enum class Monitor {
  kNone,
  kOverruns,
  kImuSilence,
  kImuStuck,
  kEscSilence,
  kNodeRestart,
  kNodeHealth,
  kEscRefusesToSpin,
  kImuNonFinite,
  kTilt,
  kTxFailures,
  kRecorder,
  kControllerNonFinite,
  kTrackingError,
  kDrift,
};

/// What the closed loop adds to a step's checks, after the controller's step.
struct ClosedLoopInputs {
  bool output_non_finite = false;   ///< the controller rejected its input or returned NaN/inf
  double tracking_error_rad = 0.0;  ///< reference angle - estimate
};

/// The drift watch's state after a check (closed loop only; zeros before).
struct DriftWatch {
  double filtered_rad = 0.0;   ///< low-pass filtered (estimate - accelerometer angle)
  double max_abs_rad = 0.0;    ///< the largest |filtered_rad| so far
  bool warning = false;        ///< |filtered_rad| at or beyond half the limit
  bool warning_began = false;  ///< this check raised the warning (false -> true)
};

/// One step's inputs, read by the session at the point of the check.
struct MonitorInputs {
  double imu_age_s = 0.0;                               ///< since the newest RawIMU
  std::uint64_t imu_identical_run = 0;                  ///< identical samples in a row
  int esc_count = 0;                                    ///< the configured ESCs, in config order
  std::array<double, devices::kMaxMotors> esc_age_s{};  ///< since each ESC's newest Status
  /// Since each ESC node's newest NodeStatus: the liveness of an ESC without telemetry
  /// (esc.telemetry false), checked against safety.node_silence_timeout_s.
  std::array<double, devices::kMaxMotors> esc_node_age_s{};
  /// Restarts (uptime going back) seen since arming, and the last health (NodeStatus 0..3), of
  /// the IMU's node and of each ESC's node.
  std::uint32_t imu_node_restarts = 0;
  std::uint8_t imu_node_health = 0;
  std::array<std::uint32_t, devices::kMaxMotors> esc_node_restarts{};
  std::array<std::uint8_t, devices::kMaxMotors> esc_node_health{};
  /// How long each ESC with telemetry has reported at most safety.esc_spin_min_rpm while
  /// commanded at least safety.esc_spin_min_throttle (0 when not), s; and that command, as a
  /// throttle fraction.
  std::array<double, devices::kMaxMotors> esc_zero_rpm_s{};
  std::array<double, devices::kMaxMotors> esc_commanded_throttle{};
  double angle_increment_rad = 0.0;            ///< the step's IMU measurement
  double accel_tilt_rad = 0.0;                 ///< raw, as measured
  std::uint64_t imu_non_finite_since_arm = 0;  ///< IMU samples dropped as NaN/inf since arming
  /// Accelerometer angle, level offset removed; in closed loop also the lever-arm term
  /// (imu.lever_arm_m x the predictor's angular acceleration / g) removed.
  double accel_angle_rad = 0.0;
  double est_angle_rad = 0.0;  ///< the controller's estimate (checked in closed loop only)
  /// Overruns in a row, counting the deadlines already missed when this step started.
  std::uint64_t consecutive_overruns = 0;
  std::uint64_t consecutive_tx_failures = 0;
  transport::TxStatus last_tx_failure = transport::TxStatus::kOk;
  transport::BusState bus_state = transport::BusState::kActive;
  bool recorder_write_failed = false;
  /// Set in closed loop only (then the estimate's tilt is checked too).
  std::optional<ClosedLoopInputs> closed_loop;
};

class SessionMonitors {
 public:
  /// Keeps the limits (config.safety) and the node IDs and ESC indices the reasons name.
  explicit SessionMonitors(const Config& config);

  /// The first monitor that trips on `in` (Monitor::kNone when none does); its reason is then
  /// in reason() until the next call. O(ESC count); no allocation.
  Monitor check(const MonitorInputs& in);
  /// The node IDs the reasons name: the roles' boards where they are now (a role bound by
  /// unique ID follows its board; the configured IDs until this is called).
  void set_node_ids(std::uint8_t imu_node_id,
                    const std::array<std::uint8_t, devices::kMaxMotors>& esc_node_ids) {
    imu_node_id_ = imu_node_id;
    for (std::size_t k = 0; k < esc_node_ids_.size(); ++k) esc_node_ids_[k] = esc_node_ids[k];
  }
  /// NUL-terminated; empty after a check that tripped nothing.
  const char* reason() const { return reason_.data(); }
  /// The drift watch, updated by each closed-loop check: (est_angle_rad - accel_angle_rad)
  /// through a first-order low-pass of safety.drift_time_constant_s, warning at half of
  /// safety.drift_limit_rad (cleared again below 0.4 of it), Monitor::kDrift beyond it.
  const DriftWatch& drift() const { return drift_; }

 private:
  // The groups of check(), in its order; each names the first monitor of it that trips.
  Monitor check_liveness(const MonitorInputs& in);
  Monitor check_nodes(const MonitorInputs& in);
  Monitor check_spin(const MonitorInputs& in);
  Monitor check_measurements(const MonitorInputs& in);
  Monitor check_outputs(const MonitorInputs& in);
  Monitor check_closed_loop(const MonitorInputs& in);
  Monitor check_drift(const MonitorInputs& in);

  Config::Safety safety_;
  std::int64_t overrun_steps_;     ///< the overrun budget in steps (budget_steps)
  std::int64_t tx_failure_steps_;  ///< the tx-failure budget in steps
  double drift_alpha_;             ///< the drift filter's gain per step, 1 - exp(-T / tau)
  DriftWatch drift_;
  std::int64_t imu_node_id_;
  std::array<std::int64_t, devices::kMaxMotors> esc_indices_{};
  std::array<std::int64_t, devices::kMaxMotors> esc_node_ids_{};
  std::array<bool, devices::kMaxMotors> esc_telemetry_{};
  std::array<char, 160> reason_{};
};

}  // namespace axisbench::bench
