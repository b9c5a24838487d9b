// The in-process bus: SocketCAN's semantics (every other endpoint receives, in order, stamped),
// wire time at the bitrate, backlog refused as a full tx queue, latency and drop injection.

#include <gtest/gtest.h>

#include "axisbench/transport/inprocess_bus.hpp"

namespace axisbench::transport {
namespace {

struct VirtualClock {
  std::uint64_t now = 1000;
  Clock fn() {
    return [this] { return now; };
  }
};

can::CanFrame frame(std::uint32_t id, std::uint8_t dlc = 8) {
  can::CanFrame f;
  f.id = id;
  f.dlc = dlc;
  f.data[0] = static_cast<std::uint8_t>(id);
  return f;
}

TEST(InProcessBus, EveryOtherEndpointReceivesInOrderButNotTheSender) {
  VirtualClock clock;
  InProcessBus bus({}, clock.fn());
  auto a = bus.endpoint("a"), b = bus.endpoint("b"), c = bus.endpoint("c");
  ASSERT_EQ(a->send(frame(1)), TxStatus::kOk);
  ASSERT_EQ(a->send(frame(2)), TxStatus::kOk);
  std::array<can::CanFrame, 8> out;
  EXPECT_EQ(b->receive(out), 0u);  // still on the wire
  clock.now += 1000;
  ASSERT_EQ(b->receive(out), 2u);
  EXPECT_EQ(out[0].id, 1u);
  EXPECT_EQ(out[1].id, 2u);
  EXPECT_GT(out[1].timestamp_us, out[0].timestamp_us);
  EXPECT_EQ(c->receive(out), 2u);
  EXPECT_EQ(a->receive(out), 0u);
  EXPECT_EQ(a->counters().tx_frames, 2u);
  EXPECT_EQ(b->counters().rx_frames, 2u);
}

TEST(InProcessBus, FramesTakeTheirBitTimeAndLatency) {
  VirtualClock clock;
  InProcessBusParams params;
  params.latency_us = 300;
  InProcessBus bus(params, clock.fn());
  auto a = bus.endpoint("a"), b = bus.endpoint("b");
  a->send(frame(7, 8));
  std::array<can::CanFrame, 1> out;
  ASSERT_FALSE(b->wait_readable(std::chrono::microseconds(0)));
  clock.now += 1000;
  ASSERT_EQ(b->receive(out), 1u);
  // 8 data bytes, extended: 131 bits + stuffing + intermission ~ 163 us at 1 Mbit/s.
  EXPECT_EQ(out[0].timestamp_us, 1000u + frame_bits(8) + 300u);
  EXPECT_GT(frame_bits(8), 130u);
  EXPECT_LT(frame_bits(8), 170u);
}

TEST(InProcessBus, BacklogBeyondTheQueueLimitIsRefusedAndCounted) {
  VirtualClock clock;
  InProcessBusParams params;
  params.tx_queue_limit_us = 1000;
  InProcessBus bus(params, clock.fn());
  auto a = bus.endpoint("a"), b = bus.endpoint("b");
  int accepted = 0, refused = 0;
  for (int i = 0; i < 50; ++i) {
    (a->send(frame(static_cast<std::uint32_t>(i))) == TxStatus::kOk ? accepted : refused)++;
  }
  EXPECT_GT(refused, 0);
  EXPECT_EQ(a->counters().tx_queue_full, static_cast<std::uint64_t>(refused));
  EXPECT_EQ(a->counters().tx_frames, static_cast<std::uint64_t>(accepted));
  // About 1 ms of frames fit: 1000 / 163 + 1.
  EXPECT_NEAR(accepted, 7, 1);
}

TEST(InProcessBus, DropInjectionLosesFramesForEveryoneAndCountsThem) {
  VirtualClock clock;
  InProcessBusParams params;
  params.drop_probability = 0.25;
  params.tx_queue_limit_us = 1'000'000;
  InProcessBus bus(params, clock.fn());
  auto a = bus.endpoint("a"), b = bus.endpoint("b");
  for (int i = 0; i < 2000; ++i) a->send(frame(5));
  clock.now += 1'000'000;
  std::array<can::CanFrame, 4096> out;
  const std::size_t got = b->receive(out);
  EXPECT_EQ(got + a->counters().injected_drops, 2000u);
  EXPECT_NEAR(static_cast<double>(a->counters().injected_drops), 500.0, 80.0);
}

TEST(InProcessBus, ReceiverOverflowIsCounted) {
  VirtualClock clock;
  InProcessBusParams params;
  params.rx_capacity = 10;
  params.tx_queue_limit_us = 1'000'000;
  InProcessBus bus(params, clock.fn());
  auto a = bus.endpoint("a"), b = bus.endpoint("b");
  for (int i = 0; i < 15; ++i) a->send(frame(1));
  EXPECT_EQ(b->counters().rx_dropped, 5u);
}

}  // namespace
}  // namespace axisbench::transport
