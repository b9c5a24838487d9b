#include <gtest/gtest.h>

#include "axisbench/emulator/fault_spec.hpp"

namespace axisbench::emulator {
namespace {

TEST(FaultSpec, ParsesEveryForm) {
  auto f = parse_fault("torque-step:0.2@6");
  EXPECT_EQ(f.kind, FaultSpec::Kind::kTorqueStep);
  EXPECT_DOUBLE_EQ(f.value, 0.2);
  EXPECT_DOUBLE_EQ(f.at_s, 6.0);
  f = parse_fault("torque-pulse:-0.5@3.5+0.25");
  EXPECT_EQ(f.kind, FaultSpec::Kind::kTorquePulse);
  EXPECT_DOUBLE_EQ(f.value, -0.5);
  EXPECT_DOUBLE_EQ(f.at_s, 3.5);
  EXPECT_DOUBLE_EQ(f.duration_s, 0.25);
  EXPECT_EQ(parse_fault("imbalance:0.1").kind, FaultSpec::Kind::kImbalance);
  EXPECT_DOUBLE_EQ(parse_fault("gyro-noise:3").value, 3.0);
  EXPECT_EQ(parse_fault("inertia:0.5").kind, FaultSpec::Kind::kInertia);
}

TEST(FaultSpec, MalformedSpecsAreRefusedWithTheAcceptedForms) {
  for (const char* bad : {"torque-step:0.2", "torque-step:x@1", "torque-pulse:1@2", "inertia:-1",
                          "gyro-noise:", "wind:3", "imbalance", "torque-step:1@-2"}) {
    try {
      parse_fault(bad);
      FAIL() << bad;
    } catch (const std::invalid_argument& e) {
      const std::string what = e.what();
      EXPECT_NE(what.find(bad), std::string::npos) << what;
      EXPECT_NE(what.find("torque-pulse:NM@T+D"), std::string::npos) << what;
    }
  }
}

// Magnitudes are bounded, the range in the message, numbers printed as given;
// a known fault without its arguments says what it takes.
TEST(FaultSpec, MagnitudesAreBoundedAndMissingArgumentsNamed) {
  for (const auto& [bad, fragment] :
       {std::pair{"torque-step:1e308@6", "bad torque '1e308' (N m, a number in [-20, 20])"},
        std::pair{"torque-pulse:-21@1+1", "[-20, 20]"}, std::pair{"imbalance:25", "[-20, 20]"},
        std::pair{"gyro-noise:1e12", "bad factor '1e12' (a number in [0.001, 1000])"},
        std::pair{"inertia:1e-12", "bad factor '1e-12' (a number in [0.001, 1000])"},
        std::pair{"inertia:nan", "[0.001, 1000]"},
        std::pair{"babble", "'babble' needs its arguments: babble@T[+D]"},
        std::pair{"esc-silence", "needs its arguments: esc-silence:INDEX@T"},
        std::pair{"torque-step", "needs its arguments: torque-step:NM@T"},
        std::pair{"imu-nan:3", "'imu-nan' takes the form imu-nan@T"}}) {
    try {
      parse_fault(bad);
      ADD_FAILURE() << bad;
    } catch (const std::invalid_argument& e) {
      const std::string what = e.what();
      EXPECT_NE(what.find(fragment), std::string::npos) << what;
      EXPECT_EQ(what.find("0.000000"), std::string::npos) << what;
    }
  }
  EXPECT_DOUBLE_EQ(parse_fault("torque-step:-20@1").value, -20.0);
  EXPECT_DOUBLE_EQ(parse_fault("inertia:0.001").value, 0.001);
  EXPECT_DOUBLE_EQ(parse_fault("gyro-noise:1000").value, 1000.0);
}

TEST(FaultSpec, BusFaultsAreTheOnesOnTheNodes) {
  for (const char* spec :
       {"imu-silence@1", "imu-stuck@1", "imu-nan@1", "esc-silence:0@1", "drop:0.1", "bad-crc:0.1",
        "bad-dlc:0.1", "foreign-flood:77@1", "babble@1"}) {
    const auto f = parse_fault(spec);
    EXPECT_TRUE(is_bus_fault(f.kind)) << spec;
    const std::string name(
        std::string_view(spec).substr(0, std::string_view(spec).find_first_of(":@")));
    EXPECT_NE(std::string(bus_fault_names()).find(name), std::string::npos) << name;
  }
  for (const char* spec :
       {"torque-step:1@1", "torque-pulse:1@1+1", "imbalance:1", "gyro-noise:2", "inertia:2"})
    EXPECT_FALSE(is_bus_fault(parse_fault(spec).kind)) << spec;
}

TEST(FaultSpec, AppliesToTheRig) {
  RigParams rig;
  const auto plant = apply_faults({parse_fault("torque-pulse:1@2+0.5"), parse_fault("inertia:2"),
                                   parse_fault("imbalance:0.1"), parse_fault("gyro-noise:3")},
                                  rig);
  EXPECT_DOUBLE_EQ(rig.inertia, 0.08);
  EXPECT_DOUBLE_EQ(rig.imbalance_nm, 0.1);
  EXPECT_DOUBLE_EQ(plant.gyro_noise_factor, 3.0);
  ASSERT_EQ(rig.disturbances.size(), 1u);
  EXPECT_DOUBLE_EQ(rig.disturbances[0].at(1.9), 0.0);
  EXPECT_DOUBLE_EQ(rig.disturbances[0].at(2.1), 1.0);
  EXPECT_DOUBLE_EQ(rig.disturbances[0].at(2.6), 0.0);
}

}  // namespace
}  // namespace axisbench::emulator
