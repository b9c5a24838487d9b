// candump -L log writer and reader. The expected lines follow what canutils' candump writes
// with -L ("(%010lu.%06lu) %s %s", upper-case hex) and what canplayer reads back.
#include <array>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>
#include <string>

#include <gtest/gtest.h>

#include "axisbench/can/candump.hpp"

namespace axisbench::can {
namespace {

CanFrame ext(std::uint32_t id, std::initializer_list<std::uint8_t> bytes, std::uint64_t t) {
  std::array<std::uint8_t, 8> b{};
  std::size_t n = 0;
  for (auto x : bytes) b[n++] = x;
  return CanFrame::make(id, std::span<const std::uint8_t>(b.data(), n), true, t);
}

TEST(CandumpFormat, ExtendedFrameMatchesCandump) {
  const CanFrame f = ext(0x1F00A3C1, {1, 2, 3, 4, 5}, 1700000000123456ULL);
  EXPECT_EQ(format_candump_line(f, "vcan0"), "(1700000000.123456) vcan0 1F00A3C1#0102030405");
}

TEST(CandumpFormat, StandardFrameZeroPadsAndEmptyData) {
  CanFrame f;
  f.extended = false;
  f.id = 0x12;
  f.timestamp_us = 1'000'001;  // 1.000001 s
  EXPECT_EQ(format_candump_line(f, "can0"), "(0000000001.000001) can0 012#");
}

TEST(CandumpFormat, LowerCaseDigitsNeverWritten) {
  const CanFrame f = ext(0xABCDEF, {0xAB, 0xCD}, 0);
  EXPECT_EQ(format_candump_line(f, "can1"), "(0000000000.000000) can1 00ABCDEF#ABCD");
}

TEST(CandumpFormat, RejectsBadInputAndSmallBuffers) {
  const CanFrame f = ext(0x1F00A3C1, {1, 2, 3, 4, 5, 6, 7, 8}, UINT64_MAX);
  char big[kMaxCandumpLineLength];
  // The longest possible line fits the documented bound.
  EXPECT_EQ(format_candump_line(f, "abcdefghijklmno", big), kMaxCandumpLineLength);
  char small[20];
  EXPECT_EQ(format_candump_line(f, "vcan0", small), 0U);
  EXPECT_EQ(format_candump_line(f, ""), "");
  EXPECT_EQ(format_candump_line(f, "two words"), "");
  EXPECT_EQ(format_candump_line(f, "abcdefghijklmnop"), "");  // 16 > IFNAMSIZ-1
  CanFrame bad = f;
  bad.id = 0x20000000;
  EXPECT_EQ(format_candump_line(bad, "vcan0"), "");
}

TEST(CandumpParse, ParsesFrame) {
  const ParsedLine p = parse_candump_line("(1700000000.123456) vcan0 1F00A3C1#0102030405\n");
  ASSERT_EQ(p.kind, LineKind::kFrame) << p.error;
  EXPECT_EQ(p.interface, "vcan0");
  EXPECT_EQ(p.frame, ext(0x1F00A3C1, {1, 2, 3, 4, 5}, 1700000000123456ULL));
}

TEST(CandumpParse, AcceptsLowerCaseCrLfAndShortFraction) {
  const ParsedLine p = parse_candump_line("  (12.5)\tcan0   7ff#deadBEEF  \r\n");
  ASSERT_EQ(p.kind, LineKind::kFrame) << p.error;
  EXPECT_FALSE(p.frame.extended);
  EXPECT_EQ(p.frame.id, 0x7FFU);
  EXPECT_EQ(p.frame.timestamp_us, 12'500'000U);
  EXPECT_EQ(p.frame.dlc, 4);
  EXPECT_EQ(p.frame.data[3], 0xEF);
}

TEST(CandumpParse, IgnoresBlankAndCommentLines) {
  EXPECT_EQ(parse_candump_line("").kind, LineKind::kIgnored);
  EXPECT_EQ(parse_candump_line("   \t\r").kind, LineKind::kIgnored);
  EXPECT_EQ(parse_candump_line("# recorded by axisbench").kind, LineKind::kIgnored);
  EXPECT_EQ(parse_candump_line("  ; another comment").kind, LineKind::kIgnored);
}

struct BadLine {
  const char* line;
  const char* error;
};

class CandumpParseErrors : public ::testing::TestWithParam<BadLine> {};

TEST_P(CandumpParseErrors, NamesTheProblem) {
  const ParsedLine p = parse_candump_line(GetParam().line);
  ASSERT_EQ(p.kind, LineKind::kError);
  EXPECT_STREQ(p.error, GetParam().error);
}

INSTANTIATE_TEST_SUITE_P(
    Lines, CandumpParseErrors,
    ::testing::Values(
        BadLine{"1700000000.123456 vcan0 123#00", "expected '(' at the start of the timestamp"},
        BadLine{"(x) vcan0 123#00", "bad timestamp: expected digits after '('"},
        BadLine{"(17) vcan0 123#00", "bad timestamp: expected '.' after the seconds"},
        BadLine{"(17.) vcan0 123#00", "bad timestamp: expected decimals after '.'"},
        BadLine{"(17.1234567) vcan0 123#00", "bad timestamp: more than 6 decimals"},
        BadLine{"(17.123456 vcan0 123#00", "bad timestamp: expected ')'"},
        BadLine{"(99999999999999999999.000000) vcan0 123#00", "timestamp out of range"},
        BadLine{"(17.123456)vcan0 123#00", "expected a space after the timestamp"},
        BadLine{"(17.123456) vcan0", "missing frame after the interface name"},
        BadLine{"(17.123456) vcan0 12G#00", "bad hex in CAN id"},
        BadLine{"(17.123456) vcan0 #00", "missing CAN id"},
        BadLine{"(17.123456) vcan0 123 00", "missing '#' between CAN id and data"},
        BadLine{"(17.123456) vcan0 1234#00",
                "CAN id must have 3 (standard) or 8 (extended) hex digits"},
        BadLine{"(17.123456) vcan0 800#00", "standard CAN id exceeds 0x7FF"},
        BadLine{"(17.123456) vcan0 20000080#0000000000000000",
                "CAN id exceeds 29 bits (error frame?)"},
        BadLine{"(17.123456) vcan0 123#R", "remote (RTR) frames are not supported"},
        BadLine{"(17.123456) vcan0 123##1AABB", "CAN FD frames ('##') are not supported"},
        BadLine{"(17.123456) vcan0 123#0G", "bad hex in data field"},
        BadLine{"(17.123456) vcan0 123#001", "odd number of hex digits in data field"},
        BadLine{"(17.123456) vcan0 123#001122334455667788", "more than 8 data bytes"},
        BadLine{"(17.123456) vcan0 123#0011_9", "DLC suffix ('_') is not supported"},
        BadLine{"(17.123456) vcan0 123#0011 T", "unexpected text after data field"}));

TEST(CandumpRoundTrip, RandomFramesSurviveWriteThenRead) {
  std::mt19937_64 rng(20240611);
  std::vector<CanFrame> frames;
  std::ostringstream out;
  CandumpWriter writer(out, "vcan0");
  for (int i = 0; i < 500; ++i) {
    CanFrame f;
    f.extended = (rng() & 1U) != 0;
    f.id = static_cast<std::uint32_t>(rng()) & (f.extended ? kExtendedIdMask : kStandardIdMask);
    f.dlc = static_cast<std::uint8_t>(rng() % 9U);
    for (std::size_t k = 0; k < f.dlc; ++k) f.data[k] = static_cast<std::uint8_t>(rng());
    f.timestamp_us = rng() % 4'000'000'000'000'000ULL;
    ASSERT_TRUE(writer.write(f));
    frames.push_back(f);
    if (i % 50 == 0) out << "\n# comment\n";
  }
  EXPECT_EQ(writer.frames_written(), 500U);
  std::istringstream in(out.str());
  const CandumpLog log = read_candump(in, "mem.log", CandumpMode::kStrict);
  ASSERT_EQ(log.entries.size(), frames.size());
  EXPECT_TRUE(log.errors.empty());
  for (std::size_t i = 0; i < frames.size(); ++i) {
    EXPECT_EQ(log.entries[i].frame, frames[i]) << "frame " << i;
    EXPECT_EQ(log.entries[i].interface, "vcan0");
  }
}

TEST(CandumpWriter, AppliesOffsetAndRejectsNegativeTimes) {
  std::ostringstream out;
  CandumpWriter writer(out, "can0", 1'700'000'000'000'000LL);
  EXPECT_TRUE(writer.write(ext(0x10, {0xAA}, 250)));
  EXPECT_EQ(out.str(), "(1700000000.000250) can0 00000010#AA\n");

  std::ostringstream out2;
  CandumpWriter back(out2, "can0", -100);
  EXPECT_FALSE(back.write(ext(0x10, {}, 99)));
  EXPECT_TRUE(back.write(ext(0x10, {}, 100)));
  EXPECT_EQ(back.frames_rejected(), 1U);
  EXPECT_EQ(out2.str(), "(0000000000.000000) can0 00000010#\n");
  EXPECT_THROW(CandumpWriter(out2, "bad name"), std::invalid_argument);
}

constexpr const char* kMixedLog =
    "# header comment\n"                                // 1
    "(1700000000.000001) vcan0 1F00A3C1#0102\n"         // 2
    "\n"                                                // 3
    "(1700000000.000002) vcan0 1F00A3C1#01XY\n"         // 4 bad hex in data
    "(1700000000.000003) vcan0 123#\n"                  // 5
    "(1700000000.000004) vcan0 123#R\n"                 // 6 remote
    "; trailing comment\n"                              // 7
    "(1700000000.000005) vcan1 10000000#0011223344\n";  // 8

TEST(CandumpReader, LenientCollectsErrorsWithLineNumbers) {
  std::istringstream in(kMixedLog);
  const CandumpLog log = read_candump(in, "can.log", CandumpMode::kLenient);
  ASSERT_EQ(log.entries.size(), 3U);
  EXPECT_EQ(log.entries[0].line, 2U);
  EXPECT_EQ(log.entries[1].line, 5U);
  EXPECT_EQ(log.entries[2].line, 8U);
  EXPECT_EQ(log.entries[2].interface, "vcan1");
  EXPECT_EQ(log.lines, 8U);
  ASSERT_EQ(log.errors.size(), 2U);
  EXPECT_EQ(log.errors[0].line, 4U);
  EXPECT_EQ(log.errors[0].message, "can.log:4: bad hex in data field");
  EXPECT_EQ(log.errors[1].line, 6U);
  EXPECT_EQ(log.errors[1].message, "can.log:6: remote (RTR) frames are not supported");
}

TEST(CandumpReader, StrictThrowsAtFirstBadLine) {
  std::istringstream in(kMixedLog);
  CandumpReader reader(in, "can.log", CandumpMode::kStrict);
  CandumpEntry e;
  ASSERT_TRUE(reader.next(e));
  EXPECT_EQ(e.line, 2U);
  try {
    reader.next(e);
    FAIL() << "expected CandumpParseError";
  } catch (const CandumpParseError& err) {
    EXPECT_EQ(err.line(), 4U);
    EXPECT_STREQ(err.what(), "can.log:4: bad hex in data field");
  }
}

TEST(CandumpReader, ReadsFileAndReportsMissingFile) {
  const auto path = std::filesystem::temp_directory_path() / "axisbench_test_candump.log";
  {
    std::ofstream f(path);
    f << "(1.000000) vcan0 00000001#01\n(2.000000) vcan0 00000002#0\n";
  }
  const CandumpLog log = read_candump_file(path);
  ASSERT_EQ(log.entries.size(), 1U);
  ASSERT_EQ(log.errors.size(), 1U);
  EXPECT_EQ(log.errors[0].message, path.string() + ":2: odd number of hex digits in data field");
  std::filesystem::remove(path);
  EXPECT_THROW(read_candump_file(path), std::runtime_error);
}

TEST(CandumpReader, GivesUpOnInputWithNoFrameAndKeepsOnlyTheFirstErrors) {
  std::string garbage;
  for (int i = 0; i < 500; ++i) garbage += "not a frame\n";
  std::istringstream in(garbage);
  CandumpReader reader(in, "x.bin");
  reader.set_max_errors_kept(20);
  reader.set_give_up_after(100);
  CandumpEntry e;
  EXPECT_FALSE(reader.next(e));
  EXPECT_TRUE(reader.gave_up());
  EXPECT_EQ(reader.lines_read(), 100U);  // stopped there, the other 400 lines unread
  EXPECT_EQ(reader.error_count(), 100U);
  EXPECT_EQ(reader.errors().size(), 20U);
}

TEST(CandumpReader, NeverGivesUpOnceAFrameParsed) {
  std::string log = "(1.000000) vcan0 00000001#01\n";
  for (int i = 0; i < 300; ++i) log += "not a frame\n";
  log += "(2.000000) vcan0 00000002#02\n";
  std::istringstream in(log);
  CandumpReader reader(in, "can.log");
  reader.set_give_up_after(100);
  const CandumpLog all = [&] {
    CandumpLog l;
    CandumpEntry e;
    while (reader.next(e)) l.entries.push_back(e);
    return l;
  }();
  EXPECT_EQ(all.entries.size(), 2U);
  EXPECT_FALSE(reader.gave_up());
  EXPECT_EQ(reader.error_count(), 300U);
}

}  // namespace
}  // namespace axisbench::can
