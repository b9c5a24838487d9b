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
}  // namespace

RigModel::RigModel(const RigParams& params)
    : params_(params), mixer_(params.motors), pendulum_{params.pendulum_mgl_nm()} {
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
  double torque = params_.imbalance_nm + pendulum_.at(angle) - params_.viscous_friction * rate -
                  params_.coulomb_friction_nm * std::tanh(rate / kCoulombSmoothing);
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

RigModel::Derivative RigModel::derivative(double t_s, double angle, double rate,
                                          const std::array<double, devices::kMaxMotors>& thrust,
                                          const std::array<double, devices::kMaxMotors>& target,
                                          bool held) const {
  Derivative d;
  for (std::size_t k = 0; k < devices::kMaxMotors; ++k) {
    d.thrust[k] = params_.actuator_pole * (target[k] - thrust[k]);
  }
  if (held) return d;
  d.angle = rate;
  d.rate = (mixer_.torque_of(thrust) + disturbance_nm(t_s, angle, rate)) / params_.inertia;
  return d;
}

void RigModel::step(RigState& s,
                    const std::array<double, devices::kMaxMotors>& thrust_target_n) const {
  const double h = params_.plant_step_s;
  const auto& target = thrust_target_n;
  auto add = [](const std::array<double, devices::kMaxMotors>& a,
                const std::array<double, devices::kMaxMotors>& b, double scale) {
    std::array<double, devices::kMaxMotors> out{};
    for (std::size_t k = 0; k < devices::kMaxMotors; ++k) out[k] = a[k] + scale * b[k];
    return out;
  };
  const Derivative k1 = derivative(s.t_s, s.angle_rad, s.rate_rad_s, s.thrust_n, target, s.held);
  const Derivative k2 = derivative(s.t_s + 0.5 * h, s.angle_rad + 0.5 * h * k1.angle,
                                   s.rate_rad_s + 0.5 * h * k1.rate,
                                   add(s.thrust_n, k1.thrust, 0.5 * h), target, s.held);
  const Derivative k3 = derivative(s.t_s + 0.5 * h, s.angle_rad + 0.5 * h * k2.angle,
                                   s.rate_rad_s + 0.5 * h * k2.rate,
                                   add(s.thrust_n, k2.thrust, 0.5 * h), target, s.held);
  const Derivative k4 =
      derivative(s.t_s + h, s.angle_rad + h * k3.angle, s.rate_rad_s + h * k3.rate,
                 add(s.thrust_n, k3.thrust, h), target, s.held);
  s.angle_rad += h / 6.0 * (k1.angle + 2.0 * k2.angle + 2.0 * k3.angle + k4.angle);
  s.rate_rad_s += h / 6.0 * (k1.rate + 2.0 * k2.rate + 2.0 * k3.rate + k4.rate);
  for (std::size_t k = 0; k < devices::kMaxMotors; ++k) {
    s.thrust_n[k] +=
        h / 6.0 * (k1.thrust[k] + 2.0 * k2.thrust[k] + 2.0 * k3.thrust[k] + k4.thrust[k]);
  }
  s.t_s += h;
  // Mechanical stops: an inelastic contact.
  const double stop = params_.stop_angle_rad;
  if (s.angle_rad > stop || s.angle_rad < -stop) {
    s.angle_rad = std::clamp(s.angle_rad, -stop, stop);
    s.rate_rad_s = 0.0;
  }
}

}  // namespace axisbench::emulator
