// The design model's command noise under gyro white noise (loop_noise.hpp) against the real
// controllers run in closed loop with the discrete rig and fed the same noise.
#include <cmath>
#include <limits>
#include <random>
#include <stdexcept>

#include <gtest/gtest.h>

#include "axisbench/control/controller_factory.hpp"
#include "axisbench/control/gain_design.hpp"
#include "axisbench/control/loop_noise.hpp"

namespace axisbench::control {
namespace {

constexpr double kDensity = 3e-4;  // rad/s/sqrt(Hz), the emulated IMU's

// docs/results.md's tuned cascade and Kalman-predictor rows.
ControllerParams tuned_rows() {
  ControllerParams p;
  p.pid.angle_p = 3.5454;
  p.pid.rate_p = 0.835252;
  p.pid.rate_i = 7.3355;
  p.pid.rate_d = 0.0675064;
  AdrcEmcParams& a = p.adrc_emc;
  a.internal_model = InternalModel::kExact;
  a.predictor_design = PredictorDesign::kKalman;
  a.feedback_gammas = {0.122842, 0.187548, 0.280453};
  a.guidance_gammas = {0.0462111, 0.0462111, 0.0462111};
  a.predictor_noise = predictor_noise_from_bandwidths(kDensity, 0.02, 74.0795, 73.1191);
  a.rejection_lead = 0.080506;
  a.command_filter_hz = 12.0349;
  p.ladrc.actuator_speedup = 4.0;
  p.ladrc.controller_bandwidth = 6.94664;
  p.ladrc.observer_bandwidth = 138.563;
  return p;
}

// The std of the command of `kind` holding 0 on the discrete rig, the increment it reads
// carrying white noise of density kDensity alone.
double simulated_command_std(std::string_view kind, const ControllerParams& params) {
  const StateSpace plant = discretize_rig(RigDesignModel{});
  auto controller = make_controller(parse_controller_kind(kind), params);
  controller->reset(0.0);
  std::mt19937 rng(5);
  std::normal_distribution<double> noise(0.0, kDensity * std::sqrt(0.02));
  Eigen::VectorXd x = Eigen::VectorXd::Zero(plant.states());
  double applied = 0.0, sum = 0.0, sum2 = 0.0;
  constexpr int kSettle = 2000, kSteps = 60000;
  for (int k = 0; k < kSettle + kSteps; ++k) {
    const double y = (plant.c.row(0) * x)(0) + noise(rng);
    const double u = controller->step({y, 0.0, applied});
    EXPECT_FALSE(controller->status().saturated);
    if (k >= kSettle) {
      sum += u;
      sum2 += u * u;
    }
    x = plant.a * x + plant.b * Eigen::Vector2d(u, 0.0);
    applied = u;
  }
  const double mean = sum / kSteps;
  return std::sqrt(sum2 / kSteps - mean * mean);
}

TEST(LoopNoise, TheDesignModelsCommandNoiseIsTheRealControllersInClosedLoop) {
  const ControllerParams params = tuned_rows();
  for (const char* kind : {"adrc-emc", "pid", "ladrc"}) {
    SCOPED_TRACE(kind);
    const double predicted = gyro_noise_command_std(
        controller_spec(parse_controller_kind(kind), params), RigDesignModel{}, kDensity);
    const double simulated = simulated_command_std(kind, params);
    EXPECT_GT(predicted, 1e-3);
    EXPECT_NEAR(simulated / predicted, 1.0, 0.02) << predicted << " against " << simulated;
  }
}

TEST(LoopNoise, ScalesWithTheDensityAndRefusesABadOne) {
  const ControllerParams params = tuned_rows();
  const double one = gyro_noise_command_std(controller_spec(ControllerKind::kCascadePid, params),
                                            RigDesignModel{}, kDensity);
  EXPECT_NEAR(gyro_noise_command_std(controller_spec(ControllerKind::kCascadePid, params),
                                     RigDesignModel{}, 3.0 * kDensity),
              3.0 * one, 1e-12);
  EXPECT_EQ(gyro_noise_command_std(controller_spec(ControllerKind::kCascadePid, params),
                                   RigDesignModel{}, 0.0),
            0.0);
  EXPECT_THROW(gyro_noise_command_std(controller_spec(ControllerKind::kCascadePid, params),
                                      RigDesignModel{}, -1e-4),
               std::invalid_argument);
  EXPECT_THROW(gyro_noise_command_std(controller_spec(ControllerKind::kCascadePid, params),
                                      RigDesignModel{}, std::numeric_limits<double>::quiet_NaN()),
               std::invalid_argument);
}

TEST(LoopNoise, AControllerThatDoesNotFitTheLoopOrANegativeStdIsRefused) {
  const ControllerParams params = tuned_rows();
  const ControllerSpec spec = controller_spec(ControllerKind::kCascadePid, params);
  const FeedbackLoop loop = controller_loop(spec, RigDesignModel{});
  EXPECT_THROW(increment_noise_command_std(loop, linear_model(spec), -1e-5), std::invalid_argument);
  StateSpace too_large;  // more states than the whole loop
  too_large.a = Eigen::MatrixXd::Zero(40, 40);
  too_large.b = Eigen::MatrixXd::Zero(40, 3);
  too_large.c = Eigen::MatrixXd::Zero(1, 40);
  too_large.d = Eigen::MatrixXd::Zero(1, 3);
  EXPECT_THROW(increment_noise_command_std(loop, too_large, 1e-5), std::invalid_argument);
}

TEST(LoopNoise, AnUnstableLoopHasUnboundedNoise) {
  ControllerParams params = tuned_rows();
  params.pid.rate_p = 5.0;  // far past the gain margin
  EXPECT_TRUE(std::isinf(gyro_noise_command_std(
      controller_spec(ControllerKind::kCascadePid, params), RigDesignModel{}, kDensity)));
}

}  // namespace
}  // namespace axisbench::control
