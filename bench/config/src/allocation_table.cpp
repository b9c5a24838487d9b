// The allocator's table file: its path (can.allocation_table, "~/" expanded), reading it with
// every entry checked, and writing it atomically.

#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>

#include <fmt/format.h>
#include <toml++/toml.h>

#include "axisbench/config/config.hpp"
#include "config_internal.hpp"

namespace axisbench::bench {

std::string allocation_table_path(const Config& c) {
  const std::string& path = c.can.allocation_table;
  if (path.rfind("~/", 0) == 0) {
    const char* home = std::getenv("HOME");
    if (home == nullptr || *home == '\0') {
      throw ConfigError("can.allocation_table",
                        fmt::format("can.allocation_table '{}' starts with ~/ but $HOME is not "
                                    "set; give an absolute path or \"\"",
                                    path));
    }
    // A missing HOME is never created under it: a typo'd or unset-then-faked HOME would
    // otherwise keep the node IDs in a tree nobody reads.
    std::error_code ec;
    if (!std::filesystem::is_directory(home, ec)) {
      throw ConfigError("can.allocation_table",
                        fmt::format("can.allocation_table '{}' is under $HOME ({}), which is not "
                                    "a folder; set HOME, or give an absolute path or \"\" (kept "
                                    "in memory only)",
                                    path, home));
    }
    return std::string(home) + path.substr(1);
  }
  return path;
}

std::vector<dronecan::AllocationEntry> load_allocation_table(const std::string& path) {
  std::vector<dronecan::AllocationEntry> table;
  if (path.empty() || !std::filesystem::exists(path)) return table;
  toml::table doc;
  try {
    doc = toml::parse_file(path);
  } catch (const toml::parse_error& e) {
    throw ConfigError("can.allocation_table",
                      fmt::format("can.allocation_table: allocation table {}:{}: {}", path,
                                  e.source().begin.line, e.description()));
  }
  const toml::array* nodes = doc["node"].as_array();
  if (nodes == nullptr) {
    if (doc.empty()) return table;
    throw ConfigError(
        "can.allocation_table",
        fmt::format("can.allocation_table: allocation table {}: expected [[node]] entries", path));
  }
  for (std::size_t i = 0; i < nodes->size(); ++i) {
    const auto bad = [&](const std::string& why) {
      return ConfigError(
          "can.allocation_table",
          fmt::format("can.allocation_table: allocation table {}: [[node]] entry {}: {}", path,
                      i + 1, why));
    };
    const toml::table* entry = nodes->get(i)->as_table();
    if (entry == nullptr) throw bad("not a table");
    const auto uid_text = (*entry)["unique_id"].value<std::string>();
    const auto id = detail::as_integer(entry->get("node_id"));
    if (!uid_text) throw bad("unique_id missing (a string of 32 hex digits)");
    const auto uid = rigbus::parse_unique_id(*uid_text);
    if (!uid) throw bad(fmt::format("unique_id \"{}\" is not 32 hex digits", *uid_text));
    if (!id || *id < 1 || *id > 127) throw bad("node_id must be an integer in [1, 127]");
    for (const auto& other : table) {
      if (other.unique_id == *uid) throw bad("unique_id " + *uid_text + " listed twice");
      if (other.node_id == *id) {
        throw bad(fmt::format("node_id {} given to both {} and {}", *id,
                              rigbus::unique_id_hex(other.unique_id), *uid_text));
      }
    }
    table.push_back({*uid, static_cast<std::uint8_t>(*id)});
  }
  return table;
}

void save_allocation_table(const std::string& path,
                           std::span<const dronecan::AllocationEntry> table) {
  if (path.empty()) return;
  toml::array nodes;
  for (const auto& e : table) {
    nodes.push_back(toml::table{{"unique_id", rigbus::unique_id_hex(e.unique_id)},
                                {"node_id", static_cast<std::int64_t>(e.node_id)}});
  }
  toml::table doc{{"node", std::move(nodes)}};
  const std::filesystem::path target(path);
  std::error_code ec;
  if (target.has_parent_path()) std::filesystem::create_directories(target.parent_path(), ec);
  // One temporary file per process: two sessions ending at once never write the same one.
  const std::filesystem::path tmp = fmt::format("{}.{}.tmp", target.string(), ::getpid());
  {
    std::ofstream out(tmp);
    out << "# axisbench allocation table: the node ID the allocator gives each unique ID\n"
        << toml::toml_formatter(doc) << "\n";
    if (!out) throw std::runtime_error("cannot write allocation table " + tmp.string());
  }
  std::filesystem::rename(tmp, target, ec);
  if (ec) {
    throw std::runtime_error("cannot write allocation table " + path + ": " + ec.message());
  }
}

}  // namespace axisbench::bench
