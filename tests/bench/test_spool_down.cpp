// The operator's first stop spools the motors down under control: the controller keeps running,
// its target ramped to the rig's rest angle (level on the emulator), its torque within what the
// falling thrust allows; a second stop or any abort during the spool-down zeroes every ESC at
// once. Whole sessions on the virtual clock
// (the built-in emulator on the in-process bus), read back from their files; the stop at a
// square edge prints its docs/safety.md row ("FAULT-MATRIX | ... |", fault_test_support.hpp).

#include <algorithm>
#include <cmath>
#include <csignal>
#include <string>

#include <fmt/format.h>
#include <gtest/gtest.h>

#include "../faults/fault_test_support.hpp"
#include "axisbench/devices/mixer.hpp"
#include "axisbench/emulator/fault_spec.hpp"
#include "axisbench/record/recorder.hpp"
#include "axisbench/session/bench_session.hpp"
#include "axisbench/session/rig_connection.hpp"

namespace axisbench::bench {
namespace {

constexpr double kStep = 0.02;
constexpr char kSquare[] = "square:low=0,high=0.1,period=4";
// The square's rising edge at 10 s (low for the first half of each 4 s period): the loop is
// closed by then (~6 s on the default rig's cold bus), and 0.1 s after the edge the rig swings
// toward 0.1 rad at its fastest.
constexpr double kStopAtS = 10.1;
constexpr double kRunS = 60.0;

struct Stopped {
  std::filesystem::path dir;
  SessionResult result;
  testing::CsvTable csv;
};

// A recorded session of `config` on the square profile, stopped once at `stop_at_s`; `then`
// runs each later step until it returns false (a second stop, a fault), then the session runs
// to its end.
template <typename Then>
Stopped stop_at(const std::string& name, const Config& config, double stop_at_s, Then&& then,
                const std::vector<std::string>& faults = {}) {
  Stopped out;
  const RecorderOptions ro = testing::quiet_recorder_options("spool_" + name);
  out.dir = ro.dir;
  std::vector<emulator::FaultSpec> specs;
  for (const auto& f : faults) specs.push_back(emulator::parse_fault(f));
  VirtualLoopClock clock;
  auto rig = make_builtin_rig(config, specs, clock);
  RecorderOptions with_truth = ro;
  with_truth.with_truth = true;
  Recorder recorder(with_truth);
  SessionPlan plan;
  plan.config = config;
  plan.profile_spec = kSquare;
  plan.duration_s = kRunS;
  plan.armed = true;
  OperatorSignals signals;
  BenchSession session(plan, clock, *rig, &recorder, &signals);
  session.start();
  while (session.session_time_s() < stop_at_s) EXPECT_TRUE(session.tick());
  signals.request_stop(SIGINT);
  while (session.tick() && then(session, signals)) {
  }
  while (session.tick()) {
  }
  out.result = session.finish();
  recorder.stop();
  out.csv = testing::read_csv(out.dir / "session.csv");
  return out;
}

bool keep_going(BenchSession&, OperatorSignals&) { return true; }

// What the rig did from the stop to the end of the spool-down (the rows in spool_down).
struct SpoolDownFigures {
  double max_tilt_rad = 0.0;        ///< max |true angle| (the emulator's)
  double max_accel_tilt_rad = 0.0;  ///< max |accelerometer angle| (what the tilt monitor reads)
  double max_error_rad = 0.0;       ///< max |guidance reference - true angle|
  double end_true_angle_rad = NAN;  ///< the true angle in the last spool-down row
  double max_torque_nm = 0.0;       ///< max |applied torque|
  /// max |applied torque| / the mixer's authority at the row's thrust fraction (to within one
  /// command level of the ESCs: the quantized thrusts, not the requested ones)
  double max_torque_over_authority = 0.0;
  std::size_t rows = 0;
};

SpoolDownFigures spool_down_figures(const testing::CsvTable& csv, const Config& config) {
  SpoolDownFigures f;
  const devices::Mixer mixer(mixer_params(config));
  const double level_nm = 2.0 * config.esc.max_thrust_n / std::ldexp(1.0, config.esc.command_bits) *
                          std::abs(mixer.moment_arm_m(0));
  double since_s = NAN;
  for (std::size_t r = 0; r < csv.rows.size(); ++r) {
    if (csv.text(r, "state") != "spool_down") continue;
    const double t = csv.number(r, "t_s");
    if (std::isnan(since_s)) since_s = t;
    const double fraction = 1.0 - (t - since_s) / config.session.spool_down_s;
    const double torque = std::abs(csv.number(r, "u_applied_nm"));
    f.max_torque_nm = std::max(f.max_torque_nm, torque);
    f.max_torque_over_authority = std::max(
        f.max_torque_over_authority, (torque - level_nm) / mixer.torque_authority_nm(fraction));
    ++f.rows;
    f.max_tilt_rad = std::max(f.max_tilt_rad, std::abs(csv.number(r, "true_angle_rad")));
    f.max_accel_tilt_rad =
        std::max(f.max_accel_tilt_rad, std::abs(csv.number(r, "meas_angle_rad")));
    f.max_error_rad = std::max(f.max_error_rad, std::abs(csv.number(r, "ref_angle_rad") -
                                                         csv.number(r, "true_angle_rad")));
    f.end_true_angle_rad = csv.number(r, "true_angle_rad");
  }
  return f;
}

std::string outcome_text(const SessionResult& r) {
  if (r.outcome == SessionOutcome::kCompleted) return "completed, stopped by the operator";
  return fmt::format("aborted at {:.2f} s ({:.2f} s after the stop): {}", r.reason_t_s,
                     r.reason_t_s - kStopAtS, r.reason);
}

struct EdgeCase {
  double spool_down_s;
  double lock_release_fraction;  ///< rig.lock_release_fraction: the emulated rig's lock
};

class StopAtASquareEdge : public ::testing::TestWithParam<EdgeCase> {};

// The first stop just after a square edge: the rig returns to level under control while the
// thrust falls over session.spool_down_s, whatever its length; no tilt abort. The emulated rig
// rests on its lock again once the mean thrust is below rig.lock_release_fraction of the base
// (0.95: 5 % into the spool-down); at 0.05 it is free to the last 5 %.
TEST_P(StopAtASquareEdge, SpoolsDownToLevelAndCompletes) {
  const EdgeCase& c = GetParam();
  Config config;
  config.session.spool_down_s = c.spool_down_s;
  config.rig.lock_release_fraction = c.lock_release_fraction;
  const auto s = stop_at(fmt::format("edge_{:g}_{:g}", c.spool_down_s, c.lock_release_fraction),
                         config, kStopAtS, keep_going);
  const SpoolDownFigures f = spool_down_figures(s.csv, config);
  testing::FaultFigures row;
  row.monitor =
      fmt::format("operator signal, first, at a square edge (spool_down_s {:g}{})", c.spool_down_s,
                  c.lock_release_fraction == Config{}.rig.lock_release_fraction
                      ? ""
                      : fmt::format(", rig.lock_release_fraction {:g}", c.lock_release_fraction));
  row.fault = fmt::format("{}, SIGINT at {:g} s (0.1 s after its rising edge)", kSquare, kStopAtS);
  row.fault_at_s = kStopAtS;
  row.detected_at_s = NAN;  // no abort
  row.reason = fmt::format(
      "{}; spool-down: tilt peak {:.3f} rad (accelerometer {:.3f}), ref - true peak {:.3f} "
      "rad, true angle at its end {:+.4f} rad",
      outcome_text(s.result), f.max_tilt_rad, f.max_accel_tilt_rad, f.max_error_rad,
      f.end_true_angle_rad);
  testing::measure_files(s.dir, row, s.result.counters.steps);
  testing::report(row);

  EXPECT_EQ(s.result.outcome, SessionOutcome::kCompleted) << s.result.reason;
  EXPECT_EQ(s.result.end_state, SessionState::kDisarmed);
  EXPECT_TRUE(s.result.operator_stop);
  EXPECT_GE(static_cast<double>(f.rows) * kStep, c.spool_down_s - 2 * kStep);
  EXPECT_LT(f.max_accel_tilt_rad, 0.5 * config.safety.tilt_limit_rad);
  // Back at level before the lock holds the rig (at 1 s it holds it ~0.1 s after the stop).
  if (c.spool_down_s >= 30.0) {
    EXPECT_NEAR(f.end_true_angle_rad, 0.0, 0.01);
  }
  // The controller steered (no open-loop coasting), within what the falling thrust allows.
  EXPECT_GT(f.max_torque_nm, 0.1);
  EXPECT_LE(f.max_torque_over_authority, 1.0 + 1e-6);
  EXPECT_TRUE(row.last_command_zero);
  EXPECT_TRUE(row.files_intact);
}

INSTANTIATE_TEST_SUITE_P(SpoolDown, StopAtASquareEdge,
                         ::testing::Values(EdgeCase{1.0, 0.95}, EdgeCase{30.0, 0.95},
                                           EdgeCase{30.0, 0.05}, EdgeCase{1.0, 0.05}),
                         [](const ::testing::TestParamInfo<EdgeCase>& p) {
                           return fmt::format("spool_down_{:g}s_lock_{:g}", p.param.spool_down_s,
                                              100 * p.param.lock_release_fraction);
                         });

// Every ESC command of a row is zero.
bool all_zero(const SessionRow& row) { return row.esc_cmd == std::array<std::int16_t, 4>{}; }

// A second stop half a second into a long spool-down, while the controller still steers with
// the motors at nearly full thrust: every ESC is commanded zero in the very next step.
TEST(SpoolDown, ASecondStopZeroesEveryEscInTheNextStep) {
  Config config;
  config.session.spool_down_s = 30.0;
  int steps = 0;
  bool zeroed_in_the_next_step = false;
  const auto s = stop_at("second_stop", config, kStopAtS,
                         [&](BenchSession& session, OperatorSignals& signals) {
                           EXPECT_EQ(session.state(), SessionState::kSpoolDown);
                           EXPECT_FALSE(all_zero(session.last_row()));
                           if (++steps < 25) return true;
                           signals.request_stop(SIGINT);
                           session.tick();
                           EXPECT_EQ(session.state(), SessionState::kAborted);
                           zeroed_in_the_next_step = all_zero(session.last_row());
                           return false;
                         });
  EXPECT_TRUE(zeroed_in_the_next_step);
  EXPECT_EQ(s.result.outcome, SessionOutcome::kAborted);
  EXPECT_NE(s.result.reason.find("second stop signal"), std::string::npos) << s.result.reason;
  testing::FaultFigures f;
  testing::measure_files(s.dir, f, s.result.counters.steps);
  EXPECT_NEAR(f.zero_row_at_s, s.result.reason_t_s, 1e-3);
  EXPECT_TRUE(f.last_command_zero);
  EXPECT_TRUE(f.last_arming_disarmed);
}

// A monitor that trips during the spool-down (the IMU falls silent half a second into it)
// aborts as in the closed loop: within its timeout plus a step, every ESC zero in the detecting
// step, ArmingStatus DISARMED.
TEST(SpoolDown, AnAbortZeroesEveryEscInTheDetectingStep) {
  Config config;
  config.session.spool_down_s = 30.0;
  const double fault_at_s = kStopAtS + 0.5;
  bool zeroed_in_the_detecting_step = false;
  const auto s = stop_at("abort", config, kStopAtS,
                         [&](BenchSession& session, OperatorSignals&) {
                           if (session.state() == SessionState::kSpoolDown) {
                             EXPECT_FALSE(all_zero(session.last_row()));
                             return true;
                           }
                           EXPECT_EQ(session.state(), SessionState::kAborted);
                           zeroed_in_the_detecting_step = all_zero(session.last_row());
                           return false;
                         },
                         {fmt::format("imu-silence@{:g}", fault_at_s)});
  EXPECT_TRUE(zeroed_in_the_detecting_step);
  EXPECT_EQ(s.result.outcome, SessionOutcome::kAborted);
  EXPECT_NE(s.result.reason.find("silent"), std::string::npos) << s.result.reason;
  EXPECT_LE(s.result.reason_t_s, fault_at_s + config.safety.imu_silence_timeout_s + 2 * kStep);
  testing::FaultFigures f;
  testing::measure_files(s.dir, f, s.result.counters.steps);
  EXPECT_NEAR(f.zero_row_at_s, s.result.reason_t_s, 1e-3);
  EXPECT_LE(f.zero_on_bus_at_s, s.result.reason_t_s + 0.002);
  EXPECT_TRUE(f.last_command_zero);
  EXPECT_LE(f.disarmed_on_bus_at_s, s.result.reason_t_s + 0.002);
  EXPECT_TRUE(f.last_arming_disarmed);
}

// A stop halfway through the spool-up: the thrust falls from where it got to, at the
// spool-down's rate, never back up to the base first; zero torque (the loop never closed).
TEST(SpoolDown, AStopDuringSpoolUpFallsFromTheThrustReached) {
  Config config;
  VirtualLoopClock clock;
  auto rig = make_builtin_rig(config, {}, clock);
  SessionPlan plan;
  plan.config = config;
  plan.duration_s = 20.0;
  plan.armed = true;
  OperatorSignals signals;
  BenchSession session(plan, clock, *rig, nullptr, &signals);
  session.start();
  while (session.state() != SessionState::kSpoolUp) ASSERT_TRUE(session.tick());
  for (int k = 0; k < 25; ++k) ASSERT_TRUE(session.tick());  // 0.5 s of the 1 s spool-up
  ASSERT_EQ(session.state(), SessionState::kSpoolUp);
  const auto reached = session.last_row().esc_cmd;
  ASSERT_GT(reached[0], 0);
  // The spool-up's next step would have been one level up from `reached`; the base is far above.
  const auto base = devices::Mixer(mixer_params(config)).mix(0.0, 1.0).raw;
  ASSERT_LT(reached[0], base[0]);
  signals.request_stop(SIGINT);
  int steps = 0;
  auto last = base;
  while (session.tick() && session.state() == SessionState::kSpoolDown) {
    ++steps;
    const auto& cmd = session.last_row().esc_cmd;
    for (std::size_t k = 0; k < 2; ++k) {
      EXPECT_LE(cmd[k], last[k]);
      EXPECT_LT(cmd[k], reached[k] + (base[k] - reached[k]) / 4);
    }
    EXPECT_EQ(cmd[0], cmd[1]);
    last = cmd;
  }
  // Half the base thrust at the spool-down's rate: half of session.spool_down_s.
  EXPECT_NEAR(steps * kStep, 0.5 * config.session.spool_down_s, 2 * kStep);
  while (session.tick()) {
  }
  EXPECT_EQ(session.finish().outcome, SessionOutcome::kCompleted);
}

}  // namespace
}  // namespace axisbench::bench
