#include "axisbench/control/rig_identification.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <vector>

#include <Eigen/Dense>

namespace axisbench::control {
namespace {

struct LinearFit {
  Eigen::VectorXd theta;
  Eigen::MatrixXd covariance;
  double rss = 0.0;
  double sigma2 = 0.0;
};

// Rows: step k's mean rate covers [t(k-1) - lag, t(k) - lag]; its torque u(k) acts over
// [t(k), t(k+1)]. The increment rate(k+1) - rate(k) is T times the triangle-weighted mean of the
// acceleration over [t(k-1) - lag, t(k+1) - lag]: the actuator-state regressor is that mean of
// u_m (the exact first-order lag of the held torque, on a fine grid); the others (1, omega,
// sign(omega), sin(theta)) are taken at the triangle's centre. Target: the increment.
// `delay_sub`: the command's transport delay to the actuator, in 1/20 steps (it shifts the
// rate windows against the torque the other way than the measurement lag).
Eigen::MatrixXd regressors(const IdentificationData& d, double p, const IdentificationOptions& o, std::size_t begin,
                           std::size_t end, bool instruments = false, int delay_sub = 0) {
  constexpr int kSub = 20;
  const double h = d.step_s / kSub;
  const double a = std::exp(-p * h);
  const int lag_sub = static_cast<int>(std::lround(d.measurement_lag_s / h)) - delay_sub;
  // u_m at the middle of every sub-interval, from step 0 on.
  std::vector<double> um(end * kSub + 2 * kSub, 0.0);
  double state = 0.0;
  for (std::size_t k = 0; k < end + 1 && k < d.torque_nm.size(); ++k) {
    for (int s = 0; s < kSub; ++s) {
      const double u = instruments ? d.excitation_nm[k] : d.torque_nm[k];
      const double next = a * state + (1.0 - a) * u;
      um[k * kSub + static_cast<std::size_t>(s)] = 0.5 * (state + next);
      state = next;
    }
  }
  const int columns = 3 + (o.estimate_coulomb ? 1 : 0) + (o.estimate_pendulum ? 1 : 0);
  Eigen::MatrixXd x(static_cast<Eigen::Index>(end - begin), columns);
  for (std::size_t k = begin; k < end; ++k) {
    // Triangle over [t(k-1), t(k+1)] shifted back by the lag, centre t(k) - lag.
    double weighted = 0.0, weights = 0.0;
    for (int s = -kSub; s < kSub; ++s) {
      const long index = static_cast<long>(k) * kSub + s - lag_sub;
      if (index < 0) continue;
      const double w = 1.0 - std::abs(s + 0.5) / kSub;
      weighted += w * um[static_cast<std::size_t>(index)];
      weights += w;
    }
    const auto r = static_cast<Eigen::Index>(k - begin);
    // ~ omega at the centre; as an instrument, the rate two steps before (its noise is not in
    // this row's target, and the command it caused is already in the past).
    const double rate = instruments ? d.rate_rad_s[k >= 2 ? k - 2 : 0] : 0.5 * (d.rate_rad_s[k] + d.rate_rad_s[k + 1]);
    int c = 0;
    x(r, c++) = weights > 0 ? weighted / weights : 0.0;
    x(r, c++) = 1.0;
    x(r, c++) = rate;
    if (o.estimate_coulomb) x(r, c++) = std::tanh(rate / 0.01);
    if (o.estimate_pendulum) x(r, c++) = std::sin(d.angle_rad[k]);
  }
  return x;
}

Eigen::VectorXd targets(const IdentificationData& d, std::size_t begin, std::size_t end) {
  Eigen::VectorXd y(static_cast<Eigen::Index>(end - begin));
  for (std::size_t k = begin; k < end; ++k) y(static_cast<Eigen::Index>(k - begin)) = d.rate_rad_s[k + 1] - d.rate_rad_s[k];
  return y;
}

// Instrumental variables: theta = (Z'X)^-1 Z'y, covariance sigma^2 (Z'X)^-1 Z'Z (X'Z)^-1.
LinearFit fit_iv(const Eigen::MatrixXd& x, const Eigen::MatrixXd& z, const Eigen::VectorXd& y) {
  LinearFit f;
  const Eigen::MatrixXd zx = z.transpose() * x;
  Eigen::FullPivLU<Eigen::MatrixXd> lu(zx);
  if (!lu.isInvertible() || lu.rcond() < 1e-12) {
    throw std::invalid_argument("identification: the excitation does not separate the parameters (singular fit)");
  }
  f.theta = lu.solve(z.transpose() * y);
  const Eigen::VectorXd residual = y - x * f.theta;
  f.rss = residual.squaredNorm();
  const double dof = static_cast<double>(std::max<Eigen::Index>(1, x.rows() - x.cols()));
  f.sigma2 = f.rss / dof;
  const Eigen::MatrixXd inv = lu.inverse();
  f.covariance = f.sigma2 * inv * (z.transpose() * z) * inv.transpose();
  return f;
}

LinearFit fit(const Eigen::MatrixXd& x, const Eigen::VectorXd& y) {
  LinearFit f;
  const Eigen::MatrixXd normal = x.transpose() * x;
  Eigen::LDLT<Eigen::MatrixXd> ldlt(normal);
  if (ldlt.info() != Eigen::Success || ldlt.rcond() < 1e-12) {
    throw std::invalid_argument("identification: the excitation does not separate the parameters (singular fit)");
  }
  f.theta = ldlt.solve(x.transpose() * y);
  const Eigen::VectorXd residual = y - x * f.theta;
  f.rss = residual.squaredNorm();
  const double dof = static_cast<double>(std::max<Eigen::Index>(1, x.rows() - x.cols()));
  f.sigma2 = f.rss / dof;
  f.covariance = f.sigma2 * ldlt.solve(Eigen::MatrixXd::Identity(x.cols(), x.cols()));
  return f;
}

}  // namespace

IdentificationResult identify_rig(const IdentificationData& d, const IdentificationOptions& o) {
  const std::size_t n = std::min({d.torque_nm.size(), d.rate_rad_s.size(), d.angle_rad.size()});
  if (n < 50) throw std::invalid_argument("identification: too few samples (" + std::to_string(n) + ", need 50)");
  const std::size_t fit_end = static_cast<std::size_t>(static_cast<double>(n - 1) * (1.0 - o.holdout_fraction));
  const std::size_t begin = 2;
  const Eigen::VectorXd y = targets(d, begin, fit_end);
  const bool iv = d.excitation_nm.size() >= n;
  int delay = 0;
  auto solve = [&](double p) {
    const Eigen::MatrixXd x = regressors(d, p, o, begin, fit_end, false, delay);
    return iv ? fit_iv(x, regressors(d, p, o, begin, fit_end, true, delay), y) : fit(x, y);
  };
  auto rss_at = [&](double p) { return solve(p).rss; };

  // Golden-section search of p on a log scale, for each command delay of 0..5 ms (1 ms grid):
  // the one with the smallest residual wins.
  auto search_pole = [&] {
    double lo = std::log(o.pole_min), hi = std::log(o.pole_max);
    const double g = (std::sqrt(5.0) - 1.0) / 2.0;
    double x1 = hi - g * (hi - lo), x2 = lo + g * (hi - lo);
    double f1 = rss_at(std::exp(x1)), f2 = rss_at(std::exp(x2));
    for (int i = 0; i < 80 && hi - lo > 1e-7; ++i) {
      if (f1 < f2) {
        hi = x2, x2 = x1, f2 = f1, x1 = hi - g * (hi - lo), f1 = rss_at(std::exp(x1));
      } else {
        lo = x1, x1 = x2, f1 = f2, x2 = lo + g * (hi - lo), f2 = rss_at(std::exp(x2));
      }
    }
    return std::exp(0.5 * (lo + hi));
  };
  double p = 0.0, best_rss = INFINITY;
  int best_delay = 0;
  const int max_delay = std::max(0, static_cast<int>(std::lround(0.005 / (d.step_s / 20))));
  for (delay = 0; delay <= max_delay; ++delay) {
    const double candidate = search_pole();
    const double rss = rss_at(candidate);
    if (rss < best_rss) {
      best_rss = rss;
      p = candidate;
      best_delay = delay;
    }
  }
  delay = best_delay;
  const Eigen::MatrixXd x = regressors(d, p, o, begin, fit_end, false, delay);
  const LinearFit f = solve(p);

  IdentificationResult r;
  r.samples = n;
  const double t = d.step_s;
  const double a1 = f.theta(0), s1 = std::sqrt(f.covariance(0, 0));
  if (!(a1 > 0.0)) throw std::invalid_argument("identification: the command does not drive the rate (non-positive gain)");
  r.inertia = {t / a1, t * s1 / (a1 * a1)};
  // A parameter c_i = -T theta_i / a1 (or +): delta method with the covariance of (a1, theta_i).
  auto scaled = [&](int i, double sign) {
    const double v = sign * f.theta(i) / a1;
    const double dv_da1 = -sign * f.theta(i) / (a1 * a1), dv_di = sign / a1;
    const double var = dv_da1 * dv_da1 * f.covariance(0, 0) + dv_di * dv_di * f.covariance(i, i) +
                       2 * dv_da1 * dv_di * f.covariance(0, i);
    return Estimate{v, std::sqrt(std::max(var, 0.0))};
  };
  int c = 1;
  r.constant_torque = scaled(c++, 1.0);
  r.viscous = scaled(c++, -1.0);
  if (o.estimate_coulomb) r.coulomb = scaled(c++, -1.0);
  if (o.estimate_pendulum) r.pendulum = scaled(c++, 1.0);
  // p's uncertainty from the residual's curvature in p (profile likelihood: var = 2 sigma^2 / RSS'').
  const double h = 0.02 * p;
  const double curvature = (rss_at(p + h) - 2.0 * f.rss + rss_at(p - h)) / (h * h);
  r.actuator_pole = {p, curvature > 0 ? std::sqrt(2.0 * f.sigma2 / curvature) : INFINITY};
  r.residual_rms = std::sqrt(f.rss / static_cast<double>(y.size())) / t;

  // Whiteness of the fit residuals.
  const Eigen::VectorXd e = y - x * f.theta;
  const double e0 = e.squaredNorm();
  int inside = 0;
  const int lags = 20;
  for (int lag = 1; lag <= lags; ++lag) {
    const double rho = e.head(e.size() - lag).dot(e.tail(e.size() - lag)) / e0;
    if (std::abs(rho) <= 1.96 / std::sqrt(static_cast<double>(e.size()))) ++inside;
  }
  r.whiteness_fraction = static_cast<double>(inside) / lags;

  // Held-out one-step predictions.
  r.command_delay_s = delay * d.step_s / 20;
  const Eigen::MatrixXd xh = regressors(d, p, o, fit_end, n - 1, false, delay);
  const Eigen::VectorXd yh = targets(d, fit_end, n - 1);
  const Eigen::VectorXd yp = xh * f.theta;
  const double mean = yh.mean();
  const double denom = (yh.array() - mean).matrix().norm();
  r.fit_percent_holdout = denom > 0 ? 100.0 * (1.0 - (yh - yp).norm() / denom) : 0.0;
  r.holdout_measured.assign(yh.data(), yh.data() + yh.size());
  r.holdout_predicted.assign(yp.data(), yp.data() + yp.size());
  return r;
}

}  // namespace axisbench::control
