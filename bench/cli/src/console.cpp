#include "console.hpp"

#include <unistd.h>

#include <csignal>
#include <iostream>

namespace axisbench::bench::cli {
namespace {

// The one process-wide place signals land: a handler cannot take an argument.
OperatorSignals g_operator_signals;

extern "C" void on_operator_signal(int signo, siginfo_t* info, void*) {
  // A write of our own to a closed pipe raises SIGPIPE with our own pid (Linux sends it as
  // SI_USER from the writer): that is a lost console, not a stop request. The write then fails
  // with EPIPE and the console stops printing; the session carries on under its monitors.
  // A SIGPIPE sent by another process (kill -PIPE) is a stop request like SIGTERM.
  if (signo == SIGPIPE && info != nullptr && info->si_pid == ::getpid()) return;
  g_operator_signals.request_stop(signo);
}

class ConsoleOutput final : public ProcedureOutput {
 public:
  void say(std::string_view text) override { std::cout << text << std::flush; }
  void warn(std::string_view text) override { std::cerr << text; }
};

}  // namespace

ProcedureOutput& console_output() {
  static ConsoleOutput console;  // stateless
  return console;
}

void print_notes(const std::vector<std::string>& notes, std::string_view prefix) {
  for (const auto& n : notes) std::cerr << prefix << n << '\n';
}

OperatorSignals& operator_signals() { return g_operator_signals; }

void install_signal_handlers() {
  struct sigaction action {};
  action.sa_sigaction = on_operator_signal;
  action.sa_flags = SA_SIGINFO;
  sigemptyset(&action.sa_mask);
  for (const int signo : {SIGINT, SIGTERM, SIGHUP, SIGQUIT, SIGPIPE})
    sigaction(signo, &action, nullptr);
}

}  // namespace axisbench::bench::cli
