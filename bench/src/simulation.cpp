#include "axisbench/bench/simulation.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "axisbench/devices/imu_link.hpp"
#include "axisbench/devices/mixer.hpp"
#include "axisbench/emulator/emulated_rig.hpp"

namespace axisbench::bench {
namespace {

std::uint64_t steps_for(double seconds, double step_s) {
  return static_cast<std::uint64_t>(std::llround(seconds / step_s));
}

}  // namespace

SimulationSummary run_simulation(const SimulationRequest& request, RowSink& sink) {
  const Config& cfg = request.config;
  validate(cfg);
  const Profile profile =
      Profile::parse(request.profile_spec, request.duration_s).delayed(request.profile_delay_s);
  std::vector<emulator::FaultSpec> faults;
  for (const auto& text : request.faults) faults.push_back(emulator::parse_fault(text));

  emulator::RigParams rig_p = rig_params(cfg);
  const emulator::PlantFaults plant_faults = emulator::apply_faults(faults, rig_p);
  if (plant_faults.has_bus_faults) {
    throw std::invalid_argument(
        "bus faults (" + std::string(emulator::bus_fault_names()) +
        ") act on the emulated rig's CAN nodes; simulate has no bus: use `axisbench run` with "
        "the built-in emulator");
  }
  const auto seed = static_cast<std::uint64_t>(cfg.session.seed);
  emulator::EmulatedRig rig(rig_p, imu_params(cfg), seed, plant_faults.gyro_noise_factor);
  const devices::Mixer mixer(mixer_params(cfg));
  devices::ImuLink imu(imu_mapping(cfg), 1.0 / cfg.imu.rate_hz);
  auto controller = control::make_controller(cfg.control.controller, controller_params(cfg));

  const double step_s = cfg.control.step_s;
  const auto step_us = static_cast<std::uint64_t>(std::llround(step_s * 1e6));
  const std::uint64_t calibration_end =
      std::max<std::uint64_t>(steps_for(cfg.session.calibration_s, step_s), 2);
  const std::uint64_t spool_up_end = calibration_end + steps_for(cfg.session.spool_up_s, step_s);
  const std::uint64_t closed_loop_end =
      std::max(steps_for(request.duration_s, step_s), spool_up_end);
  const std::uint64_t spool_down_steps = steps_for(cfg.session.spool_down_s, step_s);
  const std::uint64_t last_step = closed_loop_end + spool_down_steps;

  SimulationSummary summary;
  summary.motor_count = mixer.motor_count();
  summary.controller = controller_design_json(*controller);
  imu.reset(0);

  double bias_sum_rad = 0.0, bias_time_s = 0.0, tilt_sum = 0.0;
  std::uint64_t tilt_count = 0;
  double bias = 0.0, level = 0.0, applied_torque = 0.0;
  devices::MixerOutput out = mixer.zero();

  for (std::uint64_t i = 0; i <= last_step; ++i) {
    const std::uint64_t now_us = i * step_us;
    const double t = static_cast<double>(now_us) * 1e-6;
    rig.advance_to(now_us, [&](const devices::ImuSample& sample) { imu.push(sample); });
    const devices::ImuStepMeasurement m = imu.take_step(now_us, step_s, bias);

    SessionRow row;
    row.t_s = t;
    row.step = i;
    row.target_rad = profile.at(t);
    row.meas_angle_rad = m.accel_tilt_rad;
    row.gyro_rate_rad_s = m.rate_rad_s;
    row.imu_age_us = m.age_s * 1e6;
    row.imu_covered_us = m.covered_s * 1e6;

    if (i < calibration_end) {
      row.state = SessionState::calibrating;
      rig.set_held(true);
      out = mixer.zero();
      if (m.samples > 0) {  // bias passed in is still zero here
        bias_sum_rad += m.angle_increment_rad;
        bias_time_s += m.covered_s;
        tilt_sum += m.accel_tilt_rad;
        ++tilt_count;
      }
      if (i + 1 == calibration_end) {
        bias = bias_time_s > 0.0 ? bias_sum_rad / bias_time_s : 0.0;
        level = tilt_count ? tilt_sum / static_cast<double>(tilt_count) : 0.0;
        controller->reset(level);
      }
    } else if (i < spool_up_end) {
      row.state = SessionState::spool_up;
      const double fraction = static_cast<double>(i - calibration_end + 1) /
                              static_cast<double>(spool_up_end - calibration_end);
      out = mixer.mix(0.0, fraction);
    } else if (i < closed_loop_end) {
      row.state = SessionState::closed_loop;
      if (i == spool_up_end) {
        rig.set_held(false);
        controller->reset(level);  // bumpless: start from the accelerometer angle
        applied_torque = 0.0;
      }
      const double command =
          controller->step({m.angle_increment_rad, row.target_rad, applied_torque});
      const double offset = request.command_offset ? request.command_offset(t) : 0.0;
      const double limit = cfg.control.torque_limit_nm;
      out = mixer.mix(std::clamp(command + offset, -limit, limit));
      applied_torque = out.applied_torque_nm;
      row.u_applied_nm = applied_torque;
    } else if (i < last_step) {
      row.state = SessionState::spool_down;
      const double fraction =
          static_cast<double>(last_step - i) / static_cast<double>(spool_down_steps);
      out = mixer.mix(0.0, fraction);
    } else {
      row.state = SessionState::disarmed;
      out = mixer.zero();
    }
    rig.command(out.raw);

    const auto& status = controller->status();
    row.ref_angle_rad = status.ref_angle_rad;
    row.est_angle_rad = status.est_angle_rad;
    row.err_est_rad = status.ref_angle_rad - status.est_angle_rad;
    row.err_meas_rad = status.ref_angle_rad - m.accel_tilt_rad;
    if (row.state == SessionState::closed_loop) {
      row.u_ref_nm = status.u_ref_nm;
      row.u_cmd_nm = status.u_cmd_nm;
      row.u_sat = status.saturated;
      row.dist_est_nm = status.dist_est_nm;
    }
    row.esc_cmd = out.raw;
    row.true_angle_rad = rig.state().angle_rad;
    row.true_dist_nm = rig.torques().disturbance_nm;
    summary.metrics.add(row, true);
    sink.on_row(row);
  }

  summary.end_state = SessionState::disarmed;
  summary.steps = last_step + 1;
  summary.gyro_bias_estimate_rad_s = bias;
  summary.gyro_bias_true_rad_s = rig.imu().bias_about_axis();
  summary.level_angle_rad = level;
  summary.imu_samples = imu.counters().samples;
  summary.imu_extrapolated_steps = imu.counters().extrapolated_steps;
  summary.rejected_inputs = controller->status().rejected_inputs;
  return summary;
}

}  // namespace axisbench::bench
