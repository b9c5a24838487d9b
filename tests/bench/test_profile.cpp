#include <cmath>
#include <numbers>

#include <gtest/gtest.h>

#include "axisbench/session/profile.hpp"

namespace axisbench::bench {
namespace {

TEST(Profile, EachKindGivesItsValues) {
  EXPECT_DOUBLE_EQ(Profile::parse("hold:value=0.05", 10).at(3.0), 0.05);
  EXPECT_DOUBLE_EQ(Profile::parse("hold", 10).at(3.0), 0.0);
  const auto step = Profile::parse("step:amp=0.1,at=2", 10);
  EXPECT_DOUBLE_EQ(step.at(1.99), 0.0);
  EXPECT_DOUBLE_EQ(step.at(2.0), 0.1);
  const auto square = Profile::parse("square:low=0,high=0.1,period=4", 10);
  EXPECT_DOUBLE_EQ(square.at(1.0), 0.0);
  EXPECT_DOUBLE_EQ(square.at(2.5), 0.1);
  EXPECT_DOUBLE_EQ(square.at(4.5), 0.0);
  EXPECT_DOUBLE_EQ(square.peak_abs(), 0.1);
  EXPECT_NEAR(Profile::parse("sine:amp=0.2,freq=0.5", 10).at(0.5), 0.2, 1e-12);
  const auto chirp = Profile::parse("chirp:amp=0.1,f0=0.1,f1=2", 20);
  // Instantaneous frequency at t is f0 + (f1 - f0) t / D; phase at D is (f0 + f1) / 2 * D.
  EXPECT_NEAR(chirp.at(20.0), 0.1 * std::sin(2.0 * std::numbers::pi * 1.05 * 20.0), 1e-12);
}

// A baseline's reference is the target: the level its loop closes on and each step of the
// square count whole against the tracking-error limit, so its default stays within half of it.
TEST(Profile, TheDefaultOfABaselineStepsWithinHalfTheTrackingErrorLimit) {
  EXPECT_EQ(default_profile_spec(control::ControllerKind::kAdrcEmc, 0.1),
            "square:low=0,high=0.1,period=4");
  EXPECT_EQ(default_profile_spec(control::ControllerKind::kCascadePid, 0.1),
            "square:low=0,high=0.05,period=4");
  EXPECT_EQ(default_profile_spec(control::ControllerKind::kLinearAdrc, 0.1),
            "square:low=0,high=0.05,period=4");
  EXPECT_EQ(default_profile_spec(control::ControllerKind::kCascadePid, 0.06),
            "square:low=0,high=0.03,period=4");
  EXPECT_EQ(default_profile_spec(control::ControllerKind::kCascadePid, 0.5),
            "square:low=0,high=0.1,period=4");
  EXPECT_DOUBLE_EQ(
      Profile::parse(default_profile_spec(control::ControllerKind::kCascadePid, 0.1), 10)
          .peak_abs(),
      0.05);
}

TEST(Profile, MalformedSpecsAreRefusedWithTheAcceptedForms) {
  for (const char* bad :
       {"square:low=0,high=0.1", "step:amp=x,at=1", "ramp:rate=1", "sine:amp=0.1,freq=1,phase=2",
        "square:low=0,high=1,period=0", "step:amp0.1"}) {
    try {
      Profile::parse(bad, 10);
      FAIL() << bad;
    } catch (const std::invalid_argument& e) {
      const std::string what = e.what();
      EXPECT_NE(what.find(bad), std::string::npos) << what;
      EXPECT_NE(what.find("square:low=L,high=H,period=P"), std::string::npos) << what;
    }
  }
}

// Parameters bounded (no 1e308, no negative time, no 1e9 Hz), each key once.
TEST(Profile, ParametersAreBoundedAndGivenOnce) {
  for (const auto& [bad, fragment] :
       {std::pair{"square:low=0,high=1e308,period=4",
                  "high=1e+308 is out of range [-3.1, 3.1] rad"},
        std::pair{"hold:value=-3.2", "value=-3.2 is out of range"},
        std::pair{"step:amp=0.1,at=-1", "at=-1 is out of range [0, 1e+07] s"},
        std::pair{"sine:amp=0.1,freq=1e9", "freq=1e+09 is out of range [0, 500] Hz"},
        std::pair{"chirp:amp=0.1,f0=0,f1=600", "f1=600 is out of range"},
        std::pair{"square:low=0,low=0.1,high=0.1,period=4", "'low=' is given twice"}}) {
    try {
      Profile::parse(bad, 10);
      ADD_FAILURE() << bad;
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(fragment), std::string::npos) << e.what();
    }
  }
  EXPECT_DOUBLE_EQ(Profile::parse("sine:amp=0.1,freq=3", 10).max_frequency_hz(), 3.0);
  EXPECT_DOUBLE_EQ(Profile::parse("square:low=0,high=0.1,period=4", 10).max_frequency_hz(), 0.25);
  EXPECT_DOUBLE_EQ(Profile::parse("chirp:amp=0.1,f0=0.1,f1=2", 10).max_frequency_hz(), 2.0);
  EXPECT_DOUBLE_EQ(Profile::parse("step:amp=0.1,at=1", 10).max_frequency_hz(), 0.0);
}

}  // namespace
}  // namespace axisbench::bench
