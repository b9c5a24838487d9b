#pragma once
// One subcommand of `axisbench`: its options on the CLI11 app, then what it does once parsed
// (the call into the procedures and the printing of their results). run_cli holds the table of
// them (cli.cpp); each lives in commands/<name>.cpp.

#include <memory>

#include <CLI/CLI.hpp>

namespace axisbench::bench::cli {

class Command {
 public:
  virtual ~Command() = default;
  /// Adds the subcommand and its options to `app`; the options write into this object, which
  /// outlives the parse. Returns the subcommand.
  virtual CLI::App& add_to(CLI::App& app) = 0;
  /// Runs the parsed subcommand and returns the exit status (kExit*). A bad input throws
  /// (std::invalid_argument, ConfigError, ...) for the one catch ladder of run_cli.
  virtual int run() = 0;
};

// The subcommands, in the order `axisbench --help` lists them.
std::unique_ptr<Command> make_simulate_command();
std::unique_ptr<Command> make_config_command();
std::unique_ptr<Command> make_run_command();
std::unique_ptr<Command> make_calibrate_command();
std::unique_ptr<Command> make_tune_command();
std::unique_ptr<Command> make_identify_command();
std::unique_ptr<Command> make_report_command();
std::unique_ptr<Command> make_decode_command();
std::unique_ptr<Command> make_design_command();
std::unique_ptr<Command> make_nodes_command();
std::unique_ptr<Command> make_param_command();

}  // namespace axisbench::bench::cli
