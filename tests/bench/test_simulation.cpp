// Closed loop on the emulated rig with the Table 1 defaults (issue tests 3-6).

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>

#include <gtest/gtest.h>

#include "axisbench/config/emulator_config.hpp"
#include "axisbench/procedures/simulation.hpp"
#include "axisbench/record/session_csv.hpp"

namespace axisbench::bench {
namespace {

struct RowCollector final : RowSink {
  std::vector<SessionRow> rows;
  void on_row(const SessionRow& row) override { rows.push_back(row); }
};

RowCollector simulate(const std::string& profile, double duration,
                      std::vector<std::string> faults = {}, Config config = {}) {
  SimulationRequest request;
  request.config = config;
  request.profile_spec = profile;
  request.duration_s = duration;
  request.faults = std::move(faults);
  RowCollector sink;
  simulate_in_memory(request, sink);
  return sink;
}

// 23 s: the 20 s of the static rig plus the ~3 s the default rig's cold bus takes to pass the
// pre-arm checks (node-ID allocation); the same for the other sessions here.
TEST(Simulation, SquareWaveTracksTheReferenceOnTheEmulatedRig) {
  const auto sink = simulate("square:low=0,high=0.1,period=4", 23.0);
  double max_err = 0.0, max_u_ref = 0.0;
  std::size_t closed = 0;
  for (const auto& r : sink.rows) {
    if (r.state != SessionState::kClosedLoop) continue;
    ++closed;
    max_err = std::max(max_err, std::abs(r.ref_angle_rad - r.true_angle_rad));
    max_u_ref = std::max(max_u_ref, std::abs(r.u_ref_nm));
  }
  EXPECT_GT(closed, 800u);
  EXPECT_LE(max_err, 0.012);
  EXPECT_LT(max_u_ref, 1.0);
  EXPECT_GT(max_u_ref, 0.5);  // the 0.1 rad steps did happen
  // The reference did reach the high level.
  double max_ref = 0.0;
  for (const auto& r : sink.rows) max_ref = std::max(max_ref, r.ref_angle_rad);
  EXPECT_NEAR(max_ref, 0.1, 0.002);
}

TEST(Simulation, TorqueStepAtHoldIsEstimatedWithin5PercentAndRejected) {
  const auto sink = simulate("hold:value=0", 10.0, {"torque-step:0.2@6"});
  // 0.1 s moving means (5 steps) from 1.5 s after the step on.
  const auto& rows = sink.rows;
  std::size_t checked = 0;
  for (std::size_t i = 4; i < rows.size(); ++i) {
    if (rows[i].state != SessionState::kClosedLoop || rows[i].t_s < 7.5) continue;
    double est = 0.0, truth = 0.0;
    for (std::size_t k = i - 4; k <= i; ++k) {
      est += rows[k].dist_est_nm / 5.0;
      truth += rows[k].true_dist_nm / 5.0;
    }
    EXPECT_NEAR(est, truth, 0.05 * 0.2) << "t = " << rows[i].t_s;
    EXPECT_LT(std::abs(rows[i].ref_angle_rad - rows[i].true_angle_rad), 0.002)
        << "t = " << rows[i].t_s;
    ++checked;
  }
  EXPECT_GT(checked, 100u);
}

// Mean of xd1 (as N m) over the last seconds of a hold at 0.1 rad with a pendulum rig.
double mean_disturbance_estimate(bool model_pendulum) {
  Config config;
  config.rig.cog_offset_m = 0.004;  // m g l = 0.098 N m: 9.8 mN m at 0.1 rad
  if (model_pendulum) {
    config.control.known_torque = "pendulum";
    config.control.pendulum_mgl_nm = rig_params(config).pendulum_mgl_nm();
  }
  const auto sink = simulate("hold:value=0.1", 12.0, {}, config);
  double sum = 0.0;
  int n = 0;
  for (const auto& r : sink.rows) {
    if (r.state == SessionState::kClosedLoop && r.t_s > 8.0) {
      sum += r.dist_est_nm;
      ++n;
    }
  }
  return sum / n;
}

TEST(Simulation, ModelledPendulumTorqueIsNoLongerCarriedByTheDisturbanceEstimate) {
  const double pendulum = -0.004 * 2.5 * 9.80665 * std::sin(0.1);
  const double without = mean_disturbance_estimate(false);
  const double with = mean_disturbance_estimate(true);
  EXPECT_NEAR(without, pendulum, 0.2 * std::abs(pendulum));
  EXPECT_LT(std::abs(with), 0.2 * std::abs(pendulum));
}

TEST(Simulation, SameSeedSameCsvByteForByte) {
  const auto dir = std::filesystem::temp_directory_path() / "axisbench_test_seed";
  std::filesystem::create_directories(dir);
  auto run = [&](const std::string& name, std::int64_t seed) {
    SimulationRequest request;
    request.config.session.seed = seed;
    request.profile_spec = "sine:amp=0.05,freq=0.5";
    request.duration_s = 6.0;
    request.faults = {"torque-pulse:0.1@4+0.5"};
    const auto path = (dir / name).string();
    {
      SessionCsvWriter csv(path, 2, true);
      simulate_in_memory(request, csv);
    }
    std::ifstream in(path);
    std::stringstream text;
    text << in.rdbuf();
    return text.str();
  };
  const std::string a = run("a.csv", 5), b = run("b.csv", 5), c = run("c.csv", 6);
  EXPECT_GT(a.size(), 10000u);
  EXPECT_EQ(a, b);
  EXPECT_NE(a, c);
  std::filesystem::remove_all(dir);
}

TEST(Simulation, BaselinesRunStableOnTheSameRig) {
  for (const auto kind :
       {control::ControllerKind::kCascadePid, control::ControllerKind::kLinearAdrc}) {
    const std::string name(control::to_string(kind));
    Config config;
    config.control.controller = kind;
    // A baseline's reference is the target itself: a step as large as the tracking-error limit
    // (0.1 rad) trips that monitor at once, as it would on the rig.
    const auto sink = simulate("step:amp=0.08,at=5", 12.0, {}, config);
    const auto last_closed =
        std::find_if(sink.rows.rbegin(), sink.rows.rend(),
                     [](const SessionRow& r) { return r.state == SessionState::kClosedLoop; });
    ASSERT_NE(last_closed, sink.rows.rend()) << name;
    EXPECT_NEAR(last_closed->t_s, 12.0, 0.03) << name;  // the loop ran to the end
    EXPECT_NEAR(last_closed->true_angle_rad, 0.08, 0.008) << name;
    EXPECT_EQ(sink.rows.back().state, SessionState::kDisarmed) << name;
  }
}

TEST(Simulation, CalibrationEstimatesTheGyroBiasAndEngagesBumplessly) {
  SimulationRequest request;
  request.profile_spec = "hold:value=0";
  request.duration_s = 8.0;
  RowCollector sink;
  const auto summary = simulate_in_memory(request, sink);
  EXPECT_NEAR(summary.gyro_bias_estimate_rad_s, summary.gyro_bias_true_rad_s, 5e-4);
  const auto first_closed =
      std::find_if(sink.rows.begin(), sink.rows.end(),
                   [](const SessionRow& r) { return r.state == SessionState::kClosedLoop; });
  ASSERT_NE(first_closed, sink.rows.end());
  EXPECT_LT(std::abs(first_closed->u_cmd_nm), 0.05);
  EXPECT_EQ(sink.rows.back().state, SessionState::kDisarmed);
  EXPECT_EQ(sink.rows.back().esc_cmd, (std::array<std::int16_t, 4>{}));
}

// The simulation is the session: its monitors act, and bus faults act on the emulated nodes.
TEST(Simulation, AMonitorAbortsTheSimulationAsOnTheRig) {
  SimulationRequest request;
  request.profile_spec = "hold:value=0";
  request.duration_s = 10.0;
  request.faults = {"imu-silence@6"};
  RowCollector sink;
  const auto summary = simulate_in_memory(request, sink);
  EXPECT_EQ(summary.outcome, SessionOutcome::kAborted);
  EXPECT_NE(summary.reason.find("IMU (node 20) silent"), std::string::npos) << summary.reason;
  EXPECT_EQ(sink.rows.back().state, SessionState::kAborted);
  EXPECT_EQ(sink.rows.back().esc_cmd, (std::array<std::int16_t, 4>{}));
}

// The eigenvalues are bandwidths, so another step alone keeps the loop (Table 1's
// per-step gammas at 5 ms would be a loop four times faster).
TEST(Simulation, SquareWaveTracksAt5MsWithOnlyTheStepChanged) {
  Config config;
  apply_override(config, "control.step_s=0.005");
  const auto sink = simulate("square:low=0,high=0.1,period=4", 23.0, {}, config);
  double max_err = 0.0, max_ref = 0.0;
  std::size_t closed = 0;
  for (const auto& r : sink.rows) {
    if (r.state != SessionState::kClosedLoop) continue;
    ++closed;
    max_err = std::max(max_err, std::abs(r.ref_angle_rad - r.true_angle_rad));
    max_ref = std::max(max_ref, r.ref_angle_rad);
  }
  EXPECT_GT(closed, 3200u);
  EXPECT_LE(max_err, 0.012);
  EXPECT_NEAR(max_ref, 0.1, 0.002);
}

// The tilt monitor reads the accelerometer with the lever-arm acceleration removed: a fast
// manoeuvre at the torque limit lifts the raw accelerometer angle beyond the tilt limit, yet only
// a real tilt trips it.
TEST(Simulation, ALeverArmAccelerationIsNotReadAsTilt) {
  Config config;
  apply_override(config, "safety.tilt_limit_rad=0.25");
  apply_override(config, "safety.tracking_error_limit_rad=1");        // the reference runs ahead
  apply_override(config, "control.guidance_bandwidth=[25, 25, 25]");  // a step at the limit
  apply_override(config, "imu.lever_arm_m=0.2");  // an IMU 20 cm above the pivot
  const auto sink = simulate("step:amp=0.2,at=5", 10.0, {}, config);
  double raw_peak = 0.0, u_peak = 0.0;
  for (const auto& r : sink.rows) {
    if (r.state != SessionState::kClosedLoop) continue;
    raw_peak = std::max(raw_peak, std::abs(r.meas_angle_rad));
    u_peak = std::max(u_peak, std::abs(r.u_cmd_nm));
  }
  EXPECT_EQ(sink.rows.back().state, SessionState::kDisarmed);  // completed, no abort
  EXPECT_NEAR(u_peak, config.control.torque_limit_nm, 1e-9);   // at the torque limit
  EXPECT_GT(raw_peak, 0.25);  // what the monitor would have read without the correction

  SimulationRequest tilt;
  tilt.config = config;
  tilt.profile_spec = "step:amp=0.3,at=5";
  tilt.duration_s = 10.0;
  RowCollector tilted;
  const auto summary = simulate_in_memory(tilt, tilted);
  EXPECT_EQ(summary.outcome, SessionOutcome::kAborted);
  EXPECT_NE(summary.reason.find("tilt beyond the 0.250 rad limit"), std::string::npos)
      << summary.reason;
}

// Angle aiding (beyond the paper): a gyro bias that moves after calibration (the
// emulated walk, 15x its default) drifts the paper's estimate without bound; aided by the
// accelerometer it stays within what the bias over the crossover allows. Virtual clock, 5 min.
TEST(Simulation, AngleAidingBoundsTheDriftOfTheEstimate) {
  Config config;
  apply_override(config, "imu.gyro_bias_walk=3e-4");
  apply_override(config, "safety.drift_limit_rad=0");  // the watch would stop the paper's run
  apply_override(config, "safety.tilt_limit_rad=0.6");
  auto est_true_max = [](const RowCollector& sink, double from_s) {
    double worst = 0.0;
    for (const auto& r : sink.rows) {
      if (r.state != SessionState::kClosedLoop || r.t_s < from_s) continue;
      worst = std::max(worst, std::abs(r.est_angle_rad - r.true_angle_rad));
    }
    return worst;
  };
  const auto paper = simulate("square:low=0,high=0.1,period=4", 300.0, {}, config);
  apply_override(config, "control.angle_aiding=true");
  const auto aided = simulate("square:low=0,high=0.1,period=4", 300.0, {}, config);
  EXPECT_EQ(aided.rows.back().state, SessionState::kDisarmed);
  EXPECT_GT(est_true_max(paper, 0.0), 0.1);
  EXPECT_LT(est_true_max(aided, 0.0), 0.03);
  // And the tracking still holds (the aided loop follows the accelerometer's truth).
  double err = 0.0;
  for (const auto& r : aided.rows)
    if (r.state == SessionState::kClosedLoop && r.t_s > 10.0)
      err = std::max(err, std::abs(r.ref_angle_rad - r.true_angle_rad));
  EXPECT_LT(err, 0.03);
}

TEST(Simulation, BadSpecsAreRefusedBeforeAnyRow) {
  SimulationRequest request;
  request.profile_spec = "square:low=0";
  RowCollector sink;
  EXPECT_THROW(simulate_in_memory(request, sink), std::invalid_argument);
  request.profile_spec = "hold";
  request.faults = {"torque-step:1"};
  EXPECT_THROW(simulate_in_memory(request, sink), std::invalid_argument);
  EXPECT_TRUE(sink.rows.empty());
}

}  // namespace
}  // namespace axisbench::bench
