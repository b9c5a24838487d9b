#include "axisbench/control/internal_model.hpp"

#include <cmath>
#include <stdexcept>
#include <string>

namespace axisbench::control {
namespace {

void check_beta(double beta) {
  if (!(beta > 0.0 && beta < 1.0)) {
    throw std::invalid_argument("beta = " + std::to_string(beta) + " must lie in (0, 1)");
  }
}

// phi_k(beta) = sum_{n >= 0} (-beta)^n / (n + k)!, i.e. phi_1 = (1 - e) / beta,
// phi_2 = (beta - 1 + e) / beta^2, phi_3 = (1/2 - 1/beta + (1 - e) / beta^2) / beta: the closed
// forms lose digits to cancellation as beta -> 0 (T = 1 ms with a slow actuator gives 1e-3),
// the series does not; 30 terms reach double precision for beta < 1.
double phi_series(int k, double beta) {
  double factorial = 1.0;
  for (int i = 2; i <= k; ++i) factorial *= i;
  double term = 1.0 / factorial, sum = 0.0;
  for (int n = 0; n < 30; ++n) {
    sum += term;
    term *= -beta / (n + k + 1);
  }
  return sum;
}

}  // namespace

DiscreteAxisModel paper_axis_model(double beta) {
  check_beta(beta);
  DiscreteAxisModel m;
  // clang-format off
  m.phi << 1.0, 1.0, 0.0,
           0.0, 1.0, 1.0,
           0.0, 0.0, 1.0 - beta;
  // clang-format on
  m.gamma << 0.0, 0.0, beta;
  m.increment_row << 0.0, 1.0, 0.0;
  m.increment_input = 0.0;
  return m;
}

DiscreteAxisModel exact_axis_model(double beta) {
  check_beta(beta);
  const double e = std::exp(-beta);
  const double one_minus_e = -std::expm1(-beta);
  const double p1 = phi_series(1, beta), p2 = phi_series(2, beta), p3 = phi_series(3, beta);
  DiscreteAxisModel m;
  // clang-format off
  m.phi << 1.0, 1.0, p2,
           0.0, 1.0, p1,
           0.0, 0.0, e;
  // clang-format on
  m.gamma << beta * p3, beta * p2, one_minus_e;  // 1 - phi_1 = beta phi_2, without cancelling
  // The increment over the step: x1' - x1 = x2 + p2 x3 + gamma_1 u_bar.
  m.increment_row << 0.0, 1.0, p2;
  m.increment_input = beta * p3;
  m.disturbance_increment = 0.5;
  return m;
}

}  // namespace axisbench::control
