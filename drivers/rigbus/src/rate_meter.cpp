#include "axisbench/rigbus/rate_meter.hpp"

#include <limits>

namespace axisbench::rigbus {

void RateMeter::arrival(std::uint64_t t_us) {
  if (count_ > 0 && t_us > last_us_) {
    const double interval = static_cast<double>(t_us - last_us_) * 1e-6;
    mean_interval_s_ =
        count_ == 1 ? interval : mean_interval_s_ + smoothing_ * (interval - mean_interval_s_);
  }
  last_us_ = t_us;
  ++count_;
}

double RateMeter::rate_hz(std::uint64_t now_us) const {
  if (count_ < 2 || mean_interval_s_ <= 0.0 || age_s(now_us) > 2.0) return 0.0;
  return 1.0 / mean_interval_s_;
}

double RateMeter::age_s(std::uint64_t now_us) const {
  if (count_ == 0) return std::numeric_limits<double>::infinity();
  return now_us > last_us_ ? static_cast<double>(now_us - last_us_) * 1e-6 : 0.0;
}

}  // namespace axisbench::rigbus
