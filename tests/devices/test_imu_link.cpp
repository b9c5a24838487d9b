// The IMU link: per-step angle increments from the gyro integral, extrapolation over gaps
// without double counting, accelerometer tilt with the axis mapping.

#include <gtest/gtest.h>

#include <cmath>

#include "axisbench/devices/imu_link.hpp"

namespace axisbench::devices {
namespace {

ImuSample sample_at(std::uint64_t t_us, double rate, double interval_s, const ImuAxisMapping& map) {
  ImuSample s;
  s.t_us = t_us;
  s.rate_rad_s = map.body_vector(rate);
  s.rate_integral_rad = map.body_vector(rate * interval_s);
  s.integration_interval_s = interval_s;
  s.accel_mps2 = {0.0, 0.0, -9.81};
  return s;
}

TEST(ImuLink, SumsIntegralsPerStepAndRemovesBias) {
  const ImuAxisMapping map{0, 1};
  ImuLink link(map, 0.005);
  link.reset(0);
  for (int k = 1; k <= 4; ++k) link.push(sample_at(5000u * k, 0.5, 0.005, map));
  const auto m = link.take_step(20000, 0.02, 0.1);
  EXPECT_NEAR(m.angle_increment_rad, (0.5 - 0.1) * 0.02, 1e-15);
  EXPECT_NEAR(m.rate_rad_s, 0.4, 1e-12);
  EXPECT_EQ(m.samples, 4);
  EXPECT_FALSE(m.extrapolated);
  EXPECT_NEAR(m.covered_s, 0.02, 1e-12);
}

TEST(ImuLink, BridgesASilenceWithTheLatestRateAndDoesNotCountItTwice) {
  const ImuAxisMapping map{1, -1};
  ImuLink link(map, 0.005);
  link.reset(0);
  link.push(sample_at(5000, 1.0, 0.005, map));
  auto m = link.take_step(5000, 0.005, 0.0);
  EXPECT_NEAR(m.angle_increment_rad, 0.005, 1e-15);
  // No samples for 15 ms: extrapolated with the latest rate.
  m = link.take_step(20000, 0.015, 0.0);
  EXPECT_TRUE(m.extrapolated);
  EXPECT_NEAR(m.angle_increment_rad, 0.015, 1e-12);
  // A late sample covering 15-20 ms... and one covering 17.5-22.5 overlapping the bridge.
  link.push(sample_at(22500, 2.0, 0.005, map));
  m = link.take_step(22500, 0.0025, 0.0);
  EXPECT_FALSE(m.extrapolated);
  EXPECT_NEAR(m.angle_increment_rad, 2.0 * 0.0025, 1e-12);  // only the unaccounted half
  EXPECT_EQ(link.counters().extrapolated_steps, 1u);
}

TEST(ImuLink, DropsAndCountsNonFiniteAndOutOfOrderSamples) {
  const ImuAxisMapping map{0, 1};
  ImuLink link(map, 0.005);
  link.reset(0);
  link.push(sample_at(5000, 1.0, 0.005, map));
  link.push(sample_at(4000, 1.0, 0.005, map));
  auto bad = sample_at(10000, 1.0, 0.005, map);
  bad.rate_integral_rad[0] = std::nan("");
  link.push(bad);
  EXPECT_EQ(link.counters().samples, 1u);
  EXPECT_EQ(link.counters().out_of_order, 1u);
  EXPECT_EQ(link.counters().non_finite, 1u);
}

TEST(ImuAxisMapping, TiltFromGravityForEachAxisAndSign) {
  const double g = 9.81, a = 0.2;
  EXPECT_NEAR(ImuAxisMapping::parse("x").tilt_rad({0, -g * std::sin(a), -g * std::cos(a)}), a, 1e-12);
  EXPECT_NEAR(ImuAxisMapping::parse("-x").tilt_rad({0, -g * std::sin(a), -g * std::cos(a)}), -a, 1e-12);
  EXPECT_NEAR(ImuAxisMapping::parse("y").tilt_rad({g * std::sin(a), 0, -g * std::cos(a)}), a, 1e-12);
  EXPECT_NEAR(ImuAxisMapping::parse("-y").about_axis({0, 3.0, 0}), -3.0, 0);
  EXPECT_THROW(ImuAxisMapping::parse("z"), std::invalid_argument);
}

}  // namespace
}  // namespace axisbench::devices
