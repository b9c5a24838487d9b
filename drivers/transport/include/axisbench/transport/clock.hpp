#pragma once
// The real clocks, for the code at the loop boundary (the bench loop, the emulator's ticker,
// the SocketCAN receive path). Everything below the loop takes time as an argument.

#include <time.h>

#include <cstdint>

namespace axisbench::transport {

/// CLOCK_MONOTONIC in microseconds.
inline std::uint64_t monotonic_us() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<std::uint64_t>(ts.tv_sec) * 1'000'000u +
         static_cast<std::uint64_t>(ts.tv_nsec) / 1000u;
}

/// CLOCK_REALTIME in microseconds since the epoch.
inline std::uint64_t wall_us() {
  timespec ts{};
  clock_gettime(CLOCK_REALTIME, &ts);
  return static_cast<std::uint64_t>(ts.tv_sec) * 1'000'000u +
         static_cast<std::uint64_t>(ts.tv_nsec) / 1000u;
}

/// Sleeps until the absolute monotonic time `t_us` (no drift: deadlines are absolute).
inline void sleep_until_us(std::uint64_t t_us) {
  timespec ts{};
  ts.tv_sec = static_cast<time_t>(t_us / 1'000'000u);
  ts.tv_nsec = static_cast<long>((t_us % 1'000'000u) * 1000u);
  while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) != 0) {
  }
}

}  // namespace axisbench::transport
