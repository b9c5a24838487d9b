#include "axisbench/bench/session_csv.hpp"

#include <cerrno>
#include <cstring>
#include <stdexcept>

namespace axisbench::bench {

std::string SessionCsvWriter::header(int motor_count, bool with_truth) {
  std::string h =
      "t_s,step,state,target_rad,ref_angle_rad,est_angle_rad,meas_angle_rad,gyro_rate_rad_s,"
      "err_est_rad,err_meas_rad,u_ref_nm,u_cmd_nm,u_sat,dist_est_nm,u_applied_nm";
  for (int i = 0; i < motor_count; ++i) h += fmt::format(",esc_cmd_{}", i);
  h += ",loop_late_us,compute_us,imu_age_us,imu_covered_us";
  if (with_truth) h += ",true_angle_rad,true_dist_nm";
  return h;
}

SessionCsvWriter::SessionCsvWriter(const std::string& path, int motor_count, bool with_truth)
    : file_(std::fopen(path.c_str(), "w")), motor_count_(motor_count), with_truth_(with_truth) {
  if (file_ == nullptr) {
    throw std::runtime_error("cannot write " + path + ": " + std::strerror(errno));
  }
  const std::string h = header(motor_count, with_truth) + "\n";
  buffer_.append(h.data(), h.data() + h.size());
}

SessionCsvWriter::~SessionCsvWriter() {
  flush();
  std::fclose(file_);
}

void SessionCsvWriter::on_row(const SessionRow& r) {
  auto out = std::back_inserter(buffer_);
  fmt::format_to(
      out, "{:.4f},{},{},{:.9g},{:.9g},{:.9g},{:.9g},{:.9g},{:.9g},{:.9g},{:.9g},{:.9g},{},{:.9g}",
      r.t_s, r.step, state_name(r.state), r.target_rad, r.ref_angle_rad, r.est_angle_rad,
      r.meas_angle_rad, r.gyro_rate_rad_s, r.err_est_rad, r.err_meas_rad, r.u_ref_nm, r.u_cmd_nm,
      r.u_sat ? 1 : 0, r.dist_est_nm);
  fmt::format_to(out, ",{:.9g}", r.u_applied_nm);
  for (int i = 0; i < motor_count_; ++i) {
    fmt::format_to(out, ",{}", r.esc_cmd[static_cast<std::size_t>(i)]);
  }
  fmt::format_to(out, ",{:.1f},{:.1f},{:.0f},{:.0f}", r.loop_late_us, r.compute_us, r.imu_age_us,
                 r.imu_covered_us);
  if (with_truth_) fmt::format_to(out, ",{:.9g},{:.9g}", r.true_angle_rad, r.true_dist_nm);
  buffer_.push_back('\n');
  ++rows_;
  if (buffer_.size() > (1u << 16)) flush();
}

bool SessionCsvWriter::flush() {
  if (buffer_.size() > 0) {
    if (std::fwrite(buffer_.data(), 1, buffer_.size(), file_) != buffer_.size()) failed_ = true;
    buffer_.clear();
  }
  if (std::fflush(file_) != 0) failed_ = true;
  return !failed_;
}

}  // namespace axisbench::bench
