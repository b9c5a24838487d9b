#pragma once
// The session's calibration (DESIGN.md section 5, paper section 3.2.2): while the rig rests on
// its lock before arming, the gyro's bias about the axis is the angle increment over the time
// it covers, and the accelerometer's mean tilt is the rig's rest level. The rig must have been
// still throughout (the spread of the per-step mean rates and of the tilt) and level within
// the tilt limit, or the session is refused. Pure: no I/O, no clock, no allocation.

#include <array>
#include <cstdint>
#include <optional>

#include "axisbench/devices/imu_link.hpp"

namespace axisbench::bench {

struct CalibrationLimits {
  double still_rate_limit_rad_s = 0.02;  ///< per-step mean rates within +-this of each other
  double tilt_spread_limit_rad = 0.05;   ///< accelerometer tilt spread during calibration
  double tilt_limit_rad = 0.35;          ///< |rest angle| at most this
  double gyro_bias_limit_rad_s = 0.35;   ///< |gyro bias| at most this
};

struct CalibrationResult {
  /// False when too little IMU data arrived (fewer than 3 steps with samples): nothing below
  /// but `refusal` is set.
  bool measured = false;
  double gyro_bias_rad_s = 0.0;
  double raw_level_rad = 0.0;   ///< mean raw accelerometer tilt
  double rest_angle_rad = 0.0;  ///< raw level minus the level offset (calibration file)
  /// Standard error of the mean of the per-step rates (their spread / sqrt(steps)), over the
  /// steps long enough for the stillness check; set when there were at least two.
  std::optional<double> rate_residual_rad_s;
  /// Why the session is refused, NUL-terminated; empty (refusal[0] == 0) when accepted.
  std::array<char, 160> refusal{};

  bool refused() const { return refusal[0] != '\0'; }
};

class CalibrationAccumulator {
 public:
  /// `step_s`: the control step T; a step whose increment covers less than T/2 (the tail of a
  /// late burst) counts for the bias but not for the stillness check.
  explicit CalibrationAccumulator(double step_s) : step_s_(step_s) {}

  /// Adds one control step's IMU measurement; a step without samples is ignored. O(1).
  void add(const devices::ImuStepMeasurement& m);

  /// The result over every step added so far, with the tilt read when level
  /// (`accel_level_offset_rad`) removed from the rest angle. Refusals, first that applies: no
  /// IMU data; the rate spread beyond 2 x still_rate_limit_rad_s; the tilt spread beyond
  /// tilt_spread_limit_rad; |rest angle| beyond tilt_limit_rad. O(1).
  CalibrationResult finish(double accel_level_offset_rad, const CalibrationLimits& limits) const;

  std::uint64_t steps() const { return samples_; }  ///< steps with samples added

 private:
  double step_s_;
  double increment_ = 0.0, time_ = 0.0, tilt_sum_ = 0.0;
  double rate_min_ = 0.0, rate_max_ = 0.0, tilt_min_ = 0.0, tilt_max_ = 0.0;
  std::uint64_t samples_ = 0;
  std::uint64_t rate_steps_ = 0;               ///< steps long enough for the stillness check
  double rate_sum_ = 0.0, rate_sq_sum_ = 0.0;  ///< over those steps: the rate spread
};

}  // namespace axisbench::bench
