// The loop analysis of control/loop_margins: the linear controller models against the real
// controllers, the rig's discretisation against an independent integration, margins of a loop
// known in closed form, and the ADRC-EMC margins against brute-force simulation.

#include <cmath>
#include <cstdio>
#include <deque>
#include <numbers>
#include <random>

#include <Eigen/Eigenvalues>
#include <gtest/gtest.h>

#include "axisbench/control/controller_factory.hpp"
#include "axisbench/control/gain_design.hpp"
#include "axisbench/control/loop_margins.hpp"

namespace axisbench::control {
namespace {

constexpr double kPi = std::numbers::pi;

// Tuned baseline gains of docs/results.md.
ControllerParams tuned_baselines() {
  ControllerParams p;
  p.pid.angle_p = 5.397;
  p.pid.rate_p = 1.345;
  p.pid.rate_i = 28.32;
  p.pid.rate_d = 0.1127;
  p.ladrc.controller_bandwidth = 3.317;
  p.ladrc.observer_bandwidth = 151.5;
  return p;
}

// The continuous rig (theta, omega, u_m) integrated by RK4 with the command held over each
// step: an integration independent of the matrix exponential in discretize_rig.
struct Rk4Rig {
  RigDesignModel rig;
  double theta = 0.0, omega = 0.0, torque = 0.0;
  // Advances one control step; the command `first` acts over [0, split), `second` over
  // [split, T). Returns the angle increment.
  double step(double first, double second, double split_s, double disturbance_nm) {
    const int n = 200;
    const double h = rig.step_s / n;
    const double start = theta;
    for (int i = 0; i < n; ++i) {
      const double u = (i + 0.5) * h < split_s ? first : second;
      auto f = [&](double w, double m) {
        return std::array<double, 2>{(m + disturbance_nm - rig.viscous_friction * w) / rig.inertia,
                                     rig.actuator_pole * (u - m)};
      };
      // theta' = w, plus the pendulum on w'; RK4 on the three states.
      auto deriv = [&](double th, double w, double m) {
        auto d = f(w, m);
        d[0] -= rig.pendulum_mgl_nm * th / rig.inertia;
        return std::array<double, 3>{w, d[0], d[1]};
      };
      const auto k1 = deriv(theta, omega, torque);
      const auto k2 =
          deriv(theta + 0.5 * h * k1[0], omega + 0.5 * h * k1[1], torque + 0.5 * h * k1[2]);
      const auto k3 =
          deriv(theta + 0.5 * h * k2[0], omega + 0.5 * h * k2[1], torque + 0.5 * h * k2[2]);
      const auto k4 = deriv(theta + h * k3[0], omega + h * k3[1], torque + h * k3[2]);
      theta += h / 6.0 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0]);
      omega += h / 6.0 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1]);
      torque += h / 6.0 * (k1[2] + 2 * k2[2] + 2 * k3[2] + k4[2]);
    }
    return theta - start;
  }
};

TEST(RigDiscretisation, MatchesAnIndependentIntegrationWithFractionalAndWholeStepDelays) {
  RigDesignModel rig;
  rig.viscous_friction = 0.002;
  rig.pendulum_mgl_nm = 0.3;
  for (const double delay_s : {0.0, 0.007, 0.020, 0.033}) {
    SCOPED_TRACE(delay_s);
    rig.command_delay_s = delay_s;
    const StateSpace plant = discretize_rig(rig);
    Rk4Rig truth{rig};
    std::mt19937 rng(3);
    std::uniform_real_distribution<double> draw(-0.5, 0.5);
    std::deque<double> sent(8, 0.0);  // sent[j]: the command of j ticks ago
    Eigen::VectorXd x = Eigen::VectorXd::Zero(plant.states());
    const auto whole = static_cast<std::size_t>(std::floor(delay_s / rig.step_s + 1e-9));
    const double split = delay_s - static_cast<double>(whole) * rig.step_s;
    for (int k = 0; k < 200; ++k) {
      const double u = draw(rng), d = 0.2 * draw(rng);
      sent.push_front(u);
      sent.pop_back();
      // Over this step the command of `whole` ticks ago arrives at `split`; before it, the one
      // of whole + 1 ticks ago still acts.
      const double increment = truth.step(sent[whole + 1], sent[whole], split, d);
      x = plant.a * x + plant.b * Eigen::Vector2d(u, d);
      const Eigen::Vector2d out = plant.c * x;
      ASSERT_NEAR(out(0), increment, 1e-10) << "step " << k;
      ASSERT_NEAR(out(1), truth.theta, 1e-10) << "step " << k;
    }
  }
}

