// The mixer: torque to per-motor thrust around the base, through the thrust curve, clamped and
// quantized; the applied torque it reports is the one the quantized commands give.

#include <cmath>

#include <gtest/gtest.h>

#include "axisbench/devices/mixer.hpp"

namespace axisbench::devices {
namespace {

TEST(ThrustCurve, InverseRoundTrips) {
  for (double a : {0.0, 0.5, 0.8, 1.0}) {
    ThrustCurve curve{10.0, a};
    for (double c = 0.0; c <= 1.0; c += 0.05) {
      EXPECT_NEAR(curve.throttle(curve.thrust_n(c)), c, 1e-12) << "a=" << a;
    }
    EXPECT_DOUBLE_EQ(curve.throttle(20.0), 1.0);  // clamped
    EXPECT_DOUBLE_EQ(curve.throttle(-1.0), 0.0);
  }
}

TEST(Mixer, ZeroTorqueGivesEqualThrustsAtTheBase) {
  Mixer mixer(MixerParams{});
  const auto out = mixer.mix(0.0);
  EXPECT_EQ(out.raw[0], out.raw[1]);
  EXPECT_NEAR(out.thrust_n[0], 4.0, 10.0 / 4095 * 2);
  EXPECT_DOUBLE_EQ(out.applied_torque_nm, 0.0);
  EXPECT_FALSE(out.clipped);
}

TEST(Mixer, AppliedTorqueMatchesTheRequestToTheQuantizationStep) {
  for (auto geometry : {MixerGeometry::kPlusPair, MixerGeometry::kXQuad}) {
    MixerParams params;
    params.geometry = geometry;
    Mixer mixer(params);
    // One command level moves a motor's thrust by at most F_max * (dF/dc at c = 1) / levels.
    const double level_thrust = 10.0 * (2.0 * 0.8 + 0.2) / 4095.0;
    const double bound = mixer.motor_count() * 0.25 * level_thrust;
    for (double torque = -1.5; torque <= 1.5; torque += 0.01) {
      const auto out = mixer.mix(torque);
      EXPECT_NEAR(out.applied_torque_nm, torque, bound) << geometry_name(geometry);
      EXPECT_FALSE(out.clipped);
    }
  }
}

TEST(Mixer, ResolutionFollowsTheCommandBits) {
  MixerParams params;
  params.command_bits = 6;  // 63 levels: coarse on purpose
  Mixer mixer(params);
  const auto out = mixer.mix(0.123);
  for (int k = 0; k < 2; ++k) {
    const double level = out.raw[static_cast<std::size_t>(k)] * 63.0 / kRawCommandMax;
    EXPECT_NEAR(level, std::round(level), 0.5 * 63.0 / kRawCommandMax + 1e-9);
    // The ESC side agrees on the throttle.
    EXPECT_NEAR(mixer.throttle_of_raw(out.raw[static_cast<std::size_t>(k)]),
                std::round(level) / 63.0, 1e-12);
  }
}

TEST(Mixer, ClampsAtZeroAndMaxThrustAndSaysSo) {
  Mixer mixer(MixerParams{});
  const auto out = mixer.mix(5.0);  // wants 14 N and -6 N
  EXPECT_TRUE(out.clipped);
  EXPECT_EQ(out.raw[0], kRawCommandMax);  // the top level
  EXPECT_EQ(out.raw[1], 0);
  EXPECT_NEAR(out.applied_torque_nm, 0.25 * 10.0, 1e-9);
}

TEST(Mixer, XQuadUsesFourMotorsWithDiagonalArms) {
  MixerParams params;
  params.geometry = MixerGeometry::kXQuad;
  Mixer mixer(params);
  EXPECT_EQ(mixer.motor_count(), 4);
  EXPECT_NEAR(mixer.moment_arm_m(0), 0.25 / std::sqrt(2.0), 1e-12);
  EXPECT_NEAR(mixer.moment_arm_m(3), -0.25 / std::sqrt(2.0), 1e-12);
}

TEST(Mixer, NonFiniteTorqueMixesAsZeroAndSpoolFractionScalesTheBase) {
  Mixer mixer(MixerParams{});
  EXPECT_EQ(mixer.mix(std::nan("")).raw, mixer.mix(0.0).raw);
  const auto half = mixer.mix(0.0, 0.5);
  EXPECT_NEAR(half.thrust_n[0], 2.0, 0.01);
  EXPECT_EQ(mixer.zero().raw, (std::array<std::int16_t, 4>{}));
}

// The spool-down's torque limit: up to the authority at a base fraction no motor is clipped,
// beyond it one is. Default rig: base 4 N of 10 N, so below f = 1.25 the headroom is 4 f N, on
// each motor's arm (plus: 2 x 0.25 m; x: 4 x 0.25 / sqrt(2) m).
TEST(Mixer, TorqueAuthorityIsWhatTheMotorsGiveAroundTheFallingBase) {
  for (auto geometry : {MixerGeometry::kPlusPair, MixerGeometry::kXQuad}) {
    MixerParams params;
    params.geometry = geometry;
    Mixer mixer(params);
    const double arms = geometry == MixerGeometry::kPlusPair ? 0.5 : std::sqrt(2.0) * 0.5;
    EXPECT_DOUBLE_EQ(mixer.torque_authority_nm(0.0), 0.0);
    for (double f : {1.0, 0.5, 0.1, 0.02}) {
      const double authority = mixer.torque_authority_nm(f);
      EXPECT_NEAR(authority, 4.0 * f * arms, 1e-12);
      for (double sign : {1.0, -1.0}) {
        EXPECT_FALSE(mixer.mix(sign * authority * (1.0 - 1e-9), f).clipped) << f;
        EXPECT_TRUE(mixer.mix(sign * authority * 1.01, f).clipped) << f;
      }
    }
  }
  MixerParams high;  // the base near the top: the headroom to max thrust is the smaller
  high.base_thrust_n = 9.0;
  EXPECT_NEAR(Mixer(high).torque_authority_nm(1.0), 1.0 * 0.5, 1e-12);
}

TEST(Mixer, BadParametersAreRefused) {
  MixerParams params;
  params.base_thrust_n = 11.0;
  EXPECT_THROW(Mixer{params}, std::invalid_argument);
  params = MixerParams{};
  params.command_bits = 20;
  EXPECT_THROW(Mixer{params}, std::invalid_argument);
  EXPECT_THROW(parse_geometry("h"), std::invalid_argument);
}

}  // namespace
}  // namespace axisbench::devices
