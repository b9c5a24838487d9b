#pragma once
// The one-axis design model (double integrator with a first-order actuator lag) as a discrete
// system at the control step T, in the scaled units of paper eq. 10: state (x1, x2, x3) =
// (theta, T omega, T^2 u_m / J), input u_bar = T^2 u / J. In these units both discretisations
// depend on beta = p T alone.
//
//   paper (eqs. 9-11, Euler forward):  Phi = [[1, 1, 0], [0, 1, 1], [0, 0, 1 - beta]],
//                                      Gamma = (0, 0, beta)
//   exact (zero-order hold), e = exp(-beta):
//     Phi   = [[1, 1, (beta - 1 + e) / beta^2], [0, 1, (1 - e) / beta], [0, 0, e]]
//     Gamma = (1/2 - 1/beta + (1 - e) / beta^2, 1 - (1 - e) / beta, 1 - e)
//
// The measurement the controller gets at the next tick is the angle increment over the step,
// y' = x1' - x1 = increment_row * x + increment_input * u_bar: in the paper's model that is x2
// (row (0, 1, 0), no input term); in the exact one the actuator state and the command of the
// step add to it. Back in physical units the two agree to first order in T (the paper's model is
// the Euler-forward step of the continuous one); tests check that and the exact one against the
// matrix exponential. AdrcEmcParams::internal_model chooses which one the state predictor runs
// (control.internal_model, paper by default).
//
// A torque disturbance held over the step (d_bar = T^2 d / J) adds d_bar to x2 in both models;
// to the increment it adds disturbance_increment * d_bar: 1/2 in the exact model (the angle a
// constant torque gives in one step), 0 in the paper's, whose increment is x2 alone.

#include <Eigen/Core>

namespace axisbench::control {

struct DiscreteAxisModel {
  Eigen::Matrix3d phi;
  Eigen::Vector3d gamma;
  Eigen::RowVector3d increment_row;  ///< y' = increment_row x + increment_input u_bar
  double increment_input = 0.0;
  double disturbance_increment = 0.0;  ///< increment per d_bar held over the step
};

/// Eqs. 9-11 as the paper writes them. Throws std::invalid_argument unless 0 < beta < 1.
DiscreteAxisModel paper_axis_model(double beta);

/// The exact zero-order-hold discretisation. Throws std::invalid_argument unless 0 < beta < 1
/// (the range the paper's model allows; the formulas hold for any beta > 0, evaluated without
/// cancellation for small beta).
DiscreteAxisModel exact_axis_model(double beta);

}  // namespace axisbench::control