TEST(RigDiscretisation, ExtraStepsAreWholeStepsOfCommandDelay) {
  RigDesignModel a, b;
  a.command_delay_s = 2 * a.step_s;
  b.extra_delay_steps = 2;
  const StateSpace pa = discretize_rig(a), pb = discretize_rig(b);
  ASSERT_EQ(pa.states(), pb.states());
  EXPECT_TRUE(pa.a.isApprox(pb.a, 1e-12));
  EXPECT_TRUE(pa.b.isApprox(pb.b, 1e-12));
  EXPECT_THROW(discretize_rig(RigDesignModel{.step_s = 0.02, .inertia = -1.0}),
               std::invalid_argument);
}

// The real controller in closed loop on the discretised rig, and its linear model fed the same
// inputs: the commands agree step by step while nothing saturates.
void expect_model_reproduces(AxisController& controller, const StateSpace& model) {
  const StateSpace plant = discretize_rig(RigDesignModel{});
  std::mt19937 rng(11);
  std::normal_distribution<double> noise(0.0, 2e-5);
  controller.reset(0.0);
  controller.step({0.0, 0.0, 0.0});  // the first step after reset only takes the state
  Eigen::VectorXd xp = Eigen::VectorXd::Zero(plant.states());
  Eigen::VectorXd xc = Eigen::VectorXd::Zero(model.states());
  double applied = 0.0, largest = 0.0;
  for (int k = 0; k < 1500; ++k) {
    const double target = (k / 300) % 2 == 0 ? 0.02 : -0.01;
    const double disturbance = k > 700 ? 0.05 : 0.0;
    const double y = (plant.c * xp)(0) + noise(rng);
    const Eigen::Vector3d w(y, target, applied);
    const double u_real = controller.step({w(0), w(1), w(2)});
    const double u_model = (model.c * xc + model.d * w)(0);
    xc = model.a * xc + model.b * w;
    ASSERT_FALSE(controller.status().saturated) << "step " << k;
    ASSERT_NEAR(u_model, u_real, 1e-9) << "step " << k;
    largest = std::max(largest, std::abs(u_real));
    xp = plant.a * xp + plant.b * Eigen::Vector2d(u_real, disturbance);
    applied = u_real;
  }
  EXPECT_GT(largest, 0.01);  // the comparison saw real commands, not zeros
}

