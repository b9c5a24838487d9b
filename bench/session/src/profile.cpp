#include "axisbench/session/profile.hpp"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <map>
#include <numbers>
#include <optional>
#include <stdexcept>
#include <vector>

#include <fmt/format.h>

#include "axisbench/config/spec_args.hpp"

namespace axisbench::bench {
namespace {

[[noreturn]] void refuse(std::string_view spec, const std::string& why) {
  throw std::invalid_argument("profile '" + std::string(spec) + "': " + why +
                              "; accepted forms:\n" + std::string(Profile::forms()));
}

// What a parameter may be: an angle (rad), a time (s) or a frequency (Hz). Angles stay within
// the largest stop angle a rig may have (rig.stop_angle_rad <= 3.1), times within the longest
// run, frequencies within the Nyquist frequency of the shortest control step (1 ms); the session
// checks then compare with the configured limits.
struct Bound {
  double lo, hi;
  const char* unit;
};
constexpr Bound kAngle{-Profile::kMaxAngleRad, Profile::kMaxAngleRad, "rad"};
constexpr Bound kTime{0.0, Profile::kMaxTimeS, "s"};
constexpr Bound kFrequency{0.0, Profile::kMaxFrequencyHz, "Hz"};

}  // namespace

std::string default_profile_spec(control::ControllerKind controller,
                                 double tracking_error_limit_rad) {
  constexpr double kHigh = 0.1;
  const double high = controller == control::ControllerKind::kAdrcEmc
                          ? kHigh
                          : std::min(kHigh, 0.5 * tracking_error_limit_rad);
  return fmt::format("square:low=0,high={:g},period=4", high);
}

std::string_view Profile::forms() {
  return "  hold:value=V                     constant V rad\n"
         "  step:amp=A,at=T                  A rad from T s on\n"
         "  square:low=L,high=H,period=P     L then H, each for half of P s\n"
         "  sine:amp=A,freq=F                A sin(2 pi F t)\n"
         "  chirp:amp=A,f0=F0,f1=F1[,dur=D]  sweep F0 -> F1 Hz over D s";
}

Profile Profile::parse(std::string_view spec, double session_duration_s) {
  const auto colon = spec.find(':');
  const std::string name(spec.substr(0, colon));
  SpecArgs args(colon == std::string_view::npos ? std::string_view{} : spec.substr(colon + 1),
                [spec](const std::string& why) { refuse(spec, why); });
  auto take = [&](const char* key, const Bound& bound,
                  std::optional<double> fallback = std::nullopt) {
    return args.take(key, bound.lo, bound.hi, bound.unit, fallback);
  };
  Profile p;
  p.spec_ = std::string(spec);
  if (name == "hold") {
    p.kind_ = Kind::kHold;
    p.a_ = take("value", kAngle, 0.0);
  } else if (name == "step") {
    p.kind_ = Kind::kStep;
    p.a_ = take("amp", kAngle);
    p.b_ = take("at", kTime);
  } else if (name == "square") {
    p.kind_ = Kind::kSquare;
    p.a_ = take("low", kAngle);
    p.b_ = take("high", kAngle);
    p.c_ = take("period", kTime);
    if (p.c_ <= 0.0) refuse(spec, "period must be > 0");
  } else if (name == "sine") {
    p.kind_ = Kind::kSine;
    p.a_ = take("amp", kAngle);
    p.b_ = take("freq", kFrequency);
  } else if (name == "chirp") {
    p.kind_ = Kind::kChirp;
    p.a_ = take("amp", kAngle);
    p.b_ = take("f0", kFrequency);
    p.c_ = take("f1", kFrequency);
    p.d_ = take("dur", kTime, session_duration_s);
    if (p.d_ <= 0.0) refuse(spec, "dur must be > 0");
  } else {
    refuse(spec, "unknown profile '" + name + "'");
  }
  args.refuse_unexpected();
  return p;
}

double Profile::at(double t_s) const {
  const double t = std::max(t_s - offset_s_, 0.0);
  switch (kind_) {
    case Kind::kHold:
      return a_;
    case Kind::kStep:
      return t >= b_ ? a_ : 0.0;
    case Kind::kSquare: {
      const double phase = std::fmod(t, c_);
      return phase < 0.5 * c_ ? a_ : b_;
    }
    case Kind::kSine:
      return a_ * std::sin(2.0 * std::numbers::pi * b_ * t);
    case Kind::kChirp: {
      const double tt = std::min(t, d_);
      return a_ * std::sin(2.0 * std::numbers::pi * (b_ * tt + 0.5 * (c_ - b_) * tt * tt / d_));
    }
  }
  return 0.0;
}

double Profile::peak_abs() const {
  switch (kind_) {
    case Kind::kHold:
    case Kind::kStep:
    case Kind::kSine:
    case Kind::kChirp:
      return std::abs(a_);
    case Kind::kSquare:
      return std::max(std::abs(a_), std::abs(b_));
  }
  return 0.0;
}

double Profile::max_frequency_hz() const {
  switch (kind_) {
    case Kind::kHold:
    case Kind::kStep:
      return 0.0;
    case Kind::kSquare:
      return 1.0 / c_;
    case Kind::kSine:
      return b_;
    case Kind::kChirp:
      return std::max(b_, c_);
  }
  return 0.0;
}

}  // namespace axisbench::bench
