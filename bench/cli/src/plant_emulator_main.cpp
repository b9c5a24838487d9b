// plant-emulator: the rig model in real time, as the IMU node and one node per ESC on a CAN
// interface, so `axisbench run --can IFACE` sees the rig it would see on the bench.
//   plant-emulator --can vcan0 [--config FILE] [--set key=value]... [--fault SPEC]...
//                  [--duration S] [--truth FILE] [--seed N] [--state FILE] [--quiet]
// emulator.profile says how the nodes behave (static, ap_periph, am32: docs/emulator.md);
// --state keeps the firmware nodes' saved parameters in FILE across runs.

#include <sched.h>
#include <sys/mman.h>

#include <cerrno>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <iostream>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <fmt/format.h>

#include "axisbench/cli/exit_status.hpp"
#include "axisbench/config/config.hpp"
#include "axisbench/config/emulator_config.hpp"
#include "axisbench/emulator/fault_spec.hpp"
#include "axisbench/emulator/rig_nodes.hpp"
#include "axisbench/record/session_files.hpp"
#include "axisbench/transport/can_link.hpp"
#include "axisbench/transport/clock.hpp"
#include "axisbench/transport/socketcan.hpp"

namespace axisbench::bench {
namespace {

volatile std::sig_atomic_t g_stop = 0;
void on_signal(int) { g_stop = 1; }

class TruthCsv final : public emulator::TruthSink {
 public:
  TruthCsv(const std::string& path, int motors) : out_(path), motors_(motors) {
    if (!out_) throw std::runtime_error("cannot write " + path);
    out_ << "t_s,monotonic_us,true_angle_rad,true_rate_rad_s,motor_torque_nm,true_dist_nm,held";
    for (int k = 0; k < motors; ++k) out_ << ",thrust_" << k << "_n,esc_raw_" << k;
    out_ << '\n';
  }
  void on_truth(const emulator::TruthRow& r) override {
    out_ << fmt::format("{:.4f},{},{:.9g},{:.9g},{:.9g},{:.9g},{}", r.t_s, r.monotonic_us,
                        r.angle_rad, r.rate_rad_s, r.motor_torque_nm, r.disturbance_nm,
                        r.held ? 1 : 0);
    for (int k = 0; k < motors_; ++k) {
      const auto kk = static_cast<std::size_t>(k);
      out_ << fmt::format(",{:.6g},{}", r.thrust_n[kk], r.esc_raw[kk]);
    }
    out_ << '\n';
    if (++rows_ % 200 == 0) out_.flush();  // about once a second at 200 Hz
  }

