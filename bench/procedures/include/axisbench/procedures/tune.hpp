#pragma once
// `axisbench tune --plan FILE`: a tuning session is a list of candidates tried one after another
// with the same manoeuvre. Before anything spins every candidate is checked (gain design with
// eigenvalues strictly inside the unit circle, stability margins at least the base config's
// design.min_gain_margin and design.min_phase_margin_deg, the reference command's peak against the
// torque limit with the plan's margin, and a simulation of the manoeuvre on the emulator with the
// configured rig whose predicted error and command stay inside the plan's limits); refused
// candidates are listed with the reason and never run. The accepted ones then run in one armed
// session, each trial between holds where the gains change bumplessly; a trial that breaches
// the error limit is cut short, the loop returns to the last good gains and holds, and the
// session goes on (or stops, as the plan says). Each trial is written as its own session folder
// whose session.json records the config that ran (the base, with the candidate's controller
// keys). tune.md names each error for what it is: `err_est` (reference minus estimate: the
// pre-check's prediction and the trial's cut), `err_true` (reference minus the emulator's true
// angle: the ranking, where the plant is emulated).
//
// Plan (TOML):
//   [manoeuvre]  profile = "square:low=0,high=0.1,period=4"   duration_s = 8.0
//                hold_s = 2.0   (hold between trials; gains change here)
//   [limits]     torque_margin = 0.8   (reference command peak <= margin x control.torque_limit_nm)
//                max_error_rad = 0.03  (estimated tracking error: predicted, and the trial's cut)
//                max_command_nm = 1.5  (predicted peak command; default control.torque_limit_nm)
//                on_breach = "continue" | "stop"
//   [[candidate]] name = "fast"
//                controller = "adrc-emc" | "pid" | "ladrc"           (optional)
//                predictor_gamma = [..4], feedback_gamma = [..3], guidance_gamma = [..3] (optional)
//                [candidate.set] "pid.rate_p" = 0.3 ...  (optional) its controller's keys only:
//                control.* but control.step_s and control.torque_limit_nm, pid.*, ladrc.*; the
//                trials run in one session on the base config, so any other key (safety.*,
//                can.*, emulator.*, design.*, ...) is refused when the plan is read, naming it
//                and the keys a candidate may set
//   [search]     (optional) how `tune --search` made the plan: its cost, constraints, budget;
//                kept in tune.json as written, not acted on (tune_search.hpp)

#include <atomic>
#include <filesystem>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "axisbench/config/config.hpp"
#include "axisbench/config/design_check.hpp"
#include "axisbench/procedures/session_runner.hpp"
#include "axisbench/session/bench_session.hpp"

namespace axisbench::bench {

struct TuneCandidate {
  std::string name;
  std::vector<std::string> overrides;  ///< key=value, applied over the base config
};

struct TunePlan {
  std::string profile_spec = "square:low=0,high=0.1,period=4";
  double trial_s = 8.0;
  double hold_s = 2.0;
  double torque_margin = 0.8;
  double max_error_rad = 0.03;
  double max_command_nm = -1.0;  ///< < 0: the config's torque limit
  bool stop_on_breach = false;
  std::vector<TuneCandidate> candidates;
  std::vector<std::pair<std::string, std::string>> search;  ///< [search] key, TOML value text
};

/// Parses a plan; throws ConfigError naming the plan key (or candidate) and what is allowed.
TunePlan parse_tune_plan(const std::string& text, const std::string& source_name);
TunePlan load_tune_plan(const std::string& path);

/// The pre-check of one candidate.
struct CandidateCheck {
  std::string name;
  bool accepted = false;
  std::string reason;          ///< why refused
  Config config;               ///< base + overrides
  double u_ref_peak_nm = 0.0;  ///< reference command's peak over the manoeuvre (ADRC-EMC)
  double predicted_err_est_max_rad = 0.0;
  double predicted_err_true_max_rad = 0.0;
  double predicted_u_peak_nm = 0.0;
  double predicted_sat_fraction = 0.0;
  /// Stability margins on the design model (config/design_check.hpp), computed once the gains
  /// design; a candidate below the base config's design.min_* is refused naming the margin.
  control::LoopMargins margins;
};

/// ADRC-EMC's reference command peak over the plan's manoeuvre (its guidance, open loop on the
/// target), N m; 0 for another controller. The pre-check refuses a candidate above
/// plan.torque_margin x control.torque_limit_nm.
double reference_command_peak_nm(const Config& config, const TunePlan& plan);

/// Checks every candidate of `plan` against `base` (nothing runs on the rig).
std::vector<CandidateCheck> check_candidates(const TunePlan& plan, const Config& base);

/// Runs `axisbench tune`: checks, then the trials on the rig given by `options` (its
/// profile and duration are replaced by the plan's). Returns the session's result; writes the
/// session folder with trial-N-NAME/ sub-folders, tune.json, tune.md and best.toml.
ProcedureResult run_tune(const TunePlan& plan, const RunOptions& options,
                         const OperatorSignals& signals);

}  // namespace axisbench::bench
