// Replays every seed of tests/fuzz/corpus/<target>/ and every crash reproducer of
// tests/fuzz/crashes/<target>-* through the fuzz entry points (fuzz_targets.hpp), so the inputs
// libFuzzer found stay fixed in the normal (gcc) suite. A broken invariant aborts the test.

#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "axisbench/can/candump.hpp"
#include "fuzz_targets.hpp"

namespace {

namespace fs = std::filesystem;
using Entry = int (*)(const std::uint8_t*, std::size_t);

std::vector<std::uint8_t> read_all(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

std::size_t replay(const std::string& target, Entry entry) {
  const fs::path root = AXISBENCH_FUZZ_DIR;
  std::size_t n = 0;
  auto run = [&](const fs::path& p) {
    const auto bytes = read_all(p);
    SCOPED_TRACE(p.string());
    EXPECT_EQ(entry(bytes.data(), bytes.size()), 0);
    ++n;
  };
  if (fs::is_directory(root / "corpus" / target)) {
    for (const auto& e : fs::directory_iterator(root / "corpus" / target)) run(e.path());
  }
  if (fs::is_directory(root / "crashes")) {
    for (const auto& e : fs::directory_iterator(root / "crashes")) {
      if (e.path().filename().string().rfind(target + "-", 0) == 0) run(e.path());
    }
  }
  // Also the empty input.
  EXPECT_EQ(entry(nullptr, 0), 0);
  return n;
}

TEST(FuzzReplay, DronecanFrames) {
  EXPECT_GT(replay("dronecan", axisbench::fuzz::dronecan_frames), 0u);
}
TEST(FuzzReplay, CandumpLog) { EXPECT_GT(replay("candump", axisbench::fuzz::candump_log), 0u); }
TEST(FuzzReplay, ConfigText) { EXPECT_GT(replay("config", axisbench::fuzz::config_text), 0u); }
TEST(FuzzReplay, TunePlan) { EXPECT_GT(replay("tune", axisbench::fuzz::tune_plan), 0u); }
TEST(FuzzReplay, SpecParsers) { EXPECT_GT(replay("specs", axisbench::fuzz::spec_parsers), 0u); }

// Found by fuzz_candump_log: the reader took an interface name with NUL bytes that the writer
// refuses, so a frame read from a log could not be written back (crashes/candump-nul-*).
TEST(FuzzRegression, ANulByteInTheInterfaceNameIsAMalformedLine) {
  using namespace std::string_view_literals;
  const auto p = axisbench::can::parse_candump_line("(0000000001.000000) i\0nproc 123#00"sv);
  EXPECT_EQ(p.kind, axisbench::can::LineKind::kError);
  EXPECT_NE(std::string(p.error).find("NUL"), std::string::npos) << p.error;
  const auto ok = axisbench::can::parse_candump_line("(0000000001.000000) inproc 123#00");
  EXPECT_EQ(ok.kind, axisbench::can::LineKind::kFrame);
}

}  // namespace
