// The state predictor running the exact zero-order-hold model (control.internal_model =
// "exact") against the paper's: gain design by Ackermann's formula checked against the closed
// forms and the eigenvalues, the paper path unchanged bit for bit, and the exact predictor
// following the exact discrete plant where the paper's cannot.

#include <cmath>
#include <complex>
#include <vector>

#include <gtest/gtest.h>

#include "axisbench/control/adrc_emc_controller.hpp"
#include "axisbench/control/gain_design.hpp"
#include "axisbench/control/internal_model.hpp"

namespace axisbench::control {
namespace {

constexpr double kBeta = 0.276;
const PredictorGammas kTable1{0.276, 0.300, 0.400, 0.500};

void expect_eigenvalues_at(const Eigen::Matrix4d& m, const PredictorGammas& gammas) {
  std::vector<std::complex<double>> got = eigenvalues(m);
  std::vector<double> want;
  for (const double g : gammas) want.push_back(1.0 - g);
  std::sort(want.begin(), want.end());
  ASSERT_EQ(got.size(), 4u);
  for (std::size_t i = 0; i < 4; ++i) {
    // A repeated root splits by about sqrt(rounding) per multiplicity: compare loosely then.
    EXPECT_NEAR(got[i].real(), want[i], 1e-5) << i;
    EXPECT_NEAR(got[i].imag(), 0.0, 1e-5) << i;
  }
}

TEST(ExactPredictor, AckermannOnThePaperModelGivesTheClosedFormGains) {
  for (const double beta : {0.02, 0.276, 0.9}) {
    for (const PredictorGammas& g :
         {kTable1, PredictorGammas{0.1, 0.2, 0.3, 0.9}, PredictorGammas{0.5, 0.6, 0.7, 0.8}}) {
      SCOPED_TRACE(testing::Message() << "beta " << beta << " gamma " << g[0] << ".." << g[3]);
      const PredictorGains closed = design_predictor(beta, g);
      const PredictorGains placed = design_predictor(paper_axis_model(beta), beta, g);
      for (const auto& [a, b] : {std::pair{closed.l0, placed.l0}, std::pair{closed.l1, placed.l1},
                                 std::pair{closed.l2, placed.l2}, std::pair{closed.l3, placed.l3}})
        EXPECT_NEAR(a, b, 1e-8 * std::max(1.0, std::abs(a)));
      EXPECT_LT((predictor_loop_matrix(paper_axis_model(beta), beta, closed) -
                 predictor_loop_matrix(beta, closed))
                    .norm(),
                1e-15);
    }
  }
}

TEST(ExactPredictor, ExactDesignPlacesTheEigenvaluesAndDiffersFromThePapers) {
  for (const PredictorGammas& g :
       {kTable1, PredictorGammas{0.4, 0.5, 0.6, 0.7}, PredictorGammas{0.6, 0.7, 0.8, 0.9}}) {
    const DiscreteAxisModel exact = exact_axis_model(kBeta);
    const PredictorGains gains = design_predictor(exact, kBeta, g);
    expect_eigenvalues_at(predictor_loop_matrix(exact, kBeta, gains), g);
    // The paper's gains in the exact loop do not place them: the two designs are different.
    const PredictorGains paper = design_predictor(kBeta, g);
    EXPECT_GT(std::abs(paper.l1 - gains.l1), 1e-3);
  }
}

// Eq. 14 written out here independently of the class: the default predictor must stay it.
TEST(ExactPredictor, PaperModelIsEquation14BitForBit) {
  const PredictorGains l = design_predictor(kBeta, kTable1);
  const StatePredictor two_args(kBeta, l);
  const StatePredictor paper(kBeta, l, InternalModel::kPaper);
  PredictorState a{0.1, 0.02, -0.003, 0.004, -0.0005}, b = a, r = a;
  for (int k = 0; k < 200; ++k) {
    const double y = 0.01 * std::sin(0.3 * k), u = 0.02 * std::cos(0.17 * k), h = 1e-4 * k;
    two_args.update(a, y, u, h);
    paper.update(b, y, u, h);
    const PredictorState s = r;
    const double e = y - s.x2;
    r.x1 = s.x1 + s.x2;
    r.x2 = s.x2 + s.x3 + s.xd1 + h + l.l1 * e;
    r.x3 = (1.0 - kBeta) * s.x3 + kBeta * u + kBeta * l.l0 * e;
    r.xd1 = s.xd1 + s.xd2 + l.l2 * e;
    r.xd2 = s.xd2 + l.l3 * e;
    for (const auto* p : {&a, &b}) {
      ASSERT_EQ(p->x1, r.x1) << k;
      ASSERT_EQ(p->x2, r.x2) << k;
      ASSERT_EQ(p->x3, r.x3) << k;
      ASSERT_EQ(p->xd1, r.xd1) << k;
      ASSERT_EQ(p->xd2, r.xd2) << k;
    }
  }
}

// The exact discrete plant (scaled units, ZOH, a torque held over each step) under an arbitrary
// command and a constant disturbance, observed by each predictor through its increments.
struct ErrorAfter {
  double x2 = 0.0, xd1 = 0.0, model_error = 0.0;
};
ErrorAfter track_exact_plant(InternalModel model, int steps) {
  const DiscreteAxisModel m = exact_axis_model(kBeta);
  const PredictorGains gains = model == InternalModel::kExact ? design_predictor(m, kBeta, kTable1)
                                                              : design_predictor(kBeta, kTable1);
  const StatePredictor predictor(kBeta, gains, model);
  const double d_bar = 2e-3;
  Eigen::Vector3d x(0.0, 0.0, 0.0);
  PredictorState s;
  ErrorAfter out;
  for (int k = 0; k < steps; ++k) {
    const double u = 0.01 * std::sin(0.4 * k) + 0.004 * std::cos(1.3 * k);
    Eigen::Vector3d next = m.phi * x + m.gamma * u;
    next(0) += m.disturbance_increment * d_bar;
    next(1) += d_bar;
    const double y = next(0) - x(0);
    x = next;
    out.model_error = predictor.update(s, y, u, 0.0);
  }
  out.x2 = std::abs(s.x2 - x(1));
  out.xd1 = std::abs(s.xd1 - d_bar);
  return out;
}

TEST(ExactPredictor, FollowsTheExactPlantUnderAnyCommandWhereThePapersCannot) {
  const ErrorAfter exact = track_exact_plant(InternalModel::kExact, 400);
  EXPECT_LT(exact.x2, 1e-12);
  EXPECT_LT(exact.xd1, 1e-12);
  EXPECT_LT(std::abs(exact.model_error), 1e-12);
  // The paper's model mistakes the unmodelled part of the command's effect for disturbance.
  const ErrorAfter paper = track_exact_plant(InternalModel::kPaper, 400);
  EXPECT_GT(paper.xd1, 1e-5);
}

TEST(ExactPredictor, ControllerWithTheExactModelRejectsAConstantTorqueOnTheExactPlant) {
  AdrcEmcParams params;
  params.internal_model = InternalModel::kExact;
  AdrcEmcController controller(params);
  ASSERT_EQ(controller.predictor().internal_model(), InternalModel::kExact);
  const AxisModel& model = controller.model();
  const DiscreteAxisModel m = exact_axis_model(model.beta());
  const double d_nm = 0.2, d_bar = model.torque_to_scaled(d_nm);
  Eigen::Vector3d x(0.0, 0.0, 0.0);
  double applied = 0.0, increment = 0.0;
  for (int k = 0; k < 2000; ++k) {
    AxisStepInput in;
    in.target_rad = 0.0;
    in.angle_increment_rad = increment;
    in.applied_torque_nm = applied;
    applied = controller.step(in);
    const double u_bar = model.torque_to_scaled(applied);
    Eigen::Vector3d next = m.phi * x + m.gamma * u_bar;
    next(0) += m.disturbance_increment * d_bar;
    next(1) += d_bar;
    increment = next(0) - x(0);
    x = next;
  }
  EXPECT_NEAR(x(0), 0.0, 1e-9);  // the angle back at the target
  EXPECT_NEAR(controller.status().dist_est_nm, d_nm, 1e-9);
  EXPECT_NEAR(applied, -d_nm, 1e-9);
}

TEST(ExactPredictor, InternalModelNamesRoundTrip) {
  for (const InternalModel m : {InternalModel::kPaper, InternalModel::kExact})
    EXPECT_EQ(parse_internal_model(to_string(m)), m);
  EXPECT_FALSE(parse_internal_model("euler").has_value());
}

}  // namespace
}  // namespace axisbench::control
