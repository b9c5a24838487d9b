#include "axisbench/control/gain_search.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <numeric>
#include <stdexcept>
#include <string>

namespace axisbench::control {
namespace {

double clamp01(double v) { return std::clamp(v, 0.0, 1.0); }

// A point outside the cube is folded back in (reflection keeps the step's distribution near a
// bound instead of piling points onto it, as clamping would).
double reflect01(double v) {
  if (!std::isfinite(v)) return 0.5;
  v = std::fmod(std::abs(v), 2.0);
  return v > 1.0 ? 2.0 - v : v;
}

}  // namespace

bool ranks_before(const SearchScore& a, const SearchScore& b) {
  if (a.feasible != b.feasible) return a.feasible;
  if (a.feasible) return a.cost < b.cost;
  return a.violation < b.violation;
}

GainOptimizer::GainOptimizer(SearchOptions options)
    : options_(std::move(options)), state_(options_.seed ^ 0x6a09e667f3bcc909ULL) {
  if (options_.dimensions < 1) throw std::invalid_argument("gain search: dimensions must be >= 1");
  if (options_.budget < 1) throw std::invalid_argument("gain search: budget must be >= 1");
  const auto d = static_cast<std::size_t>(options_.dimensions);
  if (options_.batch <= 0) {
    options_.batch = std::max(6, 4 + static_cast<int>(3.0 * std::log(static_cast<double>(d))));
  }
  if (options_.initial_points <= 0) {
    options_.initial_points = std::max(2 * options_.dimensions + 2, options_.budget / 4);
  }
  for (const auto& start : options_.starts) {
    if (start.size() != d) {
      throw std::invalid_argument("gain search: a start point has " + std::to_string(start.size()) +
                                  " coordinates, not " + std::to_string(d));
    }
    std::vector<double> p(d);
    std::transform(start.begin(), start.end(), p.begin(), clamp01);
    initial_.push_back(p);
  }
  // Latin hypercube: coordinate j of point i lies in stratum perm_j[i] of n.
  const int n = std::max(0, options_.initial_points - static_cast<int>(initial_.size()));
  std::vector<std::vector<double>> cube(static_cast<std::size_t>(n), std::vector<double>(d));
  for (std::size_t j = 0; j < d; ++j) {
    std::vector<int> perm(static_cast<std::size_t>(n));
    std::iota(perm.begin(), perm.end(), 0);
    for (std::size_t i = perm.size(); i > 1; --i) {  // Fisher-Yates with our own generator
      const auto k = static_cast<std::size_t>(uniform() * static_cast<double>(i));
      std::swap(perm[i - 1], perm[std::min(k, i - 1)]);
    }
    for (std::size_t i = 0; i < perm.size(); ++i) {
      cube[i][j] = (perm[i] + uniform()) / static_cast<double>(n);
    }
  }
  for (auto& p : cube) initial_.push_back(std::move(p));
  step_.assign(d, options_.initial_step);
}

double GainOptimizer::uniform() {
  // splitmix64, then the top 53 bits as a double in [0, 1).
  std::uint64_t z = (state_ += 0x9e3779b97f4a7c15ULL);
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
  z ^= z >> 31;
  return static_cast<double>(z >> 11) * 0x1.0p-53;
}

double GainOptimizer::normal() {
  // Box-Muller (one of the pair): portable, unlike std::normal_distribution's algorithm.
  const double u1 = 1.0 - uniform();  // (0, 1]
  const double u2 = uniform();
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * std::numbers::pi * u2);
}

std::vector<std::vector<double>> GainOptimizer::ask() {
  if (!pending_.empty()) throw std::logic_error("gain search: ask() before tell()");
  const int left = options_.budget - static_cast<int>(trials_.size());
  if (left <= 0) return {};
  if (!initial_.empty()) {
    const auto count = std::min<std::size_t>(static_cast<std::size_t>(left), initial_.size());
    pending_.assign(initial_.begin(), initial_.begin() + static_cast<std::ptrdiff_t>(count));
    initial_.erase(initial_.begin(), initial_.begin() + static_cast<std::ptrdiff_t>(count));
    return pending_;
  }
  if (!strategy_started_) start_strategy();
  ++generation_;
  const auto count = std::min(left, options_.batch);
  const auto d = static_cast<std::size_t>(options_.dimensions);
  for (int i = 0; i < count; ++i) {
    std::vector<double> p(d);
    for (std::size_t j = 0; j < d; ++j) p[j] = reflect01(mean_[j] + step_[j] * normal());
    pending_.push_back(std::move(p));
  }
  return pending_;
}

