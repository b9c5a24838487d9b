// The effective config out: every key and its value as JSON or TOML, and which keys were derived.

#include <algorithm>
#include <sstream>

#include <fmt/format.h>

#include "config_internal.hpp"

namespace axisbench::bench {

using detail::config_keys;

std::string toml_quoted(const std::string& text) {
  std::ostringstream out;
  out << toml::value<std::string>(text);
  return out.str();
}

nlohmann::json config_to_json(const Config& config) {
  Config copy = config;
  nlohmann::json out = nlohmann::json::object();
  for (const auto& key : config_keys(copy)) {
    const auto dot = key.name.find('.');
    out[key.name.substr(0, dot)][key.name.substr(dot + 1)] = key.value();
  }
  return out;
}

std::string config_to_toml(const Config& config, const std::vector<std::string>& sections) {
  Config copy = config;
  std::string out;
  std::string section;
  for (const auto& key : config_keys(copy)) {
    const auto dot = key.name.find('.');
    if (!sections.empty() &&
        std::find(sections.begin(), sections.end(), key.name.substr(0, dot)) == sections.end()) {
      continue;
    }
    if (key.name.substr(0, dot) != section) {
      section = key.name.substr(0, dot);
      out += fmt::format("{}[{}]\n", out.empty() ? "" : "\n", section);
    }
    if (key.derived && key.derived()) {
      out += fmt::format("# {} = {}  (derived at control.step_s = {:g} s; not read)\n",
                         key.name.substr(dot + 1), key.toml_value(), config.control.step_s);
    } else {
      out += fmt::format("{} = {}\n", key.name.substr(dot + 1), key.toml_value());
    }
  }
  return out;
}

std::vector<std::string> derived_config_keys(const Config& config) {
  Config copy = config;
  std::vector<std::string> names;
  for (const auto& key : config_keys(copy)) {
    if (key.derived && key.derived()) names.push_back(key.name);
  }
  return names;
}

}  // namespace axisbench::bench