TEST(LinearModels, ReproduceTheRealControllersStepByStep) {
  ControllerParams params = tuned_baselines();
  for (const ControllerKind kind : kControllerKinds) {
    SCOPED_TRACE(to_string(kind));
    auto controller = make_controller(kind, params);
    expect_model_reproduces(*controller, linear_model(controller_spec(kind, params)));
    expect_model_reproduces(*controller, linear_model(*controller));
  }
  ControllerParams defaults;
  for (const ControllerKind kind : {ControllerKind::kCascadePid, ControllerKind::kLinearAdrc}) {
    SCOPED_TRACE(to_string(kind));
    auto controller = make_controller(kind, defaults);
    expect_model_reproduces(*controller, linear_model(controller_spec(kind, defaults)));
  }
  // The linear ADRC with its actuator model (ladrc.actuator_speedup).
  ControllerParams lag = defaults;
  lag.ladrc.actuator_speedup = 4.0;
  LinearAdrcController lag_controller(lag.ladrc);
  expect_model_reproduces(lag_controller, linear_model(lag.ladrc));
  // With the known torque on, linearised: x1 stays small, so sin x1 = x1 to 1e-9 relative.
  ControllerParams pendulum;
  pendulum.adrc_emc.use_known_torque = true;
  pendulum.adrc_emc.known_torque.mgl_nm = 1e-4;
  AdrcEmcController controller(pendulum.adrc_emc);
  expect_model_reproduces(controller, linear_model(pendulum.adrc_emc));
  // The exact internal model (control.internal_model = "exact"), with and without known torque.
  for (ControllerParams exact : {defaults, pendulum}) {
    exact.adrc_emc.internal_model = InternalModel::kExact;
    AdrcEmcController exact_controller(exact.adrc_emc);
    expect_model_reproduces(exact_controller, linear_model(exact.adrc_emc));
  }
  // The Kalman predictor, a weaker rejection lead and the command filter.
  ControllerParams quiet = defaults;
  quiet.adrc_emc.internal_model = InternalModel::kExact;
  quiet.adrc_emc.predictor_design = PredictorDesign::kKalman;
  quiet.adrc_emc.predictor_noise = predictor_noise_from_bandwidths(3e-4, 0.02, 5.0, 40.0);
  quiet.adrc_emc.rejection_lead = 0.4;
  quiet.adrc_emc.command_filter_hz = 6.0;
  AdrcEmcController quiet_controller(quiet.adrc_emc);
  expect_model_reproduces(quiet_controller, linear_model(quiet.adrc_emc));
}

