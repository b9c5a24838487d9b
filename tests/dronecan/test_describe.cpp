// Text/JSON descriptions and whole-log decoding (the engine of `axisbench decode`).
#include <array>
#include <cstdint>
#include <sstream>
#include <string>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "axisbench/can/candump.hpp"
#include "axisbench/dronecan/describe.hpp"
#include "test_util.hpp"

namespace axisbench::dronecan {
namespace {

using testing::unhex;

DecodedTransfer transfer(std::uint16_t dtid, std::uint8_t node, const char* payload_hex,
                         std::uint64_t t = 1700000000123456ULL) {
  DecodedTransfer d;
  d.timestamp_us = t;
  d.last_frame_us = t;
  d.source_node = node;
  d.data_type_id = dtid;
  d.priority = 16;
  d.transfer_id = 3;
  d.payload = unhex(payload_hex);
  return d;
}

TEST(Describe, EscStatusText) {
  EXPECT_EQ(describe_text(transfer(1034, 21, "070000001a4c00c1d95cc7cfdb8c")),
            "1700000000.123456 node 21 uavcan.equipment.esc.Status tid 3 error_count=7 "
            "voltage=16.40625 current=-2.5 temperature=310.25 rpm=-12345 power_rating_pct=55 "
            "esc_index=3");
}

TEST(Describe, EscStatusJsonParses) {
  const std::string line = describe_json(transfer(1034, 21, "070000001a4c00c1d95cc7cfdb8c"));
  EXPECT_EQ(line.find('\n'), std::string::npos);
  const auto j = nlohmann::json::parse(line);
  EXPECT_DOUBLE_EQ(j["t"].get<double>(), 1700000000.123456);
  EXPECT_EQ(j["t_us"], 1700000000123456ULL);
  EXPECT_EQ(j["node"], 21);
  EXPECT_EQ(j["type"], "uavcan.equipment.esc.Status");
  EXPECT_EQ(j["dtid"], 1034);
  EXPECT_EQ(j["tid"], 3);
  EXPECT_EQ(j["prio"], 16);
  EXPECT_EQ(j["fields"]["rpm"], -12345);
  EXPECT_DOUBLE_EQ(j["fields"]["voltage"].get<double>(), 16.40625);
}

TEST(Describe, OtherMessages) {
  EXPECT_EQ(describe_text(transfer(1030, 10, "640273fd01cc38ff7c0200003fcf", 5'000'001)),
            "5.000001 node 10 uavcan.equipment.esc.RawCommand tid 3 "
            "cmd=[100,-100,2000,-2000,8191,-8192,0,4095]");
  EXPECT_EQ(describe_text(transfer(341, 42, "3930000055efbe", 0)),
            "0.000000 node 42 uavcan.protocol.NodeStatus tid 3 uptime_sec=12345 health=1 mode=2 "
            "sub_mode=5 vendor_specific_status_code=48879");
  const std::string imu = describe_text(transfer(
      1003, 60,
      "cdab89674523010ad7a33b003000b8003f0ad7233a0ad723bb295c0f3c000000b4e8486f12833a0ad7a3bac3f5"
      "483d1f211f211f2500380038003c"));
  EXPECT_NE(imu.find("uavcan.equipment.ahrs.RawIMU"), std::string::npos);
  EXPECT_NE(imu.find("rate_gyro_latest=[0.125,-0.5,1.75]"), std::string::npos);
  EXPECT_NE(imu.find("accelerometer_latest=[0,-0.25,9.8125]"), std::string::npos);
  EXPECT_NE(imu.find("covariance=[0.010002136,0.010002136,0.020004272,0.5,0.5,1]"),
            std::string::npos);
  const auto j = nlohmann::json::parse(describe_json(transfer(
      1003, 60,
      "cdab89674523010ad7a33b003000b8003f0ad7233a0ad723bb295c0f3c000000b4e8486f12833a0ad7a3bac3f5"
      "483d")));
  EXPECT_EQ(j["fields"]["timestamp_us"], 0x0123456789ABCDULL);
  EXPECT_EQ(j["fields"]["covariance"].size(), 0U);
  EXPECT_EQ(j["fields"]["rate_gyro_integral"].size(), 3U);
}

TEST(Describe, NonFiniteFloatsAreJsonNull) {
  EscStatus m;
  m.voltage = NAN;
  m.current = INFINITY;
  std::array<std::uint8_t, 14> buf{};
  ASSERT_TRUE(encode(m, buf));
  DecodedTransfer d = transfer(1034, 21, "");
  d.payload.assign(buf.begin(), buf.end());
  const auto j = nlohmann::json::parse(describe_json(d));
  EXPECT_TRUE(j["fields"]["voltage"].is_null());
  EXPECT_TRUE(j["fields"]["current"].is_null());
  EXPECT_NE(describe_text(d).find("voltage=nan current=inf"), std::string::npos);
}

TEST(Describe, UnknownAndUndecodable) {
  EXPECT_EQ(describe_text(transfer(1001, 5, "0102")),
            "1700000000.123456 node 5 dtid 1001 tid 3 payload=0102");
  EXPECT_EQ(describe_text(transfer(341, 5, "0102")),
            "1700000000.123456 node 5 uavcan.protocol.NodeStatus tid 3 "
            "error=\"payload too short\" payload=0102");
  const auto j = nlohmann::json::parse(describe_json(transfer(341, 5, "0102")));
  EXPECT_EQ(j["error"], "payload too short");
  EXPECT_EQ(j["payload"], "0102");
  EXPECT_FALSE(j.contains("fields"));
  const auto u = nlohmann::json::parse(describe_json(transfer(1001, 5, "")));
  EXPECT_TRUE(u["type"].is_null());
}

TEST(Describe, ConfiguredIds) {
  MessageIds ids;
  ids.raw_command = 20100;
  EXPECT_NE(describe_text(transfer(20100, 10, "fffc"), ids).find("RawCommand tid 3 cmd=[-1]"),
            std::string::npos);
  EXPECT_NE(describe_text(transfer(1030, 10, "fffc"), ids).find("dtid 1030"), std::string::npos);
}

DecodedTransfer service(std::uint16_t id, TransferKind kind, std::uint8_t src, std::uint8_t dst,
                        const char* payload_hex) {
  DecodedTransfer d = transfer(id, src, payload_hex, 5'000'000);
  d.kind = kind;
  d.destination_node = dst;
  return d;
}

TEST(Describe, ServicesNameTheirHalfAndDestination) {
  // Payloads: pydronecan golden vectors (test_protocol.cpp).
  EXPECT_EQ(describe_text(service(11, TransferKind::kServiceRequest, 10, 42,
                                  "000105000000000000004553435f494e444558")),
            "5.000000 node 10 uavcan.protocol.param.GetSet request to 42 tid 3 index=0 "
            "value.integer_value=5 name=\"ESC_INDEX\"");
  EXPECT_EQ(describe_text(
                service(11, TransferKind::kServiceResponse, 42, 10, "020000c0bf0002000000400058")),
            "5.000000 node 42 uavcan.protocol.param.GetSet response to 10 tid 3 "
            "value.real_value=-1.5 default_value=\"empty\" max_value.real_value=2 "
            "min_value=\"empty\" name=\"X\"");
  EXPECT_EQ(describe_text(service(1, TransferKind::kServiceRequest, 10, 42, "")),
            "5.000000 node 10 uavcan.protocol.GetNodeInfo request to 42 tid 3");
  EXPECT_EQ(describe_text(service(5, TransferKind::kServiceRequest, 10, 42, "1e1b55ceac")),
            "5.000000 node 10 uavcan.protocol.RestartNode request to 42 tid 3 "
            "magic_number=742196058910");
  EXPECT_EQ(describe_text(service(10, TransferKind::kServiceResponse, 42, 10, "9a785634120080")),
            "5.000000 node 42 uavcan.protocol.param.ExecuteOpcode response to 10 tid 3 "
            "argument=78187493530 ok=1");
  EXPECT_EQ(describe_text(service(200, TransferKind::kServiceRequest, 10, 42, "01")),
            "5.000000 node 10 service 200 request to 42 tid 3 payload=01");
  const auto j = nlohmann::json::parse(describe_json(service(
      1, TransferKind::kServiceResponse, 42, 10,
      "4d000000083412010501efbeadde08070605040302010203101112131415161718191a1b1c1d1e1f02aabb6f7267"
      "2e6172647570696c6f742e61705f706572697068")));
  EXPECT_EQ(j["type"], "uavcan.protocol.GetNodeInfo");
  EXPECT_EQ(j["kind"], "response");
  EXPECT_EQ(j["dst"], 10);
  EXPECT_EQ(j["fields"]["name"], "org.ardupilot.ap_periph");
  EXPECT_EQ(j["fields"]["status.uptime_sec"], 77);
  EXPECT_EQ(j["fields"]["software_version.vcs_commit"], 0xDEADBEEFU);
  EXPECT_EQ(j["fields"]["hardware_version.unique_id"], "101112131415161718191a1b1c1d1e1f");
  EXPECT_EQ(j["fields"]["hardware_version.certificate_of_authenticity"], "aabb");
}

TEST(Describe, AllocationArmingAndSafety) {
  DecodedTransfer a = transfer(1, 0, "55101112131415", 0);
  a.kind = TransferKind::kAnonymousMessage;
  EXPECT_EQ(describe_text(a),
            "0.000000 node 0 uavcan.protocol.dynamic_node_id.Allocation anonymous tid 3 "
            "node_id=42 first_part_of_unique_id=1 unique_id=\"101112131415\"");
  EXPECT_EQ(nlohmann::json::parse(describe_json(a))["kind"], "anonymous");
  EXPECT_EQ(describe_text(transfer(1100, 10, "ff", 0)),
            "0.000000 node 10 uavcan.equipment.safety.ArmingStatus tid 3 status=255");
  EXPECT_EQ(describe_text(transfer(20000, 10, "00", 0)),
            "0.000000 node 10 ardupilot.indication.SafetyState tid 3 status=0");
  // Message JSON has no kind/dst (unchanged format).
  EXPECT_FALSE(nlohmann::json::parse(describe_json(transfer(1100, 10, "ff"))).contains("kind"));
}

TEST(Describe, NamesAreEscapedIntoValidJson) {
  // GetSet request, index 0, empty value, name bytes '"', '\\', 0x01, 0xff.
  const auto d = service(11, TransferKind::kServiceRequest, 10, 42, "0000225c01ff");
  EXPECT_NE(describe_text(d).find("name=\"\\\"\\\\\\u0001\\u00ff\""), std::string::npos)
      << describe_text(d);
  const auto j = nlohmann::json::parse(describe_json(d));
  EXPECT_EQ(j["fields"]["name"], "\"\\\x01\u00ff");
}

TEST(Describe, CountersJson) {
  RxCounters c;
  c.frames = 10;
  c.bad_crc = 2;
  const auto j = nlohmann::json::parse(counters_json(c));
  EXPECT_EQ(j["frames"], 10);
  EXPECT_EQ(j["bad_crc"], 2);
  EXPECT_EQ(j.size(), c.named().size());
}

// A log as candump -L would record it: golden frames from pydronecan (see test_transport.cpp)
// with a corrupted transfer, foreign traffic and a malformed line mixed in.
constexpr const char* kLog =
    "# axisbench test log\n"
    "(1700000000.000100) vcan0 1001552A#3930000055efbec7\n"  // NodeStatus node 42
    "(1700000000.000200) vcan0 10040A15#71f1070000001a80\n"  // EscStatus node 21 (3 frames)
    "(1700000000.000300) vcan0 1003EB3C#4353cdab89674591\n"  // RawIMU node 60 interleaved
    "(1700000000.000400) vcan0 10040A15#4c00c1d95cc7cf20\n"
    "(1700000000.000500) vcan0 1003EB3C#23010ad7a33b0031\n"
    "(1700000000.000600) vcan0 10040A15#db8c40\n"
    "(1700000000.000700) vcan0 1003EB3C#3000b8003f0ad711\n"
    "(1700000000.000800) vcan0 1003EB3C#233a0ad723bb2931\n"
    "(1700000000.000900) vcan0 1003EB3C#5c0f3c000000b411\n"
    "(1700000000.001000) vcan0 1003EB3C#e8486f12833a0a31\n"
    "(1700000000.001100) vcan0 1003EB3C#d7a3bac3f5483d51\n"
    "(1700000000.001200) vcan0 123#0011\n"                   // standard frame: not DroneCAN
    "(1700000000.001300) vcan0 0804060A#b430640273fd019f\n"  // RawCommand, CRC corrupted below
    "(1700000000.001400) vcan0 0804060A#cc38ff7c0200003f\n"
    "(1700000000.001500) vcan0 0804060A#3fcf5e5f\n"           // one extra byte -> bad CRC
    "(1700000000.001600) vcan0 0804060AX#00\n"                // malformed line 17
    "(1700000000.001700) vcan0 1004060A#fffcc1\n"             // RawCommand node 10, single frame
    "(1700000000.001800) vcan0 1003EB3C#4353cdab89674592\n";  // RawIMU start left open at end

TEST(DecodeLog, DecodesTransfersAndCountsEverythingElse) {
  std::istringstream in(kLog);
  const LogDecodeResult r = decode_log(in, "can.log");
  EXPECT_EQ(r.lines, 19U);
  EXPECT_EQ(r.frames, 17U);
  ASSERT_EQ(r.log_errors.size(), 1U);
  EXPECT_EQ(r.log_errors[0].message, "can.log:17: bad hex in CAN id");
  ASSERT_EQ(r.transfers.size(), 4U);
  EXPECT_EQ(r.transfers[0].data_type_id, 341);
  EXPECT_EQ(r.transfers[1].data_type_id, 1034);
  EXPECT_EQ(r.transfers[1].timestamp_us, 1700000000000200ULL);  // first frame
  EXPECT_EQ(r.transfers[1].line, 7U);                           // last frame
  EXPECT_EQ(r.transfers[2].data_type_id, 1003);
  EXPECT_EQ(r.transfers[3].data_type_id, 1030);
  EXPECT_EQ(r.counters.not_extended, 1U);
  EXPECT_EQ(r.counters.bad_crc, 1U);
  EXPECT_EQ(r.counters.transfers, 4U);
  EXPECT_EQ(r.decode_errors, 0U);
  EXPECT_EQ(r.incomplete_at_end, 1U);
  EXPECT_EQ(describe_text(r.transfers[3]),
            "1700000000.001700 node 10 uavcan.equipment.esc.RawCommand tid 1 cmd=[-1]");
  const std::string summary = summary_text(r);
  EXPECT_NE(summary.find("transfers 4 (single-frame 2, multi-frame 2)"), std::string::npos);
  EXPECT_NE(summary.find("not_extended 1, bad_crc 1"), std::string::npos);
  EXPECT_NE(summary.find("malformed lines 1"), std::string::npos);
}

TEST(DecodeLog, ServicesBetweenAnyNodesAndAnonymousFramesAreDecoded) {
  // pydronecan golden frames (test_services.cpp): a GetSet request 10 -> 42 in three frames,
  // an anonymous Allocation, a RestartNode response, an ArmingStatus.
  std::istringstream in(
      "(1.000100) vcan0 1E0BAA8A#46b6000105000080\n"
      "(1.000200) vcan0 1E6F5D00#55101112131415c0\n"
      "(1.000300) vcan0 1E0BAA8A#0000000000455320\n"
      "(1.000400) vcan0 1E0BAA8A#435f494e44455840\n"
      "(1.000500) vcan0 1E050AAA#80c9\n"
      "(1.000600) vcan0 14044C0A#ffc2\n"
      "(1.000700) vcan0 1E0BAA8A#0000000000455320\n");  // a middle frame: truncated at start
  const LogDecodeResult r = decode_log(in, "svc.log");
  ASSERT_EQ(r.transfers.size(), 4U);
  EXPECT_EQ(r.decode_errors, 0U);
  EXPECT_EQ(describe_text(r.transfers[0]),
            "1.000200 node 0 uavcan.protocol.dynamic_node_id.Allocation anonymous tid 0 "
            "node_id=42 first_part_of_unique_id=1 unique_id=\"101112131415\"");
  EXPECT_EQ(describe_text(r.transfers[1]),
            "1.000100 node 10 uavcan.protocol.param.GetSet request to 42 tid 0 index=0 "
            "value.integer_value=5 name=\"ESC_INDEX\"");
  EXPECT_EQ(describe_text(r.transfers[2]),
            "1.000500 node 42 uavcan.protocol.RestartNode response to 10 tid 9 ok=1");
  EXPECT_EQ(r.transfers[3].data_type_id, 1100);
  EXPECT_EQ(r.counters.service_requests, 1U);
  EXPECT_EQ(r.counters.service_responses, 1U);
  EXPECT_EQ(r.counters.anonymous_transfers, 1U);
  EXPECT_EQ(r.counters.missed_start, 1U);  // the session ended: a repeat middle frame
  EXPECT_EQ(r.truncated_at_start, 0U);
  const std::string summary = summary_text(r);
  EXPECT_NE(summary.find("transfers 4 (single-frame 3, multi-frame 1), of which anonymous 1, "
                         "service requests 1, responses 1,"),
            std::string::npos)
      << summary;
  EXPECT_NE(summary.find("rejections: missed_start 1\n"), std::string::npos) << summary;
}

TEST(DecodeLog, StrictModeThrowsAtTheBadLine) {
  std::istringstream in(kLog);
  LogDecodeOptions o;
  o.mode = can::CandumpMode::kStrict;
  try {
    decode_log(in, "can.log", o);
    FAIL() << "expected a parse error";
  } catch (const can::CandumpParseError& e) {
    EXPECT_EQ(e.line(), 17U);
  }
}

TEST(DecodeLog, SourceFilterAndTimeouts) {
  std::istringstream in(kLog);
  LogDecodeOptions o;
  o.accepted_sources.reset();
  o.accepted_sources.set(60);
  const LogDecodeResult r = decode_log(in, "can.log", o);
  ASSERT_EQ(r.transfers.size(), 1U);
  EXPECT_EQ(r.transfers[0].source_node, 60);
  EXPECT_EQ(r.counters.source_filtered, 8U);  // frames of nodes 42 (1), 21 (3) and 10 (4)

  std::istringstream gap(
      "(10.000000) can0 1003EB3C#4353cdab89674591\n"
      "(13.000000) can0 1001552A#3930000055efbec7\n");  // 3 s later: the IMU transfer is stale
  const LogDecodeResult g = decode_log(gap, "gap.log");
  EXPECT_EQ(g.counters.timeout, 1U);
  EXPECT_EQ(g.incomplete_at_end, 0U);
  EXPECT_EQ(g.transfers.size(), 1U);
}

TEST(DecodeLog, ALogThatBeginsMidTransferIsTruncatedNotRejected) {
  // The RawIMU transfer of kLog (node 60) with its first frame cut off, as a recording that
  // starts while the bus is busy sees it, then a complete NodeStatus and a later RawIMU
  // continuation frame without its start, which is a real missed start.
  std::istringstream in(
      "(1.000500) vcan0 1003EB3C#23010ad7a33b0031\n"
      "(1.000700) vcan0 1003EB3C#3000b8003f0ad711\n"
      "(1.000800) vcan0 1001552A#3930000055efbec7\n"
      "(1.000900) vcan0 1003EB3C#4353cdab89674591\n"  // start: node 60 is now in sync
      "(1.001000) vcan0 1003EB3C#23010ad7a33b0031\n"
      "(1.001100) vcan0 1003EB3C#3000b8003f0ad711\n"
      "(1.001200) vcan0 1003EB3C#233a0ad723bb2931\n"
      "(1.001300) vcan0 1003EB3C#5c0f3c000000b411\n"
      "(1.001400) vcan0 1003EB3C#e8486f12833a0a31\n"
      "(1.001500) vcan0 1003EB3C#d7a3bac3f5483d51\n"
      "(1.001600) vcan0 1003EB3C#233a0ad723bb2931\n");  // continuation without a start
  const LogDecodeResult r = decode_log(in, "late.log");
  EXPECT_EQ(r.truncated_at_start, 2U);
  EXPECT_EQ(r.counters.missed_start, 1U);
  EXPECT_EQ(r.counters.rejected(), 1U);
  ASSERT_EQ(r.transfers.size(), 2U);
  EXPECT_EQ(r.transfers[1].data_type_id, 1003);
  EXPECT_NE(summary_text(r).find("truncated at start 2 frames"), std::string::npos);
}

}  // namespace
}  // namespace axisbench::dronecan
