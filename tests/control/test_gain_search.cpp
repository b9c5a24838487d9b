// The gain-search optimiser (control/gain_search.hpp) on toy costs: it finds a planted optimum,
// respects constraints by Deb's rule, and is a pure function of its seed and the scores.

#include <cmath>
#include <vector>

#include <gtest/gtest.h>

#include "axisbench/control/gain_search.hpp"

namespace axisbench::control {
namespace {

// A narrow, rotated valley (an ill-conditioned quadratic) with its minimum at `opt`, and a
// constraint x0 + x1 >= 0.6 that the unconstrained cube's best corner would break.
SearchOptions options(int dimensions, int budget, std::uint64_t seed = 1) {
  SearchOptions o;
  o.dimensions = dimensions;
  o.budget = budget;
  o.seed = seed;
  return o;
}

const std::vector<double> kOpt{0.71, 0.23, 0.52, 0.38};

SearchScore valley(const std::vector<double>& x) {
  const double a = (x[0] - kOpt[0]) + (x[1] - kOpt[1]);
  const double b = (x[0] - kOpt[0]) - (x[1] - kOpt[1]);
  const double c = x[2] - kOpt[2], d = x[3] - kOpt[3];
  const double cost = 30.0 * a * a + b * b + 5.0 * c * c + 0.5 * d * d;
  const double violation = std::max(0.0, 0.6 - (x[0] + x[1]));
  return {violation == 0.0, cost, violation};
}

TEST(GainSearch, FindsAPlantedOptimum) {
  for (const std::uint64_t seed : {1u, 2u, 3u}) {
    GainOptimizer optimizer(options(4, 400, seed));
    minimise(optimizer, valley);
    const auto best = optimizer.best();
    ASSERT_TRUE(best.has_value());
    const auto& trial = optimizer.trials()[*best];
    EXPECT_TRUE(trial.score.feasible);
    for (std::size_t j = 0; j < kOpt.size(); ++j) {
      EXPECT_NEAR(trial.point[j], kOpt[j], 0.03) << "seed " << seed << " coordinate " << j;
    }
    EXPECT_LT(trial.score.cost, 2e-3) << "seed " << seed;
    EXPECT_EQ(optimizer.trials().size(), 400u);
  }
}

TEST(GainSearch, AConstrainedOptimumOnTheBoundaryIsApproachedFromInside) {
  // The cost pulls to the origin, the constraint keeps x0 + x1 >= 0.6: the optimum is at
  // (0.3, 0.3) and no infeasible point may ever be reported as the best.
  const auto cost = [](const std::vector<double>& x) {
    const double violation = std::max(0.0, 0.6 - (x[0] + x[1]));
    return SearchScore{violation == 0.0, x[0] * x[0] + x[1] * x[1], violation};
  };
  GainOptimizer optimizer(options(2, 300, 7));
  minimise(optimizer, cost);
  const auto& trial = optimizer.trials()[*optimizer.best()];
  ASSERT_TRUE(trial.score.feasible);
  EXPECT_NEAR(trial.point[0], 0.3, 0.05);
  EXPECT_NEAR(trial.point[1], 0.3, 0.05);
  // The ranking puts every feasible point before every infeasible one.
  bool seen_infeasible = false;
  for (const auto i : optimizer.ranking()) {
    const bool feasible = optimizer.trials()[i].score.feasible;
    EXPECT_FALSE(feasible && seen_infeasible);
    seen_infeasible = seen_infeasible || !feasible;
  }
}

TEST(GainSearch, TheSameSeedGivesTheSamePointsWhateverTheBatchOrderOfScoring) {
  const auto run = [](std::uint64_t seed, bool reverse) {
    GainOptimizer optimizer(options(3, 60, seed));
    for (auto batch = optimizer.ask(); !batch.empty(); batch = optimizer.ask()) {
      std::vector<SearchScore> scores(batch.size());
      // Scored back to front: what a pool of workers finishing in any order amounts to.
      for (std::size_t k = 0; k < batch.size(); ++k) {
        const std::size_t i = reverse ? batch.size() - 1 - k : k;
        scores[i] = valley({batch[i][0], batch[i][1], batch[i][2], 0.38});
      }
      optimizer.tell(scores);
    }
    std::vector<std::vector<double>> points;
    for (const auto& t : optimizer.trials()) points.push_back(t.point);
    return points;
  };
  EXPECT_EQ(run(5, false), run(5, true));
  EXPECT_NE(run(5, false), run(6, false));
}

TEST(GainSearch, StartsComeFirstAndTheHypercubeCoversEveryStratum) {
  SearchOptions o = options(2, 30, 3);
  o.initial_points = 10;
  o.starts = {{0.25, 1.7}};
  GainOptimizer optimizer(o);
  const auto first = optimizer.ask();
  ASSERT_EQ(first.size(), 10u);
  EXPECT_EQ(first[0], (std::vector<double>{0.25, 1.0}));  // clamped into the cube
  // The 9 hypercube points: one in each ninth of each coordinate.
  for (std::size_t j = 0; j < 2; ++j) {
    std::vector<int> strata(9, 0);
    for (std::size_t i = 1; i < first.size(); ++i) {
      ++strata[static_cast<std::size_t>(first[i][j] * 9.0)];
    }
    for (const int count : strata) EXPECT_EQ(count, 1);
  }
  EXPECT_THROW(optimizer.ask(), std::logic_error);  // tell() first
  EXPECT_THROW(optimizer.tell({}), std::logic_error);
}

TEST(GainSearch, RefusesAnEmptySpaceOrBudget) {
  EXPECT_THROW(GainOptimizer(options(0, 10)), std::invalid_argument);
  EXPECT_THROW(GainOptimizer(options(2, 0)), std::invalid_argument);
  SearchOptions o = options(2, 10);
  o.starts = {{0.5}};
  EXPECT_THROW(GainOptimizer{o}, std::invalid_argument);
}

}  // namespace
}  // namespace axisbench::control