// A textbook loop: plant K / (tau s + 1) under ZOH at T, P(z) = b / (z - a) with a = e^{-T/tau},
// b = K (1 - a); discrete PI u = Kp e + s, s' = s + Ki T e, i.e. C(z) = Kp (z - c) / (z - 1)
// with c = 1 - Ki T / Kp. With g = Kp b, L(z) = g (z - c) / ((z - 1)(z - a)).
// Gain margin by hand: the closed loop under gain k has the characteristic polynomial
//   (z - 1)(z - a) + k g (z - c) = z^2 - (1 + a - k g) z + (a - k g c).
// Jury: stable iff P(1) = k g (1 - c) > 0, P(-1) = 2 (1 + a) - k g (1 + c) > 0 and
// |a - k g c| < 1. For 0 < c < 1 the binding one is P(-1): the loop goes unstable through z = -1
// at k = 2 (1 + a) / (g (1 + c)), so GM = that, at the Nyquist frequency pi / T; nothing binds
// as k -> 0, so there is no gain-reduction margin.
// Phase margin by hand: |L(e^{jw})| = 1 with x = cos(wT):
//   g^2 (1 - 2 c x + c^2) = 2 (1 - x)(1 - 2 a x + a^2), a quadratic in x; PM = pi + arg L there,
// and the delay margin is PM / (w T) steps.
TEST(LoopMargins, TextbookDiscretePiOnAFirstOrderPlantMatchesTheHandDerivation) {
  const double t = 0.1, tau = 1.0, k_plant = 2.0, kp = 3.0, ki = 2.0;
  const double a = std::exp(-t / tau), b = k_plant * (1.0 - a);
  const double c = 1.0 - ki * t / kp, g = kp * b;

  StateSpace plant;  // inputs (u, d), outputs (y, y)
  plant.a = Eigen::MatrixXd::Constant(1, 1, a);
  plant.b = Eigen::MatrixXd::Constant(1, 2, b);
  plant.c = Eigen::MatrixXd::Constant(2, 1, 1.0);
  plant.d = Eigen::MatrixXd::Zero(2, 2);
  StateSpace pi;  // inputs (y, target, applied), output u; e = target - y
  pi.a = Eigen::MatrixXd::Constant(1, 1, 1.0);
  pi.b.resize(1, 3);
  pi.b << -ki * t, ki * t, 0.0;
  pi.c = Eigen::MatrixXd::Constant(1, 1, 1.0);
  pi.d.resize(1, 3);
  pi.d << -kp, kp, 0.0;
  const FeedbackLoop loop = make_feedback_loop(pi, plant, t);
  const LoopMargins m = loop_margins(loop);
  ASSERT_EQ(m.status, LoopStatus::kStable);

  const double gm = 2.0 * (1.0 + a) / (g * (1.0 + c));
  EXPECT_NEAR(m.gain_margin, gm, 0.01 * gm);
  EXPECT_NEAR(m.gain_margin_omega_rad_s, kPi / t, 0.01 * kPi / t);
  EXPECT_EQ(m.gain_reduction_margin, 0.0);

  const double qa = 4.0 * a;
  const double qb = -(4.0 * a + 2.0 * (1.0 + a * a) - 2.0 * g * g * c);
  const double qc = 2.0 * (1.0 + a * a) - g * g * (1.0 + c * c);
  const double disc = std::sqrt(qb * qb - 4.0 * qa * qc);
  double x = (-qb - disc) / (2.0 * qa);
  if (std::abs(x) > 1.0) x = (-qb + disc) / (2.0 * qa);
  const double theta_c = std::acos(x);
  const std::complex<double> z = std::polar(1.0, theta_c);
  const std::complex<double> l = g * (z - c) / ((z - 1.0) * (z - a));
  ASSERT_NEAR(std::abs(l), 1.0, 1e-12);  // the hand crossover is a crossover
  const double pm = kPi + std::arg(l);
  EXPECT_NEAR(m.phase_margin_deg, pm * 180.0 / kPi, 0.01 * pm * 180.0 / kPi);
  EXPECT_NEAR(m.gain_crossover_omega_rad_s, theta_c / t, 0.01 * theta_c / t);
  EXPECT_NEAR(m.delay_margin_steps, pm / theta_c, 0.01 * pm / theta_c);
  EXPECT_NEAR(m.delay_margin_s, pm / theta_c * t, 0.01 * pm / theta_c * t);
  // The loop transfer itself, against the closed form.
  const std::complex<double> l_hand = g * (z - c) / ((z - 1.0) * (z - a));
  EXPECT_LT(std::abs(loop_transfer(loop, theta_c / t) - l_hand), 1e-12);

  // Ms: |S| = |1 / (1 + L)| over a fine hand grid.
  double ms = 0.0;
  for (int i = 1; i <= 200000; ++i) {
    const std::complex<double> zi = std::polar(1.0, kPi * i / 200000.0);
    ms = std::max(ms, 1.0 / std::abs(1.0 + g * (zi - c) / ((zi - 1.0) * (zi - a))));
  }
  EXPECT_NEAR(m.sensitivity_peak, ms, 1e-6 * ms);

  // And the closed-loop eigenvalues say the same: stable just below GM, unstable just above.
  EXPECT_LT(spectral_radius(closed_loop_matrix(loop, 0.99 * gm)), 1.0);
  EXPECT_GT(spectral_radius(closed_loop_matrix(loop, 1.01 * gm)), 1.0);
}

// Grows or decays? The largest |y| over the last window against the window before: once the
// transients of the faster modes are gone, the ratio is above 1 exactly when the slowest mode
// grows. A loop that has run a thousand times beyond its start has gone unstable too (the
// simulation stops there, before the real controller's limit or the doubles' range bounds it).
struct Growth {
  double start_scale;
  std::vector<double> values;
  bool ran_away = false;
  // Records a value; false once the loop has run away.
  bool push(double v) {
    values.push_back(v);
    ran_away = ran_away || !(std::abs(v) < 1e3 * start_scale);
    return !ran_away;
  }
  bool unstable() const {
    if (ran_away) return true;
    const std::size_t n = values.size(), w = n / 4;
    double late = 0.0, earlier = 0.0;
    for (std::size_t i = n - w; i < n; ++i) late = std::max(late, std::abs(values[i]));
    for (std::size_t i = n - 2 * w; i < n - w; ++i)
      earlier = std::max(earlier, std::abs(values[i]));
    return late > earlier;
  }
};

