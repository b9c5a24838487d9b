// Message encode/decode against golden payloads, random round trips, and length checks.
//
// Golden payloads: pydronecan (github.com/dronecan/pydronecan at 08cda37) with the DSDL of
// github.com/dronecan/DSDL at b4653c7, run from a scratch folder outside the repo:
//   msg = dronecan.uavcan.equipment.esc.Status(error_count=7, voltage=16.4, ...)
//   Transfer(payload=msg, ...).payload          -> TAO payload (what goes on classic CAN)
//   bytes_from_bits(msg._pack(tao=False))       -> non-TAO payload
// The same payloads went through libcanard's canardBroadcast()/canardHandleRxFrame() unchanged
// (see test_transport.cpp). Signatures: pydronecan get_data_type_signature() of each type.
#include <array>
#include <bit>
#include <cmath>
#include <cstdint>
#include <random>

#include <gtest/gtest.h>

#include "axisbench/dronecan/float16.hpp"
#include "axisbench/dronecan/messages.hpp"
#include "axisbench/dronecan/protocol.hpp"
#include "test_util.hpp"

namespace axisbench::dronecan {
namespace {

using testing::hex;
using testing::unhex;

template <class Msg, class... Tao>
std::string encode_hex(const Msg& m, Tao... tao) {
  std::array<std::uint8_t, Msg::kMaxEncodedSize> buf{};
  const auto n = encode(m, buf, tao...);
  EXPECT_TRUE(n.has_value());
  return hex(std::span<const std::uint8_t>(buf.data(), n.value_or(0)));
}

float q16(float v) { return float_from_float16(float16_from_float(v)); }

TEST(DataTypes, SignaturesAndDefaultIdsFromDsdl) {
  // pydronecan get_data_type_signature() / default_dtid; max payload = ceil(DSDL max bits / 8).
  EXPECT_EQ(RawCommand::kType.id, 1030);
  EXPECT_EQ(RawCommand::kType.signature, 0x217F5C87D7EC951DULL);
  EXPECT_EQ(RawCommand::kType.max_payload, 36U);  // 285 bits
  EXPECT_EQ(EscStatus::kType.id, 1034);
  EXPECT_EQ(EscStatus::kType.signature, 0xA9AF28AEA2FBB254ULL);
  EXPECT_EQ(EscStatus::kType.max_payload, 14U);  // 110 bits
  EXPECT_EQ(RawImu::kType.id, 1003);
  EXPECT_EQ(RawImu::kType.signature, 0x8280632C40E574B5ULL);
  EXPECT_EQ(RawImu::kType.max_payload, 120U);  // 958 bits
  EXPECT_EQ(NodeStatus::kType.id, 341);
  EXPECT_EQ(NodeStatus::kType.signature, 0x0F0868D0C1A7C6F1ULL);
  EXPECT_EQ(NodeStatus::kType.max_payload, 7U);  // 56 bits

  const auto t = bench_data_types(
      {.raw_command = 20100, .esc_status = 1034, .raw_imu = 1003, .node_status = 341});
  EXPECT_EQ(t[0].id, 20100);
  EXPECT_EQ(t[0].signature, RawCommand::kType.signature);
}

// --- NodeStatus -------------------------------------------------------------------------------

TEST(NodeStatusMsg, Golden) {
  NodeStatus m;
  m.uptime_sec = 12345;
  m.health = NodeStatus::kHealthWarning;
  m.mode = NodeStatus::kModeMaintenance;
  m.sub_mode = 5;
  m.vendor_specific_status_code = 0xBEEF;
  EXPECT_EQ(encode_hex(m), "3930000055efbe");
  NodeStatus d;
  ASSERT_EQ(decode(unhex("3930000055efbe"), d), DecodeStatus::kOk);
  EXPECT_EQ(d, m);
}

TEST(NodeStatusMsg, LengthChecksAndSaturation) {
  NodeStatus d;
  EXPECT_EQ(decode(unhex("3930000055ef"), d), DecodeStatus::kTooShort);
  EXPECT_EQ(decode(unhex("3930000055efbe00"), d), DecodeStatus::kTooLong);
  NodeStatus m;
  m.health = 9;  // uint2 saturates to 3
  m.mode = 200;  // uint3 saturates to 7
  ASSERT_EQ(decode(unhex(encode_hex(m)), d), DecodeStatus::kOk);
  EXPECT_EQ(d.health, 3);
  EXPECT_EQ(d.mode, 7);
  std::array<std::uint8_t, 6> small{};
  EXPECT_FALSE(encode(m, small).has_value());
}

// --- RawCommand -------------------------------------------------------------------------------

RawCommand command(std::initializer_list<std::int16_t> values) {
  RawCommand m;
  for (std::int16_t v : values) m.cmd[m.cmd_count++] = v;
  return m;
}

TEST(RawCommandMsg, GoldenSingleAndMultiFramePayloads) {
  EXPECT_EQ(encode_hex(command({0, 8191, -8192, 1234})), "0003fdf0083484");
  EXPECT_EQ(encode_hex(command({100, -100, 2000, -2000, 8191, -8192, 0, 4095})),
            "640273fd01cc38ff7c0200003fcf");
  EXPECT_EQ(encode_hex(command({})), "");
  EXPECT_EQ(encode_hex(command({-1})), "fffc");
  // Without TAO: a 5-bit length prefix (pydronecan _pack(tao=False)).
  EXPECT_EQ(encode_hex(command({0, 8191, -8192, 1234}), false), "20001fef8041a420");
  EXPECT_EQ(encode_hex(command({100, -100, 2000, -2000, 8191, -8192, 0, 4095}), false),
            "4320139fe80e61c7fbe0100001fe78");
  EXPECT_EQ(encode_hex(command({}), false), "00");
  EXPECT_EQ(encode_hex(command({-1}), false), "0fffe0");
}

TEST(RawCommandMsg, DecodeGolden) {
  RawCommand d;
  ASSERT_EQ(decode(unhex("640273fd01cc38ff7c0200003fcf"), d), DecodeStatus::kOk);
  EXPECT_EQ(d, command({100, -100, 2000, -2000, 8191, -8192, 0, 4095}));
  ASSERT_EQ(decode(unhex("4320139fe80e61c7fbe0100001fe78"), d, false), DecodeStatus::kOk);
  EXPECT_EQ(d, command({100, -100, 2000, -2000, 8191, -8192, 0, 4095}));
  ASSERT_EQ(decode({}, d), DecodeStatus::kOk);
  EXPECT_EQ(d.cmd_count, 0);
}

TEST(RawCommandMsg, SaturatesToInt14) {
  RawCommand d;
  ASSERT_EQ(decode(unhex(encode_hex(command({20000, -20000, 8192}))), d), DecodeStatus::kOk);
  EXPECT_EQ(d, command({8191, -8192, 8191}));
}

TEST(RawCommandMsg, LengthChecks) {
  RawCommand d;
  // 3 bytes = 24 bits: one 14-bit element and 10 bits left, which no encoder pads with.
  EXPECT_EQ(decode(unhex("fffc00"), d), DecodeStatus::kBadArrayLength);
  EXPECT_EQ(decode(std::vector<std::uint8_t>(36, 0), d), DecodeStatus::kTooLong);
  EXPECT_EQ(decode(std::vector<std::uint8_t>(35, 0), d), DecodeStatus::kOk);  // 20 commands
  EXPECT_EQ(d.cmd_count, 20);
  // Non-TAO: the length prefix must match the size.
  EXPECT_EQ(decode(unhex("20001fef8041a4"), d, false), DecodeStatus::kTooShort);
  EXPECT_EQ(decode(unhex("20001fef8041a42000"), d, false), DecodeStatus::kTooLong);
  EXPECT_EQ(decode(unhex("f8"), d, false), DecodeStatus::kBadArrayLength);  // 31 > 20
  EXPECT_EQ(decode({}, d, false), DecodeStatus::kTooShort);
  RawCommand m;
  m.cmd_count = 21;
  std::array<std::uint8_t, 64> buf{};
  EXPECT_FALSE(encode(m, buf).has_value());
}

TEST(RawCommandMsg, RandomRoundTrip) {
  std::mt19937 rng(1030);
  std::uniform_int_distribution<int> value(RawCommand::kCmdMin, RawCommand::kCmdMax);
  for (int i = 0; i < 2000; ++i) {
    RawCommand m;
    m.cmd_count = static_cast<std::uint8_t>(rng() % (RawCommand::kMaxCommands + 1));
    for (std::size_t k = 0; k < m.cmd_count; ++k) m.cmd[k] = static_cast<std::int16_t>(value(rng));
    for (bool tao : {true, false}) {
      std::array<std::uint8_t, RawCommand::kMaxEncodedSize> buf{};
      const auto n = encode(m, buf, tao);
      ASSERT_TRUE(n);
      EXPECT_EQ(*n, encoded_size(m, tao));
      RawCommand d;
      ASSERT_EQ(decode(std::span(buf).first(*n), d, tao), DecodeStatus::kOk);
      ASSERT_EQ(d, m);
    }
  }
}

// --- EscStatus --------------------------------------------------------------------------------

EscStatus golden_status() {
  EscStatus m;
  m.error_count = 7;
  m.voltage = 16.4F;
  m.current = -2.5F;
  m.temperature = 310.15F;
  m.rpm = -12345;
  m.power_rating_pct = 55;
  m.esc_index = 3;
  return m;
}

TEST(EscStatusMsg, Golden) {
  EXPECT_EQ(encode_hex(golden_status()), "070000001a4c00c1d95cc7cfdb8c");
  EscStatus d;
  ASSERT_EQ(decode(unhex("070000001a4c00c1d95cc7cfdb8c"), d), DecodeStatus::kOk);
  EXPECT_EQ(d.error_count, 7U);
  EXPECT_EQ(d.voltage, 16.40625F);  // float16 0x4c1a
  EXPECT_EQ(d.current, -2.5F);
  EXPECT_EQ(d.temperature, 310.25F);  // float16 0x5cd9
  EXPECT_EQ(d.rpm, -12345);
  EXPECT_EQ(d.power_rating_pct, 55);
  EXPECT_EQ(d.esc_index, 3);
}

TEST(EscStatusMsg, SaturationAndSpecialFloats) {
  EscStatus m = golden_status();
  m.rpm = 1'000'000;
  m.power_rating_pct = 200;
  m.esc_index = 40;
  m.voltage = 1e9F;  // saturates to 65504
  m.current = NAN;   // "unknown fields should be set to NAN" (DSDL)
  m.temperature = -INFINITY;
  EscStatus d;
  ASSERT_EQ(decode(unhex(encode_hex(m)), d), DecodeStatus::kOk);
  EXPECT_EQ(d.rpm, 131071);
  EXPECT_EQ(d.power_rating_pct, 127);
  EXPECT_EQ(d.esc_index, 31);
  EXPECT_EQ(d.voltage, 65504.0F);
  EXPECT_TRUE(std::isnan(d.current));
  EXPECT_EQ(d.temperature, -INFINITY);
  m.rpm = -1'000'000;
  ASSERT_EQ(decode(unhex(encode_hex(m)), d), DecodeStatus::kOk);
  EXPECT_EQ(d.rpm, -131072);
}

TEST(EscStatusMsg, LengthChecks) {
  EscStatus d;
  EXPECT_EQ(decode(unhex("070000001a4c00c1d95cc7cfdb"), d), DecodeStatus::kTooShort);
  EXPECT_EQ(decode(unhex("070000001a4c00c1d95cc7cfdb8c00"), d), DecodeStatus::kTooLong);
}

TEST(EscStatusMsg, RandomRoundTrip) {
  std::mt19937 rng(1034);
  std::uniform_real_distribution<float> real(-1000.0F, 1000.0F);
  for (int i = 0; i < 2000; ++i) {
    EscStatus m;
    m.error_count = static_cast<std::uint32_t>(rng());
    m.voltage = q16(real(rng));
    m.current = q16(real(rng));
    m.temperature = q16(real(rng));
    m.rpm = std::uniform_int_distribution<std::int32_t>(-131072, 131071)(rng);
    m.power_rating_pct = static_cast<std::uint8_t>(rng() % 128);
    m.esc_index = static_cast<std::uint8_t>(rng() % 32);
    EscStatus d;
    ASSERT_EQ(decode(unhex(encode_hex(m)), d), DecodeStatus::kOk);
    ASSERT_EQ(d, m);
  }
}

// --- RawImu -----------------------------------------------------------------------------------

RawImu golden_imu() {
  RawImu m;
  m.timestamp_us = 0x0123456789ABCD;
  m.integration_interval = 0.005F;
  m.rate_gyro_latest = {0.125F, -0.5F, 1.75F};
  m.rate_gyro_integral = {0.000625F, -0.0025F, 0.00875F};
  m.accelerometer_latest = {0.0F, -0.25F, 9.8125F};
  m.accelerometer_integral = {0.001F, -0.00125F, 0.0490625F};
  return m;
}

constexpr const char* kImuFixed =
    "cdab89674523010ad7a33b003000b8003f0ad7233a0ad723bb295c0f3c000000b4e8486f12833a0ad7a3bac3f548"
    "3d";

TEST(RawImuMsg, GoldenWithoutAndWithCovariance) {
  RawImu m = golden_imu();
  EXPECT_EQ(encode_hex(m), kImuFixed);
  EXPECT_EQ(encode_hex(m, false), std::string(kImuFixed) + "00");
  const float cov[] = {0.01F, 0.01F, 0.02F, 0.5F, 0.5F, 1.0F};
  for (float c : cov) m.covariance[m.covariance_count++] = c;
  EXPECT_EQ(encode_hex(m), std::string(kImuFixed) + "1f211f211f2500380038003c");
  EXPECT_EQ(encode_hex(m, false), std::string(kImuFixed) + "187c847c847c9400e000e000f0");
  EXPECT_EQ(encoded_size(m), 59U);
  EXPECT_EQ(encoded_size(m, false), 60U);

  RawImu d;
  ASSERT_EQ(decode(unhex(std::string(kImuFixed) + "1f211f211f2500380038003c"), d),
            DecodeStatus::kOk);
  EXPECT_EQ(d.timestamp_us, 0x0123456789ABCDU);
  EXPECT_EQ(d.integration_interval, 0.005F);
  EXPECT_EQ(d.rate_gyro_latest[2], 1.75F);
  EXPECT_EQ(d.rate_gyro_integral[1], -0.0025F);
  EXPECT_EQ(d.accelerometer_latest[2], 9.8125F);
  EXPECT_EQ(d.accelerometer_integral[2], 0.0490625F);
  ASSERT_EQ(d.covariance_count, 6);
  EXPECT_EQ(d.covariance[0], q16(0.01F));
  EXPECT_EQ(d.covariance[5], 1.0F);
  m.covariance[0] = q16(0.01F);
  m.covariance[1] = q16(0.01F);
  m.covariance[2] = q16(0.02F);
  EXPECT_EQ(d, m);
  ASSERT_EQ(decode(unhex(std::string(kImuFixed) + "187c847c847c9400e000e000f0"), d, false),
            DecodeStatus::kOk);
  EXPECT_EQ(d, m);
}

TEST(RawImuMsg, TimestampIsTruncatedTo56Bits) {
  RawImu m = golden_imu();
  m.timestamp_us = 0xFF00000000000001ULL;
  RawImu d;
  ASSERT_EQ(decode(unhex(encode_hex(m)), d), DecodeStatus::kOk);
  EXPECT_EQ(d.timestamp_us, 1U);
}

TEST(RawImuMsg, LengthChecks) {
  RawImu d;
  const auto fixed = unhex(kImuFixed);
  EXPECT_EQ(decode(std::span(fixed).first(46), d), DecodeStatus::kTooShort);
  auto odd = fixed;
  odd.push_back(0x12);  // half a float16
  EXPECT_EQ(decode(odd, d), DecodeStatus::kBadArrayLength);
  EXPECT_EQ(decode(std::vector<std::uint8_t>(47 + 72, 0), d), DecodeStatus::kOk);
  EXPECT_EQ(d.covariance_count, 36);
  EXPECT_EQ(decode(std::vector<std::uint8_t>(47 + 74, 0), d), DecodeStatus::kTooLong);
  EXPECT_EQ(decode(fixed, d, false), DecodeStatus::kTooShort);  // no room for the length
}

TEST(RawImuMsg, RandomRoundTrip) {
  std::mt19937_64 rng(1003);
  std::uniform_real_distribution<float> real(-100.0F, 100.0F);
  for (int i = 0; i < 1000; ++i) {
    RawImu m;
    m.timestamp_us = rng() & RawImu::kTimestampMask;
    m.integration_interval = real(rng);
    for (float& v : m.rate_gyro_latest) v = q16(real(rng));
    for (float& v : m.rate_gyro_integral) v = real(rng);
    for (float& v : m.accelerometer_latest) v = q16(real(rng));
    for (float& v : m.accelerometer_integral) v = real(rng);
    m.covariance_count = static_cast<std::uint8_t>(rng() % (RawImu::kMaxCovariance + 1));
    for (std::size_t k = 0; k < m.covariance_count; ++k) m.covariance[k] = q16(real(rng));
    for (bool tao : {true, false}) {
      std::array<std::uint8_t, RawImu::kMaxEncodedSize> buf{};
      const auto n = encode(m, buf, tao);
      ASSERT_TRUE(n);
      ASSERT_EQ(*n, encoded_size(m, tao));
      RawImu d;
      ASSERT_EQ(decode(std::span(buf).first(*n), d, tao), DecodeStatus::kOk);
      ASSERT_EQ(d, m);
    }
  }
}

TEST(NodeStatusMsg, RandomRoundTrip) {
  std::mt19937 rng(341);
  for (int i = 0; i < 2000; ++i) {
    NodeStatus m;
    m.uptime_sec = static_cast<std::uint32_t>(rng());
    m.health = static_cast<std::uint8_t>(rng() % 4);
    m.mode = static_cast<std::uint8_t>(rng() % 8);
    m.sub_mode = static_cast<std::uint8_t>(rng() % 8);
    m.vendor_specific_status_code = static_cast<std::uint16_t>(rng());
    NodeStatus d;
    ASSERT_EQ(decode(unhex(encode_hex(m)), d), DecodeStatus::kOk);
    ASSERT_EQ(d, m);
  }
}

// The names `axisbench nodes` gives the types it hears: the decoded types by their own kType
// names, the others a universal AP_Periph board sends by their DSDL names.
TEST(StandardNames, DecodedTypesKeepTheirNamesAndOthersAreNamedByTheirDsdlId) {
  for (const auto& t : bench_data_types()) EXPECT_EQ(standard_message_name(t.id), t.name);
  for (const auto& t : protocol_data_types()) {
    if (!t.service) {
      EXPECT_EQ(standard_message_name(t.id), t.name) << t.id;
    }
  }
  EXPECT_EQ(standard_message_name(1001), "uavcan.equipment.ahrs.MagneticFieldStrength");
  EXPECT_EQ(standard_message_name(1028), "uavcan.equipment.air_data.StaticPressure");
  EXPECT_EQ(standard_message_name(1063), "uavcan.equipment.gnss.Fix2");
  EXPECT_EQ(standard_message_name(20003), "ardupilot.gnss.Status");
  EXPECT_EQ(standard_message_name(16383), "");  // not one the bench reassembles
  EXPECT_EQ(standard_message_name(4242), "");
}

// NodeStatus's health and mode have one text each, the console's, the session log's and
// session.json's alike.
TEST(NodeStatus, HealthAndModeHaveOneTextEach) {
  EXPECT_STREQ(health_name(NodeStatus::kHealthOk), "ok");
  EXPECT_STREQ(health_name(NodeStatus::kHealthWarning), "warning");
  EXPECT_STREQ(health_name(NodeStatus::kHealthError), "error");
  EXPECT_STREQ(health_name(NodeStatus::kHealthCritical), "critical");
  EXPECT_STREQ(health_name(4), "?");
  EXPECT_STREQ(mode_name(NodeStatus::kModeOperational), "operational");
  EXPECT_STREQ(mode_name(NodeStatus::kModeInitialization), "initialization");
  EXPECT_STREQ(mode_name(NodeStatus::kModeMaintenance), "maintenance");
  EXPECT_STREQ(mode_name(NodeStatus::kModeSoftwareUpdate), "software update");
  EXPECT_STREQ(mode_name(NodeStatus::kModeOffline), "offline");
  EXPECT_STREQ(mode_name(5), "?");
}

}  // namespace
}  // namespace axisbench::dronecan
