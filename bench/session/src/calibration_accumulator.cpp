#include "axisbench/session/calibration_accumulator.hpp"

#include <algorithm>
#include <cmath>

#include "format_into.hpp"

namespace axisbench::bench {

void CalibrationAccumulator::add(const devices::ImuStepMeasurement& m) {
  if (m.samples <= 0 || m.covered_s <= 0.0) return;
  const double rate = m.angle_increment_rad / m.covered_s;
  if (samples_ == 0) tilt_min_ = tilt_max_ = m.accel_tilt_rad;
  // The stillness check compares mean rates over at least half a step: a step that only got
  // the tail of a late burst (a few ms, part of it a replaced guess) says nothing about motion.
  // The bias uses every step, weighted by its time.
  if (m.covered_s >= 0.5 * step_s_) {
    rate_min_ = rate_steps_ == 0 ? rate : std::min(rate_min_, rate);
    rate_max_ = rate_steps_ == 0 ? rate : std::max(rate_max_, rate);
    ++rate_steps_;
    rate_sum_ += rate;
    rate_sq_sum_ += rate * rate;
  }
  tilt_min_ = std::min(tilt_min_, m.accel_tilt_rad);
  tilt_max_ = std::max(tilt_max_, m.accel_tilt_rad);
  increment_ += m.angle_increment_rad;
  time_ += m.covered_s;
  tilt_sum_ += m.accel_tilt_rad;
  ++samples_;
}

CalibrationResult CalibrationAccumulator::finish(double accel_level_offset_rad,
                                                 const CalibrationLimits& limits) const {
  CalibrationResult r;
  if (samples_ < 3 || time_ <= 0.0) {
    format_into(r.refusal, "no IMU data during calibration");
    return r;
  }
  r.measured = true;
  r.gyro_bias_rad_s = increment_ / time_;
  r.raw_level_rad = tilt_sum_ / static_cast<double>(samples_);
  r.rest_angle_rad = r.raw_level_rad - accel_level_offset_rad;
  if (rate_steps_ > 1) {
    const double n = static_cast<double>(rate_steps_);
    const double mean = rate_sum_ / n;
    const double spread = std::sqrt(std::max(0.0, rate_sq_sum_ / n - mean * mean));
    r.rate_residual_rad_s = spread / std::sqrt(n);
  }
  if (rate_max_ - rate_min_ > 2.0 * limits.still_rate_limit_rad_s) {
    format_into(r.refusal,
                "the rig moved during gyro calibration (rate spread {:.4f} rad/s, limit {:.4f}: "
                "2 x safety.still_rate_limit_rad_s)",
                rate_max_ - rate_min_, 2.0 * limits.still_rate_limit_rad_s);
  } else if (tilt_max_ - tilt_min_ > limits.tilt_spread_limit_rad) {
    format_into(r.refusal,
                "the rig moved during calibration (accelerometer angle spread {:.3f} rad, limit "
                "{:.3f})",
                tilt_max_ - tilt_min_, limits.tilt_spread_limit_rad);
  } else if (std::abs(r.gyro_bias_rad_s) > limits.gyro_bias_limit_rad_s) {
    format_into(r.refusal,
                "gyro bias {:+.4f} rad/s beyond the {:.4f} rad/s limit "
                "(safety.gyro_bias_limit_rad_s): the rig turns steadily or the gyro is faulty",
                r.gyro_bias_rad_s, limits.gyro_bias_limit_rad_s);
  } else if (std::abs(r.rest_angle_rad) > limits.tilt_limit_rad) {
    format_into(r.refusal,
                "tilt {:+.3f} rad at rest beyond the {:.3f} rad limit (safety.tilt_limit_rad)",
                r.rest_angle_rad, limits.tilt_limit_rad);
  }
  return r;
}

}  // namespace axisbench::bench