// The same linear loop simulated with the rig's torque scaled by k.
bool linear_loop_unstable(const FeedbackLoop& loop, double k) {
  const Eigen::MatrixXd closed = closed_loop_matrix(loop, k);
  Eigen::VectorXd x = loop.disturbance_input * 1e-3;  // a short torque pulse
  Growth g{std::abs(loop.angle_output.dot(closed * x)), {}};
  for (int i = 0; i < 8000 && g.push(loop.angle_output.dot(x)); ++i) x = closed * x;
  return g.unstable();
}

// The real controller (with its torque limit and first step) on the RK4 rig, small signal, the
// rig's torque scaled by k and `delay` whole steps between command and actuator.
bool real_loop_unstable(ControllerKind kind, const ControllerParams& params, double k, int delay) {
  auto controller = make_controller(kind, params);
  controller->reset(0.0);
  Rk4Rig rig{RigDesignModel{}};
  rig.omega = 1e-4;  // a rate, not an angle: an angle offset is a mode the gyro never sees
  std::deque<double> line(static_cast<std::size_t>(delay) + 1, 0.0);
  double y = 0.0, applied = 0.0;
  Growth g{rig.omega * rig.rig.step_s, {}};
  for (int i = 0; i < 3000; ++i) {
    applied = controller->step({y, 0.0, applied});
    line.push_front(applied);
    const double arriving = line[static_cast<std::size_t>(delay)];
    line.pop_back();
    y = rig.step(arriving * k, arriving * k, 0.0, 0.0);
    if (!g.push(y)) break;
  }
  return g.unstable();
}

// The smallest k in (lo, hi) where `unstable` turns true, by bisection (unstable(hi) is true).
template <typename F>
double critical(F unstable, double lo, double hi) {
  for (int i = 0; i < 40; ++i) {
    const double mid = std::sqrt(lo * hi);
    (unstable(mid) ? hi : lo) = mid;
  }
  return std::sqrt(lo * hi);
}

TEST(LoopMargins, AdrcEmcTable1GainMarginMatchesABruteForceGainSweep) {
  const ControllerParams params;  // Table 1
  const FeedbackLoop loop = controller_loop(params.adrc_emc, RigDesignModel{});
  const LoopMargins m = loop_margins(loop);
  ASSERT_EQ(m.status, LoopStatus::kStable);
  ASSERT_TRUE(std::isfinite(m.gain_margin));
  ASSERT_FALSE(linear_loop_unstable(loop, 1.0));
  const double k_linear =
      critical([&](double k) { return linear_loop_unstable(loop, k); }, 1.0, 3.0 * m.gain_margin);
  std::printf("gain margin %.4f, linear loop unstable from %.4f\n", m.gain_margin, k_linear);
  EXPECT_NEAR(k_linear, m.gain_margin, 0.01 * m.gain_margin);
  const double k_real =
      critical([&](double k) { return real_loop_unstable(ControllerKind::kAdrcEmc, params, k, 0); },
               1.0, 3.0 * m.gain_margin);
  std::printf("real controller on the RK4 rig unstable from %.4f\n", k_real);
  EXPECT_NEAR(k_real, m.gain_margin, 0.03 * m.gain_margin);
  if (m.gain_reduction_margin > 0.0) {
    // A conditionally stable loop: it must also go unstable when the gain drops that far.
    const double k_low = critical([&](double k) { return !linear_loop_unstable(loop, k); },
                                  0.1 * m.gain_reduction_margin, 1.0);
    std::printf("gain reduction margin %.4f, linear loop unstable below %.4f\n",
                m.gain_reduction_margin, k_low);
    EXPECT_NEAR(k_low, m.gain_reduction_margin, 0.01 * m.gain_reduction_margin);
  }
}

