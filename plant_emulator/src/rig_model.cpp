#include "axisbench/emulator/rig_model.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <stdexcept>
#include <string>

namespace axisbench::emulator {
namespace {
// %g: 4e-14 reads as 4e-14, not as 0.000000.
std::string number_text(double v) {
  char text[32];
  std::snprintf(text, sizeof text, "%g", v);
  return text;
}

void require_range(const char* name, double value, double lo, double hi) {
  if (!(value >= lo && value <= hi)) {
    throw std::invalid_argument(std::string("rig.") + name + " = " + number_text(value) +
                                " is out of range [" + number_text(lo) + ", " + number_text(hi) +
                                "]");
  }
}
// Coulomb friction is smoothed over this rate so RK4 sees a continuous right-hand side.
constexpr double kCoulombSmoothing = 1e-3;
// tanh, for the smoothed Coulomb sign: (1 - e)/(1 + e) with e = exp(-2|x|) is within 2.3e-16
// of std::tanh everywhere (it loses relative, not absolute, precision near 0, which a friction
// torque of a few mN m cannot see) and costs half (glibc's tanh goes through expm1; the
// plant's RK4 evaluates it four times a plant step, 160 times a 20 ms control step). tanh(x)
// rounds to exactly +-1 beyond |x| = 19.1.
double smoothed_sign(double x) {
  const double a = std::fabs(x);
  if (a >= 20.0) return std::copysign(1.0, x);
  const double e = std::exp(-2.0 * a);
  return std::copysign((1.0 - e) / (1.0 + e), x);
}
}  // namespace

RigModel::RigModel(const RigParams& params)
    : params_(params),
      mixer_(params.motors),
      pendulum_{params.pendulum_mgl_nm()},
      decay_step_(std::exp(-params.actuator_pole * params.plant_step_s)),
      decay_half_step_(std::exp(-0.5 * params.actuator_pole * params.plant_step_s)) {
  require_range("inertia", params.inertia, 1e-4, 100.0);
  require_range("actuator_pole", params.actuator_pole, 0.1, 1000.0);
  require_range("plant_step_s", params.plant_step_s, 1e-5, 0.01);
  require_range("viscous_friction", params.viscous_friction, 0.0, 10.0);
  require_range("coulomb_friction_nm", params.coulomb_friction_nm, 0.0, 10.0);
  require_range("stop_angle_rad", params.stop_angle_rad, 0.01, 3.1);
  require_range("initial_angle_rad", params.initial_angle_rad, -params.stop_angle_rad,
                params.stop_angle_rad);
}

RigState RigModel::initial_state() const {
  RigState s;
  s.angle_rad = params_.initial_angle_rad;
  return s;
}

double RigModel::disturbance_nm(double t_s, double angle, double rate) const {
  // The pendulum and Coulomb terms are skipped when zero (the default rig has no CoG offset):
  // adding a zero torque changes nothing, and sin/tanh are most of the plant's cost.
  // The order of the sums is the plain expression's, so the result is the same to the bit.
  double torque = params_.imbalance_nm;
  if (pendulum_.mgl_nm != 0.0) torque += pendulum_.at(angle);
  torque -= params_.viscous_friction * rate;
  if (params_.coulomb_friction_nm != 0.0)
    torque -= params_.coulomb_friction_nm * smoothed_sign(rate * (1.0 / kCoulombSmoothing));
  for (const auto& event : params_.disturbances) torque += event.at(t_s);
  return torque;
}

RigTorques RigModel::torques(const RigState& state) const {
  RigTorques t;
  t.motor_nm = mixer_.torque_of(state.thrust_n);
  t.disturbance_nm = disturbance_nm(state.t_s, state.angle_rad, state.rate_rad_s);
  t.angular_accel = state.held ? 0.0 : (t.motor_nm + t.disturbance_nm) / params_.inertia;
  return t;
}

// Thrust follows thrust' = p (target - thrust) with the target held over the step: its exact
// solution is used (thrust = target + gap e^(-p t)), so only angle and rate, which carry the
// nonlinear friction and pendulum terms, go through RK4; its stages see the motor torque at
// t, t + h/2 and t + h from the exact thrusts (the mixer's torque is linear in the thrusts).
void RigModel::step(RigState& s,
                    const std::array<double, devices::kMaxMotors>& thrust_target_n) const {
  const double h = params_.plant_step_s;
  const auto& target = thrust_target_n;
  std::array<double, devices::kMaxMotors> thrust_half{};
  std::array<double, devices::kMaxMotors> thrust_end{};
  for (std::size_t k = 0; k < devices::kMaxMotors; ++k) {
    const double gap = s.thrust_n[k] - target[k];
    thrust_half[k] = target[k] + gap * decay_half_step_;
    thrust_end[k] = target[k] + gap * decay_step_;
  }
  if (!s.held) {
    const double inverse_inertia = 1.0 / params_.inertia;
    const auto accel = [&](double t_s, double angle, double rate, double motor_nm) {
      return (motor_nm + disturbance_nm(t_s, angle, rate)) * inverse_inertia;
    };
    const double motor_start = mixer_.torque_of(s.thrust_n);
    const double motor_half = mixer_.torque_of(thrust_half);
    const double motor_end = mixer_.torque_of(thrust_end);
    const double a0 = s.angle_rad, r0 = s.rate_rad_s, t0 = s.t_s;
    const double k1_angle = r0;
    const double k1_rate = accel(t0, a0, r0, motor_start);
    const double k2_angle = r0 + 0.5 * h * k1_rate;
    const double k2_rate = accel(t0 + 0.5 * h, a0 + 0.5 * h * k1_angle, k2_angle, motor_half);
    const double k3_angle = r0 + 0.5 * h * k2_rate;
    const double k3_rate = accel(t0 + 0.5 * h, a0 + 0.5 * h * k2_angle, k3_angle, motor_half);
    const double k4_angle = r0 + h * k3_rate;
    const double k4_rate = accel(t0 + h, a0 + h * k3_angle, k4_angle, motor_end);
    s.angle_rad += h / 6.0 * (k1_angle + 2.0 * k2_angle + 2.0 * k3_angle + k4_angle);
    s.rate_rad_s += h / 6.0 * (k1_rate + 2.0 * k2_rate + 2.0 * k3_rate + k4_rate);
  }
  s.thrust_n = thrust_end;
  s.t_s += h;
  // Mechanical stops: an inelastic contact.
  const double stop = params_.stop_angle_rad;
  if (s.angle_rad > stop || s.angle_rad < -stop) {
    s.angle_rad = std::clamp(s.angle_rad, -stop, stop);
    s.rate_rad_s = 0.0;
  }
}

}  // namespace axisbench::emulator
