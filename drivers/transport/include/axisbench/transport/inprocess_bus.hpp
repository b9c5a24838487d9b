#pragma once
// An in-process CAN bus with several endpoints and SocketCAN's semantics: a frame sent on one
// endpoint reaches every other endpoint (not itself), in order, stamped with its arrival time.
// It models the wire: frames take their bit time at the configured bitrate, a backlog longer
// than the tx queue limit refuses writes (as ENOBUFS does on a congested bus), and optional
// latency and seeded frame drops inject faults. Time comes from an injected clock, so the same
// bus serves real-time runs and virtual-clock tests.

#include <condition_variable>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <random>
#include <string>
#include <vector>

#include "axisbench/transport/transport.hpp"

namespace axisbench::transport {

struct InProcessBusParams {
  double bitrate = 1e6;                    ///< bit/s, for each frame's time on the wire
  std::uint64_t latency_us = 0;            ///< extra delay from end of frame to arrival
  double drop_probability = 0.0;           ///< chance that a frame is lost for every receiver
  std::uint64_t tx_queue_limit_us = 5000;  ///< backlog beyond which send() refuses (queue full)
  std::size_t rx_capacity = 4096;          ///< frames each endpoint can hold before overflowing
  std::uint64_t seed = 1;                  ///< of the drop injection
};

/// Monotonic microseconds.
using Clock = std::function<std::uint64_t()>;

/// Bits a classic extended frame with `dlc` data bytes takes on the wire, with worst-case bit
/// stuffing (ISO 11898: 67 + 8 dlc bits before stuffing, 1 stuff bit per 4 in the stuffable
/// part, plus 3 bits intermission).
std::uint32_t frame_bits(std::uint8_t dlc);

class InProcessBus {
 public:
  InProcessBus(const InProcessBusParams& params, Clock clock);
  ~InProcessBus();
  InProcessBus(const InProcessBus&) = delete;
  InProcessBus& operator=(const InProcessBus&) = delete;

  /// A new endpoint on the bus. The bus must outlive it. Thread-safe.
  std::unique_ptr<Transport> endpoint(const std::string& name);

  /// Changes the drop injection at run time (the emulator's `drop:PROB` fault).
  void set_drop_probability(double probability);

  std::uint64_t now_us() const { return clock_(); }
  const InProcessBusParams& params() const { return params_; }

 private:
  class Endpoint;
  friend class Endpoint;
  TxStatus transmit(Endpoint& from, const can::CanFrame& frame);
  void detach(Endpoint& endpoint);

  InProcessBusParams params_;
  Clock clock_;
  std::mutex mutex_;
  std::condition_variable arrived_;
  std::vector<Endpoint*> endpoints_;
  std::uint64_t wire_free_at_us_ = 0;
  std::mt19937_64 rng_;
  std::uniform_real_distribution<double> uniform_{0.0, 1.0};
};

}  // namespace axisbench::transport
