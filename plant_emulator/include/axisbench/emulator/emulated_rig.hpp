#pragma once
// The whole emulated rig on one clock: physics, ESCs (raw command -> thrust target through the
// same thrust curve and quantization as the bench's mixer) and the IMU sampling at its rate.
// Time advances only through advance_to(); the caller owns the clock.

#include <cstdint>

#include "axisbench/emulator/imu_model.hpp"
#include "axisbench/emulator/rig_model.hpp"

namespace axisbench::emulator {

class EmulatedRig {
 public:
  /// Throws std::invalid_argument when the IMU period is not a whole number of plant steps.
  EmulatedRig(const RigParams& rig, const ImuParams& imu, std::uint64_t seed,
              double gyro_noise_factor = 1.0);

  /// New ESC commands, effective from now until the next call.
  void command(const std::array<std::int16_t, devices::kMaxMotors>& raw);
  /// Holds the rig still (as on its lock) or releases it.
  void set_held(bool held) { state_.held = held; }
  /// Lets the rig hold itself: resting on its lock while the mean motor thrust is below
  /// `thrust_n`, free above (how the rig behaves when nobody tells it about session phases, as
  /// over CAN). Zero: no lock, the rig is free from now on.
  void set_auto_hold(double thrust_n) {
    auto_hold_thrust_n_ = thrust_n;
    if (thrust_n <= 0.0) state_.held = false;
  }

  /// Integrates the physics up to `t_us`, calling `on_sample(const devices::ImuSample&)` for
  /// every IMU sample due on the way, in time order.
  template <typename OnSample>
  void advance_to(std::uint64_t t_us, OnSample&& on_sample) {
    while (now_us_ + plant_step_us_ <= t_us) {
      if (auto_hold_thrust_n_ > 0.0) update_auto_hold();
      model_.step(state_, thrust_target_);
      now_us_ += plant_step_us_;
      if (now_us_ >= next_sample_us_) {
        on_sample(make_sample());
        next_sample_us_ += imu_period_us_;
      }
    }
  }

  std::uint64_t now_us() const { return now_us_; }
  const RigState& state() const { return state_; }
  RigTorques torques() const { return model_.torques(state_); }
  const RigModel& model() const { return model_; }
  const ImuModel& imu() const { return imu_; }
  std::uint64_t imu_period_us() const { return imu_period_us_; }

 private:
  devices::ImuSample make_sample();
  void update_auto_hold();

  RigModel model_;
  ImuModel imu_;
  RigState state_;
  std::array<double, devices::kMaxMotors> thrust_target_{};
  std::array<std::int16_t, devices::kMaxMotors> raw_{};
  bool have_command_ = false;   ///< command() has run: thrust_target_ and mean_throttle_ hold
  double mean_throttle_ = 0.0;  ///< of raw_, over the motors
  std::uint64_t plant_step_us_;
  std::uint64_t imu_period_us_;
  std::uint64_t now_us_ = 0;
  std::uint64_t next_sample_us_;
  std::uint64_t last_sample_us_ = 0;
  double last_sample_angle_ = 0.0;
  double auto_hold_thrust_n_ = 0.0;
};

}  // namespace axisbench::emulator
