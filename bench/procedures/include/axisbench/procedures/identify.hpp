#pragma once
// `axisbench identify`: with the loop closed on the current gains, a small excitation (multisine
// or PRBS) is added to the command and recorded like any session (every limit and monitor
// active); then the rig's model is estimated from the recorded command, gyro and angle
// (control::identify_rig), and written as a config snippet, a report with figures, and
// proposed eigenvalue sets for `tune`.
// (The excitation itself: session/excitation.hpp.)

#include <atomic>
#include <string>
#include <vector>

#include "axisbench/config/config.hpp"
#include "axisbench/procedures/session_runner.hpp"
#include "axisbench/session/excitation.hpp"

namespace axisbench::bench {

/// Refuses (std::invalid_argument with the reason) an excitation that would exceed the command
/// limit or the Nyquist frequency of control.step_s, or, simulated on the configured rig with the
/// current gains, the tilt, tracking or command limits. Returns the predicted peak angle deviation.
double check_excitation(const Config& config, const Excitation& excitation);

/// Runs the identification session on the rig of `options` and writes the results into the
/// session folder. Returns the session's result.
ProcedureResult run_identify(const RunOptions& options, const std::string& excitation_spec,
                             const OperatorSignals& signals);

}  // namespace axisbench::bench