void GainOptimizer::start_strategy() {
  strategy_started_ = true;
  const auto b = best();
  mean_ = b ? trials_[*b].point
            : std::vector<double>(static_cast<std::size_t>(options_.dimensions), 0.5);
}

void GainOptimizer::tell(const std::vector<SearchScore>& scores) {
  if (scores.size() != pending_.size()) {
    throw std::logic_error("gain search: tell() got " + std::to_string(scores.size()) +
                           " scores for " + std::to_string(pending_.size()) + " points");
  }
  const auto before = best();
  const SearchScore best_before =
      before ? trials_[*before].score : SearchScore{false, 0.0, INFINITY};
  const std::size_t first = trials_.size();
  for (std::size_t i = 0; i < scores.size(); ++i) {
    trials_.push_back({std::move(pending_[i]), scores[i], generation_});
  }
  pending_.clear();
  if (generation_ == 0) return;

  // (mu + lambda): this generation and the best so far, ranked.
  std::vector<std::size_t> pool(trials_.size() - first);
  std::iota(pool.begin(), pool.end(), first);
  if (before) pool.push_back(*before);
  std::stable_sort(pool.begin(), pool.end(), [this](std::size_t a, std::size_t b) {
    return ranks_before(trials_[a].score, trials_[b].score);
  });
  const std::size_t mu = std::max<std::size_t>(1, static_cast<std::size_t>(options_.batch) / 2);
  const std::size_t selected = std::min(mu, pool.size());
  std::vector<double> w(selected);
  for (std::size_t i = 0; i < selected; ++i) {
    w[i] = std::log(static_cast<double>(mu) + 0.5) - std::log(static_cast<double>(i) + 1.0);
  }
  const double wsum = std::accumulate(w.begin(), w.end(), 0.0);
  const auto d = static_cast<std::size_t>(options_.dimensions);
  std::vector<double> mean(d, 0.0), spread(d, 0.0);
  for (std::size_t i = 0; i < selected; ++i) {
    const auto& p = trials_[pool[i]].point;
    for (std::size_t j = 0; j < d; ++j) {
      mean[j] += w[i] / wsum * p[j];
      spread[j] += w[i] / wsum * (p[j] - mean_[j]) * (p[j] - mean_[j]);
    }
  }
  const auto after = best();
  const bool improved = after && ranks_before(trials_[*after].score, best_before);
  // Success grows the step, failure shrinks it (a 1/5th-rule flavour); the selected spread
  // pulls each coordinate towards the scale the cost actually varies on.
  const double factor = improved ? 1.25 : 0.82;
  for (std::size_t j = 0; j < d; ++j) {
    step_[j] = std::clamp((0.5 * step_[j] + 0.5 * std::sqrt(spread[j])) * factor, 1e-3, 0.5);
  }
  mean_ = mean;
}

std::optional<std::size_t> GainOptimizer::best() const {
  std::optional<std::size_t> b;
  for (std::size_t i = 0; i < trials_.size(); ++i) {
    if (!b || ranks_before(trials_[i].score, trials_[*b].score)) b = i;
  }
  return b;
}

std::vector<std::size_t> GainOptimizer::ranking() const {
  std::vector<std::size_t> order(trials_.size());
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [this](std::size_t a, std::size_t b) {
    return ranks_before(trials_[a].score, trials_[b].score);
  });
  return order;
}

void minimise(GainOptimizer& optimizer,
              const std::function<SearchScore(const std::vector<double>&)>& cost) {
  for (auto batch = optimizer.ask(); !batch.empty(); batch = optimizer.ask()) {
    std::vector<SearchScore> scores;
    scores.reserve(batch.size());
    for (const auto& p : batch) scores.push_back(cost(p));
    optimizer.tell(scores);
  }
}

}  // namespace axisbench::control
