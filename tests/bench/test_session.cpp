// Whole `run` sessions on the virtual clock, through the in-process bus and the emulated rig's
// DroneCAN nodes: tracking, every monitor with its fault (abort within its timeout plus one step,
// every ESC zeroed, reason recorded, files intact), the dry run, pre-arm refusals.

#include <cmath>
#include <csignal>
#include <filesystem>
#include <fstream>
#include <iterator>

#include <gtest/gtest.h>

#include "axisbench/cli/cli.hpp"
#include "axisbench/dronecan/describe.hpp"
#include "axisbench/session/bench_session.hpp"
#include "session_test_support.hpp"

namespace axisbench::bench {
namespace {

using testing::run_virtual;
using testing::SessionFiles;

constexpr double kStep = 0.02;

TEST(Session, SquareWaveTracksWithinTheSimulateBoundOverTheBus) {
  // 23 s: 20 s of the old static rig plus the ~3 s the default rig's cold bus takes to pass the
  // pre-arm checks (node-ID allocation).
  const auto f = run_virtual("square", "square:low=0,high=0.1,period=4", 23.0);
  ASSERT_EQ(f.exit_code, kExitOk) << f.json.dump(2);
  EXPECT_EQ(f.json["end_state"], "disarmed");
  EXPECT_EQ(f.json["outcome"], "completed");
  EXPECT_LE(f.json["metrics"]["err_true_max_rad"].get<double>(), 0.012);
  EXPECT_GT(f.json["metrics"]["closed_loop_steps"].get<int>(), 800);
  EXPECT_EQ(f.json["counters"]["rx"]["bad_crc"], 0);
  EXPECT_EQ(f.json["counters"]["rows_written"], f.json["counters"]["steps"]);
  EXPECT_EQ(f.csv.rows.size(), f.json["counters"]["steps"].get<std::size_t>());
  // The recorded can.log decodes with zero rejected transfers.
  std::ifstream log(f.dir / "can.log");
  const auto decoded = dronecan::decode_log(log, "can.log");
  EXPECT_EQ(decoded.counters.rejected(), 0u);
  EXPECT_EQ(decoded.decode_errors, 0u);
  EXPECT_GT(decoded.transfers.size(), 5000u);
}

struct MonitorCase {
  const char* name;
  std::vector<std::string> faults;
  std::vector<std::string> overrides;
  const char* reason;  ///< a fragment of the abort reason
  double fault_at_s;
  double timeout_s;  ///< the monitor's timeout (0: immediate)
};

class Monitors : public ::testing::TestWithParam<MonitorCase> {};

TEST_P(Monitors, AbortWithinTimeoutPlusOneStepZeroEveryEscAndKeepTheFiles) {
  const MonitorCase& c = GetParam();
  // Faults at 9 s, 3 s into the closed loop (the default rig's cold bus: pre-arm passes at ~3 s).
  const auto f = run_virtual(c.name, "hold:value=0", 15.0, c.faults, c.overrides);
  ASSERT_EQ(f.exit_code, kExitAborted) << f.json.dump(2);
  EXPECT_EQ(f.json["end_state"], "aborted");
  const std::string reason = f.json["abort_reason"].get<std::string>();
  EXPECT_NE(reason.find(c.reason), std::string::npos) << reason;
  const double abort_t = f.json["abort_time_s"].get<double>();
  // Detected within its timeout plus one step (plus the bus's frame time).
  EXPECT_GE(abort_t, c.fault_at_s);
  EXPECT_LE(abort_t, c.fault_at_s + c.timeout_s + kStep + 0.002) << reason;
  // From the detecting step on, every ESC command is zero.
  std::size_t aborted_rows = 0;
  for (std::size_t i = 0; i < f.csv.rows.size(); ++i) {
    if (f.csv.text(i, "state") != "aborted") continue;
    ++aborted_rows;
    for (const char* esc : {"esc_cmd_0", "esc_cmd_1"})
      EXPECT_EQ(f.csv.number(i, esc), 0.0) << "row " << i;
  }
  EXPECT_GE(aborted_rows, 20u);  // zeros keep being sent (session.zero_hold_s)
  EXPECT_EQ(f.csv.rows.size(), f.json["counters"]["steps"].get<std::size_t>());
  EXPECT_EQ(f.csv.text(f.csv.rows.size() - 1, "state"), "aborted");
  // can.log: the last RawCommand the bench sent is all zeros.
  std::ifstream log(f.dir / "can.log");
  const auto decoded = dronecan::decode_log(log, "can.log");
  const dronecan::DecodedTransfer* last = nullptr;
  for (const auto& t : decoded.transfers) {
    if (t.data_type_id == 1030) last = &t;
  }
  ASSERT_NE(last, nullptr);
  dronecan::RawCommand cmd;
  ASSERT_EQ(dronecan::decode(last->payload, cmd), dronecan::DecodeStatus::kOk);
  for (auto v : cmd.commands()) EXPECT_EQ(v, 0);
}

INSTANTIATE_TEST_SUITE_P(
    EveryMonitor, Monitors,
    ::testing::Values(
        MonitorCase{"imu_silence", {"imu-silence@9"}, {}, "IMU (node 20) silent", 9.0, 0.05},
        MonitorCase{"imu_stuck", {"imu-stuck@9"}, {}, "stuck", 9.0, 20 * 0.005},
        MonitorCase{"imu_nan", {"imu-nan@9"}, {}, "non-finite IMU data", 9.0, 0.0},
        MonitorCase{"esc_silence", {"esc-silence:1@9"}, {}, "ESC 1 (node 30) silent", 9.0, 0.2},
        MonitorCase{"tilt",
                    {"torque-step:3@9"},
                    {"safety.tracking_error_limit_rad=1.0"},
                    "tilt beyond",
                    9.0,
                    0.5},
        MonitorCase{"tracking",
                    {"torque-step:0.6@9"},
                    {"safety.tracking_error_limit_rad=0.01"},
                    "tracking error",
                    9.0,
                    0.5}),
    [](const auto& param_info) { return std::string(param_info.param.name); });

// An armed session holding 0 on the built-in emulator (virtual clock) for `duration_s`, whose
// steps take `compute_us` from session time `at_s` on (only the first such step when `once`).
SessionResult run_stalled_session(double duration_s, double at_s, std::uint64_t compute_us,
                                  bool once = false) {
  Config config;
  config.session.calibration_file = "/nonexistent/cal.json";
  testing::StallingSteps stalling(at_s, compute_us, once);
  VirtualLoopClock clock(stalling);
  auto rig = make_builtin_rig(config, {}, clock);
  SessionPlan plan;
  plan.config = config;
  plan.profile_spec = "hold:value=0";
  plan.duration_s = duration_s;
  plan.armed = true;
  BenchSession session(plan, clock, *rig, nullptr, nullptr);
  return session.run();
}

TEST(Session, OverrunsBeyondTheLimitAbort) {
  // Every step from 6 s on takes 1.5 periods: each one is an overrun.
  const auto result = run_stalled_session(12.0, 6.0, 30000);
  EXPECT_EQ(result.outcome, SessionOutcome::kAborted);
  EXPECT_NE(result.reason.find("consecutive loop overruns"), std::string::npos) << result.reason;
  // Five overruns are tolerated, the sixth aborts. A 30 ms step misses the next deadline, so
  // steps run every 40 ms: the abort comes within 7 such steps (+1 step).
  EXPECT_LE(result.reason_t_s, 6.0 + 7 * 2 * kStep + kStep);
  EXPECT_GT(result.counters.skipped_steps, 0u);
}

TEST(Session, OneLongStallAbortsLikeThatManyOverruns) {
  // One step at 6 s takes 120 ms (a process stopped or starved): six deadlines pass unrun,
  // which the overrun monitor counts; a stall shorter than the limit is tolerated.
  for (const std::uint64_t stall_us : {120000u, 60000u}) {
    const auto result = run_stalled_session(8.0, 6.0, stall_us, /*once=*/true);
    if (stall_us > 5 * 20000) {
      EXPECT_EQ(result.outcome, SessionOutcome::kAborted);
      EXPECT_NE(result.reason.find("consecutive loop overruns"), std::string::npos)
          << result.reason;
      EXPECT_LE(result.reason_t_s, 6.0 + 0.12 + 2 * kStep);
    } else {
      EXPECT_EQ(result.outcome, SessionOutcome::kCompleted) << result.reason;
    }
    EXPECT_GE(result.counters.skipped_steps, stall_us / 20000 - 1);
  }
}

using testing::FailingRig;

TEST(Session, CanTxFailuresAbort) {
  Config config;
  VirtualLoopClock clock;
  FailingRig rig(make_builtin_rig(config, {}, clock), clock, clock.now_us() + 6'000'000);
  SessionPlan plan;
  plan.config = config;
  plan.duration_s = 12.0;
  plan.armed = true;
  BenchSession session(plan, clock, rig, nullptr, nullptr);
  const auto result = session.run();
  EXPECT_EQ(result.outcome, SessionOutcome::kAborted);
  EXPECT_NE(result.reason.find("RawCommand not sent 3 times"), std::string::npos) << result.reason;
  EXPECT_LE(result.reason_t_s, 6.0 + 3 * kStep + kStep);
}

TEST(Session, OperatorSignalsSpoolDownThenZeroAtOnce) {
  Config config;
  for (int signals_sent : {1, 2}) {
    VirtualLoopClock clock;
    auto rig = make_builtin_rig(config, {}, clock);
    SessionPlan plan;
    plan.config = config;
    plan.duration_s = 12.0;
    plan.armed = true;
    OperatorSignals signals;
    BenchSession session(plan, clock, *rig, nullptr, &signals);
    session.start();
    while (session.session_time_s() < 6.0) ASSERT_TRUE(session.tick());
    signals.request_stop(SIGINT);
    session.tick();
    EXPECT_EQ(session.state(), SessionState::kSpoolDown);
    if (signals_sent == 2) {
      signals.request_stop(SIGINT);
      session.tick();
      EXPECT_EQ(session.state(), SessionState::kAborted);
      EXPECT_EQ(session.last_row().esc_cmd, (std::array<std::int16_t, 4>{}));
    }
    while (session.tick()) {
    }
    const auto result = session.finish();
    EXPECT_TRUE(result.operator_stop);
    if (signals_sent == 1) {
      EXPECT_EQ(result.outcome, SessionOutcome::kCompleted);
      EXPECT_EQ(result.end_state, SessionState::kDisarmed);
    } else {
      EXPECT_EQ(result.outcome, SessionOutcome::kAborted);
      EXPECT_NE(result.reason.find("second stop signal"), std::string::npos);
    }
  }
}

// A stop before anything spun (here during the pre-arm checks) ends the session disarmed and
// is said in session.log, not only shown as "checks -> disarmed".
TEST(Session, AStopDuringTheChecksIsSaidAndEndsDisarmed) {
  Config config;
  VirtualLoopClock clock;
  auto rig = make_builtin_rig(config, {}, clock);
  const RecorderOptions ro = testing::quiet_recorder_options("stop_in_checks");
  const auto dir = ro.dir;
  Recorder recorder(ro);
  SessionPlan plan;
  plan.config = config;
  plan.duration_s = 12.0;
  plan.armed = true;
  OperatorSignals signals;
  BenchSession session(plan, clock, *rig, &recorder, &signals);
  session.start();
  while (session.session_time_s() < 1.0) ASSERT_TRUE(session.tick());
  ASSERT_EQ(session.state(), SessionState::kChecks);
  signals.request_stop(SIGINT);
  while (session.tick()) {
  }
  const auto result = session.finish();
  recorder.stop();
  EXPECT_TRUE(result.operator_stop);
  EXPECT_EQ(result.end_state, SessionState::kDisarmed);
  std::ifstream log(dir / "session.log");
  const std::string text((std::istreambuf_iterator<char>(log)), {});
  EXPECT_NE(text.find("operator stop (SIGINT (Ctrl-C)) in checks: nothing was armed"),
            std::string::npos)
      << text;
}

TEST(Session, DryRunChecksTheRigAndNeverSendsANonZeroCommand) {
  Config config;
  VirtualLoopClock clock;
  auto rig = make_builtin_rig(config, {}, clock);
  SessionPlan plan;
  plan.config = config;
  plan.duration_s = 6.0;
  plan.armed = false;
  BenchSession session(plan, clock, *rig, nullptr, nullptr);
  session.start();
  bool calibrated = false;
  while (session.tick()) {
    EXPECT_EQ(session.last_row().esc_cmd, (std::array<std::int16_t, 4>{}));
    calibrated = calibrated || session.state() == SessionState::kIdle;
  }
  const auto result = session.finish();
  EXPECT_TRUE(calibrated);
  EXPECT_EQ(result.outcome, SessionOutcome::kCompleted);
}

TEST(Session, PreArmRefusesASilentEscAndARigThatMoves) {
  {
    const auto f = run_virtual("prearm_esc", "hold", 6.0, {"esc-silence:0@0"});
    EXPECT_EQ(f.exit_code, kExitPreArm);
    EXPECT_NE(f.json["abort_reason"].get<std::string>().find("ESC 0 (node 30) not reporting"),
              std::string::npos);
    EXPECT_EQ(f.json["end_state"], "disarmed");
  }
  {
    // A rig without its lock, pushed during calibration (from ~3 s, once the cold bus passed
    // the checks), swings: refused.
    const auto f = run_virtual("prearm_moves", "hold", 8.0, {"torque-pulse:0.05@3.5+0.5"},
                               {"rig.lock_release_fraction=0"});
    EXPECT_EQ(f.exit_code, kExitPreArm);
    EXPECT_NE(f.json["abort_reason"].get<std::string>().find("the rig moved"), std::string::npos)
        << f.json["abort_reason"];
  }
}

// Collects what a procedure says, as the console would show it.
struct CapturedOutput final : ProcedureOutput {
  std::string said, warned;
  void say(std::string_view text) override { said += text; }
  void warn(std::string_view text) override { warned += text; }
};

TEST(Session, ItsWordsGoToTheOutputItIsGivenNeverToTheConsole) {
  CapturedOutput output;
  RunOptions o;
  o.config.session.calibration_file = (testing::fresh_dir("words_cal") / "none.json").string();
  o.profile_spec = "hold";
  o.duration_s = 6.0;
  o.faults = {"esc-silence:0@0"};  // refused at pre-arm: the summary says why
  o.virtual_clock = true;
  o.out_dir = testing::fresh_dir("words").string();
  o.output = &output;
  OperatorSignals no_signals;
  ::testing::internal::CaptureStdout();
  ::testing::internal::CaptureStderr();
  const ProcedureResult r = run_session(o, no_signals);
  const std::string console =
      ::testing::internal::GetCapturedStdout() + ::testing::internal::GetCapturedStderr();
  EXPECT_EQ(r.outcome, SessionOutcome::kRefused);
  EXPECT_NE(output.said.find("outcome   refused (end state disarmed): pre-arm check refused: ESC 0 "
                             "(node 30) not reporting"),
            std::string::npos)
      << output.said;
  EXPECT_NE(output.said.find(r.folder.string()), std::string::npos) << output.said;
  EXPECT_EQ(console.find("outcome"), std::string::npos) << console;
}

TEST(Session, CorruptCalibrationFileIsRefusedBeforeAnythingSpins) {
  const auto dir = testing::fresh_dir("badcal");
  std::filesystem::create_directories(dir);
  std::ofstream(dir / "cal.json") << "{\"gyro_bias_rad_s\": 0.01, \"accel_le";
  RunOptions o;
  o.config.session.calibration_file = (dir / "cal.json").string();
  o.virtual_clock = true;
  o.quiet = true;
  o.duration_s = 5;
  o.out_dir = (dir / "session").string();
  OperatorSignals no;
  EXPECT_EQ(exit_status(run_session(o, no)), kExitPreArm);
  const auto j = testing::read_json(dir / "session" / "session.json");
  EXPECT_NE(j["abort_reason"].get<std::string>().find("not valid JSON"), std::string::npos)
      << j["abort_reason"];
  const auto csv = testing::read_csv(dir / "session" / "session.csv");
  EXPECT_TRUE(csv.rows.empty());
}

TEST(Session, CalibrateWritesTheFileThatLaterRunsUse) {
  const auto dir = testing::fresh_dir("calibrate");
  RunOptions o;
  o.config.session.calibration_file = (dir / "cal.json").string();
  o.config.rig.initial_angle_rad = 0.02;  // the "level" the accelerometer reports
  o.virtual_clock = true;
  o.quiet = true;
  o.calibrate_only = true;
  o.out_dir = (dir / "cal_session").string();
  OperatorSignals no;
  ASSERT_EQ(exit_status(run_session(o, no)), kExitOk);
  const auto cal = read_calibration(o.config.session.calibration_file);
  ASSERT_TRUE(cal.has_value());
  EXPECT_NEAR(cal->accel_level_rad, 0.02, 0.003);
  EXPECT_NEAR(cal->gyro_bias_rad_s, 0.01, 5e-4);
  // A later run removes that level from the accelerometer angle.
  o.calibrate_only = false;
  o.duration_s = 8.0;  // the loop closes at ~6 s (cold bus)
  o.profile_spec = "hold";
  o.out_dir = (dir / "run").string();
  ASSERT_EQ(exit_status(run_session(o, no)), kExitOk);
  const auto j = testing::read_json(dir / "run" / "session.json");
  EXPECT_TRUE(j["calibration_file"]["loaded"].get<bool>());
  EXPECT_NEAR(j["calibration"]["rest_angle_rad"].get<double>(), 0.0, 0.003);
}

}  // namespace
}  // namespace axisbench::bench
