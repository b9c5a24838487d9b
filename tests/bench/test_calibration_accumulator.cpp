// The session's calibration on its own, with hand-made IMU steps: the bias of a still rig, and
// the refusals of a rig that moves or rests beyond the tilt limit.

#include <cmath>
#include <string>

#include <gtest/gtest.h>

#include "axisbench/session/calibration_accumulator.hpp"

namespace axisbench::bench {
namespace {

constexpr double kStep = 0.02;

// One control step of a rig turning at `rate` rad/s with the accelerometer reading `tilt`.
devices::ImuStepMeasurement step_of(double rate, double tilt, double covered_s = kStep) {
  devices::ImuStepMeasurement m;
  m.angle_increment_rad = rate * covered_s;
  m.rate_rad_s = rate;
  m.accel_tilt_rad = tilt;
  m.samples = 4;
  m.covered_s = covered_s;
  return m;
}

TEST(CalibrationAccumulator, StillRigGivesTheBiasAndTheLevel) {
  CalibrationAccumulator cal(kStep);
  // A gyro bias of 0.01 rad/s with +-1 mrad/s of noise; the rig rests at 0.021 +- 0.001 rad.
  for (int i = 0; i < 100; ++i) {
    const double noise = (i % 2 == 0 ? 1.0 : -1.0) * 1e-3;
    cal.add(step_of(0.01 + noise, 0.021 + noise));
  }
  const CalibrationResult r = cal.finish(0.02, CalibrationLimits{});
  EXPECT_FALSE(r.refused()) << r.refusal.data();
  EXPECT_TRUE(r.measured);
  EXPECT_NEAR(r.gyro_bias_rad_s, 0.01, 1e-12);
  EXPECT_NEAR(r.raw_level_rad, 0.021, 1e-12);
  EXPECT_NEAR(r.rest_angle_rad, 0.001, 1e-12);  // the level offset removed
  ASSERT_TRUE(r.rate_residual_rad_s.has_value());
  EXPECT_NEAR(*r.rate_residual_rad_s, 1e-3 / std::sqrt(100.0), 1e-9);  // spread / sqrt(n)
  EXPECT_EQ(cal.steps(), 100u);
}

TEST(CalibrationAccumulator, BiasWeighsEveryStepByTheTimeItCovers) {
  CalibrationAccumulator cal(kStep);
  cal.add(step_of(0.01, 0.0, 0.02));
  cal.add(step_of(0.04, 0.0, 0.005));  // the tail of a late burst: short, so no stillness test
  cal.add(step_of(0.01, 0.0, 0.02));
  cal.add(step_of(0.01, 0.0, 0.02));
  const CalibrationResult r = cal.finish(0.0, CalibrationLimits{});
  EXPECT_FALSE(r.refused()) << r.refusal.data();
  EXPECT_NEAR(r.gyro_bias_rad_s, (3 * 0.01 * 0.02 + 0.04 * 0.005) / (3 * 0.02 + 0.005), 1e-15);
}

TEST(CalibrationAccumulator, MovingRigIsRefusedNamingTheRateSpread) {
  CalibrationAccumulator cal(kStep);
  for (int i = 0; i < 50; ++i) cal.add(step_of(i < 25 ? 0.0 : 0.1, 0.0));
  const CalibrationResult r = cal.finish(0.0, CalibrationLimits{});
  ASSERT_TRUE(r.refused());
  EXPECT_TRUE(r.measured);  // the figures are still there for the record
  EXPECT_EQ(std::string(r.refusal.data()),
            "the rig moved during gyro calibration (rate spread 0.1000 rad/s, limit 0.0400: 2 x "
            "safety.still_rate_limit_rad_s)");
}

// A steady 0.5 rad/s passes the stillness check (the rate does not vary) but is no gyro bias:
// beyond any common MEMS gyro's zero-rate offset.
TEST(CalibrationAccumulator, ABiasBeyondAnyGyrosZeroRateOffsetIsRefusedNamingTheKey) {
  CalibrationAccumulator cal(kStep);
  for (int i = 0; i < 100; ++i) cal.add(step_of(0.5, 0.0));
  const CalibrationResult r = cal.finish(0.0, CalibrationLimits{});
  ASSERT_TRUE(r.refused());
  EXPECT_EQ(std::string(r.refusal.data()),
            "gyro bias +0.5000 rad/s beyond the 0.3500 rad/s limit "
            "(safety.gyro_bias_limit_rad_s): the rig turns steadily or the gyro is faulty");
  CalibrationAccumulator modest(kStep);
  for (int i = 0; i < 100; ++i) modest.add(step_of(-0.3, 0.0));
  EXPECT_FALSE(modest.finish(0.0, CalibrationLimits{}).refused());
}

TEST(CalibrationAccumulator, TiltThatMovesIsRefused) {
  CalibrationAccumulator cal(kStep);
  for (int i = 0; i < 50; ++i) cal.add(step_of(0.0, i < 25 ? 0.0 : 0.06));
  const CalibrationResult r = cal.finish(0.0, CalibrationLimits{});
  ASSERT_TRUE(r.refused());
  EXPECT_EQ(std::string(r.refusal.data()),
            "the rig moved during calibration (accelerometer angle spread 0.060 rad, limit 0.050)");
}

TEST(CalibrationAccumulator, TiltBeyondTheLimitIsRefusedUnlessTheLevelOffsetExplainsIt) {
  CalibrationAccumulator cal(kStep);
  for (int i = 0; i < 50; ++i) cal.add(step_of(0.0, 0.4));
  const CalibrationResult beyond = cal.finish(0.0, CalibrationLimits{});
  ASSERT_TRUE(beyond.refused());
  EXPECT_EQ(std::string(beyond.refusal.data()),
            "tilt +0.400 rad at rest beyond the 0.350 rad limit (safety.tilt_limit_rad)");
  // The same readings on a rig whose accelerometer reads 0.1 rad when level: 0.3 rad at rest.
  const CalibrationResult within = cal.finish(0.1, CalibrationLimits{});
  EXPECT_FALSE(within.refused()) << within.refusal.data();
  EXPECT_NEAR(within.rest_angle_rad, 0.3, 1e-12);
}

TEST(CalibrationAccumulator, TooFewStepsWithSamplesIsRefusedAsNoData) {
  CalibrationAccumulator cal(kStep);
  devices::ImuStepMeasurement silent;  // no samples: ignored
  for (int i = 0; i < 10; ++i) cal.add(silent);
  cal.add(step_of(0.01, 0.0));
  cal.add(step_of(0.01, 0.0));
  const CalibrationResult r = cal.finish(0.0, CalibrationLimits{});
  ASSERT_TRUE(r.refused());
  EXPECT_FALSE(r.measured);
  EXPECT_EQ(std::string(r.refusal.data()), "no IMU data during calibration");
  EXPECT_EQ(cal.steps(), 2u);
  cal.add(step_of(0.01, 0.0));
  EXPECT_FALSE(cal.finish(0.0, CalibrationLimits{}).refused());
}

}  // namespace
}  // namespace axisbench::bench
