// The in-process bus: SocketCAN's semantics (every other endpoint receives, in order, stamped),
// wire time at the bitrate, backlog refused as a full tx queue, latency and drop injection.

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <future>
#include <mutex>
#include <thread>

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

TEST(InProcessBus, SendersShareTheWireAndReceiversMergeByArrival) {
  VirtualClock clock;
  InProcessBus bus({}, clock.fn());
  auto a = bus.endpoint("a"), b = bus.endpoint("b"), c = bus.endpoint("c");
  ASSERT_EQ(a->send(frame(1)), TxStatus::kOk);
  ASSERT_EQ(b->send(frame(2)), TxStatus::kOk);  // waits for a's frame on the wire
  ASSERT_EQ(a->send(frame(3)), TxStatus::kOk);
  clock.now += 10'000;
  std::array<can::CanFrame, 8> out;
  ASSERT_EQ(c->receive(out), 3u);
  EXPECT_EQ(out[0].id, 1u);
  EXPECT_EQ(out[1].id, 2u);
  EXPECT_EQ(out[2].id, 3u);
  EXPECT_LT(out[0].timestamp_us, out[1].timestamp_us);
  EXPECT_LT(out[1].timestamp_us, out[2].timestamp_us);
  EXPECT_EQ(out[1].timestamp_us - out[0].timestamp_us, frame_bits(8));
  ASSERT_EQ(b->receive(out), 2u);  // a's two, not its own
  ASSERT_EQ(a->receive(out), 1u);
  EXPECT_EQ(out[0].id, 2u);
}

TEST(InProcessBus, ADetachedEndpointReceivesNothingAndOthersGoOn) {
  VirtualClock clock;
  InProcessBus bus({}, clock.fn());
  auto a = bus.endpoint("a"), b = bus.endpoint("b");
  { auto gone = bus.endpoint("gone"); }
  auto late = bus.endpoint("late");
  ASSERT_EQ(a->send(frame(4)), TxStatus::kOk);
  clock.now += 1000;
  std::array<can::CanFrame, 4> out;
  EXPECT_EQ(b->receive(out), 1u);
  EXPECT_EQ(late->receive(out), 1u);
}

// The loop's side (here "bench") must never wait for anything the other side ("rig", the
// emulator's thread) holds. The rig's thread is stopped inside its own send() and receive()
// (its clock call blocks, which is where the old bus held its mutex) for as long as the bench
// side needs: the bench side's send() and receive() still all return, and its frames arrive.
// Nothing here is timed; the bounded wait only turns a deadlock into a failure instead of a hang.
class BlockingClock {
 public:
  std::uint64_t now() {
    if (block_this_thread) {
      std::unique_lock lock(mutex_);
      ++blocked_;
      changed_.notify_all();
      changed_.wait(lock, [this] { return released_; });
    }
    return now_.load();
  }
  void wait_blocked(int n) {
    std::unique_lock lock(mutex_);
    changed_.wait(lock, [&] { return blocked_ >= n; });
  }
  void release() {
    std::lock_guard lock(mutex_);
    released_ = true;
    changed_.notify_all();
  }
  void advance(std::uint64_t us) { now_ += us; }
  static thread_local bool block_this_thread;

 private:
  std::atomic<std::uint64_t> now_{1000};
  std::mutex mutex_;
  std::condition_variable changed_;
  int blocked_ = 0;
  bool released_ = false;
};
thread_local bool BlockingClock::block_this_thread = false;

void bench_side_goes_on_while_rig_is_stopped_in(bool rig_in_send) {
  BlockingClock clock;
  InProcessBusParams params;
  params.tx_queue_limit_us = 1'000'000'000;  // the wire never refuses in this test
  InProcessBus bus(params, [&clock] { return clock.now(); });
  auto bench = bus.endpoint("bench"), rig = bus.endpoint("rig");
  ASSERT_EQ(rig->send(frame(9)), TxStatus::kOk);  // one frame for the bench to receive
  std::size_t rig_got = 0;                        // what the stopped receive() takes once released
  std::thread rig_thread([&] {
    BlockingClock::block_this_thread = true;
    std::array<can::CanFrame, 4> out;
    if (rig_in_send) {
      rig->send(frame(10));
    } else {
      rig_got = rig->receive(out);
    }
  });
  clock.wait_blocked(1);  // the rig's thread is now inside the bus, and stays there

  constexpr int kCalls = 1000;
  auto bench_side = std::async(std::launch::async, [&] {
    int sent = 0, received = 0;
    std::array<can::CanFrame, 4> out;
    for (int i = 0; i < kCalls; ++i) {
      if (bench->send(frame(static_cast<std::uint32_t>(100 + i % 50))) == TxStatus::kOk) ++sent;
      clock.advance(200);
      received += static_cast<int>(bench->receive(out));
    }
    return std::pair{sent, received};
  });
  const bool returned = bench_side.wait_for(std::chrono::seconds(60)) == std::future_status::ready;
  clock.release();
  rig_thread.join();
  ASSERT_TRUE(returned) << "the bench side blocked while the rig's thread was inside the bus";
  const auto [sent, received] = bench_side.get();
  EXPECT_EQ(sent, kCalls);
  EXPECT_EQ(received, 1);  // the rig's frame sent before it stopped
  EXPECT_EQ(bench->counters().tx_frames, static_cast<std::uint64_t>(kCalls));
  std::array<can::CanFrame, 2048> out;
  clock.advance(1'000'000'000);
  EXPECT_EQ(rig_got + rig->receive(out), static_cast<std::size_t>(kCalls));
}

TEST(InProcessBus, TheLoopSideNeverWaitsForASenderStoppedInsideTheBus) {
  bench_side_goes_on_while_rig_is_stopped_in(true);
}

TEST(InProcessBus, TheLoopSideNeverWaitsForAReceiverStoppedInsideTheBus) {
  bench_side_goes_on_while_rig_is_stopped_in(false);
}

}  // namespace
}  // namespace axisbench::transport
