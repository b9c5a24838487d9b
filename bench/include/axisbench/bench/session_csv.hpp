#pragma once
// session.csv: one row per control step, columns named with their units (logs/README.md).

#include <cstdio>
#include <string>

#include <fmt/format.h>

#include "axisbench/bench/session_row.hpp"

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
  /// Pushes buffered rows to the OS. Returns false on a write error (e.g. disk full).
  bool flush();
  std::uint64_t rows_written() const { return rows_; }

  /// The header line for these options (without newline).
  static std::string header(int motor_count, bool with_truth);

 private:
  std::FILE* file_;
  int motor_count_;
  bool with_truth_;
  fmt::memory_buffer buffer_;
  std::uint64_t rows_ = 0;
  bool failed_ = false;
};

}  // namespace axisbench::bench
