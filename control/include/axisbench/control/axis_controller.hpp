#pragma once
// The one-axis controller interface shared by ADRC-EMC and the baselines. A controller is a
// plain object: parameters at construction, reset(), one step() per control period with all
// inputs passed in, a status struct out. No clock, no I/O, no allocation in step().

#include <cstdint>
#include <limits>
#include <string_view>
#include <variant>

#include "axisbench/control/controller_kind.hpp"

namespace axisbench::control {

class AdrcEmcController;
class CascadePidController;
class LinearAdrcController;

/// A controller as its own type, the alternatives in ControllerKind order: what std::visit
/// dispatches on where the kind decides what to do (the design figures, the linear model).
using ControllerRef = std::variant<const AdrcEmcController*, const CascadePidController*,
                                   const LinearAdrcController*>;

/// What the loop hands the controller at each control step.
struct AxisStepInput {
  /// Angle increment measured over the last control step, rad (the integrated gyro, bias
  /// removed). This is y_bar = T*omega of the paper.
  double angle_increment_rad = 0.0;
  /// Operator's target angle for this step, rad.
  double target_rad = 0.0;
  /// Torque actually applied over the last step (after the limit, the mixer and the ESC
  /// quantization), N*m.
  double applied_torque_nm = 0.0;
  /// The accelerometer's angle about the pivot over the last step, rad (level offset removed,
  /// lever-arm term not removed); NaN when there is none. Read only by ADRC-EMC with angle
  /// aiding on (AngleAiding); never counted as a rejected input.
  double accel_angle_rad = std::numeric_limits<double>::quiet_NaN();
};

/// Telemetry common to every controller, refreshed by each step().
struct AxisStatus {
  double target_rad = 0.0;
  double ref_angle_rad = 0.0;  ///< guidance reference angle (the target itself for baselines)
  double ref_rate_rad_s = 0.0;
  double est_angle_rad = 0.0;  ///< the controller's angle estimate (gyro; aided if enabled)
  double est_rate_rad_s = 0.0;
  /// The controller's angular acceleration estimate, rad/s^2 (ADRC-EMC: its predictor's
  /// actuator, disturbance and known-torque states; 0 for a controller without a model).
  double est_accel_rad_s2 = 0.0;
  double u_ref_nm = 0.0;              ///< feed-forward (nominal) command, zero where there is none
  double u_unlimited_nm = 0.0;        ///< command before the torque limit
  double u_cmd_nm = 0.0;              ///< command after the torque limit (what step() returned)
  double dist_est_nm = 0.0;           ///< estimated unknown disturbance torque
  bool saturated = false;             ///< the torque limit clipped this step's command
  bool input_rejected = false;        ///< this step had a non-finite input, which was not used
  std::uint64_t rejected_inputs = 0;  ///< non-finite inputs rejected since reset()
  std::uint64_t steps = 0;            ///< steps since reset()
};

class AxisController {
 public:
  virtual ~AxisController() = default;

  /// Restarts every internal state at rest at `initial_angle_rad` (bumpless engagement: pass the
  /// measured angle). The reference starts there too.
  virtual void reset(double initial_angle_rad) = 0;

  /// One control step: returns the torque command in N*m, within +-torque limit and always
  /// finite. Non-finite inputs never enter the state: a non-finite increment is treated as "no
  /// measurement" (prediction only), a non-finite target keeps the previous target, a non-finite
  /// applied torque is replaced by the controller's own last command; each sets
  /// status().input_rejected. Never throws, never allocates.
  virtual double step(const AxisStepInput& input) = 0;

  /// Takes over from `previous` mid-session without a bump: by default a reset() at its angle
  /// estimate; a controller that can read `previous`'s states (same kind) carries them over,
  /// disturbance estimate included.
  virtual void take_over_from(const AxisController& previous) {
    reset(previous.status().est_angle_rad);
  }

  virtual const AxisStatus& status() const = 0;

  /// This controller as its own type (never null).
  virtual ControllerRef self() const = 0;

  ControllerKind kind() const { return static_cast<ControllerKind>(self().index()); }

  /// The name of kind(), as used on the command line: "adrc-emc", "pid", "ladrc".
  std::string_view name() const { return to_string(kind()); }
};

/// Shared input screening of step(): replaces non-finite inputs as documented above and counts
/// them in `status`. Returns the sanitized input.
AxisStepInput sanitize_input(const AxisStepInput& input, double last_target_rad,
                             double last_command_nm, AxisStatus& status, bool& have_measurement);

/// Clamps `command_nm` to +-limit and records the result in `status`.
double apply_torque_limit(double command_nm, double limit_nm, AxisStatus& status);

}  // namespace axisbench::control
