#include "axisbench/transport/inprocess_bus.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <random>
#include <stdexcept>
#include <thread>

#include <boost/lockfree/spsc_queue.hpp>

namespace axisbench::transport {

std::uint32_t frame_bits(std::uint8_t dlc) {
  const std::uint32_t payload_bits = 8u * std::min<std::uint32_t>(dlc, 8);
  const std::uint32_t stuffable = 54u + payload_bits;  // SOF .. CRC of an extended frame
  return 67u + payload_bits + (stuffable - 1u) / 4u + 3u;
}

// One direction between two endpoints: its only producer is the sender's owner thread, its
// only consumer the receiver's.
struct InProcessBus::Lane {
  explicit Lane(std::size_t capacity) : queue(capacity) {}
  void push(const can::CanFrame& frame) {
    if (!queue.push(frame)) dropped.fetch_add(1, std::memory_order_relaxed);
  }
  boost::lockfree::spsc_queue<can::CanFrame> queue;
  std::atomic<std::uint64_t> dropped{0};  // receiver overflow, counted by the producer
};

class InProcessBus::Endpoint final : public Transport {
 public:
  Endpoint(InProcessBus& bus, std::string name, std::size_t slot)
      : bus_(bus), name_(std::move(name)), slot_(slot), rng_(bus.params().seed + slot) {}
  ~Endpoint() override { bus_.detach(slot_); }

  TxStatus send(const can::CanFrame& frame) override { return bus_.transmit(*this, frame); }

  std::size_t receive(std::span<can::CanFrame> out) override {
    const std::uint64_t now = bus_.now_us();
    const std::size_t slots = bus_.slots_used_.load(std::memory_order_acquire);
    std::size_t n = 0;
    while (n < out.size()) {
      Lane* next = nullptr;  // the lane whose first frame arrived first (and has arrived)
      for (std::size_t from = 0; from < slots; ++from) {
        Lane* l = bus_.lane(slot_, from);
        if (l == nullptr || l->queue.read_available() == 0) continue;
        const std::uint64_t t = l->queue.front().timestamp_us;
        if (t <= now && (next == nullptr || t < next->queue.front().timestamp_us)) next = l;
      }
      if (next == nullptr) break;
      out[n++] = next->queue.front();
      next->queue.pop();
    }
    counters_.rx_frames += n;
    return n;
  }

  // Polls rather than waiting on a condition variable: a notifying sender would have to take
  // its mutex. In-process traffic is emulation and tests; 100 us slices are plenty.
  bool wait_readable(std::chrono::microseconds timeout) override {
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    while (!ready()) {
      const auto left = deadline - std::chrono::steady_clock::now();
      if (left <= std::chrono::steady_clock::duration::zero()) return false;
      std::this_thread::sleep_for(
          std::min<std::chrono::steady_clock::duration>(left, std::chrono::microseconds(100)));
    }
    return true;
  }

  const TransportCounters& counters() const override {
    std::uint64_t dropped = 0;
    const std::size_t slots = bus_.slots_used_.load(std::memory_order_acquire);
    for (std::size_t from = 0; from < slots; ++from) {
      if (const Lane* l = bus_.lane(slot_, from))
        dropped += l->dropped.load(std::memory_order_relaxed);
    }
    counters_.rx_dropped = dropped;
    return counters_;
  }
  BusState bus_state() const override { return BusState::kActive; }
  const std::string& name() const override { return name_; }

  std::size_t slot() const { return slot_; }
  TransportCounters& mutable_counters() { return counters_; }
  bool drop_next(double probability) { return uniform_(rng_) < probability; }

 private:
  bool ready() const {
    const std::uint64_t now = bus_.now_us();
    const std::size_t slots = bus_.slots_used_.load(std::memory_order_acquire);
    for (std::size_t from = 0; from < slots; ++from) {
      const Lane* l = bus_.lane(slot_, from);
      if (l != nullptr && l->queue.read_available() > 0 && l->queue.front().timestamp_us <= now)
        return true;
    }
    return false;
  }

  InProcessBus& bus_;
  std::string name_;
  std::size_t slot_;
  // All written by the owner thread only; rx_dropped is refreshed from the lanes on reading.
  mutable TransportCounters counters_;
  std::mt19937_64 rng_;
  std::uniform_real_distribution<double> uniform_{0.0, 1.0};
};

InProcessBus::InProcessBus(const InProcessBusParams& params, Clock clock)
    : params_(params),
      clock_(std::move(clock)),
      drop_probability_(std::clamp(params.drop_probability, 0.0, 1.0)) {}

InProcessBus::~InProcessBus() = default;

std::unique_ptr<Transport> InProcessBus::endpoint(const std::string& name) {
  std::lock_guard lock(attach_mutex_);
  const std::size_t slot = slots_used_.load(std::memory_order_relaxed);
  if (slot >= kMaxEndpoints) {
    throw std::length_error("in-process bus: more than " + std::to_string(kMaxEndpoints) +
                            " endpoints");
  }
  for (std::size_t other = 0; other < slot; ++other) {
    if (!attached_[other].load(std::memory_order_relaxed)) continue;
    for (auto [to, from] : {std::pair{slot, other}, std::pair{other, slot}}) {
      owned_.push_back(std::make_unique<Lane>(params_.rx_capacity));
      lanes_[to][from].store(owned_.back().get(), std::memory_order_release);
    }
  }
  auto e = std::make_unique<Endpoint>(*this, name, slot);
  attached_[slot].store(true, std::memory_order_release);
  slots_used_.store(slot + 1, std::memory_order_release);
  return e;
}

void InProcessBus::detach(std::size_t slot) {
  std::lock_guard lock(attach_mutex_);
  // Its lanes stay (a sender may be pushing into one right now); they go with the bus.
  attached_[slot].store(false, std::memory_order_release);
}

void InProcessBus::set_drop_probability(double probability) {
  drop_probability_.store(std::clamp(probability, 0.0, 1.0), std::memory_order_relaxed);
}

TxStatus InProcessBus::transmit(Endpoint& from, const can::CanFrame& frame) {
  auto& counters = from.mutable_counters();
  const std::uint64_t now = clock_();
  const auto wire_us =
      static_cast<std::uint64_t>(std::ceil(frame_bits(frame.dlc) * 1e6 / params_.bitrate));
  // Reserve the wire: from when it is free (or now) for this frame's bit time.
  std::uint64_t free_at = wire_free_at_us_.load(std::memory_order_acquire);
  std::uint64_t end = 0;
  for (;;) {
    const std::uint64_t start = std::max(now, free_at);
    if (start - now > params_.tx_queue_limit_us) {
      ++counters.tx_queue_full;
      return TxStatus::kQueueFull;
    }
    end = start + wire_us;
    if (wire_free_at_us_.compare_exchange_weak(free_at, end, std::memory_order_acq_rel,
                                               std::memory_order_acquire))
      break;
  }
  ++counters.tx_frames;
  const double drop = drop_probability_.load(std::memory_order_relaxed);
  if (drop > 0.0 && from.drop_next(drop)) {
    ++counters.injected_drops;
    return TxStatus::kOk;  // lost on the wire: the sender cannot know
  }
  can::CanFrame arriving = frame;
  arriving.timestamp_us = end + params_.latency_us;
  const std::size_t slots = slots_used_.load(std::memory_order_acquire);
  for (std::size_t to = 0; to < slots; ++to) {
    if (to == from.slot() || !attached_[to].load(std::memory_order_acquire)) continue;
    if (Lane* l = lane(to, from.slot())) l->push(arriving);
  }
  return TxStatus::kOk;
}

}  // namespace axisbench::transport
