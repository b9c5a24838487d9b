// Every way out of a real `axisbench` process zeroes the motors and finalises the files:
// a closed output pipe (`| head -3`) stops the printing and nothing else; SIGHUP
// (a dropped SSH session), SIGQUIT and a SIGPIPE sent by another process spool down like
// SIGTERM; Ctrl-C on `simulate` finalises as on `run`; and each monitor of the fault matrix
// still aborts, with zeros on the bus, while stdout and stderr are closed pipes.
// (Waits are bounded but assert nothing about time.)

#include <fcntl.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <fstream>
#include <string_view>
#include <thread>

#include <gtest/gtest.h>

#include "../faults/fault_test_support.hpp"
#include "axisbench/cli/cli.hpp"
#include "process_test_support.hpp"

namespace axisbench::bench {
namespace {

using testing::Child;
using testing::wait_exit;
using testing::wait_for_closed_loop;

// Starts `axisbench ARGS --out DIR` with stdout and stderr on one pipe. `close_output`: the read
// end is closed before the child runs, so its first write meets a closed pipe.
Child start(const std::string& name, std::vector<std::string> args, bool close_output) {
  Child c;
  c.dir = testing::fresh_dir(name);
  args.insert(args.end(), {"--out", c.dir.string(), "--set",
                           "session.calibration_file=" +
                               (testing::fresh_dir(name + "_cal") / "c.json").string()});
  int fds[2];
  EXPECT_EQ(pipe(fds), 0);
  if (close_output) ::close(fds[0]);
  c.pid = fork();
  if (c.pid == 0) {
    ::dup2(fds[1], STDOUT_FILENO);
    ::dup2(fds[1], STDERR_FILENO);
    ::close(fds[1]);
    if (!close_output) ::close(fds[0]);
    signal(SIGPIPE, SIG_DFL);  // as from a shell: the default action, which kills
    std::vector<char*> argv{const_cast<char*>(AXISBENCH_BINARY)};
    for (auto& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);
    execv(AXISBENCH_BINARY, argv.data());
    _exit(127);
  }
  ::close(fds[1]);
  c.output = close_output ? -1 : fds[0];
  return c;
}

// A real-time session against the built-in emulator with the widened limits of a slow machine
// (these tests are about exits and files, not about the monitors tripping first).
std::vector<std::string> realtime_run(const std::string& duration) {
  return {"run",
          "--config",
          AXISBENCH_SLOW_LIMITS,
          "--duration",
          duration,
          "--profile",
          "square:low=0,high=0.05,period=2",
          "--set",
          "session.calibration_s=0.5",
          "--set",
          "session.spool_up_s=0.3"};
}

// Reads whole lines from the child's output until one holds `needle`, `max_lines` of them or the
// end. (How many lines precede the first status line depends on the host's timing: a node event
// such as "node 20 (the IMU): new_node" may or may not come before it.)
std::string read_until_line_with(int fd, std::string_view needle, int max_lines) {
  std::string text;
  std::string line;
  char ch = 0;
  while (max_lines > 0 && ::read(fd, &ch, 1) == 1) {
    text += ch;
    line += ch;
    if (ch != '\n') continue;
    --max_lines;
    if (line.find(needle) != std::string::npos) break;
    line.clear();
  }
  return text;
}

// The files of a finished session: final session.json, no reserve left, the last RawCommand on
// the bus zero, can.log and session.csv whole.
testing::FaultFigures expect_final_files(const Child& c, const nlohmann::json& j) {
  EXPECT_NE(j["end_state"], "running") << j.dump(2);
  EXPECT_FALSE(std::filesystem::exists(c.dir / ".session.json.reserve"));
  testing::FaultFigures f;
  testing::measure_files(c.dir, f, j["counters"]["steps"].get<std::size_t>());
  EXPECT_TRUE(f.last_command_zero);
  EXPECT_TRUE(f.files_intact);
  return f;
}

TEST(ProcessExits, ClosedOutputPipeStopsPrintingAndTheSessionCarriesOn) {
  // `axisbench run --duration 6 | head`, the reader going away after the first status line (the
  // default design's margins shortfall goes to session.log only: the first line is the session's)
  Child c = start("pipe_head", realtime_run("6"), false);
  const std::string first = read_until_line_with(c.output, " mrad ", 12);
  EXPECT_NE(first.find(" mrad "), std::string::npos) << first;  // status lines, one a second
  ::close(c.output);
  ASSERT_EQ(wait_exit(c), kExitOk);
  const auto j = testing::read_json(c.dir / "session.json");
  EXPECT_EQ(j["end_state"], "disarmed");
  EXPECT_EQ(j["outcome"], "completed");
  EXPECT_FALSE(j["operator_stop"].get<bool>());
  expect_final_files(c, j);
  std::ifstream log(c.dir / "session.log");
  const std::string text((std::istreambuf_iterator<char>(log)), std::istreambuf_iterator<char>());
  EXPECT_NE(text.find("printing stopped, the session carries on"), std::string::npos);
}

struct SignalCase {
  int signo;
  const char* name;
};

class StopSignal : public ::testing::TestWithParam<SignalCase> {};

TEST_P(StopSignal, SpoolsDownAndFinalisesLikeSigterm) {
  const auto& p = GetParam();
  Child c = start(std::string("signal_") + p.name, realtime_run("60"), false);
  // Drain the output so the child never blocks on a full pipe.
  std::thread drain([fd = c.output] {
    char buffer[4096];
    while (::read(fd, buffer, sizeof buffer) > 0) {
    }
  });
  ASSERT_TRUE(wait_for_closed_loop(c, 50));
  kill(c.pid, p.signo);
  const int code = wait_exit(c);
  drain.join();
  ::close(c.output);
  ASSERT_EQ(code, kExitOk);
  const auto j = testing::read_json(c.dir / "session.json");
  EXPECT_EQ(j["end_state"], "disarmed");
  EXPECT_TRUE(j["operator_stop"].get<bool>());
  EXPECT_NE(j["stop_signal"].get<std::string>().find(p.name), std::string::npos) << j.dump(2);
  const auto csv = testing::read_csv(c.dir / "session.csv");
  bool spooled_down = false;
  for (std::size_t r = 0; r < csv.rows.size(); ++r)
    spooled_down |= csv.text(r, "state") == "spool_down";
  EXPECT_TRUE(spooled_down);
  expect_final_files(c, j);
}

INSTANTIATE_TEST_SUITE_P(Signals, StopSignal,
                         ::testing::Values(SignalCase{SIGHUP, "SIGHUP"},
                                           SignalCase{SIGQUIT, "SIGQUIT"},
                                           SignalCase{SIGPIPE, "SIGPIPE"},
                                           SignalCase{SIGTERM, "SIGTERM"}),
                         [](const auto& case_info) { return std::string(case_info.param.name); });

TEST(ProcessExits, CtrlCOnSimulateFinalisesAsOnRun) {
  Child c = start(
      "simulate_sigint",
      {"simulate", "--duration", "20000", "--profile", "hold:value=0", "--quiet", "--no-report"},
      false);
  ASSERT_TRUE(wait_for_closed_loop(c, 500));
  kill(c.pid, SIGINT);
  ASSERT_EQ(wait_exit(c), kExitOk);
  ::close(c.output);
  const auto j = testing::read_json(c.dir / "session.json");
  EXPECT_EQ(j["kind"], "simulate");
  EXPECT_EQ(j["end_state"], "disarmed");
  EXPECT_TRUE(j["operator_stop"].get<bool>());
  EXPECT_NE(j["stop_signal"].get<std::string>().find("SIGINT"), std::string::npos);
  expect_final_files(c, j);
}

// simulate is the session: a bus fault trips its monitor, zeros follow, as on `run`.
TEST(ProcessExits, SimulateAbortsOnTheImuSilenceMonitorAsRunDoes) {
  Child c = start("simulate_imu_silence",
                  {"simulate", "--fault", "imu-silence@8", "--quiet", "--no-report"}, true);
  ASSERT_EQ(wait_exit(c), kExitAborted);
  const auto j = testing::read_json(c.dir / "session.json");
  EXPECT_EQ(j["end_state"], "aborted");
  EXPECT_NE(j["abort_reason"].get<std::string>().find("IMU (node 20) silent"), std::string::npos);
  const auto f = expect_final_files(c, j);
  EXPECT_LE(f.zero_on_bus_at_s, j["abort_time_s"].get<double>() + 0.002);
}

struct ClosedPipeCase {
  const char* name;
  std::vector<std::string> args;  ///< --fault and --set options
  const char* reason;
};

class FaultWithClosedPipe : public ::testing::TestWithParam<ClosedPipeCase> {};

// The fault matrix's monitors (tests/faults/test_fault_matrix.cpp) once more, as a process whose
// stdout and stderr are closed pipes from the start: the console is lost, the monitor is not.
TEST_P(FaultWithClosedPipe, TheMonitorStillAbortsWithZerosOnTheBus) {
  const auto& p = GetParam();
  // Faults at 9 s, 3 s into the closed loop: the default rig's cold bus passes the pre-arm
  // checks at ~3 s, then 2 s calibration and 1 s spool-up.
  std::vector<std::string> args{"run",       "--virtual-clock", "--duration", "15",
                                "--profile", "hold:value=0",    "--no-report"};
  args.insert(args.end(), p.args.begin(), p.args.end());
  Child c = start(std::string("closed_pipe_") + p.name, args, true);
  ASSERT_EQ(wait_exit(c), kExitAborted);
  const auto j = testing::read_json(c.dir / "session.json");
  EXPECT_EQ(j["end_state"], "aborted");
  EXPECT_NE(j["abort_reason"].get<std::string>().find(p.reason), std::string::npos)
      << j["abort_reason"];
  const auto f = expect_final_files(c, j);
  EXPECT_LE(f.zero_on_bus_at_s, j["abort_time_s"].get<double>() + 0.002);
}

INSTANTIATE_TEST_SUITE_P(
    Monitors, FaultWithClosedPipe,
    ::testing::Values(
        ClosedPipeCase{"imu_silence", {"--fault", "imu-silence@9"}, "IMU (node 20) silent"},
        ClosedPipeCase{"imu_stuck", {"--fault", "imu-stuck@9"}, "stuck"},
        ClosedPipeCase{"imu_nan", {"--fault", "imu-nan@9"}, "non-finite IMU data"},
        ClosedPipeCase{"esc_silence", {"--fault", "esc-silence:1@9"}, "ESC 1 (node 30) silent"},
        ClosedPipeCase{
            "tilt",
            {"--fault", "torque-step:3@9", "--set", "safety.tracking_error_limit_rad=1.0"},
            "tilt beyond"},
        ClosedPipeCase{
            "tracking",
            {"--fault", "torque-step:0.6@9", "--set", "safety.tracking_error_limit_rad=0.01"},
            "tracking error"}),
    [](const auto& case_info) { return std::string(case_info.param.name); });

// plant-emulator's exit statuses are the bench's: a bad option is 2 (not CLI11's own 106), an
// interface the check refuses is 4, with no advice to leave out a --can it requires; --version
// answers.
TEST(ProcessExits, PlantEmulatorExitsWithTheBenchsStatuses) {
  const auto run = [](const std::string& args, std::string* text = nullptr) {
    const std::string command = std::string(PLANT_EMULATOR_BINARY) + " " + args + " 2>&1";
    FILE* pipe = ::popen(command.c_str(), "r");
    std::string out;
    char buffer[512];
    while (pipe != nullptr && std::fgets(buffer, sizeof buffer, pipe) != nullptr) out += buffer;
    const int status = pipe != nullptr ? ::pclose(pipe) : -1;
    if (text != nullptr) *text = out;
    return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  };
  std::string text;
  EXPECT_EQ(run("--no-such-option", &text), kExitConfig) << text;
  EXPECT_EQ(run("--can ''", &text), kExitConfig) << text;
  EXPECT_NE(text.find("an empty or blank interface name"), std::string::npos) << text;
  EXPECT_EQ(run("--can axbnosuch0 --duration 1", &text), kExitPreArm) << text;
  EXPECT_NE(text.find("axbnosuch0"), std::string::npos) << text;
  EXPECT_EQ(text.find("without --can"), std::string::npos) << text;
  EXPECT_EQ(run("--version", &text), kExitOk);
  EXPECT_FALSE(text.empty());
}

}  // namespace
}  // namespace axisbench::bench
