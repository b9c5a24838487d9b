#pragma once
// Baseline 1: a PX4-style cascade (as in PX4 mc_att_control + rate_control): P on the angle
// gives a rate setpoint; PID on the rate with the derivative on the measurement (low-passed),
// the integrator clamped and frozen while the output saturates in the direction it would grow.

#include "axisbench/control/axis_controller.hpp"
#include "axisbench/control/axis_model.hpp"

namespace axisbench::control {

struct CascadePidParams {
  AxisModelParams model;
  double angle_p = 4.0;              ///< rate setpoint per angle error, 1/s
  double rate_p = 0.30;              ///< N*m per rad/s
  double rate_i = 0.60;              ///< N*m per rad
  double rate_d = 0.004;             ///< N*m per rad/s^2 (on the measured rate)
  double integrator_limit_nm = 0.6;  ///< |I term| never exceeds this
  double d_cutoff_hz = 15.0;         ///< low-pass on the derivative term
};

class CascadePidController final : public AxisController {
 public:
  /// Throws std::invalid_argument naming the gain when one is negative or non-finite.
  explicit CascadePidController(const CascadePidParams& params);

  void reset(double initial_angle_rad) override;
  double step(const AxisStepInput& input) override;
  const AxisStatus& status() const override { return status_; }
  ControllerRef self() const override { return this; }
  const CascadePidParams& params() const { return params_; }
  double integrator_nm() const { return integrator_nm_; }

 private:
  CascadePidParams params_;
  AxisModel model_;
  double d_alpha_;
  AxisStatus status_;
  double angle_rad_ = 0.0;
  double rate_rad_s_ = 0.0;
  double derivative_filtered_ = 0.0;
  double integrator_nm_ = 0.0;
  bool have_previous_step_ = false;
};

}  // namespace axisbench::control
