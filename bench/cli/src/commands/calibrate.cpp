// `axisbench calibrate`: the gyro bias and the accelerometer level (rig held level and still),
// kept in session.calibration_file for later runs.

#include "axisbench/cli/cli.hpp"
#include "command.hpp"
#include "console.hpp"
#include "options.hpp"
#include "session_command.hpp"

namespace axisbench::bench::cli {
namespace {

class CalibrateCommand final : public Command {
 public:
  CLI::App& add_to(CLI::App& app) override {
    auto* calibrate = app.add_subcommand(
        "calibrate",
        "Measure the gyro bias and the accelerometer level (rig held level and still), "
        "kept in session.calibration_file for later runs");
    add_common_options(*calibrate, common_);
    calibrate->add_option("--can", rig_.can_interface, "CAN interface of the rig")
        ->check(kInterfaceName);
    calibrate->add_flag("--virtual-clock", rig_.virtual_clock,
                        "Built-in emulator on a virtual clock");
    return *calibrate;
  }

  int run() override {
    RunOptions options = session_options(rig_, common_, nullptr);
    options.calibrate_only = true;
    install_signal_handlers();
    if (options.virtual_clock && !options.quiet) note_virtual_clock(options.config, false);
    return exit_status(run_session(options, operator_signals()));
  }

 private:
  CommonOptions common_;
  RunOptions rig_;
};

}  // namespace

std::unique_ptr<Command> make_calibrate_command() { return std::make_unique<CalibrateCommand>(); }

}  // namespace axisbench::bench::cli
