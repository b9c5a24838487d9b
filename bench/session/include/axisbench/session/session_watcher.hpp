#pragma once
// What watches a session from outside its loop (the live view, bench/live/): the interface the
// procedures call and the live view implements, so neither includes the other.

#include <filesystem>

#include <nlohmann/json_fwd.hpp>

#include "axisbench/config/config.hpp"

namespace axisbench::bench {

class RowSink;

/// Watches a session from outside its loop (the live view, bench/live/). Told on the caller's
/// thread before the loop starts and after session.json is final; its row sink is handed every
/// row in the loop thread and must never block or allocate (RowSink, SessionPlan::row_sink).
class SessionWatcher {
 public:
  virtual ~SessionWatcher() = default;
  virtual RowSink& row_sink() = 0;
  /// The folder exists and session.json holds its start-of-session content.
  virtual void session_started(const std::filesystem::path& dir, const Config& config) = 0;
  /// Its counters for session.json's "counters"."live", taken just before the final write.
  virtual nlohmann::json counters_json() const = 0;
  /// session.json is final (or kept its start content when it could not be written).
  virtual void session_finished() = 0;
  /// `tune`, on the caller's thread before the session: the trials to run, in order, as JSON
  /// [{"name", "control"}] (the candidate's [control] table: controller and gains).
  virtual void trials_planned(const nlohmann::json& /*trials*/) {}
  /// `tune`, in the loop thread (wait-free, no allocation): trial `index` (0-based, of the
  /// planned ones) starts at session time `t_s`; -1: a hold on the last good gains.
  virtual void trial_running(int /*index*/, double /*t_s*/) noexcept {}
};

}  // namespace axisbench::bench
