#include "axisbench/procedures/tune_search.hpp"

#include <algorithm>
#include <array>
#include <atomic>
#include <chrono>
#include <cmath>
#include <exception>
#include <fstream>
#include <mutex>
#include <set>
#include <stdexcept>
#include <thread>

#include <fmt/format.h>

#include "axisbench/config/design_check.hpp"
#include "axisbench/control/gain_design.hpp"
#include "axisbench/control/gain_search.hpp"
#include "axisbench/procedures/design.hpp"
#include "axisbench/procedures/search_front.hpp"
#include "axisbench/procedures/simulation.hpp"
#include "axisbench/procedures/tune.hpp"
#include "axisbench/record/session_files.hpp"
#include "axisbench/session/session_checks.hpp"

namespace axisbench::bench {
namespace {

double from_cube(const SearchDimension& d, double x) {
  return d.lo * std::pow(d.hi / d.lo, std::clamp(x, 0.0, 1.0));
}
double to_cube(const SearchDimension& d, double v) {
  if (!(v > 0.0)) return 0.0;
  return std::clamp(std::log(v / d.lo) / std::log(d.hi / d.lo), 0.0, 1.0);
}

template <std::size_t N>
std::string gamma_list(double base_rad_s, double spread, double step_s) {
  std::string s = "[";
  for (std::size_t i = 0; i < N; ++i) {
    const double w =
        base_rad_s * std::pow(spread, N > 1 ? static_cast<double>(i) / (N - 1.0) : 0.0);
    s += fmt::format("{}{:.6g}", i == 0 ? "" : ", ", control::gamma_from_bandwidth(w, step_s));
  }
  return s + "]";
}

// The (base, spread) of a set of bandwidths: the smallest and the ratio of largest to smallest.
template <std::size_t N>
std::pair<double, double> base_and_spread(const std::array<double, N>& w) {
  const auto [lo, hi] = std::minmax_element(w.begin(), w.end());
  return {*lo, *lo > 0.0 ? *hi / *lo : 1.0};
}

// The model keys a candidate carries into the plan, so that `tune --plan` builds the gains on
// the model they were searched on (an identified rig's) whatever its base config says.
std::vector<std::string> model_overrides(control::ControllerKind controller, const Config& base) {
  std::vector<std::string> o{
      fmt::format("control.controller=\"{}\"", control::to_string(controller)),
      fmt::format("control.inertia={:.6g}", base.control.inertia),
      fmt::format("control.actuator_pole={:.6g}", base.control.actuator_pole)};
  if (controller == control::ControllerKind::kAdrcEmc) {
    o.push_back(fmt::format("control.internal_model=\"{}\"",
                            control::to_string(base.control.internal_model)));
    o.push_back(fmt::format("control.predictor_design=\"{}\"",
                            control::to_string(base.control.predictor_design)));
  }
  if (controller == control::ControllerKind::kLinearAdrc)  // its actuator model is part of the
                                                           // design the gains were found for
    o.push_back(fmt::format("ladrc.actuator_speedup={:.6g}", base.ladrc.actuator_speedup));
  return o;
}

struct Row {
  double t, e, u;
  bool sat;
};

class CollectingSink final : public RowSink {
 public:
  void on_row(const SessionRow& row) override {
    if (row.state == SessionState::kClosedLoop)
      rows.push_back({row.t_s, row.target_rad - row.true_angle_rad, row.u_cmd_nm, row.u_sat});
  }
  std::vector<Row> rows;
};

double stddev(const std::vector<double>& v) {
  if (v.size() < 2) return 0.0;
  double mean = 0.0;
  for (const double x : v) mean += x;
  mean /= static_cast<double>(v.size());
  double s = 0.0;
  for (const double x : v) s += (x - mean) * (x - mean);
  return std::sqrt(s / static_cast<double>(v.size()));
}

// The closed-loop rows of a simulated session of `config` and whether it completed.
struct RunRows {
  bool completed = false;
  std::vector<Row> rows;
};

RunRows simulate_rows(const Config& config, std::string profile_spec, double duration_s,
                      std::vector<std::string> faults = {}) {
  SimulationRequest r;
  r.config = config;
  r.profile_spec = std::move(profile_spec);
  r.duration_s = duration_s;
  r.faults = std::move(faults);
  CollectingSink sink;
  const auto summary = simulate_in_memory(r, sink);
  return {summary.outcome == SessionOutcome::kCompleted, std::move(sink.rows)};
}

// The torque step at hold: IAE and peak after it, the quiet command std before it and whether
// the tail is still, into `f`; returns whether the session completed.
bool run_torque_step(const Config& c, const SearchCost& cost, SearchFigures& f) {
  const double t0 = cost.closure_s;
  const double event = t0 + 3.0;
  const double duration = event + 5.0;
  const RunRows run =
      simulate_rows(c, "hold:value=0", duration,
                    {fmt::format("torque-step:{:g}@{:g}", cost.torque_step_nm, event)});
  std::vector<double> quiet, tail;
  bool tail_saturated = false;
  for (const auto& row : run.rows) {
    if (row.t >= event - 1e-9) {
      f.iae_rad_s += std::abs(row.e) * c.control.step_s;
      f.peak_rad = std::max(f.peak_rad, std::abs(row.e));
    } else if (row.t >= t0 + 1.0) {
      quiet.push_back(row.u);
    }
    if (row.t >= duration - 2.0) {
      tail.push_back(row.e);
      tail_saturated = tail_saturated || row.sat;
    }
  }
  f.quiet_u_std_nm = stddev(quiet);
  f.still = !tail.empty() && stddev(tail) < cost.still_std_rad && !tail_saturated && run.completed;
  return run.completed;
}

// The target step: overshoot and 5 % settling time into `f`; returns whether the session
// completed.
bool run_target_step(const Config& c, const SearchCost& cost, SearchFigures& f) {
  const double at = cost.closure_s + 2.0;
  const RunRows run =
      simulate_rows(c, fmt::format("step:amp={:g},at={:g}", cost.target_step_rad, at), at + 5.0);
  const auto& rows = run.rows;
  double over = 0.0;
  std::size_t first = rows.size(), last_out = rows.size();
  for (std::size_t i = 0; i < rows.size(); ++i) {
    const auto& row = rows[i];
    if (row.t < at - 1e-9) continue;
    if (first == rows.size()) first = i;
    over = std::max(over, -row.e);  // the true angle beyond the target
    if (std::abs(row.e) > 0.05 * cost.target_step_rad) last_out = i;
  }
  f.overshoot_pct = 100.0 * over / cost.target_step_rad;
  if (first < rows.size()) {
    if (last_out == rows.size()) {
      f.settling_s = 0.0;
    } else if (last_out + 1 < rows.size()) {
      f.settling_s = rows[last_out + 1].t - at;
    }
  }
  return run.completed;
}

SearchFigures run_rig(const Config& c, const SearchCost& cost, std::string name) {
  SearchFigures f;
  f.rig = std::move(name);
  const bool held = run_torque_step(c, cost, f);
  const bool stepped = run_target_step(c, cost, f);
  f.completed = held && stepped;
  return f;
}

// The manoeuvre and limits of the plan a search writes (tune_search.hpp says why they differ).
TunePlan search_manoeuvre(control::ControllerKind controller) {
  TunePlan plan;
  if (controller != control::ControllerKind::kAdrcEmc) {
    plan.profile_spec = "square:low=0,high=0.05,period=4";
    plan.max_error_rad = 0.08;
  }
  return plan;
}

SearchEvaluation infeasible(SearchEvaluation e, double violation, std::string reason) {
  e.feasible = false;
  e.violation = violation;
  e.reason = std::move(reason);
  return e;
}

bool kalman_predictor(control::ControllerKind controller, const Config& base) {
  return controller == control::ControllerKind::kAdrcEmc &&
         base.control.predictor_design == control::PredictorDesign::kKalman;
}

}  // namespace

std::vector<SearchDimension> search_dimensions(control::ControllerKind controller,
                                               const Config& base) {
  if (kalman_predictor(controller, base)) {
    // The tracking loops as below; the predictor from the disturbances it is designed for.
    return {{"guidance_bandwidth", 2.0, 30.0},
            {"feedback_bandwidth", 2.0, 50.0},
            {"feedback_spread", 1.0, 4.0},
            {"control.kalman_step_bandwidth", 0.5, 200.0},
            {"control.kalman_ramp_bandwidth", 0.5, 100.0},
            {"control.rejection_lead", 0.05, 1.0},
            {"control.command_filter_hz", 1.0, 24.0}};
  }
  if (controller == control::ControllerKind::kAdrcEmc) {
    // Bandwidths (rad/s) of the three loops; a spread is the ratio of a loop's fastest
    // eigenvalue to its slowest, the others geometric in between (Table 1's predictor spreads
    // 2.15, its tracking loops 1). The guidance shapes the reference only: one bandwidth.
    // The ranges hold Table 1 well inside; beyond them the guidance's reference command on
    // tune's manoeuvre passes the torque margin, and the loops go unstable (measured).
    return {{"guidance_bandwidth", 2.0, 30.0},
            {"feedback_bandwidth", 2.0, 50.0},
            {"feedback_spread", 1.0, 4.0},
            {"predictor_bandwidth", 4.0, 80.0},
            {"predictor_spread", 1.0, 4.0}};
  }
  if (controller == control::ControllerKind::kCascadePid) {
    return {{"pid.angle_p", 0.5, 50.0},
            {"pid.rate_p", 0.02, 5.0},
            {"pid.rate_i", 0.01, 30.0},
            {"pid.rate_d", 1e-4, 0.2}};
  }
  return {{"ladrc.controller_bandwidth", 0.5, 60.0}, {"ladrc.observer_bandwidth", 2.0, 400.0}};
}

std::vector<std::string> search_overrides(control::ControllerKind controller, const Config& base,
                                          const std::vector<double>& point) {
  const auto dims = search_dimensions(controller, base);
  if (point.size() != dims.size())
    throw std::invalid_argument("tune --search: a point of the wrong size");
  std::vector<std::string> o = model_overrides(controller, base);
  if (controller == control::ControllerKind::kAdrcEmc) {
    const double t = base.control.step_s;
    const double wg = from_cube(dims[0], point[0]);
    o.push_back("control.guidance_gamma=" + gamma_list<3>(wg, 1.0, t));
    o.push_back("control.feedback_gamma=" +
                gamma_list<3>(from_cube(dims[1], point[1]), from_cube(dims[2], point[2]), t));
    if (kalman_predictor(controller, base)) {
      for (std::size_t i = 3; i < dims.size(); ++i)
        o.push_back(fmt::format("{}={:.6g}", dims[i].name, from_cube(dims[i], point[i])));
    } else {
      o.push_back("control.predictor_gamma=" +
                  gamma_list<4>(from_cube(dims[3], point[3]), from_cube(dims[4], point[4]), t));
    }
    return o;
  }
  for (std::size_t i = 0; i < dims.size(); ++i)
    o.push_back(fmt::format("{}={:.6g}", dims[i].name, from_cube(dims[i], point[i])));
  return o;
}

std::vector<double> search_point_of(control::ControllerKind controller, const Config& base) {
  const auto dims = search_dimensions(controller, base);
  std::vector<double> values;
  if (controller == control::ControllerKind::kAdrcEmc) {
    const double t = base.control.step_s;
    const auto g = base.control.guidance.bandwidths(t);
    values.push_back(std::cbrt(g[0] * g[1] * g[2]));
    const auto [wf, sf] = base_and_spread(base.control.feedback.bandwidths(t));
    values.insert(values.end(), {wf, sf});
    if (kalman_predictor(controller, base)) {
      values.insert(values.end(),
                    {base.control.kalman_step_bandwidth, base.control.kalman_ramp_bandwidth,
                     base.control.rejection_lead, base.control.command_filter_hz});
    } else {
      const auto [wp, sp] = base_and_spread(base.control.predictor.bandwidths(t));
      values.insert(values.end(), {wp, sp});
    }
  } else if (controller == control::ControllerKind::kCascadePid) {
    values = {base.pid.angle_p, base.pid.rate_p, base.pid.rate_i, base.pid.rate_d};
  } else {
    values = {base.ladrc.controller_bandwidth, base.ladrc.observer_bandwidth};
  }
  std::vector<double> p;
  for (std::size_t i = 0; i < dims.size(); ++i) p.push_back(to_cube(dims[i], values[i]));
  return p;
}

double loop_closure_s(const Config& config) {
  SimulationRequest r;
  r.config = config;
  r.duration_s = engage_time_s(config) + 8.0;
  CollectingSink sink;
  const auto summary = simulate_in_memory(r, sink);
  if (sink.rows.empty()) {
    throw std::runtime_error("tune --search: the loop never closed in a simulated session (" +
                             summary.reason + ")");
  }
  return sink.rows.front().t;
}

namespace {

// Violations grade how far out a candidate is, so that the search heads for feasibility: below
// the margins from 10 up, the reference command 5-6, the simulated constraints 0-5.5 (a
// candidate that meets the margins but fails in simulation is nearer than one that does not).
double margin_violation(const std::vector<MarginShortfall>& shortfalls) {
  double v = 10.0;
  for (const auto& s : shortfalls) {
    v += s.margin == "closed-loop stability" || !std::isfinite(s.value)
             ? 1.0 + (std::isfinite(s.value) ? s.value : 1.0)
             : std::max(0.0, (s.limit - s.value) / s.limit);
  }
  return v;
}

// How far a candidate breaks a constraint and why ("" and 0: it breaks none).
struct Violation {
  double amount = 0.0;
  std::string reason;
  void add(double v, const std::string& why) {
    amount += v;
    reason += (reason.empty() ? "" : "; ") + why;
  }
};

// The reference command of tune's manoeuvre within tune's margin: what its pre-check asks (a
// plan candidate above it would be refused before anything spins).
Violation reference_command_violation(const Config& candidate) {
  const TunePlan manoeuvre;
  const double limit = manoeuvre.torque_margin * candidate.control.torque_limit_nm;
  Violation v;
  if (const double peak = reference_command_peak_nm(candidate, manoeuvre); peak > limit) {
    v.add(5.0 + std::min(1.0, peak / limit - 1.0),
          fmt::format("reference command peak {:.3f} N m on tune's manoeuvre exceeds {:.2f} x the "
                      "{:.2f} N m torque limit",
                      peak, manoeuvre.torque_margin, candidate.control.torque_limit_nm));
  }
  return v;
}

// The nominal rig, then (with `robustness`) its inertia and its actuator pole off by the cost's
// factor either way, the controller's model unchanged.
std::vector<SearchFigures> run_rigs(const Config& candidate, const SearchCost& cost,
                                    bool robustness) {
  std::vector<SearchFigures> figures{run_rig(candidate, cost, "nominal")};
  if (!robustness) return figures;
  const std::array<double, 2> factors{1.0 - cost.robustness_factor, 1.0 + cost.robustness_factor};
  for (const double f : factors) {
    Config c = candidate;
    c.rig.inertia *= f;
    figures.push_back(run_rig(c, cost, fmt::format("inertia x{:g}", f)));
  }
  for (const double f : factors) {
    Config c = candidate;
    c.rig.actuator_pole *= f;
    figures.push_back(run_rig(c, cost, fmt::format("actuator pole x{:g}", f)));
  }
  return figures;
}

// The simulated constraints: the nominal rig completes, is still, within the overshoot limit
// and settled; every robustness rig completes and is still.
Violation simulated_violation(const std::vector<SearchFigures>& figures, const SearchCost& cost) {
  const SearchFigures& n = figures.front();
  Violation v;
  if (!n.completed || !n.still) {
    v.add(1.0, n.completed ? "nominal rig: not still after the torque step"
                           : "nominal rig: a session aborted");
  }
  if (n.overshoot_pct > cost.max_overshoot_pct) {
    v.add(std::min(1.0, (n.overshoot_pct - cost.max_overshoot_pct) / cost.max_overshoot_pct),
          fmt::format("overshoot {:.1f} % above {:g} %", n.overshoot_pct, cost.max_overshoot_pct));
  }
  if (n.settling_s < 0.0) v.add(0.5, "target step not settled within 5 %");
  for (std::size_t i = 1; i < figures.size(); ++i) {
    const auto& r = figures[i];
    if (!r.completed || !r.still)
      v.add(0.5, r.rig + (r.completed ? ": not still" : ": a session aborted"));
  }
  return v;
}

// J: the nominal rig's figures plus the weighted worst robustness rig.
double search_cost(const std::vector<SearchFigures>& figures, const SearchCost& cost) {
  const SearchFigures& n = figures.front();
  double worst = 0.0;
  for (std::size_t i = 1; i < figures.size(); ++i) {
    const auto& r = figures[i];
    worst = std::max(worst, r.iae_rad_s / cost.iae_scale + r.peak_rad / cost.peak_scale);
  }
  return n.iae_rad_s / cost.iae_scale + n.peak_rad / cost.peak_scale +
         n.quiet_u_std_nm / cost.noise_scale + cost.robustness_weight * worst;
}

// A session the monitor aborts stops near the same error whatever the gains; the design model's
// step peak (linear, no monitor) grades how far off it is, so the search has a slope to follow
// out of the aborting region.
double abort_slope(const control::LoopMargins& margins, const Config& candidate) {
  const double linear_peak = margins.disturbance_step_peak_rad;
  return 0.5 * std::min(2.0, std::isfinite(linear_peak)
                                 ? linear_peak / candidate.safety.tracking_error_limit_rad
                                 : 2.0);
}

}  // namespace

SearchEvaluation evaluate_search_candidate(const Config& candidate, const SearchCost& given,
                                           bool robustness) {
  SearchEvaluation e;
  try {
    validate(candidate);
  } catch (const ConfigError& error) {
    return infeasible(e, 10.0, error.what());
  }
  // The margins first: below them a candidate is infeasible, whatever it would simulate to.
  e.margins = config_margins(candidate);
  if (const auto shortfalls = margin_shortfalls(e.margins, candidate.design); !shortfalls.empty())
    return infeasible(e, margin_violation(shortfalls),
                      "stability margins: " + describe(shortfalls));
  if (const Violation v = reference_command_violation(candidate); v.amount > 0.0)
    return infeasible(e, v.amount, v.reason);
  SearchCost cost = given;
  if (cost.closure_s <= 0.0) cost.closure_s = loop_closure_s(candidate);
  e.figures = run_rigs(candidate, cost, robustness);
  e.cost = search_cost(e.figures, cost);
  if (const Violation v = simulated_violation(e.figures, cost); v.amount > 0.0)
    return infeasible(e, v.amount + abort_slope(e.margins, candidate), v.reason);
  e.feasible = true;
  e.violation = 0.0;
  return e;
}

nlohmann::json search_evaluation_json(const SearchEvaluation& e) {
  nlohmann::json figures = nlohmann::json::array();
  for (const auto& f : e.figures) {
    figures.push_back(
        {{"rig", f.rig},
         {"completed", f.completed},
         {"still", f.still},
         {"iae_rad_s", f.iae_rad_s},
         {"peak_rad", f.peak_rad},
         {"quiet_u_std_nm", f.quiet_u_std_nm},
         {"overshoot_pct", f.overshoot_pct},
         {"settling_s", f.settling_s >= 0.0 ? nlohmann::json(f.settling_s) : nullptr}});
  }
  return {{"point", e.point},
          {"overrides", e.overrides},
          {"generation", e.generation},
          {"feasible", e.feasible},
          {"cost", e.figures.empty() ? nlohmann::json(nullptr) : nlohmann::json(e.cost)},
          {"violation", e.violation},
          {"reason", e.reason.empty() ? nlohmann::json(nullptr) : nlohmann::json(e.reason)},
          {"margins", margins_json(e.margins)},
          {"figures", figures}};
}

namespace {

// The plan's comment lines, [search] (what was searched, how it was scored), [manoeuvre] and
// [limits].
std::string search_plan_header(const SearchRequest& request, control::ControllerKind controller,
                               int evaluated, int feasible, const SearchPlanKind& kind) {
  const SearchCost& k = request.cost;
  const TunePlan defaults = search_manoeuvre(controller);
  const std::string heading =
      kind.heading.empty() ? fmt::format(
                                 "the best feasible {} candidates of {} evaluated ({} feasible),\n"
                                 "# ranked by the cost below on the simulated rig",
                                 control::to_string(controller), evaluated, feasible)
                           : kind.heading;
  return fmt::format(
      "# axisbench tune --search: {}. The search proposes, the rig decides:\n"
      "#   axisbench tune --plan {} [--can IFACE --arm]\n\n"
      "[search]\ncontroller = \"{}\"\nseed = {}\nbudget = {}\nevaluated = {}\nfeasible = {}\n"
      "rig = {}\n"
      "cost = \"IAE / {:g} + peak / {:g} + quiet command std / {:g} + {:g} x max over the "
      "robustness rigs of (IAE / {:g} + peak / {:g})\"\n"
      "runs = \"{:g} N m torque step at hold (IAE, peak over 5 s; command std over the quiet hold "
      "before it); {:g} rad target step (overshoot, 5 % settling); robustness: rig inertia and "
      "actuator pole x{:g}, x{:g}\"\n"
      "constraints = \"gain margin >= {:g}, phase margin >= {:g} deg (design); ADRC-EMC: "
      "reference command peak on the manoeuvre <= torque_margin x the torque limit; nominal: "
      "overshoot <= {:g} %, settled, still after the torque step; every robustness rig: still\"\n"
      "min_gain_margin = {:g}\nmin_phase_margin_deg = {:g}\n\n"
      "[manoeuvre]\nprofile = \"{}\"\nduration_s = {:g}\nhold_s = {:g}\n\n"
      "[limits]\ntorque_margin = {:g}\nmax_error_rad = {:g}\non_breach = \"continue\"\n",
      heading, kind.file, control::to_string(controller), request.seed, request.budget, evaluated,
      feasible, toml_quoted(request.rig_file.empty() ? "configured" : request.rig_file),
      k.iae_scale, k.peak_scale, k.noise_scale, k.robustness_weight, k.iae_scale, k.peak_scale,
      k.torque_step_nm, k.target_step_rad, 1.0 - k.robustness_factor, 1.0 + k.robustness_factor,
      request.config.design.min_gain_margin, request.config.design.min_phase_margin_deg,
      k.max_overshoot_pct, request.config.design.min_gain_margin,
      request.config.design.min_phase_margin_deg, defaults.profile_spec, defaults.trial_s,
      defaults.hold_s, defaults.torque_margin, defaults.max_error_rad);
}

// "; worst robustness rig <rig> (peak <mrad>)" for the robustness rig of the largest peak, ""
// without robustness rigs.
std::string worst_robustness_text(const SearchEvaluation& e) {
  std::string worst;
  double worst_peak = -1.0;
  for (std::size_t i = 1; i < e.figures.size(); ++i) {
    if (e.figures[i].peak_rad > worst_peak) {
      worst_peak = e.figures[i].peak_rad;
      worst = fmt::format("; worst robustness rig {} (peak {:.1f} mrad)", e.figures[i].rig,
                          1e3 * worst_peak);
    }
  }
  return worst;
}

// One [[candidate]] of the plan: a comment with its figures, its name and its overrides.
std::string plan_candidate_text(const SearchEvaluation& e, int rank, const std::string& name) {
  const auto& n = e.figures.front();
  std::string s = fmt::format(
      "\n# rank {}: J = {:.4f}; nominal IAE {:.5f} rad s, peak {:.2f} mrad, overshoot {:.1f} %, "
      "settling {:.2f} s, quiet command std {:.4f} N m{}; gain margin {:.3f}, phase margin "
      "{:.1f} deg\n[[candidate]]\nname = \"{}\"\n[candidate.set]\n",
      rank, e.cost, n.iae_rad_s, 1e3 * n.peak_rad, n.overshoot_pct, n.settling_s, n.quiet_u_std_nm,
      worst_robustness_text(e), e.margins.gain_margin, e.margins.phase_margin_deg, name);
  for (const auto& o : e.overrides) {
    const auto eq = o.find('=');
    s += fmt::format("\"{}\" = {}\n", o.substr(0, eq), o.substr(eq + 1));
  }
  return s;
}

}  // namespace

std::string search_plan_text(const SearchRequest& request, control::ControllerKind controller,
                             const std::vector<const SearchEvaluation*>& ranked, int evaluated,
                             int feasible, std::vector<std::string>* names,
                             const SearchPlanKind& kind) {
  std::string s = search_plan_header(request, controller, evaluated, feasible, kind);
  int rank = 0;
  for (const auto* e : ranked) {
    ++rank;
    const std::string name = fmt::format("{}-{}", kind.name_prefix, rank);
    if (names != nullptr) names->push_back(name);
    s += plan_candidate_text(*e, rank, name);
  }
  return s;
}

std::filesystem::path write_search_plan(const std::filesystem::path& folder,
                                        const std::string& file, const std::string& text) {
  parse_tune_plan(text, file);  // what tune --plan reads: it must parse
  const std::filesystem::path path = folder / file;
  std::ofstream out(path);
  out << text;
  if (!out) throw std::runtime_error("cannot write " + path.string());
  return path;
}

std::vector<const SearchEvaluation*> accepted_by_tune(const SearchRequest& request,
                                                      control::ControllerKind controller,
                                                      const SearchResult& result,
                                                      const std::vector<std::size_t>& order,
                                                      std::size_t limit, int feasible,
                                                      nlohmann::json& refused) {
  Config base = request.config;
  base.control.controller = controller;
  const int evaluated = static_cast<int>(result.evaluations.size());
  std::vector<const SearchEvaluation*> accepted;
  for (const auto i : order) {
    if (accepted.size() >= limit) break;
    const auto* e = &result.evaluations[i];
    const std::string one = search_plan_text(request, controller, {e}, evaluated, feasible);
    const auto checks = check_candidates(parse_tune_plan(one, "search"), base);
    if (checks.front().accepted) {
      accepted.push_back(e);
    } else {
      refused.push_back({{"evaluation", i}, {"reason", checks.front().reason}});
    }
  }
  return accepted;
}

namespace {

// What a search runs on: the controller, its dimensions, the base config set to that
// controller (validated) and the cost with the loop's closure time.
struct SearchSetup {
  control::ControllerKind controller = control::ControllerKind::kAdrcEmc;
  std::vector<SearchDimension> dims;
  Config base;
  SearchCost cost;
};

SearchSetup prepare_search(const SearchRequest& request) {
  SearchSetup s;
  s.controller = request.controller.value_or(request.config.control.controller);
  s.dims = search_dimensions(s.controller, request.config);
  if (request.budget < 1 || request.budget > 100000)
    throw std::invalid_argument(fmt::format("--budget {}: must be in [1, 100000]", request.budget));
  if (request.jobs < 1 || request.jobs > 256)
    throw std::invalid_argument(fmt::format("--jobs {}: must be in [1, 256]", request.jobs));
  s.base = request.config;
  s.base.control.controller = s.controller;
  validate(s.base);
  s.cost = request.cost;
  if (s.cost.closure_s <= 0.0) s.cost.closure_s = loop_closure_s(s.base);
  return s;
}

control::SearchOptions search_options(const SearchRequest& request, const SearchSetup& s) {
  control::SearchOptions options;
  options.dimensions = static_cast<int>(s.dims.size());
  options.budget = request.budget;
  options.seed = request.seed;
  options.starts = {search_point_of(s.controller, s.base)};  // the configured gains come first
  return options;
}

// "name [lo, hi], ..." of the searched dimensions.
std::string dimensions_text(const std::vector<SearchDimension>& dims) {
  std::string s;
  for (const auto& d : dims)
    s += fmt::format("{}{} [{:g}, {:g}]", s.empty() ? "" : ", ", d.name, d.lo, d.hi);
  return s;
}

// One point of the cube: its overrides on the base config, then the candidate's runs (an
// override the config refuses makes it infeasible).
SearchEvaluation evaluate_point(const SearchSetup& s, const std::vector<double>& point,
                                bool robustness) {
  SearchEvaluation e;
  e.overrides = search_overrides(s.controller, s.base, point);
  Config c = s.base;
  try {
    apply_overrides(c, e.overrides);
  } catch (const ConfigError& error) {
    return infeasible(std::move(e), 10.0, error.what());
  }
  SearchEvaluation scored = evaluate_search_candidate(c, s.cost, robustness);
  scored.overrides = std::move(e.overrides);
  return scored;
}

// The batch's evaluations in its order, on `jobs` threads (the calling one among them); the
// first exception a worker meets is rethrown once all have stopped.
std::vector<SearchEvaluation> evaluate_batch(const SearchSetup& s,
                                             const std::vector<std::vector<double>>& batch,
                                             int jobs, bool robustness) {
  std::vector<SearchEvaluation> evaluations(batch.size());
  std::atomic<std::size_t> next{0};
  std::mutex failure_mutex;
  std::exception_ptr failure;
  const auto work = [&] {
    for (std::size_t i = next++; i < batch.size(); i = next++) {
      try {
        evaluations[i] = evaluate_point(s, batch[i], robustness);
      } catch (...) {
        const std::lock_guard lock(failure_mutex);
        if (!failure) failure = std::current_exception();
      }
    }
  };
  std::vector<std::thread> workers;
  const auto helpers = std::min<std::size_t>(static_cast<std::size_t>(jobs), batch.size()) - 1;
  for (std::size_t w = 0; w < helpers; ++w) workers.emplace_back(work);
  work();
  for (auto& w : workers) w.join();
  if (failure) std::rethrow_exception(failure);
  return evaluations;
}

// Tells the optimiser the batch's scores (in its order) and appends its evaluations, with their
// points and generations, to `result`; returns how many of them are feasible.
int record_batch(control::GainOptimizer& optimizer, const std::vector<std::vector<double>>& batch,
                 std::vector<SearchEvaluation> evaluations, SearchResult& result) {
  int feasible = 0;
  std::vector<control::SearchScore> scores;
  for (std::size_t i = 0; i < batch.size(); ++i) {
    evaluations[i].point = batch[i];
    scores.push_back({evaluations[i].feasible, evaluations[i].cost, evaluations[i].violation});
    feasible += evaluations[i].feasible ? 1 : 0;
  }
  optimizer.tell(scores);
  for (auto& e : evaluations) {
    e.generation = optimizer.trials()[result.evaluations.size()].generation;
    result.evaluations.push_back(std::move(e));
  }
  return feasible;
}

// The progress line after a batch: candidates so far, their rate, the best one's figures.
std::string progress_text(const SearchResult& result, const control::GainOptimizer& optimizer,
                          int budget, int feasible, double elapsed_s) {
  const auto best = optimizer.best();
  std::string best_text = "none feasible yet";
  if (best && result.evaluations[*best].feasible) {
    const auto& b = result.evaluations[*best];
    const auto& n = b.figures.front();
    best_text = fmt::format(
        "best J {:.4f} (peak {:.2f} mrad, IAE {:.5f} rad s, command std {:.4f} N m, gain margin "
        "{:.2f}, phase margin {:.1f} deg)",
        b.cost, 1e3 * n.peak_rad, n.iae_rad_s, n.quiet_u_std_nm, b.margins.gain_margin,
        b.margins.phase_margin_deg);
  }
  return fmt::format("search: {}/{} candidates, {:.1f}/s, {} feasible; {}\n",
                     result.evaluations.size(), budget,
                     static_cast<double>(result.evaluations.size()) / std::max(elapsed_s, 1e-9),
                     feasible, best_text);
}

// Asks, scores and tells until the budget is spent, saying the progress after each batch;
// returns how many candidates were feasible.
int run_batches(const SearchRequest& request, const SearchSetup& s,
                control::GainOptimizer& optimizer, SearchResult& result, ProcedureOutput& output) {
  const auto started = std::chrono::steady_clock::now();
  int feasible = 0;
  for (auto batch = optimizer.ask(); !batch.empty(); batch = optimizer.ask()) {
    feasible += record_batch(optimizer, batch,
                             evaluate_batch(s, batch, request.jobs, request.robustness), result);
    const double elapsed =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
    output.say(progress_text(result, optimizer, request.budget, feasible, elapsed));
  }
  return feasible;
}

// The ranking: feasible candidates only, best first, each gain set once.
std::vector<std::size_t> distinct_feasible_ranking(const control::GainOptimizer& optimizer,
                                                   const std::vector<SearchEvaluation>& all) {
  std::vector<std::size_t> ranking;
  std::set<std::vector<std::string>> seen;
  for (const auto i : optimizer.ranking()) {
    const auto& e = all[i];
    if (!e.feasible) break;  // Deb's rule ranks every feasible one first
    if (seen.insert(e.overrides).second) ranking.push_back(i);
  }
  return ranking;
}

// search.json but for the plan: the request, the cost, the dimensions, the ranking and every
// evaluation.
nlohmann::json search_json(const SearchRequest& request, const SearchSetup& s,
                           const SearchResult& result) {
  nlohmann::json json = {{"controller", control::to_string(s.controller)},
                         {"seed", request.seed},
                         {"budget", request.budget},
                         {"jobs", request.jobs},
                         {"rig_file", request.rig_file},
                         {"robustness", request.robustness},
                         {"dimensions", nlohmann::json::array()},
                         {"cost",
                          {{"iae_scale", request.cost.iae_scale},
                           {"peak_scale", request.cost.peak_scale},
                           {"noise_scale", request.cost.noise_scale},
                           {"robustness_weight", request.cost.robustness_weight},
                           {"max_overshoot_pct", request.cost.max_overshoot_pct},
                           {"torque_step_nm", request.cost.torque_step_nm},
                           {"target_step_rad", request.cost.target_step_rad},
                           {"robustness_factor", request.cost.robustness_factor},
                           {"loop_closure_s", s.cost.closure_s},
                           {"min_gain_margin", s.base.design.min_gain_margin},
                           {"min_phase_margin_deg", s.base.design.min_phase_margin_deg}}},
                         {"ranking", result.ranking},
                         {"evaluations", nlohmann::json::array()}};
  for (const auto& d : s.dims)
    json["dimensions"].push_back({{"name", d.name}, {"lo", d.lo}, {"hi", d.hi}});
  for (const auto& e : result.evaluations) json["evaluations"].push_back(search_evaluation_json(e));
  return json;
}

// The plan: the best few, each through tune's own pre-check; one it refuses is left out (into
// `refused`), and the next in rank takes its place. Writes tune-plan.toml when any is left.
std::vector<const SearchEvaluation*> write_plan(const SearchRequest& request,
                                                control::ControllerKind controller,
                                                SearchResult& result, int feasible,
                                                nlohmann::json& refused) {
  const int evaluated = static_cast<int>(result.evaluations.size());
  const std::vector<const SearchEvaluation*> planned = accepted_by_tune(
      request, controller, result, result.ranking,
      static_cast<std::size_t>(std::max(0, request.plan_candidates)), feasible, refused);
  if (!planned.empty()) {
    result.plan_file = write_search_plan(
        result.procedure.folder, "tune-plan.toml",
        search_plan_text(request, controller, planned, evaluated, feasible, &result.planned));
  }
  return planned;
}

// The closing summary: how many were feasible and the figures of the first five planned.
std::string planned_summary_text(const std::vector<const SearchEvaluation*>& planned, int feasible,
                                 int evaluated) {
  std::string summary = fmt::format("\nsearch: {} of {} candidates feasible", feasible, evaluated);
  for (std::size_t r = 0; r < std::min<std::size_t>(planned.size(), 5); ++r) {
    const auto& e = *planned[r];
    const auto& n = e.figures.front();
    summary += fmt::format(
        "\n  {}. J {:.4f}: peak {:.2f} mrad, IAE {:.5f} rad s, overshoot {:.1f} %, command std "
        "{:.4f} N m, gain margin {:.2f}, phase margin {:.1f} deg",
        r + 1, e.cost, 1e3 * n.peak_rad, n.iae_rad_s, n.overshoot_pct, n.quiet_u_std_nm,
        e.margins.gain_margin, e.margins.phase_margin_deg);
  }
  return summary;
}

// Completed with a plan, refused without one; says which.
void conclude_search(SearchResult& result, std::size_t planned, ProcedureOutput& output) {
  if (result.plan_file.empty()) {
    result.procedure.outcome = SessionOutcome::kRefused;
    result.procedure.reason = "no feasible candidate: nothing to plan (search.json lists why)";
    output.warn("search: " + result.procedure.reason + "\n");
  } else {
    result.procedure.outcome = SessionOutcome::kCompleted;
    output.say(fmt::format("search: plan {} ({} candidates); try it with axisbench tune --plan\n",
                           result.plan_file.string(), planned));
  }
}

}  // namespace

SearchResult run_search(const SearchRequest& request) {
  const SearchSetup s = prepare_search(request);
  ProcedureOutput& output = output_or_silent(request.output);
  control::GainOptimizer optimizer(search_options(request, s));
  SearchResult result;
  result.procedure.folder = make_session_dir(
      request.out_dir,
      request.out_dir.empty() ? (request.label.empty() ? "search" : request.label) : "", "logs",
      request.force);
  output.say(fmt::format(
      "tune --search: {} on the {} rig, {} candidates on {} worker(s), seed {}; searching {}\n",
      control::to_string(s.controller),
      request.rig_file.empty() ? "configured" : "identified (" + request.rig_file + ")",
      request.budget, request.jobs, request.seed, dimensions_text(s.dims)));

  const int feasible = run_batches(request, s, optimizer, result, output);
  result.ranking = distinct_feasible_ranking(optimizer, result.evaluations);
  nlohmann::json json = search_json(request, s, result);
  nlohmann::json refused = nlohmann::json::array();
  const auto planned = write_plan(request, s.controller, result, feasible, refused);
  json["plan_refused"] = refused;
  json["plan"] = result.plan_file.empty() ? nlohmann::json(nullptr)
                                          : nlohmann::json(result.plan_file.filename().string());
  write_json_atomically(result.procedure.folder / "search.json", json);

  const int evaluated = static_cast<int>(result.evaluations.size());
  output.say(planned_summary_text(planned, feasible, evaluated) + "\n");
  for (const auto& r : refused)
    output.warn(
        fmt::format("search: a ranked candidate left out of the plan, tune's pre-check "
                    "refuses it: {}\n",
                    r["reason"].get<std::string>()));
  if (request.front) write_search_front(request, s.controller, result, feasible, output);
  conclude_search(result, planned.size(), output);
  return result;
}

}  // namespace axisbench::bench
