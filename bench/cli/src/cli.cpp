#include "axisbench/cli/cli.hpp"

#include <net/if.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <map>
#include <thread>

#include <CLI/CLI.hpp>
#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "axisbench/analysis/report.hpp"
#include "axisbench/config/config.hpp"
#include "axisbench/config/design_check.hpp"
#include "axisbench/dronecan/describe.hpp"
#include "axisbench/live/live_server.hpp"
#include "axisbench/live/report_server.hpp"
#include "axisbench/platform/interface_lock.hpp"
#include "axisbench/procedures/commissioning.hpp"
#include "axisbench/procedures/design.hpp"
#include "axisbench/procedures/identify.hpp"
#include "axisbench/procedures/session_runner.hpp"
#include "axisbench/procedures/tune.hpp"
#include "axisbench/procedures/tune_search.hpp"
#include "axisbench/record/session_files.hpp"
#include "axisbench/session/session_budget.hpp"
#include "axisbench/session/session_checks.hpp"
#include "axisbench/transport/can_link.hpp"

namespace axisbench::bench {
namespace {

// A number option in [lo, hi] `unit`, written in decimal. CLI::Range lets NaN through (every
// comparison with NaN is false) and strtod reads hex ("0x10" as 16) and "inf": every number
// option of every subcommand takes this instead.
CLI::Validator finite_in(double lo, double hi, const char* unit = "") {
  return CLI::Validator(
      [lo, hi, unit](std::string& text) -> std::string {
        char* end = nullptr;
        const double v = std::strtod(text.c_str(), &end);
        if (text.empty() || text.find_first_not_of("0123456789.eE+-") != std::string::npos ||
            end != text.c_str() + text.size() || !std::isfinite(v)) {
          return fmt::format("'{}' is not a decimal number (e.g. 20, 0.5, 1e3) in [{:g}, {:g}]{}",
                             text, lo, hi, unit);
        }
        if (v < lo || v > hi) {
          return fmt::format("'{}' {}: give a value in [{:g}, {:g}]{}", text,
                             v <= 0.0 && lo > 0.0 ? fmt::format("must be above 0{}", unit)
                                                  : std::string("is out of range"),
                             lo, hi, unit);
        }
        return {};
      },
      fmt::format("in [{:g}, {:g}]{}", lo, hi, unit));
}

// An integer option written in decimal: CLI11 also reads 0x, 0o and 0b prefixes.
const CLI::Validator kDecimalInteger(
    [](std::string& text) -> std::string {
      const std::size_t digits = text.find_first_not_of("+-") == 1 ? 1 : 0;
      if (text.size() <= digits ||
          text.find_first_not_of("0123456789", digits) != std::string::npos)
        return fmt::format("'{}' is not a decimal integer (digits only, e.g. 3)", text);
      return {};
    },
    "");

// A --can value: an interface name. An empty or blank one is refused, not taken for "no
// --can" (the built-in emulator): `--can "$IFACE"` with IFACE unset must not run a rig
// command against the emulator, nor overwrite the rig's calibration with the emulator's.
// A name longer than the kernel's (IFNAMSIZ - 1) is refused here rather than by rtnetlink.
const CLI::Validator kInterfaceName(
    [](std::string& text) -> std::string {
      if (text.find_first_not_of(" \t\r\n") == std::string::npos) {
        return "an empty or blank interface name: give the rig's CAN interface (e.g. can0), or "
               "leave out --can for the built-in emulator";
      }
      if (text.size() > IFNAMSIZ - 1) {
        return fmt::format("'{}' is {} characters: an interface name has at most {} (IFNAMSIZ - 1)",
                           text, text.size(), IFNAMSIZ - 1);
      }
      return {};
    },
    "IFACE");

// The edit distance between two words (for "did you mean").
std::size_t edit_distance(const std::string& a, const std::string& b) {
  std::vector<std::size_t> row(b.size() + 1);
  for (std::size_t j = 0; j <= b.size(); ++j) row[j] = j;
  for (std::size_t i = 1; i <= a.size(); ++i) {
    std::size_t diagonal = row[0];
    row[0] = i;
    for (std::size_t j = 1; j <= b.size(); ++j) {
      const std::size_t up = row[j];
      row[j] = std::min({row[j] + 1, row[j - 1] + 1, diagonal + (a[i - 1] == b[j - 1] ? 0 : 1)});
      diagonal = up;
    }
  }
  return row[b.size()];
}

// An unknown first word is named with the closest command, rather than "a subcommand is
// required". Returns the message, or "" when `word` is a command (or an option).
std::string unknown_command(CLI::App& app, const std::string& word) {
  if (word.empty() || word[0] == '-') return {};
  std::string closest, names;
  std::size_t best = std::string::npos;
  for (const CLI::App* sub : app.get_subcommands([](CLI::App*) { return true; })) {
    const std::string& name = sub->get_name();
    if (name == word) return {};
    names += (names.empty() ? "" : ", ") + name;
    const std::size_t d = name.rfind(word, 0) == 0 ? 1 : edit_distance(word, name);
    if (d < best) {
      best = d;
      closest = name;
    }
  }
  std::string message = fmt::format("unknown command '{}'", word);
  if (best <= std::max<std::size_t>(2, word.size() / 3))
    message += fmt::format("; did you mean '{}'?", closest);
  return message + fmt::format(" (commands: {}; axisbench --help)", names);
}

/// Options every session command shares: config file, overrides, output folder.
struct CommonOptions {
  std::string config_file;
  std::vector<std::string> overrides;
  std::string out_dir;
  std::string label;
  bool quiet = false;
  bool force = false;
};

void add_common_options(CLI::App& app, CommonOptions& o) {
  app.add_option("--config", o.config_file, "TOML config file (defaults: the paper's Table 1 rig)")
      ->check(CLI::ExistingFile);
  app.add_option("--set", o.overrides, "Override a config key: --set control.step_s=0.01")
      ->take_all();
  app.add_option("--out", o.out_dir, "Session folder (default: logs/<YYYYmmdd-HHMMSS>[-label])");
  app.add_option("--label", o.label, "Suffix of the session folder name");
  app.add_flag("--quiet", o.quiet, "Print only errors and the session folder");
  app.add_flag("--force", o.force,
               "Replace the session in a non-empty --out folder (its old files are removed)");
}

// The rig a session-running subcommand (tune, identify) drives: CAN or the built-in emulator,
// arming, real-time scheduling, emulator faults, the virtual clock.
void add_rig_options(CLI::App& app, RunOptions& o, const std::string& fault_help) {
  app.add_option("--can", o.can_interface, "CAN interface of the rig (default: built-in emulator)")
      ->check(kInterfaceName);
  app.add_flag("--arm", o.arm, "Let the motors spin (required on CAN)");
  app.add_flag("--rt", o.realtime, "Ask for SCHED_FIFO, mlockall and a CPU");
  app.add_option("--fault", o.faults, fault_help);
  app.add_flag("--virtual-clock", o.virtual_clock, "Built-in emulator on a virtual clock");
}

// A --label is one component of the folder name under logs/: safe characters only, so that it
// can never name a folder elsewhere ("x/../..") nor need quoting.
void check_label(const std::string& label) {
  if (label.empty()) return;
  if (label == "." || label == ".." ||
      label.find_first_not_of(
          "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789._-") !=
          std::string::npos) {
    throw std::invalid_argument(fmt::format(
        "--label '{}': a label is one folder-name part of the characters A-Z a-z 0-9 . _ - "
        "(not '.' or '..')",
        label));
  }
}

// A --set with a control character (a newline, CR, NUL, ...) would be cut or split where the
// config reads it: refused, naming the key.
void check_overrides(const std::vector<std::string>& overrides) {
  const auto control = [](char ch) { return static_cast<unsigned char>(ch) < 0x20 || ch == 0x7f; };
  for (const auto& assignment : overrides) {
    const auto bad = std::find_if(assignment.begin(), assignment.end(), control);
    if (bad == assignment.end()) continue;
    std::string key = assignment.substr(0, assignment.find('='));
    key.erase(std::remove_if(key.begin(), key.end(), control), key.end());
    throw std::invalid_argument(fmt::format(
        "--set {}: the key or value holds a control character (0x{:02x}); a --set is one line "
        "of printable text",
        key, static_cast<unsigned char>(*bad)));
  }
}

Config load_config(const CommonOptions& o) {
  check_label(o.label);
  check_overrides(o.overrides);
  if (!o.label.empty() && !o.out_dir.empty()) {
    throw std::invalid_argument(
        "--label names the default folder (logs/<YYYYmmdd-HHMMSS>-<label>); with --out give the "
        "folder name itself");
  }
  Config config = load_session_config(o.config_file, o.overrides);
  for (const auto& warning : config.warnings) std::cerr << "warning: " << warning << '\n';
  return config;
}

// --controller and --seed are shorthands of --set keys: giving both would drop one silently.
void refuse_twice_given(const CommonOptions& o, const char* option, const std::string& key) {
  for (const auto& assignment : o.overrides) {
    std::string name = assignment.substr(0, assignment.find('='));
    name.erase(name.find_last_not_of(" \t") + 1);
    if (name == key) {
      throw std::invalid_argument(
          fmt::format("{} and --set {} both set {}: give it once", option, assignment, key));
    }
  }
}

// Whether `config` runs its controller's default design: the gains and the model they are built
// on as shipped (for ADRC-EMC the paper's Table 1), whatever else the config changes.
bool default_design(const Config& config) {
  Config shipped;
  shipped.control.controller = config.control.controller;
  const auto mine = config_to_json(config);
  const auto theirs = config_to_json(shipped);
  for (const char* section : {"control", "pid", "ladrc", "design"}) {
    if (mine[section] != theirs[section]) return false;
  }
  return true;
}

// run and simulate start a design below the minimum margins (validate() refuses it instead
// when design.enforce_margins is true). The shipped default design (Table 1) is below them
// and stays the default (docs/design.md, "The default gains"): a line in session.log says so,
// the console does not, every time. A design the config changed warns on the console too,
// unless --quiet. Called after install_signal_handlers(): a closed console then costs the
// write, not the process (SIGPIPE).
void warn_below_margins(Config& config, bool quiet) {
  if (config.design.enforce_margins) return;
  const auto shortfalls = margin_shortfalls(config_margins(config), config.design);
  if (shortfalls.empty()) return;
  if (default_design(config)) {
    config.warnings.push_back(fmt::format(
        "the default {} design{} is below the minimum margins: {} (kept as the default: "
        "docs/design.md; {})",
        config.control.controller,
        config.control.controller == "adrc-emc" ? " (the paper's Table 1)" : "",
        describe(shortfalls), margin_remedy(config.control.controller)));
    return;
  }
  const std::string text = fmt::format(
      "the {} design is below the minimum margins: {} (axisbench design shows them; "
      "design.enforce_margins = true refuses such a config)",
      config.control.controller, describe(shortfalls));
  if (!quiet) std::cerr << "warning: " << text << '\n';
  config.warnings.push_back(text);
}

std::string margin_line(double value, const char* format, double omega) {
  if (std::isnan(value)) return "-";
  if (std::isinf(value)) return "none";
  std::string s = fmt::format(fmt::runtime(format), value);
  if (std::isfinite(omega)) s += fmt::format(" at {:.3g} rad/s", omega);
  return s;
}

// The console table of `axisbench design`.
void print_design(const DesignResult& r) {
  std::cout << fmt::format(
      "design: rig model T = {:g} s, J = {:g} kg m^2, actuator pole {:g} rad/s, "
      "command delay {:g} s{}; ADRC-EMC internal model '{}'\n",
      r.rig.step_s, r.rig.inertia, r.rig.actuator_pole, r.rig.command_delay_s,
      r.rig.pendulum_mgl_nm != 0.0 ? fmt::format(", pendulum {:g} N m", r.rig.pendulum_mgl_nm)
                                   : std::string(),
      r.internal_model);
  const auto limit = [](double v, const std::string& text) {
    return v > 0.0 ? text : std::string("(no minimum)");
  };
  for (const auto& d : r.designs) {
    const auto& m = d.margins;
    std::cout << fmt::format("\n{}: {}\n", d.kind,
                             m.status == control::LoopStatus::kStable ? "stable" : "UNSTABLE");
    const auto row = [](const char* name, const std::string& value, const std::string& tail) {
      std::string line = fmt::format("  {:<24} {:<34} {}", name, value, tail);
      line.erase(line.find_last_not_of(' ') + 1);
      std::cout << line << '\n';
    };
    auto verdict = [&](const char* key) {
      for (const auto& s : d.shortfalls)
        if (s.key == key) return std::string("BELOW ");
      return std::string("ok    ");
    };
    row("spectral radius", fmt::format("{:.4f}", m.spectral_radius), "");
    if (m.status != control::LoopStatus::kStable) continue;
    row("gain margin",
        margin_line(m.gain_margin, "{:.3f}", m.gain_margin_omega_rad_s) +
            (std::isfinite(m.gain_margin_db) ? fmt::format(" ({:.1f} dB)", m.gain_margin_db) : ""),
        verdict("design.min_gain_margin") +
            limit(r.limits.min_gain_margin,
                  fmt::format("min {:g} ({:.1f} dB)", r.limits.min_gain_margin,
                              20.0 * std::log10(r.limits.min_gain_margin))));
    row("gain reduction margin",
        m.gain_reduction_margin == 0.0
            ? std::string("0 (stable down to zero gain)")
            : margin_line(m.gain_reduction_margin, "{:.3f}", m.gain_reduction_omega_rad_s),
        "");
    row("phase margin", margin_line(m.phase_margin_deg, "{:.1f} deg", m.gain_crossover_omega_rad_s),
        verdict("design.min_phase_margin_deg") +
            limit(r.limits.min_phase_margin_deg,
                  fmt::format("min {:g} deg", r.limits.min_phase_margin_deg)));
    row("delay margin",
        std::isfinite(m.delay_margin_s)
            ? fmt::format("{:.1f} ms ({:.2f} steps)", 1e3 * m.delay_margin_s, m.delay_margin_steps)
            : margin_line(m.delay_margin_s, "{}", NAN),
        "");
    row("sensitivity peak Ms",
        margin_line(m.sensitivity_peak, "{:.3f}", m.sensitivity_peak_omega_rad_s), "");
    row("disturbance peak",
        margin_line(m.disturbance_peak_rad_per_nm, "{:.4g} rad/(N m)",
                    m.disturbance_peak_omega_rad_s),
        "");
    row("0.2 N m torque step peak",
        std::isfinite(m.disturbance_step_peak_rad)
            ? fmt::format("{:.2f} mrad at {:.2f} s", 1e3 * m.disturbance_step_peak_rad,
                          m.disturbance_step_peak_time_s)
            : "-",
        "");
  }
  if (!r.folder.empty()) std::cout << "\ndesign: " << (r.folder / "design.json").string() << '\n';
}

// The one process-wide place signals land: a handler cannot take an argument.
OperatorSignals g_operator_signals;

extern "C" void on_operator_signal(int signo, siginfo_t* info, void*) {
  // A write of our own to a closed pipe raises SIGPIPE with our own pid (Linux sends it as
  // SI_USER from the writer): that is a lost console, not a stop request. The write then fails
  // with EPIPE and the console stops printing; the session carries on under its monitors.
  // A SIGPIPE sent by another process (kill -PIPE) is a stop request like SIGTERM.
  if (signo == SIGPIPE && info != nullptr && info->si_pid == ::getpid()) return;
  g_operator_signals.request_stop(signo);
}

// For the commands that run a session: every way the operator's terminal can go away or ask
// to stop (Ctrl-C, kill, a dropped SSH session, SIGQUIT) spools the motors down and finalises the
// files, never the default action that ends the process with the last command on the bus.
// The procedures' words at the console: progress and results on stdout, warnings on stderr.
class ConsoleOutput final : public ProcedureOutput {
 public:
  void say(std::string_view text) override { std::cout << text << std::flush; }
  void warn(std::string_view text) override { std::cerr << text; }
};

ProcedureOutput& console_output() {
  static ConsoleOutput console;  // stateless
  return console;
}

void install_signal_handlers() {
  struct sigaction action {};
  action.sa_sigaction = on_operator_signal;
  action.sa_flags = SA_SIGINFO;
  sigemptyset(&action.sa_mask);
  for (const int signo : {SIGINT, SIGTERM, SIGHUP, SIGQUIT, SIGPIPE})
    sigaction(signo, &action, nullptr);
}

// The live view as the session's watcher. It says its console line (address and stop token)
// when the session starts, i.e. once its folder exists: a command refused before that (a config
// key out of range, a bad profile or fault, a folder in the way) prints its error alone, not the
// address of a page that will never show a session. Everything else goes to the server as is.
class AnnouncedLiveView final : public SessionWatcher {
 public:
  explicit AnnouncedLiveView(std::unique_ptr<LiveServer> server) : server_(std::move(server)) {}
  RowSink& row_sink() override { return server_->row_sink(); }
  void session_started(const std::filesystem::path& dir, const Config& config) override {
    if (!announced_) {
      std::cerr << fmt::format("live view: {} (stop token {})\n", server_->url(), server_->token());
      announced_ = true;
    }
    server_->session_started(dir, config);
  }
  void session_finished() override { server_->session_finished(); }
  nlohmann::json counters_json() const override { return server_->counters_json(); }
  void trials_planned(const nlohmann::json& trials) override { server_->trials_planned(trials); }
  void trial_running(int index, double t_s) noexcept override {
    server_->trial_running(index, t_s);
  }

