#pragma once
// What a procedure (run, calibrate, simulate, tune, identify) hands back to the command line:
// the session folder it wrote, how it ended and why. The command line alone turns this into
// an exit status (cli.hpp); procedures know nothing of exit codes.

#include <filesystem>
#include <string>
#include <string_view>

#include "axisbench/session/bench_session.hpp"

namespace axisbench::bench {

struct ProcedureResult {
  std::filesystem::path folder;  ///< the session folder; empty when none was made
  /// completed; aborted (a monitor, the operator's second stop, or files not finalised);
  /// refused (a pre-arm check or a pre-check refused everything: nothing spun).
  SessionOutcome outcome = SessionOutcome::kRefused;
  std::string reason;  ///< why it did not complete; empty when it did
};

/// Where a procedure's words for the operator go: procedures never print, the command line
/// decides how this is shown (bench/cli: stdout and stderr). Called on the procedure's thread,
/// never from the control loop. `text` is shown as given (whole lines, '\n' included).
class ProcedureOutput {
 public:
  virtual ~ProcedureOutput() = default;
  /// Progress and results (the console's stdout).
  virtual void say(std::string_view text) = 0;
  /// A warning, a refusal or a failure the operator must see (the console's stderr).
  virtual void warn(std::string_view text) = 0;
};

/// Says nothing (the output when a caller gives none: tests, tools).
class SilentOutput final : public ProcedureOutput {
 public:
  void say(std::string_view /*text*/) override {}
  void warn(std::string_view /*text*/) override {}
};

/// `output`, or a SilentOutput when it is null.
inline ProcedureOutput& output_or_silent(ProcedureOutput* output) {
  static SilentOutput silent;  // stateless: nothing is kept between calls
  return output != nullptr ? *output : silent;
}

}  // namespace axisbench::bench
