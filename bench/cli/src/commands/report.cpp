// `axisbench report`: metrics, step responses and figures of session folders; several folders:
// a comparison; --serve: the folders read-only over HTTP until Ctrl-C.

#include "axisbench/analysis/report.hpp"

#include <chrono>
#include <filesystem>
#include <iostream>
#include <stdexcept>
#include <thread>

#include <fmt/format.h>

#include "axisbench/cli/exit_status.hpp"
#include "axisbench/live/live_server.hpp"
#include "axisbench/live/report_server.hpp"
#include "command.hpp"
#include "console.hpp"

namespace axisbench::bench::cli {
namespace {

class ReportCommand final : public Command {
 public:
  CLI::App& add_to(CLI::App& app) override {
    auto* report = app.add_subcommand(
        "report",
        "Metrics, step responses and figures of session folders (report.md, report.json, PNGs); "
        "several folders: a comparison table and overlaid errors");
    report->add_option("SESSION_DIR", dirs_, "Session folder(s)")
        ->required()
        ->check(CLI::ExistingDirectory);
    report->add_option("--out", out_,
                       "Where to write (one session: its folder; several: required)");
    report->add_flag("--no-figures", no_figures_, "Skip the PNG figures (no python3 needed)");
    serve_option_ =
        report
            ->add_option("--serve", serve_,
                         "Serve the folders' reports, figures, session.json and CSV read-only at "
                         "[ADDR:]PORT (default 127.0.0.1:8765) until Ctrl-C; writes nothing")
            ->expected(0, 1)
            ->excludes("--out")
            ->excludes("--no-figures");
    return *report;
  }

  int run() override {
    const std::vector<std::filesystem::path> dirs(dirs_.begin(), dirs_.end());
    if (serve_option_->count() > 0) return serve(dirs);
    std::vector<std::string> notes;
    if (dirs.size() == 1) {
      const std::filesystem::path out = out_.empty() ? dirs[0] : std::filesystem::path(out_);
      notes = write_session_report(dirs[0], out, !no_figures_);
      std::cout << "report: " << (out / "report.md").string() << '\n';
    } else {
      if (out_.empty())
        throw std::invalid_argument("report: several sessions need --out DIR for the comparison");
      notes = write_comparison_report(dirs, out_, !no_figures_);
      std::cout << "report: " << (std::filesystem::path(out_) / "report.md").string() << '\n';
    }
    print_notes(notes);
    return kExitOk;
  }

 private:
  // Serves the folders until the operator's stop (Ctrl-C); writes nothing.
  int serve(const std::vector<std::filesystem::path>& dirs) const {
    const ReportServer server(parse_live_endpoint(serve_, "--serve"), dirs);
    install_signal_handlers();
    std::cerr << fmt::format("report view: {} ({} session(s), read-only; Ctrl-C ends)\n",
                             server.url(), dirs.size());
    while (operator_signals().stops.load() == 0)
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    return kExitOk;
  }

  std::vector<std::string> dirs_;
  std::string out_;
  bool no_figures_ = false;
  std::string serve_;
  CLI::Option* serve_option_ = nullptr;
};

}  // namespace

std::unique_ptr<Command> make_report_command() { return std::make_unique<ReportCommand>(); }

}  // namespace axisbench::bench::cli
