#pragma once
// Physics of the mono-axial rig: a rigid body on a one-axis pivot with inertia J, motors as
// first-order thrust lags (pole p) with thrust limits, bearing friction (viscous and Coulomb),
// a pendulum torque from a CoG offset, a constant thrust-imbalance torque, scripted disturbance
// torques and mechanical stops. Integrated with RK4 at a fixed step. The parameters are
// immutable; the state is a plain struct the caller owns.

#include <array>
#include <cstdint>
#include <vector>

#include "axisbench/control/axis_model.hpp"
#include "axisbench/devices/mixer.hpp"

namespace axisbench::emulator {

inline constexpr double kGravity = 9.80665;

/// A scripted disturbance torque: `torque_nm` from `start_s` on, for `duration_s` (infinite for a
/// step).
struct TorqueEvent {
  double torque_nm = 0.0;
  double start_s = 0.0;
  double duration_s = -1.0;  ///< < 0: never ends
  double at(double t_s) const {
    if (t_s < start_s) return 0.0;
    if (duration_s >= 0.0 && t_s >= start_s + duration_s) return 0.0;
    return torque_nm;
  }
};

struct RigParams {
  double inertia = 0.04;        ///< kg m^2 about the pivot
  double actuator_pole = 13.8;  ///< rad/s, each motor's thrust lag
  double mass_kg = 2.5;
  double cog_offset_m = 0.0;        ///< CoG below the pivot (> 0: stable pendulum)
  double viscous_friction = 0.002;  ///< N m per rad/s
  double coulomb_friction_nm = 0.004;
  double imbalance_nm = 0.0;     ///< constant torque (e.g. unequal props)
  double stop_angle_rad = 0.7;   ///< mechanical stops at +-this angle
  double plant_step_s = 0.0005;  ///< RK4 step
  double initial_angle_rad = 0.0;
  devices::MixerParams motors;  ///< geometry, thrust curve, ESC resolution
  std::vector<TorqueEvent> disturbances;

  /// m g l of the pendulum term.
  double pendulum_mgl_nm() const { return mass_kg * kGravity * cog_offset_m; }
};

struct RigState {
  double t_s = 0.0;
  double angle_rad = 0.0;
  double rate_rad_s = 0.0;
  std::array<double, devices::kMaxMotors> thrust_n{};  ///< actual motor thrusts
  bool held = true;  ///< clamped still (on the rig's lock) until released
};

/// The torques acting at one instant, for the truth log.
struct RigTorques {
  double motor_nm = 0.0;        ///< differential thrust
  double disturbance_nm = 0.0;  ///< everything else: imbalance, script, friction, pendulum
  double angular_accel = 0.0;
};

class RigModel {
 public:
  /// Throws std::invalid_argument naming the parameter when out of range.
  explicit RigModel(const RigParams& params);

  const RigParams& params() const { return params_; }
  const devices::Mixer& motors() const { return mixer_; }

  RigState initial_state() const;

  /// Torques at `state` with motor thrust targets irrelevant (thrusts are states).
  RigTorques torques(const RigState& state) const;

  /// Advances `state` by one step of params().plant_step_s with the motors' thrust targets
  /// held constant over the step: thrusts exactly (first-order lag), angle and rate by RK4.
  /// While held, angle and rate stay put.
  void step(RigState& state, const std::array<double, devices::kMaxMotors>& thrust_target_n) const;

 private:
  double disturbance_nm(double t_s, double angle, double rate) const;

  RigParams params_;
  devices::Mixer mixer_;
  control::PendulumTorque pendulum_;
  double decay_step_;       ///< e^(-p h): the thrust gap left after one plant step
  double decay_half_step_;  ///< e^(-p h / 2)
};

}  // namespace axisbench::emulator
