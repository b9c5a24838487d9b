// Replays every seed of tests/fuzz/corpus/<target>/ and every crash reproducer of
// tests/fuzz/crashes/<target>-* through the fuzz entry points (fuzz_targets.hpp), so the inputs
// libFuzzer found stay fixed in the normal (gcc) suite. A broken invariant aborts the test.

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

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
  for (const auto& e : fs::directory_iterator(root / "crashes")) {
    if (e.path().filename().string().rfind(target + "-", 0) == 0) run(e.path());
  }
  // Also the empty input.
  EXPECT_EQ(entry(nullptr, 0), 0);
  return n;
}

TEST(FuzzReplay, DronecanFrames) { EXPECT_GT(replay("dronecan", axisbench::fuzz::dronecan_frames), 0u); }
TEST(FuzzReplay, CandumpLog) { EXPECT_GT(replay("candump", axisbench::fuzz::candump_log), 0u); }
TEST(FuzzReplay, ConfigText) { EXPECT_GT(replay("config", axisbench::fuzz::config_text), 0u); }
TEST(FuzzReplay, TunePlan) { EXPECT_GT(replay("tune", axisbench::fuzz::tune_plan), 0u); }
TEST(FuzzReplay, SpecParsers) { EXPECT_GT(replay("specs", axisbench::fuzz::spec_parsers), 0u); }

}  // namespace
