#pragma once
// The command noise of a closed loop of loop_margins.hpp driven by white noise on the measured
// increment: the gyro's white noise, as the loop sees it, on the design model. Pure computation.

#include "axisbench/control/loop_margins.hpp"

namespace axisbench::control {

/// The steady-state std of the command u (N m) of `loop`, closed at gain 1, when white noise of
/// std `increment_noise_rad` per step adds to the increment y the controller reads (and to
/// nothing else). `controller` is the model `loop` was made of by make_feedback_loop (its state
/// follows the plant's there, the last command after it). From the discrete Lyapunov equation
/// P = A P A^T + E E^T: var u = C P C^T + D^2. Infinite when the closed loop is not stable;
/// throws std::invalid_argument when `controller` does not fit `loop` or the std is negative.
double increment_noise_command_std(const FeedbackLoop& loop, const StateSpace& controller,
                                   double increment_noise_rad);

/// The same for the controller `spec` around `rig` (controller_loop) under gyro white noise of
/// density `gyro_noise_density` (rad/s/sqrt(Hz)): the increment over a step T carries
/// density * sqrt(T).
double gyro_noise_command_std(const ControllerSpec& spec, const RigDesignModel& rig,
                              double gyro_noise_density);

}  // namespace axisbench::control
