#pragma once
// The one-axis internal model of the ADRC-EMC unit (paper eqs. 9-11) and the scaling between
// physical units and the model's scaled units (paper eq. 10). Immutable parameters only: the
// state lives in the estimators that use the model.

#include <cmath>

namespace axisbench::control {

/// Physical parameters of one controlled axis. Units: s, rad/s, kg*m^2, N*m.
struct AxisModelParams {
  double step_s = 0.020;         ///< control step T
  double actuator_pole = 13.8;   ///< p in rad/s; beta = p*T (Table 1: 0.276 at T = 20 ms)
  double inertia = 0.04;         ///< J about the pivot axis
  double torque_limit_nm = 1.5;  ///< |u| never exceeds this
};

/// A validated axis model. Construction throws std::invalid_argument naming the parameter and
/// its allowed range; afterwards every member is a cheap, pure computation.
class AxisModel {
 public:
  explicit AxisModel(const AxisModelParams& params);

  const AxisModelParams& params() const { return params_; }
  double step_s() const { return params_.step_s; }
  double beta() const { return beta_; }
  double torque_limit_nm() const { return params_.torque_limit_nm; }

  /// u_bar = T^2 u / J: torque in N*m to the scaled command (rad per step^2).
  double torque_to_scaled(double torque_nm) const { return torque_nm * torque_scale_; }
  /// Inverse of torque_to_scaled.
  double scaled_to_torque(double scaled) const { return scaled / torque_scale_; }
  /// y_bar = T*omega: rate in rad/s to the scaled rate (rad per step).
  double rate_to_scaled(double rate_rad_s) const { return rate_rad_s * params_.step_s; }
  double scaled_to_rate(double scaled) const { return scaled / params_.step_s; }

 private:
  AxisModelParams params_;
  double beta_;
  double torque_scale_;
};

/// The known torque h of the rig (the term the paper calls h(x), here what the rig adds that is
/// known): a pendulum torque -m*g*l*sin(angle) from a CoG offset l below the pivot (negative l:
/// above, destabilising). Zero when disabled. Shared by the controller's h_bar and the
/// emulator's physics so both use one formula.
struct PendulumTorque {
  double mgl_nm = 0.0;  ///< m*g*l in N*m
  double at(double angle_rad) const { return -mgl_nm * std::sin(angle_rad); }
};

}  // namespace axisbench::control
