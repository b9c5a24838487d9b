#pragma once
// `axisbench identify`: with the loop closed on the current gains, a small excitation (multisine
// or PRBS) is added to the command and recorded like any session (every limit and monitor
// active); then the rig's model is estimated from the recorded command, gyro and angle
// (control::identify_rig), and written as a config snippet, a report with figures, and
// proposed eigenvalue sets for `tune`.
//   excitation specs:  multisine:amp=A,f0=F0,f1=F1[,n=N]   (N log-spaced sines, Schroeder phases,
//                                                          peak A N m)
//                      prbs:amp=A,band=F                    (+-A N m, switching every 1/(2F) s)

#include <atomic>
#include <string>
#include <vector>

#include "axisbench/bench/config.hpp"
#include "axisbench/bench/session_runner.hpp"

namespace axisbench::bench {

class Excitation {
 public:
  /// Throws std::invalid_argument naming the spec and the accepted forms.
  static Excitation parse(const std::string& spec);
  static const char* forms();
  /// Torque at time t since the excitation started, N m. Pure; no allocation.
  double at(double t_s) const;
  double peak_nm() const { return amplitude_; }
  /// The highest frequency it holds, Hz (multisine: f1; prbs: the band).
  double max_frequency_hz() const;
  const std::string& spec() const { return spec_; }

 private:
  std::string spec_;
  bool prbs_ = false;
  double amplitude_ = 0.0;
  double scale_ = 1.0;               // multisine: makes the peak equal the amplitude
  std::vector<double> frequencies_;  // multisine
  std::vector<double> phases_;
  double chip_s_ = 0.1;  // prbs
  std::vector<signed char> sequence_;
};

/// Refuses (std::invalid_argument with the reason) an excitation that would exceed the command
/// limit or the Nyquist frequency of control.step_s, or, simulated on the configured rig with the
/// current gains, the tilt, tracking or command limits. Returns the predicted peak angle deviation.
double check_excitation(const Config& config, const Excitation& excitation);

/// Runs the identification session on the rig of `options` and writes the results into the
/// session folder. Returns the exit status.
int run_identify(const RunOptions& options, const std::string& excitation_spec,
                 const OperatorSignals& signals);

}  // namespace axisbench::bench
