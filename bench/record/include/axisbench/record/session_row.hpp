#pragma once
// One row of session.csv per control step, and the session states that name it.

#include <array>
#include <cstdint>
#include <string_view>

#include "axisbench/devices/mixer.hpp"

namespace axisbench::bench {

enum class SessionState {
  kIdle,
  kChecks,
  kCalibrating,
  kSpoolUp,
  kClosedLoop,
  kSpoolDown,
  kDisarmed,
  kAborted
};
/// The enum's last state (codes 0..this are the states; the live view's binary form lists them).
inline constexpr SessionState kLastSessionState = SessionState::kAborted;

/// The CSV/JSON name of a state ("closed_loop", ...).
std::string_view state_name(SessionState state);

struct SessionRow {
  double t_s = 0.0;
  std::uint64_t step = 0;
  SessionState state = SessionState::kIdle;
  double target_rad = 0.0;
  double ref_angle_rad = 0.0;
  double est_angle_rad = 0.0;
  double meas_angle_rad = 0.0;
  double gyro_rate_rad_s = 0.0;
  double err_est_rad = 0.0;
  double err_meas_rad = 0.0;
  double u_ref_nm = 0.0;
  double u_cmd_nm = 0.0;
  bool u_sat = false;
  double dist_est_nm = 0.0;
  double u_applied_nm = 0.0;  ///< torque the quantized ESC commands give (excitation included)
  std::array<std::int16_t, devices::kMaxMotors> esc_cmd{};
  double loop_late_us = 0.0;
  double compute_us = 0.0;      ///< time the step itself took
  double imu_age_us = 0.0;      ///< age of the newest gyro sample in the step's increment
  double imu_covered_us = 0.0;  ///< time the step's increment accounts for (T when regular)
  // For the live status line (not CSV columns).
  double imu_rate_hz = 0.0;
  double esc_rate_hz = 0.0;    ///< the slowest ESC's Status rate
  double drift_rad = 0.0;      ///< the drift watch's filtered (estimate - accelerometer angle)
  bool drift_warning = false;  ///< the drift watch is at or beyond half its limit
  // For the live view (not CSV columns): the bus as the loop sees it, totals so far.
  std::uint64_t bus_tx_frames = 0, bus_rx_frames = 0;
  std::uint64_t bus_tx_failures = 0;  ///< queue full, bus-off and other write errors
  std::uint64_t bus_rx_lost = 0;      ///< dropped before reaching us, and receive errors
  std::uint64_t bus_error_frames = 0;
  std::uint64_t decode_errors = 0;  ///< DroneCAN transfers the bench node rejected
  // Present only where the plant is emulated in-process.
  double true_angle_rad = 0.0;
  double true_dist_nm = 0.0;
};

/// Where rows go (the CSV writer, the metrics, a test's vector).
class RowSink {
 public:
  virtual ~RowSink() = default;
  virtual void on_row(const SessionRow& row) = 0;
};

/// Takes every row and keeps none (a simulation whose summary is all that is wanted).
class NullRowSink final : public RowSink {
 public:
  void on_row(const SessionRow&) override {}
};

}  // namespace axisbench::bench
