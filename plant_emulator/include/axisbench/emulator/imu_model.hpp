#pragma once
// IMU model: a gyro with white noise, a constant bias and a bias random walk, delivering the
// latest rate and its integral over each sample; an accelerometer with gravity, the lever-arm
// tangential and centripetal accelerations, motor vibration and noise. All randomness comes from
// one seeded generator, so a seed fixes every sample.

#include <cstdint>
#include <random>

#include <boost/random/normal_distribution.hpp>

#include "axisbench/devices/imu_link.hpp"

namespace axisbench::emulator {

struct ImuParams {
  double rate_hz = 200.0;
  double gyro_noise_density = 3e-4;    ///< rad/s/sqrt(Hz)
  double gyro_bias_rad_s = 0.01;       ///< constant bias about every axis
  double gyro_bias_walk = 2e-5;        ///< rad/s/sqrt(s)
  double accel_noise_density = 0.003;  ///< m/s^2/sqrt(Hz)
  double lever_arm_m = 0.05;           ///< IMU height above the pivot
  double vibration_mps2 = 0.3;         ///< at full throttle
  double vibration_hz = 87.0;
  devices::ImuAxisMapping mapping;
};

/// The true motion of the rig over one IMU sample.
struct ImuTruth {
  std::uint64_t t_us = 0;
  double angle_rad = 0.0;         ///< at the end of the sample
  double angle_change_rad = 0.0;  ///< over the sample's interval
  double rate_rad_s = 0.0;
  double angular_accel = 0.0;
  double interval_s = 0.0;
  double mean_throttle = 0.0;  ///< drives the vibration amplitude
};

class ImuModel {
 public:
  ImuModel(const ImuParams& params, std::uint64_t seed);

  const ImuParams& params() const { return params_; }
  /// Multiplies the gyro noise (the `gyro-noise:FACTOR` fault).
  void set_gyro_noise_factor(double factor) { noise_factor_ = factor; }

  /// One sample from the true motion; advances the bias walk and the noise generator.
  devices::ImuSample sample(const ImuTruth& truth);

  /// The current gyro bias about the pivot axis (truth, for tests).
  double bias_about_axis() const { return params_.mapping.about_axis(bias_); }

 private:
  ImuParams params_;
  std::mt19937_64 rng_;
  // Boost's ziggurat normal: a third of std::normal_distribution's cost (its polar method
  // takes a log and a sqrt per pair), and the IMU draws up to twelve a sample.
  boost::random::normal_distribution<double> normal_{0.0, 1.0};
  devices::Vec3 bias_{};
  double noise_factor_ = 1.0;
  double vibration_phase_ = 0.0;
};

}  // namespace axisbench::emulator
