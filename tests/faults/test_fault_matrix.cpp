// The fault matrix of docs/safety.md on the in-process transport and the virtual clock: every
// monitor of DESIGN.md section 5 with its fault -> time to detection, time until the bench's
// RawCommand on the bus is zero, the reason recorded, files intact -- all read back from the
// session's files. Each case prints a "FAULT-MATRIX | ... |" line (the table's row) and appends
// it to $AXISBENCH_FAULT_MATRIX when set. Every case also runs through `simulate` and through
// `run --virtual-clock` at the command line, which must end the same way (one session engine).

#include <algorithm>
#include <atomic>
#include <cmath>
#include <csignal>

#include <fmt/format.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "axisbench/cli/cli.hpp"
#include "axisbench/record/recorder.hpp"
#include "axisbench/session/bench_session.hpp"
#include "axisbench/session/rig_connection.hpp"
#include "fault_test_support.hpp"

namespace axisbench::bench {
namespace {

using testing::FaultFigures;

constexpr double kStep = 0.02;
// The faults come at 9 s, 3 s into the closed loop: on the default rig (the AP_Periph boards,
// cold bus) the pre-arm checks pass at ~3 s (allocation), then 2 s of calibration and 1 s of
// spool-up. The sessions run 15 s.
constexpr double kFaultAtS = 9.0;
constexpr double kRunS = 15.0;
constexpr double kBusSlack = 0.002;  // frame times on the wire

void expect_safe_abort(const FaultFigures& f, const std::string& fragment, double timeout_s) {
  EXPECT_NE(f.reason.find(fragment), std::string::npos) << f.reason;
  EXPECT_GE(f.detected_at_s, f.fault_at_s);
  EXPECT_LE(f.detected_at_s, f.fault_at_s + timeout_s + kStep + kBusSlack) << f.reason;
  // The detecting step's row already commands zero, and every later one.
  EXPECT_LE(f.zero_row_at_s, f.detected_at_s + 1e-3);
  // The zero command reaches the bus in the detecting step.
  EXPECT_LE(f.zero_on_bus_at_s, f.detected_at_s + kBusSlack);
  EXPECT_TRUE(f.last_command_zero);
  // The ESCs were told FULLY_ARMED, and DISARMED again in the detecting step (ArmingStatus).
  EXPECT_LE(f.disarmed_on_bus_at_s, f.detected_at_s + kBusSlack) << "ArmingStatus";
  EXPECT_TRUE(f.last_arming_disarmed);
  EXPECT_TRUE(f.files_intact);
}

struct MatrixCase {
  const char* name;
  const char* monitor;
  std::vector<std::string> faults;
  std::vector<std::string> overrides;
  const char* reason;
  double fault_at_s;
  double timeout_s;
};

class FaultMatrix : public ::testing::TestWithParam<MatrixCase> {};

TEST_P(FaultMatrix, DetectZeroRecordAndKeepTheFiles) {
  const auto& c = GetParam();
  const auto s = testing::run_virtual(std::string("matrix_") + c.name, "hold:value=0", kRunS,
                                      c.faults, c.overrides);
  ASSERT_EQ(s.exit_code, kExitAborted) << s.json.dump(2);
  EXPECT_EQ(s.json["end_state"], "aborted");
  std::string fault;
  for (const auto& f : c.faults) fault += (fault.empty() ? "" : " ") + f;
  for (const auto& o : c.overrides) fault += " --set " + o;
  auto f = testing::measure_session(s, c.monitor, fault, c.fault_at_s);
  testing::report(f);
  expect_safe_abort(f, c.reason, c.timeout_s);
}

// Every case of the matrix (docs/safety.md), for the matrix itself and for the comparison of
// `simulate` with `run --virtual-clock` below.
const auto kMatrixCases = ::testing::Values(
    MatrixCase{
        "imu_silence", "IMU silence", {"imu-silence@9"}, {}, "IMU (node 20) silent", 9.0, 0.05},
    MatrixCase{"imu_stuck", "IMU stuck", {"imu-stuck@9"}, {}, "stuck", 9.0, 20 * 0.005},
    MatrixCase{"imu_nan", "non-finite values", {"imu-nan@9"}, {}, "non-finite IMU data", 9.0, 0.0},
    MatrixCase{
        "esc_silence", "ESC silence", {"esc-silence:1@9"}, {}, "ESC 1 (node 30) silent", 9.0, 0.2},
    MatrixCase{"tilt",
               "tilt limit",
               {"torque-step:3@9"},
               {"safety.tracking_error_limit_rad=1.0"},
               "tilt beyond",
               9.0,
               0.5},
    MatrixCase{"tracking",
               "tracking error",
               {"torque-step:0.6@9"},
               {"safety.tracking_error_limit_rad=0.01"},
               "tracking error",
               9.0,
               0.5},
    // The rig's nodes as DroneCAN nodes (NodeStatus, once a second): a node that says it is
    // failing, one that rebooted, an ESC that disarmed itself. The restart is of the IMU
    // board, whose silence (1 s in the emulator) would trip first at its default timeout.
    MatrixCase{"node_health",
               "rig node health",
               {"node-health:imu:error@9"},
               {},
               "IMU node 20 reports health error while armed",
               9.0,
               1.0},
    // Static profile: the subject is the uptime going back. An AP_Periph board that
    // reboots is silent until it is allocated again (2-3 s): at the default silence timeout
    // the IMU-silence monitor names it at once, and with that raised the uncontrolled rig
    // trips the tilt limit first. The static node comes back after 1 s.
    MatrixCase{"node_restart",
               "rig node restart",
               {"node-restart:imu@9"},
               testing::static_nodes({"safety.imu_silence_timeout_s=3"}),
               "IMU node 20 restarted while armed",
               9.0,
               2.0},
    MatrixCase{"esc_refuse",
               "ESC refuses to spin",
               {"esc-refuse:1@9"},
               {"safety.esc_spin_timeout_s=0.1"},
               "ESC 1 (node 30) refuses to spin",
               9.0,
               // The AP_Periph board reports 0 rpm for an output it drives at zero at once
               // (no commutation, no speed); its next esc.Status (50 Hz) shows it, then the
               // 0.1 s timeout runs.
               0.02 + 0.1 + 0.02},
    // Faster step and IMU: the timeouts scale, the figures follow. (A 1 kHz RawIMU does not
    // fit on a 1 Mbit/s bus: 7 frames of ~160 bits each per sample; 500 Hz does. The
    // eigenvalues are the default bandwidths, the same loop at 1 ms; the stillness limit
    // follows the noise.)
    MatrixCase{"imu_silence_1ms",
               "IMU silence (1 ms step, 500 Hz IMU)",
               {"imu-silence@9"},
               {"control.step_s=0.001", "imu.rate_hz=500", "safety.imu_silence_timeout_s=0.01",
                "safety.still_rate_limit_rad_s=0.06"},
               "IMU (node 20) silent",
               9.0,
               0.01 - kStep + 0.001});

std::string case_name(const ::testing::TestParamInfo<MatrixCase>& info) { return info.param.name; }

INSTANTIATE_TEST_SUITE_P(InProcess, FaultMatrix, kMatrixCases, case_name);

// `simulate` is `run` on the virtual clock: one session engine. Each matrix case through both
// commands, as an operator types them, ends the same way: exit status, end state, reason,
// abort time, steps, the last command zero.
class SimulateAndRun : public ::testing::TestWithParam<MatrixCase> {};

struct CommandEnd {
  int code = -1;
  nlohmann::json json;
};

CommandEnd run_command(const std::string& command, const MatrixCase& c) {
  const auto dir = testing::fresh_dir(std::string("same_end_") + command + "_" + c.name);
  std::vector<std::string> args{command,
                                "--profile",
                                "hold:value=0",
                                "--duration",
                                fmt::format("{}", kRunS),
                                "--out",
                                dir.string(),
                                "--force",
                                "--quiet",
                                "--no-report",
                                "--set",
                                "session.calibration_file=" + (dir / "none.json").string()};
  if (command == "run") args.emplace_back("--virtual-clock");
  for (const auto& f : c.faults) args.insert(args.end(), {"--fault", f});
  for (const auto& o : c.overrides) args.insert(args.end(), {"--set", o});
  std::vector<char*> argv{const_cast<char*>("axisbench")};
  for (auto& a : args) argv.push_back(a.data());
  CommandEnd end;
  end.code = run_cli(static_cast<int>(argv.size()), argv.data());
  end.json = testing::read_json(dir / "session.json");
  return end;
}

TEST_P(SimulateAndRun, EndTheSameWay) {
  const auto& c = GetParam();
  const CommandEnd simulated = run_command("simulate", c);
  const CommandEnd run = run_command("run", c);
  EXPECT_EQ(simulated.code, kExitAborted);
  EXPECT_EQ(run.code, simulated.code);
  EXPECT_EQ(simulated.json["kind"], "simulate");
  EXPECT_EQ(run.json["kind"], "run");
  for (const char* key : {"end_state", "outcome", "abort_reason", "abort_time_s"}) {
    EXPECT_EQ(run.json[key], simulated.json[key]) << key;
  }
  EXPECT_EQ(run.json["counters"]["steps"], simulated.json["counters"]["steps"]);
  EXPECT_EQ(run.json["metrics"], simulated.json["metrics"]);
  EXPECT_NE(simulated.json["abort_reason"].get<std::string>().find(c.reason), std::string::npos)
      << simulated.json["abort_reason"];
}

INSTANTIATE_TEST_SUITE_P(InProcess, SimulateAndRun, kMatrixCases, case_name);

// --- cases driven through BenchSession with a Recorder (the hooks run_session lacks) ---------

struct RecordedSession {
  std::filesystem::path dir;
  SessionResult result;
};

template <typename Drive>
RecordedSession record(const std::string& name, LoopClock& clock, RigConnection& rig,
                       const Config& config, OperatorSignals* signals, Drive&& drive,
                       bool armed = true) {
  RecordedSession out;
  out.dir = testing::fresh_dir("matrix_" + name);
  std::filesystem::create_directories(out.dir);
  RecorderOptions ro;
  ro.dir = out.dir;
  ro.motor_count = 2;
  ro.with_truth = rig.has_truth();
  ro.status_line = false;
  Recorder recorder(ro);
  SessionPlan plan;
  plan.config = config;
  plan.duration_s = kRunS;
  plan.armed = armed;
  BenchSession session(plan, clock, rig, &recorder, signals);
  out.result = drive(session);
  recorder.stop();
  return out;
}

FaultFigures figures(const RecordedSession& s, const std::string& monitor, const std::string& fault,
                     double fault_at_s) {
  FaultFigures f;
  f.monitor = monitor;
  f.fault = fault;
  f.fault_at_s = fault_at_s;
  f.reason = s.result.reason;
  f.detected_at_s = s.result.outcome == SessionOutcome::kAborted ? s.result.reason_t_s : NAN;
  testing::measure_files(s.dir, f, s.result.counters.steps);
  return f;
}

TEST(FaultMatrixHooks, LoopOverruns) {
  Config config;
  testing::StallingSteps stalling(kFaultAtS, 30000);  // every step from then takes 1.5 T
  VirtualLoopClock clock(stalling);
  auto rig = make_builtin_rig(config, {}, clock);
  const auto s = record("overruns", clock, *rig, config, nullptr,
                        [](BenchSession& session) { return session.run(); });
  ASSERT_EQ(s.result.outcome, SessionOutcome::kAborted);
  auto f = figures(s, "loop overruns", "every step from 9 s takes 30 ms (T = 20 ms)", kFaultAtS);
  testing::report(f);
  // Six consecutive overruns, steps every 40 ms once they miss their deadlines.
  expect_safe_abort(f, "consecutive loop overruns", 7 * 2 * kStep);
}

// The drift watch: a gyro bias walk far above the emulator's default (so that the estimate runs
// off within a minute) against the accelerometer, the tilt limit left at its default. There is
// no fault instant: "fault at" is the first closed-loop row whose estimate is farther from the
// truth than the drift limit, and the watch must name it within a few filter time constants,
// before the tilt monitor sees the rig leave the level.
TEST(FaultMatrixDrift, AGyroBiasWalkIsStoppedByTheDriftWatchBeforeTheTiltMonitor) {
  const std::vector<std::string> overrides{"imu.gyro_bias_walk=0.003",
                                           "safety.drift_time_constant_s=1"};
  const auto s = testing::run_virtual("matrix_drift", "hold:value=0", 120.0, {}, overrides);
  ASSERT_EQ(s.exit_code, kExitAborted) << s.json.dump(2);
  double fault_at_s = NAN;
  for (std::size_t r = 0; r < s.csv.rows.size() && std::isnan(fault_at_s); ++r) {
    if (s.csv.text(r, "state") != "closed_loop") continue;
    const double off = s.csv.number(r, "est_angle_rad") - s.csv.number(r, "true_angle_rad");
    if (std::abs(off) > Config{}.safety.drift_limit_rad) fault_at_s = s.csv.number(r, "t_s");
  }
  ASSERT_FALSE(std::isnan(fault_at_s)) << "the estimate never drifted beyond the limit";
  std::string fault = "gyro bias walk (estimate off the truth by the limit)";
  for (const auto& o : overrides) fault += " --set " + o;
  auto f = testing::measure_session(s, "drift watch", fault, fault_at_s);
  testing::report(f);
  EXPECT_EQ(f.reason.find("tilt"), std::string::npos) << f.reason;
  expect_safe_abort(f, "angle estimate drifted", 3.0);
}

using testing::FailingRig;

TEST(FaultMatrixHooks, CanTxFailures) {
  Config config;
  VirtualLoopClock clock;
  FailingRig rig(make_builtin_rig(config, {}, clock), clock, clock.now_us() + 9'000'000);
  const auto s = record("tx_failures", clock, rig, config, nullptr,
                        [](BenchSession& session) { return session.run(); });
  ASSERT_EQ(s.result.outcome, SessionOutcome::kAborted);
  auto f = figures(s, "CAN tx failures", "every send refused from 9 s", kFaultAtS);
  // Nothing reaches the bus any more: the zero command cannot either. The emulated ESCs stop
  // their motors on their own after can.esc_command_timeout_s without a command.
  f.notes =
      "zeros cannot reach the bus; the ESCs stop on their command timeout "
      "(can.esc_command_timeout_s = " +
      std::to_string(config.can.esc_command_timeout_s).substr(0, 4) + " s)";
  testing::report(f);
  EXPECT_NE(f.reason.find("RawCommand not sent 3 times"), std::string::npos) << f.reason;
  EXPECT_LE(f.detected_at_s, kFaultAtS + 3 * kStep + kStep);
  EXPECT_LE(f.zero_row_at_s, f.detected_at_s + 1e-3);
  EXPECT_TRUE(std::isnan(f.zero_on_bus_at_s)) << "no zero command could have been sent";
  EXPECT_TRUE(f.files_intact);
}

TEST(FaultMatrixHooks, OperatorSignals) {
  Config config;
  for (int signals_sent : {1, 2}) {
    VirtualLoopClock clock;
    auto rig = make_builtin_rig(config, {}, clock);
    OperatorSignals signals;
    const auto s = record("signal" + std::to_string(signals_sent), clock, *rig, config, &signals,
                          [&](BenchSession& session) {
                            session.start();
                            while (session.session_time_s() < kFaultAtS)
                              EXPECT_TRUE(session.tick());
                            signals.request_stop(SIGINT);
                            session.tick();
                            if (signals_sent == 2) {
                              signals.request_stop(SIGINT);
                              session.tick();
                            }
                            while (session.tick()) {
                            }
                            return session.finish();
                          });
    if (signals_sent == 1) {
      auto f = figures(s, "operator signal (first)", "SIGINT at 9 s", kFaultAtS);
      f.detected_at_s = kFaultAtS;  // acted on in the next step: spool-down, not an abort
      f.reason = "(no abort: controlled spool-down over session.spool_down_s, outcome completed)";
      testing::report(f);
      EXPECT_EQ(s.result.outcome, SessionOutcome::kCompleted);
      EXPECT_TRUE(s.result.operator_stop);
      // Spool-down takes session.spool_down_s, then zeros.
      EXPECT_LE(f.zero_on_bus_at_s,
                kFaultAtS + config.session.spool_down_s + 2 * kStep + kBusSlack);
      EXPECT_TRUE(f.last_command_zero);
      EXPECT_TRUE(f.files_intact);
    } else {
      auto f = figures(s, "operator signal (second)", "SIGINT at 9 s, again one step later",
                       kFaultAtS + kStep);
      testing::report(f);
      ASSERT_EQ(s.result.outcome, SessionOutcome::kAborted);
      expect_safe_abort(f, "second stop signal", kStep);
    }
  }
}

// ArmingStatus (1100) and SafetyState (20000) on the bus: a dry run checks and calibrates the
// rig but never says FULLY_ARMED; an armed session says it from spool-up to the end of
// spool-down and DISARMED again before and after (the fault cases check the abort step).
TEST(ArmingState, DryRunNeverArmsAndAnArmedRunArmsOnlyWhileTheMotorsMaySpin) {
  for (const bool armed : {false, true}) {
    Config config;
    VirtualLoopClock clock;
    auto rig = make_builtin_rig(config, {}, clock);
    std::vector<SessionState> states;  // the state of each step
    const auto s = record(
        armed ? "arming_armed" : "arming_dry", clock, *rig, config, nullptr,
        [&](BenchSession& session) {
          session.start();
          while (session.tick()) states.push_back(session.state());
          return session.finish();
        },
        armed);
    ASSERT_EQ(s.result.outcome, SessionOutcome::kCompleted);
    std::ifstream log(s.dir / "can.log");
    const auto decoded = dronecan::decode_log(log, "can.log");
    std::size_t arming_frames = 0, safety_frames = 0, fully_armed = 0, safety_off = 0;
    for (const auto& t : decoded.transfers) {
      if (t.data_type_id == dronecan::ArmingStatus::kType.id) {
        dronecan::ArmingStatus a;
        ASSERT_EQ(dronecan::decode(t.payload, a), dronecan::DecodeStatus::kOk);
        ++arming_frames;
        fully_armed += a.status == dronecan::ArmingStatus::kStatusFullyArmed ? 1 : 0;
      } else if (t.data_type_id == dronecan::SafetyState::kType.id) {
        dronecan::SafetyState a;
        ASSERT_EQ(dronecan::decode(t.payload, a), dronecan::DecodeStatus::kOk);
        ++safety_frames;
        safety_off += a.status == dronecan::SafetyState::kStatusSafetyOff ? 1 : 0;
      }
    }
    // 12 s at 2 Hz, plus one message per change.
    EXPECT_GE(arming_frames, 24u);
    EXPECT_EQ(arming_frames, safety_frames);
    EXPECT_EQ(fully_armed, safety_off);
    if (!armed) {
      EXPECT_EQ(fully_armed, 0u);
    } else {
      // Armed for the spool-up, closed-loop and spool-down stretch only: about its length at
      // 2 Hz, and never in the first (checks) or last (disarmed) message.
      const auto spinning = std::count_if(states.begin(), states.end(), [](SessionState st) {
        return st == SessionState::kSpoolUp || st == SessionState::kClosedLoop ||
               st == SessionState::kSpoolDown;
      });
      const double spinning_s = static_cast<double>(spinning) * config.control.step_s;
      EXPECT_GT(spinning_s, 5.0);
      EXPECT_NEAR(static_cast<double>(fully_armed), spinning_s * config.can.arming_state_hz, 2.0);
      testing::FaultFigures f;
      testing::measure_files(s.dir, f, s.result.counters.steps);
      EXPECT_TRUE(f.last_arming_disarmed);
      EXPECT_FALSE(std::isnan(f.disarmed_on_bus_at_s));
    }
  }
}

}  // namespace
}  // namespace axisbench::bench
