// The emulator's parameter types from the config (emulator_config.hpp).

#include "axisbench/config/emulator_config.hpp"

namespace axisbench::bench {

emulator::RigParams rig_params(const Config& c) {
  emulator::RigParams p;
  p.inertia = c.rig.inertia;
  p.actuator_pole = c.rig.actuator_pole;
  p.mass_kg = c.rig.mass_kg;
  p.cog_offset_m = c.rig.cog_offset_m;
  p.viscous_friction = c.rig.viscous_friction;
  p.coulomb_friction_nm = c.rig.coulomb_friction_nm;
  p.imbalance_nm = c.rig.imbalance_nm;
  p.stop_angle_rad = c.rig.stop_angle_rad;
  p.plant_step_s = c.rig.plant_step_s;
  p.initial_angle_rad = c.rig.initial_angle_rad;
  p.motors = mixer_params(c);
  return p;
}

emulator::EmulatorOptions emulator_options(const Config& c) {
  emulator::EmulatorOptions o;
  // choice_key() admits only the three names, so the parse cannot fail here.
  o.profile =
      emulator::parse_node_profile(c.emulator.profile).value_or(emulator::NodeProfile::kStatic);
  o.esc_telemetry = c.emulator.esc_telemetry;
  return o;
}

emulator::ImuParams imu_params(const Config& c) {
  emulator::ImuParams p;
  p.rate_hz = c.imu.rate_hz;
  p.gyro_noise_density = c.imu.gyro_noise_density;
  p.gyro_bias_rad_s = c.imu.gyro_bias_rad_s;
  p.gyro_bias_walk = c.imu.gyro_bias_walk;
  p.accel_noise_density = c.imu.accel_noise_density;
  p.lever_arm_m = c.imu.lever_arm_m;
  p.vibration_mps2 = c.imu.vibration_mps2;
  p.vibration_hz = c.imu.vibration_hz;
  p.mapping = imu_mapping(c);
  return p;
}

}  // namespace axisbench::bench
