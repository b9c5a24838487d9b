#pragma once
// What the commands that run a session (simulate, run, calibrate, tune, identify) share: their
// RunOptions from the common options, the warnings before the session, the report after it.

#include <string>

#include "axisbench/config/config.hpp"
#include "axisbench/procedures/procedure_result.hpp"
#include "axisbench/procedures/session_runner.hpp"
#include "options.hpp"

namespace axisbench::bench::cli {

/// `rig` (a command's rig options) with the config of `common` loaded (load_config), its
/// session folder options, `watcher` (the live view, or null) and the console as the output.
RunOptions session_options(const RunOptions& rig, const CommonOptions& common,
                           SessionWatcher* watcher);

/// The help of --profile (simulate, run): the default and the forms of a profile.
std::string profile_help();

/// Whether `config` runs its controller's default design: the gains and the model they are built
/// on as shipped (for ADRC-EMC the paper's Table 1), whatever else the config changes.
bool default_design(const Config& config);

/// run and simulate start a design below the minimum margins (validate() refuses it instead
/// when design.enforce_margins is true). The shipped default design (Table 1) is below them
/// and stays the default (docs/design.md, "The default gains"): a line in session.log says so,
/// the console does not, every time. A design the config changed warns on the console too,
/// unless `quiet`. Called after install_signal_handlers(): a closed console then costs the
/// write, not the process (SIGPIPE).
void warn_below_margins(Config& config, bool quiet);

/// What the virtual clock does without: session.wake_ahead_s (the real-time loop's spin before
/// each period) is ignored, and a live view (`live`) can see a session only as long as it
/// lasts, which on the virtual clock is as long as the CPU takes. Said on stderr at the start.
void note_virtual_clock(const Config& config, bool live);

/// The report after a session: a failure is said, and never hides the session's own exit
/// status (an abort stays 3); after a completed session it is an internal error. Returns the
/// exit status.
int report_after_session(const ProcedureResult& session);

}  // namespace axisbench::bench::cli
