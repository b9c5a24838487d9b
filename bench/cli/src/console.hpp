#pragma once
// The operator's console: the procedures' words on stdout and stderr, notes, and the signals by
// which the operator's terminal asks a command to stop.

#include <string>
#include <string_view>
#include <vector>

#include "axisbench/procedures/procedure_result.hpp"
#include "axisbench/session/operator_signals.hpp"

namespace axisbench::bench::cli {

/// The procedures' words at the console: progress and results on stdout, warnings on stderr.
ProcedureOutput& console_output();

/// Each of `notes` on a line of its own on stderr, after `prefix`.
void print_notes(const std::vector<std::string>& notes, std::string_view prefix = {});

/// The operator's stop requests, where the signal handlers put them.
OperatorSignals& operator_signals();

/// For the commands that run a session: every way the operator's terminal can go away or ask
/// to stop (Ctrl-C, kill, a dropped SSH session, SIGQUIT) spools the motors down and finalises
/// the files, never the default action that ends the process with the last command on the bus.
/// A SIGPIPE of our own write to a closed console is no stop request: the console stops
/// printing, the session carries on under its monitors.
void install_signal_handlers();

}  // namespace axisbench::bench::cli