 private:
  std::unique_ptr<LiveServer> server_;
  bool announced_ = false;
};

// --live [ADDR:]PORT (bench/live/): the server listens before anything else is set
// up, so a bad address or a port in use is refused (exit 2) before the session starts; its
// console line waits for the session (AnnouncedLiveView).
std::unique_ptr<SessionWatcher> start_live(const std::vector<CLI::Option*>& given,
                                           const std::string& spec) {
  if (std::none_of(given.begin(), given.end(), [](CLI::Option* o) { return o->count() > 0; }))
    return nullptr;
  LiveOptions options;
  options.endpoint = parse_live_endpoint(spec);
  return std::make_unique<AnnouncedLiveView>(
      std::make_unique<LiveServer>(options, g_operator_signals));
}

// What the virtual clock does without: session.wake_ahead_s (the real-time loop's spin before
// each period) is ignored, and a live view can see a session only as long as it lasts, which
// on the virtual clock is as long as the CPU takes. Said on stderr at the start.
void note_virtual_clock(const Config& config, bool live) {
  if (config.session.wake_ahead_s != Config{}.session.wake_ahead_s) {
    std::cerr << fmt::format(
        "note: session.wake_ahead_s = {:g} s is ignored on the virtual clock (it tunes the "
        "real-time loop's wake-up: axisbench run)\n",
        config.session.wake_ahead_s);
  }
  if (live) {
    std::cerr << "note: on the virtual clock the session runs as fast as the CPU allows and may "
                 "end before a browser connects; axisbench run --live runs the built-in emulator "
                 "in real time\n";
  }
}

// `simulate` is `run` on the virtual clock with the built-in emulator: the same session engine,
// monitors, bus and files, as fast as the CPU allows.
ProcedureResult simulate_command(const CommonOptions& common, const std::string& profile,
                                 double duration, const std::vector<std::string>& faults,
                                 const std::string& controller, std::optional<std::int64_t> seed,
                                 SessionWatcher* watcher) {
  RunOptions options;
  options.watcher = watcher;
  options.output = &console_output();
  options.config = load_config(common);
  if (!controller.empty()) refuse_twice_given(common, "--controller", "control.controller");
  if (seed) refuse_twice_given(common, "--seed", "session.seed");
  if (!controller.empty()) apply_override(options.config, "control.controller=" + controller);
  if (seed) apply_override(options.config, fmt::format("session.seed={}", *seed));
  validate(options.config);
  options.profile_spec = profile;
  options.duration_s = duration;
  options.faults = faults;
  options.virtual_clock = true;
  options.kind = "simulate";
  options.out_dir = common.out_dir;
  options.label = common.label;
  options.quiet = common.quiet;
  options.force = common.force;
  install_signal_handlers();
  warn_below_margins(options.config, options.quiet);
  if (!options.quiet) note_virtual_clock(options.config, watcher != nullptr);
  return run_session(options, g_operator_signals);
}

// The report after a session: a failure is said, and never hides the session's own exit
// status (an abort stays 3); after a completed session it is an internal error.
int report_after_session(const ProcedureResult& session) {
  const int code = exit_status(session);
  if (session.folder.empty()) return code;
  const auto& dir = session.folder;
  try {
    for (const auto& n : write_session_report(dir, dir, true)) std::cerr << n << '\n';
  } catch (const std::exception& e) {
    std::cerr << "! report of " << dir.string() << " failed: " << e.what() << '\n';
    return code == kExitOk ? kExitInternal : code;
  }
  return code;
}

int decode_command(const std::string& path, bool json, bool strict) {
  // A binary or foreign file is refused after this many lines without one frame; of the
  // malformed lines of a real log, the first kErrorsShown are printed, the rest counted.
  constexpr std::size_t kGiveUpAfter = 1000;
  constexpr std::size_t kErrorsShown = 20;
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec)) {
    std::cerr << "decode: " << path << " is a directory, not a candump -L log (give a file, e.g. "
              << (std::filesystem::path(path) / "can.log").string() << ")\n";
    return kExitConfig;
  }
  std::ifstream in(path);
  if (!in) {
    std::cerr << "decode: cannot read " << path << '\n';
    return kExitConfig;
  }
  dronecan::LogDecodeOptions options;
  options.mode = strict ? can::CandumpMode::kStrict : can::CandumpMode::kLenient;
  options.max_log_errors_kept = kErrorsShown;
  options.give_up_after_malformed = kGiveUpAfter;
  const auto result = dronecan::decode_log(in, path, options);
  for (const auto& error : result.log_errors) std::cerr << error.message << '\n';
  if (result.malformed_lines > result.log_errors.size()) {
    std::cerr << fmt::format("decode: ... and {} more malformed lines (the first {} shown)\n",
                             result.malformed_lines - result.log_errors.size(),
                             result.log_errors.size());
  }
  if (result.gave_up || (result.frames == 0 && result.malformed_lines > 0)) {
    std::cerr << fmt::format(
        "decode: {}: no line parsed as candump -L in the {} {} lines{}: not a candump log?\n", path,
        result.gave_up ? "first" : "file's", result.lines,
        result.gave_up ? " (stopped reading)" : "");
    return kExitConfig;
  }
  for (const auto& transfer : result.transfers) {
    std::cout << (json ? dronecan::describe_json(transfer, options.ids)
                       : dronecan::describe_text(transfer, options.ids))
              << '\n';
  }
  if (json) {
    std::cout << fmt::format(
        "{{\"summary\":{{\"lines\":{},\"frames\":{},\"malformed_lines\":{},"
        "\"decode_errors\":{},\"incomplete_at_end\":{},\"truncated_at_start\":{},"
        "\"counters\":{}}}}}\n",
        result.lines, result.frames, result.malformed_lines, result.decode_errors,
        result.incomplete_at_end, result.truncated_at_start,
        dronecan::counters_json(result.counters));
  } else {
    std::cout << "--- summary\n" << dronecan::summary_text(result);
  }
  return kExitOk;
}

