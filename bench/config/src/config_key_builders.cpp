// The key builders: one ConfigKey per kind of value (number, integer, choice, array, ...), each
// reading its TOML node into a Config field with the range check and the error text of its kind.

#include <algorithm>
#include <cmath>
#include <sstream>

#include <fmt/format.h>

#include "config_internal.hpp"

namespace axisbench::bench::detail {
ConfigKey with_help(ConfigKey key, std::string help) {
  key.help = std::move(help);
  return key;
}

std::string describe_node(const toml::node& node) {
  std::ostringstream out;
  switch (node.type()) {
    case toml::node_type::string:
      out << "string \"" << *node.value<std::string>() << '"';
      break;
    case toml::node_type::table:
      out << "a table";
      break;
    case toml::node_type::array:
      out << "an array";
      break;
    case toml::node_type::boolean:
      out << "boolean " << (*node.value<bool>() ? "true" : "false");
      break;
    default:
      node.visit([&out](const auto& value) { out << value; });
      break;
  }
  return out.str();
}

namespace {

std::string range_text(double lo, double hi) { return fmt::format("[{:g}, {:g}]", lo, hi); }

// The error of a value of the wrong kind: "config key 'k' must be <allowed>, got <value>".
ConfigError wrong_kind(const std::string& name, const std::string& allowed,
                       const toml::node& node) {
  return ConfigError(
      name, fmt::format("config key '{}' must be {}, got {}", name, allowed, describe_node(node)));
}

// How many elements an array key takes; `count_words` ("3 numbers") names the count in the
// error of an array of another size, or is "" for keys whose error is wrong_kind's.
struct ArrayCount {
  std::size_t min = 1, max = 1;
  std::string count_words;
};

// The elements of the array `node`, each read by `element(node, index)` (nullopt: refused with
// the element's error; it may throw its own). Throws the array keys' errors, naming `name` and
// `allowed`.
template <typename T, typename Element>
std::vector<T> read_array(const std::string& name, const std::string& allowed,
                          const toml::node& node, const ArrayCount& count, Element element) {
  const toml::array* array = node.as_array();
  const bool count_ok =
      array != nullptr && array->size() >= count.min && array->size() <= count.max;
  if (array == nullptr || (!count_ok && count.count_words.empty()))
    throw wrong_kind(name, allowed, node);
  if (!count_ok) {
    throw ConfigError(
        name, fmt::format("config key '{}' needs {}, got an array of {}; it must be {}", name,
                          count.count_words, array->size(), allowed));
  }
  std::vector<T> values;
  for (std::size_t i = 0; i < array->size(); ++i) {
    const std::optional<T> value = element(*array->get(i), i);
    if (!value) {
      throw ConfigError(name, fmt::format("config key '{}': element {} is {}; must be {}", name, i,
                                          describe_node(*array->get(i)), allowed));
    }
    values.push_back(*value);
  }
  return values;
}

}  // namespace

std::optional<double> as_number(const toml::node& node) {
  // + 0.0 makes a negative zero 0: config_to_toml writes -0.0 as "-0", an integer, which reads
  // back as +0, so the dump of a -0.0 would not be its own fixed point.
  if (node.is_floating_point() || node.is_integer()) return *node.value<double>() + 0.0;
  return std::nullopt;
}

std::optional<std::int64_t> as_integer(const toml::node* node) {
  if (node == nullptr || !node->is_integer()) return std::nullopt;
  return node->value<std::int64_t>();
}

ConfigKey real_key(std::string name, double& target, double lo, double hi) {
  ConfigKey key;
  key.allowed = "a number in " + range_text(lo, hi);
  key.assign = [&target, lo, hi, name, allowed = key.allowed](const toml::node& node) {
    const auto number = as_number(node);
    if (!number) throw wrong_kind(name, allowed, node);
    if (!(std::isfinite(*number) && *number >= lo && *number <= hi)) {
      throw ConfigError(name, fmt::format("config key '{}' = {:g} is out of range {}", name,
                                          *number, range_text(lo, hi)));
    }
    target = *number;
  };
  key.value = [&target] { return nlohmann::json(target); };
  key.toml_value = [&target] { return fmt::format("{}", target); };
  key.name = std::move(name);
  key.lo = lo;
  key.hi = hi;
  return key;
}

template <typename Int>
ConfigKey integer_key(std::string name, Int& target, std::int64_t lo, std::int64_t hi) {
  ConfigKey key;
  key.allowed = fmt::format("an integer in [{}, {}]", lo, hi);
  key.assign = [&target, lo, hi, name, allowed = key.allowed](const toml::node& node) {
    if (!node.is_integer()) throw wrong_kind(name, allowed, node);
    const std::int64_t v = *node.value<std::int64_t>();
    if (v < lo || v > hi) {
      throw ConfigError(
          name, fmt::format("config key '{}' = {} is out of range [{}, {}]", name, v, lo, hi));
    }
    target = static_cast<Int>(v);
  };
  key.value = [&target] { return nlohmann::json(target); };
  key.toml_value = [&target] { return fmt::format("{}", target); };
  key.name = std::move(name);
  key.lo = static_cast<double>(lo);
  key.hi = static_cast<double>(hi);
  return key;
}

template ConfigKey integer_key<int>(std::string, int&, std::int64_t, std::int64_t);
template ConfigKey integer_key<std::int64_t>(std::string, std::int64_t&, std::int64_t,
                                             std::int64_t);

ConfigKey choice_key_with(std::string name, std::vector<std::string> choices,
                          std::function<void(std::size_t)> choose,
                          std::function<std::string()> chosen) {
  ConfigKey key;
  std::string list;
  for (const auto& c : choices) list += (list.empty() ? "" : ", ") + c;
  key.allowed = "one of: " + list;
  key.assign = [choices, choose, name, allowed = key.allowed](const toml::node& node) {
    const auto text = node.value<std::string>();
    if (!node.is_string() || !text) throw wrong_kind(name, allowed, node);
    const auto found = std::find(choices.begin(), choices.end(), *text);
    if (found == choices.end()) {
      throw ConfigError(name,
                        fmt::format("config key '{}' = '{}' is not {}", name, *text, allowed));
    }
    choose(static_cast<std::size_t>(found - choices.begin()));
  };
  key.value = [chosen] { return nlohmann::json(chosen()); };
  key.toml_value = [chosen] { return fmt::format("\"{}\"", chosen()); };
  key.name = std::move(name);
  return key;
}

ConfigKey choice_key(std::string name, std::string& target, std::vector<std::string> choices) {
  auto choose = [&target, choices](std::size_t i) { target = choices[i]; };
  return choice_key_with(std::move(name), std::move(choices), choose, [&target] { return target; });
}

namespace {

template <std::size_t N>
ConfigKey real_array_key(std::string name, std::array<double, N>& target, double lo, double hi,
                         bool open_interval, const char* note = "") {
  ConfigKey key;
  const std::string interval =
      open_interval ? fmt::format("({:g}, {:g})", lo, hi) : range_text(lo, hi);
  key.allowed = fmt::format("an array of {} numbers in {}{}", N, interval, note);
  key.assign = [&target, lo, hi, open_interval, name,
                allowed = key.allowed](const toml::node& node) {
    const auto inside = [&](const toml::node& element, std::size_t) -> std::optional<double> {
      const auto number = as_number(element);
      if (number && std::isfinite(*number) &&
          (open_interval ? (*number > lo && *number < hi) : (*number >= lo && *number <= hi)))
        return number;
      return std::nullopt;
    };
    const auto values =
        read_array<double>(name, allowed, node, {N, N, fmt::format("{} numbers", N)}, inside);
    std::copy(values.begin(), values.end(), target.begin());
  };
  key.value = [&target] { return nlohmann::json(target); };
  key.toml_value = [&target] { return fmt::format("[{}]", fmt::join(target, ", ")); };
  key.name = std::move(name);
  return key;
}

}  // namespace

// The two keys of one loop's eigenvalues: `control.<loop>_bandwidth` (rad/s) and
// `control.<loop>_gamma` (per step). Assigning either sets the form; each shows the other's
// value derived at the configured step.
template <std::size_t N>
void add_eigenvalue_keys(std::vector<ConfigKey>& k, const std::string& loop, Eigenvalues<N>& ev,
                         const double& step_s) {
  constexpr const char* kGammaNote =
      " (complementary eigenvalues: 1 - gamma strictly inside the unit circle)";
  ConfigKey bandwidth =
      real_array_key("control." + loop + "_bandwidth", ev.bandwidth_rad_s, 0.0, 1e4, true);
  bandwidth.assign = [inner = bandwidth.assign, &ev](const toml::node& node) {
    inner(node);
    ev.form = EigenvalueForm::kBandwidth;
  };
  bandwidth.value = [&ev, &step_s] {
    nlohmann::json out = nlohmann::json::array();
    for (double w : ev.bandwidths(step_s))
      out.push_back(std::isfinite(w) ? nlohmann::json(w) : nullptr);
    return out;
  };
  // A gamma in (1, 2) is a negative eigenvalue 1 - gamma: no real bandwidth gives it (only a
  // printed comment shows a derived value, so "none" and the reason are said in words).
  bandwidth.toml_value = [&ev, &step_s] {
    std::vector<std::string> words;
    bool none = false;
    for (double w : ev.bandwidths(step_s)) {
      none = none || !std::isfinite(w);
      words.push_back(std::isfinite(w) ? fmt::format("{}", w) : std::string("none"));
    }
    return fmt::format("[{}]{}", fmt::join(words, ", "),
                       none ? " (none: a gamma in (1, 2), a negative eigenvalue 1 - gamma, has no "
                              "real bandwidth)"
                            : "");
  };
  bandwidth.derived = [&ev] { return ev.form != EigenvalueForm::kBandwidth; };
  bandwidth.help = fmt::format(
      "The {} loop's eigenvalues as continuous-time bandwidths, rad/s: gamma = 1 - exp(-w "
      "control.step_s), so the loop is the same at any step (default: Table 1's gammas at "
      "20 ms). Give this or control.{}_gamma, not both.",
      loop, loop);
  ConfigKey gamma =
      real_array_key("control." + loop + "_gamma", ev.gamma, 0.0, 2.0, true, kGammaNote);
  gamma.assign = [inner = gamma.assign, &ev](const toml::node& node) {
    inner(node);
    ev.form = EigenvalueForm::kPerStep;
  };
  gamma.value = [&ev, &step_s] { return nlohmann::json(ev.gammas(step_s)); };
  gamma.toml_value = [&ev, &step_s] {
    return fmt::format("[{}]", fmt::join(ev.gammas(step_s), ", "));
  };
  gamma.derived = [&ev] { return ev.form != EigenvalueForm::kPerStep; };
  gamma.help = fmt::format(
      "The {} loop's eigenvalues per step (paper Table 1's form): they describe a different "
      "loop at another control.step_s. Give this or control.{}_bandwidth, not both; when "
      "not given, derived from the bandwidths.",
      loop, loop);
  k.push_back(std::move(bandwidth));
  k.push_back(std::move(gamma));
}

template void add_eigenvalue_keys<3>(std::vector<ConfigKey>&, const std::string&, Eigenvalues<3>&,
                                     const double&);
template void add_eigenvalue_keys<4>(std::vector<ConfigKey>&, const std::string&, Eigenvalues<4>&,
                                     const double&);

ConfigKey bool_key(std::string name, bool& target) {
  ConfigKey key;
  key.allowed = "true or false";
  key.assign = [&target, name](const toml::node& node) {
    if (!node.is_boolean()) {
      throw ConfigError(name, fmt::format("config key '{}' must be true or false, got {}", name,
                                          describe_node(node)));
    }
    target = *node.value<bool>();
  };
  key.value = [&target] { return nlohmann::json(target); };
  key.toml_value = [&target] { return std::string(target ? "true" : "false"); };
  key.name = std::move(name);
  return key;
}

ConfigKey text_key(std::string name, std::string& target) {
  ConfigKey key;
  key.allowed = "a string";
  key.assign = [&target, name](const toml::node& node) {
    if (!node.is_string()) {
      throw ConfigError(
          name, fmt::format("config key '{}' must be a string, got {}", name, describe_node(node)));
    }
    target = *node.value<std::string>();
  };
  key.value = [&target] { return nlohmann::json(target); };
  // Not JSON's quoting, used before: it leaves U+007F raw, which a TOML string may not hold
  // (fuzz_config_text's fourth crash).
  key.toml_value = [&target] { return toml_quoted(target); };
  key.name = std::move(name);
  return key;
}

ConfigKey integer_array_key(std::string name, std::vector<std::int64_t>& target, std::int64_t lo,
                            std::int64_t hi, std::size_t max_count) {
  ConfigKey key;
  key.allowed = fmt::format("an array of 1 to {} integers in [{}, {}]", max_count, lo, hi);
  key.assign = [&target, lo, hi, max_count, name, allowed = key.allowed](const toml::node& node) {
    const auto inside = [lo, hi](const toml::node& element,
                                 std::size_t) -> std::optional<std::int64_t> {
      const auto value = as_integer(&element);
      if (value && *value >= lo && *value <= hi) return value;
      return std::nullopt;
    };
    target = read_array<std::int64_t>(
        name, allowed, node, {1, max_count, fmt::format("1 to {} integers", max_count)}, inside);
  };
  key.value = [&target] { return nlohmann::json(target); };
  key.toml_value = [&target] { return fmt::format("[{}]", fmt::join(target, ", ")); };
  key.name = std::move(name);
  return key;
}

namespace {

// A unique ID: "" (not bound) or 32 hex digits.
void check_unique_id_text(const std::string& name, const std::string& text, const char* which) {
  if (!text.empty() && !rigbus::parse_unique_id(text)) {
    throw ConfigError(name, fmt::format("config key '{}'{}: \"{}\" is not a unique ID; must be "
                                        "\"\" (bound by node ID only) or 32 hex digits",
                                        name, which, text));
  }
}

}  // namespace

ConfigKey unique_id_key(std::string name, std::string& target) {
  ConfigKey key = text_key(name, target);
  key.allowed = "a string: \"\" or a unique ID of 32 hex digits";
  key.assign = [&target, name](const toml::node& node) {
    if (!node.is_string()) {
      throw ConfigError(
          name, fmt::format("config key '{}' must be a string, got {}", name, describe_node(node)));
    }
    const std::string text = *node.value<std::string>();
    check_unique_id_text(name, text, "");
    target = text;
  };
  return key;
}

ConfigKey unique_id_array_key(std::string name, std::vector<std::string>& target,
                              std::size_t max_count) {
  ConfigKey key;
  key.allowed = fmt::format(
      "a string list of 0 to {} entries, each \"\" or a unique ID of 32 hex digits", max_count);
  key.assign = [&target, max_count, name, allowed = key.allowed](const toml::node& node) {
    const auto unique_id = [&name](const toml::node& element,
                                   std::size_t i) -> std::optional<std::string> {
      if (!element.is_string()) return std::nullopt;
      std::string text = *element.value<std::string>();
      check_unique_id_text(name, text, fmt::format(" element {}", i).c_str());
      return text;
    };
    target = read_array<std::string>(name, allowed, node, {0, max_count, ""}, unique_id);
  };
  key.value = [&target] { return nlohmann::json(target); };
  key.toml_value = [&target] { return nlohmann::json(target).dump(); };
  key.name = std::move(name);
  return key;
}

// true, false, or an array of 1..max_count booleans (one per motor).
ConfigKey bool_or_bool_array_key(std::string name, std::vector<std::uint8_t>& target,
                                 std::size_t max_count) {
  ConfigKey key;
  key.allowed =
      fmt::format("true or false, or a list of 1 to {} booleans (one per ESC)", max_count);
  key.assign = [&target, max_count, name, allowed = key.allowed](const toml::node& node) {
    if (node.is_boolean()) {
      target = {static_cast<std::uint8_t>(*node.value<bool>() ? 1 : 0)};
      return;
    }
    const auto flag = [](const toml::node& element, std::size_t) -> std::optional<std::uint8_t> {
      if (!element.is_boolean()) return std::nullopt;
      return static_cast<std::uint8_t>(*element.value<bool>() ? 1 : 0);
    };
    target = read_array<std::uint8_t>(name, allowed, node, {1, max_count, ""}, flag);
  };
  key.value = [&target] {
    if (target.size() == 1) return nlohmann::json(target[0] != 0);
    nlohmann::json list = nlohmann::json::array();
    for (std::uint8_t b : target) list.push_back(b != 0);
    return list;
  };
  key.toml_value = [&target] {
    if (target.size() == 1) return std::string(target[0] ? "true" : "false");
    std::vector<std::string> words;
    for (std::uint8_t b : target) words.emplace_back(b != 0 ? "true" : "false");
    return fmt::format("[{}]", fmt::join(words, ", "));
  };
  key.name = std::move(name);
  return key;
}

}  // namespace axisbench::bench::detail
