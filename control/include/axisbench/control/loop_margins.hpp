#pragma once
// Discrete linear closed-loop analysis of one axis: a controller (ADRC-EMC, linear ADRC or the
// cascade PID, linearised without saturation) around the rig design model (double integrator
// with inertia J and a first-order actuator lag, under zero-order hold at the control step T),
// with the session's timing. Gives the loop transfer at the plant input, gain, phase and delay
// margins, the sensitivity peak, closed-loop stability and the torque-disturbance-to-angle
// response. Pure computation: no I/O, no clock; every function may allocate (design time only).
//
// Timing model (what BenchSession::step_closed_loop does, DESIGN.md section 2):
//   at tick k (t = kT) the controller is given
//     y_k = theta(kT) - theta((k-1)T)      the integrated gyro over the last step,
//     a_k = u_{k-1}                        the command it sent at the previous tick,
//   and returns u_k, which the actuator receives `command_delay_s` after the tick and holds for
//   one step (zero-order hold). With command_delay_s = 0 the loop has exactly the one step of
//   delay that sampling and hold give: u_k computed from y_k first shows in y_{k+1}. A measurement
//   lag (the age of the newest IMU sample) commutes with the command delay in the loop transfer,
//   so add it to command_delay_s. The torque disturbance d is held constant over each step.
//   There is no further whole step: BenchSession::step_closed_loop mixes and sends u_k in the
//   same step() that read y_k. (Cross-check: the tuned cascade and LADRC of docs/results.md have
//   delay margins of 3 and 2 ms here and run stable in the session, which they could not with a
//   step more; the residual latency identified is 2-4 ms, docs/identification.md.) Use
//   extra_delay_steps to study a loop that computes on one tick and sends on the next.
//
// Loop broken at the command (the plant input): the controller's own a_k = u_{k-1} feedback is
// inside the controller (the bench knows what it sent), the physical torque is v = k * u. So the
// gain margin is the factor by which the rig's torque per command (or 1 / inertia) may grow
// before the loop goes unstable, and the delay margin is the extra latency between the command
// and the actuator that it tolerates.

#include <complex>
#include <limits>
#include <string_view>
#include <vector>

#include <Eigen/Core>

#include "axisbench/control/adrc_emc_controller.hpp"
#include "axisbench/control/axis_model.hpp"
#include "axisbench/control/cascade_pid_controller.hpp"
#include "axisbench/control/controller_factory.hpp"
#include "axisbench/control/linear_adrc_controller.hpp"

