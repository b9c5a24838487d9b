// Rig physics against closed forms: motor lag, constant torque, pendulum period, held rig,
// friction; the IMU model's integral and tilt; determinism of the seeded emulator.

#include <cmath>
#include <numbers>

#include <gtest/gtest.h>

#include "axisbench/emulator/emulated_rig.hpp"
#include "axisbench/emulator/rig_model.hpp"

namespace axisbench::emulator {
namespace {

RigParams frictionless() {
  RigParams p;
  p.viscous_friction = 0.0;
  p.coulomb_friction_nm = 0.0;
  return p;
}

TEST(RigModel, MotorThrustIsAFirstOrderLagWithPoleP) {
  RigModel model(frictionless());
  RigState s = model.initial_state();
  const std::array<double, 4> target{5.0, 5.0, 0.0, 0.0};
  const double tau = 1.0 / 13.8;
  const int steps = static_cast<int>(std::lround(tau / 0.0005));
  for (int i = 0; i < steps; ++i) model.step(s, target);
  const double t = steps * 0.0005;
  EXPECT_NEAR(s.thrust_n[0], 5.0 * (1.0 - std::exp(-13.8 * t)), 1e-9);
}

TEST(RigModel, ConstantTorqueGivesUniformAcceleration) {
  RigParams p = frictionless();
  p.imbalance_nm = 0.08;  // 2 rad/s^2 on J = 0.04
  RigModel model(p);
  RigState s = model.initial_state();
  s.held = false;
  for (int i = 0; i < 1000; ++i) model.step(s, {});
  EXPECT_NEAR(s.rate_rad_s, 2.0 * 0.5, 1e-9);
  EXPECT_NEAR(s.angle_rad, 0.5 * 2.0 * 0.25, 1e-9);
}

TEST(RigModel, PendulumOscillatesAtItsNaturalFrequency) {
  RigParams p = frictionless();
  p.cog_offset_m = 0.002;  // m g l = 0.049 N m
  p.initial_angle_rad = 0.01;
  RigModel model(p);
  RigState s = model.initial_state();
  s.held = false;
  const double wn = std::sqrt(p.pendulum_mgl_nm() / p.inertia);
  const double period = 2.0 * std::numbers::pi / wn;
  const int steps = static_cast<int>(std::lround(period / 0.0005));
  for (int i = 0; i < steps; ++i) model.step(s, {});
  // Small-angle period; the sine's nonlinearity at 0.01 rad shifts it by ~6e-6 relative.
  EXPECT_NEAR(s.angle_rad, 0.01, 2e-5);
  EXPECT_NEAR(model.torques(s).disturbance_nm, -p.pendulum_mgl_nm() * std::sin(s.angle_rad), 1e-12);
}

TEST(RigModel, HeldRigStaysStillAndFrictionOpposesMotion) {
  RigParams p;
  p.imbalance_nm = 0.5;
  RigModel model(p);
  RigState s = model.initial_state();
  for (int i = 0; i < 100; ++i) model.step(s, {});
  EXPECT_EQ(s.angle_rad, 0.0);
  EXPECT_EQ(s.rate_rad_s, 0.0);
  s.rate_rad_s = 1.0;
  EXPECT_NEAR(model.torques(s).disturbance_nm, 0.5 - p.viscous_friction - p.coulomb_friction_nm,
              1e-9);
}

TEST(RigModel, StopsHoldTheAngle) {
  RigParams p = frictionless();
  p.imbalance_nm = 2.0;
  p.stop_angle_rad = 0.3;
  RigModel model(p);
  RigState s = model.initial_state();
  s.held = false;
  for (int i = 0; i < 4000; ++i) model.step(s, {});
  EXPECT_DOUBLE_EQ(s.angle_rad, 0.3);
}

TEST(ImuModel, NoiselessGyroIntegralIsTheTrueChangePlusBias) {
  ImuParams p;
  p.gyro_noise_density = 0.0;
  p.gyro_bias_walk = 0.0;
  p.accel_noise_density = 0.0;
  p.vibration_mps2 = 0.0;
  ImuModel imu(p, 7);
  ImuTruth truth{5000, 0.2, 0.01, 2.0, 0.0, 0.005, 0.5};
  const auto s = imu.sample(truth);
  EXPECT_NEAR(s.rate_integral_rad[0], 0.01 + 0.01 * 0.005, 1e-15);
  EXPECT_NEAR(s.rate_rad_s[0], 2.0 + 0.01, 1e-15);
  // At zero rate and acceleration the accelerometer gives the tilt exactly.
  truth.rate_rad_s = 0.0;
  EXPECT_NEAR(p.mapping.tilt_rad(imu.sample(truth).accel_mps2), 0.2, 1e-12);
}

TEST(EmulatedRig, SameSeedSameSamplesAndOneSampleEveryPeriod) {
  auto run = [](std::uint64_t seed) {
    EmulatedRig rig(RigParams{}, ImuParams{}, seed);
    std::vector<double> values;
    rig.command({3000, 3100, 0, 0});
    rig.set_held(false);
    rig.advance_to(100000, [&](const devices::ImuSample& s) {
      values.push_back(s.rate_integral_rad[0]);
      values.push_back(s.accel_mps2[1]);
    });
    return values;
  };
  const auto a = run(3), b = run(3), c = run(4);
  EXPECT_EQ(a.size(), 2u * 20u);  // 200 Hz over 100 ms
  EXPECT_EQ(a, b);
  EXPECT_NE(a, c);
}

}  // namespace
}  // namespace axisbench::emulator
