// Loading: a TOML file or text over the defaults, and the --set overrides; old key names are
// read with a warning, removed ones and a key given twice are refused.

#include <algorithm>
#include <map>

#include <fmt/format.h>

#include "axisbench/platform/files.hpp"
#include "config_internal.hpp"

namespace axisbench::bench {
namespace {

using detail::as_number;
using detail::config_keys;
using detail::ConfigKey;
using detail::current_name;
using detail::find_key;

// Keys that counted control steps, removed for a key in seconds: the old name is refused (not
// read with a warning as a renamed key is), since its value means something else at another step.
struct StepCountedKey {
  const char* old_name;
  const char* new_name;
};
constexpr std::array<StepCountedKey, 2> kStepCountedKeys{{
    {"safety.max_consecutive_overruns", "safety.overrun_budget_s"},
    {"safety.max_consecutive_tx_failures", "safety.tx_failure_budget_s"},
}};

// Throws for a removed step-counted key, naming the new key and the value that keeps the same
// time at the step configured so far (`config`: what was read before this key).
void refuse_step_counted(const Config& config, const std::string& name, const toml::node& node) {
  for (const auto& key : kStepCountedKeys) {
    if (name != key.old_name) continue;
    const auto steps = as_number(node);
    const double step_s = config.control.step_s;
    const std::string equivalent =
        steps ? fmt::format("; {:g} steps at control.step_s = {:g} s is {} = {:g}", *steps, step_s,
                            key.new_name, *steps * step_s)
              : "";
    throw ConfigError(name, fmt::format("config key '{}' (a count of control steps) is gone: "
                                        "give '{}', in seconds, the same at any control.step_s{}",
                                        name, key.new_name, equivalent));
  }
}

// The other form of an eigenvalue set's key (control.guidance_gamma <-> _bandwidth), or "".
std::string other_eigenvalue_form(const std::string& name) {
  for (const char* loop : {"guidance", "feedback", "predictor"}) {
    const std::string bandwidth = fmt::format("control.{}_bandwidth", loop);
    const std::string gamma = fmt::format("control.{}_gamma", loop);
    if (name == bandwidth) return gamma;
    if (name == gamma) return bandwidth;
  }
  return "";
}

[[noreturn]] void refuse_both_forms(const std::string& where, const std::string& first,
                                    const std::string& second) {
  throw ConfigError(second, fmt::format("{}config keys '{}' and '{}' give the same eigenvalues in "
                                        "two forms (rad/s and per step): give only one",
                                        where, first, second));
}

void add_warning(Config& config, std::string text) {
  if (std::find(config.warnings.begin(), config.warnings.end(), text) == config.warnings.end())
    config.warnings.push_back(std::move(text));
}

// `where` is the source ("bench.toml:9" or "--set can.esc_timeout_s=0.5").
void warn_old_name(Config& config, const std::string& where, const std::string& old_name) {
  add_warning(config, fmt::format("{}: config key '{}' is an old name: it is now '{}' (the old "
                                  "name still works, with this warning)",
                                  where, old_name, current_name(old_name)));
}

[[noreturn]] void refuse_both_names(const std::string& where, const std::string& first,
                                    const std::string& second) {
  const std::string key = current_name(first);
  const std::string& old_name = first == key ? second : first;
  throw ConfigError(key,
                    fmt::format("{}config keys '{}' and '{}' are the same key ('{}' is the old "
                                "name of '{}'): give only '{}'",
                                where, first, second, old_name, key, key));
}

// Re-throws an error about the key `name` was read as, saying which name was given.
[[noreturn]] void rethrow_as_given(const ConfigError& error, const std::string& name) {
  if (name == current_name(name)) throw error;
  throw ConfigError(error.key(),
                    fmt::format("{} (given as its old name '{}')", error.what(), name));
}

// `given`: the name each key was given by in this file, to refuse an old and new name together.
void assign_table(Config& config, std::vector<ConfigKey>& keys, const toml::table& table,
                  const std::string& prefix, const std::string& source_name,
                  std::map<std::string, std::string>& given) {
  for (const auto& [raw_key, node] : table) {
    const std::string name =
        prefix.empty() ? std::string(raw_key.str()) : prefix + "." + std::string(raw_key.str());
    const std::string key_name = current_name(name);
    const auto& where = node.source().begin;
    const std::string located = fmt::format("{}:{}", source_name, where.line);
    try {
      if (const toml::table* sub = node.as_table(); sub != nullptr && prefix.empty()) {
        assign_table(config, keys, *sub, name, source_name, given);
        continue;
      }
      if (const auto [at, fresh] = given.emplace(key_name, name); !fresh && at->second != name)
        refuse_both_names("", at->second, name);
      if (const std::string other = other_eigenvalue_form(key_name); given.count(other) > 0)
        refuse_both_forms("", other, key_name);
      refuse_step_counted(config, key_name, node);
      try {
        find_key(keys, key_name).assign(node);
      } catch (const ConfigError& error) {
        rethrow_as_given(error, name);
      }
      if (key_name != name) warn_old_name(config, located, name);
    } catch (const ConfigError& error) {
      if (error.key() != key_name) throw;  // already located in a nested table
      throw ConfigError(error.key(), fmt::format("{}: {}", located, error.what()));
    }
  }
}

}  // namespace

void load_config_text(Config& config, const std::string& text, const std::string& source_name) {
  toml::table table;
  try {
    table = toml::parse(text, source_name);
  } catch (const toml::parse_error& error) {
    throw ConfigError(
        "", fmt::format("{}:{}:{}: TOML syntax error: {}", source_name, error.source().begin.line,
                        error.source().begin.column, error.description()));
  }
  Config candidate = config;  // all or nothing: a bad file leaves `config` untouched
  auto keys = config_keys(candidate);
  std::map<std::string, std::string> given;
  assign_table(candidate, keys, table, "", source_name, given);
  config = candidate;
}

void load_config_file(Config& config, const std::string& path) {
  const auto text = read_whole_file(path);
  if (!text) throw ConfigError("", fmt::format("cannot read config file '{}'", path));
  load_config_text(config, *text, path);
}

namespace {

bool is_utf8(const std::string& text) {
  try {
    (void)nlohmann::json(text).dump();  // documented: type_error 316 for invalid UTF-8
    return true;
  } catch (const nlohmann::json::type_error&) {
    return false;
  }
}

// One override through `keys`, the key table of `config` (config_keys binds each key to it):
// the table is built once for a batch, since building it costs more than applying a key.
void apply_override_with(Config& config, std::vector<ConfigKey>& keys,
                         const std::string& assignment) {
  const auto eq = assignment.find('=');
  if (eq == std::string::npos || eq == 0) {
    throw ConfigError(
        "", fmt::format("--set '{}': expected key=value, e.g. control.step_s=0.01", assignment));
  }
  std::string name = assignment.substr(0, eq);
  name.erase(name.find_last_not_of(" \t") + 1);
  const std::string value = assignment.substr(eq + 1);
  toml::table parsed;
  try {
    parsed = toml::parse("v = " + value);
  } catch (const toml::parse_error&) {
    // A bare word (controller=pid) is meant as a string. TOML text is UTF-8 (a file's invalid
    // byte is a syntax error), so a word that is not is refused here, before config_to_toml and
    // session.json meet it; the value is not echoed, to keep the bytes off the terminal.
    if (!is_utf8(value)) {
      throw ConfigError(current_name(name),
                        fmt::format("--set {}=...: the value is not valid UTF-8", name));
    }
    parsed = toml::table{{"v", value}};
  }
  refuse_step_counted(config, name, *parsed.get("v"));
  ConfigKey& key = find_key(keys, current_name(name));
  try {
    key.assign(*parsed.get("v"));
  } catch (const ConfigError& error) {
    rethrow_as_given(error, name);
  }
  if (key.name != name) warn_old_name(config, "--set " + assignment, name);
}

}  // namespace

void apply_override(Config& config, const std::string& assignment) {
  auto keys = config_keys(config);
  apply_override_with(config, keys, assignment);
}

void apply_overrides(Config& config, const std::vector<std::string>& assignments) {
  std::map<std::string, std::string> given;  // key -> the assignment that gave it
  for (const auto& assignment : assignments) {
    std::string name = assignment.substr(0, assignment.find('='));
    name.erase(name.find_last_not_of(" \t") + 1);
    const auto [at, fresh] = given.emplace(current_name(name), assignment);
    if (const auto other = given.find(other_eigenvalue_form(current_name(name)));
        fresh && other != given.end()) {
      refuse_both_forms(fmt::format("--set {} and --set {}: ", other->second, assignment),
                        other->first, current_name(name));
    }
    if (fresh) continue;
    std::string first = at->second.substr(0, at->second.find('='));
    first.erase(first.find_last_not_of(" \t") + 1);
    if (first != name) {
      refuse_both_names(fmt::format("--set {} and --set {}: ", at->second, assignment), first,
                        name);
    }
  }
  if (assignments.empty()) return;
  auto keys = config_keys(config);
  for (const auto& assignment : assignments) apply_override_with(config, keys, assignment);
}

}  // namespace axisbench::bench
