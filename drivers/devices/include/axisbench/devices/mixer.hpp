#pragma once
// The mixer: a torque command about the pivot becomes per-motor thrusts around a base thrust,
// then ESC raw commands through the thrust curve, clamped and quantized. The same thrust curve
// and quantization serve the emulated ESCs, so bench and emulator agree by construction.

#include <array>
#include <cstdint>
#include <string_view>

namespace axisbench::devices {

inline constexpr int kMaxMotors = 4;
/// Full-scale value of a DroneCAN esc.RawCommand entry (int14, positive half).
inline constexpr int kRawCommandMax = 8191;

enum class MixerGeometry {
  kPlusPair,  ///< two motors on the rig's axis, at +-arm
  kXQuad,     ///< four motors at 45 degrees: two on each side, at +-arm/sqrt(2)
};

/// Parses "plus" or "x"; throws std::invalid_argument listing them otherwise.
MixerGeometry parse_geometry(std::string_view text);
std::string_view geometry_name(MixerGeometry geometry);

/// Static thrust of one motor against its normalised throttle c in [0, 1]:
/// F = F_max * (a c^2 + (1 - a) c), with a = quadratic_fraction in [0, 1].
struct ThrustCurve {
  double max_thrust_n = 10.0;
  double quadratic_fraction = 0.8;

  double thrust_n(double throttle) const;
  /// Inverse of thrust_n, the thrust clamped to [0, max_thrust_n] first.
  double throttle(double thrust_n) const;
};

struct MixerParams {
  MixerGeometry geometry = MixerGeometry::kPlusPair;
  double inter_axis_m = 0.5;  ///< distance between opposite motors; the arm is half of it
  double base_thrust_n = 4.0;
  ThrustCurve curve;
  int command_bits = 12;  ///< ESC command resolution
};

struct MixerOutput {
  std::array<std::int16_t, kMaxMotors> raw{};  ///< RawCommand values, 0..kRawCommandMax
  std::array<double, kMaxMotors> thrust_n{};   ///< static thrust those values give
  double applied_torque_nm = 0.0;              ///< torque of those thrusts about the pivot
  bool clipped = false;                        ///< a motor hit 0 or max thrust
};

class Mixer {
 public:
  /// Throws std::invalid_argument naming the parameter when out of range.
  explicit Mixer(const MixerParams& params);

  int motor_count() const { return motor_count_; }
  /// Moment arm of each motor about the pivot, signed: torque = sum(arm_k * F_k).
  double moment_arm_m(int motor) const { return arms_[static_cast<std::size_t>(motor)]; }
  const MixerParams& params() const { return params_; }

  /// Mixes `torque_nm` around `base_fraction` (0..1, for spool ramps) times the base thrust.
  /// Never allocates; non-finite torque is treated as zero.
  MixerOutput mix(double torque_nm, double base_fraction = 1.0) const;

  /// The largest |torque| mix() gives around `base_fraction` (0..1) of the base thrust with
  /// no motor asked below 0 or above max thrust: each motor's headroom (to 0 and to max, the
  /// smaller) over its share of the torque, the least-norm split's arm_k / sum(arm^2); the
  /// smallest over the motors. Zero at zero base thrust.
  double torque_authority_nm(double base_fraction = 1.0) const;

  /// All motors commanded off.
  MixerOutput zero() const;

  /// ESC side: raw command to throttle after the ESC's own quantization to `command_bits`.
  double throttle_of_raw(int raw) const;
  /// Static thrust the ESC produces for a raw command.
  double thrust_of_raw(int raw) const { return params_.curve.thrust_n(throttle_of_raw(raw)); }
  /// Torque of a set of motor thrusts about the pivot.
  double torque_of(const std::array<double, kMaxMotors>& thrust_n) const;

 private:
  std::int16_t quantize(double throttle) const;

  MixerParams params_;
  int motor_count_;
  std::array<double, kMaxMotors> arms_{};
  double arm_sq_ = 0.0;  ///< sum of arm_k^2 over the motors
  double levels_;
};

}  // namespace axisbench::devices
