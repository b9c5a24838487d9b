// Tuning sessions on the built-in emulator and the virtual clock: candidates refused before the
// first trial with their reason; a candidate fine on the model but breaching on a mismatched rig
// is cut short, the gains revert, the next trial runs; trial folders, ranking and best.toml.

#include <fstream>

#include <fmt/format.h>
#include <gtest/gtest.h>

#include "axisbench/cli/cli.hpp"
#include "axisbench/procedures/tune.hpp"
#include "session_test_support.hpp"

namespace axisbench::bench {
namespace {

const char* const kManoeuvre = R"(
[manoeuvre]
profile = "square:low=0,high=0.1,period=4"
duration_s = 8.0
hold_s = 2.0
[limits]
max_error_rad = 0.02
)";

// The paper's Table 1 design is below the default minimum margins (gain margin 1.54, phase
// margin 32.5 deg): the tests of the other pre-checks and of the trials start from a base config
// whose minimums it meets (and the firm feedback of the breach test, gain margin 1.32).
Config table1_minimums() {
  Config c;
  c.design.min_gain_margin = 1.25;
  c.design.min_phase_margin_deg = 25.0;
  return c;
}

RunOptions virtual_run(const std::string& name) {
  RunOptions o;
  o.config = table1_minimums();
  o.config.session.calibration_file = (testing::fresh_dir(name + "_cal") / "none.json").string();
  o.virtual_clock = true;
  o.quiet = true;
  o.out_dir = testing::fresh_dir(name).string();
  return o;
}

TEST(Tune, UnstableAndSaturatingCandidatesAreRefusedBeforeTheFirstTrial) {
  const auto plan = parse_tune_plan(std::string(kManoeuvre) + R"(
[[candidate]]
name = "unstable"
feedback_gamma = [0.3, 2.3, 0.3]
[[candidate]]
name = "saturating"
guidance_gamma = [0.6, 0.6, 0.6]
[[candidate]]
name = "table1"
)",
                                    "plan.toml");
  const auto checks = check_candidates(plan, table1_minimums());
  ASSERT_EQ(checks.size(), 3u);
  EXPECT_FALSE(checks[0].accepted);
  EXPECT_NE(checks[0].reason.find("control.feedback_gamma"), std::string::npos) << checks[0].reason;
  EXPECT_NE(checks[0].reason.find("unit circle"), std::string::npos) << checks[0].reason;
  EXPECT_FALSE(checks[1].accepted);
  EXPECT_NE(checks[1].reason.find("reference command peak"), std::string::npos) << checks[1].reason;
  EXPECT_GT(checks[1].u_ref_peak_nm, 0.8 * 1.5);
  EXPECT_TRUE(checks[2].accepted) << checks[2].reason;

  OperatorSignals no;
  const auto o = virtual_run("tune_refused");
  ASSERT_EQ(exit_status(run_tune(plan, o, no)), kExitOk);
  const auto tune = testing::read_json(std::filesystem::path(o.out_dir) / "tune.json");
  ASSERT_EQ(tune["trials"].size(), 1u);  // only the accepted one ever ran
  EXPECT_EQ(tune["trials"][0]["name"], "table1");
  EXPECT_FALSE(std::filesystem::exists(std::filesystem::path(o.out_dir) / "trial-1-unstable"));
  EXPECT_EQ(tune["candidates"][0]["accepted"], false);
  EXPECT_FALSE(tune["candidates"][1]["reason"].is_null());
  // Every candidate whose gains design has its margins recorded.
  EXPECT_NEAR(tune["candidates"][2]["margins"]["gain_margin"].get<double>(), 1.54, 0.01);
  EXPECT_NEAR(tune["candidates"][2]["margins"]["phase_margin_deg"].get<double>(), 32.5, 0.1);
}

// Each candidate is held to the base config's design.min_* whatever design.enforce_margins says
// (a candidate cannot set design.*: the plan is refused, below).
TEST(Tune, CandidatesBelowTheMinimumMarginsAreRefusedNamingTheMargin) {
  const auto plan = parse_tune_plan(std::string(kManoeuvre) + R"(
[[candidate]]
name = "table1"
[[candidate]]
name = "margined"
feedback_gamma = [0.15, 0.15, 0.15]
predictor_gamma = [0.3, 0.4, 0.5, 0.6]
)",
                                    "plan.toml");
  const auto checks = check_candidates(plan, Config{});
  ASSERT_EQ(checks.size(), 2u);
  EXPECT_FALSE(checks[0].accepted);
  EXPECT_NE(checks[0].reason.find("gain margin 1.54 (3.8 dB) is below design.min_gain_margin = 2"),
            std::string::npos)
      << checks[0].reason;
  EXPECT_NE(checks[0].reason.find("phase margin 32.5 deg"), std::string::npos) << checks[0].reason;
  // Margins 2.09 and 35.7 deg: past the margin check (the simulation decides the rest).
  EXPECT_GE(checks[1].margins.gain_margin, 2.0);
  EXPECT_GE(checks[1].margins.phase_margin_deg, 35.0);
  EXPECT_EQ(checks[1].reason.find("stability margins"), std::string::npos) << checks[1].reason;
}