namespace axisbench::control {

/// A discrete linear time-invariant system x' = A x + B w, z = C x + D w.
struct StateSpace {
  Eigen::MatrixXd a, b, c, d;
  Eigen::Index states() const { return a.rows(); }
  Eigen::Index inputs() const { return b.cols(); }
  Eigen::Index outputs() const { return c.rows(); }
};

// ---------------------------------------------------------------------------------------------
// Controllers as linear state-space models.
//
// Every controller model has inputs w = (y [rad, angle increment over the last step],
// target [rad], applied torque of the last step [N m]) and one output u [N m], the command
// before the torque limit. Its zero state is the controller just after reset(0) and one step with
// zero inputs: from the second step() after reset(0.0) on, feeding the real controller and the
// model the same inputs gives the same commands while the torque limit is not reached and the
// integrator limit of the PID is not reached either (tests check this to 1e-9).

/// Controller model input indices.
inline constexpr Eigen::Index kInputIncrement = 0;
inline constexpr Eigen::Index kInputTarget = 1;
inline constexpr Eigen::Index kInputApplied = 2;

/// ADRC-EMC (eqs. 14-16): 9 states (predictor x1 x2 x3 xd1 xd2, reference x1 x2 x3, the command
/// filter's last command, unread with the filter off). The
/// predictor and reference generator are those of the real class (the matrices are taken by
/// finite differences of StatePredictor::update and ReferenceGenerator, exact since they are
/// linear); the known torque, when enabled, is linearised at zero angle (sin x = x).
/// Throws std::invalid_argument as AdrcEmcController's constructor does.
StateSpace linear_model(const AdrcEmcParams& params);

/// Linear ADRC: 4 states (observer z1 z2 z3, the summed measured angle). Throws as the
/// controller's constructor does.
StateSpace linear_model(const LinearAdrcParams& params);

/// Cascade PID without the anti-windup clamp: 4 states (angle, last rate, filtered derivative,
/// integrator). Throws as the controller's constructor does.
StateSpace linear_model(const CascadePidParams& params);

/// The model of the controller `spec` builds.
StateSpace linear_model(const ControllerSpec& spec);

/// The model of a constructed controller (its kind and parameters).
StateSpace linear_model(const AxisController& controller);

// ---------------------------------------------------------------------------------------------
// The rig design model.

struct RigDesignModel {
  double step_s = 0.020;          ///< control step T, s
  double inertia = 0.04;          ///< J, kg m^2
  double actuator_pole = 13.8;    ///< p, rad/s: u_m' = p (u - u_m)
  double viscous_friction = 0.0;  ///< b, N m s/rad: J theta'' = u_m + d - b theta'
  double pendulum_mgl_nm = 0.0;   ///< m g l: the torque -mgl theta (linearised), 0 when none
  double command_delay_s = 0.0;   ///< tick to actuator (plus measurement lag), >= 0, any size
  int extra_delay_steps = 0;      ///< whole steps of delay added to the command path, >= 0
};

/// The design model a controller is built on: T, J, p of its AxisModelParams, no friction, no
/// delay beyond the hold.
RigDesignModel rig_design_model(const AxisModelParams& model);

/// Exact discretisation of the rig at step T under zero-order hold, with the delays above.
/// Inputs (u command N m, d disturbance torque N m); outputs (y angle increment over the last
/// step rad, theta angle rad); D = 0. States: theta, omega, u_m, theta of the previous tick, then
/// one held command per delay (the fractional part, then each whole step). Throws
/// std::invalid_argument naming the field when a parameter is out of range.
StateSpace discretize_rig(const RigDesignModel& rig);

/// The same rig seen through its increments only, for a rig without pendulum: the absolute
/// angle is then a pure sum of the increments that nothing in the loop measures (the gyro-only
/// estimate drifts, paper section 3.2.2), a mode at z = 1 that no controller can move; leaving it
/// out keeps the loop's spectral radius about the loop. Inputs (u, d); outputs (y, y); D = 0.
/// States: y (the last increment), omega, u_m, then the delay states as in discretize_rig.
/// Throws std::invalid_argument as discretize_rig does, or when pendulum_mgl_nm != 0.
StateSpace discretize_rig_increments(const RigDesignModel& rig);

// ---------------------------------------------------------------------------------------------
// The loop.

/// The loop broken at the plant input, and what is needed to close it.
struct FeedbackLoop {
  /// Input v (torque into the plant's command input), output u (the controller's command);
  /// D = 0. The loop transfer is L(z) = -C (zI - A)^-1 B, so the closed loop is 1 / (1 + L).
  StateSpace open_loop;
  Eigen::VectorXd disturbance_input;  ///< B column of the disturbance torque d
  Eigen::RowVectorXd angle_output;    ///< C row of the angle theta (or of y, see below)
  /// True when the plant gives the increment y as its second output: the angle is then the
  /// running sum of that output (theta_k = theta_{k-1} + y_k), computed outside the loop.
  bool angle_sums_output = false;
  double step_s = 0.0;
};

/// Connects `controller` (inputs y, target, applied; output u) and `plant` (inputs u, d;
/// outputs y, theta; D = 0) with a_k = u_{k-1} inside the controller side. Throws
/// std::invalid_argument when the shapes do not match or the plant has a direct feed-through.
/// `angle_sums_output`: the plant's second output is the increment (discretize_rig_increments).
FeedbackLoop make_feedback_loop(const StateSpace& controller, const StateSpace& plant,
                                double step_s, bool angle_sums_output = false);

/// The closed-loop state matrix with the physical torque v = gain * u.
Eigen::MatrixXd closed_loop_matrix(const FeedbackLoop& loop, double gain = 1.0);

/// L(e^{j omega T}) at `omega_rad_s` in (0, pi / T].
std::complex<double> loop_transfer(const FeedbackLoop& loop, double omega_rad_s);

/// Closed-loop theta / d (rad per N m) at `omega_rad_s`, d held over each step.
std::complex<double> disturbance_response(const FeedbackLoop& loop, double omega_rad_s);

/// One point of a frequency sweep, for Bode and Nyquist plots.
struct FrequencyPoint {
  double omega_rad_s = 0.0;
  std::complex<double> loop;         ///< L
  std::complex<double> sensitivity;  ///< S = 1 / (1 + L)
  std::complex<double> disturbance;  ///< theta / d, rad per N m
};

/// `points` frequencies log-spaced from `lowest_fraction` * pi / T to pi / T (points >= 2,
/// 0 < lowest_fraction < 1).
std::vector<FrequencyPoint> frequency_sweep(const FeedbackLoop& loop, int points = 400,
                                            double lowest_fraction = 1e-3);

struct MarginOptions {
  int grid_points = 4000;            ///< log-spaced grid on the unit circle before refinement
  double lowest_fraction = 1e-5;     ///< lowest grid frequency, fraction of Nyquist (pi / T)
  double disturbance_step_nm = 0.2;  ///< amplitude of the step-response figure
  double step_response_s = 10.0;     ///< horizon of the step response
};

enum class LoopStatus {
  kStable,    ///< closed loop at gain 1 strictly inside the unit circle: margins are filled in
  kUnstable,  ///< closed loop unstable at gain 1: only spectral_radius is meaningful
};

/// Everything `axisbench design` prints. Frequencies in rad/s. When the loop is unstable every
/// field but status and spectral_radius is NaN. With a strictly proper plant (any from
/// discretize_rig) the loop transfer is strictly proper, so some gain always destabilises it and
/// gain_margin is finite; kInfinite is kept for loops where no phase crossover exists.
struct LoopMargins {
  static constexpr double kNone = std::numeric_limits<double>::quiet_NaN();
  static constexpr double kInfinite = std::numeric_limits<double>::infinity();

