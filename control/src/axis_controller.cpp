#include "axisbench/control/axis_controller.hpp"

#include <algorithm>
#include <cmath>

namespace axisbench::control {

AxisStepInput sanitize_input(const AxisStepInput& input, double last_target_rad,
                             double last_command_nm, AxisStatus& status, bool& have_measurement) {
  AxisStepInput clean = input;
  status.input_rejected = false;
  have_measurement = std::isfinite(input.angle_increment_rad);
  if (!have_measurement) {
    clean.angle_increment_rad = 0.0;
    status.input_rejected = true;
  }
  if (!std::isfinite(input.target_rad)) {
    clean.target_rad = last_target_rad;
    status.input_rejected = true;
  }
  if (!std::isfinite(input.applied_torque_nm)) {
    clean.applied_torque_nm = last_command_nm;
    status.input_rejected = true;
  }
  if (status.input_rejected) ++status.rejected_inputs;
  ++status.steps;
  status.target_rad = clean.target_rad;
  return clean;
}

double apply_torque_limit(double command_nm, double limit_nm, AxisStatus& status) {
  // A non-finite command can only come from a corrupted state; zero is the safe output.
  const double raw = std::isfinite(command_nm) ? command_nm : 0.0;
  const double limited = std::clamp(raw, -limit_nm, limit_nm);
  status.u_unlimited_nm = command_nm;
  status.u_cmd_nm = limited;
  status.saturated = limited != raw;
  return limited;
}

}  // namespace axisbench::control
