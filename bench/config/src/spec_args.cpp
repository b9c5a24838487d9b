#include "axisbench/config/spec_args.hpp"

#include <charconv>
#include <cmath>
#include <stdexcept>
#include <utility>

#include <fmt/format.h>

namespace axisbench::bench {

SpecArgs::SpecArgs(std::string_view args, Refuse refuse) : refuse_(std::move(refuse)) {
  std::string_view rest = args;
  while (!rest.empty()) {
    const auto comma = rest.find(',');
    const std::string_view item = rest.substr(0, comma);
    const auto eq = item.find('=');
    if (eq == std::string_view::npos) this->refuse("'" + std::string(item) + "' is not key=value");
    double value = 0.0;
    const std::string_view text = item.substr(eq + 1);
    const auto [ptr, ec] = std::from_chars(text.data(), text.data() + text.size(), value);
    if (text.empty() || ec != std::errc() || ptr != text.data() + text.size() ||
        !std::isfinite(value)) {
      this->refuse("'" + std::string(text) + "' is not a number");
    }
    const std::string key(item.substr(0, eq));
    if (!values_.emplace(key, value).second) this->refuse("'" + key + "=' is given twice");
    rest = comma == std::string_view::npos ? std::string_view{} : rest.substr(comma + 1);
  }
}

void SpecArgs::refuse(const std::string& why) const {
  refuse_(why);
  throw std::invalid_argument(why);  // a Refuse that returned: still never go on
}

double SpecArgs::take(const char* key, std::optional<double> fallback) {
  const auto it = values_.find(key);
  if (it == values_.end()) {
    if (!fallback) refuse(std::string("missing '") + key + "='");
    return *fallback;
  }
  const double value = it->second;
  values_.erase(it);
  return value;
}

double SpecArgs::take(const char* key, double lo, double hi, const char* unit,
                      std::optional<double> fallback) {
  const bool given = values_.contains(key);
  const double value = take(key, fallback);
  if (given && !(value >= lo && value <= hi)) {
    refuse(fmt::format("{}={:g} is out of range [{:g}, {:g}] {}", key, value, lo, hi, unit));
  }
  return value;
}

void SpecArgs::refuse_unexpected() const {
  if (!values_.empty()) refuse("unexpected '" + values_.begin()->first + "='");
}

}  // namespace axisbench::bench
