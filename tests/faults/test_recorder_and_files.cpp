// The disk filling up under the recorder (a real tmpfs of a few hundred kB: needs root, else
// skipped), and calibration files that are unreadable, half-written, or wrong (extending
// tests/bench/test_session.cpp's CorruptCalibrationFileIsRefusedBeforeAnythingSpins).

#include <fcntl.h>
#include <sys/mount.h>
#include <sys/stat.h>
#include <sys/statvfs.h>
#include <unistd.h>

#include <atomic>
#include <fstream>

#include <gtest/gtest.h>

#include "../bench/disk_test_support.hpp"
#include "axisbench/cli/cli.hpp"
#include "fault_test_support.hpp"

namespace axisbench::bench {
namespace {

namespace fs = std::filesystem;
using testing::fill_disk_leaving;
using testing::TinyDisk;

struct DiskFullRun {
  int exit_code = -1;
  fs::path dir;
  std::string log;
};

// The disk (a tmpfs of 4 MB, enough for the pre-arm free-space check of a 9 s session) fills
// up once the session has started: 512 kB are left, which the session's ~100 kB/s of can.log
// and CSV fill in closed loop (from ~3 s), around 5 s.
DiskFullRun run_on_full_disk(const fs::path& mount_point) {
  RunOptions o;
  o.config.session.calibration_file = (mount_point / "none.json").string();
  o.profile_spec = "hold:value=0";
  o.duration_s = 9.0;
  o.virtual_clock = false;  // the recorder flushes on real time (every 0.5 s)
  o.quiet = true;
  o.out_dir = (mount_point / "session").string();
  OperatorSignals no_signals;
  DiskFullRun r;
  r.dir = o.out_dir;
  try {
    r.exit_code = exit_status(
        run_session(o, no_signals, [&](Recorder&) { fill_disk_leaving(mount_point, 512 * 1024); }));
  } catch (const std::exception& e) {
    r.exit_code = kExitInternal;  // what main() turns an escaped exception into
    r.log = e.what();
  }
  return r;
}

TEST(DiskFull, TheSessionAbortsSafelyAndItsFilesStayReadable) {
  const auto mount_point = testing::fresh_dir("tinydisk");
  TinyDisk disk(mount_point, "4m");
  if (!disk.mounted()) GTEST_SKIP() << "needs root to mount a tmpfs";
  const auto r = run_on_full_disk(mount_point);
  // The abort happened and was logged, motors zeroed from the detecting row on.
  std::ifstream log_in(r.dir / "session.log");
  const std::string log((std::istreambuf_iterator<char>(log_in)), std::istreambuf_iterator<char>());
  EXPECT_NE(log.find("ABORT in closed_loop: the recorder cannot write the session files"),
            std::string::npos)
      << log;
  const auto csv = testing::read_csv(r.dir / "session.csv", /*allow_torn_last_line=*/true);
  ASSERT_GT(csv.rows.size(), 100u);
  // The CSV on disk ends where the disk filled up; what made it there reads back.
  bool saw_closed_loop = false;
  for (std::size_t i = 0; i < csv.rows.size(); ++i) {
    saw_closed_loop = saw_closed_loop || csv.text(i, "state") == "closed_loop";
    if (csv.text(i, "state") == "aborted") {
      EXPECT_EQ(csv.number(i, "esc_cmd_0"), 0.0);
      EXPECT_EQ(csv.number(i, "esc_cmd_1"), 0.0);
    }
  }
  EXPECT_TRUE(saw_closed_loop);
  // can.log reads back (its last line may be torn: lenient reading counts one bad line at most).
  std::ifstream can_in(r.dir / "can.log");
  const auto decoded = dronecan::decode_log(can_in, "can.log");
  EXPECT_LE(decoded.log_errors.size(), 1u);
  EXPECT_GT(decoded.transfers.size(), 1000u);
  // session.json parses (the one written at the start at least).
  const auto j = testing::read_json(r.dir / "session.json");
  EXPECT_TRUE(j.contains("config"));
  // Detection latency: from the last frame that reached can.log to the abort (log line).
  const auto abort_at = log.find("s: ABORT in");
  ASSERT_NE(abort_at, std::string::npos);
  const auto line_start = log.rfind("] ", abort_at) + 2;
  const double abort_t = std::stod(log.substr(line_start, abort_at - line_start));
  const double last_row_t = csv.number(csv.rows.size() - 1, "t_s");
  testing::FaultFigures f;
  f.monitor = "recorder write failure";
  f.fault = "disk full (512 kB left on a tmpfs)";
  f.fault_at_s = last_row_t;
  f.detected_at_s = abort_t;
  f.reason = "the recorder cannot write the session files (disk full?)";
  f.files_intact = decoded.log_errors.size() <= 1;
  f.notes =
      "fault time = last CSV row on disk (" + std::to_string(last_row_t) + " s); exit status " +
      std::to_string(r.exit_code) +
      (j["end_state"] == "running" ? ", final session.json NOT written (end_state 'running')" : "");
  testing::report(f);
  std::printf("disk full: exit %d, %s\n", r.exit_code, r.log.c_str());
}

// The final session.json is written into space set aside at the start (DiskReserve), so the
// abort's record survives the full disk.
TEST(DiskFull, SessionJsonIsFinalisedWithTheAbortReasonOnAFullDisk) {
  const auto mount_point = testing::fresh_dir("tinydisk2");
  TinyDisk disk(mount_point, "4m");
  if (!disk.mounted()) GTEST_SKIP() << "needs root to mount a tmpfs";
  const auto r = run_on_full_disk(mount_point);
  EXPECT_EQ(r.exit_code, kExitAborted) << r.log;
  const auto j = testing::read_json(r.dir / "session.json");
  EXPECT_EQ(j["end_state"], "aborted");
  EXPECT_NE(j["abort_reason"].get<std::string>().find("recorder cannot write"), std::string::npos);
  EXPECT_FALSE(fs::exists(r.dir / "session.json.tmp"));
  EXPECT_FALSE(fs::exists(r.dir / ".session.json.reserve"));
}

// session.log sets room aside when it opens (AppendReserve): a line logged once the disk is
// full (the abort that says so) lands, and what was not used is given back at the end.
TEST(DiskFull, ALineLoggedAfterTheDiskFilledUpStillReachesSessionLog) {
  const auto mount_point = testing::fresh_dir("tinydisk3");
  TinyDisk disk(mount_point, "1m");
  if (!disk.mounted()) GTEST_SKIP() << "needs root to mount a tmpfs";
  RecorderOptions ro;
  ro.dir = mount_point / "session";
  ro.status_line = false;
  fs::create_directories(ro.dir);
  const std::string line = "ABORT in closed_loop: the recorder cannot write the session files";
  {
    Recorder recorder(ro);
    ASSERT_TRUE(fill_disk_leaving(mount_point, 0));
    recorder.event(0, EventLevel::kInfo, "session started");
    recorder.event(1000, EventLevel::kError, "{}", line);
    recorder.stop();
  }
  std::ifstream log_in(ro.dir / "session.log");
  const std::string log((std::istreambuf_iterator<char>(log_in)), std::istreambuf_iterator<char>());
  EXPECT_NE(log.find("session started"), std::string::npos) << log;
  EXPECT_NE(log.find(line), std::string::npos) << log;
  struct stat st {};
  ASSERT_EQ(::stat((ro.dir / "session.log").c_str(), &st), 0);
  EXPECT_LE(static_cast<std::uint64_t>(st.st_blocks) * 512,
            (static_cast<std::uint64_t>(st.st_size) + 4095) / 4096 * 4096)
      << "the unused room is given back";
}

struct CalibrationCase {
  const char* name;
  const char* content;   ///< nullptr: a directory at the file's path (unreadable as a file)
  const char* fragment;  ///< in the refusal
};

class BadCalibration : public ::testing::TestWithParam<CalibrationCase> {};

TEST_P(BadCalibration, IsRefusedBeforeAnythingSpinsNamingTheFile) {
  const auto& c = GetParam();
  const auto dir = testing::fresh_dir(std::string("cal_") + c.name);
  fs::create_directories(dir);
  const auto file = dir / "cal.json";
  if (c.content == nullptr) {
    fs::create_directories(file);
  } else {
    std::ofstream(file, std::ios::binary) << c.content;
  }
  RunOptions o;
  o.config.session.calibration_file = file.string();
  o.virtual_clock = true;
  o.quiet = true;
  o.duration_s = 5;
  o.out_dir = (dir / "session").string();
  OperatorSignals no;
  EXPECT_EQ(exit_status(run_session(o, no)), kExitPreArm);
  const auto j = testing::read_json(dir / "session" / "session.json");
  ASSERT_TRUE(j["abort_reason"].is_string()) << j.dump(2);
  const std::string reason = j["abort_reason"].get<std::string>();
  EXPECT_NE(reason.find(c.fragment), std::string::npos) << reason;
  EXPECT_NE(reason.find(file.string()), std::string::npos) << reason;
  EXPECT_EQ(j["end_state"], "disarmed");
  EXPECT_TRUE(testing::read_csv(dir / "session" / "session.csv").rows.empty());
}

INSTANTIATE_TEST_SUITE_P(
    Files, BadCalibration,
    ::testing::Values(
        CalibrationCase{"half_written", "{\"gyro_bias_rad_s\": 0.01, \"accel_le", "not valid JSON"},
        CalibrationCase{"empty", "", "not valid JSON"},
        CalibrationCase{"binary",
                        "\x7f"
                        "ELF\x02\x01\x01\x00\xff\xfe",
                        "not valid JSON"},
        CalibrationCase{"directory", nullptr, "is not a regular file"},
        CalibrationCase{"missing_key", "{\"gyro_bias_rad_s\": 0.01}", "accel_level_rad"},
        CalibrationCase{"wrong_type", "{\"gyro_bias_rad_s\": 0.01, \"accel_level_rad\": \"level\"}",
                        "accel_level_rad"},
        CalibrationCase{"null_value", "{\"gyro_bias_rad_s\": 0.01, \"accel_level_rad\": null}",
                        "accel_level_rad"},
        CalibrationCase{"not_an_object", "[0.01, 0.0]", ""}),
    [](const auto& param_info) { return std::string(param_info.param.name); });

}  // namespace
}  // namespace axisbench::bench
