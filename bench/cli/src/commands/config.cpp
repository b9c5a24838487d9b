// `axisbench config`: every config key with its allowed range and default (--keys), or the
// effective config as TOML.

#include "axisbench/config/config.hpp"

#include <iostream>

#include "axisbench/cli/exit_status.hpp"
#include "command.hpp"
#include "options.hpp"

namespace axisbench::bench::cli {
namespace {

class ConfigCommand final : public Command {
 public:
  CLI::App& add_to(CLI::App& app) override {
    auto* config = app.add_subcommand("config",
                                      "Print every config key with its allowed range "
                                      "and default, or the effective config as TOML");
    add_config_options(*config, common_);
    config->add_flag("--keys", list_keys_, "List keys, allowed values and defaults");
    return *config;
  }

  int run() override {
    if (list_keys_) {
      // --config and --set are checked even here: a bad one is never silently ignored.
      if (!common_.config_file.empty() || !common_.overrides.empty()) load_config(common_);
      std::cout << config_reference();
    } else {
      std::cout << config_to_toml(load_config(common_));
    }
    return kExitOk;
  }

 private:
  CommonOptions common_;  ///< --config and --set only
  bool list_keys_ = false;
};

}  // namespace

std::unique_ptr<Command> make_config_command() { return std::make_unique<ConfigCommand>(); }

}  // namespace axisbench::bench::cli
