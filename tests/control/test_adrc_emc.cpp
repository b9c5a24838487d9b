// The ADRC-EMC unit on the discrete model itself (paper eq. 11): disturbance estimation and
// rejection, the reference generator, non-finite inputs.

#include <cmath>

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

}  // namespace
}  // namespace axisbench::control
