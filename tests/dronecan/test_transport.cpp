// CAN identifier, tail byte, transfer CRC and the transmit-side splitter.
//
// Golden frames: produced by pydronecan (github.com/dronecan/pydronecan at 08cda37, run from a
// scratch checkout outside the repo with the DSDL of github.com/dronecan/DSDL at b4653c7):
//   Transfer(payload=msg, source_node_id=src, transfer_id=tid, transfer_priority=prio)
//       .to_frames()  -> message_id and bytes of each frame,
// then fed, payload by payload, to libcanard's canardBroadcast() (canard.c at 601ed35) and the
// frames it queued compared: identical for every case below. libcanard's canardHandleRxFrame()
// also reassembled each set back into the original payload.
#include <array>
#include <cstdint>
#include <random>
#include <span>
#include <stdexcept>
#include <vector>

#include <gtest/gtest.h>

#include "axisbench/dronecan/messages.hpp"
#include "axisbench/dronecan/transport.hpp"
#include "test_util.hpp"

namespace axisbench::dronecan {
namespace {

using testing::GoldenFrame;
using testing::hex;
using testing::unhex;

TEST(CanId, MessageLayout) {
  // pydronecan: NodeStatus, priority 16, source 42 -> 0x1001552A.
  EXPECT_EQ(make_message_can_id(16, 341, 42), 0x1001552AU);
  EXPECT_EQ(make_message_can_id(8, 1030, 10), 0x0804060AU);
  EXPECT_EQ(make_message_can_id(31, 0xFFFF, 127), 0x1FFFFF7FU);  // bit 7 (service) stays 0
  const CanIdFields f = parse_can_id(0x1003EB3C);
  EXPECT_EQ(f.kind, TransferKind::kMessage);
  EXPECT_EQ(f.priority, 16);
  EXPECT_EQ(f.data_type_id, 1003);
  EXPECT_EQ(f.source_node, 60);
}

TEST(CanId, AnonymousAndService) {
  // Anonymous: source 0, discriminator in bits 23..10, 2-bit type id in 9..8.
  const CanIdFields a = parse_can_id((24U << 24U) | (0x1234U << 10U) | (1U << 8U));
  EXPECT_EQ(a.kind, TransferKind::kAnonymousMessage);
  EXPECT_EQ(a.discriminator, 0x1234);
  EXPECT_EQ(a.data_type_id, 1);
  // Service request: type 1 (GetNodeInfo), to node 5, from node 9.
  const std::uint32_t id = (30U << 24U) | (1U << 16U) | (1U << 15U) | (5U << 8U) | 0x80U | 9U;
  const CanIdFields s = parse_can_id(id);
  EXPECT_EQ(s.kind, TransferKind::kServiceRequest);
  EXPECT_EQ(s.data_type_id, 1);
  EXPECT_EQ(s.destination_node, 5);
  EXPECT_EQ(s.source_node, 9);
  EXPECT_EQ(parse_can_id(id & ~0x8000U).kind, TransferKind::kServiceResponse);
}

TEST(TailByte, Layout) {
  EXPECT_EQ(make_tail_byte(true, true, false, 7), 0xC7);
  EXPECT_EQ(make_tail_byte(true, false, false, 31), 0x9F);
  EXPECT_EQ(make_tail_byte(false, false, true, 31), 0x3F);
  EXPECT_EQ(make_tail_byte(false, true, false, 31), 0x5F);
  EXPECT_EQ(make_tail_byte(false, false, false, 33), 0x01);  // transfer id masked to 5 bits
  const TailByte t = parse_tail_byte(0x51);
  EXPECT_FALSE(t.start_of_transfer);
  EXPECT_TRUE(t.end_of_transfer);
  EXPECT_FALSE(t.toggle);
  EXPECT_EQ(t.transfer_id, 17);
}

TEST(Crc, CcittFalseCheckValue) {
  constexpr std::array<std::uint8_t, 9> kCheck{'1', '2', '3', '4', '5', '6', '7', '8', '9'};
  EXPECT_EQ(crc16_add(kCrcInitial, kCheck), 0x29B1);  // the catalogued CRC-16/CCITT-FALSE check
  static_assert(crc16_add(kCrcInitial, kCheck) == 0x29B1);  // and the same at compile time
}

// The definition, bit by bit (CRC-16/CCITT-FALSE: poly 0x1021, MSB first, no reflection):
// the sliced table code must give the same register for every length and every way of feeding
// it in pieces (the reassembler adds one frame's bytes at a time).
std::uint16_t crc16_bitwise(std::uint16_t crc, std::span<const std::uint8_t> bytes) {
  for (std::uint8_t b : bytes) {
    crc = static_cast<std::uint16_t>(crc ^ (b << 8U));
    for (int k = 0; k < 8; ++k) {
      crc = static_cast<std::uint16_t>((crc & 0x8000U) != 0 ? (crc << 1U) ^ 0x1021U : crc << 1U);
    }
  }
  return crc;
}

TEST(Crc, SlicedTableEqualsTheBitwiseDefinitionForEveryLengthAndSplit) {
  std::mt19937 rng(7);
  std::vector<std::uint8_t> bytes(64);
  for (int round = 0; round < 50; ++round) {
    for (auto& b : bytes) b = static_cast<std::uint8_t>(rng());
    const auto seed = static_cast<std::uint16_t>(rng());
    for (std::size_t n = 0; n <= bytes.size(); ++n) {
      const std::span<const std::uint8_t> all(bytes.data(), n);
      const std::uint16_t expected = crc16_bitwise(seed, all);
      ASSERT_EQ(crc16_add(seed, all), expected) << "length " << n;
      for (std::size_t cut = 0; cut <= n; ++cut) {
        ASSERT_EQ(crc16_add(crc16_add(seed, all.first(cut)), all.subspan(cut)), expected)
            << "length " << n << " cut at " << cut;
      }
    }
  }
}

TEST(Crc, SeededWithSignature) {
  // pydronecan's base_crc of each type: the CRC of the signature bytes alone.
  EXPECT_EQ(crc16_add_signature(kCrcInitial, RawCommand::kType.signature), 0xE4B8);
  EXPECT_EQ(crc16_add_signature(kCrcInitial, EscStatus::kType.signature), 0x1591);
  EXPECT_EQ(crc16_add_signature(kCrcInitial, RawImu::kType.signature), 0x4E3E);
  EXPECT_EQ(crc16_add_signature(kCrcInitial, NodeStatus::kType.signature), 0xBE5F);
  // CRC in the first frame of the golden RawCommand transfer below: b4 30 -> 0x30B4.
  EXPECT_EQ(transfer_crc(RawCommand::kType.signature, unhex("640273fd01cc38ff7c0200003fcf")),
            0x30B4);
}

TEST(FrameCount, SingleUpToSevenBytes) {
  EXPECT_EQ(frame_count(0), 1U);
  EXPECT_EQ(frame_count(7), 1U);
  EXPECT_EQ(frame_count(8), 2U);   // 10 bytes with CRC
  EXPECT_EQ(frame_count(12), 2U);  // 14 bytes
  EXPECT_EQ(frame_count(13), 3U);
  EXPECT_EQ(frame_count(47), 7U);  // RawIMU without covariance
  EXPECT_EQ(frame_count(119), 18U);
}

struct GoldenTransfer {
  const char* name;
  DataType type;
  std::uint8_t priority;
  std::uint8_t source;
  std::uint8_t transfer_id;
  const char* payload;
  std::vector<GoldenFrame> frames;
};

// pydronecan to_frames() == libcanard canardBroadcast() for each (see the file header).
const std::vector<GoldenTransfer>& golden_transfers() {
  static const std::vector<GoldenTransfer> kGolden = {
      {"NodeStatus",
       NodeStatus::kType,
       16,
       42,
       7,
       "3930000055efbe",
       {{0x1001552A, "3930000055efbec7"}}},
      {"RawCommand4",
       RawCommand::kType,
       8,
       10,
       3,
       "0003fdf0083484",
       {{0x0804060A, "0003fdf0083484c3"}}},
      {"RawCommand8",
       RawCommand::kType,
       8,
       10,
       31,
       "640273fd01cc38ff7c0200003fcf",
       {{0x0804060A, "b430640273fd019f"},
        {0x0804060A, "cc38ff7c0200003f"},
        {0x0804060A, "3fcf5f"}}},
      {"RawCommand0", RawCommand::kType, 8, 10, 0, "", {{0x0804060A, "c0"}}},
      {"RawCommand1", RawCommand::kType, 0, 127, 1, "fffc", {{0x0004067F, "fffcc1"}}},
      {"EscStatus",
       EscStatus::kType,
       16,
       21,
       0,
       "070000001a4c00c1d95cc7cfdb8c",
       {{0x10040A15, "71f1070000001a80"},
        {0x10040A15, "4c00c1d95cc7cf20"},
        {0x10040A15, "db8c40"}}},
      {"RawIMU0",
       RawImu::kType,
       16,
       60,
       17,
       "cdab89674523010ad7a33b003000b8003f0ad7233a0ad723bb295c0f3c000000b4e8486f12833a0ad7a3bac3f5"
       "483d",
       {{0x1003EB3C, "4353cdab89674591"},
        {0x1003EB3C, "23010ad7a33b0031"},
        {0x1003EB3C, "3000b8003f0ad711"},
        {0x1003EB3C, "233a0ad723bb2931"},
        {0x1003EB3C, "5c0f3c000000b411"},
        {0x1003EB3C, "e8486f12833a0a31"},
        {0x1003EB3C, "d7a3bac3f5483d51"}}},
      {"RawIMU6",
       RawImu::kType,
       16,
       60,
       18,
       "cdab89674523010ad7a33b003000b8003f0ad7233a0ad723bb295c0f3c000000b4e8486f12833a0ad7a3bac3f5"
       "483d1f211f211f2500380038003c",
       {{0x1003EB3C, "e76dcdab89674592"},
        {0x1003EB3C, "23010ad7a33b0032"},
        {0x1003EB3C, "3000b8003f0ad712"},
        {0x1003EB3C, "233a0ad723bb2932"},
        {0x1003EB3C, "5c0f3c000000b412"},
        {0x1003EB3C, "e8486f12833a0a32"},
        {0x1003EB3C, "d7a3bac3f5483d12"},
        {0x1003EB3C, "1f211f211f250032"},
        {0x1003EB3C, "380038003c52"}}},
  };
  return kGolden;
}

TEST(Split, GoldenFramesFromPayloads) {
  for (const GoldenTransfer& g : golden_transfers()) {
    SCOPED_TRACE(g.name);
    const auto payload = unhex(g.payload);
    OutgoingTransfer t;
    t.data_type_id = g.type.id;
    t.signature = g.type.signature;
    t.priority = g.priority;
    t.source_node = g.source;
    t.transfer_id = g.transfer_id;
    t.timestamp_us = 123;
    std::array<can::CanFrame, 20> out{};
    const SplitResult r = split_transfer(t, payload, out);
    ASSERT_EQ(r.status, SplitStatus::kOk);
    ASSERT_EQ(r.frames, g.frames.size());
    EXPECT_EQ(frame_count(payload.size()), g.frames.size());
    for (std::size_t i = 0; i < r.frames; ++i) {
      EXPECT_EQ(out[i].id, g.frames[i].id) << "frame " << i;
      EXPECT_TRUE(out[i].extended);
      EXPECT_EQ(out[i].timestamp_us, 123U);
      EXPECT_EQ(hex(out[i].payload()), g.frames[i].data) << "frame " << i;
    }
  }
}

TEST(Split, CallbackFormProducesTheSameFrames) {
  const GoldenTransfer& g = golden_transfers()[2];
  const auto payload = unhex(g.payload);
  OutgoingTransfer t{g.type.id, g.type.signature, g.priority, g.source, g.transfer_id, 0};
  std::vector<std::string> seen;
  const SplitResult r =
      for_each_frame(t, payload, [&](const can::CanFrame& f) { seen.push_back(hex(f.payload())); });
  EXPECT_EQ(r.frames, 3U);
  ASSERT_EQ(seen.size(), 3U);
  EXPECT_EQ(seen[2], "3fcf5f");
}

TEST(Split, RejectsBadArgumentsWithoutWriting) {
  const std::vector<std::uint8_t> payload(19, 0xAB);  // 21 bytes with the CRC: 3 frames
  std::array<can::CanFrame, 3> small{};
  OutgoingTransfer t{1003, RawImu::kType.signature, 16, 60, 0, 0};
  EXPECT_EQ(split_transfer(t, payload, std::span(small).first(2)).status,
            SplitStatus::kBufferTooSmall);
  EXPECT_EQ(small[0].dlc, 0);
  t.priority = 32;
  EXPECT_EQ(split_transfer(t, payload, small).status, SplitStatus::kBadPriority);
  t.priority = 16;
  t.source_node = 0;
  EXPECT_EQ(split_transfer(t, payload, small).status, SplitStatus::kBadSourceNode);
  t.source_node = 128;
  EXPECT_EQ(split_transfer(t, payload, small).status, SplitStatus::kBadSourceNode);
  t.source_node = 1;
  EXPECT_EQ(split_transfer(t, payload, small).frames, 3U);
}

TEST(TransferIds, PerDataTypeAndWrapping) {
  TransferIdCounters c;
  EXPECT_EQ(c.next(1030), 0);
  EXPECT_EQ(c.next(1030), 1);
  EXPECT_EQ(c.next(341), 0);
  for (int i = 2; i < 32; ++i) EXPECT_EQ(c.next(1030), i);
  EXPECT_EQ(c.next(1030), 0);  // wraps 31 -> 0
  EXPECT_EQ(c.peek(1030), 1);
  EXPECT_EQ(c.peek(341), 1);
  EXPECT_EQ(c.peek(9999), 0);
  for (std::uint16_t id = 0; c.next(static_cast<std::uint16_t>(2000 + id)); ++id) {
    ASSERT_LT(id, TransferIdCounters::kCapacity);
  }
  EXPECT_FALSE(c.next(4242).has_value());  // full
  EXPECT_TRUE(c.next(1030).has_value());   // known types still work
  c.reset();
  EXPECT_EQ(c.next(1030), 0);
}

TEST(Transmitter, AdvancesTransferIdOnlyOnSuccess) {
  EXPECT_THROW(Transmitter(0), std::invalid_argument);
  EXPECT_THROW(Transmitter(128), std::invalid_argument);
  Transmitter tx(10);
  const auto payload = unhex("640273fd01cc38ff7c0200003fcf");
  std::array<can::CanFrame, 3> out{};
  EXPECT_EQ(tx.send(RawCommand::kType, 8, payload, 5, std::span(out).first(1)).status,
            SplitStatus::kBufferTooSmall);
  EXPECT_EQ(tx.failures(), 1U);
  ASSERT_EQ(tx.send(RawCommand::kType, 8, payload, 5, out).frames, 3U);
  EXPECT_EQ(out[0].data[7], 0x80);  // start, transfer id 0
  ASSERT_EQ(tx.send(RawCommand::kType, 8, payload, 6, out).frames, 3U);
  EXPECT_EQ(out[0].data[7], 0x81);
  EXPECT_EQ(out[2].timestamp_us, 6U);
  EXPECT_EQ(tx.counters().peek(RawCommand::kType.id), 2);
}

}  // namespace
}  // namespace axisbench::dronecan
