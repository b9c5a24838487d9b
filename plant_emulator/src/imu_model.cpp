#include "axisbench/emulator/imu_model.hpp"

#include <cmath>
#include <numbers>

#include "axisbench/emulator/rig_model.hpp"

namespace axisbench::emulator {

ImuModel::ImuModel(const ImuParams& params, std::uint64_t seed) : params_(params), rng_(seed) {
  bias_ = {params.gyro_bias_rad_s, params.gyro_bias_rad_s, params.gyro_bias_rad_s};
  vibration_phase_ = 2.0 * std::numbers::pi * std::uniform_real_distribution<double>(0, 1)(rng_);
}

devices::ImuSample ImuModel::sample(const ImuTruth& truth) {
  const double dt = truth.interval_s;
  const double sqrt_dt = std::sqrt(std::max(dt, 0.0));
  const double rate_sigma =
      noise_factor_ * params_.gyro_noise_density * std::sqrt(0.5 * params_.rate_hz);
  const double arw_sigma = noise_factor_ * params_.gyro_noise_density * sqrt_dt;
  const double accel_sigma = params_.accel_noise_density * std::sqrt(0.5 * params_.rate_hz);
  const auto& map = params_.mapping;

  devices::ImuSample s;
  s.t_us = truth.t_us;
  s.integration_interval_s = dt;
  const devices::Vec3 true_rate = map.body_vector(truth.rate_rad_s);
  const devices::Vec3 true_change = map.body_vector(truth.angle_change_rad);
  for (std::size_t i = 0; i < 3; ++i) {
    if (params_.gyro_bias_walk != 0.0) bias_[i] += params_.gyro_bias_walk * sqrt_dt * normal_(rng_);
    s.rate_rad_s[i] = true_rate[i] + bias_[i] + rate_sigma * normal_(rng_);
    s.rate_integral_rad[i] = true_change[i] + bias_[i] * dt + arw_sigma * normal_(rng_);
  }

  // Specific force at the IMU, FRD body frame, IMU at height h above the pivot (z = -h).
  const double body_angle = map.sign * truth.angle_rad;
  const double body_rate = map.sign * truth.rate_rad_s;
  const double body_accel = map.sign * truth.angular_accel;
  const double h = params_.lever_arm_m;
  const double g = kGravity;
  devices::Vec3 f{};
  if (map.axis == 0) {  // roll about x
    f = {0.0, body_accel * h - g * std::sin(body_angle),
         body_rate * body_rate * h - g * std::cos(body_angle)};
  } else {  // pitch about y
    f = {-body_accel * h + g * std::sin(body_angle), 0.0,
         body_rate * body_rate * h - g * std::cos(body_angle)};
  }
  const double t_s = static_cast<double>(truth.t_us) * 1e-6;
  const double vibration =
      params_.vibration_mps2 * truth.mean_throttle *
      std::sin(2.0 * std::numbers::pi * params_.vibration_hz * t_s + vibration_phase_);
  for (std::size_t i = 0; i < 3; ++i) {
    s.accel_mps2[i] = f[i] + vibration + accel_sigma * normal_(rng_);
  }
  return s;
}

}  // namespace axisbench::emulator
