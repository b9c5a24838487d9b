// Receive side: every rejection is checked to be refused AND counted under its reason.
// Frames are produced by split_transfer(), whose output equals pydronecan's and libcanard's
// (test_transport.cpp); the golden RawIMU frames below come from pydronecan directly.
#include <array>
#include <cstdint>
#include <random>
#include <stdexcept>
#include <vector>

#include <gtest/gtest.h>

#include "axisbench/dronecan/messages.hpp"
#include "axisbench/dronecan/reassembly.hpp"
#include "test_util.hpp"

namespace axisbench::dronecan {
namespace {

using testing::hex;
using testing::unhex;

std::vector<can::CanFrame> split(const DataType& type, std::uint8_t source, std::uint8_t tid,
                                 const std::vector<std::uint8_t>& payload, std::uint64_t t0 = 1000,
                                 std::uint64_t dt = 100) {
  std::array<can::CanFrame, 32> out{};
  OutgoingTransfer t{type.id, type.signature, kPriorityMedium, source, tid, 0};
  const SplitResult r = split_transfer(t, payload, out);
  EXPECT_EQ(r.status, SplitStatus::kOk);
  std::vector<can::CanFrame> frames(out.begin(), out.begin() + static_cast<long>(r.frames));
  for (std::size_t i = 0; i < frames.size(); ++i) frames[i].timestamp_us = t0 + i * dt;
  return frames;
}

std::vector<std::uint8_t> imu_payload(std::uint8_t seed, std::size_t size = 59) {
  std::vector<std::uint8_t> p(size);
  for (std::size_t i = 0; i < size; ++i) p[i] = static_cast<std::uint8_t>(seed * 31 + i);
  return p;
}

class ReassemblyTest : public ::testing::Test {
 protected:
  std::array<DataType, 4> types_ = bench_data_types();
  Reassembler rx_{types_};

