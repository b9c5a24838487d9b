#include "axisbench/control/loop_noise.hpp"

#include <cmath>
#include <limits>
#include <stdexcept>

#include <Eigen/Eigenvalues>

namespace axisbench::control {

double increment_noise_command_std(const FeedbackLoop& loop, const StateSpace& controller,
                                   double increment_noise_rad) {
  if (!(std::isfinite(increment_noise_rad) && increment_noise_rad >= 0.0))
    throw std::invalid_argument("increment noise std must be finite and >= 0");
  const StateSpace& ol = loop.open_loop;
  const Eigen::Index n = ol.states(), nc = controller.states(), np = n - nc - 1;
  if (np < 0 || controller.inputs() != 3 || controller.outputs() != 1)
    throw std::invalid_argument(
        "increment_noise_command_std: the controller does not fit the loop");
  const Eigen::MatrixXd a = closed_loop_matrix(loop);
  if (!(a.eigenvalues().cwiseAbs().maxCoeff() < 1.0))
    return std::numeric_limits<double>::infinity();
  // The noise w reaches the loop where y does (make_feedback_loop): the controller's state
  // through its B column of y, the command (hence the plant and the last command) through D.
  const double dy = controller.d(0, kInputIncrement);
  Eigen::VectorXd e = ol.b.col(0) * dy;
  e.segment(np, nc) += controller.b.col(kInputIncrement);
  e(n - 1) += dy;
  // P = sum_k A^k E E^T A^Tk by doubling: P += A^k P A^Tk, A^k <- A^2k.
  Eigen::MatrixXd p = e * e.transpose();
  Eigen::MatrixXd power = a;
  for (int i = 0; i < 64 && power.cwiseAbs().maxCoeff() > 1e-15; ++i) {
    p += power * p * power.transpose();
    power = power * power;
  }
  const double variance = (ol.c * p * ol.c.transpose())(0, 0) + dy * dy;
  return std::sqrt(variance) * increment_noise_rad;
}

double gyro_noise_command_std(const ControllerSpec& spec, const RigDesignModel& rig,
                              double gyro_noise_density) {
  if (!(std::isfinite(gyro_noise_density) && gyro_noise_density >= 0.0))
    throw std::invalid_argument("gyro noise density must be finite and >= 0");
  return increment_noise_command_std(controller_loop(spec, rig), linear_model(spec),
                                     gyro_noise_density * std::sqrt(rig.step_s));
}

}  // namespace axisbench::control