int commissioning_exit(CommissioningStatus status) {
  switch (status) {
    case CommissioningStatus::kOk:
      return kExitOk;
    case CommissioningStatus::kBadInput:
      return kExitConfig;
    case CommissioningStatus::kNodeFailed:
      return kExitNode;
  }
  return kExitInternal;
}

// The table of `axisbench nodes`: one row a node, then what it publishes. Each column is as
// wide as its widest entry (a real AP_Periph's name is 33 characters).
void print_nodes(const NodesResult& r) {
  std::cout << fmt::format("{} node(s) heard in {:.1f} s\n", r.nodes.size(), r.listened_s);
  if (r.nodes.empty()) return;
  const auto dash = [](const std::string& s) { return s.empty() ? std::string("-") : s; };
  const auto name_of = [](const NodeRow& n) {
    return n.info == "known" ? n.name : "(GetNodeInfo " + n.info + ")";
  };
  std::size_t w_origin = 7, w_name = 4, w_sw = 2, w_hw = 2, w_mode = 4;
  for (const auto& n : r.nodes) {
    w_origin = std::max(w_origin, n.origin.size());
    w_name = std::max(w_name, name_of(n).size());
    w_sw = std::max(w_sw, dash(n.software_version).size());
    w_hw = std::max(w_hw, dash(n.hardware_version).size());
    w_mode = std::max(w_mode, dash(n.mode).size());
  }
  std::cout << fmt::format(
      "{:>4}  {:<{}}  {:<{}}  {:<{}}  {:<{}}  {:<32}  {:<8}  {:<{}}  {:>7}  {}\n", "node",
      "ID from", w_origin, "name", w_name, "sw", w_sw, "hw", w_hw, "unique ID", "health", "mode",
      w_mode, "uptime", "role");
  for (const auto& n : r.nodes) {
    std::cout << fmt::format(
        "{:>4}  {:<{}}  {:<{}}  {:<{}}  {:<{}}  {:<32}  {:<8}  {:<{}}  {:>5} s  {}\n", n.node_id,
        n.origin, w_origin, name_of(n), w_name, dash(n.software_version), w_sw,
        dash(n.hardware_version), w_hw, dash(n.unique_id), dash(n.health), dash(n.mode), w_mode,
        n.uptime_s, n.role);
    std::string published;
    for (const auto& p : n.publishes) {
      // One message has no rate: say how many were heard instead of "0.0 Hz".
      published += (published.empty() ? "" : ", ") +
                   (p.count < 2 ? fmt::format("{} (1 message, no rate yet)", p.type)
                                : fmt::format("{} {:.1f} Hz ({})", p.type, p.rate_hz, p.count));
    }
    std::cout << "      publishes: " << (published.empty() ? "nothing heard" : published) << '\n';
  }
}

