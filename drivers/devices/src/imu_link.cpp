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

ImuLink::ImuLink(ImuAxisMapping mapping, double expected_period_s, double gap_factor,
                 double latency_periods)
    : mapping_(mapping),
      expected_period_us_(static_cast<std::uint64_t>(std::llround(expected_period_s * 1e6))),
      gap_factor_(gap_factor),
      max_debt_s_(latency_periods * expected_period_s) {
  if (!(expected_period_s > 0.0)) throw std::invalid_argument("IMU period must be > 0");
  if (!(latency_periods >= 0.0)) throw std::invalid_argument("IMU latency periods must be >= 0");
}

void ImuLink::reset(std::uint64_t now_us) {
  counters_ = ImuLinkCounters{};
  reset_us_ = now_us;
  counted_any_ = false;
  accounted_until_us_ = now_us;
  debt_s_ = 0.0;
  debt_increment_ = 0.0;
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
  const double previous_rate = latest_rate_;
  latest_rate_ = mapping_.about_axis(sample.rate_rad_s);
  latest_tilt_ = mapping_.tilt_rad(sample.accel_mps2);
  tilt_sum_ += latest_tilt_;
  ++step_samples_;
  accounted_until_us_ = std::max(accounted_until_us_, sample.t_us);

  // Received before the reset (queued while nobody read): its stretch belongs to nobody's step.
  if (sample.t_us <= reset_us_) return;
  const bool first = !counted_any_;
  counted_any_ = true;
  const double interval_s = std::max(sample.integration_interval_s, 0.0);
  if (interval_s <= 0.0) return;
  double integral = mapping_.about_axis(sample.rate_integral_rad);
  double covered_s = interval_s;
  if (first) {
    // The stretch before the reset belongs to nobody's step.
    const auto interval_us = static_cast<std::uint64_t>(std::llround(interval_s * 1e6));
    const std::uint64_t start_us = sample.t_us > interval_us ? sample.t_us - interval_us : 0;
    if (start_us < reset_us_) {
      covered_s = static_cast<double>(sample.t_us - std::min(sample.t_us, reset_us_)) * 1e-6;
      integral *= covered_s / interval_s;
    }
    if (covered_s <= 0.0) return;
  }
  if (sample.lost_before > 0) {
    // Lost samples' stretch (as long as this one's each): what was bridged of it keeps its
    // guess; what was not is guessed now from the rates on either side.
    counters_.lost_samples += sample.lost_before;
    const double lost_s = sample.lost_before * interval_s;
    const double settled_s = std::min(lost_s, debt_s_);
    pay_debt(settled_s, false);
    const double unbridged_s = lost_s - settled_s;
    increment_ += 0.5 * (previous_rate + integral / covered_s) * unbridged_s;
    accounted_s_ += unbridged_s;
  }
  // A late sample: its stretch was bridged; its integral replaces that part of the guess.
  const double replaced_s = std::min(covered_s, debt_s_);
  if (replaced_s > 0.0) ++counters_.late_samples;
  increment_ += integral - pay_debt(replaced_s, true);
  accounted_s_ += covered_s - replaced_s;
}

double ImuLink::pay_debt(double seconds, bool replace) {
  if (seconds <= 0.0 || debt_s_ <= 0.0) return 0.0;
  const double share = std::min(seconds / debt_s_, 1.0);
  const double guess = debt_increment_ * share;
  debt_increment_ -= guess;
  debt_s_ = share >= 1.0 ? 0.0 : debt_s_ - seconds;
  return replace ? guess : 0.0;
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
    debt_s_ += gap_s;
    debt_increment_ += latest_rate_ * gap_s;
    if (debt_s_ > max_debt_s_) {
      // Older than any plausible latency: the sensor was silent; that stretch keeps its guess.
      const double excess_s = debt_s_ - max_debt_s_;
      counters_.written_off_s += excess_s;
      debt_increment_ *= max_debt_s_ / debt_s_;
      debt_s_ = max_debt_s_;
    }
    m.extrapolated = true;
    m.extrapolated_s = gap_s;
    ++counters_.extrapolated_steps;
  }
  m.angle_increment_rad = increment_ - bias_rad_s * accounted_s_;
  m.rate_rad_s = m.angle_increment_rad / step_s;
  m.samples = step_samples_;
  m.covered_s = accounted_s_;
  m.age_s =
      now_us > accounted_until_us_ ? static_cast<double>(now_us - accounted_until_us_) * 1e-6 : 0.0;
  m.accel_tilt_rad = step_samples_ > 0 ? tilt_sum_ / step_samples_ : latest_tilt_;
  increment_ = 0.0;
  accounted_s_ = 0.0;
  tilt_sum_ = 0.0;
  step_samples_ = 0;
  return m;
}

}  // namespace axisbench::devices
