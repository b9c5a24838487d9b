#include "session_json.hpp"

#include <ctime>

#include "axisbench/platform/threads.hpp"
#include "axisbench/procedures/simulation.hpp"
#include "axisbench/record/recorder.hpp"
#include "axisbench/record/session_files.hpp"
#include "axisbench/session/loop_clock.hpp"
#include "axisbench/session/node_report.hpp"
#include "axisbench/session/rig_connection.hpp"

namespace axisbench::bench {
namespace {

nlohmann::json null_if_empty(const std::string& text, const nlohmann::json& value) {
  return text.empty() ? nlohmann::json(nullptr) : value;
}

// How the session ended, and why when it did not complete.
nlohmann::json outcome_json(const SessionResult& result) {
  return {{"end_state", std::string(state_name(result.end_state))},
          {"outcome", std::string(outcome_name(result.outcome))},
          {"abort_reason", null_if_empty(result.reason, result.reason)},
          {"abort_time_s", null_if_empty(result.reason, result.reason_t_s)},
          {"operator_stop", result.operator_stop},
          {"stop_signal", null_if_empty(result.stop_signal, result.stop_signal)}};
}

// The recorder's step timing, the clock at session time 0 and what the wake-ahead cost: the
// share of the session's wall time the loop spun.
nlohmann::json timing_json(const Recorder& recorder, const SessionResult& result,
                           const SessionTiming& timing) {
  nlohmann::json j = recorder.timing_json();
  j["clock_start_us"] = result.clock_start_us;
  if (const RealLoopClock* clock = timing.real_clock) {
    j["wake_ahead_us"] = clock->wake_ahead_us();
    j["spun_us"] = clock->spun_us();
    j["spin_fraction"] =
        timing.wall_s > 0.0 ? static_cast<double>(clock->spun_us()) * 1e-6 / timing.wall_s : 0.0;
  }
  return j;
}

// The loop's and the recorder's counters.
nlohmann::json loop_counters_json(const SessionCounters& loop, const RecorderCounters& rc) {
  return {{"steps", loop.steps},
          {"rows_written", rc.rows_written},
          {"rows_not_written", rc.rows_not_written},
          {"frames_not_written", rc.frames_not_written},
          {"rows_dropped", rc.rows_dropped + loop.rows_not_queued},
          {"frames_logged", rc.frames_written},
          {"frames_dropped_by_recorder", rc.frames_dropped},
          {"events_dropped", rc.events_dropped},
          {"overruns", loop.overruns},
          {"skipped_steps", loop.skipped_steps},
          {"max_lateness_us", loop.max_lateness_us},
          {"max_compute_us", loop.max_compute_us},
          {"command_tx_failures", loop.command_tx_failures}};
}

// The bench node's messages by kind.
nlohmann::json node_counters_json(const rigbus::BenchNodeCounters& nc) {
  return {{"raw_imu", nc.raw_imu},
          {"esc_status", nc.esc_status},
          {"node_status", nc.node_status},
          {"decode_errors", nc.decode_errors},
          {"unexpected_esc_index", nc.unexpected_esc_index},
          {"commands_sent", nc.commands_sent}};
}

// The IMU link's samples: taken, bridged, dropped, and how their stamps jittered.
nlohmann::json imu_counters_json(const devices::ImuLinkCounters& c) {
  const double jitter_mean_s =
      c.timestamped_samples > 0
          ? c.timestamp_jitter_sum_s / static_cast<double>(c.timestamped_samples)
          : 0.0;
  return {{"imu_samples", c.samples},
          {"imu_extrapolated_steps", c.extrapolated_steps},
          {"imu_non_finite", c.non_finite},
          {"imu_out_of_order", c.out_of_order},
          {"imu_late_samples", c.late_samples},
          {"imu_lost_samples", c.lost_samples},
          {"imu_written_off_s", c.written_off_s},
          {"imu_timestamped_samples", c.timestamped_samples},
          {"imu_timestamp_jitter_max_s", c.timestamp_jitter_max_s},
          {"imu_timestamp_jitter_mean_s", jitter_mean_s},
          {"imu_clock_resyncs", c.clock_resyncs}};
}

// The transport's frames and the CAN controller's error state.
nlohmann::json bus_counters_json(const transport::Transport& bus) {
  const auto& c = bus.counters();
  return {{"tx_frames", c.tx_frames},
          {"tx_queue_full", c.tx_queue_full},
          {"tx_retries", c.tx_retries},
          {"tx_bus_off", c.tx_bus_off},
          {"tx_errors", c.tx_errors},
          {"rx_frames", c.rx_frames},
          {"rx_dropped", c.rx_dropped},
          {"rx_errors", c.rx_errors},
          {"error_frames", c.error_frames},
          {"bus_off_events", c.bus_off_events},
          {"error_passive_events", c.error_passive_events},
          {"restarts", c.restarts},
          {"state", std::string(transport::to_string(bus.bus_state()))}};
}

// session.json's "counters": one flat object of the loop's, the recorder's, the node's and the
// IMU link's, with the reassembler's ("rx"), the bus's and the emulator's beside them.
nlohmann::json counters_json(const SessionResult& result, const Recorder& recorder,
                             const BenchSession& session, const RigConnection& rig) {
  const auto& node = session.node();
  nlohmann::json j = loop_counters_json(result.counters, recorder.counters());
  j.update(node_counters_json(node.counters()));
  j.update(imu_counters_json(session.imu().counters()));
  nlohmann::json rx = nlohmann::json::object();
  for (const auto& [name, value] : node.rx_counters().named()) rx[std::string(name)] = value;
  j["rx"] = rx;
  j["bus"] = bus_counters_json(node.bus());
  j["emulator"] = rig.counters_json();
  return j;
}

}  // namespace

std::string utc_now() {
  const std::time_t now = std::time(nullptr);
  std::tm utc{};
  gmtime_r(&now, &utc);
  char text[32];
  std::strftime(text, sizeof text, "%Y-%m-%dT%H:%M:%SZ", &utc);
  return text;
}

std::string_view outcome_name(SessionOutcome outcome) {
  switch (outcome) {
    case SessionOutcome::kCompleted:
      return "completed";
    case SessionOutcome::kAborted:
      return "aborted";
    case SessionOutcome::kRefused:
      return "refused";
  }
  return "?";
}

SessionJson::SessionJson(const SessionAsked& asked, const Config& config, const RigConnection& rig,
                         const std::optional<Calibration>& calibration)
    : virtual_clock_(asked.virtual_clock) {
  j_["kind"] = asked.kind;
  j_["software_version"] = software_version();
  j_["started_at"] = utc_now();
  j_["rig"] = rig.description();
  if (const transport::CanLinkVerdict* link = rig.interface_check())
    j_["can_interface"] = {{"summary", link->summary}, {"warnings", link->warnings}};
  j_["armed"] = asked.armed;
  j_["profile"] = asked.profile;
  j_["duration_s"] = asked.duration_s;
  j_["faults"] = asked.faults;
  j_["seed"] = config.session.seed;
  j_["virtual_clock"] = asked.virtual_clock;
  j_["config"] = config_to_json(config);
  // The keys whose values above were derived (the other form of each eigenvalue set), not given.
  j_["config_derived"] = derived_config_keys(config);
  j_["end_state"] = "running";
  j_["abort_reason"] = nullptr;
  j_["calibration_file"] = {{"path", config.session.calibration_file},
                            {"loaded", calibration.has_value()},
                            {"accel_level_rad", calibration ? calibration->accel_level_rad : 0.0}};
}

void SessionJson::rig_started() { j_["threads"] = threads_json(current_tid()); }

void SessionJson::set_controller(const control::AxisController& controller) {
  j_["controller"] = controller_design_json(controller);
}

void SessionJson::set_end(const SessionResult& result, const Recorder& recorder,
                          const BenchSession& session, const RigConnection& rig,
                          const SessionTiming& timing, const SessionWatcher* watcher) {
  j_.update(outcome_json(result));
  j_["finished_at"] = utc_now();
  j_["calibration"] = {{"gyro_bias_estimate_rad_s", result.gyro_bias_rad_s},
                       {"rest_angle_rad", result.rest_angle_rad},
                       {"raw_accel_level_rad", result.raw_level_rad}};
  j_["metrics"] = recorder.metrics().to_json();
  j_["drift_watch"] = recorder.metrics().drift_json();
  j_["timing"] = timing_json(recorder, result, timing);
  if (virtual_clock_) j_["real_time_factor"] = timing.real_time_factor();
  j_["counters"] = counters_json(result, recorder, session, rig);
  if (watcher != nullptr) j_["counters"]["live"] = watcher->counters_json();
  j_["dronecan"] = dronecan_json(session.node());
}

}  // namespace axisbench::bench
