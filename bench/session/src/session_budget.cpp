#include "axisbench/session/session_budget.hpp"

#include <sys/statvfs.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <vector>

#include <fmt/format.h>

#include "axisbench/dronecan/messages.hpp"
#include "axisbench/dronecan/protocol.hpp"
#include "axisbench/dronecan/transport.hpp"
#include "axisbench/record/session_csv.hpp"
#include "axisbench/rigbus/bench_node.hpp"

namespace axisbench::bench {
namespace {

double mb(std::uint64_t bytes) { return static_cast<double>(bytes) / 1e6; }

}  // namespace

TxBurst busiest_step_tx_burst(const Config& c) {
  dronecan::RawCommand command;
  for (const auto index : c.can.esc_indices) {
    command.cmd_count =
        std::max(command.cmd_count, static_cast<std::uint8_t>(std::clamp<std::int64_t>(
                                        index + 1, 0, dronecan::RawCommand::kMaxCommands)));
  }
  std::array<std::uint8_t, dronecan::RawCommand::kMaxEncodedSize> buffer{};
  const std::size_t command_bytes = dronecan::encode(command, buffer).value_or(buffer.size());
  struct Part {
    const char* what;
    std::size_t frames;
  };
  std::vector<Part> parts{
      {"RawCommand", dronecan::frame_count(command_bytes)},
      {"NodeStatus", dronecan::frame_count(dronecan::NodeStatus::kMaxEncodedSize)},
      {"ArmingStatus", dronecan::frame_count(dronecan::ArmingStatus::kMaxEncodedSize)},
      {"SafetyState", dronecan::frame_count(dronecan::SafetyState::kMaxEncodedSize)},
      {"GetNodeInfo requests",
       static_cast<std::size_t>(rigbus::kInfoRequestsPerPoll) *
           dronecan::frame_count(dronecan::GetNodeInfoRequest::kMaxEncodedSize)}};
  if (c.can.allocator)
    parts.push_back(
        {"Allocation answer", dronecan::frame_count(dronecan::Allocation::kMaxEncodedSize)});
  TxBurst burst;
  for (const auto& part : parts) {
    burst.frames += static_cast<std::uint32_t>(part.frames);
    if (!burst.detail.empty()) burst.detail += ", ";
    burst.detail += fmt::format("{} {}", part.what, part.frames);
  }
  return burst;
}

DiskEstimate estimate_session_disk(const Config& c, double session_s, int motor_count,
                                   bool with_truth, const std::string& can_interface) {
  DiskEstimate e;
  e.session_s = session_s;
  e.rows_per_s = 1.0 / c.control.step_s;
  // A row with every number at its widest usual form: 9 significant digits with a sign and an
  // exponent, the longest state name, 5-digit ESC commands and microsecond figures.
  SessionRow wide;
  wide.t_s = 99999.9999;
  wide.step = 99999999;
  wide.state = SessionState::kClosedLoop;
  for (double* v : {&wide.target_rad, &wide.ref_angle_rad, &wide.est_angle_rad,
                    &wide.meas_angle_rad, &wide.gyro_rate_rad_s, &wide.err_est_rad,
                    &wide.err_meas_rad, &wide.u_ref_nm, &wide.u_cmd_nm, &wide.dist_est_nm,
                    &wide.u_applied_nm, &wide.true_angle_rad, &wide.true_dist_nm})
    *v = -1.23456789e-05;
  wide.esc_cmd.fill(-8192);
  wide.loop_late_us = wide.compute_us = 99999.9;
  wide.imu_age_us = wide.imu_covered_us = 99999.0;
  fmt::memory_buffer row;
  SessionCsvWriter::append_row(row, wide, motor_count, with_truth);
  e.row_bytes = static_cast<double>(row.size());

  // Frames per second on the bus, each message at its configured rate and frame count.
  const double escs = static_cast<double>(c.can.esc_node_ids.size());
  dronecan::RawCommand command;
  command.cmd_count = static_cast<std::uint8_t>(std::max(motor_count, 1));
  const double command_frames =
      static_cast<double>(dronecan::frame_count(dronecan::encoded_size(command)));
  const double imu_frames =
      static_cast<double>(dronecan::frame_count(dronecan::encoded_size(dronecan::RawImu{})));
  const double status_frames =
      static_cast<double>(dronecan::frame_count(dronecan::EscStatus::kMaxEncodedSize));
  const double nodes = escs + 2.0;  // the ESC nodes, the IMU, the bench
  e.frames_per_s = e.rows_per_s * command_frames + c.imu.rate_hz * imu_frames +
                   c.can.esc_status_hz * escs * status_frames +
                   std::max(c.can.node_status_hz, 1.0) * nodes +
                   2.0 * 2.0;  // ArmingStatus and SafetyState at 2 Hz
  // "(1734567890.123456) can0 0C03EB64#0011223344556677\n"
  e.frame_bytes = static_cast<double>(2 + 17 + 1 + can_interface.size() + 1 + 8 + 1 + 16 + 1);

  e.csv_bytes = static_cast<std::uint64_t>(std::ceil(session_s * e.rows_per_s * e.row_bytes));
  e.can_log_bytes =
      static_cast<std::uint64_t>(std::ceil(session_s * e.frames_per_s * e.frame_bytes));
  // session.json with the config snapshot (~10 kB) and its 8x reserve, session.log (~2 kB, in
  // the 64 kB it sets aside).
  e.fixed_bytes = 256 * 1024;
  e.needed_bytes =
      static_cast<std::uint64_t>(
          std::ceil(DiskEstimate::kMargin * static_cast<double>(e.csv_bytes + e.can_log_bytes))) +
      e.fixed_bytes;
  return e;
}

std::optional<std::uint64_t> available_bytes(const std::filesystem::path& path) {
  struct statvfs s {};
  if (::statvfs(path.c_str(), &s) != 0) return std::nullopt;
  return static_cast<std::uint64_t>(s.f_bavail) * static_cast<std::uint64_t>(s.f_frsize);
}

std::optional<std::string> disk_space_problem(const std::filesystem::path& dir,
                                              const DiskEstimate& e) {
  const auto available = available_bytes(dir);
  if (!available || *available >= e.needed_bytes) return std::nullopt;
  return fmt::format(
      "not enough free space for the session files in {}: about {:.2f} MB needed for {:.0f} s "
      "(session.csv {:.2f} MB at {:.0f} rows/s, can.log {:.2f} MB at {:.0f} frames/s, "
      "+{:.0f} % margin, +{:.2f} MB for session.json and session.log), {:.2f} MB available",
      dir.string(), mb(e.needed_bytes), e.session_s, mb(e.csv_bytes), e.rows_per_s,
      mb(e.can_log_bytes), e.frames_per_s, (DiskEstimate::kMargin - 1.0) * 100.0, mb(e.fixed_bytes),
      mb(*available));
}

double residual_gyro_bias_rad_s(double noise_density, double calibration_s) {
  return calibration_s > 0.0 ? noise_density / std::sqrt(calibration_s) : INFINITY;
}

double gyro_drift_rad(double residual_rad_s, double walk, double t_s) {
  const double from_bias = residual_rad_s * t_s;
  const double from_walk = walk * std::pow(t_s, 1.5) / std::sqrt(3.0);
  return std::hypot(from_bias, from_walk);
}

std::optional<std::string> gyro_drift_warning(const Config& c, double duration_s) {
  // DESIGN.md section 2: the angle estimate x1 is gyro-only (outside the loop), so it drifts
  // with whatever bias the calibration left. The residual is the calibration's noise floor;
  // the config's IMU noise parameters describe the emulated IMU (on a rig, the session logs
  // the residual its calibration measured, from the spread of the rates it averaged).
  if (c.control.angle_aiding) return std::nullopt;
  const double residual =
      residual_gyro_bias_rad_s(c.imu.gyro_noise_density, c.session.calibration_s);
  const double walk = c.imu.gyro_bias_walk;
  const double allowed = kDriftFractionOfTiltLimit * c.safety.tilt_limit_rad;
  const double drift = gyro_drift_rad(residual, walk, duration_s);
  if (!(drift > allowed)) return std::nullopt;
  // The longest duration that stays within `allowed` (drift grows monotonically with t).
  double lo = 0.0, hi = duration_s;
  for (int i = 0; i < 60; ++i) {
    const double mid = 0.5 * (lo + hi);
    (gyro_drift_rad(residual, walk, mid) > allowed ? hi : lo) = mid;
  }
  return fmt::format(
      "--duration {:.0f} s: the gyro-only angle estimate may drift by ~{:.2f} rad in that time "
      "(residual bias ~{:.1e} rad/s after {:.1f} s of calibration, bias walk {:.1e} "
      "rad/s/sqrt(s)), "
      "beyond {:.0f} % of the {:.2f} rad tilt limit (reached after ~{:.0f} s); a long session may "
      "abort on tilt or track a drifted angle; {}",
      duration_s, drift, residual, c.session.calibration_s, walk, kDriftFractionOfTiltLimit * 100.0,
      c.safety.tilt_limit_rad, lo,
      c.safety.drift_limit_rad > 0.0
          ? fmt::format("the drift watch aborts it at {:.2f} rad against the accelerometer "
                        "(safety.drift_limit_rad)",
                        c.safety.drift_limit_rad)
          : std::string("the drift watch is off (safety.drift_limit_rad = 0)"));
}

}  // namespace axisbench::bench
