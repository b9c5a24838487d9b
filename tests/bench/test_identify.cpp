// `axisbench identify`: excitations that would exceed the limits are refused before anything
// starts; a session on the emulated rig writes its estimates, config snippet and a tune plan that
// `tune` accepts.

#include <fmt/format.h>
#include <gtest/gtest.h>

#include "axisbench/cli/cli.hpp"
#include "axisbench/procedures/identify.hpp"
#include "axisbench/procedures/tune.hpp"
#include "session_test_support.hpp"

namespace axisbench::bench {
namespace {

TEST(Identify, ExcitationBeyondTheCommandOrTiltLimitsIsRefusedBeforeItStarts) {
  Config c;
  try {
    check_excitation(c, Excitation::parse("prbs:amp=1.0,band=5"));
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("exceeds identify.max_amplitude_fraction"),
              std::string::npos)
        << e.what();
  }
  try {
    check_excitation(c, Excitation::parse("multisine:amp=0.7,f0=0.1,f1=0.2,n=2"));
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("would"), std::string::npos) << e.what();
  }
  EXPECT_GT(check_excitation(c, Excitation::parse(c.identify.excitation)), 0.0);
  EXPECT_THROW(Excitation::parse("chirp:amp=1"), std::invalid_argument);
  EXPECT_THROW(Excitation::parse("multisine:amp=0.1,f0=3,f1=1"), std::invalid_argument);
}

TEST(Identify, ExcitationPeaksAtItsAmplitude) {
  const auto m = Excitation::parse("multisine:amp=0.08,f0=0.5,f1=5,n=8");
  double peak = 0.0;
  for (double t = 0.0; t < 8.0; t += 0.001) peak = std::max(peak, std::abs(m.at(t)));
  EXPECT_NEAR(peak, 0.08, 0.002);
  const auto p = Excitation::parse("prbs:amp=0.05,band=5");
  EXPECT_DOUBLE_EQ(std::abs(p.at(0.37)), 0.05);
  EXPECT_DOUBLE_EQ(p.at(-1.0), 0.0);
}

TEST(Identify, SessionOnTheEmulatedRigWritesEstimatesAndAPlanTuneAccepts) {
  RunOptions o;
  o.config.session.calibration_file = (testing::fresh_dir("identify_cal") / "none.json").string();
  o.virtual_clock = true;
  o.quiet = true;
  o.out_dir = testing::fresh_dir("identify").string();
  OperatorSignals no;
  ASSERT_EQ(exit_status(run_identify(o, "", no)), kExitOk);
  const std::filesystem::path dir = o.out_dir;
  const auto j = testing::read_json(dir / "identify.json");
  const double inertia = j["estimates"]["inertia_kgm2"]["value"].get<double>();
  const double pole = j["estimates"]["actuator_pole_rad_s"]["value"].get<double>();
  EXPECT_NEAR(inertia, 0.04, 0.05 * 0.04);
  EXPECT_NEAR(pole, 13.8, 0.1 * 13.8);
  EXPECT_GT(j["fit"]["fit_percent_holdout"].get<double>(), 50.0);
  EXPECT_TRUE(std::filesystem::exists(dir / "identified.toml"));
  const auto plan = load_tune_plan((dir / "tune-plan.toml").string());
  ASSERT_EQ(plan.candidates.size(), 2u);
  const auto checks = check_candidates(plan, Config{});
  for (const auto& c : checks) {
    EXPECT_LE(c.u_ref_peak_nm, 0.8 * 1.5 + 1e-9) << c.name << ": " << c.reason;
  }
}

// The emulated rig with other inertias and actuator poles (gyro noise, bias walk, friction on;
// the controller keeps its configured model, as on a new rig): J within 5 % and p within 10 %
// of the truth, and the truth within three reported standard deviations of every estimate
// (inertia, pole, viscous and Coulomb friction).
struct RigCase {
  double inertia, pole;
  std::int64_t seed;  // as session.seed
};

class IdentifyRig : public ::testing::TestWithParam<RigCase> {};

TEST_P(IdentifyRig, EstimatesAreWithinTheirUncertaintyOfTheTruth) {
  const RigCase rig = GetParam();
  RunOptions o;
  o.config.rig.inertia = rig.inertia;
  o.config.rig.actuator_pole = rig.pole;
  o.config.session.seed = rig.seed;
  const std::string name = fmt::format("identify_{}_{}", rig.inertia, rig.pole);
  o.config.session.calibration_file = (testing::fresh_dir(name + "_cal") / "none.json").string();
  o.virtual_clock = true;
  o.quiet = true;
  o.out_dir = testing::fresh_dir(name).string();
  OperatorSignals no;
  ASSERT_EQ(exit_status(run_identify(o, "", no)), kExitOk);
  const auto j = testing::read_json(std::filesystem::path(o.out_dir) / "identify.json");
  const auto& e = j["estimates"];
  auto value = [&](const char* key) { return e[key]["value"].get<double>(); };
  auto sigma = [&](const char* key) { return e[key]["sigma"].get<double>(); };
  EXPECT_NEAR(value("inertia_kgm2"), rig.inertia, 0.05 * rig.inertia);
  EXPECT_NEAR(value("actuator_pole_rad_s"), rig.pole, 0.10 * rig.pole);
  const std::pair<const char*, double> truths[] = {
      {"inertia_kgm2", rig.inertia},
      {"actuator_pole_rad_s", rig.pole},
      {"viscous_nms", o.config.rig.viscous_friction},
      {"coulomb_nm", o.config.rig.coulomb_friction_nm}};
  for (const auto& [key, truth] : truths) {
    EXPECT_GT(sigma(key), 0.0) << key;
    EXPECT_LE(std::abs(value(key) - truth), 3.0 * sigma(key))
        << key << " " << value(key) << " +- " << sigma(key) << ", truth " << truth;
  }
}

INSTANTIATE_TEST_SUITE_P(SeveralRigs, IdentifyRig,
                         ::testing::Values(RigCase{0.03, 10.0, 11}, RigCase{0.04, 20.0, 12},
                                           RigCase{0.05, 13.8, 13}, RigCase{0.05, 10.0, 14}));

}  // namespace
}  // namespace axisbench::bench