  // Pushes frames; returns the transfers completed (payload copies).
  std::vector<std::vector<std::uint8_t>> feed(const std::vector<can::CanFrame>& frames) {
    std::vector<std::vector<std::uint8_t>> done;
    for (const auto& f : frames) {
      const RxResult r = rx_.push(f);
      if (r.status == RxStatus::kTransfer)
        done.emplace_back(r.transfer.payload.begin(), r.transfer.payload.end());
    }
    return done;
  }
};

TEST_F(ReassemblyTest, GoldenRawImuFromPydronecan) {
  const testing::GoldenFrame golden[] = {
      {0x1003EB3C, "e76dcdab89674592"}, {0x1003EB3C, "23010ad7a33b0032"},
      {0x1003EB3C, "3000b8003f0ad712"}, {0x1003EB3C, "233a0ad723bb2932"},
      {0x1003EB3C, "5c0f3c000000b412"}, {0x1003EB3C, "e8486f12833a0a32"},
      {0x1003EB3C, "d7a3bac3f5483d12"}, {0x1003EB3C, "1f211f211f250032"},
      {0x1003EB3C, "380038003c52"}};
  RxResult last;
  std::uint64_t t = 5000;
  for (const auto& g : golden) {
    last = rx_.push(testing::to_frame(g, t += 250));
    if (&g != &golden[8]) {
      EXPECT_EQ(last.status, RxStatus::kAccepted);
    }
  }
  ASSERT_EQ(last.status, RxStatus::kTransfer);
  EXPECT_EQ(last.transfer.data_type_id, 1003);
  EXPECT_EQ(last.transfer.source_node, 60);
  EXPECT_EQ(last.transfer.priority, 16);
  EXPECT_EQ(last.transfer.transfer_id, 18);
  EXPECT_EQ(last.transfer.frame_count, 9U);
  EXPECT_EQ(last.transfer.timestamp_us, 5250U);
  EXPECT_EQ(last.transfer.last_frame_us, 7250U);
  EXPECT_EQ(last.transfer.type->name, "uavcan.equipment.ahrs.RawIMU");
  EXPECT_EQ(hex(last.transfer.payload),
            "cdab89674523010ad7a33b003000b8003f0ad7233a0ad723bb295c0f3c000000b4e8486f12833a0ad7a3b"
            "ac3f5483d1f211f211f2500380038003c");
  RawImu imu;
  EXPECT_EQ(decode(last.transfer.payload, imu), DecodeStatus::kOk);
  EXPECT_EQ(imu.covariance_count, 6);
  EXPECT_EQ(rx_.counters().transfers, 1U);
  EXPECT_EQ(rx_.counters().multi_frame_transfers, 1U);
  EXPECT_EQ(rx_.counters().rejected(), 0U);
  EXPECT_EQ(rx_.transfers_in_progress(), 0U);
}

TEST_F(ReassemblyTest, SingleFrameTransfer) {
  const auto frames = split(NodeStatus::kType, 42, 7, unhex("3930000055efbe"));
  ASSERT_EQ(frames.size(), 1U);
  const RxResult r = rx_.push(frames[0]);
  ASSERT_EQ(r.status, RxStatus::kTransfer);
  EXPECT_EQ(hex(r.transfer.payload), "3930000055efbe");
  EXPECT_EQ(r.transfer.frame_count, 1U);
  EXPECT_EQ(rx_.counters().single_frame_transfers, 1U);
}

TEST_F(ReassemblyTest, WrongToggleIsRejectedAndCounted) {
  auto frames = split(RawImu::kType, 60, 3, imu_payload(1));
  frames[2].data[frames[2].dlc - 1] ^= 0x20;  // flip the toggle of the third frame
  EXPECT_TRUE(feed(frames).empty());
  EXPECT_GE(rx_.counters().wrong_toggle, 1U);
  EXPECT_EQ(rx_.counters().transfers, 0U);
}

TEST_F(ReassemblyTest, RepeatedFrameIsDroppedAndTransferStillCompletes) {
  auto frames = split(RawImu::kType, 60, 3, imu_payload(2));
  frames.insert(frames.begin() + 3, frames[2]);  // duplicate frame 2: toggle out of sequence
  const auto done = feed(frames);
  ASSERT_EQ(done.size(), 1U);
  EXPECT_EQ(done[0], imu_payload(2));
  EXPECT_EQ(rx_.counters().wrong_toggle, 1U);
}

TEST_F(ReassemblyTest, WrongTransferIdIsRejectedAndCounted) {
  auto frames = split(RawImu::kType, 60, 3, imu_payload(1));
  auto other = split(RawImu::kType, 60, 4, imu_payload(1));
  frames[1] = other[1];  // a continuation carrying another transfer id
  EXPECT_EQ(rx_.push(frames[0]).status, RxStatus::kAccepted);
  const RxResult r = rx_.push(frames[1]);
  EXPECT_EQ(r.status, RxStatus::kRejected);
  EXPECT_EQ(r.reject, RxReject::kUnexpectedTransferId);
  EXPECT_EQ(rx_.counters().unexpected_transfer_id, 1U);
}

TEST_F(ReassemblyTest, DuplicateTransferIsRejectedAsUnexpectedTransferId) {
  const auto frames = split(RawImu::kType, 60, 9, imu_payload(3));
  ASSERT_EQ(feed(frames).size(), 1U);
  auto again = frames;  // the same transfer replayed
  for (auto& f : again) f.timestamp_us += 10'000;
  EXPECT_TRUE(feed(again).empty());
  EXPECT_EQ(rx_.counters().unexpected_transfer_id, 1U);  // its start frame
  EXPECT_EQ(rx_.counters().missed_start, again.size() - 1);
  // The next transfer id is accepted again.
  EXPECT_EQ(feed(split(RawImu::kType, 60, 10, imu_payload(4), 30'000)).size(), 1U);
}

TEST_F(ReassemblyTest, BadCrcIsRejectedAndCounted) {
  auto frames = split(RawImu::kType, 60, 5, imu_payload(5));
  frames[3].data[1] ^= 0x01;  // corrupt one payload bit
  EXPECT_TRUE(feed(frames).empty());
  EXPECT_EQ(rx_.counters().bad_crc, 1U);
  auto crc = split(EscStatus::kType, 21, 0, unhex("070000001a4c00c1d95cc7cfdb8c"));
  crc[0].data[0] ^= 0xFF;  // corrupt the CRC itself
  EXPECT_TRUE(feed(crc).empty());
  EXPECT_EQ(rx_.counters().bad_crc, 2U);
  EXPECT_EQ(rx_.transfers_in_progress(), 0U);
}

TEST_F(ReassemblyTest, MissingMiddleFrameFailsCountedAsToggleThenCrc) {
  auto frames = split(RawImu::kType, 60, 6, imu_payload(6));
  ASSERT_EQ(frames.size(), 9U);
  frames.erase(frames.begin() + 4);  // lose one frame in the middle
  EXPECT_TRUE(feed(frames).empty());
  // The frame right after the gap has the wrong toggle; the next ones line up again (a lost
  // pair of frames would go unnoticed here), so the CRC is what finally rejects the transfer.
  EXPECT_EQ(rx_.counters().wrong_toggle, 1U);
  EXPECT_EQ(rx_.counters().bad_crc, 1U);
}

TEST_F(ReassemblyTest, MissingLastFrameTimesOut) {
  auto frames = split(RawImu::kType, 60, 6, imu_payload(6));
  frames.pop_back();
  EXPECT_TRUE(feed(frames).empty());
  EXPECT_EQ(rx_.transfers_in_progress(), 1U);
  rx_.expire(frames.back().timestamp_us + 2'000'000);  // exactly the timeout: not yet
  EXPECT_EQ(rx_.counters().timeout, 0U);
  rx_.expire(frames.back().timestamp_us + 2'000'001);
  EXPECT_EQ(rx_.counters().timeout, 1U);
  EXPECT_EQ(rx_.transfers_in_progress(), 0U);
}

TEST_F(ReassemblyTest, ExpireForgetsEachStalledTransferAtItsOwnDeadline) {
  // Two transfers stall, the second 1.5 s after the first: expire() (which skips its scan while
  // no session can be stale) must still take each at its own deadline, and a session touched
  // again after a scan must not be forgotten early.
  auto first = split(RawImu::kType, 60, 1, imu_payload(1), 1000, 100);
  auto second = split(RawImu::kType, 61, 1, imu_payload(2), 1'500'000, 100);
  first.pop_back();
  second.pop_back();
  const std::uint64_t first_last = first.back().timestamp_us;
  const std::uint64_t second_last = second.back().timestamp_us;
  EXPECT_TRUE(feed(first).empty());
  rx_.expire(first_last + 1'000'000);  // a scan that finds nothing stale
  EXPECT_TRUE(feed(second).empty());
  ASSERT_EQ(rx_.transfers_in_progress(), 2U);
  rx_.expire(first_last + 2'000'000);
  EXPECT_EQ(rx_.counters().timeout, 0U);
  rx_.expire(first_last + 2'000'001);
  EXPECT_EQ(rx_.counters().timeout, 1U);
  EXPECT_EQ(rx_.transfers_in_progress(), 1U);
  rx_.expire(second_last + 2'000'000);
  EXPECT_EQ(rx_.counters().timeout, 1U);
  rx_.expire(second_last + 2'000'001);
  EXPECT_EQ(rx_.counters().timeout, 2U);
  EXPECT_EQ(rx_.transfers_in_progress(), 0U);
}

TEST_F(ReassemblyTest, MissingFirstFrameIsMissedStart) {
  auto frames = split(RawImu::kType, 60, 6, imu_payload(6));
  frames.erase(frames.begin());
  EXPECT_TRUE(feed(frames).empty());
  EXPECT_EQ(rx_.counters().missed_start, frames.size());
}

TEST_F(ReassemblyTest, StaleTransferTimesOutWhenItsSessionIsTouchedAgain) {
  auto frames = split(RawImu::kType, 60, 1, imu_payload(7), 1000, 100);
  // The sender pauses 2.5 s in the middle (timeout 2 s): the rest arrives too late.
  for (std::size_t i = 4; i < frames.size(); ++i) frames[i].timestamp_us += 2'500'000;
  EXPECT_TRUE(feed(frames).empty());
  EXPECT_EQ(rx_.counters().timeout, 1U);
  EXPECT_EQ(rx_.counters().missed_start, frames.size() - 4);
}

TEST_F(ReassemblyTest, ConfigurableTimeout) {
  const auto types = bench_data_types();
  Reassembler fast(types, {.transfer_timeout_us = 1000, .max_sessions = 4});
  auto frames = split(RawImu::kType, 60, 1, imu_payload(7), 0, 600);
  for (const auto& f : frames) fast.push(f);
  EXPECT_EQ(fast.counters().transfers, 1U);  // 600 us between frames is fine
  frames = split(RawImu::kType, 60, 2, imu_payload(7), 100'000, 1500);
  for (const auto& f : frames) fast.push(f);
  EXPECT_EQ(fast.counters().transfers, 1U);
  EXPECT_EQ(fast.counters().timeout, 1U);
}

TEST_F(ReassemblyTest, InterleavedNodesAndTypes) {
  const auto a = split(RawImu::kType, 60, 1, imu_payload(1), 1000, 100);
  const auto b = split(RawImu::kType, 61, 1, imu_payload(2), 1010, 100);
  const auto c = split(EscStatus::kType, 21, 4, unhex("070000001a4c00c1d95cc7cfdb8c"), 1020, 100);
  const auto d = split(RawImu::kType, 62, 30, imu_payload(3, 47), 1030, 100);
  std::vector<can::CanFrame> all;
  for (std::size_t i = 0; i < 9; ++i) {
    for (const auto* v : {&a, &b, &c, &d}) {
      if (i < v->size()) all.push_back((*v)[i]);
    }
  }
  std::vector<std::pair<std::uint8_t, std::vector<std::uint8_t>>> done;
  for (const auto& f : all) {
    const RxResult r = rx_.push(f);
    ASSERT_NE(r.status, RxStatus::kRejected) << to_string(r.reject);
    if (r.status == RxStatus::kTransfer) {
      done.emplace_back(
          r.transfer.source_node,
          std::vector<std::uint8_t>(r.transfer.payload.begin(), r.transfer.payload.end()));
    }
  }
  ASSERT_EQ(done.size(), 4U);
  EXPECT_EQ(done[0].first, 21);  // the 3-frame EscStatus completes first
  EXPECT_EQ(hex(done[0].second), "070000001a4c00c1d95cc7cfdb8c");
  EXPECT_EQ(done[1].first, 62);
  EXPECT_EQ(done[1].second, imu_payload(3, 47));
  EXPECT_EQ(done[2].first, 60);
  EXPECT_EQ(done[2].second, imu_payload(1));
  EXPECT_EQ(done[3].first, 61);
  EXPECT_EQ(done[3].second, imu_payload(2));
  EXPECT_EQ(rx_.counters().rejected(), 0U);
}

TEST_F(ReassemblyTest, NewStartInterruptsTransferInProgress) {
  auto first = split(RawImu::kType, 60, 1, imu_payload(1));
  auto second = split(RawImu::kType, 60, 2, imu_payload(2), 2000);
  rx_.push(first[0]);
  rx_.push(first[1]);
  EXPECT_EQ(feed(second).size(), 1U);
  EXPECT_EQ(rx_.counters().interrupted, 1U);
}

TEST_F(ReassemblyTest, FramesOutsideTheCodecAreCountedByReason) {
  const auto ns = split(NodeStatus::kType, 42, 7, unhex("3930000055efbe"))[0];
  auto expect_reject = [&](can::CanFrame f, RxReject why) {
    const std::uint64_t before = rx_.counters().count(why);
    const RxResult r = rx_.push(f);
    EXPECT_EQ(r.status, RxStatus::kRejected);
    EXPECT_EQ(r.reject, why) << to_string(r.reject);
    EXPECT_EQ(rx_.counters().count(why), before + 1) << to_string(why);
  };
  can::CanFrame f = ns;
  f.extended = false;
  f.id = 0x123;
  expect_reject(f, RxReject::kNotExtended);
  f = ns;
  f.dlc = 0;
  expect_reject(f, RxReject::kEmptyFrame);
  f = ns;
  f.id |= 0x80;  // service bit
  expect_reject(f, RxReject::kServiceFrame);
  f = ns;
  f.id &= ~0x7FU;  // source 0: anonymous
  expect_reject(f, RxReject::kAnonymous);
  f = ns;
  f.id = make_message_can_id(16, 1001, 42);  // not registered
  expect_reject(f, RxReject::kUnknownDataType);
  f = ns;
  f.data[f.dlc - 1] |= 0x20;  // single frame with toggle 1
  expect_reject(f, RxReject::kWrongToggle);
  auto multi = split(RawImu::kType, 60, 1, imu_payload(1));
  multi[0].dlc = 3;  // CRC and tail only
  multi[0].data[2] = multi[0].data[7];
  expect_reject(multi[0], RxReject::kShortFrame);
  f = ns;
  f.id = make_message_can_id(16, NodeStatus::kType.id, 43);
  std::bitset<128> only42;
  only42.set(42);
  rx_.set_source_filter(only42);
  expect_reject(f, RxReject::kSourceFiltered);
  EXPECT_EQ(rx_.push(ns).status, RxStatus::kTransfer);
  EXPECT_EQ(rx_.counters().rejected(), 8U);
  EXPECT_EQ(rx_.counters().frames, 9U);
}

TEST_F(ReassemblyTest, TooLongPayloadIsRejected) {
  // EscStatus allows 14 bytes; a 20-byte transfer of that id overflows at its third frame.
  const auto frames = split(EscStatus::kType, 21, 0, std::vector<std::uint8_t>(20, 0x55));
  EXPECT_TRUE(feed(frames).empty());
  EXPECT_EQ(rx_.counters().too_long, 1U);
  EXPECT_EQ(rx_.transfers_in_progress(), 0U);
  // Single frame longer than the type allows (NodeStatus: 7 bytes max) cannot happen on
  // classic CAN; check a small type instead.
  const std::array<DataType, 1> tiny{DataType{500, 1, 2, "tiny"}};
  Reassembler rx(tiny);
  const auto one = split(tiny[0], 5, 0, {1, 2, 3});
  EXPECT_EQ(rx.push(one[0]).reject, RxReject::kTooLong);
  EXPECT_EQ(rx.counters().too_long, 1U);
}

TEST_F(ReassemblyTest, NoFreeSlotWhenEverySessionIsBusy) {
  const auto types = bench_data_types();
  Reassembler small(types, {.transfer_timeout_us = 2'000'000, .max_sessions = 2});
  const auto a = split(RawImu::kType, 60, 1, imu_payload(1));
  const auto b = split(RawImu::kType, 61, 1, imu_payload(1));
  const auto c = split(RawImu::kType, 62, 1, imu_payload(1));
  small.push(a[0]);
  small.push(b[0]);
  EXPECT_EQ(small.push(c[0]).reject, RxReject::kNoFreeSlot);
  EXPECT_EQ(small.counters().no_free_slot, 1U);
  for (std::size_t i = 1; i < a.size(); ++i) small.push(a[i]);
  EXPECT_EQ(small.counters().transfers, 1U);
  // a's session is idle now and is reused for node 62.
  std::size_t done = 0;
  for (const auto& f : c) done += small.push(f).status == RxStatus::kTransfer ? 1 : 0;
  EXPECT_EQ(done, 1U);
}

TEST_F(ReassemblyTest, RandomTrafficFromSeveralNodesAllArrives) {
  std::mt19937 rng(99);
  struct Stream {
    std::vector<can::CanFrame> frames;
    std::size_t next = 0;
  };
  std::vector<Stream> streams;
  std::vector<std::vector<std::uint8_t>> expected;
  for (std::uint8_t node = 1; node <= 8; ++node) {
    for (std::uint8_t k = 0; k < 5; ++k) {
      const auto p = imu_payload(static_cast<std::uint8_t>(node * 7 + k), 47 + 2 * (rng() % 37));
      expected.push_back(p);
      streams.push_back({split(RawImu::kType, node, k, p), 0});
    }
  }
  // Each node sends its transfers in order; nodes interleave randomly.
  std::vector<std::size_t> cursor(8, 0);
  std::size_t delivered = 0;
  std::uint64_t t = 0;
  while (true) {
    std::vector<std::size_t> live;
    for (std::size_t n = 0; n < 8; ++n) {
      if (cursor[n] < 5) live.push_back(n);
    }
    if (live.empty()) break;
    const std::size_t n = live[rng() % live.size()];
    Stream& s = streams[n * 5 + cursor[n]];
    can::CanFrame f = s.frames[s.next++];
    f.timestamp_us = t += 50;
    const RxResult r = rx_.push(f);
    ASSERT_NE(r.status, RxStatus::kRejected) << to_string(r.reject);
    if (r.status == RxStatus::kTransfer) {
      EXPECT_EQ(std::vector<std::uint8_t>(r.transfer.payload.begin(), r.transfer.payload.end()),
                expected[n * 5 + cursor[n]]);
      ++delivered;
    }
    if (s.next == s.frames.size()) ++cursor[n];
  }
  EXPECT_EQ(delivered, 40U);
}

TEST(ReassemblerConstruction, RejectsBadRegistrations) {
  const std::array<DataType, 2> dup{RawImu::kType, RawImu::kType};
  EXPECT_THROW(Reassembler{dup}, std::invalid_argument);
  EXPECT_THROW(Reassembler{std::span<const DataType>{}}, std::invalid_argument);
  const auto types = bench_data_types();
  EXPECT_THROW(Reassembler(types, {.transfer_timeout_us = 1, .max_sessions = 0}),
               std::invalid_argument);
}

TEST(RxCountersNames, CoverEveryReason) {
  RxCounters c;
  c.bad_crc = 3;
  c.timeout = 2;
  const auto named = c.named();
  EXPECT_EQ(named.front().first, "frames");
  bool found = false;
  for (auto [name, value] : named) {
    if (name == "bad_crc") found = value == 3;
  }
  EXPECT_TRUE(found);
  EXPECT_EQ(c.count(RxReject::kBadCrc), 3U);
  EXPECT_EQ(c.rejected(), 3U);  // timeouts are abandoned transfers, not rejected frames
  EXPECT_STREQ(to_string(RxReject::kUnexpectedTransferId), "unexpected_transfer_id");
}

}  // namespace
}  // namespace axisbench::dronecan
