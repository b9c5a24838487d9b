#include "axisbench/control/rig_identification.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <utility>
#include <vector>

#include <Eigen/Dense>

namespace axisbench::control {
namespace {

// A linear fit at fixed (p, delay): the parameters and the residual sum of squares the
// searches minimise (the uncertainty is computed once, at the optimum, over all parameters).
struct LinearFit {
  Eigen::VectorXd theta;
  double rss = 0.0;
};

// The gyro windows: step k's mean rate covers [end[k] - length[k], end[k]] (s, on the steps'
// time axis, step k's torque starting at step_start(k)). The windows tile the sensor's time (every
// sample counted once), so their ends follow from the cumulative coverage, placed so that the
// median of t(k) - end[k] is the measured lag. Without per-step coverage every window is one step
// long.
struct Windows {
  std::vector<double> end, length, mean_rate;
};

// When step k started (s from the first row): its recorded time, else k T.
double step_start(const IdentificationData& d, std::size_t k) {
  if (d.step_time_s.size() > k) return d.step_time_s[k] - d.step_time_s[0];
  return static_cast<double>(k) * d.step_s;
}

Windows gyro_windows(const IdentificationData& d, std::size_t n) {
  Windows w;
  const double t = d.step_s;
  double cumulative = 0.0;
  std::vector<double> offsets;
  for (std::size_t k = 0; k < n; ++k) {
    const double length = d.window_s.size() >= n ? d.window_s[k] : t;
    cumulative += length;
    w.end.push_back(cumulative);
    w.length.push_back(length);
    // rate_rad_s is the increment over T; over its window the mean rate is increment / length.
    w.mean_rate.push_back(length > 0.0 ? d.rate_rad_s[k] * t / length : 0.0);
    offsets.push_back(step_start(d, k) - cumulative);
  }
  std::nth_element(offsets.begin(), offsets.begin() + static_cast<long>(n / 2), offsets.end());
  const double shift = offsets[n / 2] - d.measurement_lag_s;
  for (auto& e : w.end) e += shift;
  return w;
}

// The rows that enter a fit: k in [begin, end) whose window and the next are long enough for
// their mean rates to mean something (a step that got almost no samples is left out).
std::vector<std::size_t> usable_rows(const Windows& w, double step_s, std::size_t begin,
                                     std::size_t end) {
  std::vector<std::size_t> rows;
  for (std::size_t k = begin; k < end; ++k) {
    if (w.length[k] >= 0.25 * step_s && w.length[k + 1] >= 0.25 * step_s) rows.push_back(k);
  }
  return rows;
}

// Row k: the increment of the window means, rate(k+1) - rate(k), is the integral of the
// acceleration weighted by K_{k+1} - K_k, K_j(s) = clamp((end_j - s) / length_j, 0, 1) (a
// triangle over two steps when the windows are regular). The actuator-state regressor is that
// weighted integral of u_m (the exact first-order lag of the held torque, on a 1/20-step grid,
// delayed by `delay_s`, the command's transport delay to the actuator); the others (1, omega,
// sign(omega), sin(theta)) are taken at the windows' centre, times the weights' integral. All
// divided by T, so the coefficients are T/J, T tau0/J, ... as for regular windows.
Eigen::MatrixXd regressors(const IdentificationData& d, const Windows& w, double p,
                           const IdentificationOptions& o, const std::vector<std::size_t>& rows,
                           bool instruments, double delay_s) {
  constexpr int kSub = 20;
  const double t = d.step_s;
  const double h = t / kSub;
  const double a = std::exp(-p * h);
  const std::size_t steps = rows.empty() ? 0 : rows.back() + 2;
  // u_m at the middle of every sub-interval, from time 0 on. Step k's torque holds from its
  // start (to the sub-interval) to the next step's.
  const double span_s = step_start(d, steps) + 2 * t;
  const auto cells = static_cast<std::size_t>(std::ceil(span_s / h));
  std::vector<double> um(cells, 0.0);
  auto start_cell = [&](std::size_t k) {
    return std::min(cells,
                    static_cast<std::size_t>(std::max(0L, std::lround(step_start(d, k) / h))));
  };
  double state = 0.0;
  std::size_t cell = start_cell(0);
  for (std::size_t k = 0; k < steps && k < d.torque_nm.size(); ++k) {
    const double u = instruments ? d.excitation_nm[k] : d.torque_nm[k];
    const std::size_t until =
        k + 1 < steps && k + 1 < d.torque_nm.size() ? start_cell(k + 1) : cells;
    for (; cell < until; ++cell) {
      const double next = a * state + (1.0 - a) * u;
      um[cell] = 0.5 * (state + next);
      state = next;
    }
  }
  // u_m at time `at` (linear between the grid's midpoints; 0 before the data).
  auto um_at = [&](double at) {
    const double position = at / h - 0.5;
    if (position <= 0.0) return position > -1.0 ? um[0] * (1.0 + position) : 0.0;
    const auto i = static_cast<std::size_t>(position);
    if (i + 1 >= um.size()) return um.back();
    const double f = position - static_cast<double>(i);
    return (1.0 - f) * um[i] + f * um[i + 1];
  };
  auto kernel = [&](std::size_t j, double at) {
    return std::clamp((w.end[j] - at) / w.length[j], 0.0, 1.0);
  };
  const int columns = 3 + (o.estimate_coulomb ? 1 : 0) + (o.estimate_pendulum ? 1 : 0);
  Eigen::MatrixXd x(static_cast<Eigen::Index>(rows.size()), columns);
  for (std::size_t r = 0; r < rows.size(); ++r) {
    const std::size_t k = rows[r];
    const double from = w.end[k] - w.length[k], to = w.end[k + 1];
    double weighted = 0.0, weights = 0.0;
    for (long m = static_cast<long>(std::floor(from / h));
         m <= static_cast<long>(std::ceil(to / h)); ++m) {
      const double at = (static_cast<double>(m) + 0.5) * h;
      const double weight = kernel(k + 1, at) - kernel(k, at);
      if (weight == 0.0) continue;
      weighted += weight * h * um_at(at - delay_s);
      weights += weight * h;
    }
    // ~ omega at the centre; as an instrument, the rate two steps before (its noise is not in
    // this row's target, and the command it caused is already in the past).
    const double rate =
        instruments ? w.mean_rate[k >= 2 ? k - 2 : 0] : 0.5 * (w.mean_rate[k] + w.mean_rate[k + 1]);
    const auto row = static_cast<Eigen::Index>(r);
    int c = 0;
    x(row, c++) = weighted / t;
    x(row, c++) = weights / t;
    x(row, c++) = weights / t * rate;
    if (o.estimate_coulomb) x(row, c++) = weights / t * std::tanh(rate / 0.01);
    if (o.estimate_pendulum) x(row, c++) = weights / t * std::sin(d.angle_rad[k]);
  }
  return x;
}

Eigen::VectorXd targets(const Windows& w, const std::vector<std::size_t>& rows) {
  Eigen::VectorXd y(static_cast<Eigen::Index>(rows.size()));
  for (std::size_t r = 0; r < rows.size(); ++r) {
    y(static_cast<Eigen::Index>(r)) = w.mean_rate[rows[r] + 1] - w.mean_rate[rows[r]];
  }
  return y;
}

// The fit of theta to y by x, refused when the solver found the equations singular.
LinearFit finish_fit(bool singular, Eigen::VectorXd theta, const Eigen::MatrixXd& x,
                     const Eigen::VectorXd& y) {
  if (singular) {
    throw std::invalid_argument(
        "identification: the excitation does not separate the parameters (singular fit)");
  }
  const double rss = (y - x * theta).squaredNorm();
  return {std::move(theta), rss};
}

// Instrumental variables: theta = (Z'X)^-1 Z'y.
LinearFit fit_iv(const Eigen::MatrixXd& x, const Eigen::MatrixXd& z, const Eigen::VectorXd& y) {
  Eigen::FullPivLU<Eigen::MatrixXd> lu(z.transpose() * x);
  const bool singular = !lu.isInvertible() || lu.rcond() < 1e-12;
  return finish_fit(
      singular, singular ? Eigen::VectorXd() : Eigen::VectorXd(lu.solve(z.transpose() * y)), x, y);
}

// Least squares: theta = (X'X)^-1 X'y.
LinearFit fit(const Eigen::MatrixXd& x, const Eigen::VectorXd& y) {
  Eigen::LDLT<Eigen::MatrixXd> ldlt(x.transpose() * x);
  const bool singular = ldlt.info() != Eigen::Success || ldlt.rcond() < 1e-12;
  return finish_fit(singular,
                    singular ? Eigen::VectorXd() : Eigen::VectorXd(ldlt.solve(x.transpose() * y)),
                    x, y);
}

}  // namespace

IdentificationResult identify_rig(const IdentificationData& d, const IdentificationOptions& o) {
  const std::size_t n = std::min({d.torque_nm.size(), d.rate_rad_s.size(), d.angle_rad.size()});
  if (n < 50)
    throw std::invalid_argument("identification: too few samples (" + std::to_string(n) +
                                ", need 50)");
  const std::size_t fit_end =
      static_cast<std::size_t>(static_cast<double>(n - 1) * (1.0 - o.holdout_fraction));
  const std::size_t begin = 2;
  const Windows windows = gyro_windows(d, n);
  const std::vector<std::size_t> fit_rows = usable_rows(windows, d.step_s, begin, fit_end);
  if (fit_rows.size() < 40) {
    throw std::invalid_argument("identification: too few steps with gyro data (" +
                                std::to_string(fit_rows.size()) + ")");
  }
  const Eigen::VectorXd y = targets(windows, fit_rows);
  const bool iv = d.excitation_nm.size() >= n;
  auto solve = [&](double p, double delay_s) {
    const Eigen::MatrixXd x = regressors(d, windows, p, o, fit_rows, false, delay_s);
    return iv ? fit_iv(x, regressors(d, windows, p, o, fit_rows, true, delay_s), y) : fit(x, y);
  };
  auto rss_at = [&](double p, double delay_s) { return solve(p, delay_s).rss; };

  // Golden-section search of f over [lo, hi]; returns the argument of the minimum.
  auto golden = [](double lo, double hi, double tolerance, const auto& f) {
    const double g = (std::sqrt(5.0) - 1.0) / 2.0;
    double x1 = hi - g * (hi - lo), x2 = lo + g * (hi - lo);
    double f1 = f(x1), f2 = f(x2);
    for (int i = 0; i < 100 && hi - lo > tolerance; ++i) {
      if (f1 < f2) {
        hi = x2, x2 = x1, f2 = f1, x1 = hi - g * (hi - lo), f1 = f(x1);
      } else {
        lo = x1, x1 = x2, f1 = f2, x2 = lo + g * (hi - lo), f2 = f(x2);
      }
    }
    return 0.5 * (lo + hi);
  };
  // p on a log scale, for a given command delay.
  auto best_pole = [&](double delay_s) {
    return std::exp(golden(std::log(o.pole_min), std::log(o.pole_max), 1e-6,
                           [&](double lp) { return rss_at(std::exp(lp), delay_s); }));
  };
  // The command delay: the best of a 1 ms grid over [0, max_delay_s], then refined within one
  // grid step (p re-optimised for each delay tried).
  const double grid_s = 0.001;
  double delay = 0.0, best_rss = INFINITY;
  for (double trial = 0.0; trial <= o.max_delay_s + 1e-12; trial += grid_s) {
    const double rss = rss_at(best_pole(trial), trial);
    if (rss < best_rss) best_rss = rss, delay = trial;
  }
  delay = golden(std::max(0.0, delay - grid_s), std::min(o.max_delay_s, delay + grid_s), 1e-6,
                 [&](double trial) { return rss_at(best_pole(trial), trial); });
  const double p = best_pole(delay);
  const Eigen::MatrixXd x = regressors(d, windows, p, o, fit_rows, false, delay);
  const LinearFit f = solve(p, delay);

  // Uncertainty: the residual linearised in every parameter at the optimum, the linear ones
  // (theta) and the nonlinear pair (p, delay), whose columns are the derivatives of X theta
  // (central differences; the instruments get the same derivative of their excitation column).
  // Covariance by the instrumental-variable sandwich A^-1 S A^-T, A = Z'G, with S the
  // Newey-West (Bartlett, 10 lags) estimate of the residuals' long-run covariance: the target
  // is a difference of noisy rates, so the residuals are far from white and the textbook
  // sigma^2 (G'G)^-1 misstates the spread. A delay at the edge of its range is held fixed.
  const double hp = 0.02 * p, hd = 2e-4;
  const bool delay_free = delay - hd >= 0.0 && delay + hd <= o.max_delay_s;
  const Eigen::Index k_lin = f.theta.size();
  const Eigen::Index k_all = k_lin + 1 + (delay_free ? 1 : 0);
  const Eigen::Index rows = x.rows();
  Eigen::MatrixXd g(rows, k_all), z(rows, k_all);
  const Eigen::MatrixXd zx = iv ? regressors(d, windows, p, o, fit_rows, true, delay) : x;
  g.leftCols(k_lin) = x;
  z.leftCols(k_lin) = zx;
  auto derivative = [&](double p1, double d1, double p2, double d2, double step, bool instruments) {
    return Eigen::VectorXd((regressors(d, windows, p1, o, fit_rows, instruments, d1) -
                            regressors(d, windows, p2, o, fit_rows, instruments, d2)) *
                           f.theta / (2 * step));
  };
  g.col(k_lin) = derivative(p + hp, delay, p - hp, delay, hp, false);
  z.col(k_lin) =
      iv ? derivative(p + hp, delay, p - hp, delay, hp, true) : Eigen::VectorXd(g.col(k_lin));
  if (delay_free) {
    g.col(k_lin + 1) = derivative(p, delay + hd, p, delay - hd, hd, false);
    z.col(k_lin + 1) =
        iv ? derivative(p, delay + hd, p, delay - hd, hd, true) : Eigen::VectorXd(g.col(k_lin + 1));
  }
  const Eigen::VectorXd residual = y - x * f.theta;
  Eigen::MatrixXd long_run = Eigen::MatrixXd::Zero(k_all, k_all);
  constexpr int kNeweyWestLags = 10;
  for (int lag = 0; lag <= kNeweyWestLags && lag < rows; ++lag) {
    Eigen::MatrixXd gamma = Eigen::MatrixXd::Zero(k_all, k_all);
    for (Eigen::Index i = lag; i < rows; ++i) {
      gamma += (z.row(i).transpose() * residual(i)) * (z.row(i - lag) * residual(i - lag));
    }
    const double weight = lag == 0 ? 1.0 : 1.0 - static_cast<double>(lag) / (kNeweyWestLags + 1);
    long_run += lag == 0 ? gamma : weight * (gamma + gamma.transpose());
  }
  Eigen::FullPivLU<Eigen::MatrixXd> a_lu(z.transpose() * g);
  Eigen::MatrixXd covariance = Eigen::MatrixXd::Constant(k_all, k_all, INFINITY);
  if (a_lu.isInvertible()) {
    const Eigen::MatrixXd a_inv = a_lu.inverse();
    covariance = a_inv * long_run * a_inv.transpose();
  }

  IdentificationResult r;
  r.samples = n;
  r.actuator_pole = {p, std::sqrt(std::max(covariance(k_lin, k_lin), 0.0))};
  r.command_delay_s = delay;
  r.command_delay_sigma_s =
      delay_free ? std::sqrt(std::max(covariance(k_lin + 1, k_lin + 1), 0.0)) : 0.0;
  const double t = d.step_s;
  const double a1 = f.theta(0);
  if (!(a1 > 0.0))
    throw std::invalid_argument(
        "identification: the command does not drive the rate (non-positive gain)");
  r.inertia = {t / a1, t * std::sqrt(std::max(covariance(0, 0), 0.0)) / (a1 * a1)};
  // A parameter c_i = -T theta_i / a1 (or +): delta method with the covariance of (a1, theta_i).
  auto scaled = [&](Eigen::Index i, double sign) {
    const double v = sign * f.theta(i) / a1;
    const double dv_da1 = -sign * f.theta(i) / (a1 * a1), dv_di = sign / a1;
    const double var = dv_da1 * dv_da1 * covariance(0, 0) + dv_di * dv_di * covariance(i, i) +
                       2 * dv_da1 * dv_di * covariance(0, i);
    return Estimate{v, std::sqrt(std::max(var, 0.0))};
  };
  Eigen::Index c = 1;
  r.constant_torque = scaled(c++, 1.0);
  r.viscous = scaled(c++, -1.0);
  if (o.estimate_coulomb) r.coulomb = scaled(c++, -1.0);
  if (o.estimate_pendulum) r.pendulum = scaled(c++, 1.0);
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
  const std::vector<std::size_t> holdout_rows = usable_rows(windows, d.step_s, fit_end, n - 1);
  const Eigen::MatrixXd xh = regressors(d, windows, p, o, holdout_rows, false, delay);
  const Eigen::VectorXd yh = targets(windows, holdout_rows);
  const Eigen::VectorXd yp = xh * f.theta;
  const double mean = yh.mean();
  const double denom = (yh.array() - mean).matrix().norm();
  r.fit_percent_holdout = denom > 0 ? 100.0 * (1.0 - (yh - yp).norm() / denom) : 0.0;
  r.holdout_measured.assign(yh.data(), yh.data() + yh.size());
  r.holdout_predicted.assign(yp.data(), yp.data() + yp.size());
  return r;
}

}  // namespace axisbench::control
