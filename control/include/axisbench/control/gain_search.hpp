#pragma once
// A small derivative-free optimiser for gain searches (`axisbench tune --search`), on the unit
// cube [0, 1]^d: the caller maps each coordinate to a gain (log-space, so that equal steps are
// equal ratios). Ask/tell: ask() gives a batch of points, the caller scores them however it
// likes (in parallel, in any order) and tell()s the scores back in the batch's order. Pure
// computation: no I/O, no clock, no threads; the same seed and the same scores give the same
// points, whoever computed the scores and in what order.
//
// Method: a seeded Latin hypercube (every coordinate's range cut into as many strata as points,
// each stratum sampled once) then a (mu + lambda) evolution strategy with weighted recombination
// and a per-coordinate step size (a diagonal, CMA-ES-like update without the covariance's
// rotation): each generation samples lambda points around the mean, keeps the mu best of them
// and of the best so far, moves the mean to their weighted average and sets each coordinate's
// step to the selected points' spread, grown on success and shrunk otherwise. Why this: gains
// span decades and interact (a faster predictor wants a slower feedback), a simulated cost is
// noisy-free but not smooth (saturation, settling thresholds), whole batches parallelise where
// Nelder-Mead is one point at a time, and ranking (not the cost values) drives the update, so
// infeasible points need no penalty constant.
//
// Constraints by Deb's rule: a feasible point beats an infeasible one; two feasible ones
// compare by cost, two infeasible ones by their violation (how far outside, >= 0).

#include <cstdint>
#include <functional>
#include <optional>
#include <vector>

namespace axisbench::control {

struct SearchScore {
  bool feasible = false;
  double cost = 0.0;       ///< lower is better; meaningful when feasible
  double violation = 1.0;  ///< > 0 when infeasible: how far outside the constraints
};

/// Deb's rule: true when `a` ranks strictly before `b`.
bool ranks_before(const SearchScore& a, const SearchScore& b);

struct SearchOptions {
  int dimensions = 1;
  int budget = 100;            ///< points to evaluate in all, >= 1
  std::uint64_t seed = 1;      ///< the same seed, the same points
  int initial_points = 0;      ///< Latin hypercube size; 0: max(2 d + 2, budget / 4)
  int batch = 0;               ///< lambda, points per generation; 0: 4 + 3 ln d, at least 6
  double initial_step = 0.15;  ///< per-coordinate step of the first generation (cube units)
  /// Points evaluated first, before the hypercube (e.g. the configured gains); each coordinate
  /// is clamped into [0, 1]. They count against the budget.
  std::vector<std::vector<double>> starts;
};

struct SearchTrial {
  std::vector<double> point;  ///< in [0, 1]^d
  SearchScore score;
  int generation = 0;  ///< 0: starts and hypercube
};

class GainOptimizer {
 public:
  /// Throws std::invalid_argument for dimensions < 1, budget < 1, a start of the wrong size.
  explicit GainOptimizer(SearchOptions options);

  /// The next batch (at most the budget left); empty when the budget is spent. Call tell()
  /// with its scores before the next ask().
  std::vector<std::vector<double>> ask();
  /// The scores of the last ask()'s batch, in its order. Throws std::logic_error when the
  /// count differs.
  void tell(const std::vector<SearchScore>& scores);

  bool done() const { return static_cast<int>(trials_.size()) >= options_.budget; }
  const std::vector<SearchTrial>& trials() const { return trials_; }
  /// Index in trials() of the best point so far (Deb's rule; the earliest of equals).
  std::optional<std::size_t> best() const;
  /// trials() indices, best first (stable: equal scores keep their order).
  std::vector<std::size_t> ranking() const;
  /// The current per-coordinate step (cube units), for progress reports.
  const std::vector<double>& step() const { return step_; }

 private:
  double uniform();
  double normal();
  void start_strategy();

  SearchOptions options_;
  std::uint64_t state_;  ///< splitmix64: the same sequence with every standard library
  std::vector<SearchTrial> trials_;
  std::vector<std::vector<double>> pending_;
  std::vector<std::vector<double>> initial_;  ///< starts + hypercube, not yet asked
  std::vector<double> mean_, step_;
  int generation_ = 0;
  bool strategy_started_ = false;
};

/// Runs `optimizer` to its budget, scoring each point with `cost` one after another (tests, and
/// any caller without threads).
void minimise(GainOptimizer& optimizer,
              const std::function<SearchScore(const std::vector<double>&)>& cost);

}  // namespace axisbench::control
