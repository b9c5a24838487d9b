#include "axisbench/emulator/emulated_rig.hpp"

#include <bit>
#include <cmath>
#include <cstdint>
#include <stdexcept>

namespace axisbench::emulator {

EmulatedRig::EmulatedRig(const RigParams& rig, const ImuParams& imu, std::uint64_t seed,
                         double gyro_noise_factor)
    : model_(rig),
      imu_(imu, seed),
      state_(model_.initial_state()),
      plant_step_us_(static_cast<std::uint64_t>(std::llround(rig.plant_step_s * 1e6))),
      imu_period_us_(static_cast<std::uint64_t>(std::llround(1e6 / imu.rate_hz))) {
  if (plant_step_us_ == 0 || imu_period_us_ % plant_step_us_ != 0) {
    throw std::invalid_argument(
        "imu.rate_hz: the IMU period must be a whole number of plant steps"
        " (rig.plant_step_s)");
  }
  imu_.set_gyro_noise_factor(gyro_noise_factor);
  next_sample_us_ = imu_period_us_;
  last_sample_angle_ = state_.angle_rad;
  command(raw_);  // the targets and mean throttle of no command
}

void EmulatedRig::command(const std::array<std::int16_t, devices::kMaxMotors>& raw) {
  // The emulated firmware hands over its outputs every tick (1 kHz), mostly unchanged: the
  // thrust targets and mean throttle are a function of `raw` alone, so they are kept.
  // Compared as one word: std::array's == is a call to memcmp here, 3 % of a simulated session.
  static_assert(sizeof raw == sizeof(std::uint64_t));
  if (have_command_ && std::bit_cast<std::uint64_t>(raw) == std::bit_cast<std::uint64_t>(raw_))
    return;
  have_command_ = true;
  raw_ = raw;
  const auto& mixer = model_.motors();
  double throttle = 0.0;
  for (std::size_t k = 0; k < devices::kMaxMotors; ++k) {
    const bool motor = static_cast<int>(k) < mixer.motor_count();
    thrust_target_[k] = motor ? mixer.thrust_of_raw(raw[k]) : 0.0;
    if (motor) throttle += mixer.throttle_of_raw(raw[k]);
  }
  mean_throttle_ = throttle / mixer.motor_count();
}

void EmulatedRig::update_auto_hold() {
  const auto& mixer = model_.motors();
  double sum = 0.0;
  for (int k = 0; k < mixer.motor_count(); ++k) sum += state_.thrust_n[static_cast<std::size_t>(k)];
  const bool hold = sum / mixer.motor_count() < auto_hold_thrust_n_;
  if (hold && !state_.held) state_.rate_rad_s = 0.0;
  state_.held = hold;
}

devices::ImuSample EmulatedRig::make_sample() {
  ImuTruth truth;
  truth.t_us = now_us_;
  truth.angle_rad = state_.angle_rad;
  truth.angle_change_rad = state_.angle_rad - last_sample_angle_;
  truth.rate_rad_s = state_.rate_rad_s;
  truth.angular_accel = model_.torques(state_).angular_accel;
  truth.interval_s = static_cast<double>(now_us_ - last_sample_us_) * 1e-6;
  truth.mean_throttle = mean_throttle_;
  last_sample_us_ = now_us_;
  last_sample_angle_ = state_.angle_rad;
  return imu_.sample(truth);
}

}  // namespace axisbench::emulator
