#include "axisbench/session/excitation.hpp"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <map>
#include <numbers>
#include <optional>
#include <stdexcept>
#include <string_view>

#include <fmt/format.h>

#include "axisbench/config/spec_args.hpp"

namespace axisbench::bench {
namespace {

[[noreturn]] void refuse_spec(const std::string& spec, const std::string& why) {
  throw std::invalid_argument("excitation '" + spec + "': " + why + "; accepted forms:\n" +
                              Excitation::forms());
}

// The +-1 levels of a 16-bit maximal-length LFSR (taps 16, 14, 13, 11): its whole period.
std::vector<signed char> prbs_sequence() {
  std::vector<signed char> sequence;
  std::uint16_t lfsr = 0xACE1u;
  for (int i = 0; i < 65535; ++i) {
    const std::uint16_t bit =
        static_cast<std::uint16_t>(((lfsr >> 0) ^ (lfsr >> 2) ^ (lfsr >> 3) ^ (lfsr >> 5)) & 1u);
    lfsr = static_cast<std::uint16_t>((lfsr >> 1) | (bit << 15));
    sequence.push_back((lfsr & 1u) ? 1 : -1);
  }
  return sequence;
}

}  // namespace

const char* Excitation::forms() {
  return "  multisine:amp=A,f0=F0,f1=F1[,n=N]   N log-spaced sines in [F0, F1] Hz, peak A N m\n"
         "  prbs:amp=A,band=F                    +-A N m, a new random level every 1/(2F) s";
}

Excitation Excitation::parse(const std::string& spec) {
  Excitation e;
  e.spec_ = spec;
  const auto colon = spec.find(':');
  if (colon == std::string::npos) refuse_spec(spec, "missing ':'");
  const std::string kind = spec.substr(0, colon);
  SpecArgs args(std::string_view(spec).substr(colon + 1),
                [&spec](const std::string& why) { refuse_spec(spec, why); });
  auto take = [&](const char* key, std::optional<double> fallback = std::nullopt) {
    return args.take(key, fallback);
  };
  // Bounds before any use: the torque range of control.torque_limit_nm, frequencies up to the
  // Nyquist frequency of the shortest control step (check_excitation compares with the config).
  auto within = [&spec](const char* key, double v, double lo, double hi, const char* unit) {
    if (!(v >= lo && v <= hi)) {
      refuse_spec(spec,
                  fmt::format("{}={:g} is out of range [{:g}, {:g}] {}", key, v, lo, hi, unit));
    }
    return v;
  };
  e.amplitude_ = take("amp");
  if (!(e.amplitude_ > 0.0)) refuse_spec(spec, "amp must be > 0");
  within("amp", e.amplitude_, 0.0, 20.0, "N m");
  if (kind == "multisine") {
    const double f0 = within("f0", take("f0"), 0.01, 500.0, "Hz");
    const double f1 = within("f1", take("f1"), 0.01, 500.0, "Hz");
    const double n_value = take("n", 10.0);
    if (!(n_value >= 1 && n_value <= 200 && n_value == std::floor(n_value)))
      refuse_spec(spec, fmt::format("n={:g} must be an integer in [1, 200]", n_value));
    const int n = static_cast<int>(n_value);
    if (!(f0 > 0.0 && f1 > f0)) refuse_spec(spec, "need 0 < f0 < f1");
    for (int k = 0; k < n; ++k) {
      e.frequencies_.push_back(n == 1 ? f0
                                      : f0 * std::pow(f1 / f0, static_cast<double>(k) / (n - 1)));
      e.phases_.push_back(-std::numbers::pi * k * (k - 1) / n);  // Schroeder: a low crest factor
    }
    // Normalise the sum's peak over a long window, so the excitation peaks at the amplitude.
    e.scale_ = 1.0;
    const double amplitude = e.amplitude_;
    e.amplitude_ = 1.0;
    double peak = 0.0;
    for (double t = 0.0; t < 4.0 / f0; t += 0.001) peak = std::max(peak, std::abs(e.at(t)));
    e.amplitude_ = amplitude;
    e.scale_ = peak > 0 ? 1.0 / peak : 1.0;
  } else if (kind == "prbs") {
    e.prbs_ = true;
    const double band = take("band");
    if (!(band > 0.0)) refuse_spec(spec, "band must be > 0");
    within("band", band, 0.0, 500.0, "Hz");
    e.chip_s_ = 1.0 / (2.0 * band);
    e.sequence_ = prbs_sequence();
  } else {
    refuse_spec(spec, "unknown excitation '" + kind + "'");
  }
  args.refuse_unexpected();
  return e;
}

double Excitation::at(double t_s) const {
  if (t_s < 0.0) return 0.0;
  if (prbs_) {
    const auto chip = static_cast<std::size_t>(t_s / chip_s_) % sequence_.size();
    return amplitude_ * sequence_[chip];
  }
  double sum = 0.0;
  for (std::size_t k = 0; k < frequencies_.size(); ++k) {
    sum += std::sin(2.0 * std::numbers::pi * frequencies_[k] * t_s + phases_[k]);
  }
  return amplitude_ * scale_ * sum;
}

double Excitation::max_frequency_hz() const {
  if (prbs_) return 1.0 / (2.0 * chip_s_);
  return frequencies_.empty() ? 0.0 : *std::max_element(frequencies_.begin(), frequencies_.end());
}

}  // namespace axisbench::bench