void print_param(const ParamEntry& e) {
  std::string line = e.index >= 0 ? fmt::format("{:>4}  ", e.index) : std::string();
  line += fmt::format("{:<24} {:<8} {}", e.name, type_name(e.value), format_value(e.value));
  if (e.default_value.tag != dronecan::ParamValue::Tag::kEmpty)
    line += fmt::format("  (default {})", format_value(e.default_value));
  if (e.min_value.tag != dronecan::NumericValue::Tag::kEmpty ||
      e.max_value.tag != dronecan::NumericValue::Tag::kEmpty) {
    line += fmt::format("  [{}, {}]", format_value(e.min_value), format_value(e.max_value));
  }
  std::cout << line << '\n';
}

struct CommissioningCli {
  CommonOptions common;
  std::string can;
  std::vector<std::string> faults;
  bool json = false;
};

CommissioningOptions commissioning_options(const CommissioningCli& c) {
  CommissioningOptions o;
  o.config = load_config(c.common);
  o.can_interface = c.can;
  o.faults = c.faults;
  return o;
}

std::vector<int> parse_esc_order(const std::string& text) {
  std::vector<int> ids;
  std::size_t at = 0;
  while (at <= text.size()) {
    const std::size_t comma = std::min(text.find(',', at), text.size());
    const std::string item = text.substr(at, comma - at);
    char* end = nullptr;
    const long v = std::strtol(item.c_str(), &end, 10);
    if (item.empty() || end != item.c_str() + item.size() || v < 1 || v > 127) {
      throw std::invalid_argument(fmt::format(
          "--esc-order '{}': '{}' is not a node ID (1..127); give one ID per ESC, comma-separated",
          text, item));
    }
    ids.push_back(static_cast<int>(v));
    at = comma + 1;
  }
  return ids;
}

int rebind_command(const CommissioningCli& c, double listen_s) {
  const RebindResult r = rebind_roles(commissioning_options(c), listen_s);
  for (const auto& s : r.steps) {
    std::cout << fmt::format("{} board {}: node {} -> {} (restarted, back in {:.1f} s)\n", s.roles,
                             s.unique_id, s.from, s.to, s.back_s);
  }
  if (r.status == CommissioningStatus::kOk && !r.message.empty()) std::cout << r.message << '\n';
  for (const auto& n : r.notes) std::cerr << n << '\n';
  if (r.status != CommissioningStatus::kOk) std::cerr << "nodes --rebind: " << r.message << '\n';
  return commissioning_exit(r.status);
}

