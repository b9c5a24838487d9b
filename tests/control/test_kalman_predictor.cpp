// The steady-state Kalman design of the state predictor (gain_design.hpp): its gains solve the
// Riccati equation, minimise the predictor's error covariance over all gains, and an ADRC-EMC
// unit built on them is quieter on gyro noise than the eigenvalue design of the same speed.

#include <cmath>
#include <random>

#include <Eigen/Eigenvalues>
#include <gtest/gtest.h>

#include "axisbench/control/adrc_emc_controller.hpp"
#include "axisbench/control/gain_design.hpp"
#include "axisbench/control/internal_model.hpp"

namespace axisbench::control {
namespace {

constexpr double kBeta = 13.8 * 0.02;
constexpr double kGyroDensity = 3e-4;

PredictorNoise table1_like_noise() {
  return predictor_noise_from_bandwidths(kGyroDensity, 0.02, 15.0, 10.0);
}

TEST(KalmanPredictor, NoiseFromBandwidthsScalesWithTheStep) {
  const auto n = predictor_noise_from_bandwidths(kGyroDensity, 0.02, 15.0, 10.0);
  EXPECT_DOUBLE_EQ(n.measurement, kGyroDensity * kGyroDensity * 0.02);
  EXPECT_NEAR(n.step / n.measurement, std::pow(0.3, 4), 1e-15);
  EXPECT_NEAR(n.ramp / n.measurement, std::pow(0.2, 6), 1e-15);
}

TEST(KalmanPredictor, GainsAreStableAndLeaveTheActuatorToItsCommand) {
  for (const auto& model : {paper_axis_model(kBeta), exact_axis_model(kBeta)}) {
    const auto noise = table1_like_noise();
    const PredictorGains g = design_predictor_kalman(model, kBeta, noise);
    EXPECT_LT(spectral_radius(predictor_loop_matrix(model, kBeta, g)), 1.0);
    // The actuator state has no process noise and a stable mode: the filter leaves it to the
    // known command (its gain tends to zero).
    EXPECT_NEAR(g.l0, 0.0, 1e-6);
    EXPECT_GT(g.l1, 0.0);
    EXPECT_GT(g.l2, 0.0);
    EXPECT_GT(g.l3, 0.0);
  }
}

TEST(KalmanPredictor, NoOtherGainGivesASmallerErrorCovariance) {
  const auto model = exact_axis_model(kBeta);
  const auto noise = table1_like_noise();
  const PredictorGains best = design_predictor_kalman(model, kBeta, noise);
  const Eigen::Matrix4d sigma = predictor_error_covariance(model, kBeta, best, noise);
  std::mt19937 rng(7);
  std::normal_distribution<double> jitter(0.0, 0.05);
  int compared = 0;
  for (int i = 0; i < 200; ++i) {
    PredictorGains g = best;
    g.l0 += jitter(rng);
    g.l1 *= 1.0 + jitter(rng);
    g.l2 *= 1.0 + jitter(rng);
    g.l3 *= 1.0 + jitter(rng);
    if (!(spectral_radius(predictor_loop_matrix(model, kBeta, g)) < 1.0)) continue;
    const Eigen::Matrix4d other = predictor_error_covariance(model, kBeta, g, noise);
    // Sigma_other - Sigma_kalman is positive semi-definite: every state, every combination.
    const Eigen::Matrix4d diff = other - sigma;
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix4d> solver(diff);
    EXPECT_GE(solver.eigenvalues().minCoeff(), -1e-9 * sigma.norm()) << "sample " << i;
    ++compared;
  }
  EXPECT_GT(compared, 100);
  // And the eigenvalue design of Table 1 is not optimal for this noise.
  const PredictorGains placed = design_predictor(model, kBeta, {0.276, 0.3, 0.4, 0.5});
  EXPECT_GT(predictor_error_covariance(model, kBeta, placed, noise).trace(), sigma.trace());
}

TEST(KalmanPredictor, FasterDisturbanceGivesFasterPredictor) {
  const auto model = exact_axis_model(kBeta);
  const auto slow = design_predictor_kalman(
      model, kBeta, predictor_noise_from_bandwidths(kGyroDensity, 0.02, 5.0, 3.0));
  const auto fast = design_predictor_kalman(
      model, kBeta, predictor_noise_from_bandwidths(kGyroDensity, 0.02, 30.0, 20.0));
  EXPECT_LT(spectral_radius(predictor_loop_matrix(model, kBeta, fast)),
            spectral_radius(predictor_loop_matrix(model, kBeta, slow)));
  EXPECT_GT(fast.l2, slow.l2);
}

AdrcEmcParams kalman_unit() {
  AdrcEmcParams p;
  p.internal_model = InternalModel::kExact;
  p.predictor_design = PredictorDesign::kKalman;
  p.predictor_noise = predictor_noise_from_bandwidths(kGyroDensity, 0.02, 2.0, 45.0);
  p.feedback_gammas = {0.045, 0.072, 0.115};
  p.guidance_gammas = {0.1, 0.1, 0.1};
  return p;
}

// The std of the command's step-to-step change of a unit fed white gyro noise alone, open loop
// (the command moves nothing): its high-frequency noise gain. (The command itself wanders with
// the integrated noise of the angle estimate, which no closed loop holds here.)
double command_change_std_on_gyro_noise(const AdrcEmcParams& params) {
  AdrcEmcController unit(params);
  unit.reset(0.0);
  std::mt19937 rng(3);
  std::normal_distribution<double> increment(0.0, kGyroDensity * std::sqrt(0.02));
  double sum2 = 0.0, applied = 0.0;
  constexpr int kSteps = 20000;
  for (int k = 0; k < kSteps; ++k) {
    const double command = unit.step({increment(rng), 0.0, applied});
    sum2 += (command - applied) * (command - applied);
    applied = command;
  }
  return std::sqrt(sum2 / kSteps);
}

TEST(KalmanPredictor, TheLeadAndTheCommandFilterLowerTheNoiseTheyPass) {
  const AdrcEmcParams eq15 = kalman_unit();
  AdrcEmcParams less_lead = eq15;
  less_lead.rejection_lead = 0.3;
  AdrcEmcParams filtered = eq15;
  filtered.command_filter_hz = 5.0;
  const double base = command_change_std_on_gyro_noise(eq15);
  EXPECT_GT(base, 0.0);
  EXPECT_LT(command_change_std_on_gyro_noise(less_lead), 0.8 * base);
  EXPECT_LT(command_change_std_on_gyro_noise(filtered), 0.8 * base);
}

TEST(KalmanPredictor, LeadAndFilterOutOfRangeAreRefused) {
  AdrcEmcParams p = kalman_unit();
  p.rejection_lead = 1.5;
  EXPECT_THROW(AdrcEmcController{p}, std::invalid_argument);
  p = kalman_unit();
  p.command_filter_hz = 25.0;  // the Nyquist rate at 20 ms
  EXPECT_THROW(AdrcEmcController{p}, std::invalid_argument);
  p.command_filter_hz = -1.0;
  EXPECT_THROW(AdrcEmcController{p}, std::invalid_argument);
}

TEST(KalmanPredictor, BadNoiseIsRefusedNamingIt) {
  const auto model = exact_axis_model(kBeta);
  PredictorNoise n = table1_like_noise();
  n.measurement = 0.0;
  EXPECT_THROW(
      {
        try {
          design_predictor_kalman(model, kBeta, n);
        } catch (const std::invalid_argument& e) {
          EXPECT_NE(std::string(e.what()).find("measurement"), std::string::npos);
          throw;
        }
      },
      std::invalid_argument);
  n = table1_like_noise();
  n.ramp = 0.0;
  EXPECT_THROW(design_predictor_kalman(model, kBeta, n), std::invalid_argument);
  n = table1_like_noise();
  n.step = std::nan("");
  EXPECT_THROW(design_predictor_kalman(model, kBeta, n), std::invalid_argument);
}

}  // namespace
}  // namespace axisbench::control
