#pragma once
// Baseline 2: linear ADRC with Gao's bandwidth parameterization. The plant is taken as
// theta'' = b0 u + f with b0 = 1/J; a third-order extended state observer (discrete, current
// form, all three poles at exp(-omega_o T)) is fed the applied command; the control law is
// u = (omega_c^2 (r - z1) - 2 omega_c z2 - z3) / b0.

#include <Eigen/Core>

#include "axisbench/control/axis_controller.hpp"
#include "axisbench/control/axis_model.hpp"

namespace axisbench::control {

struct LinearAdrcParams {
  AxisModelParams model;
  double controller_bandwidth = 3.0;  ///< omega_c, rad/s
  double observer_bandwidth = 20.0;   ///< omega_o, rad/s
};

class LinearAdrcController final : public AxisController {
 public:
  /// Throws std::invalid_argument naming the bandwidth when it is not positive or makes the
  /// discrete observer pole non-positive.
  explicit LinearAdrcController(const LinearAdrcParams& params);

  void reset(double initial_angle_rad) override;
  double step(const AxisStepInput& input) override;
  const AxisStatus& status() const override { return status_; }
  std::string_view name() const override { return "ladrc"; }
  const LinearAdrcParams& params() const { return params_; }
  /// The observer's correction gain (current-estimator form).
  const Eigen::Vector3d& observer_gain() const { return gain_; }
  /// The observer error matrix (I - L C) Phi; its eigenvalues are all exp(-omega_o T).
  Eigen::Matrix3d observer_error_matrix() const;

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
};

}  // namespace axisbench::control
