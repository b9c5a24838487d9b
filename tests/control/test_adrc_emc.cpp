// The ADRC-EMC unit on the discrete model itself (paper eq. 11): disturbance estimation and
// rejection, the reference generator, non-finite inputs.

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include <gtest/gtest.h>

#include "axisbench/control/adrc_emc_controller.hpp"

namespace axisbench::control {
namespace {

// The canonical model of eq. 11 in scaled units, driven through the controller's physical
// interface (torque in N m, angle increments in rad).
struct DiscreteModel {
  AxisModel model{AxisModelParams{}};
  double x1 = 0.0, x2 = 0.0, x3 = 0.0;
  double last_increment = 0.0;

  void step(double torque_nm, double d_bar) {
    const double beta = model.beta();
    const double u_bar = model.torque_to_scaled(torque_nm);
    const double n1 = x1 + x2;
    const double n2 = x2 + x3 + d_bar;
    const double n3 = (1.0 - beta) * x3 + beta * u_bar;
    last_increment = n1 - x1;
    x1 = n1;
    x2 = n2;
    x3 = n3;
  }
};

TEST(AdrcEmc, ConstantDisturbanceIsEstimatedExactlyWithZeroSteadyStateError) {
  AdrcEmcController controller{AdrcEmcParams{}};
  DiscreteModel plant;
  controller.reset(0.0);
  const double target = 0.1;
  const double d_bar = plant.model.torque_to_scaled(0.3);  // 0.3 N m
  double applied = 0.0;
  for (int i = 0; i < 600; ++i) {
    const double u = controller.step({plant.last_increment, target, applied});
    applied = u;
    plant.step(u, d_bar);
  }
  const auto& x = controller.detail().predictor;
  EXPECT_NEAR(x.xd1, d_bar, 1e-9 * std::abs(d_bar) + 1e-15);
  EXPECT_NEAR(x.xd2, 0.0, 1e-12);
  EXPECT_NEAR(plant.x1, target, 1e-9);
  EXPECT_NEAR(x.x1, plant.x1, 1e-9);
  EXPECT_NEAR(controller.status().dist_est_nm, 0.3, 1e-7);
  EXPECT_NEAR(controller.status().u_cmd_nm, -0.3, 1e-7);
}

TEST(AdrcEmc, RampDisturbanceIsEstimatedWithZeroSteadyStateError) {
  AdrcEmcController controller{AdrcEmcParams{}};
  DiscreteModel plant;
  controller.reset(0.0);
  const double target = -0.05;
  const double slope = plant.model.torque_to_scaled(0.001);  // 0.05 N m/s, 0.8 N m at the end
  double applied = 0.0;
  double d_bar = 0.0;
  double angle_100_steps_before = 0.0;
  for (int i = 0; i < 800; ++i) {
    d_bar = slope * i;
    const double u = controller.step({plant.last_increment, target, applied});
    applied = u;
    plant.step(u, d_bar);
    if (i == 699) angle_100_steps_before = plant.x1;
  }
  EXPECT_FALSE(controller.status().saturated);
  const auto& x = controller.detail().predictor;
  const auto& d = controller.detail();
  EXPECT_NEAR(x.xd2, slope, 1e-9 * slope);
  // xd1 is the estimate of the disturbance acting over the current step, the last one applied.
  EXPECT_NEAR(x.xd1, d_bar, 1e-9 * d_bar);
  // Zero steady-state tracking error: every error component of eq. 15 vanishes ...
  EXPECT_NEAR(d.e1, 0.0, 1e-9);
  EXPECT_NEAR(d.e2, 0.0, 1e-12);
  EXPECT_NEAR(d.e3, 0.0, 1e-12);
  // ... and the true angle stands still under the growing disturbance. (The estimate x1 is the
  // integral of the predicted x2, so the transient's model errors leave it a small constant
  // offset from the truth; that offset must be tiny and no longer grow.)
  EXPECT_NEAR(plant.x1, angle_100_steps_before, 1e-9);
  EXPECT_NEAR(plant.x1, target, 1e-3);
  // The 1/beta term of M is what makes this possible: the command leads the ramp by it.
  EXPECT_NEAR(d.u_rejection, x.xd1 + x.xd2 / plant.model.beta(), 1e-15);
}

TEST(AdrcEmc, ReferenceCommandPeakForAStepIsKg1TimesTheStep) {
  AdrcEmcController controller{AdrcEmcParams{}};
  controller.reset(0.0);
  controller.step({0.0, 0.1, 0.0});
  const auto& model = controller.model();
  const double kg1 = controller.guidance_gains().k1;
  EXPECT_NEAR(controller.status().u_ref_nm, model.scaled_to_torque(kg1 * 0.1), 1e-12);
  EXPECT_LT(controller.status().u_ref_nm, 1.0);  // Table 1: 0.76 N m for 0.1 rad
}

TEST(AdrcEmc, GuidanceConvergesToTheTarget) {
  AdrcEmcController controller{AdrcEmcParams{}};
  DiscreteModel plant;
  controller.reset(0.0);
  double applied = 0.0;
  for (int i = 0; i < 300; ++i) {
    applied = controller.step({plant.last_increment, 0.2, applied});
    plant.step(applied, 0.0);
  }
  EXPECT_NEAR(controller.status().ref_angle_rad, 0.2, 1e-9);
  EXPECT_NEAR(controller.status().u_ref_nm, 0.0, 1e-9);
}

TEST(AdrcEmc, ResetStartsEveryStateAtTheGivenAngle) {
  AdrcEmcController controller{AdrcEmcParams{}};
  controller.reset(0.05);
  const double u = controller.step({0.0, 0.05, 0.0});
  EXPECT_DOUBLE_EQ(controller.status().est_angle_rad, 0.05);
  EXPECT_DOUBLE_EQ(controller.status().ref_angle_rad, 0.05);
  EXPECT_DOUBLE_EQ(u, 0.0);
}

TEST(AdrcEmc, NonFiniteInputsNeverReachTheState) {
  AdrcEmcController controller{AdrcEmcParams{}};
  controller.reset(0.0);
  controller.step({0.0, 0.1, 0.0});
  const double nan = std::nan("");
  const double inf = std::numeric_limits<double>::infinity();
  for (const AxisStepInput& bad : {AxisStepInput{nan, 0.1, 0.0}, AxisStepInput{0.0, inf, 0.0},
                                   AxisStepInput{0.0, 0.1, nan}, AxisStepInput{-inf, nan, inf}}) {
    const double u = controller.step(bad);
    EXPECT_TRUE(std::isfinite(u));
    EXPECT_TRUE(controller.status().input_rejected);
    const auto& x = controller.detail().predictor;
    for (double v : {x.x1, x.x2, x.x3, x.xd1, x.xd2}) EXPECT_TRUE(std::isfinite(v));
    EXPECT_DOUBLE_EQ(controller.status().target_rad, 0.1);  // the last finite target is kept
  }
  EXPECT_EQ(controller.status().rejected_inputs, 4u);
  controller.step({0.0, 0.1, 0.0});
  EXPECT_FALSE(controller.status().input_rejected);
}

TEST(AdrcEmc, CommandNeverExceedsTheTorqueLimit) {
  AdrcEmcController controller{AdrcEmcParams{}};
  controller.reset(0.0);
  const double u = controller.step({0.0, 1.0, 0.0});  // 1 rad step: u_ref alone is 7.6 N m
  EXPECT_DOUBLE_EQ(u, 1.5);
  EXPECT_TRUE(controller.status().saturated);
  EXPECT_GT(controller.status().u_unlimited_nm, 1.5);
}

TEST(AdrcEmc, KnownTorqueEntersPredictorAndControlLaw) {
  AdrcEmcParams params;
  params.use_known_torque = true;
  params.known_torque = PendulumTorque{0.5};
  AdrcEmcController controller{params};
  controller.reset(0.1);
  controller.step({0.0, 0.1, 0.0});
  const double expected_h = controller.model().torque_to_scaled(-0.5 * std::sin(0.1));
  EXPECT_NEAR(controller.detail().h_bar, expected_h, 1e-15);
  // At rest on target the command cancels the known torque.
  EXPECT_NEAR(controller.status().u_cmd_nm, 0.5 * std::sin(0.1), 1e-12);
}

// Angle aiding (beyond the paper): the closed loop on the discrete model over an hour at 20 ms,
// the gyro reading a constant bias the calibration missed, the accelerometer reading the true
// angle minus the lever-arm term h alpha / g: the largest |estimate - truth| over all steps
// and over the last `tail_steps`, and the last one.
struct BiasRun {
  double max_all = 0.0;
  double max_tail = 0.0;
  double final_error = 0.0;
};

BiasRun closed_loop_with_bias(const AdrcEmcParams& params, double bias_rad_s, int steps,
                              int tail_steps, double lever_arm_m) {
  AdrcEmcController controller{params};
  DiscreteModel plant;
  const double t = plant.model.step_s();
  controller.reset(0.0);
  double applied = 0.0, accel_angle = 0.0;
  BiasRun run;
  for (int i = 0; i < steps; ++i) {
    const double target = (i / 200) % 2 == 0 ? 0.0 : 0.1;  // square wave, period 8 s
    const double u =
        controller.step({plant.last_increment + bias_rad_s * t, target, applied, accel_angle});
    applied = u;
    const double error = std::abs(controller.status().est_angle_rad - plant.x1);
    const double x2_before = plant.x2;
    plant.step(u, 0.0);
    // The samples of the step just taken: the true angle, read with the tangential
    // acceleration through the lever arm.
    const double alpha = (plant.x2 - x2_before) / (t * t);
    accel_angle = plant.x1 - lever_arm_m * alpha / kStandardGravity;
    run.max_all = std::max(run.max_all, error);
    if (i >= steps - tail_steps) run.max_tail = std::max(run.max_tail, error);
    run.final_error = error;
  }
  return run;
}

TEST(AdrcEmcAngleAiding, AConstantGyroBiasNoLongerDriftsTheEstimate) {
  const double bias = 1e-4;  // rad/s: what a 2 s calibration leaves on the emulated gyro
  const int hour = 180'000;  // 20 ms steps
  AdrcEmcParams paper;
  const BiasRun off = closed_loop_with_bias(paper, bias, hour, hour / 2, 0.05);
  // Eq. 14 integrates the bias: 0.36 rad in the hour.
  EXPECT_GT(off.final_error, 0.3);
  AdrcEmcParams aided;
  aided.angle_aiding = {true, 0.05, 0.05};
  const BiasRun on = closed_loop_with_bias(aided, bias, hour, hour / 2, 0.05);
  // Bounded: b / (2 pi f_c) = 3.2e-4 rad of steady offset, plus the transients of the steps.
  EXPECT_LT(on.max_all, 0.005);
  EXPECT_LT(on.final_error, 1e-3);
  // No slow growth: the second half no worse than the whole.
  EXPECT_LE(on.max_tail, on.max_all);
  // Without the lever-arm term removed the 0.1 rad steps' accelerations leak into the angle.
  AdrcEmcParams no_lever = aided;
  no_lever.angle_aiding.lever_arm_m = 0.0;
  const BiasRun leaky = closed_loop_with_bias(no_lever, bias, hour / 10, hour / 20, 0.05);
  EXPECT_GT(leaky.max_all, on.max_all);
}

TEST(AdrcEmcAngleAiding, OffTheAccelerometerIsNotRead) {
  // Off (the default, paper eq. 14): an accelerometer angle changes nothing, bit for bit.
  AdrcEmcController with_accel{AdrcEmcParams{}};
  AdrcEmcController without{AdrcEmcParams{}};
  DiscreteModel plant;
  double applied = 0.0;
  for (int i = 0; i < 500; ++i) {
    const double target = i < 250 ? 0.1 : -0.05;
    const double a = with_accel.step({plant.last_increment, target, applied, 0.3 * (i % 7)});
    const double b = without.step({plant.last_increment, target, applied});
    ASSERT_EQ(a, b) << i;
    ASSERT_EQ(with_accel.status().est_angle_rad, without.status().est_angle_rad) << i;
    EXPECT_EQ(with_accel.detail().aiding_correction, 0.0);
    applied = a;
    plant.step(a, 0.0);
  }
  EXPECT_EQ(without.status().rejected_inputs, 0u);  // "no accelerometer" is not a bad input
}

TEST(AdrcEmcAngleAiding, ACrossoverAtOrAboveNyquistIsRefused) {
  AdrcEmcParams params;
  params.angle_aiding = {true, 25.0, 0.0};  // Nyquist at 20 ms: 25 Hz
  EXPECT_THROW(AdrcEmcController{params}, std::invalid_argument);
  params.angle_aiding.crossover_hz = 0.0;
  EXPECT_THROW(AdrcEmcController{params}, std::invalid_argument);
  params.angle_aiding.crossover_hz = 0.05;
  EXPECT_NO_THROW(AdrcEmcController{params});
  EXPECT_NEAR(aiding_gain(0.05, 0.02), 2.0 * std::acos(-1.0) * 0.05 * 0.02, 2e-5);
}

}  // namespace
}  // namespace axisbench::control
