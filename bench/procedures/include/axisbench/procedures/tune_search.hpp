#pragma once
// `axisbench tune --search`: a model-based gain search in simulation, in-process and parallel
// over the cores. Each candidate is a set of gains (ADRC-EMC: guidance, feedback and predictor
// eigenvalues as bandwidths; pid: the four cascade gains; ladrc: its two bandwidths), searched
// in log-space by control::GainOptimizer (seeded Latin hypercube, then a (mu + lambda)
// evolution strategy; control/gain_search.hpp says why). A candidate is scored on the rig of
// the config (or an identified one laid over it) with the session engine of `simulate`
// (simulate_in_memory: emulator, DroneCAN, monitors, gyro noise, ESC quantisation):
//
//   torque run   hold at 0, a 0.2 N m torque step 3 s after the loop closes, 5 s after it:
//                IAE and peak of the true error after the step, the command's standard
//                deviation over the quiet hold before it (from closure + 1 s), and whether the
//                last 2 s are still (true-error std < 2 mrad, no saturation)
//   step run     a 0.05 rad target step 2 s after the loop closes, 5 s after it: overshoot (%) and
//   the
//                5 % settling time of the true angle
//   robustness   both runs again on the rig with its inertia and its actuator pole x0.7, x1.3
//                (the controller's model unchanged)
//
// Constraints (a candidate that breaks one is infeasible, never ranked): the design's
// stability margins at least design.min_gain_margin / design.min_phase_margin_deg (the
// margins of `axisbench design`; checked first, no simulation below them); ADRC-EMC's
// reference command peak on tune's manoeuvre within tune's torque margin; on the nominal rig
// the session completes and is still, overshoot <= SearchCost::max_overshoot_pct, settled; on
// every robustness rig the session completes and is still. Cost (lower is better):
//
//   J = IAE / iae_scale + peak / peak_scale + command std / noise_scale
//       + robustness_weight * max over the four rigs of (IAE / iae_scale + peak / peak_scale)
//
// Deterministic for a seed: the optimiser sees the scores in the order it asked for them,
// whatever the number of workers (each worker runs its own simulations, nothing is shared).
// Output: a folder with search.json (every candidate, its overrides and figures, ranked) and
// tune-plan.toml, the best feasible candidates as a plan that `axisbench tune --plan` takes as
// it is (each is run through tune's own pre-check first; one it refuses is left out and said).
// With `front` (--front), the front of peak against quiet std as well (search_front.hpp).
// The plan's manoeuvre is tune's default square wave 0 -> 0.1 rad with a 0.03 rad error limit
// for ADRC-EMC; for the cascade and the LADRC, whose tracking error is the raw step, 0 -> 0.05
// rad with a 0.08 rad limit (under the session's 0.1 rad tracking-error monitor).

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "axisbench/config/config.hpp"
#include "axisbench/control/controller_kind.hpp"
#include "axisbench/control/loop_margins.hpp"
#include "axisbench/procedures/procedure_result.hpp"

