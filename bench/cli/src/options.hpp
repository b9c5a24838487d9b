#pragma once
// The options the subcommands share: the number, integer and interface checks, the config
// options (file, --set, session folder), the rig a session drives, and loading the config they
// name.

#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "axisbench/config/config.hpp"
#include "axisbench/procedures/session_runner.hpp"

namespace axisbench::bench::cli {

/// A number option in [lo, hi] `unit`, written in decimal. CLI::Range lets NaN through (every
/// comparison with NaN is false) and strtod reads hex ("0x10" as 16) and "inf": every number
/// option of every subcommand takes this instead.
CLI::Validator finite_in(double lo, double hi, const char* unit = "");

/// An integer option written in decimal: CLI11 also reads 0x, 0o and 0b prefixes.
extern const CLI::Validator kDecimalInteger;

/// A --can value: an interface name. An empty or blank one is refused, not taken for "no
/// --can" (the built-in emulator): `--can "$IFACE"` with IFACE unset must not run a rig
/// command against the emulator, nor overwrite the rig's calibration with the emulator's.
/// A name longer than the kernel's (IFNAMSIZ - 1) is refused here rather than by rtnetlink.
extern const CLI::Validator kInterfaceName;

/// A --cpu value (after kDecimalInteger): one of the machine's online CPUs (online_cpus()); an
/// isolated CPU outside the process's affinity is one, on purpose. The error lists them.
extern const CLI::Validator kOnlineCpu;

/// Options every session command shares: config file, overrides, output folder.
struct CommonOptions {
  std::string config_file;
  std::vector<std::string> overrides;
  std::string out_dir;
  std::string label;
  bool quiet = false;
  bool force = false;
};

/// --config, --set, --out, --label, --quiet and --force of a session command.
void add_common_options(CLI::App& app, CommonOptions& o);

/// --config and --set alone, for the commands that write no session (config, design, nodes,
/// param).
void add_config_options(CLI::App& app, CommonOptions& o);

/// The rig a session-running subcommand (tune, identify) drives: CAN or the built-in emulator,
/// arming, real-time scheduling, emulator faults, the virtual clock.
void add_rig_options(CLI::App& app, RunOptions& o, const std::string& fault_help);

/// The config of --config and --set, its warnings said on stderr. Throws std::invalid_argument
/// for a --label that is not one folder-name part or goes with --out, and for a --set holding
/// a control character; ConfigError for a bad file or key.
Config load_config(const CommonOptions& o);

/// --controller and --seed are shorthands of --set keys: giving both would drop one silently,
/// so a --set of `key` beside `option` throws std::invalid_argument.
void refuse_twice_given(const CommonOptions& o, const char* option, const std::string& key);

}  // namespace axisbench::bench::cli