TEST(LoopMargins, AdrcEmcTable1DelayMarginMatchesAddedStepsOfDelay) {
  const ControllerParams params;
  const LoopMargins m = design_margins(params.adrc_emc, RigDesignModel{});
  ASSERT_EQ(m.status, LoopStatus::kStable);
  ASSERT_TRUE(std::isfinite(m.delay_margin_steps));
  // Whole steps: stable up to floor(margin), unstable at the next one, in the linear loop and
  // with the real controller.
  const int tolerated = static_cast<int>(std::floor(m.delay_margin_steps));
  for (int n = 0; n <= tolerated + 1; ++n) {
    SCOPED_TRACE(n);
    RigDesignModel rig;
    rig.extra_delay_steps = n;
    const bool expect_unstable = n > tolerated;
    EXPECT_EQ(linear_loop_unstable(controller_loop(params.adrc_emc, rig), 1.0), expect_unstable);
    EXPECT_EQ(real_loop_unstable(ControllerKind::kAdrcEmc, params, 1.0, n), expect_unstable);
  }
  // A continuous delay between command and actuator (a fraction of a step is not quite a pure
  // phase lag of the sampled loop, so a few per cent).
  const double critical_s = critical(
      [&](double delay_s) {
        RigDesignModel rig;
        rig.command_delay_s = delay_s;
        return linear_loop_unstable(controller_loop(params.adrc_emc, rig), 1.0);
      },
      1e-4, 3.0 * m.delay_margin_s);
  std::printf("delay margin %.2f ms (%.3f steps), linear loop unstable from %.2f ms\n",
              m.delay_margin_s * 1e3, m.delay_margin_steps, critical_s * 1e3);
  EXPECT_NEAR(critical_s, m.delay_margin_s, 0.05 * m.delay_margin_s);
}

TEST(LoopMargins, BaselinesGainMarginsMatchTheirSpectralRadius) {
  const ControllerParams params = tuned_baselines();
  for (const ControllerKind kind : kControllerKinds) {
    SCOPED_TRACE(to_string(kind));
    const FeedbackLoop loop = controller_loop(controller_spec(kind, params), RigDesignModel{});
    const LoopMargins m = loop_margins(loop);
    ASSERT_EQ(m.status, LoopStatus::kStable);
    EXPECT_LT(spectral_radius(closed_loop_matrix(loop, 0.995 * m.gain_margin)), 1.0);
    EXPECT_GT(spectral_radius(closed_loop_matrix(loop, 1.005 * m.gain_margin)), 1.0);
    EXPECT_GT(m.phase_margin_deg, 0.0);
    EXPECT_GT(m.sensitivity_peak, 1.0);
    // A latency between command and actuator just short of the delay margin keeps the loop,
    // just beyond it loses it (the crossovers are well below Nyquist, so a fractional delay is
    // close to the pure phase lag the margin assumes).
    for (const double factor : {0.97, 1.03}) {
      RigDesignModel rig;
      rig.command_delay_s = factor * m.delay_margin_s;
      EXPECT_EQ(spectral_radius(
                    closed_loop_matrix(controller_loop(controller_spec(kind, params), rig))) < 1.0,
                factor < 1.0)
          << factor;
    }
  }
}

