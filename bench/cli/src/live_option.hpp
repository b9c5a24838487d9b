#pragma once
// --live [ADDR:]PORT of the commands that run a session (simulate, run, tune, identify): the
// live view (bench/live/) as the session's watcher.

#include <memory>
#include <string>

#include <CLI/CLI.hpp>

#include "axisbench/procedures/session_runner.hpp"

namespace axisbench::bench::cli {

class LiveOption {
 public:
  /// Adds --live to `app`.
  void add_to(CLI::App& app);
  /// The live view when --live was given, else null. The server listens before anything else
  /// is set up, so a bad address or a port in use is refused (exit 2) before the session
  /// starts; its console line (address and stop token) waits for the session folder, so that
  /// a command refused before prints its error alone.
  std::unique_ptr<SessionWatcher> start() const;

 private:
  std::string spec_;
  CLI::Option* option_ = nullptr;
};

}  // namespace axisbench::bench::cli
