#include "axisbench/transport/inprocess_bus.hpp"

#include <algorithm>
#include <cmath>

#include <boost/lockfree/spsc_queue.hpp>

namespace axisbench::transport {

std::uint32_t frame_bits(std::uint8_t dlc) {
  const std::uint32_t payload_bits = 8u * std::min<std::uint32_t>(dlc, 8);
  const std::uint32_t stuffable = 54u + payload_bits;  // SOF .. CRC of an extended frame
  return 67u + payload_bits + (stuffable - 1u) / 4u + 3u;
}

class InProcessBus::Endpoint final : public Transport {
 public:
  Endpoint(InProcessBus& bus, std::string name)
      : bus_(bus), name_(std::move(name)), queue_(bus.params().rx_capacity) {}
  ~Endpoint() override { bus_.detach(*this); }

  TxStatus send(const can::CanFrame& frame) override { return bus_.transmit(*this, frame); }

  std::size_t receive(std::span<can::CanFrame> out) override {
    const std::uint64_t now = bus_.now_us();
    std::size_t n = 0;
    while (n < out.size() && queue_.read_available() > 0 && queue_.front().timestamp_us <= now) {
      out[n++] = queue_.front();
      queue_.pop();
    }
    counters_.rx_frames += n;
    return n;
  }

  bool wait_readable(std::chrono::microseconds timeout) override {
    if (ready()) return true;
    if (timeout.count() <= 0) return false;
    std::unique_lock lock(bus_.mutex_);
    bus_.arrived_.wait_for(lock, timeout, [this] { return ready(); });
    return ready();
  }

  const TransportCounters& counters() const override { return counters_; }
  BusState bus_state() const override { return BusState::kActive; }
  const std::string& name() const override { return name_; }

  // Called by the bus with its mutex held: at most one producer at a time, as spsc_queue needs.
  void deliver(const can::CanFrame& frame) {
    if (!queue_.push(frame)) ++counters_.rx_dropped;
  }
  TransportCounters& mutable_counters() { return counters_; }

 private:
  bool ready() const {
    return queue_.read_available() > 0 && queue_.front().timestamp_us <= bus_.now_us();
  }

  InProcessBus& bus_;
  std::string name_;
  // rx_dropped is written by senders under the bus mutex, the rest by the owner.
  TransportCounters counters_;
  boost::lockfree::spsc_queue<can::CanFrame> queue_;
};

InProcessBus::InProcessBus(const InProcessBusParams& params, Clock clock)
    : params_(params), clock_(std::move(clock)), rng_(params.seed) {}

InProcessBus::~InProcessBus() = default;

std::unique_ptr<Transport> InProcessBus::endpoint(const std::string& name) {
  auto e = std::make_unique<Endpoint>(*this, name);
  std::lock_guard lock(mutex_);
  endpoints_.push_back(e.get());
  return e;
}

void InProcessBus::detach(Endpoint& endpoint) {
  std::lock_guard lock(mutex_);
  endpoints_.erase(std::remove(endpoints_.begin(), endpoints_.end(), &endpoint), endpoints_.end());
}

void InProcessBus::set_drop_probability(double probability) {
  std::lock_guard lock(mutex_);
  params_.drop_probability = std::clamp(probability, 0.0, 1.0);
}

TxStatus InProcessBus::transmit(Endpoint& from, const can::CanFrame& frame) {
  {
    std::lock_guard lock(mutex_);
    auto& counters = from.mutable_counters();
    const std::uint64_t now = clock_();
    const std::uint64_t start = std::max(now, wire_free_at_us_);
    if (start - now > params_.tx_queue_limit_us) {
      ++counters.tx_queue_full;
      return TxStatus::kQueueFull;
    }
    const auto wire_us =
        static_cast<std::uint64_t>(std::ceil(frame_bits(frame.dlc) * 1e6 / params_.bitrate));
    wire_free_at_us_ = start + wire_us;
    ++counters.tx_frames;
    if (params_.drop_probability > 0.0 && uniform_(rng_) < params_.drop_probability) {
      ++counters.injected_drops;
      return TxStatus::kOk;  // lost on the wire: the sender cannot know
    }
    can::CanFrame arriving = frame;
    arriving.timestamp_us = wire_free_at_us_ + params_.latency_us;
    for (Endpoint* e : endpoints_) {
      if (e != &from) e->deliver(arriving);
    }
  }
  arrived_.notify_all();
  return TxStatus::kOk;
}

}  // namespace axisbench::transport
