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

// The grid of u_m, the regressors' actuator state: one value at the middle of every
// sub-interval h, from time 0 on, the exact first-order lag (pole p) of the torque held from
// each step's start (to the sub-interval) to the next step's, over `steps` steps.
std::vector<double> lagged_torque(const IdentificationData& d, double p, double h,
                                  std::size_t steps, bool instruments) {
  const double a = std::exp(-p * h);
  const double span_s = step_start(d, steps) + 2 * d.step_s;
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
  return um;
}

// u_m at time `at` (linear between the grid's midpoints; 0 before the data).
double lagged_torque_at(const std::vector<double>& um, double h, double at) {
  const double position = at / h - 0.5;
  if (position <= 0.0) return position > -1.0 ? um[0] * (1.0 + position) : 0.0;
  const auto i = static_cast<std::size_t>(position);
  if (i + 1 >= um.size()) return um.back();
  const double f = position - static_cast<double>(i);
  return (1.0 - f) * um[i] + f * um[i + 1];
}

// Row k's weights K_{k+1} - K_k integrated over its two windows: alone (`weights`) and times
// u_m delayed by `delay_s` (`weighted`).
struct RowIntegrals {
  double weighted = 0.0, weights = 0.0;
};

RowIntegrals row_integrals(const Windows& w, std::size_t k, const std::vector<double>& um, double h,
                           double delay_s) {
  auto kernel = [&](std::size_t j, double at) {
    return std::clamp((w.end[j] - at) / w.length[j], 0.0, 1.0);
  };
  const double from = w.end[k] - w.length[k], to = w.end[k + 1];
  RowIntegrals r;
  for (long m = static_cast<long>(std::floor(from / h)); m <= static_cast<long>(std::ceil(to / h));
       ++m) {
    const double at = (static_cast<double>(m) + 0.5) * h;
    const double weight = kernel(k + 1, at) - kernel(k, at);
    if (weight == 0.0) continue;
    r.weighted += weight * h * lagged_torque_at(um, h, at - delay_s);
    r.weights += weight * h;
  }
  return r;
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
  const std::size_t steps = rows.empty() ? 0 : rows.back() + 2;
  const std::vector<double> um = lagged_torque(d, p, h, steps, instruments);
  const int columns = 3 + (o.estimate_coulomb ? 1 : 0) + (o.estimate_pendulum ? 1 : 0);
  Eigen::MatrixXd x(static_cast<Eigen::Index>(rows.size()), columns);
  for (std::size_t r = 0; r < rows.size(); ++r) {
    const std::size_t k = rows[r];
    const RowIntegrals in = row_integrals(w, k, um, h, delay_s);
    // ~ omega at the centre; as an instrument, the rate two steps before (its noise is not in
    // this row's target, and the command it caused is already in the past).
    const double rate =
        instruments ? w.mean_rate[k >= 2 ? k - 2 : 0] : 0.5 * (w.mean_rate[k] + w.mean_rate[k + 1]);
    const auto row = static_cast<Eigen::Index>(r);
    int c = 0;
    x(row, c++) = in.weighted / t;
    x(row, c++) = in.weights / t;
    x(row, c++) = in.weights / t * rate;
    if (o.estimate_coulomb) x(row, c++) = in.weights / t * std::tanh(rate / 0.01);
    if (o.estimate_pendulum) x(row, c++) = in.weights / t * std::sin(d.angle_rad[k]);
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

// What every fit of one identification shares: the data and options, the gyro windows, the
// rows fitted (the first 1 - holdout_fraction of the samples) and their targets; `iv` when the
// excitation was recorded (instrumental variables, else least squares).
struct FitProblem {
  const IdentificationData& d;
  const IdentificationOptions& o;
  std::size_t n = 0;        ///< samples
  std::size_t fit_end = 0;  ///< the held-out rows start here
  Windows windows;
  std::vector<std::size_t> rows;
  Eigen::VectorXd y;
  bool iv = false;

  Eigen::MatrixXd x(double p, double delay_s, bool instruments) const {
    return regressors(d, windows, p, o, rows, instruments, delay_s);
  }
};

FitProblem fit_problem(const IdentificationData& d, const IdentificationOptions& o) {
  const std::size_t n = std::min({d.torque_nm.size(), d.rate_rad_s.size(), d.angle_rad.size()});
  if (n < 50)
    throw std::invalid_argument("identification: too few samples (" + std::to_string(n) +
                                ", need 50)");
  const std::size_t fit_end =
      static_cast<std::size_t>(static_cast<double>(n - 1) * (1.0 - o.holdout_fraction));
  const std::size_t begin = 2;
  Windows windows = gyro_windows(d, n);
  std::vector<std::size_t> rows = usable_rows(windows, d.step_s, begin, fit_end);
  if (rows.size() < 40) {
    throw std::invalid_argument("identification: too few steps with gyro data (" +
                                std::to_string(rows.size()) + ")");
  }
  Eigen::VectorXd y = targets(windows, rows);
  return FitProblem{d,
                    o,
                    n,
                    fit_end,
                    std::move(windows),
                    std::move(rows),
                    std::move(y),
                    d.excitation_nm.size() >= n};
}

// The linear fit at the actuator pole p and the command delay.
LinearFit solve(const FitProblem& f, double p, double delay_s) {
  const Eigen::MatrixXd x = f.x(p, delay_s, false);
  return f.iv ? fit_iv(x, f.x(p, delay_s, true), f.y) : fit(x, f.y);
}

// Golden-section search of f over [lo, hi]; returns the argument of the minimum.
template <class F>
double golden_section(double lo, double hi, double tolerance, const F& f) {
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
}

// The actuator pole of the least residual for a given command delay (searched on a log scale).
double best_pole(const FitProblem& f, double delay_s) {
  return std::exp(golden_section(std::log(f.o.pole_min), std::log(f.o.pole_max), 1e-6,
                                 [&](double lp) { return solve(f, std::exp(lp), delay_s).rss; }));
}

// The command delay: the best of a 1 ms grid over [0, max_delay_s], then refined within one
// grid step (p re-optimised for each delay tried).
double best_delay(const FitProblem& f) {
  const auto rss_at = [&](double delay_s) { return solve(f, best_pole(f, delay_s), delay_s).rss; };
  const double grid_s = 0.001;
  double delay = 0.0, best_rss = INFINITY;
  for (double trial = 0.0; trial <= f.o.max_delay_s + 1e-12; trial += grid_s) {
    const double rss = rss_at(trial);
    if (rss < best_rss) best_rss = rss, delay = trial;
  }
  return golden_section(std::max(0.0, delay - grid_s), std::min(f.o.max_delay_s, delay + grid_s),
                        1e-6, rss_at);
}

// The residual linearised in every parameter at the optimum: g = [X, d(X theta)/dp,
// d(X theta)/d delay] (central differences) and its instruments z (the same derivative of the
// excitation's columns). A delay at the edge of its range is held fixed: no column.
struct Linearised {
  Eigen::MatrixXd g, z;
  bool delay_free = false;
};

Linearised linearise(const FitProblem& f, double p, double delay, const Eigen::MatrixXd& x,
                     const Eigen::VectorXd& theta) {
  const double hp = 0.02 * p, hd = 2e-4;
  Linearised l;
  l.delay_free = delay - hd >= 0.0 && delay + hd <= f.o.max_delay_s;
  const Eigen::Index k_lin = theta.size();
  const Eigen::Index k_all = k_lin + 1 + (l.delay_free ? 1 : 0);
  l.g.resize(x.rows(), k_all);
  l.z.resize(x.rows(), k_all);
  l.g.leftCols(k_lin) = x;
  l.z.leftCols(k_lin) = f.iv ? f.x(p, delay, true) : x;
  auto derivative = [&](double p1, double d1, double p2, double d2, double step, bool instruments) {
    return Eigen::VectorXd((f.x(p1, d1, instruments) - f.x(p2, d2, instruments)) * theta /
                           (2 * step));
  };
  l.g.col(k_lin) = derivative(p + hp, delay, p - hp, delay, hp, false);
  l.z.col(k_lin) =
      f.iv ? derivative(p + hp, delay, p - hp, delay, hp, true) : Eigen::VectorXd(l.g.col(k_lin));
  if (l.delay_free) {
    l.g.col(k_lin + 1) = derivative(p, delay + hd, p, delay - hd, hd, false);
    l.z.col(k_lin + 1) = f.iv ? derivative(p, delay + hd, p, delay - hd, hd, true)
                              : Eigen::VectorXd(l.g.col(k_lin + 1));
  }
  return l;
}

// The Newey-West (Bartlett, 10 lags) estimate of the long-run covariance of z' residual.
Eigen::MatrixXd newey_west(const Eigen::MatrixXd& z, const Eigen::VectorXd& residual) {
  const Eigen::Index k_all = z.cols(), rows = z.rows();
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
  return long_run;
}

// Covariance by the instrumental-variable sandwich A^-1 S A^-T, A = Z'G, with S the Newey-West
// estimate: the target is a difference of noisy rates, so the residuals are far from white and
// the textbook sigma^2 (G'G)^-1 misstates the spread. Infinite when A is singular.
Eigen::MatrixXd sandwich_covariance(const Linearised& l, const Eigen::VectorXd& residual) {
  const Eigen::MatrixXd long_run = newey_west(l.z, residual);
  const Eigen::Index k_all = l.g.cols();
  Eigen::FullPivLU<Eigen::MatrixXd> a_lu(l.z.transpose() * l.g);
  Eigen::MatrixXd covariance = Eigen::MatrixXd::Constant(k_all, k_all, INFINITY);
  if (a_lu.isInvertible()) {
    const Eigen::MatrixXd a_inv = a_lu.inverse();
    covariance = a_inv * long_run * a_inv.transpose();
  }
  return covariance;
}

// The rig's parameters from theta (T/J, T tau0/J, ...) and their sigmas; throws when the
// command does not drive the rate.
void set_rig_parameters(IdentificationResult& r, const Eigen::VectorXd& theta,
                        const Eigen::MatrixXd& covariance, double step_s,
                        const IdentificationOptions& o) {
  const double t = step_s;
  const double a1 = theta(0);
  if (!(a1 > 0.0))
    throw std::invalid_argument(
        "identification: the command does not drive the rate (non-positive gain)");
  r.inertia = {t / a1, t * std::sqrt(std::max(covariance(0, 0), 0.0)) / (a1 * a1)};
  // A parameter c_i = -T theta_i / a1 (or +): delta method with the covariance of (a1, theta_i).
  auto scaled = [&](Eigen::Index i, double sign) {
    const double v = sign * theta(i) / a1;
    const double dv_da1 = -sign * theta(i) / (a1 * a1), dv_di = sign / a1;
    const double var = dv_da1 * dv_da1 * covariance(0, 0) + dv_di * dv_di * covariance(i, i) +
                       2 * dv_da1 * dv_di * covariance(0, i);
    return Estimate{v, std::sqrt(std::max(var, 0.0))};
  };
  Eigen::Index c = 1;
  r.constant_torque = scaled(c++, 1.0);
  r.viscous = scaled(c++, -1.0);
  if (o.estimate_coulomb) r.coulomb = scaled(c++, -1.0);
  if (o.estimate_pendulum) r.pendulum = scaled(c++, 1.0);
}

// Whiteness of the fit residuals: the fraction of the first 20 lags' autocorrelations within
// the 95 % band of white noise.
double whiteness_fraction(const Eigen::VectorXd& e) {
  const double e0 = e.squaredNorm();
  int inside = 0;
  const int lags = 20;
  for (int lag = 1; lag <= lags; ++lag) {
    const double rho = e.head(e.size() - lag).dot(e.tail(e.size() - lag)) / e0;
    if (std::abs(rho) <= 1.96 / std::sqrt(static_cast<double>(e.size()))) ++inside;
  }
  return static_cast<double>(inside) / lags;
}

// Held-out one-step predictions: the rows after the fitted ones, measured and predicted.
void set_holdout(IdentificationResult& r, const FitProblem& f, double p, double delay,
                 const Eigen::VectorXd& theta) {
  const std::vector<std::size_t> holdout_rows =
      usable_rows(f.windows, f.d.step_s, f.fit_end, f.n - 1);
  const Eigen::MatrixXd xh = regressors(f.d, f.windows, p, f.o, holdout_rows, false, delay);
  const Eigen::VectorXd yh = targets(f.windows, holdout_rows);
  const Eigen::VectorXd yp = xh * theta;
  const double mean = yh.mean();
  const double denom = (yh.array() - mean).matrix().norm();
  r.fit_percent_holdout = denom > 0 ? 100.0 * (1.0 - (yh - yp).norm() / denom) : 0.0;
  r.holdout_measured.assign(yh.data(), yh.data() + yh.size());
  r.holdout_predicted.assign(yp.data(), yp.data() + yp.size());
}

}  // namespace

IdentificationResult identify_rig(const IdentificationData& d, const IdentificationOptions& o) {
  const FitProblem problem = fit_problem(d, o);
  const double delay = best_delay(problem);
  const double p = best_pole(problem, delay);
  const Eigen::MatrixXd x = problem.x(p, delay, false);
  const LinearFit f = solve(problem, p, delay);

  // Uncertainty: the residual linearised in every parameter at the optimum, the linear ones
  // (theta) and the nonlinear pair (p, delay).
  const Linearised l = linearise(problem, p, delay, x, f.theta);
  const Eigen::VectorXd residual = problem.y - x * f.theta;
  const Eigen::MatrixXd covariance = sandwich_covariance(l, residual);
  const Eigen::Index k_lin = f.theta.size();

  IdentificationResult r;
  r.samples = problem.n;
  r.actuator_pole = {p, std::sqrt(std::max(covariance(k_lin, k_lin), 0.0))};
  r.command_delay_s = delay;
  r.command_delay_sigma_s =
      l.delay_free ? std::sqrt(std::max(covariance(k_lin + 1, k_lin + 1), 0.0)) : 0.0;
  set_rig_parameters(r, f.theta, covariance, d.step_s, o);
  r.residual_rms = std::sqrt(f.rss / static_cast<double>(problem.y.size())) / d.step_s;
  r.whiteness_fraction = whiteness_fraction(residual);
  set_holdout(r, problem, p, delay, f.theta);
  return r;
}

}  // namespace axisbench::control
