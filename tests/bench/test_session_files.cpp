// Bad input around session folders, as a bench engineer meets it: session folders are never
// overwritten and default names never collide; a disk too small for the planned session is
// refused before arming, a write failure aborts on the virtual clock too and its exit status
// survives a failing report; `report` says what a cut or killed session's files are and refuses
// malformed ones; `decode` refuses a directory or a file that is not a candump log without
// printing megabytes; a duration the gyro bias residual does not allow is warned about.
// Real `axisbench` processes where the exit status is the point. Nothing here asserts time.

#include <fcntl.h>
#include <sys/mount.h>
#include <sys/statvfs.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <fstream>
#include <random>
#include <set>
#include <thread>

#include <gtest/gtest.h>

#include "axisbench/analysis/report.hpp"
#include "axisbench/cli/cli.hpp"
#include "axisbench/record/session_files.hpp"
#include "axisbench/record/session_reader.hpp"
#include "axisbench/session/session_budget.hpp"
#include "disk_test_support.hpp"
#include "session_test_support.hpp"

namespace axisbench::bench {
namespace {

namespace fs = std::filesystem;
using testing::TinyDisk;

std::string slurp(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

struct Process {
  pid_t pid = -1;
  fs::path out, err;
};

// Starts `axisbench args...` in `cwd` with stdout and stderr to files.
Process start(const std::vector<std::string>& args, const fs::path& cwd, const std::string& tag) {
  Process p;
  fs::create_directories(cwd);
  p.out = cwd / (tag + ".stdout");
  p.err = cwd / (tag + ".stderr");
  p.pid = fork();
  if (p.pid == 0) {
    if (::chdir(cwd.c_str()) != 0) _exit(126);
    const int out = ::open(p.out.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    const int err = ::open(p.err.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    ::dup2(out, 1);
    ::dup2(err, 2);
    std::vector<char*> argv;
    argv.push_back(const_cast<char*>(AXISBENCH_BINARY));
    for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
    argv.push_back(nullptr);
    ::execv(AXISBENCH_BINARY, argv.data());
    _exit(127);
  }
  return p;
}

struct Finished {
  int code = -1;
  std::string out, err;
};

Finished wait(const Process& p) {
  int status = 0;
  ::waitpid(p.pid, &status, 0);
  return {WIFEXITED(status) ? WEXITSTATUS(status) : -WTERMSIG(status), slurp(p.out), slurp(p.err)};
}

Finished run(const std::vector<std::string>& args, const fs::path& cwd,
             const std::string& tag = "p") {
  return wait(start(args, cwd, tag));
}

std::vector<std::string> quick_simulate(const fs::path& out = {}) {
  std::vector<std::string> a{"simulate", "--duration", "8", "--quiet", "--no-report"};
  if (!out.empty()) {
    a.push_back("--out");
    a.push_back(out.string());
  }
  return a;
}

std::size_t count_lines(const std::string& text) {
  return static_cast<std::size_t>(std::count(text.begin(), text.end(), '\n'));
}

// ---------------------------------------------------------------------------------------------
// Row 8: never overwrite a session

TEST(SessionFolder, ANonEmptyOutIsRefusedNamingForceAndLeftAlone) {
  const auto base = testing::fresh_dir("out_refused");
  const auto dir = base / "session";
  ASSERT_EQ(run(quick_simulate(dir), base, "first").code, kExitOk);
  const std::string json_before = slurp(dir / "session.json");
  const std::string csv_before = slurp(dir / "session.csv");
  auto again = quick_simulate(dir);
  again[2] = "9";  // a different session
  const auto second = run(again, base, "second");
  EXPECT_EQ(second.code, kExitConfig);
  EXPECT_NE(second.err.find("not empty"), std::string::npos) << second.err;
  EXPECT_NE(second.err.find("--force"), std::string::npos) << second.err;
  EXPECT_EQ(slurp(dir / "session.json"), json_before);
  EXPECT_EQ(slurp(dir / "session.csv"), csv_before);
}

TEST(SessionFolder, ForceReplacesTheOldSessionWithoutMixingFiles) {
  const auto base = testing::fresh_dir("out_force");
  const auto dir = base / "session";
  // An earlier `run` there: its report and log must not survive beside the new simulate files.
  ASSERT_EQ(run({"run", "--virtual-clock", "--duration", "8", "--quiet", "--out", dir.string(),
                 "--set", "session.calibration_file=" + (base / "cal.json").string()},
                base, "run")
                .code,
            kExitOk);
  ASSERT_TRUE(fs::exists(dir / "report.md"));
  ASSERT_TRUE(fs::exists(dir / "session.log"));
  auto args = quick_simulate(dir);
  args.push_back("--force");
  const auto forced = run(args, base, "force");
  ASSERT_EQ(forced.code, kExitOk) << forced.err;
  EXPECT_EQ(testing::read_json(dir / "session.json")["kind"], "simulate");
  EXPECT_FALSE(fs::exists(dir / "report.md"));
  // simulate writes the same files as run: they hold the new session only.
  const auto j = testing::read_json(dir / "session.json");
  std::ifstream log(dir / "can.log");
  std::size_t lines = 0;
  for (std::string line; std::getline(log, line);) ++lines;
  EXPECT_EQ(lines, j["counters"]["frames_logged"].get<std::size_t>());
  EXPECT_EQ(testing::read_csv(dir / "session.csv").rows.size(),
            j["counters"]["steps"].get<std::size_t>());
}

TEST(SessionFolder, ForceNeverEmptiesAFolderThatHoldsNoSession) {
  const auto base = testing::fresh_dir("out_force_foreign");
  const auto dir = base / "my-documents";
  fs::create_directories(dir);
  std::ofstream(dir / "thesis.tex") << "precious\n";
  auto args = quick_simulate(dir);
  args.push_back("--force");
  const auto r = run(args, base);
  EXPECT_EQ(r.code, kExitConfig);
  EXPECT_NE(r.err.find("holds no session"), std::string::npos) << r.err;
  EXPECT_EQ(slurp(dir / "thesis.tex"), "precious\n");
}

TEST(SessionFolder, ForceRefusesASessionFolderHoldingOtherFilesListingThemAndRemovesNothing) {
  const auto base = testing::fresh_dir("out_force_notes");
  const auto dir = base / "session";
  ASSERT_EQ(run(quick_simulate(dir), base, "first").code, kExitOk);
  const std::string json_before = slurp(dir / "session.json");
  std::ofstream(dir / "notes.txt") << "gimbal bearing replaced\n";
  fs::create_directories(dir / "sub");
  std::ofstream(dir / "sub" / "photo.jpg") << "jpeg\n";
  auto args = quick_simulate(dir);
  args.push_back("--force");
  const auto r = run(args, base, "force");
  EXPECT_EQ(r.code, kExitConfig);
  EXPECT_NE(r.err.find("notes.txt"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("sub/"), std::string::npos) << r.err;
  EXPECT_EQ(r.err.find("photo.jpg"), std::string::npos) << "a folder is listed once: " << r.err;
  EXPECT_EQ(slurp(dir / "notes.txt"), "gimbal bearing replaced\n");
  EXPECT_EQ(slurp(dir / "sub" / "photo.jpg"), "jpeg\n");
  EXPECT_EQ(slurp(dir / "session.json"), json_before);
}

// design's refusal of a non-empty --out offers --force, and design has it.
TEST(SessionFolder, DesignReplacesAnEarlierDesignWithForce) {
  const auto base = testing::fresh_dir("design_force");
  const auto dir = base / "design";
  // Table 1's default design is below the minimum margins: exit 4, its files written.
  const std::vector<std::string> design{"design", "--all", "--no-figures", "--out", dir.string()};
  const int first = run(design, base, "first").code;
  ASSERT_TRUE(first == kExitOk || first == kExitPreArm) << first;
  ASSERT_TRUE(fs::exists(dir / "design.json"));
  const auto again = run(design, base, "again");
  EXPECT_EQ(again.code, kExitConfig);
  EXPECT_NE(again.err.find("--force"), std::string::npos) << again.err;
  auto forced = design;
  forced.push_back("--force");
  const auto r = run(forced, base, "forced");
  EXPECT_EQ(r.code, first) << r.err;
  EXPECT_TRUE(fs::exists(dir / "design.json"));
}

TEST(SessionFolder, EveryFileATuneWritesIsOneForceMayReplace) {
  EXPECT_TRUE(axisbench::bench::is_session_file("trial-2-fast/session.csv", false));
  EXPECT_TRUE(axisbench::bench::is_session_file("comparison/report.md", false));
  EXPECT_TRUE(axisbench::bench::is_session_file("session.json.tmp", false));
  EXPECT_FALSE(axisbench::bench::is_session_file("trial-2-fast/notes.txt", false));
  EXPECT_FALSE(axisbench::bench::is_session_file("sub", true));
  EXPECT_TRUE(axisbench::bench::is_session_file("frequency-adrc-emc.csv", false));
  EXPECT_FALSE(axisbench::bench::is_session_file("trial-2-fast/deeper/session.csv", false));
}

TEST(SessionFolder, AnEmptyExistingOutIsUsed) {
  const auto base = testing::fresh_dir("out_empty");
  fs::create_directories(base / "session");
  EXPECT_EQ(run(quick_simulate(base / "session"), base).code, kExitOk);
  EXPECT_TRUE(fs::exists(base / "session" / "session.json"));
}

TEST(SessionFolder, DefaultNamesInTheSameSecondGetACounter) {
  const auto root = testing::fresh_dir("default_names");
  std::set<fs::path> dirs;
  for (int i = 0; i < 3; ++i) dirs.insert(make_session_dir("", "", root));
  ASSERT_EQ(dirs.size(), 3u);
  // The first name of a second is the bare stamp; a taken one gets -2, -3, ...
  for (const auto& d : dirs) {
    const std::string name = d.filename().string();
    EXPECT_TRUE(name.size() == 15 || name[15] == '-') << name;
    EXPECT_TRUE(fs::is_empty(d));
  }
  // A label stays in the name, before the counter.
  const auto a = make_session_dir("", "lbl", root);
  const auto b = make_session_dir("", "lbl", root);
  EXPECT_NE(a, b);
  EXPECT_NE(b.filename().string().find("-lbl"), std::string::npos);
}

TEST(SessionFolder, ThreeSimulateRunsAtOnceGetThreeFolders) {
  const auto base = testing::fresh_dir("three_at_once");
  std::vector<Process> ps;
  for (int i = 0; i < 3; ++i)
    ps.push_back(start(quick_simulate(), base, "sim" + std::to_string(i)));
  std::set<std::string> printed;
  for (const auto& p : ps) {
    const auto r = wait(p);
    EXPECT_EQ(r.code, kExitOk) << r.err;
    printed.insert(r.out.substr(0, r.out.find('\n')));  // --quiet prints the folder
  }
  EXPECT_EQ(printed.size(), 3u);
  std::size_t folders = 0;
  for (const auto& entry : fs::directory_iterator(base / "logs")) {
    ++folders;
    EXPECT_EQ(testing::read_json(entry.path() / "session.json")["kind"], "simulate");
  }
  EXPECT_EQ(folders, 3u);
}

// ---------------------------------------------------------------------------------------------
// Row 9: disk space, rows actually written, write failures on the virtual clock

// Takes all but `leave` bytes of the file system of `dir` (what another process filling the
// disk does).
void fill_disk_leaving(const fs::path& dir, std::uint64_t leave) {
  ASSERT_TRUE(testing::fill_disk_leaving(dir, leave));
}

RunOptions tiny_disk_options(const fs::path& mount_point, double duration, bool virtual_clock) {
  RunOptions o;
  o.config.session.calibration_file = (mount_point / "none.json").string();
  o.profile_spec = "square:low=0,high=0.05,period=2";
  o.duration_s = duration;
  o.virtual_clock = virtual_clock;
  o.quiet = true;
  o.out_dir = (mount_point / "session").string();
  return o;
}

TEST(DiskSpace, APlannedSessionLargerThanTheFreeSpaceIsRefusedBeforeArming) {
  const auto mount_point = testing::fresh_dir("disk_prearm");
  TinyDisk disk(mount_point, "400k");
  if (!disk.mounted()) GTEST_SKIP() << "needs root to mount a tmpfs";
  OperatorSignals no_signals;
  const auto o = tiny_disk_options(mount_point, 20.0, true);
  EXPECT_EQ(exit_status(run_session(o, no_signals)), kExitPreArm);
  const auto j = testing::read_json(fs::path(o.out_dir) / "session.json");
  EXPECT_EQ(j["end_state"], "disarmed");
  const std::string reason = j["abort_reason"].get<std::string>();
  EXPECT_NE(reason.find("not enough free space"), std::string::npos) << reason;
  EXPECT_NE(reason.find("MB needed"), std::string::npos) << reason;
  EXPECT_NE(reason.find("MB available"), std::string::npos) << reason;
  EXPECT_TRUE(testing::read_csv(fs::path(o.out_dir) / "session.csv").rows.empty());
}

TEST(DiskSpace, TheEstimateCoversWhatASessionWritesWithoutBeingAbsurd) {
  const auto f = testing::run_virtual("disk_estimate", "square:low=0,high=0.05,period=2", 8.0);
  ASSERT_EQ(f.exit_code, kExitOk);
  Config config;
  const double session_s = 8.0 + config.session.spool_down_s + config.session.zero_hold_s;
  const auto e = estimate_session_disk(config, session_s, 2, true, "inproc");
  const auto csv = fs::file_size(f.dir / "session.csv");
  const auto can = fs::file_size(f.dir / "can.log");
  std::printf(
      "estimate: csv %llu B (actual %llu), can.log %llu B (actual %llu), needed %llu B, "
      "%.0f frames/s, %.0f B/row\n",
      static_cast<unsigned long long>(e.csv_bytes), static_cast<unsigned long long>(csv),
      static_cast<unsigned long long>(e.can_log_bytes), static_cast<unsigned long long>(can),
      static_cast<unsigned long long>(e.needed_bytes), e.frames_per_s, e.row_bytes);
  EXPECT_GE(e.csv_bytes, csv);
  EXPECT_GE(e.can_log_bytes, can);
  EXPECT_LE(e.needed_bytes, 3 * (csv + can) + e.fixed_bytes);
}

struct FilledDiskRun {
  int code = -1;
  fs::path dir;
  nlohmann::json json;
  std::string log;
};

// A 12 s session on the virtual clock, the disk filled by "another process" once the session
// has passed its free-space check, leaving `leave` bytes.
FilledDiskRun run_on_filling_disk(const std::string& name, std::uint64_t leave) {
  const auto mount_point = testing::fresh_dir(name);
  TinyDisk disk(mount_point, "4m");
  FilledDiskRun r;
  if (!disk.mounted()) return r;
  OperatorSignals no_signals;
  const auto o = tiny_disk_options(mount_point, 12.0, true);
  r.code = exit_status(
      run_session(o, no_signals, [&](Recorder&) { fill_disk_leaving(mount_point, leave); }));
  r.dir = o.out_dir;
  r.json = testing::read_json(r.dir / "session.json");
  r.log = slurp(r.dir / "session.log");
  // Whole lines only, and exactly as many as the counter says.
  const auto csv = testing::read_csv(r.dir / "session.csv");
  EXPECT_EQ(r.json["counters"]["rows_written"].get<std::size_t>(), csv.rows.size());
  EXPECT_GT(r.json["counters"]["rows_not_written"].get<std::size_t>(), 0u);
  const std::string text = slurp(r.dir / "session.csv");
  if (!text.empty()) {
    EXPECT_EQ(text.back(), '\n');
  }
  std::printf("%s: exit %d, %zu rows on disk, %zu not written, end %s\n", name.c_str(), r.code,
              csv.rows.size(), r.json["counters"]["rows_not_written"].get<std::size_t>(),
              r.json["end_state"].get<std::string>().c_str());
  return r;
}

TEST(DiskSpace, AWriteFailureInClosedLoopAbortsOnTheVirtualClock) {
  // ~58 kB go to session.json and its reserve, then ~100 kB/s: full in closed loop (from 3 s).
  const auto r = run_on_filling_disk("disk_virtual", 600 * 1024);
  if (r.code < 0) GTEST_SKIP() << "needs root to mount a tmpfs";
  EXPECT_EQ(r.code, kExitAborted);
  EXPECT_EQ(r.json["end_state"], "aborted");
  EXPECT_NE(r.json["abort_reason"].get<std::string>().find("recorder cannot write"),
            std::string::npos);
  EXPECT_NE(r.log.find("ABORT in closed_loop: the recorder cannot write"), std::string::npos)
      << r.log;
}

TEST(DiskSpace, AWriteFailureBeforeArmingRefusesTheSession) {
  const auto r = run_on_filling_disk("disk_virtual_early", 120 * 1024);
  if (r.code < 0) GTEST_SKIP() << "needs root to mount a tmpfs";
  EXPECT_EQ(r.code, kExitPreArm);
  EXPECT_EQ(r.json["end_state"], "disarmed");
  EXPECT_NE(r.json["abort_reason"].get<std::string>().find("cannot be written"), std::string::npos);
}

TEST(DiskSpace, TheAbortsExitStatusSurvivesAFailingReport) {
  const auto base = testing::fresh_dir("abort_then_report");
  const auto dir = base / "session";
  const auto p =
      start({"run", "--duration", "8", "--quiet", "--out", dir.string(), "--fault", "imu-silence@5",
             "--set", "session.calibration_file=" + (base / "cal.json").string()},
            base, "run");
  // The report will fail: its temporary file's name is taken by a folder.
  for (int i = 0; i < 3000 && !fs::exists(dir / "session.json"); ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  fs::create_directories(dir / "report.json.tmp");
  const auto r = wait(p);
  EXPECT_EQ(r.code, kExitAborted) << r.err;
  EXPECT_NE(r.err.find("report of"), std::string::npos) << r.err;
  EXPECT_EQ(testing::read_json(dir / "session.json")["end_state"], "aborted");
}

// ---------------------------------------------------------------------------------------------
// Row 10: report on cut, killed and malformed sessions

testing::SessionFiles reference_session(const std::string& name) {
  // 11 s: the loop closes at ~6 s (the default rig's cold bus passes the checks at ~3 s).
  return testing::run_virtual(name, "square:low=0,high=0.05,period=2", 11.0);
}

// Cuts session.csv in the middle of the line of row `row` (0-based, after the header).
void cut_csv_mid_line(const fs::path& csv, std::size_t row) {
  std::string text = slurp(csv);
  std::size_t at = 0;
  for (std::size_t n = 0; n <= row; ++n) at = text.find('\n', at) + 1;
  text.resize(at + 25);
  std::ofstream(csv, std::ios::binary | std::ios::trunc) << text;
}

TEST(Report, ACsvCutMidLineIsSaidTruncatedWithRatesOverTheSessionAndTheJsonEndState) {
  const auto f = reference_session("report_cut");
  ASSERT_EQ(f.exit_code, kExitOk);
  cut_csv_mid_line(f.dir / "session.csv", 400);  // at t = 8 s, in closed loop
  const auto r = session_report(f.dir);
  EXPECT_TRUE(r["truncated"].get<bool>());
  EXPECT_TRUE(r["torn_last_line"].get<bool>());
  EXPECT_EQ(r["rows"], 400);
  EXPECT_EQ(r["end_state"], "disarmed");  // session.json's word
  EXPECT_EQ(r["csv_last_state"], "closed_loop");
  // Over the IMU board's publishing window in can.log, not the cut CSV's span: from its first
  // RawIMU (once it had its node ID, ~3 s in) to its last, after the CSV's cut.
  const double imu_hz = r["messages"]["imu_rate_hz"].get<double>();
  EXPECT_NEAR(imu_hz, 200.0, 0.5);
  EXPECT_EQ(r["messages"]["imu_lost"], 0);
  EXPECT_GT(r["messages"]["imu_window_s"].get<double>(), 8.0);
  write_session_report(f.dir, f.dir, false);
  const std::string md = slurp(f.dir / "report.md");
  EXPECT_NE(md.find("truncated at t = 7.980 s"), std::string::npos) << md;
  EXPECT_NE(md.find("disagree"), std::string::npos) << md;
  std::printf("cut CSV: RawIMU rate reported %.1f Hz\n", imu_hz);
}

TEST(Report, AKilledSessionIsSaidNeverFinished) {
  const auto f = reference_session("report_killed");
  ASSERT_EQ(f.exit_code, kExitOk);
  // What a kill -9 leaves: the start-of-session json, and rows up to the last flush.
  auto j = f.json;
  j["end_state"] = "running";
  j.erase("counters");
  std::ofstream(f.dir / "session.json") << j.dump(2);
  cut_csv_mid_line(f.dir / "session.csv", 300);
  write_session_report(f.dir, f.dir, false);
  const std::string md = slurp(f.dir / "report.md");
  EXPECT_NE(md.find("the session never finished (killed?)"), std::string::npos) << md;
  EXPECT_NE(md.find("truncated at t ="), std::string::npos) << md;
}

TEST(Report, MalformedInputIsExitTwoNamingTheFileAndTheProblem) {
  const auto f = reference_session("report_malformed");
  ASSERT_EQ(f.exit_code, kExitOk);
  const fs::path base = f.dir.parent_path();
  {
    std::string json = slurp(f.dir / "session.json");
    std::ofstream(f.dir / "session.json", std::ios::trunc) << json.substr(0, json.size() / 2);
    const auto r = run({"report", f.dir.string(), "--no-figures"}, base, "bad_json");
    EXPECT_EQ(r.code, kExitConfig);
    EXPECT_NE(r.err.find((f.dir / "session.json").string()), std::string::npos) << r.err;
    EXPECT_NE(r.err.find("not valid JSON"), std::string::npos) << r.err;
    std::ofstream(f.dir / "session.json", std::ios::trunc) << json;
  }
  {
    std::string csv = slurp(f.dir / "session.csv");
    const auto third = csv.find('\n', csv.find('\n', csv.find('\n') + 1) + 1);
    csv.insert(third + 1, "garbage,row\n");
    std::ofstream(f.dir / "session.csv", std::ios::trunc) << csv;
    const auto r = run({"report", f.dir.string(), "--no-figures"}, base, "bad_csv");
    EXPECT_EQ(r.code, kExitConfig);
    EXPECT_NE(r.err.find((f.dir / "session.csv").string() + ":4"), std::string::npos) << r.err;
    csv.erase(third + 1, 12);
    std::ofstream(f.dir / "session.csv", std::ios::trunc) << csv;
  }
  {
    std::ofstream(f.dir / "session.json", std::ios::trunc) << "[1, 2, 3]";
    const auto r = run({"report", f.dir.string(), "--no-figures"}, base, "json_array");
    EXPECT_EQ(r.code, kExitConfig);
    EXPECT_NE(r.err.find("not a JSON object"), std::string::npos) << r.err;
  }
}

// ---------------------------------------------------------------------------------------------
// Row 12: decode refuses what is not a candump log, briefly

TEST(Decode, ADirectoryIsExitTwo) {
  const auto base = testing::fresh_dir("decode_dir");
  fs::create_directories(base / "a-folder");
  const auto r = run({"decode", (base / "a-folder").string()}, base);
  EXPECT_EQ(r.code, kExitConfig);
  EXPECT_NE(r.err.find("is a directory"), std::string::npos) << r.err;
}

TEST(Decode, ALargeRandomFileStopsEarlyAndSaysSo) {
  const auto base = testing::fresh_dir("decode_random");
  fs::create_directories(base);
  {
    std::ofstream out(base / "random.bin", std::ios::binary);
    std::mt19937_64 rng(7);
    std::vector<std::uint64_t> block(1 << 16);
    for (int i = 0; i < 40; ++i) {  // 20 MB
      for (auto& v : block) v = rng();
      out.write(reinterpret_cast<const char*>(block.data()),
                static_cast<std::streamsize>(block.size() * sizeof(std::uint64_t)));
    }
  }
  const auto r = run({"decode", (base / "random.bin").string()}, base);
  EXPECT_EQ(r.code, kExitConfig);
  EXPECT_NE(r.err.find("not a candump log?"), std::string::npos);
  EXPECT_NE(r.err.find("in the first"), std::string::npos);
  EXPECT_LE(count_lines(r.err), 25u);  // 20 error lines, the count, the verdict
  EXPECT_LT(r.err.size() + r.out.size(), 100'000u);
  std::printf("decode of 20 MB random: %zu bytes of stderr, %zu lines\n", r.err.size(),
              count_lines(r.err));
}

TEST(Decode, AGoodLogWithManyBadLinesPrintsTheFirstTwentyAndACount) {
  const auto f = reference_session("decode_some_bad");
  ASSERT_EQ(f.exit_code, kExitOk);
  const fs::path log = f.dir / "can.log";
  {
    std::ofstream out(log, std::ios::app);
    for (int i = 0; i < 50; ++i) out << "not a frame " << i << '\n';
  }
  const auto r = run({"decode", log.string()}, f.dir.parent_path(), "decode_bad");
  EXPECT_EQ(r.code, kExitOk);
  EXPECT_NE(r.err.find("... and 30 more malformed lines"), std::string::npos) << r.err;
  EXPECT_EQ(count_lines(r.err), 21u);
  EXPECT_NE(r.out.find("malformed lines 50"), std::string::npos);
}

// ---------------------------------------------------------------------------------------------
// Row 13: the gyro bias residual against the duration

TEST(GyroDrift, TheResidualIsTheNoiseFloorOfTheCalibration) {
  EXPECT_DOUBLE_EQ(residual_gyro_bias_rad_s(3e-4, 4.0), 1.5e-4);
  EXPECT_DOUBLE_EQ(gyro_drift_rad(1e-4, 0.0, 100.0), 1e-2);
  EXPECT_NEAR(gyro_drift_rad(0.0, 2e-5, 300.0), 2e-5 * std::pow(300.0, 1.5) / std::sqrt(3.0),
              1e-12);
}

TEST(GyroDrift, ADefaultSessionIsQuietAThousandSecondsAreWarned) {
  Config config;
  EXPECT_FALSE(gyro_drift_warning(config, 20.0).has_value());
  const auto w = gyro_drift_warning(config, 1000.0);
  ASSERT_TRUE(w.has_value());
  EXPECT_NE(w->find("may drift by ~"), std::string::npos) << *w;
  EXPECT_NE(w->find("drift watch"), std::string::npos) << *w;
  std::printf("%s\n", w->c_str());
  // Aided by the accelerometer the estimate cannot drift that way: nothing to warn.
  config.control.angle_aiding = true;
  EXPECT_FALSE(gyro_drift_warning(config, 1000.0).has_value());
}

TEST(GyroDrift, TheWarningReachesTheConsoleAndTheSessionLogWithoutRefusing) {
  const auto base = testing::fresh_dir("drift_warning");
  // A noisy IMU makes 8 s already too long: the same warning a 1000 s session gets.
  const auto r = run({"run", "--virtual-clock", "--duration", "8", "--quiet", "--no-report",
                      "--out", (base / "s").string(), "--set", "imu.gyro_noise_density=0.05",
                      "--set", "session.calibration_file=" + (base / "cal.json").string()},
                     base);
  EXPECT_NE(r.err.find("may drift by ~"), std::string::npos) << r.err;
  EXPECT_NE(slurp(base / "s" / "session.log").find("may drift by ~"), std::string::npos);
  EXPECT_TRUE(fs::exists(base / "s" / "session.csv"));
  EXPECT_GT(testing::read_csv(base / "s" / "session.csv").rows.size(), 0u);
}

}  // namespace
}  // namespace axisbench::bench