TEST(Tune, EveryCandidateRefusedMeansNothingRuns) {
  const auto plan = parse_tune_plan(std::string(kManoeuvre) + R"(
[[candidate]]
guidance_gamma = [0.7, 0.7, 0.7]
)",
                                    "plan.toml");
  OperatorSignals no;
  const auto o = virtual_run("tune_none");
  EXPECT_EQ(exit_status(run_tune(plan, o, no)), kExitPreArm);
  EXPECT_FALSE(std::filesystem::exists(std::filesystem::path(o.out_dir) / "session.csv"));
}

TEST(Tune, ABreachOnAMismatchedRigIsCutShortRevertsAndTheNextTrialRuns) {
  // Both candidates are fine on the model (the pre-check simulation); the emulated rig is 60 %
  // heavier than the model (plant mismatch): firmer feedback breaches the 0.02 rad limit there,
  // a softer predictor does not.
  const auto plan = parse_tune_plan(std::string(kManoeuvre) + R"(
[[candidate]]
name = "firm-feedback"
feedback_gamma = [0.3, 0.3, 0.3]
[[candidate]]
name = "soft-predictor"
predictor_gamma = [0.15, 0.2, 0.4, 0.5]
)",
                                    "plan.toml");
  auto o = virtual_run("tune_breach");
  o.faults = {"inertia:1.6"};
  OperatorSignals no;
  ASSERT_EQ(exit_status(run_tune(plan, o, no)), kExitOk);
  const std::filesystem::path dir = o.out_dir;
  const auto tune = testing::read_json(dir / "tune.json");
  ASSERT_EQ(tune["trials"].size(), 2u);
  const auto& first = tune["trials"][0];
  const auto& second = tune["trials"][1];
  EXPECT_TRUE(first["accepted"].get<bool>());
  EXPECT_EQ(first["outcome"], "cut_short");
  EXPECT_GT(std::abs(first["breach"]["err_est_rad"].get<double>()), 0.02);
  EXPECT_EQ(second["outcome"], "completed");
  EXPECT_LE(second["measured"]["err_est_max_rad"].get<double>(), 0.02);
  EXPECT_EQ(tune["best"], "soft-predictor");
  EXPECT_EQ(second["ranked_by"], "err_true_rms_rad");
  // tune.md names each error column for the error it is, and the one the ranking uses.
  std::ifstream tune_md(dir / "tune.md");
  std::stringstream md;
  md << tune_md.rdbuf();
  for (const char* label :
       {"| predicted err_est max (rad) |", "| measured err_est max / RMS (rad) |",
        "| measured err_true max / RMS (rad) |", "`err_est`: the reference minus the predictor's",
        "`err_true`: the reference minus the emulator's true angle",
        "## Ranking (completed trials, by err_true RMS where emulated, else err_est RMS)",
        "1. soft-predictor — err_true RMS "})
    EXPECT_NE(md.str().find(label), std::string::npos) << label << "\n" << md.str();
  EXPECT_NE(md.str().find(fmt::format("| {:.4f} / {:.4f} | {:.4f} / {:.4f} | completed |",
                                      second["measured"]["err_est_max_rad"].get<double>(),
                                      second["measured"]["err_est_rms_rad"].get<double>(),
                                      second["measured"]["err_true_max_rad"].get<double>(),
                                      second["measured"]["err_true_rms_rad"].get<double>())),
            std::string::npos)
      << md.str();
  // Each trial is its own session folder; the cut one ends at its breach.
  const auto t1 = testing::read_json(dir / "trial-1-firm-feedback" / "session.json");
  EXPECT_EQ(t1["end_state"], "cut_short");
  // What ran: the session's config (its safety limits, step, bus) with the candidate's gains.
  const auto tune_session = testing::read_json(dir / "session.json");
  EXPECT_EQ(t1["config"]["safety"], tune_session["config"]["safety"]);
  EXPECT_EQ(t1["config"]["control"]["step_s"], tune_session["config"]["control"]["step_s"]);
  EXPECT_EQ(t1["config"]["control"]["feedback_gamma"], nlohmann::json({0.3, 0.3, 0.3}));
  const auto csv1 = testing::read_csv(dir / "trial-1-firm-feedback" / "session.csv");
  EXPECT_LE(csv1.number(csv1.rows.size() - 1, "t_s"), first["breach"]["t_s"].get<double>());
  const auto csv2 = testing::read_csv(dir / "trial-2-soft-predictor" / "session.csv");
  EXPECT_GT(csv2.rows.size(), 390u);  // 8 s at 50 Hz
  // The revert happened between them (the session log says so), and the whole session ended
  // normally.
  std::ifstream log(dir / "session.log");
  std::stringstream text;
  text << log.rdbuf();
  EXPECT_NE(text.str().find("back to the last good gains"), std::string::npos);
  EXPECT_EQ(testing::read_json(dir / "session.json")["end_state"], "disarmed");
  std::ifstream best(dir / "best.toml");
  std::stringstream snippet;
  snippet << best.rdbuf();
  EXPECT_NE(snippet.str().find("predictor_gamma = [0.15, 0.2, 0.4, 0.5]"), std::string::npos)
      << snippet.str();
  // It is a config file: read back over the defaults it gives the gains that ran, every key of
  // the gain sections written (pid.d_cutoff_hz included).
  Config read_back;
  load_config_text(read_back, snippet.str(), "best.toml");
  EXPECT_EQ(read_back.control.predictor.gammas(read_back.control.step_s),
            (std::array<double, 4>{0.15, 0.2, 0.4, 0.5}));
  EXPECT_NE(snippet.str().find("d_cutoff_hz = "), std::string::npos) << snippet.str();
  EXPECT_EQ(config_to_toml(read_back, {"control", "pid", "ladrc"}),
            snippet.str().substr(snippet.str().find('\n') + 1));
}

