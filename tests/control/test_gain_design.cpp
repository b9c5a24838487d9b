// Gain design from complementary eigenvalues: every design is checked by computing the closed
// loop's eigenvalues numerically with Eigen (paper Table 1 sets and others), and bad sets are
// refused with a message naming the loop and the value.

#include <algorithm>
#include <cmath>
#include <complex>
#include <random>

#include <gtest/gtest.h>

#include "axisbench/control/gain_design.hpp"

namespace axisbench::control {
namespace {

constexpr double kBeta = 0.276;  // Table 1 actuator

// Coefficients of prod(z - r_k), highest power first, from a list of (complex) roots.
std::vector<std::complex<double>> poly_from_roots(const std::vector<std::complex<double>>& roots) {
  std::vector<std::complex<double>> c{1.0};
  for (const auto& r : roots) {
    std::vector<std::complex<double>> next(c.size() + 1, 0.0);
    for (std::size_t i = 0; i < c.size(); ++i) {
      next[i] += c[i];
      next[i + 1] -= r * c[i];
    }
    c = next;
  }
  return c;
}

// The computed eigenvalues must be the requested ones 1 - gamma. The characteristic polynomial
// built from the computed eigenvalues is compared to 1e-9 (well conditioned even for repeated
// eigenvalues); each eigenvalue itself to 1e-9 when the requested ones are distinct (a root of
// multiplicity m is only determined to about eps^(1/m), so clusters are compared by their mean).
template <std::size_t N>
void expect_eigenvalues(const Eigen::MatrixXd& matrix, const std::array<double, N>& gammas) {
  const auto computed = eigenvalues(matrix);
  ASSERT_EQ(computed.size(), N);
  std::vector<std::complex<double>> wanted;
  for (double g : gammas) wanted.emplace_back(1.0 - g, 0.0);
  const auto p_computed = poly_from_roots(computed);
  const auto p_wanted = poly_from_roots(wanted);
  for (std::size_t i = 0; i < p_wanted.size(); ++i) {
    EXPECT_NEAR(p_computed[i].real(), p_wanted[i].real(), 1e-9) << "coefficient " << i;
    EXPECT_NEAR(p_computed[i].imag(), 0.0, 1e-9) << "coefficient " << i;
  }
  std::vector<double> sorted(gammas.begin(), gammas.end());
  std::sort(sorted.begin(), sorted.end(), std::greater<>());  // ascending 1 - gamma
  bool distinct = true;
  for (std::size_t i = 1; i < N; ++i)
    distinct = distinct && std::abs(sorted[i] - sorted[i - 1]) > 1e-3;
  if (distinct) {
    for (std::size_t i = 0; i < N; ++i) {
      EXPECT_NEAR(computed[i].real(), 1.0 - sorted[i], 1e-9);
      EXPECT_NEAR(computed[i].imag(), 0.0, 1e-9);
    }
  } else {
    std::complex<double> sum = 0.0;
    for (const auto& c : computed) sum += c;
    double wanted_sum = 0.0;
    for (double g : gammas) wanted_sum += 1.0 - g;
    EXPECT_NEAR(sum.real(), wanted_sum, 1e-9);
  }
  EXPECT_LT(spectral_radius(matrix), 1.0);
}

TEST(GainDesign, Table1PredictorGivesRequestedEigenvalues) {
  const PredictorGammas gammas{0.276, 0.300, 0.400, 0.500};
  const auto gains = design_predictor(kBeta, gammas);
  expect_eigenvalues(predictor_loop_matrix(kBeta, gains), gammas);
}

TEST(GainDesign, Table1FeedbackAndGuidanceGiveRequestedEigenvalues) {
  const TrackingGammas gammas{0.276, 0.276, 0.276};
  const auto gains = design_tracking("feedback", kBeta, gammas);
  expect_eigenvalues(tracking_loop_matrix(kBeta, gains), gammas);
  // With all three at beta the closed form reduces to k = (beta^2, 3 beta, 2).
  EXPECT_NEAR(gains.k1, kBeta * kBeta, 1e-12);
  EXPECT_NEAR(gains.k2, 3.0 * kBeta, 1e-12);
  EXPECT_NEAR(gains.k3, 2.0, 1e-12);
}

TEST(GainDesign, ZAxisSetsOfTable1) {
  const TrackingGammas feedback_z{0.027, 0.069, 0.0173};
  expect_eigenvalues(tracking_loop_matrix(kBeta, design_tracking("feedback", kBeta, feedback_z)),
                     feedback_z);
  const PredictorGammas predictor_z{0.276, 0.276, 0.276, 0.276};
  expect_eigenvalues(predictor_loop_matrix(kBeta, design_predictor(kBeta, predictor_z)),
                     predictor_z);
}

TEST(GainDesign, RandomSetsAndBetas) {
  std::mt19937_64 rng(42);
  std::uniform_real_distribution<double> gamma(0.02, 1.2);
  std::uniform_real_distribution<double> beta(0.02, 0.9);
  for (int trial = 0; trial < 200; ++trial) {
    const double b = beta(rng);
    const PredictorGammas pg{gamma(rng), gamma(rng), gamma(rng), gamma(rng)};
    const TrackingGammas tg{gamma(rng), gamma(rng), gamma(rng)};
    SCOPED_TRACE(testing::Message() << "trial " << trial << " beta " << b);
    expect_eigenvalues(predictor_loop_matrix(b, design_predictor(b, pg)), pg);
    expect_eigenvalues(tracking_loop_matrix(b, design_tracking("guidance", b, tg)), tg);
  }
}

TEST(GainDesign, Table1BandwidthsGiveTable1GammasExactlyAt20Ms) {
  // Bit-for-bit: the default config is given as these bandwidths, and the 20 ms controller must
  // stay the paper's.
  const TrackingGammas tracking{0.276, 0.276, 0.276};
  const PredictorGammas predictor{0.276, 0.300, 0.400, 0.500};
  for (std::size_t i = 0; i < 3; ++i) {
    EXPECT_EQ(kTable1TrackingBandwidths[i], -std::log1p(-tracking[i]) / kTable1StepS);
    EXPECT_EQ(gamma_from_bandwidth(kTable1TrackingBandwidths[i], kTable1StepS), tracking[i]);
  }
  for (std::size_t i = 0; i < 4; ++i) {
    EXPECT_EQ(kTable1PredictorBandwidths[i], -std::log1p(-predictor[i]) / kTable1StepS);
    EXPECT_EQ(gamma_from_bandwidth(kTable1PredictorBandwidths[i], kTable1StepS), predictor[i]);
  }
}

TEST(GainDesign, BandwidthMapsToTheSamePoleAtAnyStep) {
  // z = exp(-w T): the eigenvalue after one 20 ms step equals twenty 1 ms eigenvalues.
  const double w = kTable1TrackingBandwidths[0];
  const double lambda_1ms = 1.0 - gamma_from_bandwidth(w, 0.001);
  EXPECT_NEAR(std::pow(lambda_1ms, 20), 1.0 - 0.276, 1e-12);
  EXPECT_NEAR(gamma_from_bandwidth(w, 0.001), 1.0 - std::pow(1.0 - 0.276, 1.0 / 20.0), 1e-15);
  EXPECT_NEAR(bandwidth_from_gamma(gamma_from_bandwidth(w, 0.005), 0.005), w, 1e-9);
  EXPECT_TRUE(std::isnan(bandwidth_from_gamma(1.2, 0.02)));  // eigenvalue -0.2: no real pole
  EXPECT_TRUE(std::isnan(bandwidth_from_gamma(0.0, 0.02)));
}

TEST(GainDesign, EigenvaluesOutsideTheUnitCircleAreRefusedNamingLoopAndValue) {
  for (double bad : {0.0, -0.1, 2.0, 2.5, std::nan("")}) {
    SCOPED_TRACE(bad);
    try {
      design_tracking("feedback", kBeta, {0.276, bad, 0.276});
      FAIL() << "accepted gamma " << bad;
    } catch (const std::invalid_argument& e) {
      const std::string what = e.what();
      EXPECT_NE(what.find("feedback"), std::string::npos) << what;
      EXPECT_NE(what.find("gamma[1]"), std::string::npos) << what;
      EXPECT_NE(what.find("unit circle"), std::string::npos) << what;
    }
  }
  try {
    design_predictor(kBeta, {0.276, 0.3, 3.0, 0.5});
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("predictor: gamma[2] = 3"), std::string::npos) << e.what();
  }
  EXPECT_THROW(design_tracking("guidance", 1.5, {0.2, 0.2, 0.2}), std::invalid_argument);
}

// A caller tells which loop's gains were refused from the error's loop(), not from its text.
TEST(GainDesign, ARefusedLoopIsNamedInTheErrorsLoop) {
  const auto loop_of = [](const auto& design) -> std::string {
    try {
      design();
    } catch (const LoopDesignError& e) {
      EXPECT_EQ(std::string(e.what()).rfind(e.loop(), 0), 0u) << e.what();
      return e.loop();
    } catch (const std::invalid_argument&) {
      return "(not a loop)";
    }
    return "(accepted)";
  };
  EXPECT_EQ(loop_of([] { design_tracking("guidance", kBeta, {0.276, 2.5, 0.276}); }), "guidance");
  EXPECT_EQ(loop_of([] { design_tracking("feedback", kBeta, {0.0, 0.276, 0.276}); }), "feedback");
  EXPECT_EQ(loop_of([] { design_predictor(kBeta, {0.276, 0.3, 3.0, 0.5}); }), "predictor");
  // A bad beta is about the model, not about one loop's gains.
  EXPECT_EQ(loop_of([] { design_tracking("guidance", 1.5, {0.2, 0.2, 0.2}); }), "(not a loop)");
}

}  // namespace
}  // namespace axisbench::control
