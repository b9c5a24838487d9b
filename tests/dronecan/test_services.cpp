// Service and anonymous transfers through the transport and the reassembler, and the service
// call table.
//
// Golden frames: pydronecan 1.0.27 (pydronecan at 08cda37aaf2958657399606653b99ceb5a6beae0,
// DSDL at b4653c7abc3c47cb31b16efa24ea755232774756), Transfer(..., service_not_message=True,
// request_not_response=..., dest_node_id=...).to_frames(); the anonymous ones with
// discriminator = (crc16_from_bytes(payload) & 0x7FFE) >> 1, libcanard's rule (canard.c
// canardBroadcast at libcanard 601ed35, "crcAdd(0xFFFF, payload) & 0x7FFE" shifted by 9).
#include <array>
#include <vector>

#include <gtest/gtest.h>

#include "axisbench/dronecan/protocol.hpp"
#include "axisbench/dronecan/reassembly.hpp"
#include "axisbench/dronecan/service_calls.hpp"
#include "test_util.hpp"

namespace axisbench::dronecan {
namespace {

using testing::GoldenFrame;
using testing::hex;
using testing::to_frame;
using testing::unhex;

std::vector<can::CanFrame> frames_of(const std::vector<GoldenFrame>& g, std::uint64_t t0 = 1000) {
  std::vector<can::CanFrame> out;
  for (const GoldenFrame& f : g) out.push_back(to_frame(f, t0 + 100 * out.size()));
  return out;
}

void expect_frames(const std::vector<can::CanFrame>& got, const std::vector<GoldenFrame>& want) {
  ASSERT_EQ(got.size(), want.size());
  for (std::size_t i = 0; i < got.size(); ++i) {
    EXPECT_EQ(got[i].id, want[i].id) << i;
    EXPECT_EQ(hex(std::span<const std::uint8_t>(got[i].data.data(), got[i].dlc)), want[i].data)
        << i;
  }
}

const std::vector<GoldenFrame> kGetSetRequest = {{0x1E0BAA8A, "46b6000105000080"},
                                                 {0x1E0BAA8A, "0000000000455320"},
                                                 {0x1E0BAA8A, "435f494e44455840"}};
const std::vector<GoldenFrame> kNodeInfoResponse = {
    {0x1E010AAA, "340c4d0000000883"}, {0x1E010AAA, "3412010501efbe23"},
    {0x1E010AAA, "adde080706050403"}, {0x1E010AAA, "0302010203101123"},
    {0x1E010AAA, "1213141516171803"}, {0x1E010AAA, "191a1b1c1d1e1f23"},
    {0x1E010AAA, "02aabb6f72672e03"}, {0x1E010AAA, "6172647570696c23"},
    {0x1E010AAA, "6f742e61705f7003"}, {0x1E010AAA, "657269706863"}};

TEST(ServiceIds, LayoutAsPydronecan) {
  // GetNodeInfo request 10 -> 42, priority 30.
  EXPECT_EQ(make_service_can_id(30, 1, true, 42, 10), 0x1E01AA8AU);
  EXPECT_EQ(make_service_can_id(30, 1, false, 10, 42), 0x1E010AAAU);
  const CanIdFields f = parse_can_id(0x1E0BAA8A);
  EXPECT_EQ(f.kind, TransferKind::kServiceRequest);
  EXPECT_EQ(f.data_type_id, 11);
  EXPECT_EQ(f.destination_node, 42);
  EXPECT_EQ(f.source_node, 10);
  EXPECT_EQ(f.priority, 30);
  // Allocation stage 1 (payload 55101112131415), anonymous.
  const auto p = unhex("55101112131415");
  EXPECT_EQ(make_anonymous_can_id(30, anonymous_discriminator(p), 1), 0x1E6F5D00U);
  const CanIdFields a = parse_can_id(0x1E6F5D00);
  EXPECT_EQ(a.kind, TransferKind::kAnonymousMessage);
  EXPECT_EQ(a.data_type_id, 1);
  EXPECT_EQ(a.discriminator, anonymous_discriminator(p));
}

TEST(ServiceFrames, EncodeGoldenRequestsAndResponses) {
  Transmitter bench(10);
  GetSetRequest q;
  q.set_name("ESC_INDEX");
  q.value = ParamValue::integer(5);
  std::array<std::uint8_t, GetSetRequest::kMaxEncodedSize> buf{};
  const auto n = encode(q, buf);
  ASSERT_TRUE(n);
  std::array<can::CanFrame, 8> out{};
  std::uint8_t tid = 99;
  const auto r = bench.send_request(GetSetRequest::kType, 42, 30,
                                    std::span<const std::uint8_t>(buf.data(), *n), 0, out, &tid);
  ASSERT_EQ(r.status, SplitStatus::kOk);
  EXPECT_EQ(tid, 0);
  expect_frames({out.begin(), out.begin() + static_cast<std::ptrdiff_t>(r.frames)}, kGetSetRequest);
  // Transfer IDs per (service, destination): a second request to 42 takes 1, to 43 takes 0, and
  // the messages' counter is apart.
  ASSERT_EQ(bench.send_request(GetSetRequest::kType, 42, 30, {}, 0, out, &tid).status,
            SplitStatus::kOk);
  EXPECT_EQ(tid, 1);
  ASSERT_EQ(bench.send_request(GetSetRequest::kType, 43, 30, {}, 0, out, &tid).status,
            SplitStatus::kOk);
  EXPECT_EQ(tid, 0);
  EXPECT_EQ(bench.counters().peek(11), 0);  // no message of id 11 sent
  EXPECT_EQ(bench.counters().peek(11, TransferKind::kServiceRequest, 42), 2);

  // GetNodeInfo request (empty payload) and the node's multi-frame response.
  ASSERT_EQ(bench.send_request(GetNodeInfoRequest::kType, 42, 30, {}, 0, out).frames, 1U);
  EXPECT_EQ(out[0].id, 0x1E01AA8AU);
  EXPECT_EQ(out[0].dlc, 1);
  EXPECT_EQ(out[0].data[0], 0xC0);  // our first GetNodeInfo to 42: tid 0 (pydronecan used 3)
  Transmitter node(42);
  const auto info = unhex(
      "4d000000083412010501efbeadde08070605040302010203101112131415161718191a1b1c1d1e1f02aabb6f72"
      "672e6172647570696c6f742e61705f706572697068");
  std::array<can::CanFrame, 12> big{};
  const auto rr = node.send_response(GetNodeInfoRequest::kType, 10, 3, 30, info, 0, big);
  ASSERT_EQ(rr.status, SplitStatus::kOk);
  expect_frames({big.begin(), big.begin() + static_cast<std::ptrdiff_t>(rr.frames)},
                kNodeInfoResponse);
  EXPECT_EQ(node.counters().peek(1, TransferKind::kServiceResponse, 10), 0);  // no counter used
}

TEST(ServiceFrames, ValidationRefusesBadTransfers) {
  Transmitter tx(10);
  std::array<can::CanFrame, 4> out{};
  EXPECT_EQ(tx.send_request(GetSetRequest::kType, 0, 30, {}, 0, out).status,
            SplitStatus::kBadDestinationNode);
  EXPECT_EQ(tx.send_request(GetSetRequest::kType, 10, 30, {}, 0, out).status,
            SplitStatus::kBadDestinationNode);  // to itself
  EXPECT_EQ(tx.send_request(GetSetRequest::kType, 128, 30, {}, 0, out).status,
            SplitStatus::kBadDestinationNode);
  DataType wide = GetSetRequest::kType;
  wide.id = 300;
  EXPECT_EQ(tx.send_request(wide, 42, 30, {}, 0, out).status, SplitStatus::kBadDataTypeId);
  EXPECT_EQ(tx.failures(), 4U);
  EXPECT_EQ(tx.counters().peek(11, TransferKind::kServiceRequest, 42), 0);  // none burned

  can::CanFrame f;
  const auto p = unhex("55101112131415");
  ASSERT_EQ(make_anonymous_frame(Allocation::kType, 30, 0, p, 7, f), SplitStatus::kOk);
  EXPECT_EQ(f.id, 0x1E6F5D00U);
  EXPECT_EQ(hex(std::span<const std::uint8_t>(f.data.data(), f.dlc)), "55101112131415c0");
  EXPECT_EQ(f.timestamp_us, 7U);
  const auto eight = unhex("5510111213141516");
  EXPECT_EQ(make_anonymous_frame(Allocation::kType, 30, 0, eight, 0, f),
            SplitStatus::kAnonymousTooLong);
  EXPECT_EQ(make_anonymous_frame(ArmingStatus::kType, 30, 0, p, 0, f), SplitStatus::kBadDataTypeId);
  OutgoingTransfer t;
  t.kind = TransferKind::kAnonymousMessage;
  t.source_node = 5;
  EXPECT_EQ(validate_transfer(t, 1), SplitStatus::kBadSourceNode);
}

std::vector<DataType> all_types() {
  std::vector<DataType> t;
  for (const DataType& d : bench_data_types()) t.push_back(d);
  for (const DataType& d : protocol_data_types()) t.push_back(d);
  return t;
}

TEST(ServiceReassembly, RequestsToUsAreReassembledOthersCounted) {
  const auto types = all_types();
  ReassemblerConfig cfg;
  cfg.local_node = 42;
  Reassembler rx(types, cfg);
  RxResult last;
  for (const auto& f : frames_of(kGetSetRequest)) last = rx.push(f);
  ASSERT_EQ(last.status, RxStatus::kTransfer);
  EXPECT_EQ(last.transfer.kind, TransferKind::kServiceRequest);
  EXPECT_EQ(last.transfer.destination_node, 42);
  EXPECT_EQ(last.transfer.source_node, 10);
  EXPECT_EQ(last.transfer.data_type_id, 11);
  EXPECT_EQ(last.transfer.type->name, GetSetRequest::kType.name);
  GetSetRequest q;
  ASSERT_EQ(decode(last.transfer.payload, q), DecodeStatus::kOk);
  EXPECT_EQ(q.name_view(), "ESC_INDEX");
  EXPECT_EQ(rx.counters().service_requests, 1U);

  // The same request to node 43 is not ours: counted, not reassembled.
  for (auto f : frames_of(kGetSetRequest)) {
    f.id = (f.id & ~0x7F00U) | (43U << 8U);
    EXPECT_EQ(rx.push(f).reject, RxReject::kOtherDestination);
  }
  EXPECT_EQ(rx.counters().other_destination, 3U);
  EXPECT_EQ(rx.transfers_in_progress(), 0U);

  // An unknown service (id 200) addressed to us: counted as unknown_service.
  EXPECT_EQ(rx.push(to_frame({make_service_can_id(30, 200, true, 42, 10), "c0"})).reject,
            RxReject::kUnknownService);
  EXPECT_EQ(rx.counters().unknown_service, 1U);
  EXPECT_EQ(rx.counters().count(RxReject::kUnknownService), 1U);
}

TEST(ServiceReassembly, ResponseIsSeparateFromRequestsAndMessagesOfTheSameId) {
  const auto types = all_types();
  ReassemblerConfig cfg;
  cfg.local_node = 10;
  Reassembler rx(types, cfg);
  const auto resp = frames_of(kNodeInfoResponse);
  // Interleave: half of the response, then an Allocation message (id 1 too) and a GetNodeInfo
  // request from the same node 42 to us; neither disturbs the response's session.
  for (std::size_t i = 0; i < 5; ++i) EXPECT_EQ(rx.push(resp[i]).status, RxStatus::kAccepted);
  const auto alloc = rx.push(to_frame({0x1E00012A, "00101112131415c5"}, 1600));
  ASSERT_EQ(alloc.status, RxStatus::kTransfer);
  EXPECT_EQ(alloc.transfer.kind, TransferKind::kMessage);
  EXPECT_EQ(alloc.transfer.type->name, Allocation::kType.name);
  const auto req = rx.push(to_frame({make_service_can_id(30, 1, true, 10, 42), "c7"}, 1700));
  ASSERT_EQ(req.status, RxStatus::kTransfer);
  EXPECT_EQ(req.transfer.kind, TransferKind::kServiceRequest);
  EXPECT_TRUE(req.transfer.payload.empty());
  RxResult last;
  for (std::size_t i = 5; i < resp.size(); ++i) last = rx.push(resp[i]);
  ASSERT_EQ(last.status, RxStatus::kTransfer);
  EXPECT_EQ(last.transfer.kind, TransferKind::kServiceResponse);
  EXPECT_EQ(last.transfer.frame_count, 10U);
  EXPECT_EQ(last.transfer.transfer_id, 3);
  GetNodeInfoResponse info;
  ASSERT_EQ(decode(last.transfer.payload, info), DecodeStatus::kOk);
  EXPECT_EQ(info.name_view(), "org.ardupilot.ap_periph");
  EXPECT_EQ(rx.counters().service_responses, 1U);
  EXPECT_EQ(rx.counters().interrupted, 0U);
}

TEST(ServiceReassembly, WithoutALocalNodeServicesAreIgnoredAsBefore) {
  const auto types = all_types();
  Reassembler rx(types);
  EXPECT_EQ(rx.push(frames_of(kGetSetRequest)[0]).reject, RxReject::kServiceFrame);
  EXPECT_EQ(rx.counters().service_ignored, 1U);
  rx.set_local_node(42);
  RxResult last;
  for (const auto& f : frames_of(kGetSetRequest, 5000)) last = rx.push(f);
  EXPECT_EQ(last.status, RxStatus::kTransfer);
  // Promiscuous (a log decoder): every destination.
  ReassemblerConfig sniff;
  sniff.promiscuous = true;
  Reassembler all(types, sniff);
  for (auto f : frames_of(kGetSetRequest)) {
    f.id = (f.id & ~0x7F00U) | (77U << 8U);
    last = all.push(f);
  }
  ASSERT_EQ(last.status, RxStatus::kTransfer);
  EXPECT_EQ(last.transfer.destination_node, 77);
}

TEST(AnonymousReassembly, SingleFrameAllocationDecodedOthersCounted) {
  const auto types = all_types();
  Reassembler rx(types);
  std::bitset<128> only_ten;
  only_ten.set(10);
  rx.set_source_filter(only_ten);  // does not apply to anonymous frames
  const auto r = rx.push(to_frame({0x1E6F5D00, "55101112131415c0"}));
  ASSERT_EQ(r.status, RxStatus::kTransfer);
  EXPECT_EQ(r.transfer.kind, TransferKind::kAnonymousMessage);
  EXPECT_EQ(r.transfer.source_node, 0);
  EXPECT_EQ(r.transfer.data_type_id, 1);
  Allocation a;
  ASSERT_EQ(decode(r.transfer.payload, a), DecodeStatus::kOk);
  EXPECT_EQ(a.node_id, 42);
  EXPECT_TRUE(a.first_part_of_unique_id);
  EXPECT_EQ(rx.counters().anonymous_transfers, 1U);
  // A start-only anonymous frame (multi-frame is not allowed) and anonymous type 2 (not
  // registered: RawCommand 1030 has low bits 2, but only ids 0..3 can be anonymous).
  EXPECT_EQ(rx.push(to_frame({0x1E6F5D00, "55101112131415a0"})).reject, RxReject::kAnonymous);
  EXPECT_EQ(rx.push(to_frame({0x1E6F5E00, "0102c0"})).reject, RxReject::kAnonymous);
  EXPECT_EQ(rx.counters().anonymous, 2U);
  // The bench's four types only: anonymous frames are rejected, as above.
  const auto four = bench_data_types();
  Reassembler old(four);
  EXPECT_EQ(old.push(to_frame({0x1E6F5D00, "55101112131415c0"})).reject, RxReject::kAnonymous);
}

TEST(ServiceReassembly, ConstructorChecks) {
  std::vector<DataType> t = all_types();
  EXPECT_NO_THROW(Reassembler{t});  // GetNodeInfo (service 1) beside Allocation (message 1)
  t.push_back(RestartNodeRequest::kType);
  EXPECT_THROW(Reassembler{t}, std::invalid_argument);
  std::vector<DataType> wide{GetSetRequest::kType};
  wide[0].id = 256;
  EXPECT_THROW(Reassembler{wide}, std::invalid_argument);
  ReassemblerConfig bad;
  bad.local_node = 128;
  const auto types = all_types();
  EXPECT_THROW(Reassembler(types, bad), std::invalid_argument);
}

// --- ServiceCallTable ---------------------------------------------------------------------------

TEST(ServiceCallTable, MatchesAndCountsWrongAnswers) {
  ServiceCallTable calls;
  ASSERT_TRUE(calls.start(11, 42, 3, 1000, 500'000, 7));
  ASSERT_TRUE(calls.start(11, 43, 0, 1000));
  EXPECT_FALSE(calls.start(11, 42, 3, 1000));  // same call twice
  EXPECT_EQ(calls.counters().duplicate, 1U);
  EXPECT_TRUE(calls.pending(11, 42));
  EXPECT_EQ(calls.on_response(11, 42, 4, 2000).match, ResponseMatch::kWrongTransferId);
  EXPECT_EQ(calls.on_response(11, 50, 3, 2000).match, ResponseMatch::kWrongNode);
  EXPECT_EQ(calls.on_response(1, 42, 3, 2000).match, ResponseMatch::kUnsolicited);
  const auto ok = calls.on_response(11, 42, 3, 2000);
  ASSERT_EQ(ok.match, ResponseMatch::kMatched);
  EXPECT_EQ(ok.call.tag, 7U);
  EXPECT_EQ(ok.call.sent_us, 1000U);
  EXPECT_FALSE(calls.pending(11, 42));
  EXPECT_EQ(calls.on_response(11, 42, 3, 2000).match, ResponseMatch::kWrongNode);  // answered
  const auto& c = calls.counters();
  EXPECT_EQ(c.requests, 2U);
  EXPECT_EQ(c.answered, 1U);
  EXPECT_EQ(c.wrong_transfer_id, 1U);
  EXPECT_EQ(c.wrong_node, 2U);
  EXPECT_EQ(c.unsolicited, 1U);
  EXPECT_STREQ(to_string(ResponseMatch::kWrongNode), "wrong_node");
}

TEST(ServiceCallTable, TimeoutsAreCountedAsUnanswered) {
  ServiceCallTable calls;
  ASSERT_TRUE(calls.start(1, 20, 0, 0, 100, 1));
  ASSERT_TRUE(calls.start(1, 21, 0, 50, 100, 2));
  ASSERT_TRUE(calls.start(5, 20, 0, 0, UINT64_MAX, 3));  // never expires (saturated)
  EXPECT_EQ(calls.expire(100), 0U);                      // deadline 100 not passed yet
  std::vector<std::uint32_t> expired;
  EXPECT_EQ(calls.expire(151, [&](const PendingCall& p) { expired.push_back(p.tag); }), 2U);
  EXPECT_EQ(expired, (std::vector<std::uint32_t>{1, 2}));
  EXPECT_EQ(calls.counters().unanswered, 2U);
  EXPECT_EQ(calls.size(), 1U);
  EXPECT_EQ(calls.on_response(1, 20, 0, 200).match, ResponseMatch::kUnsolicited);  // too late
  for (std::uint8_t i = 0; calls.size() < ServiceCallTable::kCapacity; ++i) {
    ASSERT_TRUE(calls.start(11, 30, i, 0));
  }
  EXPECT_FALSE(calls.start(11, 31, 0, 0));
  EXPECT_EQ(calls.counters().table_full, 1U);
  calls.clear();
  EXPECT_EQ(calls.size(), 0U);
}

// The bench's flow end to end: ask a node for its info, record the call, reassemble and match
// the answer; a second answer (a duplicate) and an answer after the timeout are counted.
TEST(ServiceCallTable, GetNodeInfoRoundTripThroughFrames) {
  const auto types = all_types();
  ReassemblerConfig bench_cfg;
  bench_cfg.local_node = 10;
  ReassemblerConfig node_cfg;
  node_cfg.local_node = 42;
  Reassembler bench_rx(types, bench_cfg);
  Reassembler node_rx(types, node_cfg);
  Transmitter bench_tx(10);
  Transmitter node_tx(42);
  ServiceCallTable calls;
  std::array<can::CanFrame, 64> frames{};
  std::uint64_t now = 1'000'000;

  for (int round = 0; round < 2; ++round) {
    std::uint8_t tid = 0;
    ASSERT_EQ(
        bench_tx.send_request(GetNodeInfoRequest::kType, 42, kPriorityLow, {}, now, frames, &tid)
            .status,
        SplitStatus::kOk);
    ASSERT_TRUE(calls.start(GetNodeInfoRequest::kType.id, 42, tid, now, 500'000, 42));
    const RxResult req = node_rx.push(frames[0]);
    ASSERT_EQ(req.status, RxStatus::kTransfer);
    ASSERT_EQ(req.transfer.kind, TransferKind::kServiceRequest);
    GetNodeInfoResponse info;
    info.set_name("org.ardupilot.ap_periph");
    info.hardware_version.unique_id[0] = 0xA5;
    std::array<std::uint8_t, GetNodeInfoResponse::kMaxEncodedSize> buf{};
    const auto n = encode(info, buf);
    ASSERT_TRUE(n);
    const auto sent = node_tx.send_response(
        GetNodeInfoRequest::kType, req.transfer.source_node, req.transfer.transfer_id,
        req.transfer.priority, std::span<const std::uint8_t>(buf.data(), *n), now, frames);
    ASSERT_EQ(sent.status, SplitStatus::kOk);
    now += round == 0 ? 1'000 : 600'000;  // the second answer comes after the call's deadline
    if (round == 1) {
      EXPECT_EQ(calls.expire(now), 1U);
    }
    RxResult resp;
    for (std::size_t i = 0; i < sent.frames; ++i) {
      frames[i].timestamp_us = now;
      resp = bench_rx.push(frames[i]);
    }
    ASSERT_EQ(resp.status, RxStatus::kTransfer);
    const ResponseResult m = calls.on_response(
        resp.transfer.data_type_id, resp.transfer.source_node, resp.transfer.transfer_id, now);
    if (round == 0) {
      ASSERT_EQ(m.match, ResponseMatch::kMatched);
      EXPECT_EQ(m.call.tag, 42U);
      GetNodeInfoResponse got;
      ASSERT_EQ(decode(resp.transfer.payload, got), DecodeStatus::kOk);
      EXPECT_EQ(got, info);
    } else {
      EXPECT_EQ(m.match, ResponseMatch::kUnsolicited);  // it was given up on
    }
  }
  EXPECT_EQ(calls.counters().requests, 2U);
  EXPECT_EQ(calls.counters().answered, 1U);
  EXPECT_EQ(calls.counters().unanswered, 1U);
  EXPECT_EQ(bench_tx.counters().peek(1, TransferKind::kServiceRequest, 42), 2);
}

}  // namespace
}  // namespace axisbench::dronecan