 private:
  std::ofstream out_;
  int motors_;
  std::uint64_t rows_ = 0;
};

// The command line of plant-emulator.
struct EmulatorCli {
  std::string iface, config_file, truth_path, state_path;
  std::vector<std::string> overrides, faults;
  double duration = 0.0;
  std::optional<std::int64_t> seed;
  bool quiet = false;
  bool realtime = false;
};

void add_options(CLI::App& app, EmulatorCli& o) {
  app.add_option("--can", o.iface, "CAN interface, e.g. vcan0")
      ->required()
      ->check(CLI::Validator(
          [](std::string& text) -> std::string {
            return text.find_first_not_of(" \t\r\n") == std::string::npos
                       ? "an empty or blank interface name: give the CAN interface (e.g. vcan0)"
                       : std::string();
          },
          "IFACE"));
  app.add_option("--config", o.config_file, "TOML config (the same file axisbench reads)")
      ->check(CLI::ExistingFile);
  app.add_option("--set", o.overrides, "Override a config key")->take_all();
  app.add_option("--fault", o.faults,
                 std::string("Fault (repeatable):\n") + std::string(emulator::fault_spec_forms()));
  app.add_option("--duration", o.duration, "Stop after S seconds (default: at SIGINT/SIGTERM)")
      ->check(CLI::Validator(
          [](std::string& text) -> std::string {
            char* end = nullptr;
            const double v = std::strtod(text.c_str(), &end);
            // Finite and within a year (CLI::Range would let NaN through).
            if (text.empty() || end != text.c_str() + text.size() || !(v > 0.0 && v <= 3.2e7))
              return "'" + text + "' is not a finite number of seconds in (0, 3.2e7]";
            return {};
          },
          "in (0, 3.2e7]"));
  app.add_option("--truth", o.truth_path, "Write the true rig state at every IMU sample (CSV)");
  app.add_option("--seed", o.seed, "Random seed (session.seed)");
  app.add_option("--state", o.state_path,
                 "Keep the emulated firmware nodes' saved parameters (ExecuteOpcode save, "
                 "AP_Periph's set) in this file, read at start");
  app.add_flag("--quiet", o.quiet, "Print only errors");
  app.add_flag("--rt", o.realtime,
               "Ask for SCHED_FIFO priority 70 (below the bench's 80) and mlockall");
}

// The bench's config (--config, --set, --seed), validated; its warnings on stderr.
Config load_config(const EmulatorCli& o) {
  bench::Config config;
  if (!o.config_file.empty()) bench::load_config_file(config, o.config_file);
  bench::apply_overrides(config, o.overrides);
  if (o.seed) bench::apply_override(config, fmt::format("session.seed={}", *o.seed));
  bench::validate(config);
  for (const auto& warning : config.warnings)
    std::cerr << "plant-emulator: warning: " << warning << '\n';
  return config;
}

// The interface, opened with the same check as the bench's (can.bitrate); the emulated nodes'
// own burst is not held against txqueuelen.
transport::SocketCanParams can_params(const Config& config, const std::string& iface) {
  transport::SocketCanParams params;
  params.interface = iface;
  params.tx_retry_budget =
      std::chrono::microseconds(static_cast<std::int64_t>(config.can.tx_retry_budget_s * 1e6));
  params.link.bitrate = static_cast<std::uint32_t>(config.can.bitrate);
  params.link.bitrate_min = static_cast<std::uint32_t>(bench::kCanBitrateMin);
  params.link.bitrate_max = static_cast<std::uint32_t>(bench::kCanBitrateMax);
  return params;
}

// --rt: SCHED_FIFO 70 and mlockall, or a line saying why not (the emulator runs on regardless).
void request_realtime() {
  sched_param sp{};
  sp.sched_priority = 70;
  if (mlockall(MCL_CURRENT | MCL_FUTURE) != 0 || sched_setscheduler(0, SCHED_FIFO, &sp) != 0) {
    std::cerr << "plant-emulator: --rt refused (" << std::strerror(errno)
              << "): running with normal scheduling\n";
  }
}

void print_start(const EmulatorCli& o, const Config& config,
                 const emulator::EmulatorOptions& options,
                 const emulator::EmulatedRigNodes& nodes) {
  if (options.profile == emulator::NodeProfile::kStatic) {
    std::cout << fmt::format("plant-emulator on {}: IMU node {}, ESC nodes {}, {} Hz IMU\n",
                             o.iface, config.can.imu_node_id,
                             fmt::join(config.can.esc_node_ids, ","), config.imu.rate_hz)
              << std::flush;
  } else {
    std::cout << fmt::format(
                     "plant-emulator on {}: profile {}, {} nodes asking for node IDs, "
                     "{} Hz IMU\n",
                     o.iface, emulator::to_string(options.profile), nodes.nodes().size(),
                     config.imu.rate_hz)
              << std::flush;
  }
}

void print_counters(const emulator::EmulatedRigNodes& nodes) {
  const auto& c = nodes.counters();
  std::cout << fmt::format(
      "plant-emulator: commands {}, command timeouts {}, RawIMU {}, Status {}, NodeStatus {}, "
      "frames sent {}, tx failures {}, injected drops {}, injected bad CRC {}, rx rejected "
      "{}\n",
      c.commands, c.command_timeouts, c.raw_imu, c.esc_status, c.node_status, c.frames_sent,
      c.tx_failures, c.injected_drops, c.injected_bad_crc, nodes.rx_counters().rejected());
  for (const auto& n : nodes.nodes()) {
    std::cout << fmt::format("plant-emulator: node '{}' role 0x{:02x}: node ID {}, {} restarts\n",
                             n.name, n.role, n.node_id, n.restarts);
  }
}

// The nodes stepped every millisecond until --duration or a SIGINT/SIGTERM (on_signal).
void step_until_stopped(emulator::EmulatedRigNodes& nodes, std::uint64_t start, double duration) {
  const std::uint64_t tick_us = 1000;
  const auto end = duration > 0 ? start + static_cast<std::uint64_t>(duration * 1e6) : UINT64_MAX;
  std::uint64_t next = start;
  while (g_stop == 0 && next < end) {
    next += tick_us;
    transport::sleep_until_us(next);
    nodes.step(transport::monotonic_us());
  }
}

// The emulated rig on the interface, from the config to the counters at the end.
void run_emulator(const EmulatorCli& o) {
  const bench::Config config = load_config(o);
  std::vector<emulator::FaultSpec> specs;
  for (const auto& f : o.faults) specs.push_back(emulator::parse_fault(f));
  emulator::RigParams rig_params = bench::rig_params(config);
  const auto plant_faults = emulator::apply_faults(specs, rig_params);
  transport::SocketCanTransport bus(can_params(config, o.iface));
  for (const auto& warning : bus.link_check().warnings)
    std::cerr << "plant-emulator: warning: " << warning << '\n';

  const auto session_seed = static_cast<std::uint64_t>(config.session.seed);
  emulator::EmulatedRig rig(rig_params, bench::imu_params(config), session_seed,
                            plant_faults.gyro_noise_factor);
  // Over CAN nobody tells the rig the session phase: it rests on its lock until the motors
  // are up to 95 % of the base thrust.
  rig.set_auto_hold(config.rig.lock_release_fraction * config.mixer.base_thrust_n);
  const std::uint64_t start = transport::monotonic_us();
  emulator::NodeParamStore store;
  if (!o.state_path.empty()) store = emulator::NodeParamStore(o.state_path);
  emulator::EmulatorOptions options = bench::emulator_options(config);
  options.store = &store;
  emulator::EmulatedRigNodes nodes(rig, bench::rig_bus_params(config), bus, plant_faults.bus,
                                   session_seed, start, options);
  std::unique_ptr<TruthCsv> truth;
  if (!o.truth_path.empty()) {
    truth = std::make_unique<TruthCsv>(o.truth_path, rig.model().motors().motor_count());
    nodes.set_truth_sink(truth.get());
  }
  if (o.realtime) request_realtime();
  std::signal(SIGINT, on_signal);
  std::signal(SIGTERM, on_signal);
  if (!o.quiet) print_start(o, config, options, nodes);
  step_until_stopped(nodes, start, o.duration);
  if (!o.quiet) print_counters(nodes);
}

// run_emulator, with what it throws said on stderr and returned as the exit status.
int run_guarded(const EmulatorCli& o) {
  try {
    run_emulator(o);
  } catch (const bench::ConfigError& e) {
    std::cerr << "config error: " << e.what() << '\n';
    return bench::kExitConfig;
  } catch (const std::invalid_argument& e) {
    std::cerr << "error: " << e.what() << '\n';
    return bench::kExitConfig;
  } catch (const transport::CanInterfaceError& e) {
    // The interface check's advice is the bench's, whose --can is optional: here it is not.
    std::string text = e.what();
    constexpr std::string_view kBenchOnly = ", or run without --can to use the built-in emulator";
    if (const auto cut = text.find(kBenchOnly); cut != std::string::npos) {
      text.erase(cut, kBenchOnly.size());
    }
    std::cerr << "plant-emulator: " << text << '\n';
    return bench::kExitPreArm;
  } catch (const std::exception& e) {
    std::cerr << "plant-emulator: " << e.what() << '\n';
    return bench::kExitInternal;
  }
  return bench::kExitOk;
}

}  // namespace
}  // namespace axisbench::bench

int main(int argc, char** argv) {
  using namespace axisbench;
  CLI::App app{"plant-emulator: the emulated mono-axial rig as DroneCAN nodes on a CAN interface"};
  app.set_version_flag("--version", bench::software_version());
  app.footer(
      fmt::format("Exit status: {} done, {} internal error, {} bad command line or config, "
                  "{} the CAN interface refused (missing, down, not CAN, other bitrate).",
                  bench::kExitOk, bench::kExitInternal, bench::kExitConfig, bench::kExitPreArm));
  bench::EmulatorCli options;
  bench::add_options(app, options);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& error) {
    // --help and --version are 0; any bad option is the bench's bad-command-line status.
    return app.exit(error) == 0 ? bench::kExitOk : bench::kExitConfig;
  }
  return bench::run_guarded(options);
}
