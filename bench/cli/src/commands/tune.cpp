// `axisbench tune`: a plan's candidate gains tried on the rig one after another (--plan), or
// the model-based gain search in simulation that writes such a plan (--search).

#include "axisbench/procedures/tune.hpp"

#include <algorithm>
#include <iostream>
#include <stdexcept>
#include <thread>

#include <fmt/format.h>
#include <fmt/ranges.h>

#include "axisbench/cli/cli.hpp"
#include "axisbench/control/controller_kind.hpp"
#include "axisbench/procedures/tune_search.hpp"
#include "command.hpp"
#include "console.hpp"
#include "live_option.hpp"
#include "options.hpp"
#include "session_command.hpp"

namespace axisbench::bench::cli {
namespace {

class TuneCommand final : public Command {
 public:
  CLI::App& add_to(CLI::App& app) override {
    auto* tune = app.add_subcommand(
        "tune",
        "Try a plan's candidate gains one after another: every candidate checked before "
        "anything spins, trials cut short on a breach, a ranked report and best.toml");
    add_common_options(*tune, common_);
    auto* plan_option = tune->add_option("--plan", plan_path_,
                                         "Tuning plan (TOML): [manoeuvre], [limits], [[candidate]]")
                            ->check(CLI::ExistingFile);
    add_rig_options(*tune, rig_, "Built-in emulator fault (repeatable), e.g. inertia:0.6");
    add_search_options(*tune, *plan_option);
    live_.add_to(*tune);
    return *tune;
  }

  int run() override {
    const std::unique_ptr<SessionWatcher> live = live_.start();
    if (search_) return search();
    if (plan_path_.empty())
      throw std::invalid_argument("tune: give --plan FILE (try candidates on the rig) or --search");
    RunOptions options = session_options(rig_, common_, live.get());
    if (options.label.empty()) options.label = "tune";
    const TunePlan plan = load_tune_plan(plan_path_);
    install_signal_handlers();
    return exit_status(run_tune(plan, options, operator_signals()));
  }

 private:
  // tune --search: the model-based gain search (procedures/tune_search.hpp); its options need
  // --search, which excludes --plan.
  void add_search_options(CLI::App& tune, CLI::Option& plan_option) {
    request_.jobs = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
    auto* search_flag = tune.add_flag(
        "--search", search_,
        "Search the gains in simulation instead: writes search.json and a ranked tune-plan.toml "
        "for --plan");
    search_flag->excludes(&plan_option);
    const auto search_only = [&](CLI::Option* option) { option->needs(search_flag); };
    search_only(tune.add_option("--budget", request_.budget,
                                "--search: candidates to simulate (default 200)")
                    ->check(kDecimalInteger)
                    ->check(CLI::Range(1, 100000)));
    search_only(
        tune.add_option("--jobs", request_.jobs, "--search: worker threads (default: the cores)")
            ->check(kDecimalInteger)
            ->check(CLI::Range(1, 256)));
    // Checked before any work: the seed goes into search.json and tune-plan.toml, whose
    // integers are signed 64-bit (a -1 read as 2^64 - 1 would fail only when the TOML is written).
    search_only(tune.add_option("--seed", request_.seed,
                                "--search: the search's seed (the simulations use session.seed)")
                    ->check(kDecimalInteger)
                    ->check(CLI::Range(std::uint64_t{0}, std::uint64_t{1} << 53)));
    search_only(tune.add_option("--controller", controller_,
                                fmt::format("--search: {} (default control.controller)",
                                            fmt::join(control::controller_names(), " | "))));
    search_only(tune.add_option("--rig", request_.rig_file,
                                "--search: an identified rig (identified.toml from identify) "
                                "laid over the config")
                    ->check(CLI::ExistingFile));
    search_only(tune.add_flag(
        "--no-robustness", [this](std::int64_t) { request_.robustness = false; },
        "--search: score on the nominal rig only (faster)"));
    search_only(tune.add_option("--noise-scale", request_.cost.noise_scale,
                                "--search: the cost's scale of the quiet-hold command std, N m "
                                "(default 0.01; a smaller one weighs the noise more)")
                    ->check(CLI::Range(1e-4, 1.0)));
    search_only(tune.add_flag("--front", request_.front,
                              "--search: also the front of peak against quiet command std: "
                              "front.json, front-plan.toml, front.png"));
  }

  int search() {
    request_.config = load_config(common_);
    if (!request_.rig_file.empty()) {
      // The identified rig over the config file, then --set over both.
      load_config_file(request_.config, request_.rig_file);
      apply_overrides(request_.config, common_.overrides);
    }
    validate(request_.config);
    if (!controller_.empty()) {
      try {
        request_.controller = control::parse_controller_kind(controller_);
      } catch (const std::invalid_argument& error) {
        throw std::invalid_argument(std::string("tune --search --controller: ") + error.what());
      }
    }
    request_.out_dir = common_.out_dir;
    request_.label = common_.label;
    request_.force = common_.force;
    request_.output = common_.quiet ? nullptr : &console_output();
    const SearchResult searched = run_search(request_);
    if (common_.quiet) std::cout << searched.procedure.folder.string() << '\n';
    return exit_status(searched.procedure);
  }

  CommonOptions common_;
  RunOptions rig_;
  std::string plan_path_;
  bool search_ = false;
  std::string controller_;  // --search --controller: "" for control.controller
  SearchRequest request_;
  LiveOption live_;
};

}  // namespace

std::unique_ptr<Command> make_tune_command() { return std::make_unique<TuneCommand>(); }

}  // namespace axisbench::bench::cli
