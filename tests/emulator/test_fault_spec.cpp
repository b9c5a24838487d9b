#include <gtest/gtest.h>

#include "axisbench/emulator/fault_spec.hpp"

namespace axisbench::emulator {
namespace {

TEST(FaultSpec, ParsesEveryForm) {
  auto f = parse_fault("torque-step:0.2@6");
  EXPECT_EQ(f.kind, FaultSpec::Kind::torque_step);
  EXPECT_DOUBLE_EQ(f.value, 0.2);
  EXPECT_DOUBLE_EQ(f.at_s, 6.0);
  f = parse_fault("torque-pulse:-0.5@3.5+0.25");
  EXPECT_EQ(f.kind, FaultSpec::Kind::torque_pulse);
  EXPECT_DOUBLE_EQ(f.value, -0.5);
  EXPECT_DOUBLE_EQ(f.at_s, 3.5);
  EXPECT_DOUBLE_EQ(f.duration_s, 0.25);
  EXPECT_EQ(parse_fault("imbalance:0.1").kind, FaultSpec::Kind::imbalance);
  EXPECT_DOUBLE_EQ(parse_fault("gyro-noise:3").value, 3.0);
  EXPECT_EQ(parse_fault("inertia:0.5").kind, FaultSpec::Kind::inertia);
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