int nodes_command(const CommissioningCli& c, bool watch, double listen_s, bool assign,
                  const std::string& esc_order) {
  CommissioningOptions options = commissioning_options(c);
  if (assign) {
    const std::vector<int> order =
        esc_order.empty() ? std::vector<int>{} : parse_esc_order(esc_order);
    const EscChooser ask = [](int motor, const NodesResult& nodes) -> std::optional<int> {
      print_nodes(nodes);
      std::cout << fmt::format("Which node drives ESC {} (motor {})? Node ID: ", motor, motor)
                << std::flush;
      std::string line;
      if (!std::getline(std::cin, line)) return std::nullopt;
      char* end = nullptr;
      const long v = std::strtol(line.c_str(), &end, 10);
      if (line.empty() || end != line.c_str() + line.size() || v < 1 || v > 127)
        throw std::invalid_argument(fmt::format("'{}' is not a node ID (1..127)", line));
      return static_cast<int>(v);
    };
    const AssignResult r = assign_escs(options, order, ask);
    for (const auto& n : r.notes) std::cerr << "note: " << n << '\n';
    for (const auto& s : r.steps) {
      // A value is shown as read back only when it was (a failure can stop before).
      const std::string back =
          !s.read_back ? std::string("not read back")
                       : fmt::format("read back after restart{}: {}",
                                     s.back_as != s.node_id ? fmt::format(" as node {}", s.back_as)
                                                            : std::string(),
                                     s.after);
      std::cout << fmt::format("ESC {}: node {} ({}) {} {} -> {} ({})\n", s.motor, s.node_id,
                               s.firmware, s.param, s.before, s.value, back);
    }
    if (r.status != CommissioningStatus::kOk) std::cerr << "nodes --assign: " << r.message << '\n';
    return commissioning_exit(r.status);
  }
  if (watch) {
    options.real_clock = true;
    install_signal_handlers();
    watch_nodes(options, 1.0, 0.0, g_operator_signals, [&](const NodesResult& r) {
      if (c.json) {
        std::cout << nodes_json(r).dump() << std::endl;
      } else {
        std::cout << fmt::format("--- {:.0f} s\n", r.listened_s);
        print_nodes(r);
        std::cout << std::flush;
      }
    });
    return kExitOk;
  }
  const NodesResult r = list_nodes(options, listen_s);
  if (c.json) {
    std::cout << nodes_json(r).dump(2) << '\n';
  } else {
    print_nodes(r);
  }
  for (const auto& n : r.notes) std::cerr << n << '\n';
  return kExitOk;
}

// A parameter value as JSON: integers and reals as numbers (a real at its float's shortest
// decimal), booleans as booleans, strings as strings, an empty value as null.
nlohmann::json param_value_json(const dronecan::ParamValue& v) {
  using Tag = dronecan::ParamValue::Tag;
  switch (v.tag) {
    case Tag::kInteger:
      return v.integer_value;
    case Tag::kReal:
      return std::isfinite(v.real_value)
                 ? nlohmann::json(std::stod(fmt::format("{}", v.real_value)))
                 : nlohmann::json(nullptr);
    case Tag::kBoolean:
      return v.boolean_value != 0;
    case Tag::kString:
      return std::string(v.string_view());
    case Tag::kEmpty:
      break;
  }
  return nullptr;
}

nlohmann::json param_value_json(const dronecan::NumericValue& v) {
  if (v.tag == dronecan::NumericValue::Tag::kInteger) return v.integer_value;
  if (v.tag == dronecan::NumericValue::Tag::kReal)
    return param_value_json(dronecan::ParamValue::real(v.real_value));
  return nullptr;
}

int param_command_cli(const CommissioningCli& c, int node, const std::vector<std::string>& args,
                      bool save, bool force) {
  static const std::map<std::string, std::pair<ParamAction, std::size_t>> kActions = {
      {"list", {ParamAction::kList, 1}},   {"get", {ParamAction::kGet, 2}},
      {"set", {ParamAction::kSet, 3}},     {"save", {ParamAction::kSave, 1}},
      {"erase", {ParamAction::kErase, 1}}, {"restart", {ParamAction::kRestart, 1}}};
  const auto it = args.empty() ? kActions.end() : kActions.find(args[0]);
  if (it == kActions.end()) {
    throw std::invalid_argument(fmt::format(
        "param: '{}' is not an action: list | get NAME | set NAME VALUE | save | erase | restart",
        args.empty() ? "" : args[0]));
  }
  if (args.size() != it->second.second) {
    throw std::invalid_argument(
        fmt::format("param {} takes {}", args[0],
                    it->second.second == 1 ? "nothing more"
                                           : (it->second.second == 2 ? "NAME" : "NAME VALUE")));
  }
  ParamRequest request;
  request.node_id = node;
  request.action = it->second.first;
  if (args.size() > 1) request.name = args[1];
  if (args.size() > 2) request.value = args[2];
  if (save && request.action != ParamAction::kSet)
    throw std::invalid_argument("--save goes with param set (param save saves on its own)");
  request.save = save;
  if (force && request.action != ParamAction::kSet)
    throw std::invalid_argument("--force goes with param set (of FORMAT_VERSION)");
  request.force = force;
  const ParamResult r = param_command(commissioning_options(c), request);
  for (const auto& n : r.notes) std::cerr << "note: " << n << '\n';
  if (c.json) {
    nlohmann::json entries = nlohmann::json::array();
    for (const auto& e : r.entries) {
      entries.push_back({{"index", e.index},
                         {"name", e.name},
                         {"type", type_name(e.value)},
                         {"value", param_value_json(e.value)},
                         {"default", param_value_json(e.default_value)},
                         {"min", param_value_json(e.min_value)},
                         {"max", param_value_json(e.max_value)}});
    }
    std::cout << nlohmann::json{{"node", node},
                                {"node_now", r.node_id},
                                {"notes", r.notes},
                                {"action", args[0]},
                                {"ok", r.status == CommissioningStatus::kOk},
                                {"message", r.message},
                                {"parameters", entries},
                                {"counters", r.counters}}
                     .dump(2)
              << '\n';
  } else {
    if (request.action == ParamAction::kSet && r.before) {
      std::cout << fmt::format("{} was {}\n", request.name, format_value(r.before->value));
    }
    for (const auto& e : r.entries) print_param(e);
    if (r.status == CommissioningStatus::kOk && !r.message.empty()) std::cout << r.message << '\n';
  }
  if (r.status != CommissioningStatus::kOk) std::cerr << "param: " << r.message << '\n';
  return commissioning_exit(r.status);
}

}  // namespace

int exit_status(const ProcedureResult& result) {
  switch (result.outcome) {
    case SessionOutcome::kCompleted:
      return kExitOk;
    case SessionOutcome::kAborted:
      return kExitAborted;
    case SessionOutcome::kRefused:
      return kExitPreArm;
  }
  return kExitInternal;
}

