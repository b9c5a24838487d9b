#include "axisbench/procedures/simulation.hpp"

#include <stdexcept>

#include "axisbench/control/controller_factory.hpp"
#include "axisbench/session/bench_session.hpp"
#include "axisbench/session/loop_clock.hpp"
#include "axisbench/session/rig_connection.hpp"

namespace axisbench::bench {
namespace {

// What a request asks beyond a plain session, as the session's director: the profile delayed
// (tune's trial starts at the loop's closing) and a torque added to the command (identify's
// excitation). Its controller is designed from the same config as the session's own.
class RequestDirector final : public SessionDirector {
 public:
  RequestDirector(const SimulationRequest& request, Profile profile)
      : request_(request),
        profile_(std::move(profile)),
        controller_(control::make_controller(controller_spec(request.config))) {}
  void engaged(double) override {}
  control::AxisController& controller(double) override { return *controller_; }
  double target(double t_s) override { return profile_.at(t_s); }
  double command_offset(double t_s) override {
    return request_.command_offset ? request_.command_offset(t_s) : 0.0;
  }
  bool observe(const SessionRow&, bool) override { return false; }

 private:
  const SimulationRequest& request_;
  Profile profile_;
  std::unique_ptr<control::AxisController> controller_;
};

// Hands every row on and keeps the metrics of the closed loop.
class MeasuringSink final : public RowSink {
 public:
  explicit MeasuringSink(RowSink& next) : next_(next) {}
  void on_row(const SessionRow& row) override {
    metrics.add(row, true);
    next_.on_row(row);
  }
  SessionMetrics metrics;

 private:
  RowSink& next_;
};

}  // namespace

SimulationSummary simulate_in_memory(const SimulationRequest& request, RowSink& sink) {
  const Config& config = request.config;
  validate(config);
  const Profile profile =
      Profile::parse(request.profile_spec, request.duration_s).delayed(request.profile_delay_s);
  std::vector<emulator::FaultSpec> faults;
  for (const auto& text : request.faults) faults.push_back(emulator::parse_fault(text));

  VirtualLoopClock clock;
  const auto rig = make_builtin_rig(config, faults, clock);
  MeasuringSink measuring(sink);
  std::unique_ptr<RequestDirector> director;
  if (request.profile_delay_s != 0.0 || request.command_offset) {
    director = std::make_unique<RequestDirector>(request, profile);
  }
  SessionPlan plan;
  plan.config = config;
  plan.profile_spec = request.profile_spec;
  plan.duration_s = request.duration_s;
  plan.armed = true;
  plan.director = director.get();
  plan.row_sink = &measuring;
  BenchSession session(plan, clock, *rig, nullptr, nullptr);
  SimulationSummary summary;
  summary.controller = controller_design_json(session.controller());
  session.start();
  while (session.tick()) {
  }
  // The truth before the emulator stops: the gyro bias calibration was to find.
  summary.gyro_bias_true_rad_s = rig->truth().gyro_bias_rad_s;
  const SessionResult result = session.finish();

  summary.metrics = measuring.metrics;
  summary.end_state = result.end_state;
  summary.outcome = result.outcome;
  summary.reason = result.reason;
  summary.steps = result.counters.steps;
  summary.gyro_bias_estimate_rad_s = result.gyro_bias_rad_s;
  summary.level_angle_rad = result.rest_angle_rad;
  summary.imu_samples = session.imu().counters().samples;
  summary.imu_extrapolated_steps = session.imu().counters().extrapolated_steps;
  summary.rejected_inputs = session.controller().status().rejected_inputs;
  summary.motor_count = devices::Mixer(mixer_params(config)).motor_count();
  return summary;
}

}  // namespace axisbench::bench
