#include "session_command.hpp"

#include <iostream>

#include <fmt/format.h>

#include "axisbench/analysis/report.hpp"
#include "axisbench/cli/cli.hpp"
#include "axisbench/config/design_check.hpp"
#include "axisbench/procedures/design.hpp"
#include "axisbench/session/profile.hpp"
#include "console.hpp"

namespace axisbench::bench::cli {

RunOptions session_options(const RunOptions& rig, const CommonOptions& common,
                           SessionWatcher* watcher) {
  RunOptions options = rig;
  options.config = load_config(common);
  options.out_dir = common.out_dir;
  options.force = common.force;
  options.label = common.label;
  options.quiet = common.quiet;
  options.watcher = watcher;
  options.output = &console_output();
  return options;
}

std::string profile_help() {
  return std::string(
             "Target profile (default square:low=0,high=0.1,period=4; for pid and ladrc, whose "
             "reference is the target, high = half safety.tracking_error_limit_rad, 0.05):\n") +
         std::string(Profile::forms());
}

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
        control::to_string(config.control.controller),
        config.control.controller == control::ControllerKind::kAdrcEmc ? " (the paper's Table 1)"
                                                                       : "",
        describe(shortfalls), margin_remedy(config.control.controller)));
    return;
  }
  const std::string text = fmt::format(
      "the {} design is below the minimum margins: {} (axisbench design shows them; "
      "design.enforce_margins = true refuses such a config)",
      control::to_string(config.control.controller), describe(shortfalls));
  if (!quiet) std::cerr << "warning: " << text << '\n';
  config.warnings.push_back(text);
}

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

int report_after_session(const ProcedureResult& session) {
  const int code = exit_status(session);
  if (session.folder.empty()) return code;
  const auto& dir = session.folder;
  try {
    print_notes(write_session_report(dir, dir, true));
  } catch (const std::exception& e) {
    std::cerr << "! report of " << dir.string() << " failed: " << e.what() << '\n';
    return code == kExitOk ? kExitInternal : code;
  }
  return code;
}

}  // namespace axisbench::bench::cli
