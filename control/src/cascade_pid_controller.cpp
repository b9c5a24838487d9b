#include "axisbench/control/cascade_pid_controller.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <stdexcept>
#include <string>

namespace axisbench::control {
namespace {
void require_non_negative(const char* name, double value) {
  if (!(std::isfinite(value) && value >= 0.0)) {
    throw std::invalid_argument(std::string("pid.") + name + " = " + std::to_string(value) +
                                " must be finite and >= 0");
  }
}
}  // namespace

CascadePidController::CascadePidController(const CascadePidParams& params)
    : params_(params), model_(params.model) {
  require_non_negative("angle_p", params.angle_p);
  require_non_negative("rate_p", params.rate_p);
  require_non_negative("rate_i", params.rate_i);
  require_non_negative("rate_d", params.rate_d);
  require_non_negative("integrator_limit_nm", params.integrator_limit_nm);
  if (!(params.d_cutoff_hz > 0.0)) {
    throw std::invalid_argument("pid.d_cutoff_hz must be > 0");
  }
  const double tau = 1.0 / (2.0 * std::numbers::pi * params.d_cutoff_hz);
  d_alpha_ = model_.step_s() / (model_.step_s() + tau);
  reset(0.0);
}

void CascadePidController::reset(double initial_angle_rad) {
  status_ = AxisStatus{};
  status_.target_rad = initial_angle_rad;
  status_.ref_angle_rad = initial_angle_rad;
  status_.est_angle_rad = initial_angle_rad;
  angle_rad_ = initial_angle_rad;
  rate_rad_s_ = 0.0;
  derivative_filtered_ = 0.0;
  integrator_nm_ = 0.0;
  have_previous_step_ = false;
}

double CascadePidController::step(const AxisStepInput& input) {
  bool have_measurement = false;
  const AxisStepInput in =
      sanitize_input(input, status_.target_rad, status_.u_cmd_nm, status_, have_measurement);
  const double dt = model_.step_s();
  const double previous_rate = rate_rad_s_;
  if (have_previous_step_ && have_measurement) {
    angle_rad_ += in.angle_increment_rad;
    rate_rad_s_ = in.angle_increment_rad / dt;
  }
  have_previous_step_ = true;

  const double rate_setpoint = params_.angle_p * (in.target_rad - angle_rad_);
  const double rate_error = rate_setpoint - rate_rad_s_;
  // Derivative on the measurement, so a target step gives no derivative kick.
  const double derivative = -(rate_rad_s_ - previous_rate) / dt;
  derivative_filtered_ += d_alpha_ * (derivative - derivative_filtered_);
  const double p_term = params_.rate_p * rate_error;
  const double d_term = params_.rate_d * derivative_filtered_;
  const double limit = model_.torque_limit_nm();
  const double unsaturated = p_term + integrator_nm_ + d_term;
  // Anti-windup: integrate only while the output is not pushed further into saturation.
  const bool saturating_same_way =
      std::abs(unsaturated) >= limit && std::signbit(unsaturated) == std::signbit(rate_error);
  if (!saturating_same_way) {
    integrator_nm_ += params_.rate_i * rate_error * dt;
    integrator_nm_ =
        std::clamp(integrator_nm_, -params_.integrator_limit_nm, params_.integrator_limit_nm);
  }

  status_.ref_angle_rad = in.target_rad;
  status_.ref_rate_rad_s = rate_setpoint;
  status_.est_angle_rad = angle_rad_;
  status_.est_rate_rad_s = rate_rad_s_;
  status_.u_ref_nm = 0.0;
  // At a hold the integrator balances the disturbance torque.
  status_.dist_est_nm = -integrator_nm_;
  return apply_torque_limit(p_term + integrator_nm_ + d_term, limit, status_);
}

}  // namespace axisbench::control
