#pragma once
// The fault matrix's measurements, taken from a session's files only (session.csv, can.log and,
// where the runner wrote one, session.json): when the fault was detected, when the bench's
// RawCommand on the bus became zero (and stayed so), whether the files read back whole.

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <optional>
#include <string>

#include <gtest/gtest.h>

#include "../bench/session_test_support.hpp"
#include "axisbench/dronecan/describe.hpp"
#include "axisbench/dronecan/messages.hpp"
#include "axisbench/dronecan/protocol.hpp"

namespace axisbench::bench::testing {

struct FaultFigures {
  std::string monitor, fault;
  double fault_at_s = 0.0;
  double detected_at_s = NAN;      ///< abort time (session.json, or the session result)
  double zero_row_at_s = NAN;      ///< first CSV row from which every esc_cmd_* is 0 to the end
  double zero_on_bus_at_s = NAN;   ///< first all-zero RawCommand in can.log after the last non-zero
  bool last_command_zero = false;  ///< the last RawCommand in can.log is all zeros
  /// First ArmingStatus DISARMED in can.log after the last FULLY_ARMED (NaN: never armed).
  double disarmed_on_bus_at_s = NAN;
  bool last_arming_disarmed = false;  ///< the last ArmingStatus in can.log says DISARMED
  std::string reason;
  bool files_intact = false;  ///< CSV rows == steps, can.log decodes without errors
  std::string notes;
};

/// Reads can.log and session.csv in `dir`. The k-th RawCommand the bench sent is the command of
/// the k-th CSV row (one per step), which maps can.log's epoch time onto the CSV's t_s.
/// `fault_corrupts_frames`: the fault itself puts undecodable transfers on the bus (and so in
/// can.log); they do not count against the files.
inline void measure_files(const std::filesystem::path& dir, FaultFigures& f, std::size_t steps,
                          bool allow_torn_csv = false, bool fault_corrupts_frames = false) {
  const auto csv = read_csv(dir / "session.csv", allow_torn_csv);
  std::vector<int> esc_cols;
  for (int i = 0; i < 4; ++i) {
    const int c = csv.column("esc_cmd_" + std::to_string(i));
    if (c >= 0) esc_cols.push_back(c);
  }
  for (std::size_t r = csv.rows.size(); r-- > 0;) {
    bool zero = true;
    for (int c : esc_cols)
      zero = zero && std::stod(csv.rows[r][static_cast<std::size_t>(c)]) == 0.0;
    if (!zero) break;
    f.zero_row_at_s = csv.number(r, "t_s");
  }
  std::ifstream log(dir / "can.log");
  const auto decoded = dronecan::decode_log(log, "can.log");
  std::vector<std::pair<std::uint64_t, bool>> commands;  // (log time, all zero)
  std::vector<std::pair<std::uint64_t, bool>> arming;    // (log time, disarmed)
  for (const auto& t : decoded.transfers) {
    if (t.data_type_id == dronecan::ArmingStatus::kType.id) {
      dronecan::ArmingStatus a;
      if (dronecan::decode(t.payload, a) == dronecan::DecodeStatus::kOk)
        arming.emplace_back(t.timestamp_us, a.status == dronecan::ArmingStatus::kStatusDisarmed);
      continue;
    }
    if (t.data_type_id != 1030) continue;
    dronecan::RawCommand cmd;
    if (dronecan::decode(t.payload, cmd) != dronecan::DecodeStatus::kOk) continue;
    bool zero = true;
    for (auto v : cmd.commands()) zero = zero && v == 0;
    commands.emplace_back(t.timestamp_us, zero);
  }
  if (!commands.empty() && !csv.rows.empty()) {
    const double offset_s =
        static_cast<double>(commands.front().first) * 1e-6 - csv.number(0, "t_s");
    f.last_command_zero = commands.back().second;
    std::size_t k = commands.size();
    while (k > 0 && commands[k - 1].second) --k;
    if (k < commands.size()) {
      f.zero_on_bus_at_s = static_cast<double>(commands[k].first) * 1e-6 - offset_s;
    }
    if (!arming.empty()) {
      f.last_arming_disarmed = arming.back().second;
      std::size_t a = arming.size();
      while (a > 0 && arming[a - 1].second) --a;
      if (a > 0 && a < arming.size())
        f.disarmed_on_bus_at_s = static_cast<double>(arming[a].first) * 1e-6 - offset_s;
    }
  }
  f.files_intact = csv.rows.size() == steps && decoded.log_errors.empty() &&
                   (fault_corrupts_frames || decoded.decode_errors == 0);
}

/// The figures of a session run by run_session (session.json present).
inline FaultFigures measure_session(const SessionFiles& s, const std::string& monitor,
                                    const std::string& fault, double fault_at_s,
                                    bool fault_corrupts_frames = false) {
  FaultFigures f;
  f.monitor = monitor;
  f.fault = fault;
  f.fault_at_s = fault_at_s;
  if (!s.json["abort_reason"].is_null()) f.reason = s.json["abort_reason"].get<std::string>();
  if (!s.json["abort_time_s"].is_null()) f.detected_at_s = s.json["abort_time_s"].get<double>();
  measure_files(s.dir, f, s.json["counters"]["steps"].get<std::size_t>(), false,
                fault_corrupts_frames);
  return f;
}

inline std::string ms(double s) {
  if (std::isnan(s)) return "-";
  char b[32];
  std::snprintf(b, sizeof b, "%.1f", s * 1e3);
  return b;
}

/// One line of the matrix (docs/safety.md), printed and appended to $AXISBENCH_FAULT_MATRIX.
inline void report(const FaultFigures& f) {
  const std::string line =
      "| " + f.monitor + " | `" + f.fault + "` | " + ms(f.detected_at_s - f.fault_at_s) + " | " +
      ms(f.zero_on_bus_at_s - f.fault_at_s) + " | " + f.reason + " | " +
      (f.files_intact ? "yes" : "NO") + (f.notes.empty() ? "" : "; " + f.notes) + " |";
  std::printf("FAULT-MATRIX %s\n", line.c_str());
  if (const char* path = std::getenv("AXISBENCH_FAULT_MATRIX"))
    std::ofstream(path, std::ios::app) << line << '\n';
}

}  // namespace axisbench::bench::testing
