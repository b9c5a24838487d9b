#include "axisbench/control/loop_margins.hpp"

#include <algorithm>
#include <cmath>
#include <functional>
#include <numbers>
#include <stdexcept>
#include <string>

#include <Eigen/LU>
#include <unsupported/Eigen/MatrixFunctions>

#include "axisbench/control/gain_design.hpp"

namespace axisbench::control {
namespace {

using Eigen::Index;
using Eigen::MatrixXd;
using Eigen::VectorXd;

constexpr double kPi = std::numbers::pi;

// One step of a controller written on a plain state vector: returns u, writes the next state.
using LinearStep =
    std::function<double(const VectorXd& x, const Eigen::Vector3d& w, VectorXd& next)>;

// The step functions below are exactly linear, so differences with unit perturbations from zero
// give the matrices to rounding; the zero response is subtracted all the same so that an affine
// slip shows up as a test failure rather than a silently shifted model.
StateSpace linearize_step(Index states, const LinearStep& step) {
  StateSpace ss;
  ss.a = MatrixXd::Zero(states, states);
  ss.b = MatrixXd::Zero(states, 3);
  ss.c = MatrixXd::Zero(1, states);
  ss.d = MatrixXd::Zero(1, 3);
  VectorXd next(states);
  const VectorXd zero_x = VectorXd::Zero(states);
  const Eigen::Vector3d zero_w = Eigen::Vector3d::Zero();
  const double u0 = step(zero_x, zero_w, next);
  const VectorXd next0 = next;
  for (Index j = 0; j < states; ++j) {
    VectorXd x = zero_x;
    x(j) = 1.0;
    const double u = step(x, zero_w, next);
    ss.a.col(j) = next - next0;
    ss.c(0, j) = u - u0;
  }
  for (Index i = 0; i < 3; ++i) {
    Eigen::Vector3d w = zero_w;
    w(i) = 1.0;
    const double u = step(zero_x, w, next);
    ss.b.col(i) = next - next0;
    ss.d(0, i) = u - u0;
  }
  return ss;
}

void require(bool ok, const std::string& what) {
  if (!ok) throw std::invalid_argument(what);
}

// C (zI - A)^-1 B at z = e^{j theta} for a single-input single-output (A, B, C).
std::complex<double> evaluate(const MatrixXd& a, const VectorXd& b, const Eigen::RowVectorXd& c,
                              double theta) {
  const std::complex<double> z = std::polar(1.0, theta);
  Eigen::MatrixXcd m = -a.cast<std::complex<double>>();
  m.diagonal().array() += z;
  const Eigen::VectorXcd x = m.partialPivLu().solve(b.cast<std::complex<double>>());
  return (c.cast<std::complex<double>>() * x)(0, 0);
}

// Bisection for a sign change of f on [lo, hi] (f(lo) f(hi) < 0).
template <typename F>
double bisect(F f, double lo, double hi) {
  double f_lo = f(lo);
  for (int i = 0; i < 80 && hi - lo > 1e-15 * hi; ++i) {
    const double mid = 0.5 * (lo + hi);
    const double f_mid = f(mid);
    if ((f_mid < 0.0) == (f_lo < 0.0)) {
      lo = mid;
      f_lo = f_mid;
    } else {
      hi = mid;
    }
  }
  return 0.5 * (lo + hi);
}

// Golden-section search for the maximum of f on [lo, hi].
template <typename F>
double golden_max(F f, double lo, double hi) {
  const double r = 0.5 * (std::sqrt(5.0) - 1.0);
  double x1 = hi - r * (hi - lo), x2 = lo + r * (hi - lo);
  double f1 = f(x1), f2 = f(x2);
  for (int i = 0; i < 100 && hi - lo > 1e-13 * hi; ++i) {
    if (f1 < f2) {
      lo = x1;
      x1 = x2;
      f1 = f2;
      x2 = lo + r * (hi - lo);
      f2 = f(x2);
    } else {
      hi = x2;
      x2 = x1;
      f2 = f1;
      x1 = hi - r * (hi - lo);
      f1 = f(x1);
    }
  }
  return f1 > f2 ? x1 : x2;
}

std::vector<double> log_grid(int points, double lowest_fraction) {
  std::vector<double> grid(static_cast<std::size_t>(points));
  const double lo = lowest_fraction * kPi;
  for (int i = 0; i < points; ++i) {
    grid[static_cast<std::size_t>(i)] =
        lo * std::pow(kPi / lo, static_cast<double>(i) / static_cast<double>(points - 1));
  }
  grid.back() = kPi;
  return grid;
}

// Peak of f(theta) = magnitude on the grid, refined between the neighbours of the best point.
template <typename F>
std::pair<double, double> refined_peak(F magnitude, const std::vector<double>& grid) {
  std::size_t best = 0;
  double best_value = -1.0;
  for (std::size_t i = 0; i < grid.size(); ++i) {
    const double v = magnitude(grid[i]);
    if (v > best_value) {
      best_value = v;
      best = i;
    }
  }
  const double lo = grid[best > 0 ? best - 1 : 0];
  const double hi = grid[std::min(best + 1, grid.size() - 1)];
  if (hi > lo) {
    const double theta = golden_max(magnitude, lo, hi);
    const double v = magnitude(theta);
    if (v > best_value) return {theta, v};
  }
  return {grid[best], best_value};
}

// theta / d of the closed loop at z = e^{j theta}: the angle row itself, or the running sum of
// the increment row, Theta = Y z / (z - 1).
std::complex<double> angle_response(const FeedbackLoop& loop, const MatrixXd& closed,
                                    double theta) {
  const std::complex<double> y = evaluate(closed, loop.disturbance_input, loop.angle_output, theta);
  if (!loop.angle_sums_output) return y;
  const std::complex<double> z = std::polar(1.0, theta);
  return y * z / (z - 1.0);
}

}  // namespace

StateSpace linear_model(const AdrcEmcParams& params) {
  // The real controller validates and designs; its predictor and guidance are used as they are.
  const AdrcEmcController controller(params);
  const AxisModel& model = controller.model();
  const double beta = model.beta();
  const StatePredictor predictor = controller.predictor();
  const ReferenceGenerator guidance(beta, controller.guidance_gains());
  const TrackingGains fb = controller.feedback_gains();
  // known_term(x1) = torque_to_scaled(-mgl sin x1), linearised at zero.
  const double h_per_angle =
      params.use_known_torque ? model.torque_to_scaled(-params.known_torque.mgl_nm) : 0.0;
  const double lead = params.rejection_lead;
  const double filter = command_filter_factor(params.command_filter_hz, model.step_s());
  // State 8 is the command filter's (the last command); with the filter off it is unread.
  return linearize_step(9, [=](const VectorXd& x, const Eigen::Vector3d& w, VectorXd& next) {
    PredictorState s{x(0), x(1), x(2), x(3), x(4)};
    ReferenceState q{x(5), x(6), x(7)};
    // The h_bar of the last step is the known term at the estimate that step ended with.
    const double last_h = h_per_angle * s.x1;
    predictor.update(s, w(kInputIncrement), model.torque_to_scaled(w(kInputApplied)), last_h);
    const double h = h_per_angle * s.x1;
    const double u_ref = guidance.command(q, w(kInputTarget));
    AdrcEmcStatus terms;
    const double u_bar = adrc_emc_control_law(fb, beta, lead, s, q, u_ref, h, terms);
    guidance.update(q, u_ref);
    const double u = x(8) + filter * (model.scaled_to_torque(u_bar) - x(8));
    next << s.x1, s.x2, s.x3, s.xd1, s.xd2, q.x1, q.x2, q.x3, u;
    return u;
  });
}

StateSpace linear_model(const LinearAdrcParams& params) {
  // The real controller, stepped from each unit state: its step() is linear below the torque
  // limit, and the states it reads are z, the measured angle and (actuator model on) the
  // modelled torque.
  const LinearAdrcController prototype(params);
  const bool lag = params.actuator_speedup > 0.0;
  return linearize_step(lag ? 5 : 4,
                        [=](const VectorXd& x, const Eigen::Vector3d& w, VectorXd& next) {
                          LinearAdrcController c = prototype;
                          c.set_state(x.head<3>(), x(3), lag ? x(4) : 0.0);
                          c.step({w(kInputIncrement), w(kInputTarget), w(kInputApplied)});
                          next.head<3>() = c.observer_state();
                          next(3) = c.measured_angle_rad();
                          if (lag) next(4) = c.modelled_torque_nm();
                          return c.status().u_unlimited_nm;
                        });
}

StateSpace linear_model(const CascadePidParams& params) {
  const CascadePidController controller(params);  // validates as the real one does
  const double dt = params.model.step_s;
  const double tau = 1.0 / (2.0 * kPi * params.d_cutoff_hz);
  const double alpha = dt / (dt + tau);
  const CascadePidParams p = params;
  return linearize_step(4, [=](const VectorXd& x, const Eigen::Vector3d& w, VectorXd& next) {
    const double angle = x(0) + w(kInputIncrement);
    const double rate = w(kInputIncrement) / dt;
    const double rate_error = p.angle_p * (w(kInputTarget) - angle) - rate;
    const double derivative = -(rate - x(1)) / dt;
    const double filtered = x(2) + alpha * (derivative - x(2));
    // The real step integrates before it sums the output, so the output sees this step's I.
    const double integrator = x(3) + p.rate_i * rate_error * dt;
    next << angle, rate, filtered, integrator;
    return p.rate_p * rate_error + integrator + p.rate_d * filtered;
  });
}

StateSpace linear_model(const ControllerSpec& spec) {
  return std::visit([](const auto& params) { return linear_model(params); }, spec);
}

StateSpace linear_model(const AxisController& controller) {
  return std::visit([](const auto* c) { return linear_model(c->params()); }, controller.self());
}

RigDesignModel rig_design_model(const AxisModelParams& model) {
  RigDesignModel rig;
  rig.step_s = model.step_s;
  rig.inertia = model.inertia;
  rig.actuator_pole = model.actuator_pole;
  return rig;
}

namespace {

void check_rig(const RigDesignModel& rig) {
  require(std::isfinite(rig.step_s) && rig.step_s > 0.0, "rig.step_s must be > 0");
  require(std::isfinite(rig.inertia) && rig.inertia > 0.0, "rig.inertia must be > 0");
  require(std::isfinite(rig.actuator_pole) && rig.actuator_pole > 0.0,
          "rig.actuator_pole must be > 0");
  require(std::isfinite(rig.viscous_friction) && rig.viscous_friction >= 0.0,
          "rig.viscous_friction must be >= 0");
  require(std::isfinite(rig.pendulum_mgl_nm), "rig.pendulum_mgl_nm must be finite");
  require(std::isfinite(rig.command_delay_s) && rig.command_delay_s >= 0.0 &&
              rig.command_delay_s <= 100.0 * rig.step_s,
          "rig.command_delay_s must be in [0, 100 steps]");
  require(rig.extra_delay_steps >= 0 && rig.extra_delay_steps <= 100,
          "rig.extra_delay_steps must be in [0, 100]");
}

// Continuous model on (theta, omega, u_m) with inputs (u, d), the inputs as extra constant
// states, so that exp(M s) = [[Phi(s), Gamma(s)], [0, I]].
MatrixXd continuous_rig(const RigDesignModel& rig) {
  MatrixXd m = MatrixXd::Zero(5, 5);
  m(0, 1) = 1.0;
  m(1, 0) = -rig.pendulum_mgl_nm / rig.inertia;
  m(1, 1) = -rig.viscous_friction / rig.inertia;
  m(1, 2) = 1.0 / rig.inertia;
  m(1, 4) = 1.0 / rig.inertia;
  m(2, 2) = -rig.actuator_pole;
  m(2, 3) = rig.actuator_pole;
  return m;
}

// The command delay as whole steps (registers, the extra delay steps included) and a fraction
// of a step, s; a fraction within rounding of 0 or of a whole step is taken as that, so a delay
// of exactly n steps gets no spurious state.
struct CommandDelay {
  int registers = 0;
  double fraction_s = 0.0;
};

CommandDelay command_delay(const RigDesignModel& rig) {
  const double t = rig.step_s;
  const double steps = rig.command_delay_s / t;
  auto whole = static_cast<int>(std::floor(steps));
  double fraction = (steps - whole) * t;
  if (fraction > t * (1.0 - 1e-12)) {
    ++whole;
    fraction = 0.0;
  }
  if (fraction < t * 1e-12) fraction = 0.0;
  return {whole + rig.extra_delay_steps, fraction};
}

// States: theta omega u_m | theta_prev | held (the command still acting at the tick, when the
// delay has a fraction) | registers, newest first.
StateSpace delayed_rig(const MatrixXd& m, double t, const CommandDelay& delay) {
  auto flow = [&](double s) -> MatrixXd { return (m * s).exp(); };
  const int registers = delay.registers;
  const double fraction = delay.fraction_s;
  const bool split = fraction > 0.0;
  const Index held = 4;
  const Index first_register = split ? 5 : 4;
  const Index n = first_register + registers;
  StateSpace ss;
  ss.a = MatrixXd::Zero(n, n);
  ss.b = MatrixXd::Zero(n, 2);
  ss.c = MatrixXd::Zero(2, n);
  ss.d = MatrixXd::Zero(2, 2);

  const MatrixXd full = flow(t);
  ss.a.topLeftCorner(3, 3) = full.topLeftCorner(3, 3);
  ss.b.block(0, 1, 3, 1) = full.block(0, 4, 3, 1);  // d held over the step, no delay
  // Where the command that reaches the actuator this step comes from: the input itself, or the
  // oldest register.
  Eigen::VectorXd arriving_from_state = Eigen::VectorXd::Zero(n);
  double arriving_from_input = 0.0;
  if (registers > 0) {
    arriving_from_state(first_register + registers - 1) = 1.0;
  } else {
    arriving_from_input = 1.0;
  }
  Eigen::Vector3d late;   // effect of the command arriving this step (acts over [fraction, T))
  Eigen::Vector3d early;  // effect of the held one (acts over [0, fraction))
  if (split) {
    late = flow(t - fraction).block(0, 3, 3, 1);
    early = flow(t - fraction).topLeftCorner(3, 3) * flow(fraction).block(0, 3, 3, 1);
    ss.a.block(0, held, 3, 1) = early;
    ss.a.row(held) = arriving_from_state.transpose();
    ss.b(held, 0) = arriving_from_input;
  } else {
    late = full.block(0, 3, 3, 1);
  }
  ss.a.topRows(3) += late * arriving_from_state.transpose();
  ss.b.block(0, 0, 3, 1) += late * arriving_from_input;
  ss.a(3, 0) = 1.0;  // theta_prev' = theta
  for (int r = 0; r < registers; ++r) {
    if (r == 0) {
      ss.b(first_register, 0) = 1.0;
    } else {
      ss.a(first_register + r, first_register + r - 1) = 1.0;
    }
  }
  ss.c(0, 0) = 1.0;
  ss.c(0, 3) = -1.0;
  ss.c(1, 0) = 1.0;
  return ss;
}

}  // namespace

StateSpace discretize_rig(const RigDesignModel& rig) {
  check_rig(rig);
  return delayed_rig(continuous_rig(rig), rig.step_s, command_delay(rig));
}

StateSpace discretize_rig_increments(const RigDesignModel& rig) {
  require(rig.pendulum_mgl_nm == 0.0,
          "discretize_rig_increments: a pendulum makes the angle part of the loop");
  const StateSpace full = discretize_rig(rig);
  // Without a pendulum theta enters only its own update (theta' = theta + ...) and theta_prev'
  // (= theta), so y' = theta' - theta_prev' is the theta row without its theta column.
  const Index n = full.states() - 1;
  const Index rest = full.states() - 4;
  StateSpace ss;
  ss.a = MatrixXd::Zero(n, n);
  ss.b = MatrixXd::Zero(n, 2);
  // New order: y, omega, u_m, rest; old: theta(0), omega(1), u_m(2), theta_prev(3), rest(4..).
  auto old_columns = [&](Index row) {
    Eigen::RowVectorXd r(n);
    r << 0.0, full.a.block(row, 1, 1, 2), full.a.block(row, 4, 1, rest);
    return r;
  };
  ss.a.row(0) = old_columns(0);
  ss.b.row(0) = full.b.row(0);
  for (Index i = 1; i < 3; ++i) {
    ss.a.row(i) = old_columns(i);
    ss.b.row(i) = full.b.row(i);
  }
  for (Index i = 0; i < rest; ++i) {
    ss.a.row(3 + i) = old_columns(4 + i);
    ss.b.row(3 + i) = full.b.row(4 + i);
  }
  ss.c = MatrixXd::Zero(2, n);
  ss.c(0, 0) = 1.0;
  ss.c(1, 0) = 1.0;
  ss.d = MatrixXd::Zero(2, 2);
  return ss;
}

FeedbackLoop make_feedback_loop(const StateSpace& controller, const StateSpace& plant,
                                double step_s, bool angle_sums_output) {
  require(controller.inputs() == 3 && controller.outputs() == 1 &&
              controller.a.cols() == controller.states() && controller.d.rows() == 1 &&
              controller.d.cols() == 3 && controller.c.cols() == controller.states(),
          "make_feedback_loop: the controller must have inputs (y, target, applied), output u");
  require(plant.inputs() == 2 && plant.outputs() == 2 && plant.a.cols() == plant.states() &&
              plant.c.cols() == plant.states() && plant.d.rows() == 2 && plant.d.cols() == 2,
          "make_feedback_loop: the plant must have inputs (u, d), outputs (y, theta)");
  require(plant.d.isZero(0.0), "make_feedback_loop: the plant must have no feed-through (D = 0)");
  require(std::isfinite(step_s) && step_s > 0.0, "make_feedback_loop: step_s must be > 0");
  const Index np = plant.states(), nc = controller.states();
  const Index n = np + nc + 1;
  const Eigen::RowVectorXd cy = plant.c.row(0);
  // u = Cc xc + Dy y + Da u_prev with y = Cy xp: the command as a row on the loop state.
  Eigen::RowVectorXd command(n);
  command << controller.d(0, kInputIncrement) * cy, controller.c.row(0),
      controller.d(0, kInputApplied);

  FeedbackLoop loop;
  loop.step_s = step_s;
  loop.angle_sums_output = angle_sums_output;
  StateSpace& ol = loop.open_loop;
  ol.a = MatrixXd::Zero(n, n);
  ol.a.topLeftCorner(np, np) = plant.a;
  ol.a.block(np, 0, nc, np) = controller.b.col(kInputIncrement) * cy;
  ol.a.block(np, np, nc, nc) = controller.a;
  ol.a.block(np, np + nc, nc, 1) = controller.b.col(kInputApplied);
  ol.a.row(n - 1) = command;  // u_prev' = u
  ol.b = MatrixXd::Zero(n, 1);
  ol.b.topRows(np) = plant.b.col(0);
  ol.c = command;
  ol.d = MatrixXd::Zero(1, 1);
  loop.disturbance_input = VectorXd::Zero(n);
  loop.disturbance_input.head(np) = plant.b.col(1);
  loop.angle_output = Eigen::RowVectorXd::Zero(n);
  loop.angle_output.head(np) = plant.c.row(1);
  return loop;
}

Eigen::MatrixXd closed_loop_matrix(const FeedbackLoop& loop, double gain) {
  return loop.open_loop.a + gain * loop.open_loop.b * loop.open_loop.c;
}

std::complex<double> loop_transfer(const FeedbackLoop& loop, double omega_rad_s) {
  return -evaluate(loop.open_loop.a, loop.open_loop.b.col(0), loop.open_loop.c.row(0),
                   omega_rad_s * loop.step_s);
}

std::complex<double> disturbance_response(const FeedbackLoop& loop, double omega_rad_s) {
  return angle_response(loop, closed_loop_matrix(loop), omega_rad_s * loop.step_s);
}

std::vector<FrequencyPoint> frequency_sweep(const FeedbackLoop& loop, int points,
                                            double lowest_fraction) {
  require(points >= 2, "frequency_sweep: points must be >= 2");
  require(lowest_fraction > 0.0 && lowest_fraction < 1.0,
          "frequency_sweep: lowest_fraction must be in (0, 1)");
  const MatrixXd closed = closed_loop_matrix(loop);
  std::vector<FrequencyPoint> out;
  out.reserve(static_cast<std::size_t>(points));
  for (const double theta : log_grid(points, lowest_fraction)) {
    FrequencyPoint p;
    p.omega_rad_s = theta / loop.step_s;
    p.loop = -evaluate(loop.open_loop.a, loop.open_loop.b.col(0), loop.open_loop.c.row(0), theta);
    p.sensitivity = 1.0 / (1.0 + p.loop);
    p.disturbance = angle_response(loop, closed, theta);
    out.push_back(p);
  }
  return out;
}

namespace {

// Stability can change only where k L(e^{j theta}) = -1, i.e. at a phase crossover (L real
// and negative) with k = -1 / Re L: the first such k above 1 and the last below 1 are the
// margins.
void take_phase_crossover(LoopMargins& out, double theta, std::complex<double> value, double t) {
  if (!(value.real() < 0.0)) return;
  const double k = -1.0 / value.real();
  if (k > 1.0 && k < out.gain_margin) {
    out.gain_margin = k;
    out.gain_margin_omega_rad_s = theta / t;
  } else if (k < 1.0 && k > out.gain_reduction_margin) {
    out.gain_reduction_margin = k;
    out.gain_reduction_omega_rad_s = theta / t;
  }
}

// A delay of n steps turns L into L e^{-j n theta}: at a gain crossover with phase margin pm
// the loop first reaches -1 after n = (pm mod 2 pi) / theta steps.
void take_gain_crossover(LoopMargins& out, double theta, std::complex<double> value, double t) {
  const double pm = std::arg(-value);
  if (pm * 180.0 / kPi < out.phase_margin_deg) {
    out.phase_margin_deg = pm * 180.0 / kPi;
    out.gain_crossover_omega_rad_s = theta / t;
  }
  const double lag = pm >= 0.0 ? pm : pm + 2.0 * kPi;
  const double steps = lag / theta;
  if (steps < out.delay_margin_steps) {
    out.delay_margin_steps = steps;
    out.delay_margin_s = steps * t;
  }
}

// The gain, phase and delay margins: the least over the crossings found between the points of
// `grid`; theta = pi is a phase crossover whenever Re L(-1) < 0, since L(-1) is real.
template <class L>
void find_crossing_margins(LoopMargins& out, L l_of, const std::vector<double>& grid, double t) {
  out.gain_margin = LoopMargins::kInfinite;  // none found leaves these
  out.gain_reduction_margin = 0.0;
  out.phase_margin_deg = LoopMargins::kInfinite;
  out.delay_margin_s = LoopMargins::kInfinite;
  out.delay_margin_steps = LoopMargins::kInfinite;
  std::vector<std::complex<double>> l(grid.size());
  for (std::size_t i = 0; i < grid.size(); ++i) l[i] = l_of(grid[i]);
  for (std::size_t i = 0; i + 1 < grid.size(); ++i) {
    if (l[i].imag() * l[i + 1].imag() < 0.0) {
      const double theta = bisect([&](double x) { return l_of(x).imag(); }, grid[i], grid[i + 1]);
      take_phase_crossover(out, theta, l_of(theta), t);
    }
    const double g0 = std::log(std::abs(l[i])), g1 = std::log(std::abs(l[i + 1]));
    if (g0 * g1 < 0.0) {
      const double theta =
          bisect([&](double x) { return std::log(std::abs(l_of(x))); }, grid[i], grid[i + 1]);
      take_gain_crossover(out, theta, l_of(theta), t);
    }
  }
  take_phase_crossover(out, kPi, l.back(), t);
  out.gain_margin_db = 20.0 * std::log10(out.gain_margin);
}

// The peak angle after a disturbance step (theta_k at t = k T; the step applied from k = 0,
// held over every step) and when it happens.
void find_step_peak(LoopMargins& out, const FeedbackLoop& loop, const MatrixXd& closed,
                    const MarginOptions& options) {
  const double t = loop.step_s;
  const auto steps = static_cast<long>(std::ceil(std::max(options.step_response_s, t) / t));
  VectorXd x = VectorXd::Zero(closed.rows());
  out.disturbance_step_peak_rad = 0.0;
  out.disturbance_step_peak_time_s = 0.0;
  double summed = 0.0;
  for (long k = 0; k <= steps; ++k) {
    summed = loop.angle_sums_output ? summed + loop.angle_output.dot(x) : loop.angle_output.dot(x);
    const double angle = std::abs(summed);
    if (angle > out.disturbance_step_peak_rad) {
      out.disturbance_step_peak_rad = angle;
      out.disturbance_step_peak_time_s = static_cast<double>(k) * t;
    }
    x = closed * x + loop.disturbance_input * options.disturbance_step_nm;
  }
}

}  // namespace

LoopMargins loop_margins(const FeedbackLoop& loop, const MarginOptions& options) {
  LoopMargins out;
  const MatrixXd closed = closed_loop_matrix(loop);
  out.spectral_radius = spectral_radius(closed);
  if (!(out.spectral_radius < 1.0)) return out;
  out.status = LoopStatus::kStable;

  const double t = loop.step_s;
  const VectorXd b = loop.open_loop.b.col(0);
  const Eigen::RowVectorXd c = loop.open_loop.c.row(0);
  auto l_of = [&](double theta) { return -evaluate(loop.open_loop.a, b, c, theta); };
  const int points = std::max(options.grid_points, 16);
  const double lowest = std::clamp(options.lowest_fraction, 1e-9, 0.5);
  const std::vector<double> grid = log_grid(points, lowest);
  find_crossing_margins(out, l_of, grid, t);

  const auto [ms_theta, ms] =
      refined_peak([&](double x) { return 1.0 / std::abs(1.0 + l_of(x)); }, grid);
  out.sensitivity_peak = ms;
  out.sensitivity_peak_omega_rad_s = ms_theta / t;
  const auto [d_theta, d_peak] =
      refined_peak([&](double x) { return std::abs(angle_response(loop, closed, x)); }, grid);
  out.disturbance_peak_rad_per_nm = d_peak;
  out.disturbance_peak_omega_rad_s = d_theta / t;
  find_step_peak(out, loop, closed, options);
  return out;
}

FeedbackLoop controller_loop(const ControllerSpec& spec, const RigDesignModel& rig) {
  const AxisModelParams& model =
      std::visit([](const auto& params) -> const AxisModelParams& { return params.model; }, spec);
  require(std::abs(model.step_s - rig.step_s) <= 1e-12 * rig.step_s,
          "controller_loop: the controller's step_s (" + std::to_string(model.step_s) +
              ") differs from the rig model's (" + std::to_string(rig.step_s) + ")");
  if (rig.pendulum_mgl_nm == 0.0) {
    return make_feedback_loop(linear_model(spec), discretize_rig_increments(rig), rig.step_s, true);
  }
  return make_feedback_loop(linear_model(spec), discretize_rig(rig), rig.step_s);
}

LoopMargins design_margins(const ControllerSpec& spec, const RigDesignModel& rig,
                           const MarginOptions& options) {
  return loop_margins(controller_loop(spec, rig), options);
}

}  // namespace axisbench::control
