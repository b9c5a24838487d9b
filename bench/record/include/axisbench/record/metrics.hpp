#pragma once
// Session metrics over the closed-loop phase: max and RMS of the estimated, measured and (where
// the plant is emulated) true tracking errors, the command's peak and saturation. Fed row by row.

#include <cstdint>

#include <nlohmann/json_fwd.hpp>

#include "axisbench/record/session_row.hpp"

namespace axisbench::bench {

/// Max |x| and RMS of a stream of values.
struct MaxRms {
  double max_abs = 0.0;
  double sum_sq = 0.0;
  std::uint64_t count = 0;
  void add(double x);
  double rms() const;
};

struct SessionMetrics {
  std::uint64_t closed_loop_steps = 0;
  MaxRms err_est;
  MaxRms err_meas;
  MaxRms err_true;  ///< ref - true angle
  MaxRms est_true;  ///< estimate - true angle (the estimate's drift, where the truth is known)
  MaxRms drift;     ///< the drift watch's filtered (estimate - accelerometer angle)
  /// The drift watch's largest filtered |estimate - accelerometer| and, with the truth, the
  /// largest |estimate - true angle| (session.json "drift_watch"; not in to_json(), whose keys a
  /// report recomputes from session.csv, which has no drift column).
  nlohmann::json drift_json() const;
  MaxRms u_cmd;
  MaxRms u_ref;
  std::uint64_t saturated_steps = 0;
  bool has_truth = false;

  void add(const SessionRow& row, bool with_truth);
  double saturation_fraction() const;
  nlohmann::json to_json() const;
};

}  // namespace axisbench::bench
