#include "axisbench/control/linear_adrc_controller.hpp"

#include <cmath>
#include <stdexcept>
#include <string>

#include <Eigen/LU>

namespace axisbench::control {

LinearAdrcController::LinearAdrcController(const LinearAdrcParams& params)
    : params_(params), model_(params.model), b0_(1.0 / params.model.inertia) {
  if (!(std::isfinite(params.controller_bandwidth) && params.controller_bandwidth > 0.0)) {
    throw std::invalid_argument("ladrc.controller_bandwidth must be > 0");
  }
  if (!(std::isfinite(params.observer_bandwidth) && params.observer_bandwidth > 0.0)) {
    throw std::invalid_argument("ladrc.observer_bandwidth must be > 0");
  }
  if (!(std::isfinite(params.actuator_speedup) && params.actuator_speedup >= 0.0)) {
    throw std::invalid_argument("ladrc.actuator_speedup must be >= 0");
  }
  const double t = model_.step_s();
  if (params.actuator_speedup > 0.0) {
    const double pt = params.model.actuator_pole * t;
    lag_decay_ = std::exp(-pt);
    lag_mean_ = (1.0 - lag_decay_) / pt;
    lag_lead_ = (1.0 - std::exp(-params.actuator_speedup * pt)) / (1.0 - lag_decay_);
  }
  // clang-format off
  phi_ << 1.0, t,   0.5 * t * t,
          0.0, 1.0, t,
          0.0, 0.0, 1.0;
  // clang-format on
  gamma_ << 0.5 * b0_ * t * t, b0_ * t, 0.0;
  // Ackermann: the predictor-form gain L_p places eig(Phi - L_p C) at z_o (triple); the current
  // form uses L = Phi^-1 L_p, whose error matrix (I - L C) Phi has the same eigenvalues.
  const double z_o = std::exp(-params.observer_bandwidth * t);
  const Eigen::RowVector3d c(1.0, 0.0, 0.0);
  Eigen::Matrix3d observability;
  observability.row(0) = c;
  observability.row(1) = c * phi_;
  observability.row(2) = c * phi_ * phi_;
  const Eigen::Matrix3d shifted = phi_ - z_o * Eigen::Matrix3d::Identity();
  const Eigen::Vector3d l_p =
      shifted * shifted * shifted * observability.inverse() * Eigen::Vector3d(0.0, 0.0, 1.0);
  gain_ = phi_.inverse() * l_p;
  reset(0.0);
}

Eigen::Matrix3d LinearAdrcController::observer_error_matrix() const {
  const Eigen::RowVector3d c(1.0, 0.0, 0.0);
  return (Eigen::Matrix3d::Identity() - gain_ * c) * phi_;
}

void LinearAdrcController::reset(double initial_angle_rad) {
  status_ = AxisStatus{};
  status_.target_rad = initial_angle_rad;
  status_.ref_angle_rad = initial_angle_rad;
  status_.est_angle_rad = initial_angle_rad;
  z_ = Eigen::Vector3d(initial_angle_rad, 0.0, 0.0);
  measured_angle_rad_ = initial_angle_rad;
  have_previous_step_ = false;
  torque_nm_ = 0.0;
}

void LinearAdrcController::set_state(const Eigen::Vector3d& z, double measured_angle_rad,
                                     double torque_nm) {
  z_ = z;
  measured_angle_rad_ = measured_angle_rad;
  torque_nm_ = torque_nm;
  have_previous_step_ = true;
}

double LinearAdrcController::step(const AxisStepInput& input) {
  bool have_measurement = false;
  const AxisStepInput in =
      sanitize_input(input, status_.target_rad, status_.u_cmd_nm, status_, have_measurement);
  if (have_previous_step_) {
    const double applied = in.applied_torque_nm;
    double torque = applied;
    if (params_.actuator_speedup > 0.0) {
      torque = applied + (torque_nm_ - applied) * lag_mean_;
      torque_nm_ = lag_decay_ * torque_nm_ + (1.0 - lag_decay_) * applied;
    }
    z_ = phi_ * z_ + gamma_ * torque;
    if (have_measurement) {
      measured_angle_rad_ += in.angle_increment_rad;
      z_ += gain_ * (measured_angle_rad_ - z_(0));
    }
  }
  have_previous_step_ = true;

  const double wc = params_.controller_bandwidth;
  const double desired = (wc * wc * (in.target_rad - z_(0)) - 2.0 * wc * z_(1) - z_(2)) / b0_;
  const double u =
      params_.actuator_speedup > 0.0 ? torque_nm_ + lag_lead_ * (desired - torque_nm_) : desired;

  status_.ref_angle_rad = in.target_rad;
  status_.ref_rate_rad_s = 0.0;
  status_.est_angle_rad = z_(0);
  status_.est_rate_rad_s = z_(1);
  status_.u_ref_nm = 0.0;
  status_.dist_est_nm = z_(2) / b0_;
  return apply_torque_limit(u, model_.torque_limit_nm(), status_);
}

}  // namespace axisbench::control
