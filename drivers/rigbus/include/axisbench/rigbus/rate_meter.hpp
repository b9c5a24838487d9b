#pragma once
// Message rate and freshness of one stream: arrivals in, rate (Hz) and age out. O(1), no heap.

#include <cstdint>

namespace axisbench::rigbus {

class RateMeter {
 public:
  RateMeter() = default;
  /// `smoothing`: weight of each new interval in the running mean (0..1].
  explicit RateMeter(double smoothing) : smoothing_(smoothing) {}

  void arrival(std::uint64_t t_us);
  /// Mean arrival rate, Hz; 0 before two arrivals or when silent for longer than 2 s.
  double rate_hz(std::uint64_t now_us) const;
  /// Time since the last arrival, s (infinity before the first).
  double age_s(std::uint64_t now_us) const;
  std::uint64_t count() const { return count_; }
  std::uint64_t last_us() const { return last_us_; }

 private:
  double smoothing_ = 0.05;
  double mean_interval_s_ = 0.0;
  std::uint64_t last_us_ = 0;
  std::uint64_t count_ = 0;
};

}  // namespace axisbench::rigbus
