#pragma once
// session.csv: one row per control step, columns named with their units (logs/README.md).

#include <cstdint>
#include <string>

#include <fmt/format.h>

#include "axisbench/record/session_row.hpp"

namespace axisbench::bench {

class SessionCsvWriter final : public RowSink {
 public:
  /// Opens (truncates) `path` and writes the header. `motor_count` esc_cmd_<i> columns;
  /// `with_truth` adds true_angle_rad and true_dist_nm. Throws std::runtime_error when the file
  /// cannot be opened.
  SessionCsvWriter(const std::string& path, int motor_count, bool with_truth);
  ~SessionCsvWriter() override;
  SessionCsvWriter(const SessionCsvWriter&) = delete;
  SessionCsvWriter& operator=(const SessionCsvWriter&) = delete;

  void on_row(const SessionRow& row) override;
  /// Hands the buffered rows to the OS (write(2); no fsync). Returns false on a write error
  /// (e.g. disk full): then the torn last line is cut off, and nothing more is ever written.
  bool flush();
  /// Rows that reached the file whole (counted at a successful write, not when queued).
  std::uint64_t rows_written() const { return rows_; }
  /// Rows given to on_row() that never reached the file because a write failed.
  std::uint64_t rows_lost() const { return rows_lost_; }
  bool failed() const { return failed_; }
  /// The write error (strerror) once failed(); empty before.
  const std::string& error() const { return error_; }

  /// Appends one formatted row (with its newline) to `buffer`: what on_row() writes.
  static void append_row(fmt::memory_buffer& buffer, const SessionRow& row, int motor_count,
                         bool with_truth);

  /// The header line for these options (without newline).
  static std::string header(int motor_count, bool with_truth);

 private:
  int fd_;
  int motor_count_;
  bool with_truth_;
  fmt::memory_buffer buffer_;
  std::uint64_t rows_buffered_ = 0;  ///< rows in buffer_
  std::uint64_t rows_ = 0;
  std::uint64_t rows_lost_ = 0;
  std::uint64_t offset_ = 0;  ///< bytes of whole lines in the file
  bool header_pending_ = false;
  bool failed_ = false;
  std::string error_;
};

}  // namespace axisbench::bench
