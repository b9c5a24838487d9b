// Report metrics against hand-computed values on small synthetic sessions, and the report of a
// simulate session against its session.json.

#include <unistd.h>

#include <cmath>
#include <fstream>

#include <fmt/format.h>
#include <gtest/gtest.h>

#include "axisbench/analysis/report.hpp"
#include "axisbench/procedures/simulation.hpp"
#include "axisbench/record/session_csv.hpp"
#include "axisbench/record/session_files.hpp"
#include "disk_test_support.hpp"
#include "session_test_support.hpp"

namespace axisbench::bench {
namespace {

// A synthetic closed-loop session: target steps 0 -> 1 at t = 1 s; the "true" response `y(t)`.
template <typename Response>
std::filesystem::path synthetic_session(const std::string& name, Response y, double end_s = 6.0) {
  const auto dir = testing::fresh_dir(name);
  std::filesystem::create_directories(dir);
  std::ofstream csv(dir / "session.csv");
  csv << "t_s,state,target_rad,ref_angle_rad,est_angle_rad,meas_angle_rad,err_est_rad,err_meas_rad,"
         "u_ref_nm,u_cmd_nm,u_sat,dist_est_nm,loop_late_us,true_angle_rad,true_dist_nm\n";
  for (int i = 0; i <= static_cast<int>(std::lround(end_s / 0.01)); ++i) {
    const double t = i * 0.01;
    const double target = t >= 1.0 ? 1.0 : 0.0;
    const double v = y(t);
    csv << fmt::format("{:.2f},closed_loop,{},{},{},{},{},{},0,{},{},0.1,{},{},0.12\n", t, target,
                       target, v, v, target - v, target - v, i % 2 ? 0.5 : -0.5, i == 10 ? 1 : 0,
                       10 * (i % 5), v);
  }
  return dir;
}

TEST(Report, TriangleOvershootGivesHandComputedFigures) {
  // Up linearly from 0 at 1 s to 1.2 at 2 s, down to 1.0 at 3 s, then flat.
  const auto dir = synthetic_session("report_triangle", [](double t) {
    if (t < 1.0) return 0.0;
    if (t < 2.0) return 1.2 * (t - 1.0);
    if (t < 3.0) return 1.2 - 0.2 * (t - 2.0);
    return 1.0;
  });
  const auto r = session_report(dir);
  ASSERT_EQ(r["steps"].size(), 1u);
  const auto& s = r["steps"][0];
  EXPECT_DOUBLE_EQ(s["t_s"].get<double>(), 1.0);
  // 10 % at 1 + 0.1/1.2 = 1.0833 (first sample 1.09), 90 % at 1.75: 0.66 s.
  EXPECT_NEAR(s["rise_time_s"].get<double>(), 0.75 - 0.1 / 1.2, 0.011);
  EXPECT_NEAR(s["overshoot_pct"].get<double>(), 20.0, 1e-9);
  // Inside +-0.02 from 2.9 s on (the first sample after the last one outside is 2.91 or 2.90).
  EXPECT_NEAR(s["settling_time_s"].get<double>(), 1.9, 0.011);
  EXPECT_NEAR(s["steady_state_error_rad"].get<double>(), 0.0, 1e-12);
  // Command: alternating +-0.5, one saturated row out of 601.
  EXPECT_NEAR(r["metrics"]["u_cmd_peak_nm"].get<double>(), 0.5, 1e-12);
  EXPECT_NEAR(r["metrics"]["u_cmd_rms_nm"].get<double>(), 0.5, 1e-12);
  EXPECT_NEAR(r["metrics"]["u_sat_fraction"].get<double>(), 1.0 / 601.0, 1e-12);
  // Disturbance estimate 0.1 against a truth of 0.12.
  EXPECT_NEAR(r["disturbance_estimate"]["mean_nm"].get<double>(), 0.1, 1e-12);
  EXPECT_NEAR(r["disturbance_estimate"]["error_vs_truth"]["mean_nm"].get<double>(), -0.02, 1e-12);
  // Lateness 0, 10, 20, 30, 40 us repeating: p50 20, max 40.
  EXPECT_DOUBLE_EQ(r["timing"]["lateness_p50_us"].get<double>(), 20.0);
  EXPECT_DOUBLE_EQ(r["timing"]["lateness_max_us"].get<double>(), 40.0);
}

TEST(Report, FirstOrderResponseGivesItsClosedForms) {
  const double tau = 0.3;
  const auto dir = synthetic_session("report_first_order", [tau](double t) {
    return t < 1.0 ? 0.0 : 1.0 - std::exp(-(t - 1.0) / tau);
  });
  const auto s = session_report(dir)["steps"][0];
  EXPECT_NEAR(s["rise_time_s"].get<double>(), tau * std::log(9.0), 0.011);
  EXPECT_NEAR(s["overshoot_pct"].get<double>(), 0.0, 1e-12);
  EXPECT_NEAR(s["settling_time_s"].get<double>(), tau * std::log(50.0), 0.011);
  EXPECT_NEAR(s["steady_state_error_rad"].get<double>(), std::exp(-4.55 / tau), 1e-6);
}

TEST(Report, UnsettledStepHasNoSettlingTime) {
  const auto dir =
      synthetic_session("report_unsettled", [](double t) { return t < 1.0 ? 0.0 : 0.5; });
  const auto s = session_report(dir)["steps"][0];
  EXPECT_TRUE(s["settling_time_s"].is_null());
  EXPECT_TRUE(s["rise_time_s"].is_null());
  EXPECT_NEAR(s["steady_state_error_rad"].get<double>(), 0.5, 1e-12);
}

TEST(Report, SimulateReportMatchesSessionJson) {
  const auto dir = testing::fresh_dir("report_simulate");
  std::filesystem::create_directories(dir);
  SimulationRequest request;
  request.profile_spec = "square:low=0,high=0.1,period=4";
  request.duration_s = 16.0;  // the loop closes at ~6 s on the default rig (cold bus)
  SimulationSummary summary;
  {
    SessionCsvWriter csv((dir / "session.csv").string(), 2, true);
    summary = simulate_in_memory(request, csv);
  }
  write_json_atomically(dir / "session.json",
                        {{"kind", "simulate"}, {"metrics", summary.metrics.to_json()}});
  ASSERT_TRUE(write_session_report(dir, dir, false).empty());
  const auto report = testing::read_json(dir / "report.json");
  const auto& expected = summary.metrics.to_json();
  for (const auto& [key, value] : expected.items()) {
    SCOPED_TRACE(key);
    // The CSV carries 9 significant digits.
    EXPECT_NEAR(report["metrics"][key].get<double>(), value.get<double>(),
                1e-7 * (1.0 + std::abs(value.get<double>())));
  }
  // The loop closes at ~6 s (the cold bus passes the pre-arm checks at ~3 s): the square wave
  // (period 4 s) changes at 8, 10, 12 and 14 s in the closed loop.
  EXPECT_EQ(report["steps"].size(), 4u);
  std::ifstream md(dir / "report.md");
  std::stringstream text;
  text << md.rdbuf();
  EXPECT_NE(text.str().find("| estimated `err_est` |"), std::string::npos);
}

TEST(Report, ComparisonTableHasOneRowASession) {
  const auto a = synthetic_session("report_cmp_a", [](double t) { return t < 1.0 ? 0.0 : 1.0; });
  const auto b = synthetic_session("report_cmp_b", [](double t) { return t < 1.0 ? 0.0 : 0.9; });
  const auto out = testing::fresh_dir("report_cmp_out");
  write_comparison_report({a, b}, out, false);
  const auto j = testing::read_json(out / "report.json");
  ASSERT_EQ(j["sessions"].size(), 2u);
  EXPECT_EQ(j["sessions"][1]["label"], "axisbench_test_report_cmp_b");
  std::ifstream md(out / "report.md");
  std::string line;
  int rows = 0;
  while (std::getline(md, line)) rows += line.rfind("| axisbench_test_report_cmp_", 0) == 0;
  EXPECT_EQ(rows, 2);
}

TEST(Report, AHealthySessionLosesNoMessageOverEachNodesPublishingWindow) {
  // The default emulated rig: AP_Periph boards that publish only once the bench's allocator gave
  // them their node IDs, ~3 s into the session.
  const auto f = testing::run_virtual("report_healthy_bus", "hold:value=0", 12.0);
  ASSERT_EQ(f.json["counters"]["imu_lost_samples"], 0);
  ASSERT_TRUE(write_session_report(f.dir, f.dir, false).empty());
  const auto m = testing::read_json(f.dir / "report.json")["messages"];
  EXPECT_EQ(m["imu_lost"], 0);
  EXPECT_EQ(m["esc_status_lost"], 0);
  EXPECT_NEAR(m["imu_rate_hz"].get<double>(), 200.0, 0.5);
  const double session_s = f.json["counters"]["steps"].get<double>() * 0.02;
  EXPECT_LT(m["imu_window_s"].get<double>(), session_s - 1.0);  // the seconds before its ID
  std::ifstream md(f.dir / "report.md");
  std::stringstream text;
  text << md.rdbuf();
  EXPECT_NE(text.str().find(fmt::format("| RawIMU rate (Hz) / nominal / lost, over (s) | 200.0 / "
                                        "200 / 0 over {:.2f} |",
                                        m["imu_window_s"].get<double>())),
            std::string::npos)
      << text.str();
  EXPECT_NE(text.str().find("each node's publishing window"), std::string::npos);
}

TEST(Report, AStreamNotInCanLogHasItsRateOverTheStepsAndNoLossesClaimed) {
  // An AP_Periph ESC board without telemetry sends no esc.Status: the pre-arm check refuses the
  // session, and the report says which rate is over what.
  const auto f = testing::run_virtual("report_no_esc_status", "hold:value=0", 12.0, {},
                                      {"emulator.esc_telemetry=false"});
  ASSERT_EQ(f.json["counters"]["esc_status"], 0);
  const auto m = session_report(f.dir)["messages"];
  EXPECT_TRUE(m["esc_status_lost"].is_null());
  EXPECT_EQ(m["imu_lost"], 0);
  EXPECT_NEAR(m["imu_rate_hz"].get<double>(), 200.0, 0.5);
  EXPECT_NE(m["window"].get<std::string>().find("in can.log) for RawIMU, the session's steps"),
            std::string::npos)
      << m["window"];
}

// The working directory `dir` for the life of the object (a shell's `touch x` would land there).
class InDirectory {
 public:
  explicit InDirectory(const std::filesystem::path& dir)
      : previous_(std::filesystem::current_path()) {
    std::filesystem::create_directories(dir);
    std::filesystem::current_path(dir);
  }
  ~InDirectory() { std::filesystem::current_path(previous_); }
  InDirectory(const InDirectory&) = delete;
  InDirectory& operator=(const InDirectory&) = delete;

