#include "axisbench/session/session_monitors.hpp"

#include <algorithm>
#include <cmath>

#include "axisbench/dronecan/messages.hpp"
#include "format_into.hpp"

namespace axisbench::bench {

SessionMonitors::SessionMonitors(const Config& config)
    : safety_(config.safety),
      overrun_steps_(budget_steps(config.safety.overrun_budget_s, config.control.step_s)),
      tx_failure_steps_(budget_steps(config.safety.tx_failure_budget_s, config.control.step_s)),
      drift_alpha_(-std::expm1(-config.control.step_s / config.safety.drift_time_constant_s)),
      imu_node_id_(config.can.imu_node_id) {
  const auto copy = [](const std::vector<std::int64_t>& from, auto& to) {
    std::copy_n(from.begin(), std::min(from.size(), to.size()), to.begin());
  };
  copy(config.can.esc_indices, esc_indices_);
  copy(config.can.esc_node_ids, esc_node_ids_);
  const auto bus = rig_bus_params(config);
  esc_telemetry_ = bus.esc_telemetry;
}

namespace {

std::size_t esc_count(const MonitorInputs& in) {
  return static_cast<std::size_t>(std::clamp(in.esc_count, 0, devices::kMaxMotors));
}

bool bad_health(std::uint8_t health) {
  return health == dronecan::NodeStatus::kHealthError ||
         health == dronecan::NodeStatus::kHealthCritical;
}

}  // namespace

Monitor SessionMonitors::check(const MonitorInputs& in) {
  reason_[0] = '\0';
  // In this order: the first that trips is named.
  for (const auto group : {&SessionMonitors::check_liveness, &SessionMonitors::check_nodes,
                           &SessionMonitors::check_spin, &SessionMonitors::check_measurements,
                           &SessionMonitors::check_outputs, &SessionMonitors::check_closed_loop}) {
    if (const Monitor m = (this->*group)(in); m != Monitor::kNone) return m;
  }
  return Monitor::kNone;
}

// The loop runs on time and the IMU and every ESC are heard from.
Monitor SessionMonitors::check_liveness(const MonitorInputs& in) {
  const auto& s = safety_;
  // First: a loop that has not run on time sees every other symptom late (a rig that fell
  // while the process was stopped, a bunched IMU queue); the stall is the cause to name.
  if (in.consecutive_overruns > static_cast<std::uint64_t>(overrun_steps_)) {
    format_into(reason_, "{} consecutive loop overruns (limit {} steps, {:.3f} s)",
                in.consecutive_overruns, overrun_steps_, s.overrun_budget_s);
    return Monitor::kOverruns;
  }
  if (in.imu_age_s > s.imu_silence_timeout_s) {
    format_into(reason_, "IMU (node {}) silent for {:.0f} ms (limit {:.0f} ms)", imu_node_id_,
                std::min(in.imu_age_s, 1e6) * 1e3, s.imu_silence_timeout_s * 1e3);
    return Monitor::kImuSilence;
  }
  if (in.imu_identical_run >= static_cast<std::uint64_t>(s.imu_stuck_samples)) {
    format_into(reason_, "IMU (node {}) stuck: {} identical samples", imu_node_id_,
                in.imu_identical_run);
    return Monitor::kImuStuck;
  }
  for (std::size_t k = 0; k < esc_count(in); ++k) {
    const double age = in.esc_age_s[k];
    if (esc_telemetry_[k] && age > s.esc_silence_timeout_s) {
      format_into(reason_, "ESC {} (node {}) silent for {:.0f} ms (limit {:.0f} ms)",
                  esc_indices_[k], esc_node_ids_[k], std::min(age, 1e6) * 1e3,
                  s.esc_silence_timeout_s * 1e3);
      return Monitor::kEscSilence;
    }
    const double node_age = in.esc_node_age_s[k];
    if (!esc_telemetry_[k] && node_age > s.node_silence_timeout_s) {
      format_into(reason_,
                  "ESC {} (node {}, no telemetry) sent no NodeStatus for {:.0f} ms (limit "
                  "{:.0f} ms)",
                  esc_indices_[k], esc_node_ids_[k], std::min(node_age, 1e6) * 1e3,
                  s.node_silence_timeout_s * 1e3);
      return Monitor::kEscSilence;
    }
  }
  return Monitor::kNone;
}

// No node restarted or reports an error. A node that rebooted lost its state (an ESC its
// arming, an IMU its filters): whatever it sends now was not there when the session armed.
Monitor SessionMonitors::check_nodes(const MonitorInputs& in) {
  if (in.imu_node_restarts > 0) {
    format_into(reason_, "IMU node {} restarted while armed (its uptime went back)", imu_node_id_);
    return Monitor::kNodeRestart;
  }
  for (std::size_t k = 0; k < esc_count(in); ++k) {
    if (in.esc_node_restarts[k] > 0) {
      format_into(reason_, "ESC {} node {} restarted while armed (its uptime went back)",
                  esc_indices_[k], esc_node_ids_[k]);
      return Monitor::kNodeRestart;
    }
  }
  if (bad_health(in.imu_node_health)) {
    format_into(reason_, "IMU node {} reports health {} while armed", imu_node_id_,
                dronecan::health_name(in.imu_node_health));
    return Monitor::kNodeHealth;
  }
  for (std::size_t k = 0; k < esc_count(in); ++k) {
    if (bad_health(in.esc_node_health[k])) {
      format_into(reason_, "ESC {} node {} reports health {} while armed", esc_indices_[k],
                  esc_node_ids_[k], dronecan::health_name(in.esc_node_health[k]));
      return Monitor::kNodeHealth;
    }
  }
  return Monitor::kNone;
}

// Every ESC with telemetry spins when commanded to.
Monitor SessionMonitors::check_spin(const MonitorInputs& in) {
  const auto& s = safety_;
  for (std::size_t k = 0; k < esc_count(in); ++k) {
    if (esc_telemetry_[k] && in.esc_zero_rpm_s[k] > s.esc_spin_timeout_s) {
      format_into(reason_,
                  "ESC {} (node {}) refuses to spin: at most {:.0f} rpm for {:.0f} ms while "
                  "commanded {:.0f} % (limit {:.0f} ms; disarmed by itself?)",
                  esc_indices_[k], esc_node_ids_[k], s.esc_spin_min_rpm, in.esc_zero_rpm_s[k] * 1e3,
                  in.esc_commanded_throttle[k] * 100.0, s.esc_spin_timeout_s * 1e3);
      return Monitor::kEscRefusesToSpin;
    }
  }
  return Monitor::kNone;
}

// The IMU's data are finite and the rig within the tilt limit.
Monitor SessionMonitors::check_measurements(const MonitorInputs& in) {
  if (!std::isfinite(in.angle_increment_rad) || !std::isfinite(in.accel_tilt_rad) ||
      in.imu_non_finite_since_arm > 0) {
    format_into(reason_, "non-finite IMU data ({} samples with NaN/inf dropped)",
                in.imu_non_finite_since_arm);
    return Monitor::kImuNonFinite;
  }
  const double limit = safety_.tilt_limit_rad;
  if (std::abs(in.accel_angle_rad) > limit ||
      (in.closed_loop && std::abs(in.est_angle_rad) > limit)) {
    format_into(reason_,
                "tilt beyond the {:.3f} rad limit (accelerometer {:+.3f}, estimate {:+.3f})", limit,
                in.accel_angle_rad, in.est_angle_rad);
    return Monitor::kTilt;
  }
  return Monitor::kNone;
}

// The commands reach the bus and the record reaches the disk.
Monitor SessionMonitors::check_outputs(const MonitorInputs& in) {
  if (in.consecutive_tx_failures >= static_cast<std::uint64_t>(tx_failure_steps_)) {
    format_into(reason_,
                "RawCommand not sent {} times in a row (last: {}, bus {}; budget {:.3f} s)",
                in.consecutive_tx_failures, transport::to_string(in.last_tx_failure),
                transport::to_string(in.bus_state), safety_.tx_failure_budget_s);
    return Monitor::kTxFailures;
  }
  if (in.recorder_write_failed) {
    format_into(reason_, "the recorder cannot write the session files (disk full?)");
    return Monitor::kRecorder;
  }
  return Monitor::kNone;
}

// In closed loop: the controller's output is finite, the tracking error within its limit, the
// estimate not drifting from the accelerometer.
Monitor SessionMonitors::check_closed_loop(const MonitorInputs& in) {
  if (!in.closed_loop) return Monitor::kNone;
  if (in.closed_loop->output_non_finite) {
    format_into(reason_, "a non-finite value reached the controller");
    return Monitor::kControllerNonFinite;
  }
  const double error = in.closed_loop->tracking_error_rad;
  if (std::abs(error) > safety_.tracking_error_limit_rad) {
    format_into(reason_, "tracking error {:+.4f} rad beyond the {:.4f} rad limit", error,
                safety_.tracking_error_limit_rad);
    return Monitor::kTrackingError;
  }
  return check_drift(in);
}

// Last: the estimate runs away from the accelerometer slowly (a gyro bias the calibration did
// not remove); every faster symptom has its own monitor above.
Monitor SessionMonitors::check_drift(const MonitorInputs& in) {
  drift_.warning_began = false;
  const double difference = in.est_angle_rad - in.accel_angle_rad;
  if (!std::isfinite(difference)) return Monitor::kNone;  // named by imu_non_finite / controller
  drift_.filtered_rad += drift_alpha_ * (difference - drift_.filtered_rad);
  const double size = std::abs(drift_.filtered_rad);
  drift_.max_abs_rad = std::max(drift_.max_abs_rad, size);
  const double limit = safety_.drift_limit_rad;
  if (limit <= 0.0) return Monitor::kNone;
  if (size > limit) {
    format_into(reason_,
                "angle estimate drifted {:+.3f} rad from the accelerometer (filtered, tau {:g} s; "
                "limit {:.3f} rad)",
                drift_.filtered_rad, safety_.drift_time_constant_s, limit);
    return Monitor::kDrift;
  }
  if (!drift_.warning && size >= 0.5 * limit) {
    drift_.warning = true;
    drift_.warning_began = true;
  } else if (drift_.warning && size < 0.4 * limit) {
    drift_.warning = false;
  }
  return Monitor::kNone;
}

}  // namespace axisbench::bench
