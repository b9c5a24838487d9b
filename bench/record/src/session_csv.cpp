#include "axisbench/record/session_csv.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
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
    : fd_(::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644)),
      motor_count_(motor_count),
      with_truth_(with_truth) {
  if (fd_ < 0) {
    throw std::runtime_error("cannot write " + path + ": " + std::strerror(errno));
  }
  const std::string h = header(motor_count, with_truth) + "\n";
  buffer_.append(h.data(), h.data() + h.size());
  header_pending_ = true;
}

SessionCsvWriter::~SessionCsvWriter() {
  flush();
  ::close(fd_);
}

void SessionCsvWriter::append_row(fmt::memory_buffer& buffer, const SessionRow& r, int motor_count,
                                  bool with_truth) {
  auto out = std::back_inserter(buffer);
  fmt::format_to(
      out, "{:.4f},{},{},{:.9g},{:.9g},{:.9g},{:.9g},{:.9g},{:.9g},{:.9g},{:.9g},{:.9g},{},{:.9g}",
      r.t_s, r.step, state_name(r.state), r.target_rad, r.ref_angle_rad, r.est_angle_rad,
      r.meas_angle_rad, r.gyro_rate_rad_s, r.err_est_rad, r.err_meas_rad, r.u_ref_nm, r.u_cmd_nm,
      r.u_sat ? 1 : 0, r.dist_est_nm);
  fmt::format_to(out, ",{:.9g}", r.u_applied_nm);
  for (int i = 0; i < motor_count; ++i) {
    fmt::format_to(out, ",{}", r.esc_cmd[static_cast<std::size_t>(i)]);
  }
  fmt::format_to(out, ",{:.1f},{:.1f},{:.0f},{:.0f}", r.loop_late_us, r.compute_us, r.imu_age_us,
                 r.imu_covered_us);
  if (with_truth) fmt::format_to(out, ",{:.9g},{:.9g}", r.true_angle_rad, r.true_dist_nm);
  buffer.push_back('\n');
}

void SessionCsvWriter::on_row(const SessionRow& r) {
  append_row(buffer_, r, motor_count_, with_truth_);
  ++rows_buffered_;
  if (buffer_.size() > (1u << 16)) flush();
}

bool SessionCsvWriter::flush() {
  if (failed_) {
    // After a failed write nothing more is written: the file stays a clean prefix of the
    // session (whole lines only) instead of gaining rows after a gap.
    rows_lost_ += rows_buffered_;
    rows_buffered_ = 0;
    buffer_.clear();
    return false;
  }
  std::size_t done = 0;
  while (done < buffer_.size()) {
    const ssize_t n = ::write(fd_, buffer_.data() + done, buffer_.size() - done);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      error_ = n < 0 ? std::strerror(errno) : "write returned 0";
      failed_ = true;
      break;
    }
    done += static_cast<std::size_t>(n);
  }
  if (!failed_) {
    rows_ += rows_buffered_;
    header_pending_ = false;
    offset_ += done;
  } else {
    // Count the whole lines that reached the file and cut the torn one off, so every row in
    // session.csv is complete and rows_written() is what a reader finds.
    const char* begin = buffer_.data();
    const char* end = begin + done;
    std::uint64_t lines = static_cast<std::uint64_t>(std::count(begin, end, '\n'));
    std::size_t keep = done;  // bytes up to and with the last newline written
    while (keep > 0 && begin[keep - 1] != '\n') --keep;
    if (header_pending_ && lines > 0) {
      --lines;
      header_pending_ = false;
    }
    rows_ += lines;
    rows_lost_ += rows_buffered_ - lines;
    offset_ += keep;
    if (keep < done && ::ftruncate(fd_, static_cast<off_t>(offset_)) != 0) {
      // Shrinking a file frees space, so this hardly fails; if it does the last line is torn,
      // which readers tolerate.
    }
  }
  rows_buffered_ = 0;
  buffer_.clear();
  return !failed_;
}

}  // namespace axisbench::bench
