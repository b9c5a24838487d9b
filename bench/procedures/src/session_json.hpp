#pragma once
// session.json of a `run` or `calibrate` session, built here alone from typed parts: what the
// session was asked and set up with (written as it starts, so that a killed session still
// leaves a parseable file), then how it ended, its figures and its counters (the final write).
// logs/README.md documents every key.

#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>

#include "axisbench/config/config.hpp"
#include "axisbench/procedures/session_runner.hpp"
#include "axisbench/session/bench_session.hpp"

namespace axisbench::bench {

class RealLoopClock;
class RigConnection;

/// Now in UTC, ISO 8601 to the second ("2026-12-24T17:37:24Z"): session.json's start and end,
/// the calibration file's "written_at".
std::string utc_now();

/// "completed", "aborted" or "refused": session.json's "outcome" and the console summary's.
std::string_view outcome_name(SessionOutcome outcome);

/// What the session was asked to do.
struct SessionAsked {
  std::string kind;  ///< run, calibrate, or the caller's (RunOptions::kind)
  std::string profile;
  double duration_s = 0.0;
  std::vector<std::string> faults;
  bool armed = false;
  bool virtual_clock = false;
};

/// The time the session took: on the wall clock, and in the steps it ran.
struct SessionTiming {
  double wall_s = 0.0;       ///< wall time of the session's run; 0 when it was refused
  double simulated_s = 0.0;  ///< the steps run times the control step
  /// The real clock, for what its wake-ahead spun; null on the virtual clock.
  const RealLoopClock* real_clock = nullptr;
  /// Session time per wall time (0 when no wall time passed).
  double real_time_factor() const { return wall_s > 0.0 ? simulated_s / wall_s : 0.0; }
};

class SessionJson final : public SessionStartObserver {
 public:
  /// The start-of-session content: end state "running", no abort reason yet.
  SessionJson(const SessionAsked& asked, const Config& config, const RigConnection& rig,
              const std::optional<Calibration>& calibration);
  /// Every thread of the process as the kernel schedules it, once all are running
  /// (SessionPlan::on_started).
  void rig_started() override;
  /// The controller's design (gains, eigenvalues), once the session has built it.
  void set_controller(const control::AxisController& controller);
  /// The end: outcome, the calibration measured, metrics, timing, every counter, the bus's
  /// nodes; "counters"."live" when a watcher (the live view) is given.
  void set_end(const SessionResult& result, const Recorder& recorder, const BenchSession& session,
               const RigConnection& rig, const SessionTiming& timing,
               const SessionWatcher* watcher);
  const nlohmann::json& json() const { return j_; }

 private:
  nlohmann::json j_;
  bool virtual_clock_ = false;
};

}  // namespace axisbench::bench
