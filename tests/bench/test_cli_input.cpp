// Bad input is refused before anything spins:
// the command line entry run_cli, in-process, with every refusal asserted by its exit status
// (2), the words of its message, and the absence of a session folder.

#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <iterator>
#include <sstream>
#include <string>
#include <vector>

#include <arpa/inet.h>
#include <fmt/format.h>
#include <gtest/gtest.h>
#include <netinet/in.h>

#include "axisbench/cli/cli.hpp"
#include "axisbench/config/config.hpp"
#include "axisbench/record/session_files.hpp"
#include "axisbench/session/session_checks.hpp"
#include "cli_test_support.hpp"
#include "session_test_support.hpp"

namespace axisbench::bench {
namespace {

namespace fs = std::filesystem;

using testing::cli;
using testing::CliResult;

std::string joined(const std::vector<std::string>& args) {
  std::string s;
  for (const auto& a : args) s += (s.empty() ? "" : " ") + a;
  return s;
}

struct Refusal {
  std::string name;
  std::vector<std::string> args;       ///< after `axisbench`; --out is appended for sessions
  std::vector<std::string> fragments;  ///< each must appear in the message
  bool session = true;                 ///< a session command: --out DIR must not be created
};

std::ostream& operator<<(std::ostream& os, const Refusal& r) { return os << joined(r.args); }

class Refused : public ::testing::TestWithParam<Refusal> {};

// The refusal: exit status 2, the message names what is wrong and what is allowed, no folder,
// no number of 300 digits.
TEST_P(Refused, WithExitStatus2AndAMessageNamingWhy) {
  const auto& c = GetParam();
  const fs::path out = testing::fresh_dir("cli_" + c.name);
  std::vector<std::string> args = c.args;
  if (c.session) {
    args.push_back("--out");
    args.push_back(out.string());
  }
  const auto r = cli(args);
  EXPECT_EQ(r.code, kExitConfig) << joined(args) << "\nstdout: " << r.out << "\nstderr: " << r.err;
  for (const auto& f : c.fragments)
    EXPECT_NE(r.err.find(f), std::string::npos) << "missing '" << f << "' in: " << r.err;
  EXPECT_EQ(r.err.find("0000000000"), std::string::npos) << r.err;
  EXPECT_EQ(r.err.find("0.000000"), std::string::npos) << r.err;
  if (c.session) {
    EXPECT_FALSE(fs::exists(out)) << "a session folder was created for a refusal";
  }
}

std::string name_of(const ::testing::TestParamInfo<Refusal>& info) { return info.param.name; }

// The files below are written while the test cases are instantiated, i.e. by every process
// ctest starts for one case: a folder per process, or parallel cases rewrite each other's file.
std::string per_process(const std::string& name) { return name + "_" + std::to_string(::getpid()); }

// A tune plan file (in a temp folder) with `manoeuvre` as its [manoeuvre] table's body.
std::string plan_file(const std::string& name, const std::string& manoeuvre) {
  const auto dir = testing::fresh_dir(per_process("plan_" + name));
  fs::create_directories(dir);
  const auto path = dir / "plan.toml";
  std::ofstream(path) << "[manoeuvre]\n" << manoeuvre << "\n[[candidate]]\nname = \"base\"\n";
  return path.string();
}

// A config file (in a temp folder) with `text`.
std::string config_file(const std::string& name, const std::string& text) {
  const auto dir = testing::fresh_dir(per_process("config_" + name));
  fs::create_directories(dir);
  const auto path = dir / "bench.toml";
  std::ofstream(path) << text;
  return path.string();
}

const std::string kVc = "--virtual-clock";

// A port of 127.0.0.1 this process listens on as long as it runs (the socket is kept open on
// purpose), for --live to find in use.
std::string held_port() {
  static const std::string kPort = [] {
    const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    socklen_t size = sizeof a;
    if (fd < 0 || ::bind(fd, reinterpret_cast<sockaddr*>(&a), size) != 0 || ::listen(fd, 1) != 0 ||
        ::getsockname(fd, reinterpret_cast<sockaddr*>(&a), &size) != 0)
      return std::string("0");
    return std::to_string(ntohs(a.sin_port));
  }();
  return kPort;
}

// --live: a bad port, an address that is not an IP literal or not this machine's, a
// port in use: refused with the reason before any folder, before anything spins.
INSTANTIATE_TEST_SUITE_P(
    LiveView, Refused,
    ::testing::Values(
        Refusal{"live_port_too_big", {"run", kVc, "--live", "99999"}, {"--live", "[1, 65535]"}},
        Refusal{"live_port_zero", {"simulate", "--live", "127.0.0.1:0"}, {"port '0'"}},
        Refusal{"live_port_word", {"simulate", "--live", "http"}, {"port 'http'"}},
        Refusal{"live_bad_ipv4",
                {"tune", kVc, "--plan", plan_file("live", "profile = \"hold:value=0.05\""),
                 "--live", "300.1.1.1:8000"},
                {"'300.1.1.1' is not an IP address"}},
        Refusal{"live_dns_name",
                {"identify", kVc, "--live", "bench.example:8000"},
                {"'bench.example' is not an IP address"}},
        Refusal{"live_ipv6_unbracketed", {"run", kVc, "--live", "::1:8000"}, {"[ADDR]:PORT"}},
        Refusal{"live_not_this_machine",
                {"run", kVc, "--live", "192.0.2.1:8000"},
                {"--live 192.0.2.1:8000", "cannot listen there"}},
        Refusal{"live_port_in_use",
                {"simulate", "--live", "127.0.0.1:" + held_port()},
                {"cannot listen there", "in use"}}),
    name_of);

// An existing folder that is not a session's (no session.json), for report --serve.
std::string not_a_session_folder() {
  const auto dir = testing::fresh_dir(per_process("cli_not_a_session"));
  std::filesystem::create_directories(dir);
  return dir.string();
}

// report --serve: a folder that is not a session's, the --live rules for the
// endpoint (named --serve), and the options that write, which --serve never does.
INSTANTIATE_TEST_SUITE_P(
    ReportServe, Refused,
    ::testing::Values(Refusal{"serve_not_a_session",
                              {"report", not_a_session_folder(), "--serve"},
                              {"report --serve", "not a session folder", "no session.json"},
                              false},
                      Refusal{"serve_port_too_big",
                              {"report", not_a_session_folder(), "--serve", "70000"},
                              {"--serve '70000'", "[1, 65535]"},
                              false},
                      Refusal{"serve_with_out",
                              {"report", not_a_session_folder(), "--serve", "--out", "x"},
                              {"--serve", "excludes", "--out"},
                              false}),
    name_of);

// Row 3: every number option of every subcommand, and every number inside a spec, refuses NaN
// and infinities, naming the option and the allowed range.
INSTANTIATE_TEST_SUITE_P(
    Row3NonFinite, Refused,
    ::testing::Values(Refusal{"simulate_duration_nan",
                              {"simulate", "--duration", "nan"},
                              {"--duration", "'nan'", "[0.5, 86400]"}},
                      Refusal{"simulate_duration_inf",
                              {"simulate", "--duration", "inf"},
                              {"--duration", "[0.5, 86400]"}},
                      Refusal{"run_duration_nan",
                              {"run", kVc, "--duration", "nan"},
                              {"--duration", "'nan'", "[0.5, 1e+07]"}},
                      Refusal{"run_duration_minus_inf",
                              {"run", kVc, "--duration", "-inf"},
                              {"--duration", "[0.5, 1e+07]"}},
                      Refusal{"simulate_seed_nan", {"simulate", "--seed", "nan"}, {"--seed"}},
                      Refusal{"run_cpu_nan", {"run", kVc, "--rt", "--cpu", "nan"}, {"--cpu"}},
                      Refusal{"profile_number_nan",
                              {"simulate", "--profile", "hold:value=nan"},
                              {"hold:value=nan", "not a number"}},
                      Refusal{"fault_torque_nan",
                              {"simulate", "--fault", "torque-step:nan@6"},
                              {"torque-step:nan@6", "bad torque", "[-20, 20]"}},
                      Refusal{"fault_time_inf",
                              {"simulate", "--fault", "torque-step:0.1@inf"},
                              {"torque-step:0.1@inf", "bad time"}},
                      Refusal{"excitation_nan",
                              {"identify", kVc, "--excitation", "multisine:amp=nan,f0=1,f1=8"},
                              {"multisine:amp=nan,f0=1,f1=8", "not a number"}},
                      Refusal{"set_real_nan",
                              {"simulate", "--set", "control.step_s=nan"},
                              {"control.step_s", "[0.001, 0.1]"}},
                      Refusal{"set_real_inf",
                              {"run", kVc, "--set", "safety.tilt_limit_rad=inf"},
                              {"safety.tilt_limit_rad", "[0.01, 1.5]"}},
                      Refusal{"config_set_nan",
                              {"config", "--set", "control.inertia=nan"},
                              {"control.inertia", "[0.001, 10]"},
                              false},
                      Refusal{"plan_number_nan",
                              {"tune", kVc, "--plan",
                               plan_file("nan", "profile = \"hold:value=0.05\"\nduration_s = nan")},
                              {"manoeuvre.duration_s", "[0.5, 3600]"}}),
    name_of);

// `axisbench design`: every option's bad input, and the margins config keys, refused before any
// folder is made.
INSTANTIATE_TEST_SUITE_P(
    DesignOptions, Refused,
    ::testing::Values(Refusal{"design_no_config",
                              {"design", "--config", "/nonexistent/bench.toml"},
                              {"--config", "/nonexistent/bench.toml"}},
                      Refusal{"design_bad_set",
                              {"design", "--set", "design.min_gain=2"},
                              {"design.min_gain", "design.min_gain_margin"}},
                      Refusal{"design_internal_model",
                              {"design", "--set", "control.internal_model=euler"},
                              {"control.internal_model", "paper, exact"}},
                      Refusal{"design_min_gain_margin",
                              {"design", "--set", "design.min_gain_margin=-1"},
                              {"design.min_gain_margin", "[0, 100]"}},
                      Refusal{"design_min_phase_margin_nan",
                              {"design", "--set", "design.min_phase_margin_deg=nan"},
                              {"design.min_phase_margin_deg", "[0, 90]"}},
                      Refusal{"design_enforce_not_bool",
                              {"design", "--set", "design.enforce_margins=2"},
                              {"design.enforce_margins", "true or false"}},
                      Refusal{"design_command_delay",
                              {"design", "--set", "design.command_delay_s=1"},
                              {"design.command_delay_s", "[0, 0.1]"}},
                      Refusal{"design_unknown_option", {"design", "--every"}, {"--every"}},
                      Refusal{"design_all_takes_no_value", {"design", "--all=maybe"}, {"--all"}},
                      Refusal{"design_bad_gains",
                              {"design", "--set", "control.feedback_gamma=[0.3, 2.5, 0.3]"},
                              {"control.feedback_gamma", "unit circle"}},
                      // Enforced, the paper's Table 1 design (gain margin 1.54) refuses to run.
                      Refusal{"simulate_enforced_margins",
                              {"simulate", "--set", "design.enforce_margins=true"},
                              {"design.min_gain_margin = 2", "gain margin 1.54"}},
                      Refusal{"run_enforced_phase_margin",
                              {"run", kVc, "--set", "design.enforce_margins=true", "--set",
                               "design.min_gain_margin=0"},
                              {"phase margin 32.5 deg", "design.min_phase_margin_deg = 35"}}),
    name_of);

// Row 4: a target beyond the tilt limit (or absurd profile numbers) is refused before arming.
INSTANTIATE_TEST_SUITE_P(
    Row4ProfilePeak, Refused,
    ::testing::Values(
        Refusal{"simulate_hold_beyond_tilt",
                {"simulate", "--profile", "hold:value=0.5"},
                {"hold:value=0.5", "0.5 rad", "safety.tilt_limit_rad (0.35 rad)"}},
        Refusal{"run_hold_beyond_tilt",
                {"run", kVc, "--profile", "hold:value=0.5"},
                {"hold:value=0.5", "safety.tilt_limit_rad"}},
        Refusal{"run_real_time_hold_beyond_tilt",
                {"run", "--profile", "square:low=-0.4,high=0.1,period=4"},
                {"asks for 0.4 rad", "safety.tilt_limit_rad"}},
        Refusal{"sine_beyond_lowered_tilt",
                {"simulate", "--set", "safety.tilt_limit_rad=0.05", "--profile",
                 "sine:amp=0.1,freq=0.5"},
                {"0.1 rad", "safety.tilt_limit_rad (0.05 rad)"}},
        Refusal{"step_at_the_tilt_limit",
                {"simulate", "--profile", "step:amp=0.349,at=7"},
                {"asks for 0.349 rad", "within safety.tracking_error_limit_rad (0.1 rad)",
                 "safety.tilt_limit_rad (0.35 rad)", "within +-0.25 rad"}},
        Refusal{"square_inside_the_tilt_margin",
                {"run", kVc, "--profile", "square:low=-0.26,high=0.1,period=4"},
                {"asks for 0.26 rad", "within +-0.25 rad"}},
        Refusal{"hold_beyond_any_stop",
                {"simulate", "--profile", "hold:value=3.2"},
                {"value=3.2 is out of range [-3.1, 3.1] rad"}},
        Refusal{"huge_high",
                {"simulate", "--profile", "square:low=0,high=1e308,period=4"},
                {"high=1e+308 is out of range [-3.1, 3.1] rad"}},
        Refusal{"tune_manoeuvre_beyond_tilt",
                {"tune", kVc, "--plan",
                 plan_file("peak", "profile = \"step:amp=0.5,at=1\"\nduration_s = 4")},
                {"step:amp=0.5,at=1", "safety.tilt_limit_rad"}}),
    name_of);

// Row 5: fault magnitudes bounded, the range in the message; what a factor does to the rig is
// compared with the config key's own range.
INSTANTIATE_TEST_SUITE_P(
    Row5FaultMagnitudes, Refused,
    ::testing::Values(
        Refusal{"torque_step_huge",
                {"simulate", "--fault", "torque-step:1e308@6"},
                {"torque-step:1e308@6", "bad torque '1e308'", "[-20, 20]"}},
        Refusal{"imbalance_huge",
                {"run", kVc, "--fault", "imbalance:-1e9"},
                {"imbalance:-1e9", "[-20, 20]"}},
        Refusal{"gyro_noise_huge",
                {"simulate", "--fault", "gyro-noise:1e12"},
                {"gyro-noise:1e12", "[0.001, 1000]"}},
        Refusal{"gyro_noise_beyond_the_config_range",
                {"simulate", "--fault", "gyro-noise:500"},
                {"gyro-noise:500", "imu.gyro_noise_density 0.15", "[0, 0.1]"}},
        Refusal{"gyro_noise_without_noise",
                {"simulate", "--set", "imu.gyro_noise_density=0", "--fault", "gyro-noise:3"},
                {"gyro-noise:3", "imu.gyro_noise_density is 0"}},
        Refusal{"inertia_tiny",
                {"simulate", "--fault", "inertia:1e-12"},
                {"inertia:1e-12", "bad factor '1e-12'", "[0.001, 1000]"}},
        Refusal{"inertia_beyond_the_config_range",
                {"run", kVc, "--fault", "inertia:0.01"},
                {"inertia:0.01", "rig.inertia 0.0004", "[0.001, 10]"}},
        Refusal{"imbalance_sum_beyond_the_config_range",
                {"run", kVc, "--set", "rig.imbalance_nm=10", "--fault", "imbalance:15"},
                {"imbalance:15", "rig.imbalance_nm 25", "[-20, 20]"}}),
    name_of);

// Row 6: a fault that cannot act is refused, naming why.
INSTANTIATE_TEST_SUITE_P(
    Row6FaultsThatCannotAct, Refused,
    ::testing::Values(Refusal{"after_the_end",
                              {"run", kVc, "--fault", "imu-silence@100", "--duration", "8"},
                              {"imu-silence@100", "after the session ends at 9 s", "never act"}},
                      Refusal{"simulate_after_the_end",
                              {"simulate", "--fault", "torque-step:0.1@30", "--duration", "8"},
                              {"torque-step:0.1@30", "after the session ends"}},
                      Refusal{"esc_index_not_configured",
                              {"run", kVc, "--fault", "esc-silence:5@6"},
                              {"esc-silence:5@6", "ESC index 5", "can.esc_indices = [0, 1]"}},
                      Refusal{"esc_refuse_index_not_configured",
                              {"run", kVc, "--fault", "esc-refuse:3@6"},
                              {"esc-refuse:3@6", "ESC index 3", "can.esc_indices = [0, 1]"}},
                      Refusal{"foreign_flood_from_the_imu",
                              {"run", kVc, "--fault", "foreign-flood:20@6"},
                              {"foreign-flood:20@6", "node 20", "can.imu_node_id"}},
                      Refusal{"foreign_flood_from_an_esc",
                              {"run", kVc, "--fault", "foreign-flood:30@6"},
                              {"node 30", "can.esc_node_ids = [30, 30]"}},
                      Refusal{"foreign_flood_from_the_bench",
                              {"run", kVc, "--fault", "foreign-flood:100@6"},
                              {"node 100", "can.bench_node_id"}},
                      Refusal{"one_drop_acts",
                              {"run", kVc, "--fault", "drop:0.1", "--fault", "drop:0.2"},
                              {"drop:0.1", "drop:0.2", "give it once"}}),
    name_of);

// Row 7: a duration that ends before the loop closes.
INSTANTIATE_TEST_SUITE_P(
    Row7DurationTooShort, Refused,
    ::testing::Values(Refusal{"run_one_second",
                              {"run", kVc, "--duration", "1"},
                              {"--duration 1 s ends before the loop closes",
                               "shortest duration with a closed loop is 4.2 s"}},
                      Refusal{"run_real_time_one_second",
                              {"run", "--duration", "1"},
                              {"ends before the loop closes"}},
                      Refusal{"simulate_long_spool_up",
                              {"simulate", "--set", "session.spool_up_s=25", "--duration", "5"},
                              {"--duration 5 s", "session.spool_up_s = 25 s", "is 28.2 s"}}),
    name_of);

// Row 11: every key holding a spec is checked when the config is loaded.
INSTANTIATE_TEST_SUITE_P(
    Row11KeysAtLoad, Refused,
    ::testing::Values(Refusal{"config_manoeuvre",
                              {"config", "--set", "identify.manoeuvre=garbage"},
                              {"identify.manoeuvre", "garbage"},
                              false},
                      Refusal{"config_excitation",
                              {"config", "--set", "identify.excitation=multisine:amp=0.5"},
                              {"identify.excitation", "missing 'f0='"},
                              false},
                      Refusal{"identify_manoeuvre",
                              {"identify", kVc, "--set", "identify.manoeuvre=garbage"},
                              {"identify.manoeuvre"}},
                      Refusal{
                          "run_manoeuvre_in_a_file",
                          {"run", kVc, "--config",
                           config_file("manoeuvre", "[identify]\nmanoeuvre = \"sine:amp=0.1\"\n")},
                          {"identify.manoeuvre", "bench.toml", "missing 'freq='"}}),
    name_of);

// Row 12 (command line) and the smaller ones.
INSTANTIATE_TEST_SUITE_P(
    Row12AndSmallerOnes, Refused,
    ::testing::Values(
        Refusal{"unknown_command",
                {"simulat"},
                {"unknown command 'simulat'; did you mean 'simulate'?"},
                false},
        Refusal{"unknown_command_far", {"frobnicate"}, {"unknown command 'frobnicate'"}, false},
        Refusal{"config_keys_with_bad_set",
                {"config", "--keys", "--set", "control.step_s=9"},
                {"control.step_s", "[0.001, 0.1]"},
                false},
        Refusal{"gamma_length",
                {"config", "--set", "control.guidance_gamma=[0.2, 0.3]"},
                {"control.guidance_gamma", "needs 3 numbers, got an array of 2"},
                false},
        Refusal{"cross_key_names_the_file",
                {"config", "--config", config_file("pair", "[rig]\nplant_step_s = 0.0003\n")},
                {"bench.toml", "control.step_s", "rig.plant_step_s"},
                false},
        Refusal{"cross_key_names_the_override",
                {"config", "--set", "control.actuator_pole=60"},
                {"with --set control.actuator_pole=60", "inconsistent pair"},
                false},
        Refusal{"tilt_limit_beyond_the_stops",
                {"config", "--set", "safety.tilt_limit_rad=0.8"},
                {"safety.tilt_limit_rad (0.8 rad)", "rig.stop_angle_rad (0.7 rad)"},
                false},
        Refusal{"babble_alone",
                {"run", kVc, "--fault", "babble"},
                {"'babble' needs its arguments: babble@T[+D]"}},
        Refusal{"imu_silence_alone",
                {"run", kVc, "--fault", "imu-silence"},
                {"'imu-silence' needs its arguments: imu-silence@T"}},
        Refusal{"duplicate_profile_key",
                {"simulate", "--profile", "square:low=0,low=0.1,high=0.1,period=4"},
                {"'low=' is given twice"}},
        Refusal{"negative_at",
                {"simulate", "--profile", "step:amp=0.1,at=-1"},
                {"at=-1 is out of range [0, 1e+07] s"}},
        Refusal{"frequency_huge",
                {"simulate", "--profile", "sine:amp=0.1,freq=1e9"},
                {"freq=1e+09 is out of range [0, 500] Hz"}},
        Refusal{"frequency_beyond_nyquist",
                {"run", kVc, "--profile", "sine:amp=0.1,freq=30"},
                {"30 Hz", "Nyquist frequency 25 Hz", "control.step_s = 0.02"}},
        Refusal{"square_beyond_nyquist",
                {"simulate", "--profile", "square:low=0,high=0.1,period=0.01"},
                {"Nyquist frequency 25 Hz"}},
        Refusal{"excitation_beyond_nyquist",
                {"identify", kVc, "--excitation", "multisine:amp=0.3,f0=1,f1=40"},
                {"40 Hz", "Nyquist frequency 25 Hz"}},
        Refusal{"excitation_huge_amplitude",
                {"identify", kVc, "--excitation", "prbs:amp=1e308,band=5"},
                {"amp=1e+308 is out of range [0, 20] N m"}},
        Refusal{"label_with_out",
                {"simulate", "--label", "x"},
                {"--label names the default folder", "with --out give the folder name itself"}},
        Refusal{"run_label_with_out", {"run", kVc, "--label", "x"}, {"--label"}},
        Refusal{"cpu_without_rt", {"run", kVc, "--cpu", "0"}, {"--cpu requires --rt"}},
        Refusal{"cpu_not_online",
                {"run", kVc, "--rt", "--cpu", "4095"},
                {"--cpu", "CPU 4095 is not an online CPU of this machine: CPUs "}},
        Refusal{"controller_twice",
                {"simulate", "--controller", "pid", "--set", "control.controller=ladrc"},
                {"--controller and --set control.controller=ladrc", "give it once"}},
        Refusal{"seed_twice",
                {"simulate", "--seed", "3", "--set", "session.seed=4"},
                {"--seed and --set session.seed=4"}}),
    name_of);

// The command line's words: a label is one safe folder-name part, a --set one line of text,
// numbers decimal, an interface name as long as the kernel's at most.
INSTANTIATE_TEST_SUITE_P(
    CommandLineWords, Refused,
    ::testing::Values(
        Refusal{"label_climbs_out",
                {"simulate", "--label", "x/../../.."},
                {"--label 'x/../../..'", "A-Z a-z 0-9 . _ -"}},
        Refusal{"label_dot_dot", {"run", kVc, "--label", ".."}, {"not '.' or '..'"}},
        Refusal{"label_space", {"simulate", "--label", "my run"}, {"--label 'my run'"}},
        Refusal{"set_value_with_a_newline",
                {"simulate", "--set", "control.controller=pid\nsession.seed=3"},
                {"--set control.controller:", "control character (0x0a)"}},
        Refusal{"set_key_with_a_carriage_return",
                {"config", "--set", "session.seed\r=3"},
                {"--set session.seed:", "control character (0x0d)"},
                false},
        Refusal{"duration_hex",
                {"simulate", "--duration", "0x10"},
                {"'0x10' is not a decimal number", "[0.5, 86400] s"}},
        Refusal{"duration_negative",
                {"simulate", "--duration", "-1"},
                {"'-1' must be above 0 s", "[0.5, 86400] s"}},
        Refusal{"duration_zero", {"run", kVc, "--duration", "0"}, {"'0' must be above 0 s"}},
        Refusal{"duration_too_long",
                {"simulate", "--duration", "1e6"},
                {"'1e6' is out of range", "[0.5, 86400] s"}},
        Refusal{"seed_hex", {"simulate", "--seed", "0x10"}, {"'0x10' is not a decimal integer"}},
        Refusal{"node_hex",
                {"param", "--node", "0x10", "list"},
                {"--node", "'0x10' is not a decimal integer"},
                false},
        Refusal{"listen_hex",
                {"nodes", "--listen", "0x2"},
                {"--listen", "'0x2' is not a decimal number"},
                false},
        Refusal{"can_name_too_long",
                {"run", "--can", "can_interface_16"},
                {"'can_interface_16' is 16 characters", "at most 15 (IFNAMSIZ - 1)"}},
        Refusal{"nodes_can_name_too_long",
                {"nodes", "--can", "abcdefghijklmnopq"},
                {"at most 15"},
                false}),
    name_of);

TEST(CliInput, VersionPrintsTheSoftwareVersion) {
  const auto r = cli({"--version"});
  EXPECT_EQ(r.code, kExitOk) << r.err;
  EXPECT_NE(r.out.find(software_version()), std::string::npos) << r.out;
}

TEST(CliInput, ConfigKeysStillListsWithAGoodSet) {
  const auto r = cli({"config", "--keys", "--set", "control.step_s=0.01"});
  EXPECT_EQ(r.code, kExitOk) << r.err;
  EXPECT_NE(r.out.find("control.step_s"), std::string::npos);
}

// The number in the refusal of a short duration, read back from its message.
double shortest_from_message(const std::string& err) {
  const std::string marker = "the shortest duration with a closed loop is ";
  const auto at = err.find(marker);
  if (at == std::string::npos) return NAN;
  return std::strtod(err.c_str() + at + marker.size(), nullptr);
}

// Row 7: the duration the refusal states does close the loop (virtual clock: deterministic).
TEST(CliInput, TheShortestDurationStatedGivesAClosedLoop) {
  const std::string cal =
      "session.calibration_file=" + (testing::fresh_dir("shortest_cal") / "c.json").string();
  for (const std::string command : {"run", "simulate"}) {
    SCOPED_TRACE(command);
    // Static nodes: their checks take the two IMU samples shortest_session_duration_s()
    // counts. A cold bus's allocation takes longer than its bound: the next test.
    std::vector<std::string> base{command, "--set", "session.spool_up_s=0.5", "--set", cal};
    for (const auto& o : testing::static_nodes()) base.insert(base.end(), {"--set", o});
    if (command == "run") base.push_back(kVc);
    auto refused = base;
    refused.insert(refused.end(), {"--duration", "2"});
    const auto r = cli(refused);
    ASSERT_EQ(r.code, kExitConfig) << r.err;
    const double shortest = shortest_from_message(r.err);
    ASSERT_TRUE(std::isfinite(shortest)) << r.err;
    EXPECT_DOUBLE_EQ(shortest, shortest_session_duration_s([] {
                       Config c;
                       c.session.spool_up_s = 0.5;
                       return c;
                     }()));
    const auto out = testing::fresh_dir("shortest_" + command);
    auto accepted = base;
    accepted.insert(accepted.end(), {"--duration", fmt::format("{:g}", shortest), "--out",
                                     out.string(), "--quiet", "--no-report"});
    const auto a = cli(accepted);
    ASSERT_EQ(a.code, kExitOk) << a.err;
    const auto j = testing::read_json(out / "session.json");
    EXPECT_GT(j["metrics"]["closed_loop_steps"].get<std::uint64_t>(), 0u) << j["metrics"].dump();
  }
}

// A cold bus (the default AP_Periph boards boot with the session and get their IDs by
// allocation): the stated shortest duration counts the allocator's listening, and a session
// whose checks then take longer ends before arming, never spinning a motor, and names the
// duration that closes the loop; that duration does.
double duration_from_refusal(const std::string& text) {
  const std::string marker = "give --duration ";
  const auto at = text.find(marker);
  if (at == std::string::npos) return NAN;
  return std::strtod(text.c_str() + at + marker.size(), nullptr);
}

TEST(CliInput, OnAColdBusChecksTooLongForTheLoopEndTheSessionBeforeArming) {
  const std::string cal =
      "session.calibration_file=" + (testing::fresh_dir("cold_bus_cal") / "c.json").string();
  const auto refused = cli({"simulate", "--duration", "1", "--set", cal});
  ASSERT_EQ(refused.code, kExitConfig) << refused.err;
  const double shortest = shortest_from_message(refused.err);
  EXPECT_DOUBLE_EQ(shortest, shortest_session_duration_s(Config{}, true));
  EXPECT_NE(refused.err.find("node-ID allocation"), std::string::npos) << refused.err;

  const auto out = testing::fresh_dir("cold_bus_short");
  const auto late = cli({"simulate", "--duration", fmt::format("{:g}", shortest), "--set", cal,
                         "--out", out.string(), "--no-report"});
  ASSERT_EQ(late.code, kExitPreArm) << late.err;
  EXPECT_NE(late.out.find("nothing was armed"), std::string::npos) << late.out;
  const auto j = testing::read_json(out / "session.json");
  EXPECT_EQ(j["outcome"], "refused");
  EXPECT_EQ(j["metrics"]["closed_loop_steps"].get<std::uint64_t>(), 0u);
  const auto csv = testing::read_csv(out / "session.csv");
  for (std::size_t k = 0; k < csv.rows.size(); ++k) {
    const std::string& state = csv.text(k, "state");
    ASSERT_TRUE(state != "spool_up" && state != "closed_loop") << "row " << k << ": " << state;
  }
  const double enough = duration_from_refusal(late.out);
  ASSERT_TRUE(std::isfinite(enough)) << late.out;
  const auto out2 = testing::fresh_dir("cold_bus_enough");
  const auto ok = cli({"simulate", "--duration", fmt::format("{:g}", enough), "--set", cal, "--out",
                       out2.string(), "--no-report", "--quiet"});
  ASSERT_EQ(ok.code, kExitOk) << ok.err;
  const auto j2 = testing::read_json(out2 / "session.json");
  EXPECT_GT(j2["metrics"]["closed_loop_steps"].get<std::uint64_t>(), 0u);
}

// An old key name still works from the command line and from a file, warns once on
// stderr and once in session.log naming the new name; the effective config and session.json
// use the new names only; old and new together are refused naming both.
std::size_t count_of(const std::string& text, const std::string& what) {
  std::size_t n = 0;
  for (auto at = text.find(what); at != std::string::npos; at = text.find(what, at + 1)) ++n;
  return n;
}

// --live: the console line with the page's address and stop token comes when the
// session starts, so a command refused before that prints its error alone (the server listened
// meanwhile: a port in use is still refused first, above); a session that starts prints it once.
TEST(CliInput, TheLiveViewLineComesOnlyWithASession) {
  const std::string port = testing::free_port();
  const auto out = testing::fresh_dir("live_line_refused");
  const auto refused = cli({"simulate", "--live", "127.0.0.1:" + port, "--set", "control.step_s=5",
                            "--out", out.string()});
  EXPECT_EQ(refused.code, kExitConfig) << refused.err;
  EXPECT_NE(refused.err.find("control.step_s"), std::string::npos) << refused.err;
  EXPECT_EQ(refused.err.find("live view:"), std::string::npos) << refused.err;
  EXPECT_FALSE(fs::exists(out));

  const auto ran_dir = testing::fresh_dir("live_line_session");
  const auto ran = cli({"simulate", "--live", "127.0.0.1:" + testing::free_port(), "--duration",
                        "8", "--out", ran_dir.string(), "--quiet", "--no-report"});
  EXPECT_EQ(ran.code, kExitOk) << ran.err;
  EXPECT_EQ(count_of(ran.err, "live view: http://127.0.0.1:"), 1u) << ran.err;
  EXPECT_NE(ran.err.find("stop token "), std::string::npos) << ran.err;
}

// On the virtual clock a live view may see nothing of a session (it lasts as long as the CPU
// takes) and session.wake_ahead_s does nothing: both said at the start, the way to a real-time
// session named.
TEST(CliInput, TheVirtualClockSaysWhatItDoesWithout) {
  const std::string cal =
      "session.calibration_file=" + (testing::fresh_dir("virtual_notes_cal") / "c.json").string();
  const auto dir = testing::fresh_dir("virtual_notes");
  const auto r = cli({"simulate", "--live", "127.0.0.1:" + testing::free_port(), "--set",
                      "session.wake_ahead_s=0.001", "--set", cal, "--duration", "8", "--out",
                      dir.string(), "--no-report"});
  EXPECT_EQ(r.code, kExitOk) << r.err;
  EXPECT_NE(r.err.find("session.wake_ahead_s = 0.001 s is ignored on the virtual clock"),
            std::string::npos)
      << r.err;
  EXPECT_NE(r.err.find("may end before a browser connects; axisbench run --live"),
            std::string::npos)
      << r.err;
  const auto plain = cli({"run", kVc, "--set", cal, "--duration", "8", "--out",
                          testing::fresh_dir("virtual_notes_plain").string(), "--no-report"});
  EXPECT_EQ(plain.code, kExitOk) << plain.err;
  EXPECT_EQ(plain.err.find("note: "), std::string::npos) << plain.err;
}

// `config` prints a derived bandwidth as what it is: a gamma in (1, 2) has none.
TEST(CliInput, ConfigSaysAGammaAboveOneHasNoBandwidth) {
  const auto r = cli({"config", "--set", "control.feedback_gamma=[0.3, 1.5, 0.3]"});
  ASSERT_EQ(r.code, kExitOk) << r.err;
  EXPECT_EQ(r.out.find("nan"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("# feedback_bandwidth = [17.833747196936617, none, 17.833747196936617] "
                       "(none: a gamma in (1, 2)"),
            std::string::npos)
      << r.out;
}

TEST(CliInput, NodesHelpSaysWatchJsonIsJsonLines) {
  const auto r = cli({"nodes", "--help"});
  EXPECT_EQ(r.code, kExitOk) << r.err;
  EXPECT_NE(r.out.find("with --watch: JSON lines, one object per line"), std::string::npos)
      << r.out;
}

// A HOME that does not exist is never created for the allocation table under ~/.
TEST(CliInput, AMissingHomeIsRefusedNotCreated) {
  const char* old = std::getenv("HOME");
  const std::string saved = old != nullptr ? old : "";
  const fs::path home = testing::fresh_dir("missing_home") / "nobody";
  ::setenv("HOME", home.c_str(), 1);
  const auto r = cli({"nodes", "--listen", "0.5"});
  if (old != nullptr) {
    ::setenv("HOME", saved.c_str(), 1);
  } else {
    ::unsetenv("HOME");
  }
  EXPECT_EQ(r.code, kExitConfig) << r.err;
  EXPECT_NE(r.err.find("can.allocation_table"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("$HOME (" + home.string() + "), which is not a folder"), std::string::npos)
      << r.err;
  EXPECT_FALSE(fs::exists(home));
}

TEST(CliInput, AnOldKeyNameWarnsOnceOnStderrAndInSessionLog) {
  const auto out = testing::fresh_dir("old_key_name");
  const std::string cal =
      "session.calibration_file=" + (testing::fresh_dir("old_key_name_cal") / "c.json").string();
  const auto r = cli({"simulate", "--set", "can.esc_timeout_s=0.3", "--set", cal, "--duration", "8",
                      "--out", out.string(), "--quiet", "--no-report"});
  ASSERT_EQ(r.code, kExitOk) << r.err;
  EXPECT_EQ(count_of(r.err, "'can.esc_timeout_s'"), 1u) << r.err;
  EXPECT_NE(r.err.find("warning: --set can.esc_timeout_s=0.3: "), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("'can.esc_command_timeout_s'"), std::string::npos) << r.err;
  std::ifstream log_in(out / "session.log");
  const std::string log((std::istreambuf_iterator<char>(log_in)), std::istreambuf_iterator<char>());
  EXPECT_EQ(count_of(log, "'can.esc_timeout_s'"), 1u) << log;
  EXPECT_NE(log.find("'can.esc_command_timeout_s'"), std::string::npos) << log;
  const auto j = testing::read_json(out / "session.json");
  EXPECT_DOUBLE_EQ(j["config"]["can"]["esc_command_timeout_s"].get<double>(), 0.3);
  EXPECT_FALSE(j["config"]["can"].contains("esc_timeout_s"));
  // "target" is the angle set-point only: what the session talked to is the "rig".
  EXPECT_EQ(j["rig"], "built-in emulator (in-process bus)");
  EXPECT_FALSE(j.contains("target"));
}

TEST(CliInput, ConfigPrintsTheNewNameOfAnOldOneAndRefusesBoth) {
  const auto dir = testing::fresh_dir("old_key_config");
  fs::create_directories(dir);
  const auto file = dir / "old.toml";
  std::ofstream(file) << "[safety]\nesc_timeout_s = 0.3\n";
  const auto r = cli({"config", "--config", file.string(), "--set", "session.status_hz=2"});
  ASSERT_EQ(r.code, kExitOk) << r.err;
  EXPECT_NE(r.out.find("\nesc_silence_timeout_s = 0.3\n"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("\nstatus_line_hz = 2\n"), std::string::npos) << r.out;
  EXPECT_EQ(r.out.find("\nesc_timeout_s"), std::string::npos) << r.out;
  EXPECT_EQ(r.out.find("\nstatus_hz"), std::string::npos) << r.out;
  EXPECT_EQ(count_of(r.err, "warning: "), 2u) << r.err;
  EXPECT_NE(r.err.find(file.string() + ":2: config key 'safety.esc_timeout_s'"), std::string::npos)
      << r.err;
  EXPECT_NE(r.err.find("'safety.esc_silence_timeout_s'"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("'session.status_line_hz'"), std::string::npos) << r.err;

  const auto both = cli(
      {"config", "--set", "safety.imu_timeout_s=0.1", "--set", "safety.imu_silence_timeout_s=0.2"});
  EXPECT_EQ(both.code, kExitConfig) << both.err;
  EXPECT_NE(both.err.find("'safety.imu_timeout_s'"), std::string::npos) << both.err;
  EXPECT_NE(both.err.find("'safety.imu_silence_timeout_s'"), std::string::npos) << both.err;
  EXPECT_TRUE(both.out.empty()) << both.out;
}

TEST(CliInput, DesignOutMustBeANewOrEmptyFolder) {
  const auto dir = testing::fresh_dir("design_out_taken");
  fs::create_directories(dir);
  std::ofstream(dir / "notes.txt") << "keep\n";
  const auto r = cli({"design", "--no-figures", "--out", dir.string()});
  EXPECT_EQ(r.code, kExitConfig) << r.err;
  EXPECT_NE(r.err.find(dir.string()), std::string::npos) << r.err;
  EXPECT_TRUE(fs::exists(dir / "notes.txt"));
  EXPECT_FALSE(fs::exists(dir / "design.json"));
}

// `tune --search`: its options only with --search, --plan or --search required, and an
// identified rig laid over the config, then --set over both.
TEST(CliInput, TuneSearchOptionsAndTheIdentifiedRig) {
  EXPECT_EQ(cli({"tune"}).code, kExitConfig);
  EXPECT_NE(cli({"tune"}).err.find("give --plan FILE"), std::string::npos);
  const auto budget_alone = cli({"tune", "--budget", "3"});
  EXPECT_EQ(budget_alone.code, kExitConfig);
  EXPECT_NE(budget_alone.err.find("--budget requires --search"), std::string::npos)
      << budget_alone.err;
  const auto front_alone = cli({"tune", "--front"});
  EXPECT_EQ(front_alone.code, kExitConfig);
  EXPECT_NE(front_alone.err.find("--front requires --search"), std::string::npos)
      << front_alone.err;
  EXPECT_EQ(cli({"tune", "--search", "--budget", "0"}).code, kExitConfig);
  for (const char* scale : {"0", "-0.01", "2"}) {
    const auto bad_scale = cli({"tune", "--search", "--noise-scale", scale});
    EXPECT_EQ(bad_scale.code, kExitConfig) << scale;
    EXPECT_NE(bad_scale.err.find("--noise-scale"), std::string::npos) << bad_scale.err;
  }
  EXPECT_NE(cli({"tune", "--noise-scale", "0.002"}).err.find("--noise-scale requires --search"),
            std::string::npos);
  EXPECT_EQ(cli({"tune", "--search", "--controller", "pd", "--budget", "1"}).code, kExitConfig);
  // A seed the search files cannot hold is refused before any work, and no folder is made.
  const auto seed_dir = testing::fresh_dir("search_bad_seed");
  for (const char* seed : {"-1", "18446744073709551615"}) {
    const auto bad = cli(
        {"tune", "--search", "--budget", "1", "--seed", seed, "--out", (seed_dir / "s").string()});
    EXPECT_EQ(bad.code, kExitConfig) << seed << ": " << bad.err;
    EXPECT_NE(bad.err.find("--seed"), std::string::npos) << bad.err;
    EXPECT_FALSE(fs::exists(seed_dir / "s")) << seed;
  }

  const auto dir = testing::fresh_dir("search_identified");
  fs::create_directories(dir);
  std::ofstream(dir / "identified.toml")
      << "[control]\ninertia = 0.05\nactuator_pole = 12.0\n[rig]\ninertia = 0.05\n";
  const auto out = dir / "search";
  const auto r = cli({"tune", "--search", "--budget", "2", "--jobs", "1", "--no-robustness",
                      "--noise-scale", "0.002", "--rig", (dir / "identified.toml").string(),
                      "--out", out.string(), "--set", "control.actuator_pole=12.5", "--set",
                      "session.calibration_file=" + (dir / "cal" / "none.json").string()});
  EXPECT_TRUE(r.code == kExitOk || r.code == kExitPreArm) << r.err;  // 4: nothing feasible
  const auto j = testing::read_json(out / "search.json");
  ASSERT_EQ(j["evaluations"].size(), 2u);
  EXPECT_DOUBLE_EQ(j["cost"]["noise_scale"].get<double>(), 0.002);
  const auto overrides = j["evaluations"][0]["overrides"].get<std::vector<std::string>>();
  // The file's model, with --set over it, is what every candidate is built on.
  EXPECT_NE(std::find(overrides.begin(), overrides.end(), "control.inertia=0.05"), overrides.end());
  EXPECT_NE(std::find(overrides.begin(), overrides.end(), "control.actuator_pole=12.5"),
            overrides.end());
  EXPECT_NE(r.out.find("identified ("), std::string::npos) << r.out;
}

// The default config is the paper's Table 1: below the default minimum gain margin, which design
// reports (exit 4, naming the margin, its value and the limit, and that it is the default), and
// simulate only records in session.log.
TEST(CliInput, DesignReportsTheTable1DesignBelowTheDefaultMinimumsAndSaysWhy) {
  const auto dir = testing::fresh_dir("design_table1");
  const auto r = cli({"design", "--no-figures", "--out", dir.string()});
  EXPECT_EQ(r.code, kExitPreArm) << r.err;
  EXPECT_NE(r.out.find("gain margin"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("1.54"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("BELOW"), std::string::npos) << r.out;
  EXPECT_NE(r.err.find("adrc-emc is below the minimum margins: gain margin 1.54 (3.8 dB) is "
                       "below design.min_gain_margin = 2 (6.0 dB)"),
            std::string::npos)
      << r.err;
  EXPECT_NE(r.err.find("phase margin 32.5 deg is below design.min_phase_margin_deg = 35"),
            std::string::npos)
      << r.err;
  EXPECT_NE(r.err.find("(the default design; axisbench tune --search --controller adrc-emc"),
            std::string::npos)
      << r.err;
  const auto j = testing::read_json(dir / "design.json");
  ASSERT_EQ(j["designs"].size(), 1u);
  EXPECT_NEAR(j["designs"][0]["margins"]["gain_margin"].get<double>(), 1.54, 0.01);
  EXPECT_FALSE(j["passes"].get<bool>());
  const auto csv = testing::read_csv(dir / "frequency-adrc-emc.csv");
  EXPECT_EQ(csv.rows.size(), 400u);
  // The linear command noise under the configured gyro noise (Table 1: 0.0243 N m).
  EXPECT_NE(r.out.find("gyro-noise command std   0.0243 N m"), std::string::npos) << r.out;
  const double noise = j["designs"][0]["gyro_noise_command_std_nm"].get<double>();

  const auto lenient = cli({"design", "--no-figures", "--out", (dir / "lenient").string(), "--set",
                            "design.min_gain_margin=1.5", "--set", "design.min_phase_margin_deg=30",
                            "--set", "imu.gyro_noise_density=0.0006"});
  EXPECT_EQ(lenient.code, kExitOk) << lenient.err;
  EXPECT_EQ(lenient.err.find("refused"), std::string::npos) << lenient.err;
  const auto twice = testing::read_json(dir / "lenient" / "design.json");
  EXPECT_NEAR(twice["designs"][0]["gyro_noise_command_std_nm"].get<double>(), 2.0 * noise, 1e-12);
}

TEST(CliInput, DesignAllPrintsTheThreeControllersAsJson) {
  const auto dir = testing::fresh_dir("design_all");
  const auto r = cli({"design", "--all", "--json", "--no-figures", "--out", dir.string(), "--set",
                      "control.controller=pid"});
  EXPECT_EQ(r.code, kExitPreArm) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  ASSERT_EQ(j["designs"].size(), 3u);
  EXPECT_EQ(j["designs"][0]["controller"], "pid");  // the configured one first
  for (const char* kind : {"adrc-emc", "pid", "ladrc"})
    EXPECT_TRUE(fs::exists(dir / fmt::format("frequency-{}.csv", kind))) << kind;
  for (const auto& d : j["designs"]) {
    EXPECT_EQ(d["margins"]["status"], "stable") << d["controller"];
    EXPECT_GT(d["margins"]["delay_margin_s"].get<double>(), 0.0) << d["controller"];
  }
}

// No LADRC gains that meet the minimum margins are known (docs/results.md: tune --search finds
// none), and design --all says so rather than sending the operator to search for them.
TEST(CliInput, DesignAllSaysOnlyTheLadrcWithItsActuatorModelMeetsTheMargins) {
  const auto dir = testing::fresh_dir("design_all_ladrc");
  const auto r = cli({"design", "--all", "--no-figures", "--out", dir.string()});
  EXPECT_EQ(r.code, kExitPreArm) << r.err;
  const auto ladrc = r.err.find("design: ladrc is below the minimum margins");
  ASSERT_NE(ladrc, std::string::npos) << r.err;
  const std::string line = r.err.substr(ladrc, r.err.find('\n', ladrc) - ladrc);
  EXPECT_NE(line.find("(the default design; Herbst's form has none; with the actuator model, "
                      "axisbench tune --search --controller ladrc --set ladrc.actuator_speedup=4 "
                      "finds gains that meet them, docs/design.md)"),
            std::string::npos)
      << line;
  EXPECT_NE(r.err.find("adrc-emc is below the minimum margins"), std::string::npos) << r.err;
}

// The default design (Table 1, below the default minimums) is said in session.log only; a
// design the config changed that is below them warns on the console as well.
TEST(CliInput, SimulateBelowTheMinimumMarginsWarnsOnStderrAndInSessionLog) {
  const auto table1_dir = testing::fresh_dir("margins_default");
  const auto d =
      cli({"simulate", "--duration", "8", "--no-report", "--out", table1_dir.string(), "--set",
           "session.calibration_file=" + (table1_dir.string() + "-cal/none.json")});
  ASSERT_EQ(d.code, kExitOk) << d.err;
  EXPECT_EQ(d.err.find("minimum margins"), std::string::npos) << d.err;
  {
    std::ifstream log(table1_dir / "session.log");
    const std::string text((std::istreambuf_iterator<char>(log)), std::istreambuf_iterator<char>());
    EXPECT_NE(text.find("the default adrc-emc design (the paper's Table 1) is below the minimum "
                        "margins: gain margin 1.54"),
              std::string::npos)
        << text;
  }
  const auto dir = testing::fresh_dir("margins_warning");
  // A faster feedback than Table 1's: gain margin 1.77, phase margin 32.3 deg.
  const auto r = cli({"simulate", "--duration", "8", "--no-report", "--out", dir.string(), "--set",
                      "session.calibration_file=" + (dir.string() + "-cal/none.json"), "--set",
                      "control.feedback_gamma=[0.25, 0.25, 0.25]"});
  ASSERT_EQ(r.code, kExitOk) << r.err;
  EXPECT_EQ(count_of(r.err, "warning: the adrc-emc design is below the minimum margins"), 1u)
      << r.err;
  std::ifstream log(dir / "session.log");
  const std::string text((std::istreambuf_iterator<char>(log)), std::istreambuf_iterator<char>());
  EXPECT_NE(text.find("gain margin 1.77"), std::string::npos) << text;
  // --quiet keeps the console to errors; session.log still says it.
  const auto quiet_dir = testing::fresh_dir("margins_warning_quiet");
  const auto q =
      cli({"simulate", "--duration", "8", "--no-report", "--quiet", "--out", quiet_dir.string(),
           "--set", "session.calibration_file=" + (quiet_dir.string() + "-cal/none.json"), "--set",
           "control.feedback_gamma=[0.25, 0.25, 0.25]"});
  ASSERT_EQ(q.code, kExitOk) << q.err;
  EXPECT_EQ(q.err.find("minimum margins"), std::string::npos) << q.err;
  std::ifstream quiet_log(quiet_dir / "session.log");
  const std::string quiet_text((std::istreambuf_iterator<char>(quiet_log)),
                               std::istreambuf_iterator<char>());
  EXPECT_NE(quiet_text.find("gain margin 1.77"), std::string::npos) << quiet_text;
}

}  // namespace
}  // namespace axisbench::bench
