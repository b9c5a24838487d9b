#include "axisbench/devices/imu_link.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

namespace axisbench::devices {
namespace {
bool all_finite(const Vec3& v) {
  return std::isfinite(v[0]) && std::isfinite(v[1]) && std::isfinite(v[2]);
}
}  // namespace

ImuAxisMapping ImuAxisMapping::parse(std::string_view text) {
  if (text == "x") return {0, 1};
  if (text == "-x") return {0, -1};
  if (text == "y") return {1, 1};
  if (text == "-y") return {1, -1};
  throw std::invalid_argument("IMU axis '" + std::string(text) +
                              "' is unknown; accepted: x, -x, y, -y");
}

double ImuAxisMapping::tilt_rad(const Vec3& f) const {
  // Gravity seen in a body frame rolled by phi (about x): f = (0, -g sin phi, -g cos phi);
  // pitched by theta (about y): f = (g sin theta, 0, -g cos theta).
  const double body_angle = axis == 0 ? std::atan2(-f[1], -f[2]) : std::atan2(f[0], -f[2]);
  return sign * body_angle;
}

ImuLink::ImuLink(ImuAxisMapping mapping, double expected_period_s, double gap_factor)
    : mapping_(mapping),
      expected_period_us_(static_cast<std::uint64_t>(std::llround(expected_period_s * 1e6))),
      gap_factor_(gap_factor) {
  if (!(expected_period_s > 0.0)) throw std::invalid_argument("IMU period must be > 0");
}

void ImuLink::reset(std::uint64_t now_us) {
  counters_ = ImuLinkCounters{};
  accounted_until_us_ = now_us;
  last_sample_us_ = 0;
  latest_rate_ = 0.0;
  latest_tilt_ = 0.0;
  increment_ = 0.0;
  accounted_s_ = 0.0;
  tilt_sum_ = 0.0;
  step_samples_ = 0;
}

void ImuLink::push(const ImuSample& sample) {
  if (!all_finite(sample.rate_rad_s) || !all_finite(sample.rate_integral_rad) ||
      !all_finite(sample.accel_mps2) || !std::isfinite(sample.integration_interval_s)) {
    ++counters_.non_finite;
    return;
  }
  if (last_sample_us_ != 0 && sample.t_us <= last_sample_us_) {
    ++counters_.out_of_order;
    return;
  }
  ++counters_.samples;
  last_sample_us_ = sample.t_us;
  latest_rate_ = mapping_.about_axis(sample.rate_rad_s);
  latest_tilt_ = mapping_.tilt_rad(sample.accel_mps2);
  tilt_sum_ += latest_tilt_;
  ++step_samples_;

  // Count only the part of the sample's interval not yet accounted for (a stretch that was
  // bridged by extrapolation must not be counted twice).
  const double interval_s = std::max(sample.integration_interval_s, 0.0);
  const auto interval_us = static_cast<std::uint64_t>(std::llround(interval_s * 1e6));
  const std::uint64_t start_us = sample.t_us > interval_us ? sample.t_us - interval_us : 0;
  if (sample.t_us <= accounted_until_us_ || interval_us == 0) return;
  const std::uint64_t from_us = std::max(start_us, accounted_until_us_);
  const double fraction = static_cast<double>(sample.t_us - from_us) / static_cast<double>(interval_us);
  increment_ += fraction * mapping_.about_axis(sample.rate_integral_rad);
  accounted_s_ += static_cast<double>(sample.t_us - from_us) * 1e-6;
  accounted_until_us_ = sample.t_us;
}

ImuStepMeasurement ImuLink::take_step(std::uint64_t now_us, double step_s, double bias_rad_s) {
  ImuStepMeasurement m;
  const auto silence_limit_us =
      static_cast<std::uint64_t>(gap_factor_ * static_cast<double>(expected_period_us_));
  if (now_us > accounted_until_us_ && now_us - accounted_until_us_ > silence_limit_us) {
    // No sample for too long: bridge with the latest rate up to now.
    const double gap_s = static_cast<double>(now_us - accounted_until_us_) * 1e-6;
    increment_ += latest_rate_ * gap_s;
    accounted_s_ += gap_s;
    accounted_until_us_ = now_us;
    m.extrapolated = true;
    m.extrapolated_s = gap_s;
    ++counters_.extrapolated_steps;
  }
  m.angle_increment_rad = increment_ - bias_rad_s * accounted_s_;
  m.rate_rad_s = m.angle_increment_rad / step_s;
  m.samples = step_samples_;
  m.covered_s = accounted_s_;
  m.age_s = now_us > accounted_until_us_ ? static_cast<double>(now_us - accounted_until_us_) * 1e-6 : 0.0;
  m.accel_tilt_rad = step_samples_ > 0 ? tilt_sum_ / step_samples_ : latest_tilt_;
  increment_ = 0.0;
  accounted_s_ = 0.0;
  tilt_sum_ = 0.0;
  step_samples_ = 0;
  return m;
}

}  // namespace axisbench::devices
