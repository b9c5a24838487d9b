#pragma once
// Reads a session folder back: session.csv as named columns, session.json as JSON. For
// reports, tuning and tests; not for the real-time path.

#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

namespace axisbench::bench {

struct SessionTable {
  std::vector<std::string> header;
  std::vector<std::string> state;                      ///< the `state` column
  std::map<std::string, std::vector<double>> columns;  ///< every other column, as numbers
  std::size_t rows = 0;
  bool torn_last_line = false;  ///< the last line was incomplete (a killed session) and skipped

  bool has(const std::string& name) const { return columns.count(name) > 0; }
  /// The column; throws std::out_of_range naming it when absent.
  const std::vector<double>& at(const std::string& name) const;
};

/// Parses session.csv. Every row must have the header's field count, except that a torn last
/// line (kill -9) is skipped when `allow_torn_last_line`. Throws std::runtime_error naming the
/// file and row otherwise.
SessionTable read_session_csv(const std::filesystem::path& path, bool allow_torn_last_line = false);

/// Parses a JSON file; throws std::runtime_error naming it.
nlohmann::json read_json_file(const std::filesystem::path& path);

}  // namespace axisbench::bench
