// The typed parameter sets of the modules (control, devices, rigbus), derived from the config;
// the emulator's are in emulator_config.cpp.

#include <algorithm>
#include <cmath>

#include "axisbench/config/config.hpp"

namespace axisbench::bench {

std::int64_t budget_steps(double budget_s, double step_s) {
  return std::max<std::int64_t>(1, std::llround(budget_s / step_s));
}

control::AxisModelParams axis_model_params(const Config& c) {
  return {c.control.step_s, c.control.actuator_pole, c.control.inertia, c.control.torque_limit_nm};
}

control::ControllerParams controller_params(const Config& c) {
  control::ControllerParams p;
  const auto model = axis_model_params(c);
  p.adrc_emc.model = model;
  p.adrc_emc.guidance_gammas = c.control.guidance.gammas(c.control.step_s);
  p.adrc_emc.feedback_gammas = c.control.feedback.gammas(c.control.step_s);
  p.adrc_emc.predictor_gammas = c.control.predictor.gammas(c.control.step_s);
  p.adrc_emc.use_known_torque = c.control.known_torque == "pendulum";
  p.adrc_emc.known_torque = control::PendulumTorque{c.control.pendulum_mgl_nm};
  p.adrc_emc.internal_model = c.control.internal_model;
  p.adrc_emc.predictor_design = c.control.predictor_design;
  // The gains depend on the disturbances' noise over the gyro's alone (the bandwidths say it);
  // the density only scales the covariances, so a noiseless emulated gyro takes a unit one.
  const double density = c.imu.gyro_noise_density > 0.0 ? c.imu.gyro_noise_density : 1.0;
  p.adrc_emc.predictor_noise = control::predictor_noise_from_bandwidths(
      density, c.control.step_s, c.control.kalman_step_bandwidth, c.control.kalman_ramp_bandwidth);
  p.adrc_emc.rejection_lead = c.control.rejection_lead;
  p.adrc_emc.command_filter_hz = c.control.command_filter_hz;
  p.adrc_emc.angle_aiding = {c.control.angle_aiding, c.control.angle_aiding_crossover_hz,
                             c.imu.lever_arm_m};
  p.pid = c.pid;
  p.pid.model = model;
  p.ladrc = c.ladrc;
  p.ladrc.model = model;
  return p;
}

control::ControllerSpec controller_spec(const Config& c) {
  return control::controller_spec(c.control.controller, controller_params(c));
}

devices::MixerParams mixer_params(const Config& c) {
  devices::MixerParams p;
  p.geometry = devices::parse_geometry(c.mixer.geometry);
  p.inter_axis_m = c.mixer.inter_axis_m;
  p.base_thrust_n = c.mixer.base_thrust_n;
  p.curve = devices::ThrustCurve{c.esc.max_thrust_n, c.esc.quadratic_fraction};
  p.command_bits = c.esc.command_bits;
  return p;
}

devices::ImuAxisMapping imu_mapping(const Config& c) {
  return devices::ImuAxisMapping::parse(c.imu.axis);
}

rigbus::RigBusParams rig_bus_params(const Config& c) {
  rigbus::RigBusParams p;
  auto u8 = [](std::int64_t v) { return static_cast<std::uint8_t>(v); };
  auto u16 = [](std::int64_t v) { return static_cast<std::uint16_t>(v); };
  p.bench_node_id = u8(c.can.bench_node_id);
  p.imu_node_id = u8(c.can.imu_node_id);
  p.esc_count =
      static_cast<int>(std::min<std::size_t>(c.can.esc_node_ids.size(), devices::kMaxMotors));
  for (std::size_t k = 0; k < static_cast<std::size_t>(p.esc_count); ++k) {
    p.esc_node_ids[k] = u8(c.can.esc_node_ids[k]);
    p.esc_indices[k] =
        k < c.can.esc_indices.size() ? u8(c.can.esc_indices[k]) : u8(static_cast<std::int64_t>(k));
  }
  p.ids = {u16(c.can.id_raw_command), u16(c.can.id_esc_status), u16(c.can.id_raw_imu),
           u16(c.can.id_node_status)};
  p.priority_raw_command = u8(c.can.priority_raw_command);
  p.priority_raw_imu = u8(c.can.priority_raw_imu);
  p.priority_esc_status = u8(c.can.priority_esc_status);
  p.priority_node_status = u8(c.can.priority_node_status);
  p.priority_arming = u8(c.can.priority_arming);
  p.arming_state_hz = c.can.arming_state_hz;
  p.imu_rate_hz = c.imu.rate_hz;
  p.esc_status_hz = c.can.esc_status_hz;
  p.node_status_hz = c.can.node_status_hz;
  p.esc_command_timeout_s = c.can.esc_command_timeout_s;
  p.allocator = c.can.allocator;
  p.imu_unique_id = rigbus::parse_unique_id(c.can.imu_unique_id);
  for (std::size_t k = 0; k < static_cast<std::size_t>(p.esc_count); ++k) {
    if (k < c.can.esc_unique_ids.size()) {
      p.esc_unique_ids[k] = rigbus::parse_unique_id(c.can.esc_unique_ids[k]);
    }
    const std::size_t at = c.esc.telemetry.size() == 1 ? 0 : k;
    p.esc_telemetry[k] = at >= c.esc.telemetry.size() || c.esc.telemetry[at] != 0;
  }
  return p;
}

}  // namespace axisbench::bench
