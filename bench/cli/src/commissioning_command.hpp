#pragma once
// What the commissioning commands (nodes, param) share: the config, the bus (the rig's CAN or the
// built-in emulator), JSON output, and the exit status of their outcome. Nothing spins.

#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "axisbench/procedures/commissioning.hpp"
#include "options.hpp"

namespace axisbench::bench::cli {

struct CommissioningCli {
  CommonOptions common;  ///< --config and --set only
  std::string can;
  std::vector<std::string> faults;
  bool json = false;
};

/// --config, --set, --can, --fault and --json (whose help is `json_help`) on `sub`.
void add_commissioning_options(CLI::App& sub, CommissioningCli& c, const char* json_help);

/// The procedures' options: the config of --config and --set (load_config), the bus, faults.
CommissioningOptions commissioning_options(const CommissioningCli& c);

/// ok 0, bad input 2, a node that failed 5.
int commissioning_exit(CommissioningStatus status);

}  // namespace axisbench::bench::cli
