#pragma once
// What the config's source files share (not a public header): the key type and its builders,
// the key table, and the lookups by name.

#include <array>
#include <cstdint>
#include <functional>
#include <limits>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>
#include <toml++/toml.h>

#include "axisbench/config/config.hpp"

namespace axisbench::bench::detail {

struct ConfigKey {
  std::string name;
  std::string allowed;
  double lo = std::numeric_limits<double>::quiet_NaN();  // numbers and integers: the range
  double hi = std::numeric_limits<double>::quiet_NaN();
  std::function<void(const toml::node&)> assign;  // throws ConfigError
  std::function<nlohmann::json()> value;
  std::function<std::string()> toml_value;
  std::string help;  // what the key is, where its name alone could mislead; "" for most keys
  // Set for a key whose value may be derived from another key (an eigenvalue set's other form):
  // true when it is, and then config_to_toml writes it as a comment, not as a key to read back.
  std::function<bool()> derived;
};

// The builders (config_key_builders.cpp): each key reads into `target`, which must outlive it.
ConfigKey with_help(ConfigKey key, std::string help);
/// A TOML value in words for an error ("string \"x\"", "an array", "boolean true", "3").
std::string describe_node(const toml::node& node);
/// A number or an integer node as a double (a negative zero as 0); nullopt for any other node.
std::optional<double> as_number(const toml::node& node);
/// An integer node's value; nullopt for any other node. toml++'s value<int64_t>() of a floating
/// node casts it unchecked (undefined for 1e308), so a floating node is never converted.
std::optional<std::int64_t> as_integer(const toml::node* node);
ConfigKey real_key(std::string name, double& target, double lo, double hi);
/// Instantiated for int and std::int64_t.
template <typename Int>
ConfigKey integer_key(std::string name, Int& target, std::int64_t lo, std::int64_t hi);
ConfigKey choice_key(std::string name, std::string& target, std::vector<std::string> choices);
/// A choice among `choices` whose index goes to `choose`; `chosen` is the current text.
ConfigKey choice_key_with(std::string name, std::vector<std::string> choices,
                          std::function<void(std::size_t)> choose,
                          std::function<std::string()> chosen);
/// A choice among `values`, each written as `name_of(value)`, read into the enum `target`.
template <typename Enum, std::size_t N>
ConfigKey enum_key(std::string name, Enum& target, const std::array<Enum, N>& values,
                   std::string_view (*name_of)(Enum)) {
  std::vector<std::string> names;
  for (const Enum v : values) names.emplace_back(name_of(v));
  return choice_key_with(
      std::move(name), std::move(names), [&target, values](std::size_t i) { target = values[i]; },
      [&target, name_of] { return std::string(name_of(target)); });
}
/// Instantiated for 3 and 4 eigenvalues.
template <std::size_t N>
void add_eigenvalue_keys(std::vector<ConfigKey>& k, const std::string& loop, Eigenvalues<N>& ev,
                         const double& step_s);
ConfigKey bool_key(std::string name, bool& target);
ConfigKey text_key(std::string name, std::string& target);
ConfigKey integer_array_key(std::string name, std::vector<std::int64_t>& target, std::int64_t lo,
                            std::int64_t hi, std::size_t max_count);
ConfigKey unique_id_key(std::string name, std::string& target);
ConfigKey unique_id_array_key(std::string name, std::vector<std::string>& target,
                              std::size_t max_count);
ConfigKey bool_or_bool_array_key(std::string name, std::vector<std::uint8_t>& target,
                                 std::size_t max_count);

// The table and its lookups (config_keys.cpp).
/// Every key of `c`, in the config file's order, bound to `c`'s fields.
std::vector<ConfigKey> config_keys(Config& c);
/// The key called `name`; throws ConfigError for an unknown key, listing its section's keys.
ConfigKey& find_key(std::vector<ConfigKey>& keys, const std::string& name);
/// The key's current name: `name` itself, or the new name of an old one.
std::string current_name(const std::string& name);

}  // namespace axisbench::bench::detail
