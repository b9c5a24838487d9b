#pragma once
// Baseline 2: linear ADRC with Gao's bandwidth parameterization. The plant is taken as
// theta'' = b0 u + f with b0 = 1/J; a third-order extended state observer (discrete, current
// form, all three poles at exp(-omega_o T)) is fed the applied command; the control law is
// u = (omega_c^2 (r - z1) - 2 omega_c z2 - z3) / b0 (Herbst's discrete LADRC; the independent
// reference is tools/ladrc_reference.py).
//
// With actuator_speedup > 0 the controller also models the actuator's first-order lag (pole p of
// the axis model): the ESO is fed the modelled torque's mean over the step instead of the command,
// and the law's u is the torque the modelled actuator is asked to reach with a pole
// actuator_speedup x p: command = tau^ + g (u - tau^), g = (1 - e^{-s p T}) / (1 - e^{-p T}).
// At T = 20 ms the 72 ms motor lag costs Herbst's form its phase margin (docs/results.md).

#include <Eigen/Core>

#include "axisbench/control/axis_controller.hpp"
#include "axisbench/control/axis_model.hpp"

namespace axisbench::control {

struct LinearAdrcParams {
  AxisModelParams model;
  double controller_bandwidth = 3.0;  ///< omega_c, rad/s
  double observer_bandwidth = 20.0;   ///< omega_o, rad/s
  /// 0: the ESO takes the command as the torque (Herbst). > 0: the actuator lag is modelled and
  /// the modelled torque is driven with a pole this many times the actuator's.
  double actuator_speedup = 0.0;
};

class LinearAdrcController final : public AxisController {
 public:
  /// Throws std::invalid_argument naming the bandwidth when it is not positive or makes the
  /// discrete observer pole non-positive.
  explicit LinearAdrcController(const LinearAdrcParams& params);

  void reset(double initial_angle_rad) override;
  double step(const AxisStepInput& input) override;
  const AxisStatus& status() const override { return status_; }
  ControllerRef self() const override { return this; }
  const LinearAdrcParams& params() const { return params_; }
  /// The observer's correction gain (current-estimator form).
  const Eigen::Vector3d& observer_gain() const { return gain_; }
  /// The observer error matrix (I - L C) Phi; its eigenvalues are all exp(-omega_o T).
  Eigen::Matrix3d observer_error_matrix() const;
  /// The actuator model's torque, N*m (0 when actuator_speedup is 0).
  double modelled_torque_nm() const { return torque_nm_; }
  /// The ESO state z (angle, rate, total disturbance in rad/s^2) and the summed measured angle.
  const Eigen::Vector3d& observer_state() const { return z_; }
  double measured_angle_rad() const { return measured_angle_rad_; }
  /// Sets every state as after a step (for the linear analysis, loop_margins).
  void set_state(const Eigen::Vector3d& z, double measured_angle_rad, double torque_nm);

 private:
  LinearAdrcParams params_;
  AxisModel model_;
  double b0_;
  Eigen::Matrix3d phi_;
  Eigen::Vector3d gamma_;
  Eigen::Vector3d gain_;
  Eigen::Vector3d z_ = Eigen::Vector3d::Zero();
  AxisStatus status_;
  double measured_angle_rad_ = 0.0;
  bool have_previous_step_ = false;
  // Actuator model (actuator_speedup > 0): torque decay per step e^{-pT}, the step response's
  // mean over a step (1 - e^{-pT}) / (pT), the lead g; the modelled torque.
  double lag_decay_ = 0.0;
  double lag_mean_ = 0.0;
  double lag_lead_ = 1.0;
  double torque_nm_ = 0.0;
};

}  // namespace axisbench::control