constexpr const char* kProfileHelp =
    "Target profile (default square:low=0,high=0.1,period=4; for pid and ladrc, whose "
    "reference is the target, high = half safety.tracking_error_limit_rad, 0.05):\n";

int run_cli(int argc, char** argv) {
  CLI::App app{"axisbench: mono-axial attitude test-bench (ADRC-EMC)"};
  app.require_subcommand(1);
  app.set_version_flag("--version", software_version());
  app.footer(
      fmt::format("Exit status: {} completed, {} internal error, {} bad command line or "
                  "config, {} session aborted, {} pre-arm check refused (or the CAN interface "
                  "is held by an armed run), {} a node did not answer or refused (nodes, param).",
                  kExitOk, kExitInternal, kExitConfig, kExitAborted, kExitPreArm, kExitNode));

  CommonOptions common;
  std::string profile;  // empty: default_profile_spec() of the configured controller
  double duration = 20.0;
  std::vector<std::string> faults;
  std::string controller;
  std::optional<std::int64_t> seed;
  auto* simulate = app.add_subcommand(
      "simulate", "Run the controller against the emulated rig, as fast as the CPU allows");
  add_common_options(*simulate, common);
  simulate->add_option("--profile", profile,
                       std::string(kProfileHelp) + std::string(Profile::forms()));
  simulate->add_option("--duration", duration, "Session time at which the loop opens, s")
      ->check(finite_in(0.5, 86400.0, " s"))
      ->capture_default_str();
  simulate->add_option("--fault", faults,
                       std::string("Fault or disturbance (repeatable):\n") +
                           std::string(emulator::fault_spec_forms()));
  simulate->add_option("--controller", controller, "adrc-emc | pid | ladrc (control.controller)");
  simulate->add_option("--seed", seed, "Random seed (session.seed)")
      ->check(kDecimalInteger)
      ->check(CLI::Range(std::int64_t{0}, std::int64_t{1} << 53));
  bool simulate_no_report = false;
  simulate->add_flag("--no-report", simulate_no_report, "Do not write the report at the end");

  auto* config_cmd = app.add_subcommand("config",
                                        "Print every config key with its allowed range "
                                        "and default, or the effective config as TOML");
  CommonOptions config_common;
  bool list_keys = false;
  config_cmd->add_option("--config", config_common.config_file, "TOML config file")
      ->check(CLI::ExistingFile);
  config_cmd->add_option("--set", config_common.overrides, "Override a config key")->take_all();
  config_cmd->add_flag("--keys", list_keys, "List keys, allowed values and defaults");

  RunOptions run_options;
  CommonOptions run_common;
  auto* run = app.add_subcommand(
      "run", "A real-time bench session: the built-in emulator (no --can) or the rig on --can");
  add_common_options(*run, run_common);
  run->add_option("--can", run_options.can_interface, "CAN interface of the rig (e.g. can0, vcan0)")
      ->check(kInterfaceName);
  run->add_option("--profile", run_options.profile_spec,
                  std::string(kProfileHelp) + std::string(Profile::forms()));
  run->add_option("--duration", run_options.duration_s, "Session time at which the loop opens, s")
      ->check(finite_in(0.5, 1e7, " s"))
      ->capture_default_str();
  run->add_flag("--arm", run_options.arm,
                "Let the motors spin (required on CAN; without it the session is a dry run that "
                "checks the rig and sends zero commands)");
  auto* run_rt =
      run->add_flag("--rt", run_options.realtime, "Ask for SCHED_FIFO, mlockall and a CPU");
  run->add_option("--cpu", run_options.cpu, "CPU for --rt (default: the last one)")
      ->check(kDecimalInteger)
      ->check(CLI::Range(0, static_cast<int>(std::max(1L, sysconf(_SC_NPROCESSORS_ONLN))) - 1))
      ->needs(run_rt);
  run->add_option("--fault", run_options.faults,
                  std::string("Built-in emulator fault (repeatable):\n") +
                      std::string(emulator::fault_spec_forms()));
  bool run_no_report = false;
  run->add_flag("--no-report", run_no_report, "Do not write the report at the end");
  run->add_flag("--virtual-clock", run_options.virtual_clock,
                "Built-in emulator on a virtual clock: as fast as possible, deterministic");

  RunOptions calibrate_options;
  CommonOptions calibrate_common;
  auto* calibrate = app.add_subcommand(
      "calibrate",
      "Measure the gyro bias and the accelerometer level (rig held level and still), "
      "kept in session.calibration_file for later runs");
  add_common_options(*calibrate, calibrate_common);
  calibrate->add_option("--can", calibrate_options.can_interface, "CAN interface of the rig")
      ->check(kInterfaceName);
  calibrate->add_flag("--virtual-clock", calibrate_options.virtual_clock,
                      "Built-in emulator on a virtual clock");

  RunOptions tune_options;
  CommonOptions tune_common;
  std::string tune_plan_path;
  auto* tune = app.add_subcommand(
      "tune",
      "Try a plan's candidate gains one after another: every candidate checked before "
      "anything spins, trials cut short on a breach, a ranked report and best.toml");
  add_common_options(*tune, tune_common);
  auto* tune_plan_option =
      tune->add_option("--plan", tune_plan_path,
                       "Tuning plan (TOML): [manoeuvre], [limits], [[candidate]]")
          ->check(CLI::ExistingFile);
  add_rig_options(*tune, tune_options, "Built-in emulator fault (repeatable), e.g. inertia:0.6");
  // tune --search: the model-based gain search (procedures/tune_search.hpp).
  SearchRequest search_request;
  search_request.jobs = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  bool tune_search = false;
  auto* tune_search_flag = tune->add_flag(
      "--search", tune_search,
      "Search the gains in simulation instead: writes search.json and a ranked tune-plan.toml "
      "for --plan");
  tune_search_flag->excludes(tune_plan_option);
  const auto search_only = [&](CLI::Option* option) { option->needs(tune_search_flag); };
  search_only(tune->add_option("--budget", search_request.budget,
                               "--search: candidates to simulate (default 200)")
                  ->check(kDecimalInteger)
                  ->check(CLI::Range(1, 100000)));
  search_only(tune->add_option("--jobs", search_request.jobs,
                               "--search: worker threads (default: the cores)")
                  ->check(kDecimalInteger)
                  ->check(CLI::Range(1, 256)));
  // Checked before any work: the seed goes into search.json and tune-plan.toml, whose integers
  // are signed 64-bit (a -1 read as 2^64 - 1 failed only when the TOML was written).
  search_only(tune->add_option("--seed", search_request.seed,
                               "--search: the search's seed (the simulations use session.seed)")
                  ->check(kDecimalInteger)
                  ->check(CLI::Range(std::uint64_t{0}, std::uint64_t{1} << 53)));
  search_only(tune->add_option("--controller", search_request.controller,
                               "--search: adrc-emc | pid | ladrc (default control.controller)"));
  search_only(tune->add_option("--rig", search_request.rig_file,
                               "--search: an identified rig (identified.toml from identify) "
                               "laid over the config")
                  ->check(CLI::ExistingFile));
  search_only(tune->add_flag(
      "--no-robustness", [&search_request](std::int64_t) { search_request.robustness = false; },
      "--search: score on the nominal rig only (faster)"));

  RunOptions identify_options;
  CommonOptions identify_common;
  std::string identify_excitation;
  auto* identify = app.add_subcommand(
      "identify",
      "Measure the rig's inertia, actuator pole, constant torque and friction with a small "
      "excitation on the closed loop; writes identified.toml, identify.md and a tune plan");
  add_common_options(*identify, identify_common);
  identify->add_option(
      "--excitation", identify_excitation,
      std::string("Excitation (default: identify.excitation):\n") + Excitation::forms());
  add_rig_options(*identify, identify_options, "Built-in emulator fault (repeatable)");

  std::string live_spec;  // one parses: the one variable serves the four
  std::vector<CLI::Option*> live_given;
  for (CLI::App* sub : {simulate, run, tune, identify})
    live_given.push_back(sub->add_option("--live", live_spec,
                                         "Serve the live view at [ADDR:]PORT (default "
                                         "127.0.0.1:8765; beyond loopback only with ADDR given)")
                             ->expected(0, 1));

  auto* report = app.add_subcommand(
      "report",
      "Metrics, step responses and figures of session folders (report.md, report.json, PNGs); "
      "several folders: a comparison table and overlaid errors");
  std::vector<std::string> report_dirs;
  std::string report_out;
  bool report_no_figures = false;
  report->add_option("SESSION_DIR", report_dirs, "Session folder(s)")
      ->required()
      ->check(CLI::ExistingDirectory);
  report->add_option("--out", report_out,
                     "Where to write (one session: its folder; several: required)");
  report->add_flag("--no-figures", report_no_figures, "Skip the PNG figures (no python3 needed)");
  std::string report_serve;
  auto* report_serve_option =
      report
          ->add_option("--serve", report_serve,
                       "Serve the folders' reports, figures, session.json and CSV read-only at "
                       "[ADDR:]PORT (default 127.0.0.1:8765) until Ctrl-C; writes nothing")
          ->expected(0, 1)
          ->excludes("--out")
          ->excludes("--no-figures");

  auto* decode = app.add_subcommand(
      "decode", "Print every DroneCAN transfer of a candump -L log, one a line, then counters");
  std::string decode_path;
  bool decode_json = false, decode_strict = false;
  decode->add_option("FILE", decode_path, "candump -L log (e.g. a session's can.log)")->required();
  decode->add_flag("--json", decode_json, "One JSON object a line, and a summary object");
  decode->add_flag("--strict", decode_strict, "Stop at the first malformed line");

  CommonOptions design_common;
  bool design_all = false, design_json_out = false, design_no_figures = false;
  auto* design = app.add_subcommand(
      "design",
      "Stability margins of the controller on its design model (gain, phase and delay margins, "
      "Ms, disturbance response), checked against design.min_*; Bode and Nyquist data and "
      "figures");
  design->add_option("--config", design_common.config_file, "TOML config file")
      ->check(CLI::ExistingFile);
  design->add_option("--set", design_common.overrides, "Override a config key")->take_all();
  design->add_option("--out", design_common.out_dir,
                     "Folder for design.json, the CSVs and figures (default: "
                     "logs/<YYYYmmdd-HHMMSS>-design; must be new or empty, or --force)");
  design->add_flag("--force", design_common.force,
                   "Replace an earlier design's files in a non-empty --out folder");
  design->add_flag("--all", design_all, "All three controllers, not only control.controller");
  design->add_flag("--json", design_json_out, "Print design.json instead of the table");
  design->add_flag("--no-figures", design_no_figures, "Skip the PNG figures (no python3 needed)");

  // Commissioning: the nodes on the bus and their parameters. Nothing spins.
  const auto add_commissioning = [](CLI::App& sub, CommissioningCli& c, const char* json_help) {
    sub.add_option("--config", c.common.config_file, "TOML config file")->check(CLI::ExistingFile);
    sub.add_option("--set", c.common.overrides, "Override a config key")->take_all();
    sub.add_option("--can", c.can, "CAN interface of the rig (default: built-in emulator)")
        ->check(kInterfaceName);
    sub.add_option("--fault", c.faults,
                   "Built-in emulator fault (repeatable), e.g. node-restart:esc@5");
    sub.add_flag("--json", c.json, json_help);
  };
  CommissioningCli nodes_cli;
  bool nodes_watch = false, nodes_assign = false, nodes_rebind = false;
  double nodes_listen = kDefaultListenS;
  std::string nodes_esc_order;
  auto* nodes = app.add_subcommand(
      "nodes",
      "List the nodes on the bus (running the allocator): ID and how it got it, name, versions, "
      "unique ID, health, mode, uptime, what it publishes, its role in the config; --assign "
      "writes each ESC's index");
  add_commissioning(*nodes, nodes_cli,
                    "Print one JSON document (with --watch: JSON lines, one object per line, "
                    "one line a refresh)");
  nodes->add_flag("--watch", nodes_watch, "Refresh every second until Ctrl-C");
  nodes->add_option("--listen", nodes_listen, "Seconds to listen before the list")
      ->check(finite_in(0.5, 3600.0, " s"))
      ->capture_default_str();
  nodes->add_flag("--assign", nodes_assign,
                  "For each ESC role: which node (asked, or --esc-order), write ESC_INDEX (AM32) "
                  "or OUTn_FUNCTION (AP_Periph), save, restart, check. Spins nothing");
  nodes->add_option("--esc-order", nodes_esc_order,
                    "With --assign: the node ID of each ESC, in motor order, e.g. 30,31");
  nodes->add_flag("--rebind", nodes_rebind,
                  "Restart (RestartNode) each board bound by unique ID that is not at its role's "
                  "node ID, and wait until it is back there. Spins nothing");
  CommissioningCli param_cli;
  int param_node = 0;
  std::vector<std::string> param_args;
  bool param_save = false, param_force = false;
  auto* param = app.add_subcommand(
      "param", "A node's parameters: list | get NAME | set NAME VALUE | save | erase | restart");
  add_commissioning(*param, param_cli, "Print one JSON document");
  param->add_option("--node", param_node, "Node ID")
      ->required()
      ->check(kDecimalInteger)
      ->check(CLI::Range(1, 127));
  param
      ->add_option("ACTION", param_args,
                   "list | get NAME | set NAME VALUE | save | erase | restart")
      ->required();
  param->add_flag("--save", param_save,
                  "With set: save (ExecuteOpcode save) once the node took the value; AM32 keeps "
                  "a set in RAM until then");
  param->add_flag("--force", param_force,
                  "With set: allow FORMAT_VERSION, which makes AP_Periph erase every parameter "
                  "at its next boot");

  if (argc > 1) {
    if (const std::string unknown = unknown_command(app, argv[1]); !unknown.empty()) {
      std::cerr << unknown << '\n';
      return kExitConfig;
    }
  }
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& error) {
    const int code = app.exit(error);
    return code == 0 ? kExitOk : kExitConfig;
  }
  try {
    const std::unique_ptr<SessionWatcher> live = start_live(live_given, live_spec);
    if (simulate->parsed()) {
      const ProcedureResult session =
          simulate_command(common, profile, duration, faults, controller, seed, live.get());
      return simulate_no_report ? exit_status(session) : report_after_session(session);
    }
    if (design->parsed()) {
      DesignRequest request;
      request.config = load_config(design_common);
      validate(request.config);
      request.all = design_all;
      request.out_dir = design_common.out_dir;
      request.force = design_common.force;
      request.figures = !design_no_figures;
      const DesignResult result = run_design(request);
      if (design_json_out) {
        std::cout << design_json(result).dump(2) << '\n';
      } else {
        print_design(result);
      }
      for (const auto& n : result.notes) std::cerr << n << '\n';
      if (result.passes()) return kExitOk;
      for (const auto& d : result.designs) {
        if (d.shortfalls.empty()) continue;
        Config as_run = request.config;
        as_run.control.controller = d.kind;
        std::cerr << "design: " << d.kind
                  << " is below the minimum margins: " << describe(d.shortfalls)
                  << (default_design(as_run)
                          ? " (the default design; " + margin_remedy(d.kind) + ")"
                          : std::string())
                  << '\n';
      }
      return kExitPreArm;
    }
    if (decode->parsed()) return decode_command(decode_path, decode_json, decode_strict);
    if (nodes->parsed()) {
      if (!nodes_esc_order.empty() && !nodes_assign)
        throw std::invalid_argument("--esc-order goes with --assign");
      if (int(nodes_assign) + int(nodes_watch) + int(nodes_rebind) > 1)
        throw std::invalid_argument("--assign, --watch and --rebind: give one");
      if (nodes_rebind) return rebind_command(nodes_cli, nodes_listen);
      return nodes_command(nodes_cli, nodes_watch, nodes_listen, nodes_assign, nodes_esc_order);
    }
    if (param->parsed())
      return param_command_cli(param_cli, param_node, param_args, param_save, param_force);
    if (report->parsed()) {
      std::vector<std::filesystem::path> dirs(report_dirs.begin(), report_dirs.end());
      if (report_serve_option->count() > 0) {
        const ReportServer server(parse_live_endpoint(report_serve, "--serve"), dirs);
        install_signal_handlers();
        std::cerr << fmt::format("report view: {} ({} session(s), read-only; Ctrl-C ends)\n",
                                 server.url(), dirs.size());
        while (g_operator_signals.stops.load() == 0)
          std::this_thread::sleep_for(std::chrono::milliseconds(100));
        return kExitOk;
      }
      std::vector<std::string> notes;
      if (dirs.size() == 1) {
        notes = write_session_report(
            dirs[0], report_out.empty() ? dirs[0] : std::filesystem::path(report_out),
            !report_no_figures);
        std::cout << "report: "
                  << ((report_out.empty() ? dirs[0] : std::filesystem::path(report_out)) /
                      "report.md")
                         .string()
                  << '\n';
      } else {
        if (report_out.empty())
          throw std::invalid_argument("report: several sessions need --out DIR for the comparison");
        notes = write_comparison_report(dirs, report_out, !report_no_figures);
        std::cout << "report: " << (std::filesystem::path(report_out) / "report.md").string()
                  << '\n';
      }
      for (const auto& n : notes) std::cerr << n << '\n';
      return kExitOk;
    }
    if (identify->parsed()) {
      RunOptions options = identify_options;
      options.config = load_config(identify_common);
      options.out_dir = identify_common.out_dir;
      options.force = identify_common.force;
      options.label = identify_common.label;
      options.quiet = identify_common.quiet;
      options.watcher = live.get();
      options.output = &console_output();
      install_signal_handlers();
      return exit_status(run_identify(options, identify_excitation, g_operator_signals));
    }
    if (tune->parsed() && tune_search) {
      search_request.config = load_config(tune_common);
      if (!search_request.rig_file.empty()) {
        // The identified rig over the config file, then --set over both.
        load_config_file(search_request.config, search_request.rig_file);
        apply_overrides(search_request.config, tune_common.overrides);
      }
      validate(search_request.config);
      search_request.out_dir = tune_common.out_dir;
      search_request.label = tune_common.label;
      search_request.force = tune_common.force;
      search_request.output = tune_common.quiet ? nullptr : &console_output();
      const SearchResult searched = run_search(search_request);
      if (tune_common.quiet) std::cout << searched.procedure.folder.string() << '\n';
      return exit_status(searched.procedure);
    }
    if (tune->parsed() && tune_plan_path.empty()) {
      throw std::invalid_argument("tune: give --plan FILE (try candidates on the rig) or --search");
    }
    if (tune->parsed()) {
      RunOptions options = tune_options;
      options.config = load_config(tune_common);
      options.out_dir = tune_common.out_dir;
      options.force = tune_common.force;
      options.label = tune_common.label.empty() ? "tune" : tune_common.label;
      options.quiet = tune_common.quiet;
      options.watcher = live.get();
      options.output = &console_output();
      const TunePlan plan = load_tune_plan(tune_plan_path);
      install_signal_handlers();
      return exit_status(run_tune(plan, options, g_operator_signals));
    }
    if (run->parsed() || calibrate->parsed()) {
      RunOptions options = run->parsed() ? run_options : calibrate_options;
      const CommonOptions& common_options = run->parsed() ? run_common : calibrate_common;
      options.config = load_config(common_options);
      options.out_dir = common_options.out_dir;
      options.force = common_options.force;
      options.label = common_options.label;
      options.quiet = common_options.quiet;
      options.calibrate_only = calibrate->parsed();
      if (run->parsed()) validate(options.config);
      options.watcher = live.get();
      options.output = &console_output();
      install_signal_handlers();
      if (run->parsed()) warn_below_margins(options.config, options.quiet);
      if (options.virtual_clock && !options.quiet)
        note_virtual_clock(options.config, live != nullptr);
      const ProcedureResult session = run_session(options, g_operator_signals);
      if (run->parsed() && !run_no_report) return report_after_session(session);
      return exit_status(session);
    }
    if (config_cmd->parsed()) {
      if (list_keys) {
        // --config and --set are checked even here: a bad one is never silently ignored.
        if (!config_common.config_file.empty() || !config_common.overrides.empty())
          load_config(config_common);
        std::cout << config_reference();
      } else {
        std::cout << config_to_toml(load_config(config_common));
      }
      return kExitOk;
    }
  } catch (const InterfaceBusy& error) {
    std::cerr << "refused: " << error.what() << '\n';
    return kExitPreArm;
  } catch (const can::CandumpParseError& error) {
    std::cerr << "decode: " << error.what() << '\n';
    return kExitConfig;
  } catch (const ConfigError& error) {
    std::cerr << "config error: " << error.what() << '\n';
    return kExitConfig;
  } catch (const std::invalid_argument& error) {
    std::cerr << "error: " << error.what() << '\n';
    return kExitConfig;
  } catch (const transport::CanInterfaceError& error) {
    // A set-up the session cannot start with, as a pre-arm refusal (nothing spun, no folder).
    std::cerr << "error: " << error.what() << '\n';
    return kExitPreArm;
  } catch (const std::exception& error) {
    std::cerr << "error: " << error.what() << '\n';
    return kExitInternal;
  }
  return kExitInternal;
}

}  // namespace axisbench::bench
