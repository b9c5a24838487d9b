#pragma once
// The accelerometer's angle about the pivot as a second, drift-free reading of the rig angle:
// the lever-arm correction shared by the session's tilt monitor and drift watch and by the
// controller's optional angle aiding (control.angle_aiding, beyond the paper), and the aiding's
// complementary gain. Pure computation.

#include <algorithm>
#include <cmath>
#include <numbers>

namespace axisbench::control {

/// Standard gravity, m/s^2 (the emulator's kGravity).
inline constexpr double kStandardGravity = 9.80665;

/// The accelerometer angle with the lever-arm term removed: an accelerometer `lever_arm_m`
/// above the pivot also reads the tangential acceleration h alpha as a tilt of -h alpha / g,
/// which is put back here. `angular_accel_rad_s2` (the predictor's, over the interval the
/// samples cover) is first bounded by +-max_accel_rad_s2 (what the motors can give): a
/// predictor whose disturbance estimate runs away must not make up a tilt the accelerometer
/// does not read.
inline double lever_arm_free_angle(double accel_angle_rad, double lever_arm_m,
                                   double angular_accel_rad_s2, double max_accel_rad_s2) {
  const double alpha = std::clamp(angular_accel_rad_s2, -max_accel_rad_s2, max_accel_rad_s2);
  return accel_angle_rad + lever_arm_m * alpha / kStandardGravity;
}

/// Aiding of the angle estimate x1 toward the accelerometer angle (off = paper eq. 14).
struct AngleAiding {
  bool enabled = false;
  /// Crossover of the complementary correction, Hz: below it the accelerometer sets the angle
  /// (no drift), above it the gyro (vibration rejected).
  double crossover_hz = 0.05;
  double lever_arm_m = 0.0;  ///< the accelerometer's height above the pivot (imu.lever_arm_m)
};

/// The per-step gain of the complementary correction x1 += k (accel angle - x1): the pole of
/// the first-order high-pass on the gyro path at crossover_hz, k = 1 - exp(-2 pi f_c T).
inline double aiding_gain(double crossover_hz, double step_s) {
  return 1.0 - std::exp(-2.0 * std::numbers::pi * crossover_hz * step_s);
}

}  // namespace axisbench::control
