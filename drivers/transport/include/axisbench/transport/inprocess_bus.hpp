#pragma once
// An in-process CAN bus with several endpoints and SocketCAN's semantics: a frame sent on one
// endpoint reaches every other endpoint (not itself), in order, stamped with its arrival time.
// It models the wire: frames take their bit time at the configured bitrate, a backlog longer
// than the tx queue limit refuses writes (as ENOBUFS does on a congested bus), and optional
// latency and seeded frame drops inject faults. Time comes from an injected clock, so the same
// bus serves real-time runs and virtual-clock tests.
//
// Lock-free hand-off (the control loop shares this bus with the emulator's thread, and must
// never wait for a lock that thread holds): send() and receive() take no lock. Every ordered
// pair of endpoints has its own single-producer single-consumer queue (a "lane",
// boost::lockfree::spsc_queue), the wire's busy-until time is one atomic updated by
// compare-and-swap, and each endpoint's drop injection has its own generator. A sender's CAS
// can only be retried because another send completed its own, so send() is lock-free in the
// strict sense: no thread stopped anywhere inside the bus stops another. Only endpoint() and
// the endpoint's destructor take a mutex (attaching, not the per-frame path).
//
// Threads: each endpoint is used by one thread at a time (its owner: send, receive,
// wait_readable, counters); different endpoints may be used concurrently from different
// threads. The clock must be callable from all of them at once.
//
// Order: the frames of one sender arrive in the order it sent them; receive() merges the lanes
// of several senders by arrival stamp. (Two senders racing for the wire within the same few
// hundred nanoseconds can be received in the other order if the later one's frame is visible
// first; the built-in target has two endpoints, hence one lane per direction, and never does.)

#include <array>
#include <atomic>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "axisbench/transport/transport.hpp"

namespace axisbench::transport {

struct InProcessBusParams {
  double bitrate = 1e6;                    ///< bit/s, for each frame's time on the wire
  std::uint64_t latency_us = 0;            ///< extra delay from end of frame to arrival
  double drop_probability = 0.0;           ///< chance that a frame is lost for every receiver
  std::uint64_t tx_queue_limit_us = 5000;  ///< backlog beyond which send() refuses (queue full)
  std::size_t rx_capacity = 4096;          ///< frames each lane can hold before overflowing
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
  /// Endpoints one bus can have over its lifetime (slots are not reused after a detach).
  static constexpr std::size_t kMaxEndpoints = 16;

  InProcessBus(const InProcessBusParams& params, Clock clock);
  ~InProcessBus();
  InProcessBus(const InProcessBus&) = delete;
  InProcessBus& operator=(const InProcessBus&) = delete;

  /// A new endpoint on the bus; the bus must outlive it. Thread-safe (takes the attach mutex,
  /// allocates its lanes: rx_capacity frames from and to every endpoint attached). Throws
  /// std::length_error past kMaxEndpoints.
  std::unique_ptr<Transport> endpoint(const std::string& name);

  /// Changes the drop injection at run time (the emulator's `drop:PROB` fault). Lock-free.
  void set_drop_probability(double probability);
  double drop_probability() const { return drop_probability_.load(std::memory_order_relaxed); }

  std::uint64_t now_us() const { return clock_(); }
  /// The parameters the bus was built with (drop_probability: see drop_probability()).
  const InProcessBusParams& params() const { return params_; }

 private:
  struct Lane;
  class Endpoint;
  friend class Endpoint;
  TxStatus transmit(Endpoint& from, const can::CanFrame& frame);
  void detach(std::size_t slot);
  Lane* lane(std::size_t to, std::size_t from) const {
    return lanes_[to][from].load(std::memory_order_acquire);
  }

  const InProcessBusParams params_;
  const Clock clock_;
  std::atomic<double> drop_probability_;
  std::atomic<std::uint64_t> wire_free_at_us_{0};
  std::atomic<std::size_t> slots_used_{0};
  std::array<std::atomic<bool>, kMaxEndpoints> attached_{};
  // lanes_[to][from]: the frames `from` sent that `to` has not received yet. Written (once per
  // pair) under attach_mutex_, before either endpoint of the pair can see the other.
  std::array<std::array<std::atomic<Lane*>, kMaxEndpoints>, kMaxEndpoints> lanes_{};
  std::mutex attach_mutex_;                   // endpoint() and detach() only
  std::vector<std::unique_ptr<Lane>> owned_;  // the lanes, freed with the bus
};

}  // namespace axisbench::transport