// docs/results.md's robustness sweep ran `axisbench simulate` (emulated rig: friction, noise,
// quantization, the bus) with the rig's inertia or actuator pole scaled and the controllers'
// models nominal, and called a run stable when the true error's std over the last 3 s was below
// 2 mrad without saturation. The linear loop on the design model must give the same verdicts:
// 1 = stable there, 0 = oscillating. One exception, ADRC-EMC at inertia x1.75: linearly stable
// (its limit is 1 / gain_reduction_margin = x1.9), but so lightly damped there that the gyro
// noise it amplifies exceeds the 2 mrad criterion; it is left out.
TEST(LoopMargins, PredictTheVerdictsOfTheSimulatedRobustnessSweep) {
  const ControllerParams params = tuned_baselines();
  struct Sweep {
    bool inertia;  // else the actuator pole
    std::vector<double> factors;
    std::vector<std::vector<int>> verdicts;  // adrc-emc, pid, ladrc; -1 = left out
  };
  const std::vector<Sweep> sweeps = {
      {true,
       {0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0, 1.25, 1.5, 1.75, 2.0, 2.5, 3.0},
       {{0, 0, 0, 1, 1, 1, 1, 1, 1, -1, 0, 0, 0},
        {0, 0, 0, 0, 0, 1, 1, 1, 1, 1, 0, 0, 0},
        {0, 0, 0, 0, 0, 1, 1, 1, 1, 1, 1, 1, 1}}},
      {false,
       {0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0, 1.25, 1.5, 2.0},
       {{0, 0, 1, 1, 1, 1, 1, 1, 1, 0},
        {0, 0, 1, 1, 1, 1, 1, 1, 0, 0},
        {0, 0, 0, 0, 0, 1, 1, 1, 1, 1}}},
  };
  const auto& kinds = kControllerKinds;
  for (const auto& sweep : sweeps) {
    for (std::size_t c = 0; c < 3; ++c) {
      for (std::size_t i = 0; i < sweep.factors.size(); ++i) {
        const int verdict = sweep.verdicts[c][i];
        if (verdict < 0) continue;
        RigDesignModel rig;
        (sweep.inertia ? rig.inertia : rig.actuator_pole) *= sweep.factors[i];
        const double rho = spectral_radius(
            closed_loop_matrix(controller_loop(controller_spec(kinds[c], params), rig)));
        EXPECT_EQ(rho < 1.0, verdict == 1)
            << to_string(kinds[c]) << (sweep.inertia ? " inertia x" : " pole x") << sweep.factors[i]
            << ": spectral radius " << rho;
      }
    }
  }
}

TEST(LoopMargins, DisturbanceResponseIsTheClosedLoopsAndItsStepPeakIsSimulated) {
  const ControllerParams params;
  const FeedbackLoop loop = controller_loop(params.adrc_emc, RigDesignModel{});
  const LoopMargins m = loop_margins(loop);
  // The real controller on the RK4 rig, a 0.2 N m step at rest: the same peak.
  auto controller = make_controller(params.adrc_emc);
  controller->reset(0.0);
  controller->step({0.0, 0.0, 0.0});
  Rk4Rig rig{RigDesignModel{}};
  double y = 0.0, applied = 0.0, peak = 0.0;
  for (int i = 0; i < 500; ++i) {
    y = rig.step(applied, applied, 0.0, 0.2);
    applied = controller->step({y, 0.0, applied});
    peak = std::max(peak, std::abs(rig.theta));
  }
  EXPECT_NEAR(m.disturbance_step_peak_rad, peak, 1e-6);
  // Integral action: no response at low frequency; a peak somewhere inside.
  EXPECT_LT(std::abs(disturbance_response(loop, 1e-3)), 1e-3 * m.disturbance_peak_rad_per_nm);
  EXPECT_GT(m.disturbance_peak_rad_per_nm, m.disturbance_step_peak_rad / 0.2 * 0.3);
}

// At T = 20 ms the 72 ms motor lag leaves Herbst's LADRC unstable at omega_c = 5, omega_o = 60
// rad/s; modelled in the ESO and driven 4x faster, the same bandwidths meet the default minimum
// margins with a 0.2 N m torque step peak well inside the 0.1 rad tracking limit
// (tools/ladrc_reference.py --loop 5 60 4 gives the same figures independently).
TEST(LoopMargins, LadrcWithTheActuatorModelMeetsTheMarginsWhereHerbstsFormIsUnstable) {
  ControllerParams params;
  params.ladrc.controller_bandwidth = 5.0;
  params.ladrc.observer_bandwidth = 60.0;
  EXPECT_EQ(loop_margins(controller_loop(params.ladrc, RigDesignModel{})).status,
            LoopStatus::kUnstable);
  params.ladrc.actuator_speedup = 4.0;
  const LoopMargins m = loop_margins(controller_loop(params.ladrc, RigDesignModel{}));
  ASSERT_EQ(m.status, LoopStatus::kStable);
  EXPECT_NEAR(m.gain_margin, 2.48, 0.01);
  EXPECT_NEAR(m.phase_margin_deg, 37.3, 0.1);
  EXPECT_NEAR(m.disturbance_step_peak_rad, 0.033, 0.001);
}

