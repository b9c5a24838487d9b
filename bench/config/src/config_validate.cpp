// validate(): the relations between keys (timing, the mixer and its authority, the monitors, the
// per-ESC lists, the bus bindings) and the controller built once, with its margins when
// enforced.

#include <algorithm>
#include <cmath>

#include <fmt/format.h>

#include "axisbench/config/config.hpp"
#include "axisbench/config/design_check.hpp"

namespace axisbench::bench {
namespace {

// The config key of the RigBusParams field a role-binding conflict blames.
const char* role_binding_key(rigbus::RoleBindingError::Field field) {
  switch (field) {
    case rigbus::RoleBindingError::Field::kImuNodeId:
      return "can.imu_node_id";
    case rigbus::RoleBindingError::Field::kEscNodeIds:
      return "can.esc_node_ids";
    case rigbus::RoleBindingError::Field::kImuUniqueId:
      return "can.imu_unique_id";
    case rigbus::RoleBindingError::Field::kEscUniqueIds:
      return "can.esc_unique_ids";
    case rigbus::RoleBindingError::Field::kAllocationTable:
      return "can.allocation_table";
  }
  return "can.imu_unique_id";
}

bool ratio_is_whole(double a, double b) {
  const double r = a / b;
  return std::abs(r - std::round(r)) < 1e-6 && std::round(r) >= 1.0;
}

bool has_repeats(std::vector<std::int64_t> values) {
  std::sort(values.begin(), values.end());
  return std::adjacent_find(values.begin(), values.end()) != values.end();
}

// The periods fit together: the control step and the IMU period on the plant's step, the
// wake-ahead and the ESC watchdog on the control step, beta below 1.
void check_timing(const Config& c) {
  if (!ratio_is_whole(c.control.step_s, c.rig.plant_step_s)) {
    throw ConfigError("control.step_s",
                      fmt::format("inconsistent pair: control.step_s ({:g}) must be a whole "
                                  "multiple of rig.plant_step_s ({:g})",
                                  c.control.step_s, c.rig.plant_step_s));
  }
  if (c.session.wake_ahead_s > 0.5 * c.control.step_s) {
    throw ConfigError("session.wake_ahead_s",
                      fmt::format("inconsistent pair: session.wake_ahead_s ({:g}) must be at "
                                  "most half of control.step_s ({:g}): the loop would spin "
                                  "through most of every step",
                                  c.session.wake_ahead_s, c.control.step_s));
  }
  // An ESC watchdog shorter than two command periods stops the motor between commands (every
  // late step); the ESC firmware's own is checked at pre-arm (AP_Periph ESC_CMD_TIMO).
  if (c.can.esc_command_timeout_s < 2.0 * c.control.step_s) {
    throw ConfigError("can.esc_command_timeout_s",
                      fmt::format("inconsistent pair: can.esc_command_timeout_s ({:g} s) must be "
                                  "at least two command periods, 2 x control.step_s = {:g} s",
                                  c.can.esc_command_timeout_s, 2.0 * c.control.step_s));
  }
  if (!ratio_is_whole(1.0 / c.imu.rate_hz, c.rig.plant_step_s)) {
    throw ConfigError(
        "imu.rate_hz",
        fmt::format("inconsistent pair: the IMU period 1/imu.rate_hz ({:g} s) must be "
                    "a whole multiple of rig.plant_step_s ({:g})",
                    1.0 / c.imu.rate_hz, c.rig.plant_step_s));
  }
  const double beta = c.control.actuator_pole * c.control.step_s;
  if (!(beta < 1.0)) {
    throw ConfigError("control.actuator_pole",
                      fmt::format("inconsistent pair: beta = control.actuator_pole x "
                                  "control.step_s = {:g} must be below 1",
                                  beta));
  }
}

// The config's mixer, once its base thrust is within the ESCs' range (before the mixer is built,
// which refuses it less clearly) and the differential thrust around it can give the torque
// limit.
devices::Mixer checked_mixer(const Config& c) {
  if (c.mixer.base_thrust_n > c.esc.max_thrust_n) {
    throw ConfigError("mixer.base_thrust_n",
                      fmt::format("inconsistent pair: mixer.base_thrust_n ({:g}) exceeds "
                                  "esc.max_thrust_n ({:g})",
                                  c.mixer.base_thrust_n, c.esc.max_thrust_n));
  }
  devices::Mixer mixer(mixer_params(c));
  const double headroom =
      std::min(c.mixer.base_thrust_n, c.esc.max_thrust_n - c.mixer.base_thrust_n);
  double authority = 0.0;
  for (int m = 0; m < mixer.motor_count(); ++m)
    authority += std::abs(mixer.moment_arm_m(m)) * headroom;
  if (c.control.torque_limit_nm > authority + 1e-9) {
    throw ConfigError("control.torque_limit_nm",
                      fmt::format("inconsistent pair: control.torque_limit_nm ({:g}) exceeds the "
                                  "{:g} N m the motors can give around mixer.base_thrust_n ({:g}) "
                                  "with esc.max_thrust_n ({:g})",
                                  c.control.torque_limit_nm, authority, c.mixer.base_thrust_n,
                                  c.esc.max_thrust_n));
  }
  return mixer;
}

// The monitors can trip: silences of at least two periods, a tilt limit inside the stops; and
// a pendulum torque has its size.
void check_monitor_limits(const Config& c) {
  if (c.safety.imu_silence_timeout_s < 2.0 / c.imu.rate_hz) {
    throw ConfigError("safety.imu_silence_timeout_s",
                      fmt::format("inconsistent pair: safety.imu_silence_timeout_s ({:g} s) must "
                                  "cover at least two IMU periods (imu.rate_hz = {:g})",
                                  c.safety.imu_silence_timeout_s, c.imu.rate_hz));
  }
  if (c.safety.esc_silence_timeout_s < 2.0 / c.can.esc_status_hz) {
    throw ConfigError("safety.esc_silence_timeout_s",
                      fmt::format("inconsistent pair: safety.esc_silence_timeout_s ({:g} s) must "
                                  "cover at least two ESC Status periods (can.esc_status_hz = "
                                  "{:g})",
                                  c.safety.esc_silence_timeout_s, c.can.esc_status_hz));
  }
  if (c.safety.tilt_limit_rad > c.rig.stop_angle_rad) {
    throw ConfigError("safety.tilt_limit_rad",
                      fmt::format("inconsistent pair: safety.tilt_limit_rad ({:g} rad) is beyond "
                                  "the rig's mechanical stops, rig.stop_angle_rad ({:g} rad): the "
                                  "tilt monitor could never trip",
                                  c.safety.tilt_limit_rad, c.rig.stop_angle_rad));
  }
  if (c.control.known_torque == "pendulum" && c.control.pendulum_mgl_nm == 0.0) {
    throw ConfigError("control.pendulum_mgl_nm",
                      "inconsistent pair: control.known_torque = 'pendulum' needs a non-zero "
                      "control.pendulum_mgl_nm");
  }
}

// One entry per motor in every per-ESC list (esc.telemetry: one, or one per ESC).
void check_esc_lists(const Config& c, const devices::Mixer& mixer) {
  const std::size_t escs = c.can.esc_node_ids.size();
  if (escs != static_cast<std::size_t>(mixer.motor_count())) {
    throw ConfigError("can.esc_node_ids",
                      fmt::format("inconsistent pair: can.esc_node_ids has {} entries but "
                                  "mixer.geometry '{}' has {} motors",
                                  escs, c.mixer.geometry, mixer.motor_count()));
  }
  if (c.can.esc_indices.size() != escs) {
    throw ConfigError("can.esc_indices", fmt::format("inconsistent pair: can.esc_indices has {} "
                                                     "entries, can.esc_node_ids {}",
                                                     c.can.esc_indices.size(), escs));
  }
  // ESC node IDs may repeat (one node carrying several ESC indices); the bench and the IMU
  // each have an ID of their own.
  std::vector<std::int64_t> nodes = c.can.esc_node_ids;
  std::sort(nodes.begin(), nodes.end());
  nodes.erase(std::unique(nodes.begin(), nodes.end()), nodes.end());
  nodes.push_back(c.can.bench_node_id);
  nodes.push_back(c.can.imu_node_id);
  if (has_repeats(nodes)) {
    throw ConfigError("can.esc_node_ids",
                      "inconsistent pair: can.bench_node_id, can.imu_node_id and "
                      "can.esc_node_ids must be different node IDs (an ESC node ID may "
                      "repeat within can.esc_node_ids)");
  }
  if (!c.can.esc_unique_ids.empty() && c.can.esc_unique_ids.size() != escs) {
    throw ConfigError("can.esc_unique_ids",
                      fmt::format("inconsistent pair: can.esc_unique_ids has {} entries, "
                                  "can.esc_node_ids {} (give one per ESC, \"\" for none, or "
                                  "an empty array)",
                                  c.can.esc_unique_ids.size(), escs));
  }
  if (c.esc.telemetry.size() != 1 && c.esc.telemetry.size() != escs) {
    throw ConfigError("esc.telemetry",
                      fmt::format("inconsistent pair: esc.telemetry has {} entries, "
                                  "can.esc_node_ids {} (one value for all, or one per ESC)",
                                  c.esc.telemetry.size(), escs));
  }
}

// Roles bound to one board each, ESC indices and data type IDs all different.
void check_bus_bindings(const Config& c) {
  try {
    (void)rigbus::allocation_start_table(rig_bus_params(c));
  } catch (const rigbus::RoleBindingError& error) {
    const std::string key = role_binding_key(error.field());
    throw ConfigError(key, fmt::format("{}: conflicting role bindings: {}", key, error.what()));
  }
  if (has_repeats(c.can.esc_indices)) {
    throw ConfigError("can.esc_indices", "can.esc_indices must all be different");
  }
  if (has_repeats(
          {c.can.id_raw_command, c.can.id_esc_status, c.can.id_raw_imu, c.can.id_node_status})) {
    throw ConfigError("can.id_raw_command",
                      "inconsistent pair: can.id_raw_command, can.id_esc_status, can.id_raw_imu "
                      "and can.id_node_status must all be different");
  }
}

// The eigenvalue key of a loop the gain design refused, in the form it was given; other loops
// (the Kalman predictor: its bandwidths, not eigenvalues) are control.controller's.
std::string loop_key(const Config::Control& ctl, const std::string& loop) {
  for (const auto& [name, form] :
       {std::pair{"guidance", ctl.guidance.form}, std::pair{"feedback", ctl.feedback.form},
        std::pair{"predictor", ctl.predictor.form}}) {
    if (loop == name) {
      return fmt::format("control.{}_{}", name,
                         form == EigenvalueForm::kBandwidth ? "bandwidth" : "gamma");
    }
  }
  return "control.controller";
}

// The controller can be built from the config (a refusal names the eigenvalue key of the loop
// it is about, in the form given), and meets the minimum margins when they are enforced.
void check_controller(const Config& c) {
  try {
    control::make_controller(controller_spec(c));
  } catch (const control::LoopDesignError& error) {
    const std::string key = loop_key(c.control, error.loop());
    throw ConfigError(key, key + ": " + error.what());
  } catch (const std::invalid_argument& error) {
    throw ConfigError("control.controller", std::string("control.controller: ") + error.what());
  }
  if (c.design.enforce_margins) {
    const auto shortfalls = margin_shortfalls(config_margins(c), c.design);
    if (!shortfalls.empty()) {
      throw ConfigError(
          shortfalls.front().key,
          fmt::format("the {} design is below the minimum margins (design."
                      "enforce_margins = true): {}",
                      control::to_string(c.control.controller), describe(shortfalls)));
    }
  }
}

}  // namespace

void validate(const Config& c) {
  check_timing(c);
  const devices::Mixer mixer = checked_mixer(c);
  check_monitor_limits(c);
  check_esc_lists(c, mixer);
  check_bus_bindings(c);
  check_controller(c);
}

}  // namespace axisbench::bench
