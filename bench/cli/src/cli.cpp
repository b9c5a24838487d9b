#include "axisbench/cli/cli.hpp"

#include <algorithm>
#include <array>
#include <iostream>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <fmt/format.h>

#include "axisbench/can/candump.hpp"
#include "axisbench/config/config.hpp"
#include "axisbench/platform/interface_lock.hpp"
#include "axisbench/record/session_files.hpp"
#include "axisbench/transport/can_link.hpp"
#include "command.hpp"

namespace axisbench::bench {
namespace {

// The subcommands, in the order `axisbench --help` lists them.
constexpr std::array kCommands = {
    &cli::make_simulate_command,  &cli::make_config_command, &cli::make_run_command,
    &cli::make_calibrate_command, &cli::make_tune_command,   &cli::make_identify_command,
    &cli::make_report_command,    &cli::make_decode_command, &cli::make_design_command,
    &cli::make_nodes_command,     &cli::make_param_command};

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

// Runs the parsed command; what it throws becomes its exit status, said on stderr.
int run_command(cli::Command& command) {
  try {
    return command.run();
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

int run_cli(int argc, char** argv) {
  CLI::App app{"axisbench: mono-axial attitude test-bench (ADRC-EMC)"};
  app.require_subcommand(1);
  app.set_version_flag("--version", software_version());
  app.footer(
      fmt::format("Exit status: {} completed, {} internal error, {} bad command line or "
                  "config, {} session aborted, {} pre-arm check refused (or the CAN interface "
                  "is held by an armed run), {} a node did not answer or refused (nodes, param).",
                  kExitOk, kExitInternal, kExitConfig, kExitAborted, kExitPreArm, kExitNode));
  std::vector<std::pair<CLI::App*, std::unique_ptr<cli::Command>>> table;
  for (const auto make : kCommands) {
    std::unique_ptr<cli::Command> command = make();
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
  for (const auto& [sub, command] : table) {
    if (sub->parsed()) return run_command(*command);
  }
  return kExitInternal;
}

}  // namespace axisbench::bench