TEST(LoopMargins, UnstableLoopsAreReportedAsSuch) {
  ControllerParams params;
  RigDesignModel rig;
  rig.extra_delay_steps = 40;
  const LoopMargins m = design_margins(params.adrc_emc, rig);
  EXPECT_EQ(m.status, LoopStatus::kUnstable);
  EXPECT_GE(m.spectral_radius, 1.0);
  EXPECT_TRUE(std::isnan(m.gain_margin) && std::isnan(m.phase_margin_deg) &&
              std::isnan(m.delay_margin_s) && std::isnan(m.sensitivity_peak));
  ControllerParams other_step;
  other_step.adrc_emc.model.step_s = 0.01;
  other_step.adrc_emc.model.actuator_pole = 13.8;
  EXPECT_THROW(controller_loop(other_step.adrc_emc, RigDesignModel{}), std::invalid_argument);
}

// `ctest -R PrintsTheDefaultMargins -V` (or test_control --gtest_filter=*PrintsTheDefault*)
// prints the figures of the three controllers at their config defaults and the tuned baselines.
TEST(LoopMargins, PrintsTheDefaultMargins) {
  struct Row {
    const char* label;
    ControllerKind kind;
    ControllerParams params;
    RigDesignModel rig;
  };
  RigDesignModel delayed;
  delayed.command_delay_s = 0.003;
  std::vector<Row> rows = {
      {"ADRC-EMC (Table 1)", ControllerKind::kAdrcEmc, ControllerParams{}, RigDesignModel{}},
      {"cascade PID (defaults)", ControllerKind::kCascadePid, ControllerParams{}, RigDesignModel{}},
      {"LADRC (defaults)", ControllerKind::kLinearAdrc, ControllerParams{}, RigDesignModel{}},
      {"cascade PID (tuned)", ControllerKind::kCascadePid, tuned_baselines(), RigDesignModel{}},
      {"LADRC (tuned)", ControllerKind::kLinearAdrc, tuned_baselines(), RigDesignModel{}},
      {"ADRC-EMC (Table 1), 3 ms", ControllerKind::kAdrcEmc, ControllerParams{}, delayed},
      {"cascade PID (tuned), 3 ms", ControllerKind::kCascadePid, tuned_baselines(), delayed},
      {"LADRC (tuned), 3 ms", ControllerKind::kLinearAdrc, tuned_baselines(), delayed},
  };
  std::printf("%-27s %7s %7s %9s %8s %9s %7s %8s %6s %11s %11s\n", "design", "rho", "GM", "GM dB",
              "w_gm", "GRM", "PM deg", "w_c", "DM ms", "DM steps", "Ms");
  for (const auto& r : rows) {
    const LoopMargins m = design_margins(controller_spec(r.kind, r.params), r.rig);
    // At the design model's own timing every default and tuned design is stable; the 3 ms rows
    // show what a sub-step latency does (the tuned LADRC does not survive it).
    if (r.rig.command_delay_s == 0.0) {
      EXPECT_EQ(m.status, LoopStatus::kStable) << r.label;
    }
    if (m.status != LoopStatus::kStable) {
      std::printf("%-27s %7.4f  unstable\n", r.label, m.spectral_radius);
      continue;
    }
    std::printf("%-27s %7.4f %7.3f %9.2f %8.2f %9.3f %7.1f %8.2f %6.1f %11.2f %11.3f\n", r.label,
                m.spectral_radius, m.gain_margin, m.gain_margin_db, m.gain_margin_omega_rad_s,
                m.gain_reduction_margin, m.phase_margin_deg, m.gain_crossover_omega_rad_s,
                m.delay_margin_s * 1e3, m.delay_margin_steps, m.sensitivity_peak);
    std::printf(
        "%-27s   |theta/d| peak %.4f rad/Nm at %.2f rad/s; 0.2 N m step peak %.2f mrad "
        "at %.2f s\n",
        "", m.disturbance_peak_rad_per_nm, m.disturbance_peak_omega_rad_s,
        m.disturbance_step_peak_rad * 1e3, m.disturbance_step_peak_time_s);
  }
}

}  // namespace
}  // namespace axisbench::control
