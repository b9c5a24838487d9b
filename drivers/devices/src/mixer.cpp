#include "axisbench/devices/mixer.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

namespace axisbench::devices {

MixerGeometry parse_geometry(std::string_view text) {
  if (text == "plus") return MixerGeometry::kPlusPair;
  if (text == "x") return MixerGeometry::kXQuad;
  throw std::invalid_argument("mixer geometry '" + std::string(text) +
                              "' is unknown; accepted: plus, x");
}

std::string_view geometry_name(MixerGeometry geometry) {
  return geometry == MixerGeometry::kPlusPair ? "plus" : "x";
}

double ThrustCurve::thrust_n(double throttle) const {
  const double c = std::clamp(throttle, 0.0, 1.0);
  return max_thrust_n * (quadratic_fraction * c * c + (1.0 - quadratic_fraction) * c);
}

double ThrustCurve::throttle(double thrust) const {
  const double f = std::clamp(thrust, 0.0, max_thrust_n) / max_thrust_n;
  const double a = quadratic_fraction;
  if (a < 1e-12) return f;
  // Positive root of a c^2 + (1 - a) c - f = 0.
  const double b = 1.0 - a;
  return std::clamp((-b + std::sqrt(b * b + 4.0 * a * f)) / (2.0 * a), 0.0, 1.0);
}

Mixer::Mixer(const MixerParams& params) : params_(params) {
  if (!(params.inter_axis_m > 0.0)) throw std::invalid_argument("mixer inter_axis_m must be > 0");
  if (!(params.curve.max_thrust_n > 0.0)) {
    throw std::invalid_argument("esc max_thrust_n must be > 0");
  }
  if (!(params.curve.quadratic_fraction >= 0.0 && params.curve.quadratic_fraction <= 1.0)) {
    throw std::invalid_argument("esc quadratic_fraction must lie in [0, 1]");
  }
  if (!(params.base_thrust_n >= 0.0 && params.base_thrust_n <= params.curve.max_thrust_n)) {
    throw std::invalid_argument("base_thrust_n must lie in [0, max_thrust_n]");
  }
  if (params.command_bits < 4 || params.command_bits > 13) {
    throw std::invalid_argument("esc command_bits must lie in [4, 13]");
  }
  const double arm = 0.5 * params.inter_axis_m;
  if (params.geometry == MixerGeometry::kPlusPair) {
    motor_count_ = 2;
    arms_ = {arm, -arm, 0.0, 0.0};
  } else {
    motor_count_ = 4;
    const double a = arm / std::sqrt(2.0);
    arms_ = {a, a, -a, -a};
  }
  for (int k = 0; k < motor_count_; ++k)
    arm_sq_ += arms_[static_cast<std::size_t>(k)] * arms_[static_cast<std::size_t>(k)];
  levels_ = std::ldexp(1.0, params.command_bits) - 1.0;
}

std::int16_t Mixer::quantize(double throttle) const {
  const double level = std::round(std::clamp(throttle, 0.0, 1.0) * levels_);
  return static_cast<std::int16_t>(std::lround(level * kRawCommandMax / levels_));
}

double Mixer::throttle_of_raw(int raw) const {
  const double c = std::clamp(static_cast<double>(raw) / kRawCommandMax, 0.0, 1.0);
  return std::round(c * levels_) / levels_;
}

double Mixer::torque_of(const std::array<double, kMaxMotors>& thrust_n) const {
  double torque = 0.0;
  for (std::size_t k = 0; k < kMaxMotors; ++k) torque += arms_[k] * thrust_n[k];
  return torque;
}

MixerOutput Mixer::mix(double torque_nm, double base_fraction) const {
  const double torque = std::isfinite(torque_nm) ? torque_nm : 0.0;
  const double base = params_.base_thrust_n * std::clamp(base_fraction, 0.0, 1.0);
  MixerOutput out;
  for (std::size_t k = 0; k < static_cast<std::size_t>(motor_count_); ++k) {
    // Least-norm split: each motor takes torque * arm_k / sum(arm^2).
    const double wanted = base + torque * arms_[k] / arm_sq_;
    const double clamped = std::clamp(wanted, 0.0, params_.curve.max_thrust_n);
    out.clipped = out.clipped || clamped != wanted;
    out.raw[k] = quantize(params_.curve.throttle(clamped));
    out.thrust_n[k] = thrust_of_raw(out.raw[k]);
  }
  out.applied_torque_nm = torque_of(out.thrust_n);
  return out;
}

double Mixer::torque_authority_nm(double base_fraction) const {
  const double base = params_.base_thrust_n * std::clamp(base_fraction, 0.0, 1.0);
  const double headroom = std::min(base, params_.curve.max_thrust_n - base);
  double authority = std::numeric_limits<double>::infinity();
  for (std::size_t k = 0; k < static_cast<std::size_t>(motor_count_); ++k) {
    if (arms_[k] != 0.0) authority = std::min(authority, headroom * arm_sq_ / std::abs(arms_[k]));
  }
  return std::isfinite(authority) ? authority : 0.0;
}

MixerOutput Mixer::zero() const { return MixerOutput{}; }

}  // namespace axisbench::devices