 private:
  std::filesystem::path previous_;
};

TEST(Report, AFolderNamedWithAQuoteAndACommandGetsItsFiguresAndRunsNothing) {
  const auto parent = testing::fresh_dir("report_quote");
  const auto dir = parent / "it's $(touch x)";
  std::filesystem::create_directories(dir);
  std::filesystem::copy(
      synthetic_session("report_quote_src", [](double t) { return t < 1.0 ? 0.0 : 1.0; }) /
          "session.csv",
      dir / "session.csv");
  const auto cwd = testing::fresh_dir("report_quote_cwd");
  std::vector<std::string> notes;
  {
    InDirectory in(cwd);
    notes = write_session_report(dir, dir, true);
  }
  EXPECT_TRUE(notes.empty()) << notes.front();
  for (const char* png : {"tracking.png", "disturbance.png", "command.png", "lateness.png"})
    EXPECT_TRUE(std::filesystem::exists(dir / png)) << png;
  EXPECT_FALSE(std::filesystem::exists(cwd / "x"));
  EXPECT_FALSE(std::filesystem::exists(dir / "x"));
}

TEST(Report, ADiskFullWhileDrawingSaysInOneLineThatTheFiguresWereSkippedAndWhy) {
  const auto session =
      synthetic_session("report_full_src", [](double t) { return t < 1.0 ? 0.0 : 1.0; });
  const auto mount_point = testing::fresh_dir("report_full_disk");
  testing::TinyDisk disk(mount_point, "1m");
  if (!disk.mounted()) GTEST_SKIP() << "needs root to mount a tmpfs";
  // Room for report.json and report.md, none for a figure (tracking.png alone is ~100 KB).
  ASSERT_TRUE(testing::fill_disk_leaving(mount_point, 48 * 1024));
  const auto notes = write_session_report(session, mount_point / "out", true);
  ASSERT_EQ(notes.size(), 1u);
  EXPECT_EQ(notes[0].find('\n'), std::string::npos) << notes[0];
  EXPECT_EQ(notes[0].rfind("figures skipped: plot_session.py failed (exit 1): cannot write ", 0),
            0u)
      << notes[0];
  EXPECT_NE(notes[0].find("No space left on device"), std::string::npos) << notes[0];
  EXPECT_TRUE(std::filesystem::exists(mount_point / "out" / "report.md"));
  EXPECT_FALSE(std::filesystem::exists(mount_point / "out" / "tracking.png"));
}

}  // namespace
}  // namespace axisbench::bench
