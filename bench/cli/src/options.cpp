#include "options.hpp"

#include <net/if.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <iostream>
#include <stdexcept>

#include <fmt/format.h>
#include <fmt/ranges.h>

#include "axisbench/platform/threads.hpp"
#include "axisbench/session/session_checks.hpp"

namespace axisbench::bench::cli {

CLI::Validator finite_in(double lo, double hi, const char* unit) {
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

const CLI::Validator kDecimalInteger(
    [](std::string& text) -> std::string {
      const std::size_t digits = text.find_first_not_of("+-") == 1 ? 1 : 0;
      if (text.size() <= digits ||
          text.find_first_not_of("0123456789", digits) != std::string::npos)
        return fmt::format("'{}' is not a decimal integer (digits only, e.g. 3)", text);
      return {};
    },
    "");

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

const CLI::Validator kOnlineCpu(
    [](std::string& text) -> std::string {
      const auto cpus = online_cpus();
      const long cpu = std::strtol(text.c_str(), nullptr, 10);
      if (std::find(cpus.begin(), cpus.end(), cpu) != cpus.end()) return {};
      return fmt::format("CPU {} is not an online CPU of this machine: CPUs {}", text,
                         fmt::join(cpus, ","));
    },
    "CPU");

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

void add_config_options(CLI::App& app, CommonOptions& o) {
  app.add_option("--config", o.config_file, "TOML config file")->check(CLI::ExistingFile);
  app.add_option("--set", o.overrides, "Override a config key")->take_all();
}

void add_rig_options(CLI::App& app, RunOptions& o, const std::string& fault_help) {
  app.add_option("--can", o.can_interface, "CAN interface of the rig (default: built-in emulator)")
      ->check(kInterfaceName);
  app.add_flag("--arm", o.arm, "Let the motors spin (required on CAN)");
  app.add_flag("--rt", o.realtime, "Ask for SCHED_FIFO, mlockall and a CPU");
  app.add_option("--fault", o.faults, fault_help);
  app.add_flag("--virtual-clock", o.virtual_clock, "Built-in emulator on a virtual clock");
}

namespace {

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

}  // namespace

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

}  // namespace axisbench::bench::cli
