#pragma once
// The one parser of "name:key=value,key=value" specs (target profiles, identification
// excitations): the values by key, each a finite number given once, taken one by one with
// their range, and anything left over refused.

#include <functional>
#include <map>
#include <optional>
#include <string>
#include <string_view>

namespace axisbench::bench {

class SpecArgs {
 public:
  /// Called with the reason a spec is refused; it must throw (the caller's exception names the
  /// spec and its accepted forms).
  using Refuse = std::function<void(const std::string& why)>;

  /// Parses `args` (the text after the ':'; empty for none). Refuses an item that is not
  /// key=value, a value that is not a finite number, a key given twice.
  SpecArgs(std::string_view args, Refuse refuse);

  /// Takes `key`'s value (removing it), or `fallback` when absent; refuses a missing key
  /// without fallback.
  double take(const char* key, std::optional<double> fallback = std::nullopt);
  /// The same, refusing a value outside [lo, hi] `unit` with the range in the reason.
  double take(const char* key, double lo, double hi, const char* unit,
              std::optional<double> fallback = std::nullopt);
  /// Refuses the first key no take() asked for.
  void refuse_unexpected() const;

 private:
  [[noreturn]] void refuse(const std::string& why) const;

  std::map<std::string, double> values_;
  Refuse refuse_;
};

}  // namespace axisbench::bench
