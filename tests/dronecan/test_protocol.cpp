// The protocol types (protocol.hpp) against golden payloads, round trips, and length checks.
//
// Golden payloads and frames: pydronecan 1.0.27 (github.com/dronecan/pydronecan at
// 08cda37aaf2958657399606653b99ceb5a6beae0) with the DSDL of github.com/dronecan/DSDL at
// b4653c7abc3c47cb31b16efa24ea755232774756, run from a scratch folder outside the repo:
//   Transfer(payload=msg, ...).payload / .to_frames()   (TAO layout, classic CAN)
// e.g. msg = dronecan.uavcan.protocol.param.GetSet.Request(index=0, name=list(b'ESC_INDEX'));
// msg.value.integer_value = 5. Signatures: pydronecan get_data_type_signature(); maximum sizes:
// ceil(get_max_bitlen_request()/8) and ..._response() (non-TAO, so one byte more than the TAO
// maximum where the tail is an array).
#include <array>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "axisbench/dronecan/protocol.hpp"
#include "test_util.hpp"

namespace axisbench::dronecan {
namespace {

using testing::hex;
using testing::unhex;

template <class T>
std::string encode_hex(const T& m) {
  std::array<std::uint8_t, T::kMaxEncodedSize + 1> buf{};
  const auto n = encode(m, buf);
  EXPECT_TRUE(n.has_value());
  return n ? hex(std::span<const std::uint8_t>(buf.data(), *n)) : "";
}

template <class T>
T decode_ok(const std::string& payload_hex) {
  T m;
  const auto bytes = unhex(payload_hex);
  EXPECT_EQ(decode(bytes, m), DecodeStatus::kOk) << payload_hex;
  return m;
}

TEST(ProtocolTypes, SignaturesIdsAndSizesAsPydronecan) {
  EXPECT_EQ(Allocation::kType.signature, 0x0B2A812620A11D40ULL);
  EXPECT_EQ(Allocation::kType.id, 1);
  EXPECT_EQ(Allocation::kType.max_payload, 18U);
  EXPECT_FALSE(Allocation::kType.service);
  EXPECT_EQ(GetNodeInfoRequest::kType.signature, 0xEE468A8121C46A9EULL);
  EXPECT_TRUE(GetNodeInfoRequest::kType.service);
  EXPECT_EQ(GetNodeInfoRequest::kType.max_payload_for(true), 377U);
  EXPECT_EQ(GetSetRequest::kType.signature, 0xA7B622F939D1A4D5ULL);
  EXPECT_EQ(GetSetRequest::kType.id, 11);
  EXPECT_EQ(GetSetRequest::kType.max_payload_for(false), 224U);
  EXPECT_EQ(GetSetRequest::kType.max_payload_for(true), 371U);
  EXPECT_EQ(ExecuteOpcodeRequest::kType.signature, 0x3B131AC5EB69D2CDULL);
  EXPECT_EQ(ExecuteOpcodeRequest::kType.id, 10);
  EXPECT_EQ(RestartNodeRequest::kType.signature, 0x569E05394A3017F0ULL);
  EXPECT_EQ(RestartNodeRequest::kType.id, 5);
  EXPECT_EQ(ArmingStatus::kType.signature, 0x8700F375556A8003ULL);
  EXPECT_EQ(ArmingStatus::kType.id, 1100);
  EXPECT_EQ(SafetyState::kType.signature, 0xE965701A95A1A6A1ULL);
  EXPECT_EQ(SafetyState::kType.id, 20000);
  EXPECT_EQ(RestartNodeRequest::kMagicNumber, 0xACCE551B1EULL);
}

TEST(AllocationMsg, GoldenStagesAndEcho) {
  Allocation a;
  a.node_id = 42;
  a.first_part_of_unique_id = true;
  for (std::uint8_t i = 0; i < 6; ++i) a.unique_id[a.unique_id_count++] = 0x10 + i;
  EXPECT_EQ(encode_hex(a), "55101112131415");
  EXPECT_EQ(decode_ok<Allocation>("55101112131415"), a);
  const auto third = decode_ok<Allocation>("541c1d1e1f");
  EXPECT_EQ(third.node_id, 42);
  EXPECT_FALSE(third.first_part_of_unique_id);
  EXPECT_EQ(third.unique_id_count, 4);
  const auto full = decode_ok<Allocation>("54101112131415161718191a1b1c1d1e1f");
  EXPECT_EQ(full.unique_id_count, 16);
  EXPECT_EQ(full.unique_id[15], 0x1F);
  Allocation d;
  EXPECT_EQ(decode(std::vector<std::uint8_t>{}, d), DecodeStatus::kTooShort);
  EXPECT_EQ(decode(unhex("54101112131415161718191a1b1c1d1e1f20"), d),
            DecodeStatus::kBadArrayLength);  // 17 unique-ID bytes
}

GetNodeInfoResponse golden_node_info() {
  GetNodeInfoResponse r;
  r.status.uptime_sec = 77;
  r.status.mode = NodeStatus::kModeInitialization;
  r.status.vendor_specific_status_code = 0x1234;
  r.software_version = {1, 5, SoftwareVersion::kFlagVcsCommit, 0xDEADBEEF, 0x0102030405060708ULL};
  r.hardware_version.major = 2;
  r.hardware_version.minor = 3;
  for (std::uint8_t i = 0; i < 16; ++i) r.hardware_version.unique_id[i] = 0x10 + i;
  r.hardware_version.certificate_of_authenticity[0] = 0xAA;
  r.hardware_version.certificate_of_authenticity[1] = 0xBB;
  r.hardware_version.certificate_count = 2;
  EXPECT_TRUE(r.set_name("org.ardupilot.ap_periph"));
  return r;
}

constexpr const char* kNodeInfoGolden =
    "4d000000083412010501efbeadde08070605040302010203101112131415161718191a1b1c1d1e1f02aabb6f72672e"
    "6172647570696c6f742e61705f706572697068";

TEST(GetNodeInfoMsg, GoldenResponseAndEmptyRequest) {
  EXPECT_EQ(encode_hex(golden_node_info()), kNodeInfoGolden);
  const auto d = decode_ok<GetNodeInfoResponse>(kNodeInfoGolden);
  EXPECT_EQ(d, golden_node_info());
  EXPECT_EQ(d.name_view(), "org.ardupilot.ap_periph");
  EXPECT_EQ(encode_hex(GetNodeInfoRequest{}), "");
  GetNodeInfoRequest q;
  EXPECT_EQ(decode(std::vector<std::uint8_t>{}, q), DecodeStatus::kOk);
  EXPECT_EQ(decode(unhex("00"), q), DecodeStatus::kTooLong);
  GetNodeInfoResponse r;
  EXPECT_EQ(decode(unhex(std::string(kNodeInfoGolden).substr(0, 80)), r), DecodeStatus::kTooShort);
  // A certificate length running past the payload.
  std::string torn = std::string(kNodeInfoGolden).substr(0, 80) + "ff";
  EXPECT_EQ(decode(unhex(torn), r), DecodeStatus::kTooShort);
  // Names are cut at 80.
  GetNodeInfoResponse big;
  EXPECT_FALSE(big.set_name(std::string(100, 'x')));
  EXPECT_EQ(big.name_count, 80);
  std::array<std::uint8_t, GetNodeInfoResponse::kMaxEncodedSize> buf{};
  big.hardware_version.certificate_count = 255;
  EXPECT_EQ(encode(big, buf), GetNodeInfoResponse::kMaxEncodedSize);
}

TEST(GetSetMsg, GoldenRequests) {
  GetSetRequest q;
  q.set_name("ESC_INDEX");
  q.value = ParamValue::integer(5);
  EXPECT_EQ(encode_hex(q), "000105000000000000004553435f494e444558");
  EXPECT_EQ(decode_ok<GetSetRequest>("000105000000000000004553435f494e444558"), q);
  GetSetRequest by_index;
  by_index.index = 3;
  EXPECT_EQ(encode_hex(by_index), "0300");
  GetSetRequest s;
  s.index = 1;
  s.set_name("NAME");
  s.value = ParamValue::string("abc");
  EXPECT_EQ(encode_hex(s), "0104036162634e414d45");
  EXPECT_EQ(decode_ok<GetSetRequest>("0104036162634e414d45"), s);
  GetSetRequest b;
  b.index = 1;
  b.set_name("B");
  b.value = ParamValue::boolean(true);
  EXPECT_EQ(encode_hex(b), "01030142");
  GetSetRequest r;
  r.index = 9000;  // saturates to 8191
  r.value = ParamValue::real(0.25F);
  EXPECT_EQ(encode_hex(r), "fffa0000803e");
  EXPECT_EQ(decode_ok<GetSetRequest>("fffa0000803e").index, 8191);
}

TEST(GetSetMsg, GoldenResponses) {
  GetSetResponse r;
  r.set_name("ESC_CMD_TIMO");
  r.value = ParamValue::integer(200);
  r.default_value = ParamValue::integer(200);
  r.max_value.tag = NumericValue::Tag::kInteger;
  r.max_value.integer_value = 1000;
  r.min_value.tag = NumericValue::Tag::kInteger;
  const char* golden =
      "01c80000000000000001c80000000000000001e8030000000000000100000000000000004553435f434d445f5449"
      "4d4f";
  EXPECT_EQ(encode_hex(r), golden);
  EXPECT_EQ(decode_ok<GetSetResponse>(golden), r);
  GetSetResponse f;
  f.set_name("X");
  f.value = ParamValue::real(-1.5F);
  f.max_value.tag = NumericValue::Tag::kReal;
  f.max_value.real_value = 2.0F;
  EXPECT_EQ(encode_hex(f), "020000c0bf0002000000400058");
  EXPECT_EQ(decode_ok<GetSetResponse>("020000c0bf0002000000400058"), f);
  EXPECT_EQ(encode_hex(GetSetResponse{}), "00000000");  // "no such parameter"
  EXPECT_EQ(decode_ok<GetSetResponse>("00000000"), GetSetResponse{});
}

TEST(GetSetMsg, BadTagsAndLengths) {
  GetSetRequest q;
  EXPECT_EQ(decode(unhex("0005"), q), DecodeStatus::kBadUnionTag);  // tag 5
  EXPECT_EQ(decode(unhex("0007"), q), DecodeStatus::kBadUnionTag);
  EXPECT_EQ(decode(unhex("00"), q), DecodeStatus::kTooShort);
  EXPECT_EQ(decode(unhex("00010500"), q), DecodeStatus::kTooShort);      // int64 cut
  EXPECT_EQ(decode(unhex("000481"), q), DecodeStatus::kBadArrayLength);  // string length 129
  EXPECT_EQ(decode(unhex("00040561"), q), DecodeStatus::kTooShort);      // string cut
  EXPECT_EQ(decode(unhex("0000" + std::string(2 * 93, 'a')), q), DecodeStatus::kBadArrayLength);
  GetSetResponse r;
  EXPECT_EQ(decode(unhex("000000"), r), DecodeStatus::kTooShort);
  EXPECT_EQ(decode(unhex("00000003"), r), DecodeStatus::kBadUnionTag);  // NumericValue tag 3
  EXPECT_EQ(decode(unhex("06"), r), DecodeStatus::kBadUnionTag);
}

TEST(ExecuteOpcodeAndRestart, Golden) {
  ExecuteOpcodeRequest e{ExecuteOpcodeRequest::kOpcodeErase, -2};
  EXPECT_EQ(encode_hex(e), "01feffffffffff");
  EXPECT_EQ(decode_ok<ExecuteOpcodeRequest>("01feffffffffff"), e);
  ExecuteOpcodeResponse er{0x123456789A, true};
  EXPECT_EQ(encode_hex(er), "9a785634120080");
  EXPECT_EQ(decode_ok<ExecuteOpcodeResponse>("9a785634120080"), er);
  ExecuteOpcodeRequest huge{0, std::int64_t{1} << 50};
  EXPECT_EQ(decode_ok<ExecuteOpcodeRequest>(encode_hex(huge)).argument,
            ExecuteOpcodeRequest::kArgumentMax);
  ExecuteOpcodeRequest d;
  EXPECT_EQ(decode(unhex("01feffffffff"), d), DecodeStatus::kTooShort);
  EXPECT_EQ(encode_hex(RestartNodeRequest{}), "1e1b55ceac");
  EXPECT_EQ(decode_ok<RestartNodeRequest>("1e1b55ceac").magic_number,
            RestartNodeRequest::kMagicNumber);
  EXPECT_EQ(encode_hex(RestartNodeResponse{true}), "80");
  EXPECT_TRUE(decode_ok<RestartNodeResponse>("80").ok);
  EXPECT_FALSE(decode_ok<RestartNodeResponse>("00").ok);
  RestartNodeResponse rr;
  EXPECT_EQ(decode(unhex("8000"), rr), DecodeStatus::kTooLong);
}

TEST(ArmingAndSafety, Golden) {
  EXPECT_EQ(encode_hex(ArmingStatus{ArmingStatus::kStatusFullyArmed}), "ff");
  EXPECT_EQ(encode_hex(SafetyState{SafetyState::kStatusSafetyOff}), "ff");
  EXPECT_EQ(decode_ok<ArmingStatus>("00").status, ArmingStatus::kStatusDisarmed);
  EXPECT_EQ(decode_ok<SafetyState>("ff").status, SafetyState::kStatusSafetyOff);
  SafetyState s;
  EXPECT_EQ(decode(unhex("ff00"), s), DecodeStatus::kTooLong);
  EXPECT_EQ(decode(std::vector<std::uint8_t>{}, s), DecodeStatus::kTooShort);
}

TEST(ProtocolTypes, RandomRoundTrips) {
  std::uint32_t seed = 12345;
  const auto rnd = [&] { return seed = seed * 1664525U + 1013904223U; };
  for (int i = 0; i < 500; ++i) {
    GetSetResponse r;
    const auto pick = [&](ParamValue& v) {
      switch (rnd() % 5) {
        case 0:
          v = ParamValue{};
          break;
        case 1:
          v = ParamValue::integer(static_cast<std::int64_t>(rnd()) << 20U);
          break;
        case 2:
          v = ParamValue::real(static_cast<float>(rnd() % 1000) / 7.0F);
          break;
        case 3:
          v = ParamValue::boolean(rnd() % 2 != 0);
          break;
        default:
          v = ParamValue::string(std::string(rnd() % 129, static_cast<char>('a' + rnd() % 26)));
      }
    };
    pick(r.value);
    pick(r.default_value);
    r.max_value.tag = static_cast<NumericValue::Tag>(rnd() % 3);
    r.max_value.integer_value = -static_cast<std::int64_t>(rnd());
    r.max_value.real_value = 3.5F;
    r.set_name(std::string(rnd() % 93, 'N'));
    std::array<std::uint8_t, GetSetResponse::kMaxEncodedSize> buf{};
    const auto n = encode(r, buf);
    ASSERT_TRUE(n.has_value());
    GetSetResponse d;
    ASSERT_EQ(decode(std::span<const std::uint8_t>(buf.data(), *n), d), DecodeStatus::kOk);
    EXPECT_EQ(d, r);
    GetSetRequest q;
    q.index = static_cast<std::uint16_t>(rnd() % 8192);
    q.value = r.value;
    q.set_name(r.name_view());
    std::array<std::uint8_t, GetSetRequest::kMaxEncodedSize> qb{};
    const auto qn = encode(q, qb);
    ASSERT_TRUE(qn.has_value());
    GetSetRequest qd;
    ASSERT_EQ(decode(std::span<const std::uint8_t>(qb.data(), *qn), qd), DecodeStatus::kOk);
    EXPECT_EQ(qd, q);
  }
}

TEST(ProtocolTypes, EncodersRefuseSmallBuffers) {
  std::array<std::uint8_t, 3> small{};
  EXPECT_FALSE(encode(golden_node_info(), small).has_value());
  EXPECT_FALSE(encode(RestartNodeRequest{}, small).has_value());
  std::array<std::uint8_t, 0> none{};
  EXPECT_FALSE(encode(ArmingStatus{}, none).has_value());
  EXPECT_FALSE(encode(SafetyState{}, none).has_value());
}

}  // namespace
}  // namespace axisbench::dronecan
