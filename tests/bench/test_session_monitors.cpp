// The session's monitors on their own, with hand-made inputs: each monitor trips on its own
// input with its reason, and the first in the order of precedence wins.

#include <cmath>
#include <limits>
#include <string>

#include <gtest/gtest.h>

#include "axisbench/session/session_monitors.hpp"

namespace axisbench::bench {
namespace {

// A healthy step of the default config's rig (two ESCs), in closed loop unless told otherwise.
MonitorInputs healthy(bool closed_loop = true) {
  MonitorInputs in;
  in.imu_age_s = 0.004;
  in.imu_identical_run = 1;
  in.esc_count = 2;
  in.esc_age_s = {0.01, 0.015, 0.0, 0.0};
  in.angle_increment_rad = 1e-4;
  in.accel_tilt_rad = 0.01;
  in.accel_angle_rad = 0.01;
  in.est_angle_rad = 0.012;
  if (closed_loop) in.closed_loop = ClosedLoopInputs{false, 0.002};
  return in;
}

struct Checked {
  Monitor monitor;
  std::string reason;
};

Checked check(const MonitorInputs& in, const Config& config = Config{}) {
  SessionMonitors monitors(config);
  const Monitor m = monitors.check(in);
  return {m, monitors.reason()};
}

TEST(SessionMonitors, AHealthyStepTripsNothingInAnyArmedState) {
  for (const bool closed_loop : {false, true}) {
    const auto c = check(healthy(closed_loop));
    EXPECT_EQ(c.monitor, Monitor::kNone);
    EXPECT_EQ(c.reason, "");
  }
}

TEST(SessionMonitors, ImuSilence) {
  auto in = healthy();
  in.imu_age_s = 0.051;
  const auto c = check(in);
  EXPECT_EQ(c.monitor, Monitor::kImuSilence);
  EXPECT_EQ(c.reason, "IMU (node 20) silent for 51 ms (limit 50 ms)");
  in.imu_age_s = std::numeric_limits<double>::infinity();  // never heard: capped in the text
  EXPECT_EQ(check(in).reason, "IMU (node 20) silent for 1000000000 ms (limit 50 ms)");
}

TEST(SessionMonitors, ImuStuck) {
  auto in = healthy();
  in.imu_identical_run = 19;
  EXPECT_EQ(check(in).monitor, Monitor::kNone);
  in.imu_identical_run = 20;
  const auto c = check(in);
  EXPECT_EQ(c.monitor, Monitor::kImuStuck);
  EXPECT_EQ(c.reason, "IMU (node 20) stuck: 20 identical samples");
}

TEST(SessionMonitors, EscSilenceNamesTheEscAndItsNode) {
  auto in = healthy();
  in.esc_age_s[1] = 0.25;
  const auto c = check(in);
  EXPECT_EQ(c.monitor, Monitor::kEscSilence);
  EXPECT_EQ(c.reason, "ESC 1 (node 30) silent for 250 ms (limit 200 ms)");
  // Only the configured ESCs count.
  in = healthy();
  in.esc_age_s[2] = 10.0;
  EXPECT_EQ(check(in).monitor, Monitor::kNone);
}

TEST(SessionMonitors, NonFiniteImuData) {
  auto in = healthy();
  in.angle_increment_rad = std::nan("");
  auto c = check(in);
  EXPECT_EQ(c.monitor, Monitor::kImuNonFinite);
  EXPECT_EQ(c.reason, "non-finite IMU data (0 samples with NaN/inf dropped)");
  in = healthy();
  in.imu_non_finite_since_arm = 3;  // dropped by the IMU link: the step itself looks fine
  c = check(in);
  EXPECT_EQ(c.monitor, Monitor::kImuNonFinite);
  EXPECT_EQ(c.reason, "non-finite IMU data (3 samples with NaN/inf dropped)");
  in = healthy();
  in.accel_tilt_rad = std::numeric_limits<double>::infinity();
  EXPECT_EQ(check(in).monitor, Monitor::kImuNonFinite);
}

TEST(SessionMonitors, TiltOfTheAccelerometerAlwaysOfTheEstimateInClosedLoop) {
  auto in = healthy(false);
  in.accel_angle_rad = -0.36;
  auto c = check(in);
  EXPECT_EQ(c.monitor, Monitor::kTilt);
  EXPECT_EQ(c.reason, "tilt beyond the 0.350 rad limit (accelerometer -0.360, estimate +0.012)");
  in = healthy(false);
  in.est_angle_rad = 0.4;  // the estimate is not the loop's before it closes
  EXPECT_EQ(check(in).monitor, Monitor::kNone);
  in = healthy(true);
  in.est_angle_rad = 0.4;
  c = check(in);
  EXPECT_EQ(c.monitor, Monitor::kTilt);
  EXPECT_EQ(c.reason, "tilt beyond the 0.350 rad limit (accelerometer +0.010, estimate +0.400)");
}

TEST(SessionMonitors, ConsecutiveOverrunsBeyondTheLimit) {
  auto in = healthy();
  in.consecutive_overruns = 5;
  EXPECT_EQ(check(in).monitor, Monitor::kNone);
  in.consecutive_overruns = 6;
  const auto c = check(in);
  EXPECT_EQ(c.monitor, Monitor::kOverruns);
  EXPECT_EQ(c.reason, "6 consecutive loop overruns (limit 5 steps, 0.100 s)");
}

TEST(SessionMonitors, BudgetsInSecondsMeanTheSameTimeAtAnyStep) {
  // The default budgets (0.1 s of overruns, 0.06 s of tx failures) are 100 and 60 steps at 1 ms.
  Config config;
  config.control.step_s = 0.001;
  auto in = healthy();
  in.consecutive_overruns = 100;
  EXPECT_EQ(check(in, config).monitor, Monitor::kNone);
  in.consecutive_overruns = 101;
  EXPECT_EQ(check(in, config).reason, "101 consecutive loop overruns (limit 100 steps, 0.100 s)");
  in = healthy();
  in.consecutive_tx_failures = 59;
  EXPECT_EQ(check(in, config).monitor, Monitor::kNone);
  in.consecutive_tx_failures = 60;
  EXPECT_EQ(check(in, config).monitor, Monitor::kTxFailures);
  // A budget shorter than one step still allows one step.
  config.safety.overrun_budget_s = 0.001;
  config.control.step_s = 0.02;
  in = healthy();
  in.consecutive_overruns = 1;
  EXPECT_EQ(check(in, config).monitor, Monitor::kNone);
  in.consecutive_overruns = 2;
  EXPECT_EQ(check(in, config).monitor, Monitor::kOverruns);
}

TEST(SessionMonitors, TxFailuresInARow) {
  auto in = healthy();
  in.consecutive_tx_failures = 2;
  in.last_tx_failure = transport::TxStatus::kQueueFull;
  EXPECT_EQ(check(in).monitor, Monitor::kNone);
  in.consecutive_tx_failures = 3;
  in.bus_state = transport::BusState::kBusOff;
  const auto c = check(in);
  EXPECT_EQ(c.monitor, Monitor::kTxFailures);
  EXPECT_EQ(c.reason, "RawCommand not sent 3 times in a row (last: " +
                          std::string(transport::to_string(transport::TxStatus::kQueueFull)) +
                          ", bus " +
                          std::string(transport::to_string(transport::BusState::kBusOff)) +
                          "; budget 0.060 s)");
}

TEST(SessionMonitors, DriftWatchWarnsAtHalfTheLimitAndTripsBeyondIt) {
  // A short tau (0.1 s, five steps): the filter settles within the 200 steps of each phase.
  Config config;
  config.safety.drift_time_constant_s = 0.1;
  config.safety.drift_limit_rad = 0.2;
  SessionMonitors monitors(config);
  auto in = healthy();
  in.accel_angle_rad = 0.0;
  in.est_angle_rad = 0.09;  // below half the limit once settled
  for (int i = 0; i < 200; ++i) ASSERT_EQ(monitors.check(in), Monitor::kNone);
  EXPECT_NEAR(monitors.drift().filtered_rad, 0.09, 1e-9);
  EXPECT_FALSE(monitors.drift().warning);
  in.est_angle_rad = 0.15;
  int began = 0;
  for (int i = 0; i < 200; ++i) {
    ASSERT_EQ(monitors.check(in), Monitor::kNone);
    began += monitors.drift().warning_began ? 1 : 0;
  }
  EXPECT_TRUE(monitors.drift().warning);
  EXPECT_EQ(began, 1);       // raised once, not every step
  in.est_angle_rad = -0.25;  // the other sign counts the same
  Monitor m = Monitor::kNone;
  for (int i = 0; i < 200 && m == Monitor::kNone; ++i) m = monitors.check(in);
  EXPECT_EQ(m, Monitor::kDrift);
  EXPECT_NE(std::string(monitors.reason()).find("drifted -0.20"), std::string::npos)
      << monitors.reason();
  EXPECT_NE(std::string(monitors.reason()).find("limit 0.200 rad"), std::string::npos);
  EXPECT_NEAR(monitors.drift().max_abs_rad, 0.2, 0.01);
}

TEST(SessionMonitors, DriftWatchFiltersAndIsClosedLoopOnly) {
  Config config;  // tau 5 s at 20 ms
  SessionMonitors monitors(config);
  auto in = healthy(false);
  in.accel_angle_rad = 0.0;
  in.est_angle_rad = 1.0;  // spool-up and -down: the estimate is not running, nothing filtered
  EXPECT_EQ(monitors.check(in), Monitor::kNone);
  EXPECT_EQ(monitors.drift().filtered_rad, 0.0);
  // A one-step 1 rad difference (a lever-arm spike) moves the 5 s filter by T / tau only.
  in = healthy();
  in.accel_angle_rad = 0.0;
  in.est_angle_rad = 0.3;  // also below the tilt limit
  EXPECT_EQ(monitors.check(in), Monitor::kNone);
  EXPECT_NEAR(monitors.drift().filtered_rad, 0.3 * -std::expm1(-0.02 / 5.0), 1e-12);
  // Off: never trips.
  config.safety.drift_limit_rad = 0.0;
  SessionMonitors off(config);
  in.est_angle_rad = 0.34;
  for (int i = 0; i < 2000; ++i) ASSERT_EQ(off.check(in), Monitor::kNone);
  EXPECT_GT(off.drift().filtered_rad, 0.33);  // still measured
}

TEST(SessionMonitors, RecorderWriteFailure) {
  auto in = healthy(false);
  in.recorder_write_failed = true;
  const auto c = check(in);
  EXPECT_EQ(c.monitor, Monitor::kRecorder);
  EXPECT_EQ(c.reason, "the recorder cannot write the session files (disk full?)");
}

TEST(SessionMonitors, NonFiniteControllerOutputInClosedLoop) {
  auto in = healthy();
  in.closed_loop->output_non_finite = true;
  const auto c = check(in);
  EXPECT_EQ(c.monitor, Monitor::kControllerNonFinite);
  EXPECT_EQ(c.reason, "a non-finite value reached the controller");
}

TEST(SessionMonitors, TrackingErrorInClosedLoopOnly) {
  auto in = healthy();
  in.closed_loop->tracking_error_rad = -0.1001;
  const auto c = check(in);
  EXPECT_EQ(c.monitor, Monitor::kTrackingError);
  EXPECT_EQ(c.reason, "tracking error -0.1001 rad beyond the 0.1000 rad limit");
  in.closed_loop->tracking_error_rad = 0.0999;
  EXPECT_EQ(check(in).monitor, Monitor::kNone);
  Config tight;
  tight.safety.tracking_error_limit_rad = 0.01;
  in.closed_loop->tracking_error_rad = 0.02;
  EXPECT_EQ(check(in, tight).monitor, Monitor::kTrackingError);
}

TEST(SessionMonitors, ARigNodeThatRestartsWhileArmedAborts) {
  auto in = healthy();
  in.imu_node_restarts = 1;
  EXPECT_EQ(check(in).monitor, Monitor::kNodeRestart);
  EXPECT_EQ(check(in).reason, "IMU node 20 restarted while armed (its uptime went back)");
  in = healthy();
  in.esc_node_restarts[1] = 2;
  EXPECT_EQ(check(in).reason, "ESC 1 node 30 restarted while armed (its uptime went back)");
}

TEST(SessionMonitors, HealthErrorOrCriticalAbortsWarningDoesNot) {
  auto in = healthy();
  in.esc_node_health[0] = dronecan::NodeStatus::kHealthWarning;
  in.imu_node_health = dronecan::NodeStatus::kHealthWarning;
  EXPECT_EQ(check(in).monitor, Monitor::kNone);  // the session logs it, once per node
  in.esc_node_health[0] = dronecan::NodeStatus::kHealthError;
  EXPECT_EQ(check(in).monitor, Monitor::kNodeHealth);
  EXPECT_EQ(check(in).reason, "ESC 0 node 30 reports health error while armed");
  in.esc_node_health[0] = 0;
  in.imu_node_health = dronecan::NodeStatus::kHealthCritical;
  EXPECT_EQ(check(in).reason, "IMU node 20 reports health critical while armed");
}

TEST(SessionMonitors, AnEscThatRefusesToSpinAbortsAfterItsTimeout) {
  auto in = healthy();
  in.esc_commanded_throttle[1] = 0.35;
  in.esc_zero_rpm_s[1] = 0.5;  // at the limit: not yet
  EXPECT_EQ(check(in).monitor, Monitor::kNone);
  in.esc_zero_rpm_s[1] = 0.52;
  const auto c = check(in);
  EXPECT_EQ(c.monitor, Monitor::kEscRefusesToSpin);
  EXPECT_EQ(c.reason,
            "ESC 1 (node 30) refuses to spin: at most 300 rpm for 520 ms while commanded 35 % "
            "(limit "
            "500 ms; disarmed by itself?)");
  // Without telemetry there is no rpm to judge: the monitor does not apply.
  Config config;
  config.esc.telemetry = {1, 0};
  EXPECT_EQ(check(in, config).monitor, Monitor::kNone);
}

TEST(SessionMonitors, AnEscWithoutTelemetryIsLiveByItsNodeStatus) {
  Config config;
  config.esc.telemetry = {0};
  auto in = healthy();
  in.esc_age_s = {1e9, 1e9, 0.0, 0.0};  // never a Status: fine without telemetry
  in.esc_node_age_s = {0.9, 2.9, 0.0, 0.0};
  EXPECT_EQ(check(in, config).monitor, Monitor::kNone);
  in.esc_node_age_s[1] = 3.1;
  const auto c = check(in, config);
  EXPECT_EQ(c.monitor, Monitor::kEscSilence);
  EXPECT_EQ(c.reason,
            "ESC 1 (node 30, no telemetry) sent no NodeStatus for 3100 ms (limit 3000 ms)");
}

TEST(SessionMonitors, TheFirstInTheOrderOfPrecedenceWins) {
  // Every monitor tripped at once; then each one cleared in turn: the next in order names it.
  auto in = healthy();
  in.imu_age_s = 1.0;
  in.imu_identical_run = 100;
  in.esc_age_s[0] = 1.0;
  in.imu_node_restarts = 1;
  in.esc_node_health[1] = dronecan::NodeStatus::kHealthCritical;
  in.esc_zero_rpm_s[0] = 1.0;
  in.imu_non_finite_since_arm = 1;
  in.accel_angle_rad = 1.0;
  in.consecutive_overruns = 10;
  in.consecutive_tx_failures = 10;
  in.recorder_write_failed = true;
  in.closed_loop = ClosedLoopInputs{true, 1.0};
  SessionMonitors monitors{Config{}};
  EXPECT_EQ(monitors.check(in), Monitor::kOverruns);
  in.consecutive_overruns = 0;
  EXPECT_EQ(monitors.check(in), Monitor::kImuSilence);
  in.imu_age_s = 0.0;
  EXPECT_EQ(monitors.check(in), Monitor::kImuStuck);
  in.imu_identical_run = 0;
  EXPECT_EQ(monitors.check(in), Monitor::kEscSilence);
  in.esc_age_s[0] = 0.0;
  EXPECT_EQ(monitors.check(in), Monitor::kNodeRestart);
  in.imu_node_restarts = 0;
  EXPECT_EQ(monitors.check(in), Monitor::kNodeHealth);
  in.esc_node_health[1] = 0;
  EXPECT_EQ(monitors.check(in), Monitor::kEscRefusesToSpin);
  in.esc_zero_rpm_s[0] = 0.0;
  EXPECT_EQ(monitors.check(in), Monitor::kImuNonFinite);
  in.imu_non_finite_since_arm = 0;
  EXPECT_EQ(monitors.check(in), Monitor::kTilt);
  in.accel_angle_rad = 0.0;
  in.est_angle_rad = 0.0;
  EXPECT_EQ(monitors.check(in), Monitor::kTxFailures);
  in.consecutive_tx_failures = 0;
  EXPECT_EQ(monitors.check(in), Monitor::kRecorder);
  in.recorder_write_failed = false;
  EXPECT_EQ(monitors.check(in), Monitor::kControllerNonFinite);
  in.closed_loop->output_non_finite = false;
  EXPECT_EQ(monitors.check(in), Monitor::kTrackingError);
  in.closed_loop->tracking_error_rad = 0.0;
  EXPECT_EQ(monitors.check(in), Monitor::kNone);
  EXPECT_STREQ(monitors.reason(), "");  // cleared by a check that trips nothing
}

}  // namespace
}  // namespace axisbench::bench
