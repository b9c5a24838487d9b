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
  // The clock offset estimate is kept: the sender's clock did not change with the session.
}

std::uint64_t ImuLink::sample_time_us(std::uint64_t receive_us, std::uint64_t sensor_us) {
  const double delay_us = static_cast<double>(receive_us) - static_cast<double>(sensor_us);
  const bool went_back = clock_synced_ && sensor_us <= last_sensor_us_;
  if (clock_synced_ && !went_back) {
    clock_offset_us_ += kClockCreep * static_cast<double>(sensor_us - last_sensor_us_);
    clock_offset_us_ = std::min(clock_offset_us_, delay_us);
  }
  if (!clock_synced_ || went_back || delay_us - clock_offset_us_ > kClockResyncS * 1e6) {
    if (clock_synced_) ++counters_.clock_resyncs;
    clock_offset_us_ = delay_us;
    clock_synced_ = true;
  }
  last_sensor_us_ = sensor_us;
  const double jitter_s = (delay_us - clock_offset_us_) * 1e-6;
  ++counters_.timestamped_samples;
  counters_.timestamp_jitter_max_s = std::max(counters_.timestamp_jitter_max_s, jitter_s);
  counters_.timestamp_jitter_sum_s += jitter_s;
  // The offset never exceeds the delay, so the sample time is never after its receive time.
  const double t_us = static_cast<double>(sensor_us) + clock_offset_us_;
  return t_us <= 0.0 ? 0 : std::min(receive_us, static_cast<std::uint64_t>(std::llround(t_us)));
}

void ImuLink::push(const ImuSample& received) {
  if (!all_finite(received.rate_rad_s) || !all_finite(received.rate_integral_rad) ||
      !all_finite(received.accel_mps2) || !std::isfinite(received.integration_interval_s)) {
    ++counters_.non_finite;
    return;
  }
  ImuSample sample = received;
  if (sample.sensor_us != 0) sample.t_us = sample_time_us(received.t_us, received.sensor_us);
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
