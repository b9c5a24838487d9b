#include "axisbench/record/metrics.hpp"

#include <cmath>

#include <nlohmann/json.hpp>

namespace axisbench::bench {

void MaxRms::add(double x) {
  max_abs = std::max(max_abs, std::abs(x));
  sum_sq += x * x;
  ++count;
}

double MaxRms::rms() const { return count ? std::sqrt(sum_sq / static_cast<double>(count)) : 0.0; }

void SessionMetrics::add(const SessionRow& row, bool with_truth) {
  if (row.state != SessionState::kClosedLoop) return;
  ++closed_loop_steps;
  err_est.add(row.err_est_rad);
  err_meas.add(row.err_meas_rad);
  u_cmd.add(row.u_cmd_nm);
  u_ref.add(row.u_ref_nm);
  if (row.u_sat) ++saturated_steps;
  drift.add(row.drift_rad);
  if (with_truth) {
    has_truth = true;
    err_true.add(row.ref_angle_rad - row.true_angle_rad);
    est_true.add(row.est_angle_rad - row.true_angle_rad);
  }
}

nlohmann::json SessionMetrics::drift_json() const {
  nlohmann::json j;
  j["filtered_max_rad"] = drift.max_abs;
  if (has_truth) j["est_true_max_rad"] = est_true.max_abs;
  return j;
}

double SessionMetrics::saturation_fraction() const {
  return closed_loop_steps
             ? static_cast<double>(saturated_steps) / static_cast<double>(closed_loop_steps)
             : 0.0;
}

nlohmann::json SessionMetrics::to_json() const {
  nlohmann::json j;
  j["closed_loop_steps"] = closed_loop_steps;
  j["err_est_max_rad"] = err_est.max_abs;
  j["err_est_rms_rad"] = err_est.rms();
  j["err_meas_max_rad"] = err_meas.max_abs;
  j["err_meas_rms_rad"] = err_meas.rms();
  if (has_truth) {
    j["err_true_max_rad"] = err_true.max_abs;
    j["err_true_rms_rad"] = err_true.rms();
  }
  j["u_cmd_peak_nm"] = u_cmd.max_abs;
  j["u_cmd_rms_nm"] = u_cmd.rms();
  j["u_ref_peak_nm"] = u_ref.max_abs;
  j["u_sat_fraction"] = saturation_fraction();
  return j;
}

}  // namespace axisbench::bench
