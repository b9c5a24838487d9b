#pragma once
// Target profiles: what the operator asks the axis to do, as a function of session time.
//   hold:value=V                  constant V rad (value defaults to 0)
//   step:amp=A,at=T               0 before T s, A rad after
//   square:low=L,high=H,period=P  L for the first half of each period, H for the second
//   sine:amp=A,freq=F             A sin(2 pi F t)
//   chirp:amp=A,f0=F0,f1=F1[,dur=D]  linear sweep from F0 to F1 Hz over D s (default: the
//                                   session's duration)
// Times are seconds from the session's start (the CSV's t_s).
// default_profile_spec() is the profile of a session that names none.

#include <string>
#include <string_view>

#include "axisbench/control/controller_kind.hpp"

namespace axisbench::bench {

class Profile {
 public:
  enum class Kind { kHold, kStep, kSquare, kSine, kChirp };
  // Bounds of the parameters parse() accepts (each spec key at most once): angles within
  // +-kMaxAngleRad, times in [0, kMaxTimeS], frequencies in [0, kMaxFrequencyHz] (the Nyquist
  // frequency of the shortest control step). The session checks compare with the config.
  static constexpr double kMaxAngleRad = 3.1;
  static constexpr double kMaxTimeS = 1e7;
  static constexpr double kMaxFrequencyHz = 500.0;

  /// Parses a spec; throws std::invalid_argument naming the spec and listing the accepted forms.
  /// `session_duration_s` is the chirp's default sweep time.
  static Profile parse(std::string_view spec, double session_duration_s);
  static std::string_view forms();

  /// Target angle at `t_s`, rad. Pure, cheap, allocation-free.
  double at(double t_s) const;

  /// The same profile started `offset_s` later (before that: its value at 0).
  Profile delayed(double offset_s) const {
    Profile p = *this;
    p.offset_s_ += offset_s;
    return p;
  }

  Kind kind() const { return kind_; }
  const std::string& spec() const { return spec_; }
  /// The largest |target| the profile asks for.
  double peak_abs() const;
  /// The highest frequency in the target, Hz (a square: 1 / period; hold and step: 0).
  double max_frequency_hz() const;

 private:
  Kind kind_ = Kind::kHold;
  std::string spec_;
  double a_ = 0.0, b_ = 0.0, c_ = 0.0, d_ = 0.0;  // meaning per kind, see parse()
  double offset_s_ = 0.0;
};

/// The profile of a session given none: a 0 -> 0.1 rad square wave of period 4 s for ADRC-EMC,
/// whose guidance reference starts at the angle the loop closes on and moves to the target
/// smoothly. A baseline (PID, LADRC) takes the target itself as its reference, so the loop
/// closing on the high level (the default session closes it at about 6 s, 2 s into a period)
/// and every step of the square are all tracking error at once: its high level is at most half
/// `tracking_error_limit_rad` (0.05 rad at the default 0.1), the step tune --search gives them.
std::string default_profile_spec(control::ControllerKind controller,
                                 double tracking_error_limit_rad);

}  // namespace axisbench::bench
