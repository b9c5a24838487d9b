// `axisbench simulate`: `run` on the virtual clock with the built-in emulator: the same session
// engine, monitors, bus and files, as fast as the CPU allows; the report at the end.

#include <cstdint>
#include <optional>
#include <string>

#include <fmt/format.h>
#include <fmt/ranges.h>

#include "axisbench/cli/cli.hpp"
#include "axisbench/control/controller_kind.hpp"
#include "axisbench/emulator/fault_spec.hpp"
#include "command.hpp"
#include "console.hpp"
#include "live_option.hpp"
#include "options.hpp"
#include "session_command.hpp"

namespace axisbench::bench::cli {
namespace {

class SimulateCommand final : public Command {
 public:
  CLI::App& add_to(CLI::App& app) override {
    auto* simulate = app.add_subcommand(
        "simulate", "Run the controller against the emulated rig, as fast as the CPU allows");
    add_common_options(*simulate, common_);
    simulate->add_option("--profile", rig_.profile_spec, profile_help());
    simulate->add_option("--duration", rig_.duration_s, "Session time at which the loop opens, s")
        ->check(finite_in(0.5, 86400.0, " s"))
        ->capture_default_str();
    simulate->add_option("--fault", rig_.faults,
                         std::string("Fault or disturbance (repeatable):\n") +
                             std::string(emulator::fault_spec_forms()));
    simulate->add_option(
        "--controller", controller_,
        fmt::format("{} (control.controller)", fmt::join(control::controller_names(), " | ")));
    simulate->add_option("--seed", seed_, "Random seed (session.seed)")
        ->check(kDecimalInteger)
        ->check(CLI::Range(std::int64_t{0}, std::int64_t{1} << 53));
    simulate->add_flag("--no-report", no_report_, "Do not write the report at the end");
    live_.add_to(*simulate);
    return *simulate;
  }

  int run() override {
    const std::unique_ptr<SessionWatcher> live = live_.start();
    RunOptions options = session_options(rig_, common_, live.get());
    // --controller and --seed are --set shorthands, laid over the config.
    if (!controller_.empty()) refuse_twice_given(common_, "--controller", "control.controller");
    if (seed_) refuse_twice_given(common_, "--seed", "session.seed");
    if (!controller_.empty()) apply_override(options.config, "control.controller=" + controller_);
    if (seed_) apply_override(options.config, fmt::format("session.seed={}", *seed_));
    validate(options.config);
    options.virtual_clock = true;
    options.kind = "simulate";
    install_signal_handlers();
    warn_below_margins(options.config, options.quiet);
    if (!options.quiet) note_virtual_clock(options.config, live != nullptr);
    const ProcedureResult session = run_session(options, operator_signals());
    return no_report_ ? exit_status(session) : report_after_session(session);
  }

 private:
  CommonOptions common_;
  RunOptions rig_;  ///< --profile, --duration and --fault
  std::string controller_;
  std::optional<std::int64_t> seed_;
  bool no_report_ = false;
  LiveOption live_;
};

}  // namespace

std::unique_ptr<Command> make_simulate_command() { return std::make_unique<SimulateCommand>(); }

}  // namespace axisbench::bench::cli
