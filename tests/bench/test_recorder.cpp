// The recorder's timing distribution: percentiles as a sorted list would give them (to the
// microsecond), in memory that does not grow with the session.

#include <algorithm>
#include <random>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "axisbench/record/recorder.hpp"

namespace axisbench::bench {
namespace {

TEST(MicrosecondDistribution, PercentilesMatchTheSortedValues) {
  MicrosecondDistribution d;
  EXPECT_EQ(d.to_json()["count"], 0);
  std::mt19937 rng(3);
  std::exponential_distribution<double> late(1.0 / 80.0);
  std::vector<double> values;
  for (int i = 0; i < 100000; ++i) {
    const double v = std::floor(late(rng));  // whole microseconds: the bins are exact
    values.push_back(v);
    d.add(v);
  }
  values.push_back(250000.0);  // one stall beyond the bins' range
  d.add(250000.0);
  std::sort(values.begin(), values.end());
  const auto j = d.to_json();
  EXPECT_EQ(j["count"], values.size());
  EXPECT_EQ(j["p50"].get<double>(), values[values.size() / 2]);
  EXPECT_EQ(j["p99"].get<double>(),
            values[static_cast<std::size_t>(0.99 * static_cast<double>(values.size()))]);
  EXPECT_EQ(j["max"].get<double>(), 250000.0);
  double sum = 0.0;
  for (double v : values) sum += v;
  EXPECT_NEAR(j["mean"].get<double>(), sum / static_cast<double>(values.size()), 1e-9);
}

TEST(MicrosecondDistribution, NegativeAndNonFiniteFiguresAreNotCountedAsLate) {
  MicrosecondDistribution d;
  d.add(-5.0);  // early wake-up: on time
  d.add(NAN);
  d.add(10.0);
  const auto j = d.to_json();
  EXPECT_EQ(j["count"], 2);
  EXPECT_EQ(j["p50"].get<double>(), 10.0);
  EXPECT_EQ(j["max"].get<double>(), 10.0);
}

}  // namespace
}  // namespace axisbench::bench
