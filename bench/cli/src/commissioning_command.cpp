#include "commissioning_command.hpp"

#include "axisbench/cli/exit_status.hpp"

namespace axisbench::bench::cli {

void add_commissioning_options(CLI::App& sub, CommissioningCli& c, const char* json_help) {
  add_config_options(sub, c.common);
  sub.add_option("--can", c.can, "CAN interface of the rig (default: built-in emulator)")
      ->check(kInterfaceName);
  sub.add_option("--fault", c.faults,
                 "Built-in emulator fault (repeatable), e.g. node-restart:esc@5");
  sub.add_flag("--json", c.json, json_help);
}

CommissioningOptions commissioning_options(const CommissioningCli& c) {
  CommissioningOptions o;
  o.config = load_config(c.common);
  o.can_interface = c.can;
  o.faults = c.faults;
  return o;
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

}  // namespace axisbench::bench::cli
