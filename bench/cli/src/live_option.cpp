#include "live_option.hpp"

#include <iostream>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "axisbench/live/live_server.hpp"
#include "console.hpp"

namespace axisbench::bench::cli {
namespace {

// The live view as the session's watcher. It says its console line (address and stop token)
// when the session starts, i.e. once its folder exists: a command refused before that (a config
// key out of range, a bad profile or fault, a folder in the way) prints its error alone, not the
// address of a page that will never show a session. Everything else goes to the server as is.
class AnnouncedLiveView final : public SessionWatcher {
 public:
  explicit AnnouncedLiveView(std::unique_ptr<LiveServer> server) : server_(std::move(server)) {}
  RowSink& row_sink() override { return server_->row_sink(); }
  void session_started(const std::filesystem::path& dir, const Config& config) override {
    if (!announced_) {
      std::cerr << fmt::format("live view: {} (stop token {})\n", server_->url(), server_->token());
      announced_ = true;
    }
    server_->session_started(dir, config);
  }
  void session_finished() override { server_->session_finished(); }
  nlohmann::json counters_json() const override { return server_->counters_json(); }
  void trials_planned(const nlohmann::json& trials) override { server_->trials_planned(trials); }
  void trial_running(int index, double t_s) noexcept override {
    server_->trial_running(index, t_s);
  }

 private:
  std::unique_ptr<LiveServer> server_;
  bool announced_ = false;
};

}  // namespace

void LiveOption::add_to(CLI::App& app) {
  option_ = app.add_option("--live", spec_,
                           "Serve the live view at [ADDR:]PORT (default "
                           "127.0.0.1:8765; beyond loopback only with ADDR given)")
                ->expected(0, 1);
}

std::unique_ptr<SessionWatcher> LiveOption::start() const {
  if (option_ == nullptr || option_->count() == 0) return nullptr;
  LiveOptions options;
  options.endpoint = parse_live_endpoint(spec_);
  return std::make_unique<AnnouncedLiveView>(
      std::make_unique<LiveServer>(options, operator_signals()));
}

}  // namespace axisbench::bench::cli
