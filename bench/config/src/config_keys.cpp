// The key table (every key of the config file, its type, range and help) and the lookups over
// it: by name, old names, the reference text and the ranges.

#include <cmath>

#include <fmt/format.h>

#include "config_internal.hpp"

namespace axisbench::bench {
namespace detail {

std::vector<ConfigKey> config_keys(Config& c) {
  std::vector<ConfigKey> k;
  // [control]: the controller's internal model and gains.
  k.push_back(enum_key("control.controller", c.control.controller, control::kControllerKinds,
                       control::to_string));
  k.push_back(real_key("control.step_s", c.control.step_s, 0.001, 0.1));
  k.push_back(real_key("control.actuator_pole", c.control.actuator_pole, 0.5, 500.0));
  k.push_back(real_key("control.inertia", c.control.inertia, 1e-3, 10.0));
  k.push_back(real_key("control.torque_limit_nm", c.control.torque_limit_nm, 0.01, 20.0));
  // Complementary eigenvalues gamma = 1 - lambda: inside (0, 2) the eigenvalue is strictly inside
  // the unit circle; a bandwidth w > 0 gives gamma = 1 - exp(-w T) in (0, 1).
  add_eigenvalue_keys(k, "guidance", c.control.guidance, c.control.step_s);
  add_eigenvalue_keys(k, "feedback", c.control.feedback, c.control.step_s);
  add_eigenvalue_keys(k, "predictor", c.control.predictor, c.control.step_s);
  k.push_back(choice_key("control.known_torque", c.control.known_torque, {"none", "pendulum"}));
  k.push_back(real_key("control.pendulum_mgl_nm", c.control.pendulum_mgl_nm, -50.0, 50.0));
  k.push_back(with_help(
      enum_key("control.internal_model", c.control.internal_model, control::kInternalModels,
               control::to_string),
      "ADRC-EMC's state predictor: 'paper' runs eq. 14 as written (Euler forward), 'exact' the "
      "zero-order-hold discretisation of the same rig model (docs/design.md)."));
  k.push_back(with_help(
      enum_key("control.predictor_design", c.control.predictor_design, control::kPredictorDesigns,
               control::to_string),
      "Beyond the paper: ADRC-EMC's predictor gains placed at control.predictor_* "
      "('eigenvalues', Table 1) or the steady-state Kalman gains of its internal model for "
      "torque steps and drifts of control.kalman_*_bandwidth against the gyro's white noise "
      "('kalman', docs/design.md)."));
  k.push_back(with_help(
      real_key("control.kalman_step_bandwidth", c.control.kalman_step_bandwidth, 0.0, 500.0),
      "Kalman predictor: bandwidth of torque steps (the disturbance as a random "
      "walk), rad/s: where their spectrum meets the gyro noise. 0: none."));
  k.push_back(with_help(
      real_key("control.kalman_ramp_bandwidth", c.control.kalman_ramp_bandwidth, 0.01, 500.0),
      "Kalman predictor: bandwidth of torque drifts (the disturbance's rate as a "
      "random walk), rad/s."));
  k.push_back(with_help(real_key("control.rejection_lead", c.control.rejection_lead, 0.0, 1.0),
                        "Beyond the paper: weight of the disturbance increment's lead xd2 / beta "
                        "in ADRC-EMC's rejection term (1: eq. 15; it carries a fast predictor's "
                        "gyro noise)."));
  k.push_back(
      with_help(real_key("control.command_filter_hz", c.control.command_filter_hz, 0.0, 500.0),
                "Beyond the paper: first-order low-pass on ADRC-EMC's command, Hz (0: none; "
                "below half the control rate)."));
  k.push_back(with_help(bool_key("control.angle_aiding", c.control.angle_aiding),
                        "Beyond the paper (off = eq. 14): ADRC-EMC's angle estimate pulled toward "
                        "the accelerometer angle (lever-arm term removed) at "
                        "control.angle_aiding_crossover_hz, so gyro bias cannot make it drift."));
  k.push_back(with_help(real_key("control.angle_aiding_crossover_hz",
                                 c.control.angle_aiding_crossover_hz, 0.001, 1.0),
                        "Crossover of the angle aiding, Hz: below it the accelerometer sets the "
                        "angle, above it the gyro (vibration rejected)."));
  // [design]: minimum stability margins and the timing they are computed with.
  k.push_back(with_help(real_key("design.min_gain_margin", c.design.min_gain_margin, 0.0, 100.0),
                        "Smallest accepted gain margin (a factor; 2 = 6 dB); 0 turns it off. "
                        "Enforced by axisbench design and tune's pre-check; by run and simulate "
                        "only with design.enforce_margins."));
  k.push_back(
      with_help(real_key("design.min_phase_margin_deg", c.design.min_phase_margin_deg, 0.0, 90.0),
                "Smallest accepted phase margin, degrees; 0 turns it off. Enforced as "
                "design.min_gain_margin is."));
  k.push_back(with_help(bool_key("design.enforce_margins", c.design.enforce_margins),
                        "true: every command refuses a config whose controller is below "
                        "design.min_*; false: run and simulate only warn."));
  k.push_back(with_help(real_key("design.command_delay_s", c.design.command_delay_s, 0.0, 0.1),
                        "Latency from the control tick to the actuator (plus the IMU sample's "
                        "age) that the margins assume, s."));
  // [pid]: the PX4-style cascade baseline.
  k.push_back(real_key("pid.angle_p", c.pid.angle_p, 0.0, 100.0));
  k.push_back(real_key("pid.rate_p", c.pid.rate_p, 0.0, 20.0));
  k.push_back(real_key("pid.rate_i", c.pid.rate_i, 0.0, 100.0));
  k.push_back(real_key("pid.rate_d", c.pid.rate_d, 0.0, 2.0));
  k.push_back(real_key("pid.integrator_limit_nm", c.pid.integrator_limit_nm, 0.0, 20.0));
  k.push_back(real_key("pid.d_cutoff_hz", c.pid.d_cutoff_hz, 0.1, 500.0));
  // [ladrc]: the linear ADRC baseline.
  k.push_back(real_key("ladrc.controller_bandwidth", c.ladrc.controller_bandwidth, 0.1, 200.0));
  k.push_back(real_key("ladrc.observer_bandwidth", c.ladrc.observer_bandwidth, 0.1, 2000.0));
  k.push_back(with_help(real_key("ladrc.actuator_speedup", c.ladrc.actuator_speedup, 0.0, 50.0),
                        "0: the ESO takes the command as the torque (Herbst's LADRC); > 0: it "
                        "models the actuator lag (control.actuator_pole) and drives the modelled "
                        "torque with a pole this many times faster."));
  // [mixer] and [esc]: torque to motor commands (shared by the bench and the emulated ESCs).
  k.push_back(choice_key("mixer.geometry", c.mixer.geometry, {"plus", "x"}));
  k.push_back(real_key("mixer.inter_axis_m", c.mixer.inter_axis_m, 0.05, 5.0));
  k.push_back(real_key("mixer.base_thrust_n", c.mixer.base_thrust_n, 0.0, 200.0));
  k.push_back(real_key("esc.max_thrust_n", c.esc.max_thrust_n, 0.1, 200.0));
  k.push_back(real_key("esc.quadratic_fraction", c.esc.quadratic_fraction, 0.0, 1.0));
  k.push_back(integer_key("esc.command_bits", c.esc.command_bits, 4, 13));
  k.push_back(with_help(
      bool_or_bool_array_key("esc.telemetry", c.esc.telemetry, devices::kMaxMotors),
      "Whether each ESC sends esc.Status (one value: every ESC). Pre-arm and the armed monitors "
      "want Status from an ESC with telemetry; an ESC without it is live by its NodeStatus "
      "(AP_Periph sends Status only with ESC telemetry)."));
  // [rig]: the emulated rig's physics (the truth the controller's model is compared with).
  k.push_back(real_key("rig.inertia", c.rig.inertia, 1e-3, 10.0));
  k.push_back(real_key("rig.actuator_pole", c.rig.actuator_pole, 0.5, 500.0));
  k.push_back(real_key("rig.mass_kg", c.rig.mass_kg, 0.01, 100.0));
  k.push_back(real_key("rig.cog_offset_m", c.rig.cog_offset_m, -0.5, 0.5));
  k.push_back(real_key("rig.viscous_friction", c.rig.viscous_friction, 0.0, 10.0));
  k.push_back(real_key("rig.coulomb_friction_nm", c.rig.coulomb_friction_nm, 0.0, 10.0));
  k.push_back(real_key("rig.imbalance_nm", c.rig.imbalance_nm, -20.0, 20.0));
  k.push_back(real_key("rig.stop_angle_rad", c.rig.stop_angle_rad, 0.05, 3.1));
  k.push_back(real_key("rig.plant_step_s", c.rig.plant_step_s, 1e-5, 0.01));
  k.push_back(real_key("rig.initial_angle_rad", c.rig.initial_angle_rad, -3.1, 3.1));
  k.push_back(real_key("rig.lock_release_fraction", c.rig.lock_release_fraction, 0.0, 1.0));
  // [imu]
  k.push_back(real_key("imu.rate_hz", c.imu.rate_hz, 10.0, 4000.0));
  k.push_back(choice_key("imu.axis", c.imu.axis, {"x", "-x", "y", "-y"}));
  k.push_back(real_key("imu.gyro_noise_density", c.imu.gyro_noise_density, 0.0, 0.1));
  k.push_back(real_key("imu.gyro_bias_rad_s", c.imu.gyro_bias_rad_s, -1.0, 1.0));
  k.push_back(real_key("imu.gyro_bias_walk", c.imu.gyro_bias_walk, 0.0, 0.01));
  k.push_back(real_key("imu.accel_noise_density", c.imu.accel_noise_density, 0.0, 1.0));
  k.push_back(real_key("imu.lever_arm_m", c.imu.lever_arm_m, -1.0, 1.0));
  k.push_back(real_key("imu.vibration_mps2", c.imu.vibration_mps2, 0.0, 50.0));
  k.push_back(real_key("imu.vibration_hz", c.imu.vibration_hz, 0.0, 2000.0));
  // [can]: the rig's DroneCAN bus.
  k.push_back(integer_key("can.bench_node_id", c.can.bench_node_id, 1, 127));
  k.push_back(integer_key("can.imu_node_id", c.can.imu_node_id, 1, 127));
  k.push_back(with_help(
      integer_array_key("can.esc_node_ids", c.can.esc_node_ids, 1, 127, 4),
      "Node ID of each motor's ESC; an ID may repeat (one board carrying several ESC indices, "
      "as an AP_Periph ESC node)."));
  k.push_back(integer_array_key("can.esc_indices", c.can.esc_indices, 0, 19, 4));
  k.push_back(integer_key("can.id_raw_command", c.can.id_raw_command, 0, 65535));
  k.push_back(integer_key("can.id_esc_status", c.can.id_esc_status, 0, 65535));
  k.push_back(integer_key("can.id_raw_imu", c.can.id_raw_imu, 0, 65535));
  k.push_back(integer_key("can.id_node_status", c.can.id_node_status, 0, 65535));
  k.push_back(integer_key("can.priority_raw_command", c.can.priority_raw_command, 0, 31));
  k.push_back(integer_key("can.priority_raw_imu", c.can.priority_raw_imu, 0, 31));
  k.push_back(integer_key("can.priority_esc_status", c.can.priority_esc_status, 0, 31));
  k.push_back(integer_key("can.priority_node_status", c.can.priority_node_status, 0, 31));
  k.push_back(
      with_help(integer_key("can.priority_arming", c.can.priority_arming, 0, 31),
                "Priority of the bench's ArmingStatus (1100) and SafetyState (20000) messages."));
  k.push_back(real_key("can.esc_status_hz", c.can.esc_status_hz, 1.0, 1000.0));
  k.push_back(real_key("can.node_status_hz", c.can.node_status_hz, 0.1, 100.0));
  k.push_back(with_help(
      real_key("can.arming_state_hz", c.can.arming_state_hz, 0.5, 50.0),
      "How often the bench repeats ArmingStatus and SafetyState (also sent on every change): "
      "FULLY_ARMED / SAFETY_OFF from spool-up to the end of spool-down of an armed session, "
      "DISARMED / SAFETY_ON otherwise. ESC firmware (AM32, AP_Periph) holds zero without them."));
  k.push_back(with_help(
      real_key("can.esc_command_timeout_s", c.can.esc_command_timeout_s, 0.005, 5.0),
      "The ESC firmware's own command watchdog (AP_Periph ESC_CMD_TIMO): an ESC that hears no "
      "RawCommand for this long stops its motor; the emulated ESCs apply it. Not the bench's "
      "monitor: that is safety.esc_silence_timeout_s."));
  k.push_back(real_key("can.tx_retry_budget_s", c.can.tx_retry_budget_s, 0.0, 0.01));
  k.push_back(with_help(
      integer_key("can.bitrate", c.can.bitrate, kCanBitrateMin, kCanBitrateMax),
      "The bus's bitrate, bit/s (classic CAN). Before a session on --can the interface's bit "
      "timing (rtnetlink) must match it, or the session is refused with the `ip link` command "
      "that sets it; vcan has none and is accepted as virtual."));
  k.push_back(with_help(bool_key("can.allocator", c.can.allocator),
                        "Run the dynamic node-ID allocator (DroneCAN's centralized allocator, "
                        "as pydronecan's): nodes with CAN_NODE 0 (AP_Periph's and AM32's "
                        "default) get their ID from the bench."));
  k.push_back(with_help(text_key("can.allocation_table", c.can.allocation_table),
                        "The allocator's table file ([[node]] unique_id, node_id), so a node "
                        "gets the same ID every time; \"\" keeps it in memory only. Read at "
                        "start, written after a session that changed it."));
  k.push_back(with_help(unique_id_key("can.imu_unique_id", c.can.imu_unique_id),
                        "Binds the IMU role to a node by its unique ID: the allocator grants "
                        "can.imu_node_id to it. \"\": bound by node ID only."));
  k.push_back(with_help(
      unique_id_array_key("can.esc_unique_ids", c.can.esc_unique_ids, devices::kMaxMotors),
      "Binds each ESC role to a node by unique ID (one per ESC, \"\" entries allowed; empty: "
      "none): the allocator grants that ESC's can.esc_node_ids entry to it."));
  // [emulator]: the emulated rig's nodes (built-in target and plant-emulator).
  k.push_back(with_help(
      choice_key("emulator.profile", c.emulator.profile, {"static", "ap_periph", "am32"}),
      "How the emulated rig's nodes behave (docs/emulator.md): 'static' the configured node IDs "
      "and ESCs that spin on any RawCommand; 'ap_periph' ArduPilot AP_Periph firmware (an IMU "
      "board and one ESC board for every motor, node IDs by allocation, outputs off until "
      "SafetyState SAFETY_OFF); 'am32' AM32 firmware (one ESC node per motor, by allocation, "
      "driven only while ArmingStatus says FULLY_ARMED and after 1 s of zero input)."));
  k.push_back(with_help(bool_key("emulator.esc_telemetry", c.emulator.esc_telemetry),
                        "ap_periph: the ESC board has ESC telemetry and sends esc.Status (at its "
                        "ESC_TELEM_RATE, while commanded); false: it sends none. AM32 always "
                        "sends it (TELEM_RATE)."));
  k.push_back(with_help(text_key("emulator.state_file", c.emulator.state_file),
                        "The built-in emulator's saved node parameters (what ExecuteOpcode save "
                        "or an AP_Periph set stored), kept in this file across sessions and "
                        "commands, as plant-emulator --state FILE; \"\": in memory only."));
  // [session]
  k.push_back(real_key("session.calibration_s", c.session.calibration_s, 0.2, 60.0));
  k.push_back(real_key("session.spool_up_s", c.session.spool_up_s, 0.0, 30.0));
  k.push_back(real_key("session.spool_down_s", c.session.spool_down_s, 0.0, 30.0));
  k.push_back(integer_key("session.seed", c.session.seed, 0, std::int64_t{1} << 53));
  k.push_back(text_key("session.calibration_file", c.session.calibration_file));
  k.push_back(real_key("session.zero_hold_s", c.session.zero_hold_s, 0.05, 10.0));
  k.push_back(with_help(real_key("session.status_line_hz", c.session.status_line_hz, 0.1, 50.0),
                        "How often the live status line on the console is redrawn (a terminal; "
                        "a pipe gets one line a second). No bus message: the ESC Status and "
                        "NodeStatus rates are can.esc_status_hz and can.node_status_hz."));
  k.push_back(with_help(
      real_key("session.wake_ahead_s", c.session.wake_ahead_s, 0.0, 0.005),
      "Real clock only: the loop asks to be woken this long before each step's deadline and "
      "spins on the clock to it, so the kernel's wake-up latency is paid before the deadline "
      "(the step then starts on time unless the wake-up was later than this), at the price of "
      "up to this much of the loop's CPU every step. At most half of control.step_s; 0: sleep "
      "to the deadline (cyclictest's way). docs/performance.md has the figures."));
  // [identify]
  k.push_back(text_key("identify.excitation", c.identify.excitation));
  k.push_back(real_key("identify.duration_s", c.identify.duration_s, 2.0, 3600.0));
  k.push_back(real_key("identify.settle_s", c.identify.settle_s, 0.0, 60.0));
  k.push_back(
      real_key("identify.max_amplitude_fraction", c.identify.max_amplitude_fraction, 0.01, 1.0));
  k.push_back(choice_key("identify.pendulum", c.identify_pendulum_text, {"no", "yes"}));
  k.push_back(text_key("identify.manoeuvre", c.identify.manoeuvre));
  // [safety]: pre-arm checks and the monitors while armed.
  k.push_back(real_key("safety.checks_timeout_s", c.safety.checks_timeout_s, 0.1, 60.0));
  k.push_back(real_key("safety.imu_min_rate_fraction", c.safety.imu_min_rate_fraction, 0.1, 1.0));
  k.push_back(
      real_key("safety.still_rate_limit_rad_s", c.safety.still_rate_limit_rad_s, 1e-4, 1.0));
  k.push_back(with_help(
      real_key("safety.gyro_bias_limit_rad_s", c.safety.gyro_bias_limit_rad_s, 1e-3, 10.0),
      "Calibration refuses a gyro bias beyond this (a turning rig or a broken sensor): 0.35 "
      "rad/s is the widest zero-rate offset of common MEMS gyros (MPU-6000, +-20 deg/s)."));
  k.push_back(with_help(
      real_key("safety.imu_silence_timeout_s", c.safety.imu_silence_timeout_s, 0.002, 5.0),
      "The bench's IMU-silence monitor: armed, the session aborts when no RawIMU has arrived "
      "for this long."));
  k.push_back(integer_key("safety.imu_stuck_samples", c.safety.imu_stuck_samples, 2, 100000));
  k.push_back(with_help(
      real_key("safety.esc_silence_timeout_s", c.safety.esc_silence_timeout_s, 0.005, 5.0),
      "The bench's ESC-silence monitor: armed, the session aborts when an ESC has sent no "
      "Status for this long. Not the ESC's own watchdog: that is can.esc_command_timeout_s."));
  k.push_back(with_help(
      real_key("safety.node_silence_timeout_s", c.safety.node_silence_timeout_s, 1.1, 10.0),
      "Pre-arm and armed: an ESC without telemetry (esc.telemetry false) is live while its "
      "NodeStatus is younger than this (DSDL's offline timeout: 3 s)."));
  k.push_back(with_help(
      real_key("safety.esc_spin_min_throttle", c.safety.esc_spin_min_throttle, 0.01, 1.0),
      "The ESC-refuses-to-spin monitor: armed, an ESC with telemetry commanded at least this "
      "throttle fraction but reporting at most safety.esc_spin_min_rpm for "
      "safety.esc_spin_timeout_s aborts."));
  k.push_back(with_help(
      real_key("safety.esc_spin_timeout_s", c.safety.esc_spin_timeout_s, 0.05, 10.0),
      "How long an ESC may report no speed while commanded (see safety.esc_spin_min_throttle), "
      "s."));
  k.push_back(with_help(
      real_key("safety.esc_spin_min_rpm", c.safety.esc_spin_min_rpm, 0.0, 5000.0),
      "The ESC-refuses-to-spin monitor's floor: an ESC reporting |rpm| at or below this is not "
      "spinning (telemetry noise, a creeping rotor); 0: only exactly 0 rpm."));
  k.push_back(real_key("safety.tilt_limit_rad", c.safety.tilt_limit_rad, 0.01, 1.5));
  k.push_back(
      real_key("safety.tracking_error_limit_rad", c.safety.tracking_error_limit_rad, 0.001, 1.5));
  k.push_back(real_key("safety.overrun_late_us", c.safety.overrun_late_us, 0.0, 1e6));
  k.push_back(with_help(
      real_key("safety.drift_time_constant_s", c.safety.drift_time_constant_s, 0.1, 600.0),
      "Drift watch: time constant of the low-pass filter on (estimate - accelerometer angle) in "
      "closed loop, s."));
  k.push_back(with_help(
      real_key("safety.drift_limit_rad", c.safety.drift_limit_rad, 0.0, 1.5),
      "Drift watch: the session aborts when the filtered |estimate - accelerometer angle| "
      "exceeds this (a warning in the log and on the status line at half); 0 turns it off. The "
      "estimate integrates the gyro alone (paper eq. 14): a residual gyro bias drifts it."));
  k.push_back(with_help(
      real_key("safety.overrun_budget_s", c.safety.overrun_budget_s, 0.001, 100.0),
      "Armed, the session aborts when loop overruns in a row last longer than this (counted in "
      "steps: more than round(budget / control.step_s), at least 1). Replaces "
      "safety.max_consecutive_overruns (steps)."));
  k.push_back(
      with_help(real_key("safety.tx_failure_budget_s", c.safety.tx_failure_budget_s, 0.001, 60.0),
                "Armed, the session aborts when RawCommand fails to go out for this long in a row "
                "(round(budget / control.step_s) steps, at least 1). Replaces "
                "safety.max_consecutive_tx_failures (steps)."));
  return k;
}

namespace {

std::string section_keys(const std::vector<ConfigKey>& keys, const std::string& section) {
  std::string list;
  for (const auto& key : keys) {
    if (key.name.rfind(section + ".", 0) == 0) list += (list.empty() ? "" : ", ") + key.name;
  }
  return list;
}

[[noreturn]] void unknown_key(const std::vector<ConfigKey>& keys, const std::string& name) {
  const auto dot = name.find('.');
  const std::string section = dot == std::string::npos ? name : name.substr(0, dot);
  const std::string known = section_keys(keys, section);
  if (known.empty()) {
    std::string sections;
    for (const char* s : {"control", "design", "pid", "ladrc", "mixer", "esc", "rig", "imu", "can",
                          "emulator", "session", "identify", "safety"}) {
      sections += (sections.empty() ? "" : ", ") + std::string(s);
    }
    throw ConfigError(name, fmt::format("unknown config key '{}': no section [{}] (sections: {})",
                                        name, section, sections));
  }
  throw ConfigError(name,
                    fmt::format("unknown config key '{}'; keys in [{}]: {}", name, section, known));
}

}  // namespace

ConfigKey& find_key(std::vector<ConfigKey>& keys, const std::string& name) {
  for (auto& key : keys) {
    if (key.name == name) return key;
  }
  unknown_key(keys, name);
}

// The key's current name: `name` itself, or the new name of an old one.
std::string current_name(const std::string& name) {
  for (const auto& renamed : renamed_config_keys()) {
    if (name == renamed.old_name) return renamed.new_name;
  }
  return name;
}

}  // namespace detail

using detail::config_keys;

const std::vector<RenamedKey>& renamed_config_keys() {
  static const std::vector<RenamedKey> kRenamed{
      {"can.esc_timeout_s", "can.esc_command_timeout_s"},
      {"safety.esc_timeout_s", "safety.esc_silence_timeout_s"},
      {"safety.imu_timeout_s", "safety.imu_silence_timeout_s"},
      {"session.status_hz", "session.status_line_hz"},
  };
  return kRenamed;
}

std::string config_reference() {
  Config defaults;
  std::string out;
  for (const auto& key : config_keys(defaults)) {
    out += fmt::format("  {:<28} {}  (default {})\n", key.name, key.allowed, key.toml_value());
    std::string help = key.help;
    for (const auto& renamed : renamed_config_keys()) {
      if (key.name == renamed.new_name) {
        help += fmt::format("{}Old name: {} (still read, with a warning).", help.empty() ? "" : " ",
                            renamed.old_name);
      }
    }
    if (!help.empty()) out += "      " + help + "\n";
  }
  return out;
}

std::optional<KeyRange> config_key_range(const std::string& name) {
  Config defaults;
  for (const auto& key : config_keys(defaults)) {
    if (key.name == name) {
      if (std::isnan(key.lo)) return std::nullopt;
      return KeyRange{key.lo, key.hi};
    }
  }
  return std::nullopt;
}

std::vector<std::string> config_key_names() {
  Config defaults;
  std::vector<std::string> names;
  for (const auto& key : config_keys(defaults)) names.push_back(key.name);
  return names;
}

}  // namespace axisbench::bench