namespace axisbench::bench {

/// The cost's weights and the constraints' limits (written into the plan's [search]).
struct SearchCost {
  double iae_scale = 0.01;    ///< rad s
  double peak_scale = 0.01;   ///< rad
  double noise_scale = 0.01;  ///< N m
  double robustness_weight = 0.5;
  double max_overshoot_pct = 10.0;
  double torque_step_nm = 0.2;
  /// Half the default tracking-error limit (0.1 rad): the cascade and the LADRC see the whole
  /// step as tracking error at once (ADRC-EMC's is against its smoothed reference), and a step
  /// at the limit would trip the monitor whatever the gains.
  double target_step_rad = 0.05;
  double robustness_factor = 0.3;  ///< inertia and actuator pole x (1 -+ this)
  double still_std_rad = 0.002;    ///< the last 2 s of the torque run: true-error std below
  /// Session time at which the loop closes (pre-arm checks, calibration, spool-up): the runs'
  /// events are placed after it. <= 0: found by a simulated session of the candidate's config.
  double closure_s = 0.0;
};

/// The session time of the first closed-loop step of a simulated session with `config`.
double loop_closure_s(const Config& config);

/// One searched gain: a config key (or one loop's eigenvalues) on a log scale.
struct SearchDimension {
  std::string name;  ///< "feedback_bandwidth", "pid.rate_p", ...
  double lo = 0.0, hi = 0.0;
};

/// The dimensions searched for `controller` on `base`: for
/// ADRC-EMC with control.predictor_design "kalman" the predictor's two Kalman bandwidths take the
/// place of its eigenvalue bandwidth and spread.
std::vector<SearchDimension> search_dimensions(control::ControllerKind controller,
                                               const Config& base);

/// The config overrides (key=value, as `--set` and a plan's [candidate.set] take them) that
/// give the gains at `point` (in [0, 1]^d over search_dimensions(controller, base)) on `base`, and
/// the point that `base`'s own gains map to (clamped into the cube).
std::vector<std::string> search_overrides(control::ControllerKind controller, const Config& base,
                                          const std::vector<double>& point);
std::vector<double> search_point_of(control::ControllerKind controller, const Config& base);

/// The figures of one rig.
struct SearchFigures {
  std::string rig;                         ///< "nominal", "inertia x0.7", ...
  bool completed = false;                  ///< both sessions completed (no monitor abort)
  bool still = false;                      ///< torque run: the last 2 s are still and unsaturated
  double iae_rad_s = 0.0, peak_rad = 0.0;  ///< after the torque step, true error
  double quiet_u_std_nm = 0.0;             ///< command std at the quiet hold
  double overshoot_pct = 0.0;              ///< target step
  double settling_s = -1.0;                ///< 5 % settling after the target step; < 0: not
};

struct SearchEvaluation {
  std::vector<double> point;
  std::vector<std::string> overrides;
  bool feasible = false;
  double cost = 0.0;
  double violation = 0.0;
  std::string reason;  ///< why infeasible
  control::LoopMargins margins;
  std::vector<SearchFigures> figures;  ///< nominal first, then the robustness rigs
  int generation = 0;
};

/// Scores one candidate config on `cost`'s runs (pure: no files, no output; thread-safe).
SearchEvaluation evaluate_search_candidate(const Config& candidate, const SearchCost& cost,
                                           bool robustness = true);

struct SearchRequest {
  Config config;  ///< base config (the rig and the model), validated
  std::optional<control::ControllerKind> controller;  ///< nullopt: config.control.controller
  std::string rig_file;     ///< the identified rig laid over config ("" none), for the record
  int budget = 200;         ///< candidates in all
  int jobs = 1;             ///< worker threads
  std::uint64_t seed = 1;   ///< the optimiser's seed (the simulations use config.seed)
  int plan_candidates = 5;  ///< the best feasible candidates written into the plan
  bool robustness = true;   ///< false: the nominal rig only (faster; tests)
  bool front = false;       ///< also the front of peak and quiet std (search_front.hpp)
  bool figures = true;      ///< with front: front.png through python3
  SearchCost cost;
  std::string out_dir, label;  ///< as every session folder (logs/<stamp>-search)
  bool force = false;
  ProcedureOutput* output = nullptr;  ///< progress: candidates/s, best so far
};

struct SearchResult {
  ProcedureResult procedure;  ///< folder; completed when a plan was written, else refused
  std::vector<SearchEvaluation> evaluations;  ///< in the order evaluated
  std::vector<std::size_t> ranking;           ///< feasible evaluations, best first
  std::filesystem::path plan_file;            ///< "" when nothing was feasible
  std::vector<std::string> planned;           ///< candidate names in the plan
  std::vector<std::size_t> front;             ///< with front: the front's evaluations, by peak
  std::filesystem::path front_plan_file;      ///< with front: "" when no front point is planned
};

/// Runs the search and writes the folder. Throws ConfigError / std::invalid_argument for bad
/// input before anything is simulated.
SearchResult run_search(const SearchRequest& request);

/// What a plan holds: its first line says what (after "axisbench tune --search: "; "": the best
/// feasible candidates), its file's name is shown in the line that runs it, its candidates are
/// named "<name_prefix>-<rank>".
struct SearchPlanKind {
  std::string heading;
  std::string file = "tune-plan.toml";
  std::string name_prefix = "search";
};

/// The plan text for `evaluations` (in the order given, as ranked); `names` gets the
/// candidates' names.
std::string search_plan_text(const SearchRequest& request, control::ControllerKind controller,
                             const std::vector<const SearchEvaluation*>& ranked, int evaluated,
                             int feasible, std::vector<std::string>* names = nullptr,
                             const SearchPlanKind& kind = {});

/// Writes `text` as `folder`/`file` once `parse_tune_plan` reads it (throws what it throws, or
/// std::runtime_error when the file cannot be written); returns the path.
std::filesystem::path write_search_plan(const std::filesystem::path& folder,
                                        const std::string& file, const std::string& text);

/// The evaluations of `order` (indices into `result.evaluations`) that tune's pre-check accepts
/// (what `tune --plan` does before anything spins), in that order, at most `limit`; each one it
/// refuses is appended to `refused` as {"evaluation": index, "reason": why}.
std::vector<const SearchEvaluation*> accepted_by_tune(const SearchRequest& request,
                                                      control::ControllerKind controller,
                                                      const SearchResult& result,
                                                      const std::vector<std::size_t>& order,
                                                      std::size_t limit, int feasible,
                                                      nlohmann::json& refused);

/// search.json's object for one evaluation.
nlohmann::json search_evaluation_json(const SearchEvaluation& evaluation);

}  // namespace axisbench::bench
