// One figure of each generated page of docs/, made again by the command the page names for it
// and compared with the page's text to the printed digits (the simulations are deterministic
// for a seed on the virtual clock). The scripts that make the whole pages:
// scripts/design-figures.sh and scripts/noise-budget.sh (docs/design.md),
// scripts/identification-table.sh (docs/identification.md), scripts/compare-controllers.sh
// (docs/results.md).
// docs/performance.md's figures are timings of the machine that made them: not compared.

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <gtest/gtest.h>

#include "../bench/session_test_support.hpp"
#include "doc_commands.hpp"

namespace axisbench::bench {
namespace {

namespace fs = std::filesystem;

std::string read_page(const char* relative) {
  std::ifstream in(fs::path(AXISBENCH_SOURCE_DIR) / relative);
  std::ostringstream text;
  text << in.rdbuf();
  return text.str();
}

// The page's table row that starts with `head` ("| name |"), or "".
std::string row_of(const std::string& page, const std::string& head) {
  const auto at = page.find("\n" + head);
  if (at == std::string::npos) return {};
  return page.substr(at + 1, page.find('\n', at + 1) - at - 1);
}

testing::Printed run_in(const fs::path& dir, const std::vector<std::string>& args) {
  const testing::InFolder scope(dir);
  return testing::run_captured(args, dir);
}

// docs/design.md, "Simulation: the 0.2 N m torque step at hold": the row of the command the
// section shows (scripts/design-figures.sh's exact-pred-0.4 session), as that script computes
// it: peak true error after the step (t >= 8 s), the command's standard deviation at the quiet
// hold 6-8 s, the peak command, over the closed-loop rows.
TEST(Figures, DesignTorqueStepRowIsWhatTheCommandGives) {
  const auto dir = testing::fresh_dir("docs_figure_design");
  const auto p = run_in(
      dir, {"simulate", "--profile", "hold:value=0", "--duration", "14", "--fault",
            "torque-step:0.2@8", "--set", "control.internal_model=exact", "--set",
            "control.predictor_gamma=[0.4,0.5,0.6,0.7]", "--quiet", "--no-report", "--out", "s"});
  ASSERT_EQ(p.code, 0);
  const auto csv = testing::read_csv(dir / "s" / "session.csv");
  double peak = 0.0, upeak = 0.0;
  std::vector<double> hold;
  for (std::size_t i = 0; i < csv.rows.size(); ++i) {
    if (csv.text(i, "state") != "closed_loop") continue;
    const double t = csv.number(i, "t_s"), u = csv.number(i, "u_cmd_nm");
    if (t >= 8.0)
      peak =
          std::max(peak, std::abs(csv.number(i, "true_angle_rad") - csv.number(i, "target_rad")));
    if (t >= 6.0 && t < 8.0) hold.push_back(u);
    upeak = std::max(upeak, std::abs(u));
  }
  ASSERT_FALSE(hold.empty());
  double mean = 0.0, var = 0.0;
  for (const double u : hold) mean += u / static_cast<double>(hold.size());
  for (const double u : hold) var += (u - mean) * (u - mean) / static_cast<double>(hold.size());
  const double std_u = std::sqrt(var);
  const std::string want = fmt::format("| exact, predictor 0.4–0.7 | {:.1f} | {:.4f} | {:.3f} |",
                                       1e3 * peak, std_u, upeak);
  EXPECT_EQ(row_of(read_page("docs/design.md"), "| exact, predictor 0.4–0.7 |"), want);
}

// docs/identification.md, "Results on the built-in emulator": the nominal rig's row (J and p
// with their sigma), as tools/identification_table.py writes it.
TEST(Figures, IdentificationNominalRowIsWhatIdentifyGives) {
  const auto dir = testing::fresh_dir("docs_figure_identify");
  const auto p = run_in(dir, {"identify", "--virtual-clock", "--quiet", "--out", "id", "--set",
                              "rig.inertia=0.04", "--set", "rig.actuator_pole=13.8"});
  ASSERT_EQ(p.code, 0);
  const auto j = testing::read_json(dir / "id" / "identify.json")["estimates"];
  const auto value = [&](const char* key) { return j[key]["value"].get<double>(); };
  const auto sigma = [&](const char* key) { return j[key]["sigma"].get<double>(); };
  const std::string row = row_of(read_page("docs/identification.md"), "| 0.04, 13.8 |");
  ASSERT_FALSE(row.empty());
  EXPECT_NE(row.find(fmt::format("| 0.04, 13.8 | {:.4f} ± {:.4f} |", value("inertia_kgm2"),
                                 sigma("inertia_kgm2"))),
            std::string::npos)
      << row;
  EXPECT_NE(row.find(fmt::format("| {:.2f} ± {:.2f} |", value("actuator_pole_rad_s"),
                                 sigma("actuator_pole_rad_s"))),
            std::string::npos)
      << row;
}

// docs/results.md, "0.2 N m torque step at hold": the ADRC-EMC (Table 1) row's max |e| and peak
// |u| (the worst of seeds 1-3) and RMS e (their mean), true error against the target over the
// closed-loop rows, as tools/compare_controllers.py runs and computes them.
TEST(Figures, ResultsTorqueStepTable1RowIsWhatSimulateGives) {
  const auto dir = testing::fresh_dir("docs_figure_results");
  double err_max = 0.0, u_peak = 0.0, rms_sum = 0.0;
  for (int seed = 1; seed <= 3; ++seed) {
    const std::string out = fmt::format("s{}", seed);
    const auto p = run_in(
        dir, {"simulate", "--controller", "adrc-emc", "--profile", "hold:value=0", "--duration",
              "14", "--seed", std::to_string(seed), "--out", out, "--no-report", "--quiet",
              "--fault", "torque-step:0.2@8", "--set", "safety.tracking_error_limit_rad=0.3"});
    ASSERT_EQ(p.code, 0) << seed;
    const auto csv = testing::read_csv(dir / out / "session.csv");
    double sum2 = 0.0;
    int n = 0;
    for (std::size_t i = 0; i < csv.rows.size(); ++i) {
      if (csv.text(i, "state") != "closed_loop") continue;
      const double e = csv.number(i, "target_rad") - csv.number(i, "true_angle_rad");
      err_max = std::max(err_max, std::abs(e));
      u_peak = std::max(u_peak, std::abs(csv.number(i, "u_cmd_nm")));
      sum2 += e * e;
      ++n;
    }
    ASSERT_GT(n, 0);
    rms_sum += std::sqrt(sum2 / n);
  }
  const std::string page = read_page("docs/results.md");
  const auto section = page.find("### 0.2 N m torque step at hold");
  ASSERT_NE(section, std::string::npos);
  const std::string row = row_of(page.substr(section), "| ADRC-EMC (Table 1) |");
  EXPECT_EQ(
      row.rfind(fmt::format("| ADRC-EMC (Table 1) | {:.4f} | {:.5f} |", err_max, rms_sum / 3.0), 0),
      0u)
      << row;
  EXPECT_NE(row.find(fmt::format("| {:.3f} |", u_peak)), std::string::npos) << row;
}

// docs/design.md, "Where the quiet-hold command noise comes from": the ADRC-EMC (Table 1) row's
// command std with every source on, over the closed loop from t0 + 1 s to its end and over
// [t0 + 1, t0 + 3] s (t0 the first closed-loop row), the variance averaged over seeds 1-3, as
// tools/noise_budget.py runs and computes them.
TEST(Figures, NoiseBudgetTable1RowIsWhatSimulateGives) {
  const auto dir = testing::fresh_dir("docs_figure_noise");
  double var_sum = 0.0, lead_sum = 0.0;
  const auto variance = [](const std::vector<double>& u) {
    double mean = 0.0, var = 0.0;
    for (const double v : u) mean += v / static_cast<double>(u.size());
    for (const double v : u) var += (v - mean) * (v - mean) / static_cast<double>(u.size());
    return var;
  };
  for (int seed = 1; seed <= 3; ++seed) {
    const std::string out = fmt::format("s{}", seed);
    const auto p = run_in(
        dir, {"simulate", "--profile", "hold:value=0", "--duration", "30", "--seed",
              std::to_string(seed), "--out", out, "--no-report", "--quiet", "--set",
              "control.controller=adrc-emc", "--set", "safety.tracking_error_limit_rad=0.3"});
    ASSERT_EQ(p.code, 0) << seed;
    const auto csv = testing::read_csv(dir / out / "session.csv");
    std::vector<double> quiet, lead;
    double t0 = -1.0;
    for (std::size_t i = 0; i < csv.rows.size(); ++i) {
      if (csv.text(i, "state") != "closed_loop") continue;
      const double t = csv.number(i, "t_s");
      if (t0 < 0.0) t0 = t;
      if (t < t0 + 1.0 - 1e-9) continue;
      quiet.push_back(csv.number(i, "u_cmd_nm"));
      if (t < t0 + 3.0 - 1e-9) lead.push_back(csv.number(i, "u_cmd_nm"));
    }
    ASSERT_FALSE(lead.empty());
    var_sum += variance(quiet);
    lead_sum += variance(lead);
  }
  const std::string page = read_page("docs/design.md");
  const auto section = page.find("<!-- noise-budget:begin");
  ASSERT_NE(section, std::string::npos);
  const std::string row = row_of(page.substr(section), "| ADRC-EMC (Table 1) |");
  EXPECT_EQ(row.rfind(fmt::format("| ADRC-EMC (Table 1) | {:.4f} N m | {:.4f} N m |",
                                  std::sqrt(var_sum / 3.0), std::sqrt(lead_sum / 3.0)),
                      0),
            0u)
      << row;
}

}  // namespace
}  // namespace axisbench::bench
