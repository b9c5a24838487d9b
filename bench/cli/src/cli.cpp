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
#include "command.hpp"
#include "console.hpp"
#include "live_option.hpp"
#include "options.hpp"
#include "session_command.hpp"

namespace axisbench::bench {
namespace {

using namespace cli;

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
  return run_session(options, operator_signals());
}

}  // namespace

int exit_status(const ProcedureResult& result) {
  switch (result.outcome) {
    case SessionOutcome::completed:
      return kExitOk;
    case SessionOutcome::aborted:
      return kExitAborted;
    case SessionOutcome::refused:
      return kExitPreArm;
  }
  return kExitInternal;
}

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
  simulate->add_option("--profile", profile, profile_help());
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

  LiveOption simulate_live;
  simulate_live.add_to(*simulate);

  // The commands of their own files, in the order --help lists them after those above.
  std::vector<std::pair<CLI::App*, std::unique_ptr<Command>>> table;
  for (const auto make : {&make_run_command, &make_calibrate_command, &make_tune_command,
                          &make_identify_command, &make_report_command, &make_decode_command,
                          &make_design_command, &make_nodes_command, &make_param_command}) {
    std::unique_ptr<Command> command = make();
    CLI::App& sub = command->add_to(app);
    table.emplace_back(&sub, std::move(command));
  }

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
    const std::unique_ptr<SessionWatcher> live = simulate_live.start();
    if (simulate->parsed()) {
      const ProcedureResult session =
          simulate_command(common, profile, duration, faults, controller, seed, live.get());
      return simulate_no_report ? exit_status(session) : report_after_session(session);
    }
    for (const auto& [sub, command] : table) {
      if (sub->parsed()) return command->run();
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
