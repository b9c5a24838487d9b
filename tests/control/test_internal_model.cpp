// The exact zero-order-hold model of the axis against the matrix exponential, and against the
// paper's Euler-forward model, which it must equal to first order in T.

#include <cmath>

#include <gtest/gtest.h>

#include "axisbench/control/internal_model.hpp"
#include "axisbench/control/loop_margins.hpp"

namespace axisbench::control {
namespace {

// The model in physical units (theta, omega, u_m; input u in N m) from the scaled one: x_scaled
// = S x with S = diag(1, T, T^2 / J), u_bar = (T^2 / J) u.
struct Physical {
  Eigen::Matrix3d phi;
  Eigen::Vector3d gamma;
};
Physical to_physical(const DiscreteAxisModel& m, double t, double j) {
  const Eigen::Vector3d s(1.0, t, t * t / j);
  Physical p;
  p.phi = s.cwiseInverse().asDiagonal() * m.phi * s.asDiagonal();
  p.gamma = s.cwiseInverse().asDiagonal() * m.gamma * (t * t / j);
  return p;
}

TEST(ExactAxisModel, EqualsTheMatrixExponentialOfTheRig) {
  for (const double t : {0.001, 0.005, 0.020}) {
    for (const double p : {5.0, 13.8, 40.0}) {
      SCOPED_TRACE(testing::Message() << "T " << t << " p " << p);
      const double j = 0.04;
      RigDesignModel rig;
      rig.step_s = t;
      rig.inertia = j;
      rig.actuator_pole = p;
      const StateSpace plant = discretize_rig(rig);  // states theta, omega, u_m, theta_prev
      const Physical exact = to_physical(exact_axis_model(p * t), t, j);
      for (int r = 0; r < 3; ++r) {
        for (int c = 0; c < 3; ++c) {
          EXPECT_NEAR(exact.phi(r, c), plant.a(r, c),
                      1e-12 * std::max(1.0, std::abs(plant.a(r, c))))
              << r << "," << c;
        }
        EXPECT_NEAR(exact.gamma(r), plant.b(r, 0), 1e-12 * std::max(1.0, std::abs(plant.b(r, 0))))
            << r;
      }
    }
  }
}

TEST(ExactAxisModel, EqualsThePapersEulerForwardModelToFirstOrderInT) {
  const double p = 13.8, j = 0.04;
  // Each entry's difference shrinks faster than T: halving T divides it by 4 (second-order
  // term) or 8; first-order agreement means no entry differs in proportion to T.
  auto difference = [&](double t) {
    const Physical exact = to_physical(exact_axis_model(p * t), t, j);
    const Physical paper = to_physical(paper_axis_model(p * t), t, j);
    Eigen::Matrix<double, 3, 4> d;
    d << (exact.phi - paper.phi).cwiseAbs(), (exact.gamma - paper.gamma).cwiseAbs();
    return d;
  };
  bool some_second_order = false;
  for (const double t : {0.02, 0.01, 0.005}) {
    const auto d = difference(t), d_half = difference(0.5 * t);
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 4; ++c) {
        if (d(r, c) == 0.0) {
          EXPECT_LT(d_half(r, c), 1e-15);  // the exactly equal entries stay equal
          continue;
        }
        const double ratio = d_half(r, c) / d(r, c);
        EXPECT_LT(ratio, 0.27) << "entry " << r << "," << c << " at T " << t;
        // The second-order terms of the exact model: p T^2 / 2J (omega from u_m and from u),
        // T^2 / 2J (theta from u_m), beta^2 / 2 (the actuator): none is larger.
        EXPECT_LE(d(r, c) / t, std::max(0.5 * p / j, 0.5 * p * p) * t) << r << "," << c;
        some_second_order = some_second_order || ratio > 0.23;
      }
    }
  }
  // The models do differ at second order (else this test would compare a model with itself).
  EXPECT_TRUE(some_second_order);
}

TEST(ExactAxisModel, IncrementIsTheAngleStepAndTheClosedFormsHold) {
  for (const double beta : {1e-4, 0.05, 0.276, 0.9}) {
    SCOPED_TRACE(beta);
    const DiscreteAxisModel m = exact_axis_model(beta);
    const Eigen::Vector3d x(0.3, -0.02, 0.004);
    const double u = 0.01;
    const Eigen::Vector3d next = m.phi * x + m.gamma * u;
    EXPECT_NEAR(m.increment_row * x + m.increment_input * u, next(0) - x(0), 1e-15);
    const double e = std::exp(-beta);
    if (beta > 0.01) {  // where the closed forms have not cancelled away their digits
      EXPECT_NEAR(m.phi(1, 2), (1.0 - e) / beta, 1e-13);
      EXPECT_NEAR(m.phi(0, 2), (beta - 1.0 + e) / (beta * beta), 1e-12);
      EXPECT_NEAR(m.gamma(0), 0.5 - 1.0 / beta + (1.0 - e) / (beta * beta), 1e-11);
      EXPECT_NEAR(m.gamma(1), 1.0 - (1.0 - e) / beta, 1e-13);
    } else {  // the series' leading terms
      EXPECT_NEAR(m.phi(0, 2), 0.5 - beta / 6.0, beta * beta);
      EXPECT_NEAR(m.gamma(0), beta / 6.0, beta * beta);
    }
    EXPECT_NEAR(m.phi(2, 2), e, 1e-15);
  }
  const DiscreteAxisModel paper = paper_axis_model(0.276);
  EXPECT_EQ(paper.increment_row, Eigen::RowVector3d(0.0, 1.0, 0.0));
  EXPECT_THROW(exact_axis_model(0.0), std::invalid_argument);
  EXPECT_THROW(exact_axis_model(1.5), std::invalid_argument);
}

}  // namespace
}  // namespace axisbench::control
