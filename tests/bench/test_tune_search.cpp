// `tune --search` (procedures/tune_search.hpp) on the built-in emulator in memory: the same seed
// gives the same candidates, figures and ranking on one worker or two; only feasible candidates
// are ranked, and a candidate below the minimum margins is infeasible without a simulation; the
// plan it writes is read back by `tune --plan` and run there; with `front`, the non-dominated
// candidates over (peak, quiet command std) are kept, written and planned.

#include <fstream>

#include <fmt/format.h>
#include <gtest/gtest.h>

#include "axisbench/cli/cli.hpp"
#include "axisbench/config/design_check.hpp"
#include "axisbench/procedures/search_front.hpp"
#include "axisbench/procedures/tune.hpp"
#include "axisbench/procedures/tune_search.hpp"
#include "session_test_support.hpp"

namespace axisbench::bench {
namespace {

SearchRequest small_search(const std::string& name, int jobs) {
  SearchRequest r;
  r.config.session.calibration_file = (testing::fresh_dir(name + "_cal") / "none.json").string();
  r.budget = 14;
  r.jobs = jobs;
  r.seed = 3;
  r.robustness = false;  // the nominal rig: a test-sized search
  // Minimums that Table 1 (gain margin 1.54) still misses but that leave a test-sized budget
  // room to find feasible candidates.
  r.config.design.min_gain_margin = 1.6;
  r.config.design.min_phase_margin_deg = 30.0;
  r.out_dir = testing::fresh_dir(name).string();
  return r;
}

TEST(TuneSearch, TheSameSeedGivesTheSameSearchOnOneWorkerOrTwo) {
  const SearchResult one = run_search(small_search("search_jobs1", 1));
  const SearchResult two = run_search(small_search("search_jobs2", 2));
  ASSERT_EQ(one.evaluations.size(), 14u);
  ASSERT_EQ(two.evaluations.size(), 14u);
  for (std::size_t i = 0; i < one.evaluations.size(); ++i) {
    const auto& a = one.evaluations[i];
    const auto& b = two.evaluations[i];
    EXPECT_EQ(a.overrides, b.overrides) << i;
    EXPECT_EQ(a.feasible, b.feasible) << i;
    EXPECT_EQ(a.cost, b.cost) << i;  // bit for bit: the simulations are deterministic
    EXPECT_EQ(a.violation, b.violation) << i;
  }
  EXPECT_EQ(one.ranking, two.ranking);
  EXPECT_EQ(one.planned, two.planned);
  // Another seed searches elsewhere (the first candidate, the configured gains, aside).
  SearchRequest other = small_search("search_seed4", 2);
  other.seed = 4;
  const SearchResult four = run_search(other);
  EXPECT_EQ(four.evaluations[0].overrides, one.evaluations[0].overrides);
  EXPECT_NE(four.evaluations[1].overrides, one.evaluations[1].overrides);
}

TEST(TuneSearch, OnlyFeasibleCandidatesAreRankedAndBelowTheMarginsNothingIsSimulated) {
  SearchRequest r = small_search("search_feasible", 2);
  r.budget = 20;
  const SearchResult result = run_search(r);
  ASSERT_FALSE(result.ranking.empty());
  int below = 0;
  for (const auto& e : result.evaluations) {
    const bool below_margins = !margin_shortfalls(e.margins, r.config.design).empty();
    if (below_margins) {
      ++below;
      EXPECT_FALSE(e.feasible);
      EXPECT_TRUE(e.figures.empty());  // refused on the margins: never simulated
      EXPECT_NE(e.reason.find("stability margins"), std::string::npos) << e.reason;
    }
  }
  // Table 1 comes first (the configured gains) and is below the minimums.
  EXPECT_GE(below, 1);
  EXPECT_FALSE(result.evaluations[0].feasible);
  double previous = -1.0;
  for (const auto i : result.ranking) {
    const auto& e = result.evaluations[i];
    EXPECT_TRUE(e.feasible);
    EXPECT_GE(e.margins.gain_margin, r.config.design.min_gain_margin);
    EXPECT_GE(e.margins.phase_margin_deg, r.config.design.min_phase_margin_deg);
    EXPECT_GE(e.cost, previous);  // best first
    previous = e.cost;
  }
  const auto json = testing::read_json(std::filesystem::path(r.out_dir) / "search.json");
  EXPECT_EQ(json["evaluations"].size(), 20u);
  EXPECT_EQ(json["ranking"].size(), result.ranking.size());

  // Minimums no design meets: nothing is feasible, no plan, the procedure says refused.
  SearchRequest impossible = small_search("search_impossible", 2);
  impossible.budget = 6;
  impossible.config.design.min_gain_margin = 90.0;
  const SearchResult none = run_search(impossible);
  EXPECT_TRUE(none.ranking.empty());
  EXPECT_TRUE(none.plan_file.empty());
  EXPECT_EQ(none.procedure.outcome, SessionOutcome::kRefused);
  for (const auto& e : none.evaluations) EXPECT_FALSE(e.feasible);
}

TEST(TuneSearch, ThePlanItWritesIsReadBackAndRunByTunePlan) {
  SearchRequest r = small_search("search_plan", 2);
  r.budget = 20;
  r.plan_candidates = 2;
  const SearchResult result = run_search(r);
  ASSERT_FALSE(result.plan_file.empty());
  const TunePlan plan = load_tune_plan(result.plan_file.string());
  ASSERT_EQ(plan.candidates.size(), result.planned.size());
  EXPECT_EQ(plan.candidates.front().name, "search-1");
  // The [search] record travels with the plan.
  bool has_cost = false;
  for (const auto& [k, v] : plan.search) has_cost = has_cost || (k == "cost" && !v.empty());
  EXPECT_TRUE(has_cost);
  // The plan's candidate is the ranked best, its gains as evaluated.
  const auto& best = result.evaluations[result.ranking.front()];
  Config planned = r.config;
  apply_overrides(planned, plan.candidates.front().overrides);
  Config searched = r.config;
  apply_overrides(searched, best.overrides);
  EXPECT_EQ(config_to_json(planned), config_to_json(searched));
  for (const auto& check : check_candidates(plan, r.config))
    EXPECT_TRUE(check.accepted) << check.name << ": " << check.reason;

  RunOptions o;
  o.config = r.config;
  o.virtual_clock = true;
  o.quiet = true;
  o.out_dir = testing::fresh_dir("search_plan_run").string();
  OperatorSignals no;
  ASSERT_EQ(exit_status(run_tune(plan, o, no)), kExitOk);
  const auto tune = testing::read_json(std::filesystem::path(o.out_dir) / "tune.json");
  EXPECT_EQ(tune["trials"].size(), plan.candidates.size());
  EXPECT_TRUE(tune["plan"]["search"].contains("constraints"));
}

TEST(TuneSearch, RefusesABadBudgetAndBadJobs) {
  SearchRequest r = small_search("search_bad", 1);
  r.controller = control::ControllerKind::kCascadePid;
  r.budget = 0;
  EXPECT_THROW(run_search(r), std::invalid_argument);
  r.budget = 1;
  r.jobs = 0;
  EXPECT_THROW(run_search(r), std::invalid_argument);
}

TEST(TuneSearch, TheConfiguredGainsMapToTheirOwnPointAndBack) {
  Config c;
  for (const auto controller :
       {control::ControllerKind::kCascadePid, control::ControllerKind::kLinearAdrc}) {
    const auto point = search_point_of(controller, c);
    Config back = c;
    apply_overrides(back, search_overrides(controller, c, point));
    const auto dims = search_dimensions(controller, c);
    for (const auto& d : dims) {
      const auto key = d.name;
      EXPECT_NEAR(
          config_to_json(back)[key.substr(0, key.find('.'))][key.substr(key.find('.') + 1)]
              .get<double>(),
          config_to_json(c)[key.substr(0, key.find('.'))][key.substr(key.find('.') + 1)]
              .get<double>(),
          1e-5 * std::abs(
                     config_to_json(c)[key.substr(0, key.find('.'))][key.substr(key.find('.') + 1)]
                         .get<double>()))
          << control::to_string(controller) << " " << key;
    }
  }
  // ADRC-EMC: Table 1's tracking loops are one bandwidth each (spread 1), reproduced.
  const auto point = search_point_of(control::ControllerKind::kAdrcEmc, c);
  Config back = c;
  apply_overrides(back, search_overrides(control::ControllerKind::kAdrcEmc, c, point));
  for (std::size_t i = 0; i < 3; ++i) {
    EXPECT_NEAR(back.control.feedback.gammas(0.02)[i], 0.276, 1e-5);
    EXPECT_NEAR(back.control.guidance.gammas(0.02)[i], 0.276, 1e-5);
  }
  // With the Kalman predictor its two bandwidths are searched in place of the eigenvalues, and
  // the candidate carries the design choice.
  Config kalman = c;
  apply_overrides(kalman, {"control.predictor_design=\"kalman\"",
                           "control.kalman_step_bandwidth=40", "control.kalman_ramp_bandwidth=7",
                           "control.rejection_lead=0.5", "control.command_filter_hz=8"});
  const auto dims = search_dimensions(control::ControllerKind::kAdrcEmc, kalman);
  ASSERT_EQ(dims.size(), 7u);
  EXPECT_EQ(dims[3].name, "control.kalman_step_bandwidth");
  Config kalman_back;
  apply_overrides(kalman_back,
                  search_overrides(control::ControllerKind::kAdrcEmc, kalman,
                                   search_point_of(control::ControllerKind::kAdrcEmc, kalman)));
  EXPECT_EQ(kalman_back.control.predictor_design, control::PredictorDesign::kKalman);
  EXPECT_NEAR(kalman_back.control.kalman_step_bandwidth, 40.0, 1e-4);
  EXPECT_NEAR(kalman_back.control.kalman_ramp_bandwidth, 7.0, 1e-5);
  EXPECT_NEAR(kalman_back.control.rejection_lead, 0.5, 1e-5);
  EXPECT_NEAR(kalman_back.control.command_filter_hz, 8.0, 1e-5);
  // The LADRC's candidates carry its actuator model, which their margins were computed with.
  Config lag = c;
  apply_override(lag, "ladrc.actuator_speedup=4");
  Config lag_back;
  apply_overrides(lag_back,
                  search_overrides(control::ControllerKind::kLinearAdrc, lag,
                                   search_point_of(control::ControllerKind::kLinearAdrc, lag)));
  EXPECT_DOUBLE_EQ(lag_back.ladrc.actuator_speedup, 4.0);
}

std::vector<std::size_t> front_of(const std::vector<FrontObjectives>& points) {
  return non_dominated(points);
}

TEST(SearchFront, NonDominatedKeepsWhatNoOtherPointBeatsOnBoth) {
  // A single point is its own front; none gives none.
  EXPECT_EQ(front_of({{0.02, 0.01}}), (std::vector<std::size_t>{0}));
  EXPECT_TRUE(front_of({}).empty());
  // Dominated points removed: (0.03, 0.02) is beaten by (0.02, 0.01) on both.
  EXPECT_EQ(front_of({{0.03, 0.02}, {0.02, 0.01}, {0.01, 0.03}}),
            (std::vector<std::size_t>{2, 1}));  // by peak
  // Ties on one objective: the equal peak with the higher std is dominated, and so is the equal
  // std with the higher peak.
  EXPECT_EQ(front_of({{0.02, 0.02}, {0.02, 0.01}, {0.03, 0.01}}), (std::vector<std::size_t>{1}));
  // Duplicates: kept once, the first.
  EXPECT_EQ(front_of({{0.04, 0.005}, {0.02, 0.01}, {0.02, 0.01}, {0.04, 0.005}}),
            (std::vector<std::size_t>{1, 0}));
  // A non-finite objective is never on the front.
  EXPECT_EQ(front_of({{NAN, 0.001}, {0.02, 0.01}, {0.001, INFINITY}}),
            (std::vector<std::size_t>{1}));
}

// What a procedure said, kept.
class KeptOutput final : public ProcedureOutput {
 public:
  void say(std::string_view text) override { said += text; }
  void warn(std::string_view text) override { warned += text; }
  std::string said, warned;
};

bool dominates(const SearchFigures& a, const SearchFigures& b) {
  return a.peak_rad <= b.peak_rad && a.quiet_u_std_nm <= b.quiet_u_std_nm &&
         (a.peak_rad < b.peak_rad || a.quiet_u_std_nm < b.quiet_u_std_nm);
}

TEST(SearchFront, FrontWritesTheNonDominatedFeasibleCandidatesAndTheirPlan) {
  SearchRequest r = small_search("search_front", 2);
  r.budget = 20;
  r.front = true;
  KeptOutput output;
  r.output = &output;
  const SearchResult result = run_search(r);
  ASSERT_FALSE(result.front.empty());
  EXPECT_LT(result.front.size(), result.ranking.size());  // this search has dominated ones
  // On the front: feasible, ranked, dominated by no feasible candidate; off it: dominated by
  // a front point (or a repeat of one).
  for (const auto i : result.front) {
    EXPECT_NE(std::find(result.ranking.begin(), result.ranking.end(), i), result.ranking.end());
    for (const auto& e : result.evaluations) {
      if (e.feasible) {
        EXPECT_FALSE(dominates(e.figures.front(), result.evaluations[i].figures.front()));
      }
    }
  }
  for (const auto j : result.ranking) {
    if (std::find(result.front.begin(), result.front.end(), j) != result.front.end()) continue;
    const auto& fj = result.evaluations[j].figures.front();
    bool beaten = false;
    for (const auto i : result.front) {
      const auto& fi = result.evaluations[i].figures.front();
      beaten = beaten || dominates(fi, fj) ||
               (fi.peak_rad == fj.peak_rad && fi.quiet_u_std_nm == fj.quiet_u_std_nm);
    }
    EXPECT_TRUE(beaten) << j;
  }
  // front.json: by peak, each point named as in front-plan.toml, its overrides those evaluated.
  const std::filesystem::path dir(r.out_dir);
  const auto json = testing::read_json(dir / "front.json");
  ASSERT_EQ(json["points"].size(), result.front.size());
  ASSERT_FALSE(result.front_plan_file.empty());
  const TunePlan plan = load_tune_plan(result.front_plan_file.string());
  double previous = -1.0;
  for (const auto& p : json["points"]) {
    EXPECT_GE(p["peak_rad"].get<double>(), previous);
    previous = p["peak_rad"].get<double>();
    const auto& e = result.evaluations[p["evaluation"].get<std::size_t>()];
    EXPECT_EQ(p["overrides"].get<std::vector<std::string>>(), e.overrides);
    EXPECT_EQ(p["cost"].get<double>(), e.cost);
    EXPECT_TRUE(p["margins"].contains("gain_margin"));
    const auto name = p["name"].get<std::string>();
    const auto c = std::find_if(plan.candidates.begin(), plan.candidates.end(),
                                [&name](const auto& x) { return x.name == name; });
    ASSERT_NE(c, plan.candidates.end()) << name;
    Config planned = r.config;
    apply_overrides(planned, c->overrides);
    Config searched = r.config;
    apply_overrides(searched, e.overrides);
    EXPECT_EQ(config_to_json(planned), config_to_json(searched)) << name;
  }
  // The plan is ranked by cost.
  ASSERT_EQ(plan.candidates.size(), result.front.size());
  EXPECT_EQ(plan.candidates.front().name, "front-1");
  EXPECT_EQ(json["best_cost"]["evaluation"].get<std::size_t>(), result.ranking.front());
  // The figure, or the note that says why it could not be drawn (no python3-matplotlib).
  EXPECT_TRUE(std::filesystem::exists(dir / "front.png") ||
              output.warned.find("figures skipped") != std::string::npos)
      << output.warned;
  EXPECT_NE(output.said.find(fmt::format("search: the front, {} of {} feasible gain sets",
                                         result.front.size(), result.ranking.size())),
            std::string::npos)
      << output.said;

  // Without front: the same search, no front files.
  SearchRequest plain = small_search("search_no_front", 2);
  plain.budget = 20;
  KeptOutput plain_output;
  plain.output = &plain_output;
  const SearchResult without = run_search(plain);
  EXPECT_EQ(plain_output.said.find("search: the front"), std::string::npos) << plain_output.said;
  EXPECT_TRUE(without.front.empty());
  EXPECT_FALSE(std::filesystem::exists(std::filesystem::path(plain.out_dir) / "front.json"));
  EXPECT_FALSE(std::filesystem::exists(std::filesystem::path(plain.out_dir) / "front-plan.toml"));
  EXPECT_EQ(without.ranking, result.ranking);
}

}  // namespace
}  // namespace axisbench::bench
