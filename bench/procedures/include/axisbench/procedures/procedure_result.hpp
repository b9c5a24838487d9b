#pragma once
// What a procedure (run, calibrate, simulate, tune, identify) hands back to the command line:
// the session folder it wrote, how it ended and why. The command line alone turns this into
// an exit status (cli.hpp); procedures know nothing of exit codes.

#include <filesystem>
#include <string>

#include "axisbench/session/bench_session.hpp"

namespace axisbench::bench {

struct ProcedureResult {
  std::filesystem::path folder;  ///< the session folder; empty when none was made
  /// completed; aborted (a monitor, the operator's second stop, or files not finalised);
  /// refused (a pre-arm check or a pre-check refused everything: nothing spun).
  SessionOutcome outcome = SessionOutcome::refused;
  std::string reason;  ///< why it did not complete; empty when it did
};

}  // namespace axisbench::bench
