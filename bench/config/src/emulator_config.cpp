// The emulator's parameter types from the config (emulator_config.hpp).

#include "axisbench/config/emulator_config.hpp"

namespace axisbench::bench {

emulator::RigParams rig_params(const Config& c) {
  emulator::RigParams p = c.rig;
  p.motors = mixer_params(c);
  p.disturbances.clear();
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
  emulator::ImuParams p = c.imu;
  p.mapping = imu_mapping(c);
  return p;
}

}  // namespace axisbench::bench
