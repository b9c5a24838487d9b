// `axisbench identify`: the rig's inertia, actuator pole, constant torque and friction from a
// small excitation on the closed loop; identified.toml, identify.md and a tune plan.

#include "axisbench/procedures/identify.hpp"

#include "axisbench/cli/cli.hpp"
#include "axisbench/session/excitation.hpp"
#include "command.hpp"
#include "console.hpp"
#include "live_option.hpp"
#include "options.hpp"
#include "session_command.hpp"

namespace axisbench::bench::cli {
namespace {

class IdentifyCommand final : public Command {
 public:
  CLI::App& add_to(CLI::App& app) override {
    auto* identify = app.add_subcommand(
        "identify",
        "Measure the rig's inertia, actuator pole, constant torque and friction with a small "
        "excitation on the closed loop; writes identified.toml, identify.md and a tune plan");
    add_common_options(*identify, common_);
    identify->add_option(
        "--excitation", excitation_,
        std::string("Excitation (default: identify.excitation):\n") + Excitation::forms());
    add_rig_options(*identify, rig_, "Built-in emulator fault (repeatable)");
    live_.add_to(*identify);
    return *identify;
  }

  int run() override {
    const std::unique_ptr<SessionWatcher> live = live_.start();
    const RunOptions options = session_options(rig_, common_, live.get());
    install_signal_handlers();
    return exit_status(run_identify(options, excitation_, operator_signals()));
  }

 private:
  CommonOptions common_;
  RunOptions rig_;
  std::string excitation_;
  LiveOption live_;
};

}  // namespace

std::unique_ptr<Command> make_identify_command() { return std::make_unique<IdentifyCommand>(); }

}  // namespace axisbench::bench::cli