// The trials run in one session on the base config: a candidate may set its controller's keys
// only, and a plan that sets any other key is refused when it is read, naming the key and the
// keys a candidate may set.
TEST(Tune, ACandidateSettingAKeyItsTrialWouldNotApplyIsRefusedWhenThePlanIsRead) {
  for (const std::string key : {"safety.tilt_limit_rad", "safety.tracking_error_limit_rad",
                                "control.step_s", "control.torque_limit_nm", "can.esc_node_ids",
                                "emulator.profile", "design.min_gain_margin"}) {
    SCOPED_TRACE(key);
    const std::string value = key == "can.esc_node_ids"   ? "[30, 31]"
                              : key == "emulator.profile" ? "\"am32\""
                                                          : "0.01";
    const std::string text = std::string(kManoeuvre) + "[[candidate]]\nname = \"ok\"\n" +
                             "[[candidate]]\nname = \"bad\"\n[candidate.set]\n\"" + key +
                             "\" = " + value + "\n";
    try {
      parse_tune_plan(text, "plan.toml");
      FAIL() << "accepted a candidate setting " << key;
    } catch (const ConfigError& e) {
      const std::string what = e.what();
      EXPECT_EQ(e.key(), "candidate[1].set." + key) << what;
      EXPECT_NE(what.find("'" + key + "' is not a key a candidate may set"), std::string::npos)
          << what;
      for (const char* allowed :
           {"control.feedback_gamma", "control.inertia", "pid.rate_p", "ladrc.observer_bandwidth"})
        EXPECT_NE(what.find(allowed), std::string::npos) << what;
      const auto list = what.find("; a candidate may set control.");
      ASSERT_NE(list, std::string::npos) << what;
      EXPECT_EQ(what.find("safety.", list), std::string::npos) << what;
      EXPECT_EQ(what.find("control.step_s", list), std::string::npos) << what;
    }
  }
  // The controller's keys, as `identify` and `tune --search` write them, are read.
  const auto plan = parse_tune_plan(std::string(kManoeuvre) + R"(
[[candidate]]
name = "model"
[candidate.set]
"control.controller" = "pid"
"control.inertia" = 0.05
"control.actuator_pole" = 12.0
"pid.rate_p" = 0.3
)",
                                    "plan.toml");
  EXPECT_EQ(plan.candidates.at(0).overrides.size(), 4u);
}

TEST(Tune, PlanErrorsNameTheKey) {
  for (const auto& [text, key] : std::vector<std::pair<std::string, std::string>>{
           {"[manoeuvre]\nspeed = 3\n[[candidate]]\n", "manoeuvre.speed"},
           {"[limits]\nmax_error_rad = -1\n[[candidate]]\n", "limits.max_error_rad"},
           {"[[candidate]]\ngains = 3\n", "candidate[0].gains"},
           {"[extra]\n", "extra"},
           {"[manoeuvre]\nduration_s = 5\n", "candidate"}}) {
    try {
      parse_tune_plan(text, "plan.toml");
      FAIL() << text;
    } catch (const ConfigError& e) {
      EXPECT_EQ(e.key(), key) << e.what();
      EXPECT_NE(std::string(e.what()).find(key), std::string::npos) << e.what();
    }
  }
}

}  // namespace
}  // namespace axisbench::bench
