#pragma once
// Reads a session folder back: session.csv as named columns, session.json as JSON. For
// reports, tuning and tests; not for the real-time path.

#include <filesystem>
#include <map>
#include <stdexcept>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

namespace axisbench::bench {

/// A session file that is there but malformed (not JSON, a row that does not parse, no
/// header): bad input, which the command line answers with exit status 2. The message names
/// the file (and line) and the problem.
class SessionFileError : public std::invalid_argument {
 public:
  using std::invalid_argument::invalid_argument;
};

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

/// Parses session.csv. Every row must have the header's field count and parse, except that a
/// torn last line (cut mid-line: no newline at the end of the file, or a short or bad row) is
/// skipped when `allow_torn_last_line`. Throws SessionFileError naming the file and row
/// otherwise (or when the file is missing, empty or has no t_s/state column),
/// std::runtime_error when it cannot be read.
SessionTable read_session_csv(const std::filesystem::path& path, bool allow_torn_last_line = false);

/// Parses a JSON file; throws SessionFileError naming it when it is not valid JSON,
/// std::runtime_error when it cannot be read.
nlohmann::json read_json_file(const std::filesystem::path& path);

}  // namespace axisbench::bench
