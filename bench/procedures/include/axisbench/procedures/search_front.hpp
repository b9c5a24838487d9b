#pragma once
// `axisbench tune --search --front`: the trade-off between a candidate's peak error after the
// torque step and its quiet-hold command std (both on the nominal rig, both lower-is-better),
// kept as the set of feasible candidates no other feasible one beats on both (the Pareto front)
// besides the ranking by cost. Feasible is the ranking's feasibility (tune_search.hpp: the
// minimum margins and every constraint of the search). Written into the search's folder:
//
//   front.json        every front point, by peak: its name in front-plan.toml, its overrides
//                     (key=value, as --set takes them), peak, quiet std, IAE, margins, cost
//   front-plan.toml   the front as a plan `tune --plan` takes as it is, ranked by cost (each
//                     through tune's own pre-check first; one it refuses is left out and said)
//   front.png         every feasible candidate in grey, the front highlighted, the best-cost
//                     candidate marked (scripts/plot_search_front.py)

#include <cstddef>
#include <string>
#include <vector>

#include "axisbench/procedures/procedure_result.hpp"
#include "axisbench/procedures/tune_search.hpp"

namespace axisbench::bench {

/// One candidate's two objectives, both lower-is-better.
struct FrontObjectives {
  double peak_rad = 0.0;        ///< after the torque step, nominal rig
  double quiet_u_std_nm = 0.0;  ///< the command's std over the quiet hold, nominal rig
};

/// The indices of the points that no other point dominates (dominates: no worse in both and
/// better in one), sorted by peak, then by std. Of several equal points only the first (lowest
/// index) is kept: the others would repeat it. A point with a non-finite objective is never on
/// the front. Pure; O(n log n).
std::vector<std::size_t> non_dominated(const std::vector<FrontObjectives>& points);

/// The front of a finished search: the non-dominated evaluations of `result.ranking` (feasible,
/// each gain set once), by peak.
std::vector<std::size_t> search_front(const SearchResult& result);

/// Writes front.json, front-plan.toml (when a front point passes tune's pre-check) and, when
/// `request.figures`, front.png into `result.procedure.folder`; sets `result.front` and
/// `result.front_plan_file`, and says the front on `output` (a figure problem as a warning).
void write_search_front(const SearchRequest& request, control::ControllerKind controller,
                        SearchResult& result, int feasible, ProcedureOutput& output);

}  // namespace axisbench::bench