  LoopStatus status = LoopStatus::kUnstable;
  double spectral_radius = kNone;  ///< of the closed loop at gain 1

  /// Smallest gain factor > 1 at which the loop goes unstable; kInfinite when none exists.
  double gain_margin = kNone;
  double gain_margin_db = kNone;
  double gain_margin_omega_rad_s = kNone;  ///< phase crossover where it happens
  /// Largest gain factor < 1 at which the loop goes unstable (a conditionally stable loop);
  /// 0 when the loop stays stable down to zero gain.
  double gain_reduction_margin = kNone;
  double gain_reduction_omega_rad_s = kNone;

  /// Smallest phase margin over all gain crossovers (|L| = 1), degrees; kInfinite if |L| never
  /// crosses 1.
  double phase_margin_deg = kNone;
  double gain_crossover_omega_rad_s = kNone;  ///< crossover of that phase margin
  /// Smallest added delay at the plant input that destabilises the loop (over every crossover),
  /// in s and in control steps (fractional; whole extra steps up to floor(delay_margin_steps)
  /// keep it stable).
  double delay_margin_s = kNone;
  double delay_margin_steps = kNone;

  double sensitivity_peak = kNone;  ///< Ms = max |S|
  double sensitivity_peak_omega_rad_s = kNone;

  double disturbance_peak_rad_per_nm = kNone;  ///< max |theta / d| over frequency
  double disturbance_peak_omega_rad_s = kNone;
  double disturbance_step_peak_rad = kNone;  ///< max |theta| after a step of disturbance_step_nm
  double disturbance_step_peak_time_s = kNone;
};

/// Margins of `loop`. Never throws for a loop from make_feedback_loop.
LoopMargins loop_margins(const FeedbackLoop& loop, const MarginOptions& options = {});

/// The loop of the controller `spec` builds around `rig` (same step; throws
/// std::invalid_argument otherwise): the increments-only rig when it has no pendulum, the full
/// one otherwise.
FeedbackLoop controller_loop(const ControllerSpec& spec, const RigDesignModel& rig);

/// Margins of the controller `spec` builds around `rig`: what `axisbench design` prints.
LoopMargins design_margins(const ControllerSpec& spec, const RigDesignModel& rig,
                           const MarginOptions& options = {});

}  // namespace axisbench::control
