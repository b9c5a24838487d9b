// `axisbench run`: a real-time bench session on the built-in emulator (no --can) or the rig on
// --can; the report at the end.

#include <algorithm>
#include <string>

#include "axisbench/cli/cli.hpp"
#include "axisbench/emulator/fault_spec.hpp"
#include "command.hpp"
#include "console.hpp"
#include "live_option.hpp"
#include "options.hpp"
#include "session_command.hpp"

namespace axisbench::bench::cli {
namespace {

class RunCommand final : public Command {
 public:
  CLI::App& add_to(CLI::App& app) override {
    auto* run = app.add_subcommand(
        "run", "A real-time bench session: the built-in emulator (no --can) or the rig on --can");
    add_common_options(*run, common_);
    run->add_option("--can", rig_.can_interface, "CAN interface of the rig (e.g. can0, vcan0)")
        ->check(kInterfaceName);
    run->add_option("--profile", rig_.profile_spec, profile_help());
    run->add_option("--duration", rig_.duration_s, "Session time at which the loop opens, s")
        ->check(finite_in(0.5, 1e7, " s"))
        ->capture_default_str();
    run->add_flag("--arm", rig_.arm,
                  "Let the motors spin (required on CAN; without it the session is a dry run that "
                  "checks the rig and sends zero commands)");
    auto* rt = run->add_flag("--rt", rig_.realtime, "Ask for SCHED_FIFO, mlockall and a CPU");
    run->add_option("--cpu", rig_.cpu,
                    "CPU for --rt (default: the last one kept apart by isolcpus, else the last the "
                    "process may run on)")
        ->check(kDecimalInteger)
        ->check(kOnlineCpu)
        ->needs(rt);
    run->add_option("--fault", rig_.faults,
                    std::string("Built-in emulator fault (repeatable):\n") +
                        std::string(emulator::fault_spec_forms()));
    run->add_flag("--no-report", no_report_, "Do not write the report at the end");
    run->add_flag("--virtual-clock", rig_.virtual_clock,
                  "Built-in emulator on a virtual clock: as fast as possible, deterministic");
    live_.add_to(*run);
    return *run;
  }

  int run() override {
    const std::unique_ptr<SessionWatcher> live = live_.start();
    RunOptions options = session_options(rig_, common_, live.get());
    validate(options.config);
    install_signal_handlers();
    warn_below_margins(options.config, options.quiet);
    if (options.virtual_clock && !options.quiet)
      note_virtual_clock(options.config, live != nullptr);
    const ProcedureResult session = run_session(options, operator_signals());
    return no_report_ ? exit_status(session) : report_after_session(session);
  }

 private:
  CommonOptions common_;
  RunOptions rig_;
  bool no_report_ = false;
  LiveOption live_;
};

}  // namespace

std::unique_ptr<Command> make_run_command() { return std::make_unique<RunCommand>(); }

}  // namespace axisbench::bench::cli
