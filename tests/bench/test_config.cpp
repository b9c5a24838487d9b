// The TOML config: defaults valid; every bad key or value refused with its name and the allowed
// range; overrides; inconsistent pairs; snapshot round trip.

#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <string>
#include <tuple>

#include <fmt/format.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "axisbench/config/config.hpp"
#include "axisbench/config/design_check.hpp"
#include "axisbench/config/emulator_config.hpp"

namespace axisbench::bench {
namespace {

// Runs `action`, expects a ConfigError whose key is `key` and whose message contains `key` and
// every fragment of `fragments`.
template <typename Action>
void expect_config_error(Action action, const std::string& key,
                         std::initializer_list<const char*> fragments = {}) {
  try {
    action();
    FAIL() << "no error for " << key;
  } catch (const ConfigError& e) {
    const std::string what = e.what();
    EXPECT_EQ(e.key(), key) << what;
    EXPECT_NE(what.find(key), std::string::npos) << what;
    for (const char* f : fragments) EXPECT_NE(what.find(f), std::string::npos) << what;
  }
}

TEST(Config, DefaultsAreTable1AndValid) {
  Config c;
  EXPECT_NO_THROW(validate(c));
  EXPECT_DOUBLE_EQ(c.control.step_s, 0.02);
  EXPECT_NEAR(c.control.actuator_pole * c.control.step_s, 0.276, 1e-12);
  EXPECT_DOUBLE_EQ(c.control.inertia, 0.04);
  EXPECT_DOUBLE_EQ(c.rig.plant_step_s, 0.0005);
  EXPECT_EQ(c.esc.command_bits, 12);
}

TEST(Config, UnknownKeyIsNamedWithTheKeysOfItsSection) {
  Config c;
  expect_config_error([&] { load_config_text(c, "[control]\nstepp = 0.01\n", "x.toml"); },
                      "control.stepp", {"x.toml:2", "control.step_s"});
  expect_config_error([&] { load_config_text(c, "[bogus]\na = 1\n", "x.toml"); }, "bogus.a",
                      {"no section [bogus]"});
  expect_config_error([&] { apply_override(c, "rig.inertiaa=1"); }, "rig.inertiaa");
}

TEST(Config, WrongTypeIsRefusedWithTheExpectedType) {
  Config c;
  expect_config_error([&] { load_config_text(c, "[control]\nstep_s = \"fast\"\n", "f"); },
                      "control.step_s", {"must be a number in [0.001, 0.1]", "string"});
  expect_config_error([&] { apply_override(c, "esc.command_bits=12.5"); }, "esc.command_bits",
                      {"integer"});
  expect_config_error([&] { apply_override(c, "control.predictor_gamma=[0.2, 0.3]"); },
                      "control.predictor_gamma", {"array of 4 numbers"});
  expect_config_error([&] { apply_override(c, "control.controller=3"); }, "control.controller",
                      {"adrc-emc, pid, ladrc"});
}

TEST(Config, OutOfRangeIsRefusedWithTheRange) {
  Config c;
  expect_config_error([&] { apply_override(c, "control.step_s=0.5"); }, "control.step_s",
                      {"[0.001, 0.1]"});
  expect_config_error([&] { apply_override(c, "control.feedback_gamma=[0.2, 2.0, 0.3]"); },
                      "control.feedback_gamma", {"element 1", "(0, 2)"});
  expect_config_error([&] { apply_override(c, "control.controller=lqr"); }, "control.controller",
                      {"one of: adrc-emc, pid, ladrc"});
  expect_config_error([&] { apply_override(c, "session.seed=-1"); }, "session.seed");
  // A refused value leaves the config as it was.
  EXPECT_DOUBLE_EQ(c.control.step_s, 0.02);
}

TEST(Config, InconsistentPairsNameTheKeys) {
  {
    Config c;
    apply_override(c, "rig.plant_step_s=0.0003");
    expect_config_error([&] { validate(c); }, "control.step_s", {"rig.plant_step_s"});
  }
  {
    Config c;
    apply_override(c, "control.actuator_pole=60");
    expect_config_error([&] { validate(c); }, "control.actuator_pole", {"control.step_s"});
  }
  {
    Config c;
    apply_override(c, "control.torque_limit_nm=5");
    expect_config_error([&] { validate(c); }, "control.torque_limit_nm", {"mixer.base_thrust_n"});
  }
  {
    Config c;
    apply_override(c, "mixer.base_thrust_n=12");
    expect_config_error([&] { validate(c); }, "mixer.base_thrust_n", {"esc.max_thrust_n"});
  }
  {
    Config c;
    apply_override(c, "imu.rate_hz=300");
    expect_config_error([&] { validate(c); }, "imu.rate_hz", {"rig.plant_step_s"});
  }
  {
    Config c;
    apply_override(c, "control.known_torque=pendulum");
    expect_config_error([&] { validate(c); }, "control.pendulum_mgl_nm");
  }
  {
    // Half a 1 ms step is the most the loop may spin; 0.5 ms is allowed, 0.6 ms is not.
    Config c;
    apply_overrides(c, {"control.step_s=0.001", "imu.rate_hz=500", "session.wake_ahead_s=0.0005"});
    EXPECT_NO_THROW(validate(c));
    apply_override(c, "session.wake_ahead_s=0.0006");
    expect_config_error([&] { validate(c); }, "session.wake_ahead_s", {"control.step_s", "half"});
  }
  {
    Config c;
    expect_config_error([&] { apply_override(c, "session.wake_ahead_s=0.01"); },
                        "session.wake_ahead_s", {"0.005"});
  }
}

// A conflict among the role bindings names the key the operator should change, from the
// conflict's kind (rigbus::RoleBindingError), not from its message's wording.
TEST(Config, RoleBindingConflictsNameTheKeyToChange) {
  {
    Config c;  // the IMU's unique ID given to an ESC board too
    apply_override(c,
                   "can.esc_unique_ids=[\"415842454d5501000000000000000000\", "
                   "\"415842454d5501000000000000000000\"]");
    expect_config_error([&] { validate(c); }, "can.imu_unique_id", {"is bound to node 20"});
  }
  {
    Config c;  // two ESC indices on one board, bound to two unique IDs
    apply_override(c,
                   "can.esc_unique_ids=[\"415842454d5502000000000000000000\", "
                   "\"415842454d5503000000000000000000\"]");
    expect_config_error([&] { validate(c); }, "can.esc_unique_ids", {"node ID 30 is bound to"});
  }
}

TEST(Config, OverridesAcceptNumbersArraysAndBareWords) {
  Config c;
  apply_override(c, "control.step_s=0.01");
  apply_override(c, "control.guidance_gamma=[0.1, 0.2, 0.3]");
  apply_override(c, "control.controller=pid");
  apply_override(c, "mixer.geometry=\"x\"");
  apply_override(c, "session.seed=99");
  apply_override(c, "rig.inertia=1");  // an integer where a number is expected
  EXPECT_DOUBLE_EQ(c.control.step_s, 0.01);
  EXPECT_DOUBLE_EQ(c.control.guidance.gamma[2], 0.3);
  EXPECT_EQ(c.control.guidance.form, EigenvalueForm::kPerStep);
  EXPECT_EQ(c.control.controller, control::ControllerKind::kCascadePid);
  EXPECT_EQ(c.mixer.geometry, "x");
  EXPECT_EQ(c.session.seed, 99);
  EXPECT_DOUBLE_EQ(c.rig.inertia, 1.0);
  expect_config_error([&] { apply_override(c, "novalue"); }, "", {"key=value"});
}

TEST(Config, TomlSyntaxErrorsGiveFileAndLine) {
  Config c;
  try {
    load_config_text(c, "[control]\nstep_s = = 1\n", "bad.toml");
    FAIL();
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("bad.toml:2"), std::string::npos) << e.what();
  }
}

TEST(Config, SnapshotRoundTripsThroughToml) {
  Config c;
  apply_override(c, "control.controller=ladrc");
  apply_override(c, "rig.cog_offset_m=0.01");
  Config back;
  load_config_text(back, config_to_toml(c), "snapshot");
  EXPECT_EQ(config_to_json(back), config_to_json(c));
  EXPECT_EQ(config_to_json(c)["rig"]["cog_offset_m"], 0.01);
  EXPECT_GT(config_key_names().size(), 40u);
}

TEST(Config, BadGainSetIsRefusedNamingItsKey) {
  Config c;
  // Each gamma is in range but beta must stay below 1 and designs must succeed: force a bad
  // design through a valid-looking key set is impossible, so check the mapping of loop names.
  c.control.feedback.set_gammas({0.2, 2.5, 0.2});  // bypass the key check to reach the design
  expect_config_error([&] { validate(c); }, "control.feedback_gamma", {"feedback: gamma[1]"});
  Config p;
  p.control.predictor.set_gammas({0.276, 0.3, 3.0, 0.5});
  expect_config_error([&] { validate(p); }, "control.predictor_gamma", {"predictor: gamma[2]"});
}

// The config's [rig] and [imu] sections keep the emulator's defaults: a default config builds
// the same emulated rig as the emulator's own defaults (with the config's motors and axis).
TEST(Config, RigAndImuSectionsMapToTheEmulatorsDefaults) {
  const Config c;
  const emulator::RigParams rig = rig_params(c);
  const emulator::RigParams rig_default;
  for (const auto& [field, got, want] :
       {std::tuple{"inertia", rig.inertia, rig_default.inertia},
        std::tuple{"actuator_pole", rig.actuator_pole, rig_default.actuator_pole},
        std::tuple{"mass_kg", rig.mass_kg, rig_default.mass_kg},
        std::tuple{"cog_offset_m", rig.cog_offset_m, rig_default.cog_offset_m},
        std::tuple{"viscous_friction", rig.viscous_friction, rig_default.viscous_friction},
        std::tuple{"coulomb_friction_nm", rig.coulomb_friction_nm, rig_default.coulomb_friction_nm},
        std::tuple{"imbalance_nm", rig.imbalance_nm, rig_default.imbalance_nm},
        std::tuple{"stop_angle_rad", rig.stop_angle_rad, rig_default.stop_angle_rad},
        std::tuple{"plant_step_s", rig.plant_step_s, rig_default.plant_step_s},
        std::tuple{"initial_angle_rad", rig.initial_angle_rad, rig_default.initial_angle_rad}}) {
    EXPECT_EQ(got, want) << "rig." << field;
  }
  EXPECT_TRUE(rig.disturbances.empty());
  EXPECT_EQ(rig.motors.base_thrust_n, c.mixer.base_thrust_n);
  const emulator::ImuParams imu = imu_params(c);
  const emulator::ImuParams imu_default;
  for (const auto& [field, got, want] :
       {std::tuple{"rate_hz", imu.rate_hz, imu_default.rate_hz},
        std::tuple{"gyro_noise_density", imu.gyro_noise_density, imu_default.gyro_noise_density},
        std::tuple{"gyro_bias_rad_s", imu.gyro_bias_rad_s, imu_default.gyro_bias_rad_s},
        std::tuple{"gyro_bias_walk", imu.gyro_bias_walk, imu_default.gyro_bias_walk},
        std::tuple{"accel_noise_density", imu.accel_noise_density, imu_default.accel_noise_density},
        std::tuple{"lever_arm_m", imu.lever_arm_m, imu_default.lever_arm_m},
        std::tuple{"vibration_mps2", imu.vibration_mps2, imu_default.vibration_mps2},
        std::tuple{"vibration_hz", imu.vibration_hz, imu_default.vibration_hz}}) {
    EXPECT_EQ(got, want) << "imu." << field;
  }
  Config turned;
  apply_override(turned, "imu.axis=-y");
  apply_override(turned, "rig.inertia=0.08");
  EXPECT_EQ(imu_params(turned).mapping.axis, 1);
  EXPECT_EQ(imu_params(turned).mapping.sign, -1);
  EXPECT_EQ(rig_params(turned).inertia, 0.08);
}

TEST(Config, DefaultBandwidthsGiveTable1GammasBitForBitAt20Ms) {
  const Config c;
  EXPECT_EQ(c.control.guidance.form, EigenvalueForm::kBandwidth);
  const auto p = controller_params(c).adrc_emc;
  EXPECT_EQ(p.guidance_gammas, (control::TrackingGammas{0.276, 0.276, 0.276}));
  EXPECT_EQ(p.feedback_gammas, (control::TrackingGammas{0.276, 0.276, 0.276}));
  EXPECT_EQ(p.predictor_gammas, (control::PredictorGammas{0.276, 0.300, 0.400, 0.500}));
  // The effective config shows the derived per-step form too.
  const auto j = config_to_json(c);
  EXPECT_EQ(j["control"]["predictor_gamma"], nlohmann::json({0.276, 0.3, 0.4, 0.5}));
  EXPECT_EQ(j["control"]["guidance_bandwidth"][0].get<double>(),
            control::kTable1TrackingBandwidths[0]);
  EXPECT_EQ(derived_config_keys(c),
            (std::vector<std::string>{"control.guidance_gamma", "control.feedback_gamma",
                                      "control.predictor_gamma"}));
}

TEST(Config, AnotherStepAloneKeepsTheContinuousTimeLoop) {
  Config c;
  apply_override(c, "control.step_s=0.005");
  const auto p = controller_params(c).adrc_emc;
  for (std::size_t i = 0; i < 3; ++i) {
    EXPECT_NEAR(p.guidance_gammas[i], 1.0 - std::pow(1.0 - 0.276, 0.25), 1e-15);
    EXPECT_NEAR(p.feedback_gammas[i], 1.0 - std::pow(1.0 - 0.276, 0.25), 1e-15);
  }
  EXPECT_NEAR(p.predictor_gammas[3], 1.0 - std::pow(0.5, 0.25), 1e-15);
  // Per-step gammas stay what was given, and the bandwidths are derived from them.
  apply_override(c, "control.feedback_gamma=[0.1, 0.1, 0.1]");
  EXPECT_EQ(controller_params(c).adrc_emc.feedback_gammas,
            (control::TrackingGammas{0.1, 0.1, 0.1}));
  EXPECT_NEAR(config_to_json(c)["control"]["feedback_bandwidth"][1].get<double>(),
              -std::log(0.9) / 0.005, 1e-9);
  // A gamma beyond 1 (a negative eigenvalue) has no bandwidth: null, not a made-up number.
  apply_override(c, "control.feedback_gamma=[0.1, 1.2, 0.1]");
  EXPECT_TRUE(config_to_json(c)["control"]["feedback_bandwidth"][1].is_null());
}

TEST(Config, BothFormsOfOneEigenvalueSetAreRefusedNamingBoth) {
  Config c;
  expect_config_error(
      [&] {
        load_config_text(c,
                         "[control]\nguidance_bandwidth = [10, 10, 10]\n"
                         "guidance_gamma = [0.2, 0.2, 0.2]\n",
                         "both.toml");
      },
      "control.guidance_gamma", {"control.guidance_bandwidth", "both.toml:3", "only one"});
  expect_config_error(
      [&] {
        apply_overrides(c, {"control.predictor_gamma=[0.2, 0.3, 0.4, 0.5]",
                            "control.predictor_bandwidth=[10, 12, 14, 16]"});
      },
      "control.predictor_bandwidth", {"control.predictor_gamma", "only one"});
  // Different loops in different forms are fine; a later layer (--set over a file) replaces the
  // form.
  load_config_text(c,
                   "[control]\nguidance_bandwidth = [10, 11, 12]\nfeedback_gamma = [0.2, 0.2, "
                   "0.2]\n",
                   "mixed.toml");
  EXPECT_EQ(c.control.guidance.form, EigenvalueForm::kBandwidth);
  EXPECT_EQ(c.control.feedback.form, EigenvalueForm::kPerStep);
  apply_overrides(c, {"control.guidance_gamma=[0.3, 0.3, 0.3]"});
  EXPECT_EQ(c.control.guidance.form, EigenvalueForm::kPerStep);
  EXPECT_EQ(controller_params(c).adrc_emc.guidance_gammas,
            (control::TrackingGammas{0.3, 0.3, 0.3}));
}

TEST(Config, TheDerivedFormIsACommentInTheTomlSnapshot) {
  Config c;
  apply_override(c, "control.feedback_gamma=[0.2, 0.2, 0.2]");
  const std::string toml = config_to_toml(c, {"control"});
  EXPECT_NE(toml.find("\nfeedback_gamma = [0.2, 0.2, 0.2]\n"), std::string::npos) << toml;
  EXPECT_NE(toml.find("\n# feedback_bandwidth = ["), std::string::npos) << toml;
  EXPECT_NE(toml.find("\nguidance_bandwidth = ["), std::string::npos) << toml;
  EXPECT_NE(toml.find("\n# guidance_gamma = [0.276, 0.276, 0.276]  (derived"), std::string::npos)
      << toml;
  Config back;
  load_config_text(back, toml, "snapshot");  // one form each: no refusal
  EXPECT_EQ(config_to_json(back), config_to_json(c));
  EXPECT_EQ(back.control.feedback.form, EigenvalueForm::kPerStep);
}

TEST(Config, StepCountedSafetyKeysAreRefusedWithTheirBudgetInSeconds) {
  // Each removed key, in a file and in --set, names its new key and the value that keeps the
  // time at the configured step.
  for (const auto& [old_key, new_key, steps, at_1ms] :
       {std::tuple{"safety.max_consecutive_overruns", "safety.overrun_budget_s", 250, "0.25"},
        std::tuple{"safety.max_consecutive_tx_failures", "safety.tx_failure_budget_s", 60,
                   "0.06"}}) {
    Config c;
    // Formatted out here: clang before 16 cannot capture a structured binding in a lambda.
    const std::string old_setting = fmt::format("{}={}", old_key, steps);
    expect_config_error(
        [&] {
          apply_overrides(c, {"control.step_s=0.001", old_setting});
        },
        old_key, {new_key, "in seconds", fmt::format("{} = {}", new_key, at_1ms).c_str()});
    const std::string leaf = std::string(old_key).substr(7);
    Config f;
    expect_config_error(
        [&] { load_config_text(f, fmt::format("[safety]\n{} = 5\n", leaf), "old.toml"); }, old_key,
        {new_key, "old.toml:2", fmt::format("{} = {:g}", new_key, 5 * 0.02).c_str()});
  }
}

TEST(Config, DesignKeysRoundTripAndMapToTheController) {
  Config c;
  apply_override(c, "design.enforce_margins=true");
  apply_override(c, "design.min_gain_margin=1.5");
  apply_override(c, "control.internal_model=exact");
  Config back;
  load_config_text(back, config_to_toml(c), "snapshot");
  EXPECT_TRUE(back.design.enforce_margins);
  EXPECT_EQ(back.design.min_gain_margin, 1.5);
  EXPECT_EQ(controller_params(back).adrc_emc.internal_model, control::InternalModel::kExact);
  EXPECT_EQ(controller_params(Config{}).adrc_emc.internal_model, control::InternalModel::kPaper);
}

// Angle aiding (beyond the paper): off by default; on, it reaches the controller with
// its crossover and the IMU's lever arm; the crossover's range is named when refused.
TEST(Config, AngleAidingKeysMapToTheControllerWithTheirRange) {
  EXPECT_FALSE(controller_params(Config{}).adrc_emc.angle_aiding.enabled);
  Config c;
  apply_override(c, "control.angle_aiding=true");
  apply_override(c, "control.angle_aiding_crossover_hz=0.1");
  apply_override(c, "imu.lever_arm_m=0.07");
  Config back;
  load_config_text(back, config_to_toml(c), "snapshot");
  const auto aiding = controller_params(back).adrc_emc.angle_aiding;
  EXPECT_TRUE(aiding.enabled);
  EXPECT_EQ(aiding.crossover_hz, 0.1);
  EXPECT_EQ(aiding.lever_arm_m, 0.07);
  expect_config_error([&] { apply_override(c, "control.angle_aiding_crossover_hz=5"); },
                      "control.angle_aiding_crossover_hz", {"[0.001, 1]"});
}

// [emulator]: the profile and the ESC board's telemetry reach the emulator options;
// a profile that is not one of the three is refused naming the key and the choices.
TEST(Config, EmulatorKeysMapToTheEmulatorOptions) {
  Config c;
  EXPECT_EQ(emulator_options(c).profile, emulator::NodeProfile::kApPeriph);  // the default
  EXPECT_TRUE(emulator_options(c).esc_telemetry);
  apply_override(c, "emulator.profile=am32");
  apply_override(c, "emulator.esc_telemetry=false");
  Config back;
  load_config_text(back, config_to_toml(c), "snapshot");
  EXPECT_EQ(emulator_options(back).profile, emulator::NodeProfile::kAm32);
  EXPECT_FALSE(emulator_options(back).esc_telemetry);
  EXPECT_EQ(emulator_options(back).store, nullptr);
  apply_override(c, "emulator.profile=ap_periph");
  EXPECT_EQ(emulator_options(c).profile, emulator::NodeProfile::kApPeriph);
  expect_config_error([&] { apply_override(c, "emulator.profile=px4"); }, "emulator.profile",
                      {"static", "ap_periph", "am32"});
}

// The paper's Table 1 (the default config): gain margin 1.54, phase margin 32.5 deg.
TEST(DesignCheck, Table1IsBelowTheDefaultMinimumsAndEachLimitNamesItsKey) {
  const Config c;
  const auto m = config_margins(c);
  ASSERT_EQ(m.status, control::LoopStatus::kStable);
  const auto below = margin_shortfalls(m, c.design);
  ASSERT_EQ(below.size(), 2u);
  EXPECT_EQ(below[0].key, "design.min_gain_margin");
  EXPECT_NEAR(below[0].value, 1.543, 0.005);
  EXPECT_EQ(below[0].limit, 2.0);
  EXPECT_EQ(below[1].key, "design.min_phase_margin_deg");
  EXPECT_NEAR(below[1].value, 32.5, 0.1);
  Config::Design off;
  off.min_gain_margin = 0.0;
  off.min_phase_margin_deg = 0.0;
  EXPECT_TRUE(margin_shortfalls(m, off).empty());
  Config::Design met;
  met.min_gain_margin = 1.5;
  met.min_phase_margin_deg = 32.0;
  EXPECT_TRUE(margin_shortfalls(m, met).empty());
}

TEST(DesignCheck, AnUnstableLoopIsOneShortfallWhateverTheLimits) {
  Config c;
  apply_override(c, "control.predictor_gamma=[0.4, 0.5, 0.6, 0.7]");  // paper model: rho 1.34
  const auto m = config_margins(c);
  ASSERT_EQ(m.status, control::LoopStatus::kUnstable);
  Config::Design off;
  off.min_gain_margin = 0.0;
  off.min_phase_margin_deg = 0.0;
  const auto below = margin_shortfalls(m, off);
  ASSERT_EQ(below.size(), 1u);
  EXPECT_EQ(below[0].margin, "closed-loop stability");
  EXPECT_GT(below[0].value, 1.0);
  // The exact internal model keeps the same predictor stable.
  apply_override(c, "control.internal_model=exact");
  EXPECT_EQ(config_margins(c).status, control::LoopStatus::kStable);
}

TEST(DesignCheck, EnforcedMarginsAreRefusedByValidateNamingMarginValueAndLimit) {
  Config c;
  validate(c);  // the default config never refuses itself
  c.design.enforce_margins = true;
  expect_config_error([&] { validate(c); }, "design.min_gain_margin",
                      {"gain margin 1.54", "design.min_gain_margin = 2", "phase margin 32.5 deg"});
  c.design.min_gain_margin = 1.5;
  expect_config_error([&] { validate(c); }, "design.min_phase_margin_deg",
                      {"phase margin 32.5 deg is below design.min_phase_margin_deg = 35"});
  c.design.min_phase_margin_deg = 30.0;
  validate(c);
}

TEST(DesignCheck, TheRigIsTheControllersModelWithTheConfiguredLatency) {
  Config c;
  c.control.inertia = 0.05;
  c.rig.inertia = 0.08;  // the emulated truth: not what the design assumes
  c.design.command_delay_s = 0.003;
  const auto rig = design_rig(c);
  EXPECT_EQ(rig.inertia, 0.05);
  EXPECT_EQ(rig.command_delay_s, 0.003);
  EXPECT_EQ(rig.pendulum_mgl_nm, 0.0);
  // Latency costs phase: the phase margin drops.
  Config no_latency = c;
  no_latency.design.command_delay_s = 0.0;
  EXPECT_LT(config_margins(c).phase_margin_deg, config_margins(no_latency).phase_margin_deg - 1.0);
  c.control.known_torque = "pendulum";
  c.control.pendulum_mgl_nm = 0.2;
  EXPECT_EQ(design_rig(c).pendulum_mgl_nm, 0.2);
}

TEST(Config, CanNodeKeysBindRolesAndRefuseConflictsNamingBoth) {
  const std::string imu_uid = "415842454d5501" + std::string(18, '0');
  const std::string esc_uid = "415842454d5502" + std::string(18, '0');
  {
    // One AP_Periph board carrying both ESCs, bound by unique ID; the IMU bound too.
    Config c;
    apply_override(c, "can.esc_node_ids=[30, 30]");
    apply_override(c, "can.imu_unique_id=\"" + imu_uid + "\"");
    apply_override(c, "can.esc_unique_ids=[\"" + esc_uid + "\", \"\"]");
    apply_override(c, "esc.telemetry=[true, false]");
    validate(c);
    const auto p = rig_bus_params(c);
    EXPECT_EQ(p.esc_node_ids[1], 30);
    ASSERT_TRUE(p.imu_unique_id);
    EXPECT_EQ(rigbus::unique_id_hex(*p.imu_unique_id), imu_uid);
    ASSERT_TRUE(p.esc_unique_ids[0]);
    EXPECT_FALSE(p.esc_unique_ids[1]);
    EXPECT_TRUE(p.esc_telemetry[0]);
    EXPECT_FALSE(p.esc_telemetry[1]);
    EXPECT_TRUE(p.allocator);
    // Round trip through the effective config.
    Config d;
    load_config_text(d, config_to_toml(c), "snapshot");
    EXPECT_EQ(d.can.esc_unique_ids, c.can.esc_unique_ids);
    EXPECT_EQ(d.esc.telemetry, c.esc.telemetry);
  }
  {
    Config c;
    expect_config_error([&] { apply_override(c, "can.imu_unique_id=\"12ab\""); },
                        "can.imu_unique_id", {"32 hex digits"});
    expect_config_error([&] { apply_override(c, "can.esc_unique_ids=[\"\", \"zz\"]"); },
                        "can.esc_unique_ids", {"element 1"});
    expect_config_error([&] { apply_override(c, "esc.telemetry=[1, 0]"); }, "esc.telemetry",
                        {"booleans"});
  }
  {
    // The IMU and ESC 1 at one node ID, bound to two unique IDs.
    Config c;
    apply_override(c, "can.imu_node_id=30");
    apply_override(c, "can.esc_node_ids=[31, 32]");
    apply_override(c, "can.esc_unique_ids=[\"" + esc_uid + "\", \"" + imu_uid + "\"]");
    apply_override(c, "can.imu_unique_id=\"" + imu_uid + "\"");
    expect_config_error([&] { validate(c); }, "can.imu_unique_id", {"the IMU", "ESC 1"});
  }
  {
    Config c;
    apply_override(c, "can.esc_unique_ids=[\"" + esc_uid + "\"]");
    expect_config_error([&] { validate(c); }, "can.esc_unique_ids", {"can.esc_node_ids"});
  }
  {
    Config c;
    apply_override(c, "can.esc_node_ids=[20, 31]");  // the IMU's ID
    expect_config_error([&] { validate(c); }, "can.esc_node_ids", {"can.imu_node_id"});
  }
}

// fuzz_config_text's crash of 2026-12-25 (tests/fuzz/crashes/config-float-beyond-int64-in-an-
// integer-array): an integer array's floating element went through toml++'s unchecked cast.
TEST(Config, AnIntegerArrayRefusesAFloatingElementBeyondInt64) {
  for (const char* element : {"1e308", "-1e308", "31.0"}) {
    Config c;
    expect_config_error(
        [&] { apply_override(c, fmt::format("can.esc_node_ids=[30, {}]", element)); },
        "can.esc_node_ids", {"element 1", "an array of 1 to"});
  }
}

// fuzz_config_text's second crash of 2026-12-25 (tests/fuzz/crashes/config-negative-zero-dumps-
// as-an-integer): -0.0 was dumped as "-0", a TOML integer read back as +0.
TEST(Config, ANegativeZeroIsReadAsZeroSoTheDumpIsItsOwnFixedPoint) {
  Config c;
  load_config_text(c, "[pid]\nrate_p = -0.0\n", "x.toml");
  EXPECT_EQ(c.pid.rate_p, 0.0);
  EXPECT_FALSE(std::signbit(c.pid.rate_p));
  Config back;
  load_config_text(back, config_to_toml(c), "snapshot");
  EXPECT_EQ(config_to_toml(back), config_to_toml(c));
}

// fuzz_config_text's third crash of 2026-12-25 (tests/fuzz/crashes/config-set-value-not-utf8):
// a --set word that was not UTF-8 became a string key's value, and config_to_toml threw on it.
TEST(Config, ASetValueThatIsNotUtf8IsRefused) {
  for (const char* assignment : {"identify.manoeuvre=chirp\xff", "identify.manoeuvre=\"chirp\xff\"",
                                 "can.imu_unique_id=\xc3"}) {
    Config c;
    const std::string key = std::string(assignment).substr(0, std::string(assignment).find('='));
    expect_config_error([&] { apply_override(c, assignment); }, key, {"not valid UTF-8"});
  }
  Config c;
  apply_override(c, "identify.manoeuvre=chirp:amp=0.05");  // a plain word still reads
}

// fuzz_config_text's fourth crash of 2026-12-25 (tests/fuzz/crashes/config-string-with-delete-
// dumps-unescaped): a string key holding U+007F was dumped unescaped, and the dump did not load.
TEST(Config, AStringKeyWithControlCharactersDumpsAsTomlThatLoadsAgain) {
  Config c;
  load_config_text(c, "[can]\nallocation_table = \"a\\u007Fb\\tc\\u0001d\\\"e\\\\f\"\n", "x.toml");
  EXPECT_EQ(c.can.allocation_table, std::string("a\x7f"
                                                "b\tc\x01"
                                                "d\"e\\f"));
  Config back;
  load_config_text(back, config_to_toml(c), "snapshot");
  EXPECT_EQ(back.can.allocation_table, c.can.allocation_table);
}

TEST(Config, TomlQuotedTextReadsBackAsItself) {
  for (const std::string& text :
       {std::string("plain"), std::string("rig \"quoted\".toml"), std::string("back\\slash"),
        std::string("del\x7f"
                    "tab\t"),
        std::string("line\nbreak"), std::string()}) {
    Config c;
    load_config_text(c, "[can]\nallocation_table = " + toml_quoted(text) + "\n", "x.toml");
    EXPECT_EQ(c.can.allocation_table, text) << toml_quoted(text);
  }
}

TEST(Config, AllocationTableFileRoundTripsAndRefusesBadEntries) {
  const std::string dir = ::testing::TempDir() + "/axisbench_alloc_" + std::to_string(::getpid());
  const std::string path = dir + "/sub/allocation.toml";
  EXPECT_TRUE(load_allocation_table(path).empty());  // no file yet: an empty table
  std::vector<dronecan::AllocationEntry> table{{{1, 2, 3}, 125}, {{9}, 20}};
  save_allocation_table(path, table);
  EXPECT_EQ(load_allocation_table(path), table);
  {
    std::ofstream out(path);
    out << "[[node]]\nunique_id = \"00\"\nnode_id = 3\n";
  }
  expect_config_error([&] { (void)load_allocation_table(path); }, "can.allocation_table",
                      {path.c_str(), "entry 1", "32 hex digits"});
  {
    std::ofstream out(path);
    const std::string u = std::string(32, 'a');
    out << "[[node]]\nunique_id = \"" << u << "\"\nnode_id = 3\n[[node]]\nunique_id = \""
        << std::string(32, 'b') << "\"\nnode_id = 3\n";
  }
  expect_config_error([&] { (void)load_allocation_table(path); }, "can.allocation_table",
                      {"entry 2", "node_id 3"});
  // A floating node_id is not an integer, however whole; 1e308 once reached toml++'s unchecked
  // cast to int64 (undefined behaviour, found by fuzz_config_text).
  for (const char* id : {"1e308", "3.0"}) {
    {
      std::ofstream out(path);
      out << "[[node]]\nunique_id = \"" << std::string(32, 'a') << "\"\nnode_id = " << id << "\n";
    }
    expect_config_error([&] { (void)load_allocation_table(path); }, "can.allocation_table",
                        {"entry 1", "node_id must be an integer in [1, 127]"});
  }
  Config c;
  c.can.allocation_table = "/abs/table.toml";
  EXPECT_EQ(allocation_table_path(c), "/abs/table.toml");
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace axisbench::bench
