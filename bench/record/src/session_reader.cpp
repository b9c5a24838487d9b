#include "axisbench/record/session_reader.hpp"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <fstream>
#include <optional>
#include <stdexcept>

namespace axisbench::bench {
namespace {

std::vector<std::string_view> split(std::string_view line) {
  std::vector<std::string_view> out;
  std::size_t start = 0;
  for (;;) {
    const auto comma = line.find(',', start);
    out.push_back(line.substr(
        start, comma == std::string_view::npos ? std::string_view::npos : comma - start));
    if (comma == std::string_view::npos) break;
    start = comma + 1;
  }
  return out;
}

}  // namespace

const std::vector<double>& SessionTable::at(const std::string& name) const {
  const auto it = columns.find(name);
  if (it == columns.end()) throw std::out_of_range("session.csv has no column '" + name + "'");
  return it->second;
}

namespace {

// Where each column's numbers go: a column per name but "state" (kept as text).
struct Columns {
  std::vector<std::vector<double>*> targets;  ///< null for the state column
  int state_index = -1;
};

// The header line, refused when missing, cut off or without t_s and state.
Columns read_header(std::istream& in, const std::filesystem::path& path, SessionTable& t) {
  std::string line;
  if (!std::getline(in, line) || line.empty())
    throw SessionFileError(path.string() + ": empty file (no header line)");
  if (in.eof()) throw SessionFileError(path.string() + ": the header line is cut off (no newline)");
  for (auto name : split(line)) t.header.emplace_back(name);
  Columns c;
  for (std::size_t i = 0; i < t.header.size(); ++i) {
    if (t.header[i] == "state") {
      c.state_index = static_cast<int>(i);
      c.targets.push_back(nullptr);
    } else {
      c.targets.push_back(&t.columns[t.header[i]]);
    }
  }
  for (const char* needed : {"t_s", "state"}) {
    if (std::find(t.header.begin(), t.header.end(), needed) == t.header.end())
      throw SessionFileError(path.string() + ": the header has no '" + needed +
                             "' column (not a session.csv?)");
  }
  return c;
}

// The numbers of a row's fields (but the state's) into `values`; the first field that is not
// a number, if any ("nan" and "-nan" are numbers).
std::optional<std::string> parse_numbers(const std::vector<std::string_view>& fields,
                                         const SessionTable& t, int state_index,
                                         std::vector<double>& values) {
  for (std::size_t i = 0; i < fields.size(); ++i) {
    if (static_cast<int>(i) == state_index) continue;
    const auto f = fields[i];
    auto [ptr, ec] = std::from_chars(f.data(), f.data() + f.size(), values[i]);
    if (ec == std::errc() && ptr == f.data() + f.size()) continue;
    if (f != "nan" && f != "-nan")
      return "column " + t.header[i] + ": '" + std::string(f.substr(0, 40)) + "' is not a number";
    values[i] = std::nan("");
  }
  return std::nullopt;
}

}  // namespace

SessionTable read_session_csv(const std::filesystem::path& path, bool allow_torn_last_line) {
  std::error_code exists_error;
  if (!std::filesystem::exists(path, exists_error))
    throw SessionFileError(path.string() + ": no such file (not a session folder?)");
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error("cannot read " + path.string());
  SessionTable t;
  const Columns columns = read_header(in, path, t);
  std::vector<std::string> lines;
  bool ends_with_newline = true;
  for (std::string line; std::getline(in, line);) {
    ends_with_newline = !in.eof();
    lines.push_back(line);
  }
  for (std::size_t r = 0; r < lines.size(); ++r) {
    const auto fields = split(lines[r]);
    const bool last = r + 1 == lines.size();
    std::vector<double> values(fields.size(), 0.0);
    std::optional<std::string> problem;
    // A last line without its newline was cut mid-line (kill -9, a full disk, a copy cut
    // short): even with every field present, its last number may be cut.
    if (last && !ends_with_newline) {
      problem = "the last line is cut off (no newline at the end of the file)";
    } else if (fields.size() != t.header.size()) {
      problem = "has " + std::to_string(fields.size()) + " fields, the header " +
                std::to_string(t.header.size());
    } else {
      problem = parse_numbers(fields, t, columns.state_index, values);
    }
    if (problem) {
      if (!(allow_torn_last_line && last))
        throw SessionFileError(path.string() + ":" + std::to_string(r + 2) + ": " + *problem);
      t.torn_last_line = true;
      break;
    }
    for (std::size_t i = 0; i < fields.size(); ++i) {
      if (static_cast<int>(i) == columns.state_index) {
        t.state.emplace_back(fields[i]);
      } else {
        columns.targets[i]->push_back(values[i]);
      }
    }
    ++t.rows;
  }
  return t;
}

nlohmann::json read_json_file(const std::filesystem::path& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error("cannot read " + path.string());
  try {
    return nlohmann::json::parse(in);
  } catch (const nlohmann::json::exception& e) {
    throw SessionFileError(path.string() + ": not valid JSON (cut short or edited?): " + e.what());
  }
}

}  // namespace axisbench::bench
