#include "axisbench/procedures/search_front.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include <fmt/format.h>

#include "axisbench/analysis/report.hpp"
#include "axisbench/procedures/design.hpp"
#include "axisbench/record/session_files.hpp"

namespace axisbench::bench {
namespace {

FrontObjectives objectives(const SearchEvaluation& e) {
  const auto& n = e.figures.front();
  return {n.peak_rad, n.quiet_u_std_nm};
}

nlohmann::json point_json(const SearchResult& result, std::size_t i, const std::string& name) {
  const SearchEvaluation& e = result.evaluations[i];
  const auto& n = e.figures.front();
  return {{"name", name.empty() ? nlohmann::json(nullptr) : nlohmann::json(name)},
          {"evaluation", i},
          {"overrides", e.overrides},
          {"peak_rad", n.peak_rad},
          {"quiet_u_std_nm", n.quiet_u_std_nm},
          {"iae_rad_s", n.iae_rad_s},
          {"margins", margins_json(e.margins)},
          {"cost", e.cost}};
}

// The front's points by peak, each with its name in the plan (null when tune's pre-check
// refused it, with the reason), the best-cost candidate and where it stands.
nlohmann::json front_json(control::ControllerKind controller, const SearchResult& result,
                          const std::vector<std::size_t>& planned,
                          const std::vector<std::string>& names, const nlohmann::json& refused) {
  nlohmann::json points = nlohmann::json::array();
  for (const auto i : result.front) {
    const auto k =
        static_cast<std::size_t>(std::find(planned.begin(), planned.end(), i) - planned.begin());
    nlohmann::json p = point_json(result, i, k < names.size() ? names[k] : "");
    for (const auto& r : refused)
      if (r["evaluation"] == i) p["plan_refused"] = r["reason"];
    points.push_back(std::move(p));
  }
  nlohmann::json best = nullptr;
  if (!result.ranking.empty()) {
    const auto b = result.ranking.front();
    best = point_json(result, b, "");
    best.erase("name");
    best["on_front"] = std::find(result.front.begin(), result.front.end(), b) != result.front.end();
  }
  return {{"controller", control::to_string(controller)},
          {"objectives",
           "peak_rad: the peak true error after the torque step; quiet_u_std_nm: the command's "
           "std over the quiet hold before it; both on the nominal rig, lower is better"},
          {"feasible_gain_sets", result.ranking.size()},
          {"evaluated", result.evaluations.size()},
          {"plan", result.front_plan_file.empty()
                       ? nlohmann::json(nullptr)
                       : nlohmann::json(result.front_plan_file.filename().string())},
          {"best_cost", best},
          {"points", points}};
}

// The console's line: the front's size and span, and the files written.
std::string front_summary(const SearchResult& result, std::size_t planned, bool figure) {
  std::string span;
  if (!result.front.empty()) {
    const auto& lo = result.evaluations[result.front.front()].figures.front();
    const auto& hi = result.evaluations[result.front.back()].figures.front();
    span = fmt::format(" (peak {:.2f}-{:.2f} mrad, quiet command std {:.4f}-{:.4f} N m)",
                       1e3 * lo.peak_rad, 1e3 * hi.peak_rad, hi.quiet_u_std_nm, lo.quiet_u_std_nm);
  }
  std::string files = (result.procedure.folder / "front.json").string();
  if (!result.front_plan_file.empty())
    files += fmt::format(", front-plan.toml ({} candidates)", planned);
  if (figure) files += ", front.png";
  return fmt::format(
      "search: the front, {} of {} feasible gain sets that no other beats on both peak and "
      "quiet command std{}: {}\n",
      result.front.size(), result.ranking.size(), span, files);
}

}  // namespace

std::vector<std::size_t> non_dominated(const std::vector<FrontObjectives>& points) {
  std::vector<std::size_t> order;
  for (std::size_t i = 0; i < points.size(); ++i)
    if (std::isfinite(points[i].peak_rad) && std::isfinite(points[i].quiet_u_std_nm))
      order.push_back(i);
  // Stable: of equal points the first stays first.
  std::stable_sort(order.begin(), order.end(), [&points](std::size_t a, std::size_t b) {
    const auto& p = points[a];
    const auto& q = points[b];
    return p.peak_rad != q.peak_rad ? p.peak_rad < q.peak_rad : p.quiet_u_std_nm < q.quiet_u_std_nm;
  });
  // Every point before one in this order has a peak no higher: it is on the front when its
  // std is below all of theirs (an equal std there dominates it, or it repeats one).
  std::vector<std::size_t> front;
  double lowest = std::numeric_limits<double>::infinity();
  for (const auto i : order) {
    if (points[i].quiet_u_std_nm < lowest) {
      front.push_back(i);
      lowest = points[i].quiet_u_std_nm;
    }
  }
  return front;
}

std::vector<std::size_t> search_front(const SearchResult& result) {
  std::vector<FrontObjectives> points;
  for (const auto i : result.ranking) points.push_back(objectives(result.evaluations[i]));
  std::vector<std::size_t> front;
  for (const auto j : non_dominated(points)) front.push_back(result.ranking[j]);
  return front;
}

void write_search_front(const SearchRequest& request, control::ControllerKind controller,
                        SearchResult& result, int feasible, ProcedureOutput& output) {
  result.front = search_front(result);
  // The plan ranks the front by cost: the ranking's order.
  std::vector<std::size_t> by_cost;
  for (const auto i : result.ranking)
    if (std::find(result.front.begin(), result.front.end(), i) != result.front.end())
      by_cost.push_back(i);
  nlohmann::json refused = nlohmann::json::array();
  const auto accepted =
      accepted_by_tune(request, controller, result, by_cost, by_cost.size(), feasible, refused);
  std::vector<std::size_t> planned;
  for (const auto* e : accepted)
    planned.push_back(static_cast<std::size_t>(e - result.evaluations.data()));
  std::vector<std::string> names;
  if (!accepted.empty()) {
    const SearchPlanKind kind{
        fmt::format("the front, {} {} candidates of {} evaluated ({} feasible)\n"
                    "# that no feasible one beats on both peak after the torque step and "
                    "quiet-hold command\n# std (front.json), ranked by the cost below on the "
                    "simulated rig",
                    accepted.size(), control::to_string(controller), result.evaluations.size(),
                    feasible),
        "front-plan.toml", "front"};
    result.front_plan_file = write_search_plan(
        result.procedure.folder, kind.file,
        search_plan_text(request, controller, accepted, static_cast<int>(result.evaluations.size()),
                         feasible, &names, kind));
  }
  write_json_atomically(result.procedure.folder / "front.json",
                        front_json(controller, result, planned, names, refused));
  for (const auto& r : refused)
    output.warn(
        fmt::format("search: a front candidate left out of front-plan.toml, tune's "
                    "pre-check refuses it: {}\n",
                    r["reason"].get<std::string>()));
  std::vector<std::string> notes;
  if (request.figures && !result.front.empty())
    notes = run_plot_script("plot_search_front.py", {result.procedure.folder.string()});
  for (const auto& note : notes) output.warn("search: " + note + "\n");
  output.say(front_summary(result, names.size(),
                           request.figures && !result.front.empty() && notes.empty()));
}

}  // namespace axisbench::bench
