#include "axisbench/control/gain_design.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <stdexcept>
#include <string>

#include <Eigen/Eigenvalues>
#include <Eigen/LU>

namespace axisbench::control {
namespace {

std::string format_double(double value) {
  char buffer[64];
  std::snprintf(buffer, sizeof buffer, "%.6g", value);
  return buffer;
}

void check_beta(double beta) {
  if (!(beta > 0.0 && beta < 1.0)) {
    throw std::invalid_argument("beta = " + format_double(beta) + " must lie in (0, 1)");
  }
}

// Coefficients c[k] of prod(w + gamma_j) = w^n + c[n-1] w^(n-1) + ... + c[0].
template <std::size_t N>
std::array<double, N> monic_coefficients(const std::array<double, N>& gammas) {
  std::array<double, N + 1> poly{};
  poly[0] = 1.0;  // poly[i] is the coefficient of w^i; start with the constant 1
  for (std::size_t j = 0; j < N; ++j) {
    // multiply by (w + gamma_j)
    for (std::size_t i = j + 1; i > 0; --i) poly[i] = poly[i - 1] + gammas[j] * poly[i];
    poly[0] = gammas[j] * poly[0];
  }
  std::array<double, N> c{};
  for (std::size_t i = 0; i < N; ++i) c[i] = poly[i];
  return c;
}

void check_stable(std::string_view loop, const Eigen::MatrixXd& matrix) {
  const double radius = spectral_radius(matrix);
  if (!(radius < 1.0)) {
    throw LoopDesignError(loop, std::string(loop) + ": designed loop has spectral radius " +
                                    format_double(radius) +
                                    ", not strictly inside the unit circle");
  }
}

}  // namespace

double gamma_from_bandwidth(double bandwidth_rad_s, double step_s) {
  return -std::expm1(-bandwidth_rad_s * step_s);
}

double bandwidth_from_gamma(double gamma, double step_s) {
  if (!(gamma > 0.0 && gamma < 1.0)) return std::numeric_limits<double>::quiet_NaN();
  return -std::log1p(-gamma) / step_s;
}

void check_complementary_eigenvalues(std::string_view loop, const double* gammas, int count) {
  for (int i = 0; i < count; ++i) {
    const double gamma = gammas[i];
    if (!(std::isfinite(gamma) && gamma > 0.0 && gamma < 2.0)) {
      throw LoopDesignError(loop, std::string(loop) + ": gamma[" + std::to_string(i) +
                                      "] = " + format_double(gamma) + " gives eigenvalue " +
                                      format_double(1.0 - gamma) +
                                      ", not strictly inside the unit circle (need 0 < gamma < 2)");
    }
  }
}

PredictorGains design_predictor(double beta, const PredictorGammas& gammas) {
  check_beta(beta);
  check_complementary_eigenvalues("predictor", gammas.data(), 4);
  const auto c = monic_coefficients(gammas);
  PredictorGains g;
  g.l1 = c[3] - beta;
  g.l3 = c[0] / beta;
  g.l2 = (c[1] - g.l3) / beta;
  g.l0 = (c[2] - g.l2) / beta - g.l1;
  check_stable("predictor", predictor_loop_matrix(beta, g));
  return g;
}

namespace {

// The predictor's error system (x2, x3, xd1, xd2) without correction, and its measurement row.
void predictor_pair(const DiscreteAxisModel& m, Eigen::Matrix4d& a, Eigen::RowVector4d& c) {
  // clang-format off
  a << 1.0, m.phi(1, 2), 1.0, 0.0,
       0.0, m.phi(2, 2), 0.0, 0.0,
       0.0, 0.0,         1.0, 1.0,
       0.0, 0.0,         0.0, 1.0;
  // clang-format on
  c << m.increment_row(1), m.increment_row(2), m.disturbance_increment, 0.0;
}

// The gains of a correction L = (l1, beta l0, l2, l3) of (x2, x3, xd1, xd2), after checking
// that the loop they close is stable.
PredictorGains checked_gains(std::string_view loop, const DiscreteAxisModel& model, double beta,
                             const Eigen::Vector4d& l) {
  PredictorGains g;
  g.l1 = l(0);
  g.l0 = l(1) / beta;
  g.l2 = l(2);
  g.l3 = l(3);
  check_stable(loop, predictor_loop_matrix(model, beta, g));
  return g;
}

}  // namespace

PredictorGains design_predictor(const DiscreteAxisModel& model, double beta,
                                const PredictorGammas& gammas) {
  check_beta(beta);
  check_complementary_eigenvalues("predictor", gammas.data(), 4);
  Eigen::Matrix4d a;
  Eigen::RowVector4d c;
  predictor_pair(model, a, c);
  // Ackermann for the observer: L = p(A) O^-1 e4, p(z) = prod(z - (1 - gamma)), O = [C; CA; ...].
  Eigen::Matrix4d observability;
  Eigen::RowVector4d row = c;
  for (int i = 0; i < 4; ++i) {
    observability.row(i) = row;
    row = row * a;
  }
  Eigen::Matrix4d p = Eigen::Matrix4d::Identity();
  for (const double gamma : gammas) p = p * (a - (1.0 - gamma) * Eigen::Matrix4d::Identity());
  const Eigen::Vector4d l = p * observability.inverse() * Eigen::Vector4d(0.0, 0.0, 0.0, 1.0);
  return checked_gains("predictor", model, beta, l);
}

PredictorNoise predictor_noise_from_bandwidths(double gyro_noise_density, double step_s,
                                               double step_bandwidth, double ramp_bandwidth) {
  PredictorNoise noise;
  noise.measurement = gyro_noise_density * gyro_noise_density * step_s;
  noise.step = noise.measurement * std::pow(step_bandwidth * step_s, 4);
  noise.ramp = noise.measurement * std::pow(ramp_bandwidth * step_s, 6);
  return noise;
}

namespace {

void check_noise(const PredictorNoise& noise) {
  auto require = [](bool ok, const char* what, double value) {
    if (!ok)
      throw std::invalid_argument(std::string("Kalman predictor: ") + what + " = " +
                                  format_double(value));
  };
  require(std::isfinite(noise.measurement) && noise.measurement > 0.0,
          "measurement noise variance must be > 0; it is", noise.measurement);
  require(std::isfinite(noise.step) && noise.step >= 0.0,
          "step disturbance variance must be >= 0; it is", noise.step);
  require(std::isfinite(noise.ramp) && noise.ramp > 0.0,
          "ramp disturbance variance must be > 0 (else the ramp state is not estimated); it is",
          noise.ramp);
}

Eigen::Matrix4d process_noise(const PredictorNoise& noise) {
  return Eigen::Vector4d(0.0, 0.0, noise.step, noise.ramp).asDiagonal();
}

}  // namespace

PredictorGains design_predictor_kalman(const DiscreteAxisModel& model, double beta,
                                       const PredictorNoise& noise) {
  check_beta(beta);
  check_noise(noise);
  Eigen::Matrix4d a;
  Eigen::RowVector4d c;
  predictor_pair(model, a, c);
  const Eigen::Matrix4d q = process_noise(noise);
  // The Riccati recursion of the predictor form from P = Q; it converges monotonically for a
  // detectable (A, C) and a stabilisable (A, Q^1/2), which the checks above give. Slow
  // disturbances (tiny Q / r) take up to ~1 / (w T)^2 steps to settle.
  Eigen::Matrix4d p = q + noise.measurement * Eigen::Matrix4d::Identity();
  constexpr int kMaxIterations = 2'000'000;
  for (int i = 0; i < kMaxIterations; ++i) {
    const Eigen::Vector4d pc = p * c.transpose();
    const double innovation = (c * pc)(0) + noise.measurement;
    const Eigen::Vector4d gain = a * pc / innovation;
    const Eigen::Matrix4d next = a * p * a.transpose() + q - gain * innovation * gain.transpose();
    const double change = (next - p).cwiseAbs().maxCoeff();
    p = 0.5 * (next + next.transpose());
    if (change <= 1e-13 * p.cwiseAbs().maxCoeff())
      return checked_gains("Kalman predictor", model, beta, gain);
  }
  throw std::invalid_argument("Kalman predictor: the Riccati iteration did not converge (step " +
                              format_double(noise.step) + ", ramp " + format_double(noise.ramp) +
                              ", measurement " + format_double(noise.measurement) + ")");
}

Eigen::Matrix4d predictor_error_covariance(const DiscreteAxisModel& model, double beta,
                                           const PredictorGains& gains,
                                           const PredictorNoise& noise) {
  const Eigen::Matrix4d m = predictor_loop_matrix(model, beta, gains);
  check_stable("predictor", m);
  const Eigen::Vector4d l(gains.l1, beta * gains.l0, gains.l2, gains.l3);
  const Eigen::Matrix4d driven = process_noise(noise) + noise.measurement * l * l.transpose();
  // vec(Sigma) = (I - M kron M)^-1 vec(driven), column-major vec.
  Eigen::Matrix<double, 16, 16> system = Eigen::Matrix<double, 16, 16>::Identity();
  for (int i = 0; i < 4; ++i)
    for (int j = 0; j < 4; ++j) system.block<4, 4>(4 * j, 4 * i) -= m(j, i) * m;
  const Eigen::Matrix<double, 16, 1> vec =
      system.partialPivLu().solve(Eigen::Map<const Eigen::Matrix<double, 16, 1>>(driven.data()));
  Eigen::Matrix4d sigma = Eigen::Map<const Eigen::Matrix4d>(vec.data());
  return 0.5 * (sigma + sigma.transpose());
}

TrackingGains design_tracking(std::string_view loop, double beta, const TrackingGammas& gammas) {
  check_beta(beta);
  check_complementary_eigenvalues(loop, gammas.data(), 3);
  const auto c = monic_coefficients(gammas);
  TrackingGains g;
  g.k1 = c[0] / beta;
  g.k2 = c[1] / beta;
  g.k3 = c[2] / beta - 1.0;
  check_stable(loop, tracking_loop_matrix(beta, g));
  return g;
}

Eigen::Matrix4d predictor_loop_matrix(double beta, const PredictorGains& g) {
  Eigen::Matrix4d a;
  // clang-format off
  a << 1.0 - g.l1, 1.0,        1.0, 0.0,
       -beta * g.l0, 1.0 - beta, 0.0, 0.0,
       -g.l2,       0.0,        1.0, 1.0,
       -g.l3,       0.0,        0.0, 1.0;
  // clang-format on
  return a;
}

Eigen::Matrix4d predictor_loop_matrix(const DiscreteAxisModel& model, double beta,
                                      const PredictorGains& g) {
  Eigen::Matrix4d a;
  Eigen::RowVector4d c;
  predictor_pair(model, a, c);
  const Eigen::Vector4d l(g.l1, beta * g.l0, g.l2, g.l3);
  return a - l * c;
}

Eigen::Matrix3d tracking_loop_matrix(double beta, const TrackingGains& g) {
  Eigen::Matrix3d phi;
  // clang-format off
  phi << 1.0,           1.0,           0.0,
         0.0,           1.0,           1.0,
         -beta * g.k1,  -beta * g.k2,  1.0 - beta * (1.0 + g.k3);
  // clang-format on
  return phi;
}

std::vector<std::complex<double>> eigenvalues(const Eigen::MatrixXd& matrix) {
  Eigen::EigenSolver<Eigen::MatrixXd> solver(matrix, false);
  const Eigen::VectorXcd values = solver.eigenvalues();
  std::vector<std::complex<double>> out(values.data(), values.data() + values.size());
  std::sort(out.begin(), out.end(), [](const auto& a, const auto& b) {
    return a.real() != b.real() ? a.real() < b.real() : a.imag() < b.imag();
  });
  return out;
}

double spectral_radius(const Eigen::MatrixXd& matrix) {
  double radius = 0.0;
  for (const auto& value : eigenvalues(matrix)) radius = std::max(radius, std::abs(value));
  return radius;
}

}  // namespace axisbench::control
