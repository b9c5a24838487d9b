// The IMU link: per-step angle increments from the gyro integral whatever the arrival times,
// extrapolation over gaps whose guess late samples replace, lost samples, accelerometer tilt
// with the axis mapping.

#include <cmath>

#include <gtest/gtest.h>

#include "axisbench/devices/imu_link.hpp"

namespace axisbench::devices {
namespace {

ImuSample sample_at(std::uint64_t t_us, double rate, double interval_s, const ImuAxisMapping& map) {
  ImuSample s;
  s.t_us = t_us;
  s.rate_rad_s = map.body_vector(rate);
  s.rate_integral_rad = map.body_vector(rate * interval_s);
  s.integration_interval_s = interval_s;
  s.accel_mps2 = {0.0, 0.0, -9.81};
  return s;
}

TEST(ImuLink, SumsIntegralsPerStepAndRemovesBias) {
  const ImuAxisMapping map{0, 1};
  ImuLink link(map, 0.005);
  link.reset(0);
  for (int k = 1; k <= 4; ++k) link.push(sample_at(5000u * k, 0.5, 0.005, map));
  const auto m = link.take_step(20000, 0.02, 0.1);
  EXPECT_NEAR(m.angle_increment_rad, (0.5 - 0.1) * 0.02, 1e-15);
  EXPECT_NEAR(m.rate_rad_s, 0.4, 1e-12);
  EXPECT_EQ(m.samples, 4);
  EXPECT_FALSE(m.extrapolated);
  EXPECT_NEAR(m.covered_s, 0.02, 1e-12);
}

TEST(ImuLink, BridgesASilenceAndLateSamplesReplaceTheGuess) {
  const ImuAxisMapping map{1, -1};
  ImuLink link(map, 0.005);
  link.reset(0);
  link.push(sample_at(5000, 1.0, 0.005, map));
  auto m = link.take_step(5000, 0.005, 0.0);
  EXPECT_NEAR(m.angle_increment_rad, 0.005, 1e-15);
  // No samples for 15 ms: extrapolated with the latest rate.
  m = link.take_step(20000, 0.015, 0.0);
  EXPECT_TRUE(m.extrapolated);
  EXPECT_NEAR(m.angle_increment_rad, 0.015, 1e-12);
  // The three samples of 5-20 ms were late (rate 2, 3, 4), then one on time: each integral
  // counts once; the guess for their stretch is taken back.
  link.push(sample_at(22000, 2.0, 0.005, map));
  link.push(sample_at(22100, 3.0, 0.005, map));
  link.push(sample_at(22200, 4.0, 0.005, map));
  link.push(sample_at(25000, 5.0, 0.005, map));
  m = link.take_step(25000, 0.005, 0.0);
  EXPECT_FALSE(m.extrapolated);
  EXPECT_NEAR(m.angle_increment_rad, (2.0 + 3.0 + 4.0 + 5.0) * 0.005 - 0.015, 1e-12);
  EXPECT_NEAR(m.covered_s, 0.005, 1e-12);  // 15 ms of the 20 were accounted before
  EXPECT_EQ(link.counters().extrapolated_steps, 1u);
  EXPECT_EQ(link.counters().late_samples, 3u);
}

TEST(ImuLink, BunchedArrivalsLoseNothing) {
  // A sender (or bus) that stalls delivers samples in bursts; the sum over the steps is the
  // sum of the integrals whatever the receive times, bias removed over the sensor's time.
  const ImuAxisMapping map{0, 1};
  ImuLink link(map, 0.005);
  link.reset(0);
  const double bias = 0.01;
  double truth = 0.0, measured = 0.0;
  std::uint64_t now = 0;
  int k = 0;
  for (int step = 0; step < 50; ++step) {
    now += 20000;
    // Steps 10 and 11: nothing arrives; step 12 brings them all (12 samples at once). The
    // receive times are all just before the step.
    const bool stalled = step == 10 || step == 11;
    std::uint64_t arrival = now - 500;
    while (!stalled && 5000u * static_cast<std::uint64_t>(k + 1) <= now) {
      ++k;
      const double rate = std::sin(0.05 * k);
      truth += rate * 0.005;
      link.push(sample_at(arrival += 10, rate + bias, 0.005, map));
    }
    measured += link.take_step(now, 0.02, bias).angle_increment_rad;
  }
  EXPECT_NEAR(measured, truth, 1e-12);
  EXPECT_EQ(link.counters().extrapolated_steps, 2u);
  EXPECT_EQ(link.counters().late_samples, 9u);  // 40.46 ms bridged: from the last arrival on
}

TEST(ImuLink, SamplesQueuedBeforeTheResetCountNothing) {
  // A bus socket opened before the session started holds a second of samples; they arrive at
  // the first poll with receive times before the session's start.
  const ImuAxisMapping map{0, 1};
  ImuLink link(map, 0.005);
  link.reset(1'000'000);
  for (int k = 1; k <= 200; ++k) link.push(sample_at(5000u * k, 1.0, 0.005, map));
  link.push(sample_at(1'002'000, 1.0, 0.005, map));  // 2 ms of it after the reset
  link.push(sample_at(1'007'000, 1.0, 0.005, map));
  const auto m = link.take_step(1'007'000, 0.007, 0.0);
  EXPECT_NEAR(m.angle_increment_rad, 0.007, 1e-12);
  EXPECT_NEAR(m.covered_s, 0.007, 1e-12);
}

TEST(ImuLink, LostSamplesKeepTheirGuessAndAreNotCountedTwice) {
  const ImuAxisMapping map{0, 1};
  ImuLink link(map, 0.005);
  link.reset(0);
  link.push(sample_at(5000, 1.0, 0.005, map));
  // 10 000 (rate 1.5) was lost; 15 000 (rate 2) says so: the lost stretch is taken as the mean
  // of the rates on either side.
  ImuSample s = sample_at(15000, 2.0, 0.005, map);
  s.lost_before = 1;
  link.push(s);
  auto m = link.take_step(15000, 0.015, 0.0);
  EXPECT_NEAR(m.angle_increment_rad, 0.005 + 1.5 * 0.005 + 0.01, 1e-12);
  EXPECT_NEAR(m.covered_s, 0.015, 1e-12);
  // Lost after a bridge: the bridge's guess for that stretch stands.
  m = link.take_step(30000, 0.015, 0.0);  // bridges 15 ms at rate 2
  EXPECT_NEAR(m.angle_increment_rad, 0.03, 1e-12);
  s = sample_at(30500, 4.0, 0.005, map);
  s.lost_before = 2;  // 20 000 and 25 000 lost; this one covers 25-30 ms, late
  link.push(s);
  m = link.take_step(35000, 0.005, 0.0);
  EXPECT_NEAR(m.angle_increment_rad, 4.0 * 0.005 - 2.0 * 0.005, 1e-12);
  EXPECT_EQ(link.counters().lost_samples, 3u);
}

TEST(ImuLink, ASilenceBeyondTheLatencyLimitIsWrittenOff) {
  const ImuAxisMapping map{0, 1};
  ImuLink link(map, 0.005, 1.5, 4.0);  // late samples accepted up to 20 ms
  link.reset(0);
  link.push(sample_at(5000, 1.0, 0.005, map));
  link.take_step(5000, 0.005, 0.0);
  auto m = link.take_step(105000, 0.1, 0.0);  // 100 ms silent: guessed at rate 1
  EXPECT_NEAR(m.angle_increment_rad, 0.1, 1e-12);
  EXPECT_NEAR(link.counters().written_off_s, 0.08, 1e-9);
  // The sensor resumes: only the last 20 ms of guess can be replaced.
  for (int k = 1; k <= 6; ++k) link.push(sample_at(105000 + 100u * k, 3.0, 0.005, map));
  m = link.take_step(106000, 0.001, 0.0);
  EXPECT_NEAR(m.angle_increment_rad, 6 * 3.0 * 0.005 - 0.02, 1e-12);
}

TEST(ImuLink, DropsAndCountsNonFiniteAndOutOfOrderSamples) {
  const ImuAxisMapping map{0, 1};
  ImuLink link(map, 0.005);
  link.reset(0);
  link.push(sample_at(5000, 1.0, 0.005, map));
  link.push(sample_at(4000, 1.0, 0.005, map));
  auto bad = sample_at(10000, 1.0, 0.005, map);
  bad.rate_integral_rad[0] = std::nan("");
  link.push(bad);
  EXPECT_EQ(link.counters().samples, 1u);
  EXPECT_EQ(link.counters().out_of_order, 1u);
  EXPECT_EQ(link.counters().non_finite, 1u);
}

// A sender that stamps its samples: its clock is `clock_offset_us` behind the bench's.
ImuSample stamped(std::uint64_t sensor_us, std::uint64_t receive_us, double rate,
                  const ImuAxisMapping& map) {
  ImuSample s = sample_at(receive_us, rate, 0.005, map);
  s.sensor_us = sensor_us;
  return s;
}

TEST(ImuLink, StampedSamplesAreTimedByTheSenderClockAndTheirJitterCounted) {
  const ImuAxisMapping map{0, 1};
  ImuLink link(map, 0.005);
  link.reset(0);
  const std::uint64_t behind = 7'000'000;  // the sender booted 7 s after the bench
  // 200 us on the bus, except samples 5-7 which wait 3 ms behind a burst.
  for (std::uint64_t k = 1; k <= 10; ++k) {
    const std::uint64_t sent = behind + 5000 * k;
    const std::uint64_t delay = k >= 5 && k <= 7 ? 3200 : 200;
    link.push(stamped(sent - behind, sent + delay, 1.0, map));
    if (k == 7) {
      // Timed at its sending plus the least delay (and the offset's few us of creep), not at
      // its late arrival.
      EXPECT_NEAR(static_cast<double>(link.last_sample_us()), static_cast<double>(sent + 200), 5.0);
      const auto m = link.take_step(sent + delay, 0.035, 0.0);
      EXPECT_NEAR(m.age_s, 0.003, 5e-6);
    }
  }
  EXPECT_EQ(link.counters().timestamped_samples, 10u);
  EXPECT_NEAR(link.counters().timestamp_jitter_max_s, 0.003, 5e-6);
  EXPECT_NEAR(link.counters().timestamp_jitter_sum_s, 0.009, 15e-6);
  EXPECT_EQ(link.counters().clock_resyncs, 0u);
}

TEST(ImuLink, UnstampedSamplesAreTimedOnReceipt) {
  // AP_Periph leaves RawIMU.timestamp 0: the receive time is all there is.
  const ImuAxisMapping map{0, 1};
  ImuLink link(map, 0.005);
  link.reset(0);
  link.push(stamped(0, 5200, 1.0, map));
  link.push(stamped(0, 13200, 1.0, map));
  EXPECT_EQ(link.last_sample_us(), 13200u);
  EXPECT_EQ(link.counters().timestamped_samples, 0u);
  EXPECT_EQ(link.counters().timestamp_jitter_max_s, 0.0);
  const auto m = link.take_step(13200, 0.0132, 0.0);
  EXPECT_EQ(m.age_s, 0.0);
  EXPECT_NEAR(m.angle_increment_rad, 0.010, 1e-12);
}

TEST(ImuLink, StampedSamplesQueuedBeforeTheResetCountNothingWhateverTheirArrival) {
  // A socket read late hands over, after the session's start, samples the sender stamped
  // before it: by receive time they would count; by their stamps they belong to nobody's step.
  const ImuAxisMapping map{0, 1};
  ImuLink link(map, 0.005);
  link.reset(0);
  for (std::uint64_t k = 1; k <= 4; ++k) link.push(stamped(5000 * k, 5000 * k + 100, 1.0, map));
  link.reset(50'000);
  for (std::uint64_t k = 5; k <= 9; ++k) link.push(stamped(5000 * k, 52'000 + k, 1.0, map));
  link.push(stamped(50'000, 52'010, 1.0, map));  // sent at 50 100 on the bench clock: 100 us
  link.push(stamped(55'000, 55'100, 1.0, map));  // counted
  const auto m = link.take_step(55'100, 0.0051, 0.0);
  // Within the offset's creep over the six late samples (1 us each).
  EXPECT_NEAR(m.angle_increment_rad, 0.0051, 1e-5);
  EXPECT_NEAR(m.covered_s, 0.0051, 1e-5);
}

TEST(ImuLink, FollowsASlowSenderClockAndResyncsWhenItRestarts) {
  const ImuAxisMapping map{0, 1};
  ImuLink link(map, 0.005);
  link.reset(0);
  // The sender's clock runs 100 ppm slow: over 100 s the receive delay grows by 10 ms, which
  // the offset's creep follows instead of counting it as jitter.
  std::uint64_t receive = 0;
  for (std::uint64_t k = 1; k <= 20'000; ++k) {
    receive = 5000 * k + 300;
    link.push(stamped(
        static_cast<std::uint64_t>(std::llround(5000.0 * static_cast<double>(k) * (1.0 - 1e-4))),
        receive, 1.0, map));
  }
  EXPECT_LT(link.counters().timestamp_jitter_max_s, 1e-6);
  EXPECT_EQ(link.counters().clock_resyncs, 0u);
  // It restarts: its stamps begin again near 0; the offset is taken afresh.
  link.push(stamped(5000, receive + 5000, 1.0, map));
  link.push(stamped(10000, receive + 10000, 1.0, map));
  EXPECT_EQ(link.counters().clock_resyncs, 1u);
  EXPECT_EQ(link.last_sample_us(), receive + 10000);
  EXPECT_EQ(link.counters().out_of_order, 0u);
}

TEST(ImuAxisMapping, TiltFromGravityForEachAxisAndSign) {
  const double g = 9.81, a = 0.2;
  EXPECT_NEAR(ImuAxisMapping::parse("x").tilt_rad({0, -g * std::sin(a), -g * std::cos(a)}), a,
              1e-12);
  EXPECT_NEAR(ImuAxisMapping::parse("-x").tilt_rad({0, -g * std::sin(a), -g * std::cos(a)}), -a,
              1e-12);
  EXPECT_NEAR(ImuAxisMapping::parse("y").tilt_rad({g * std::sin(a), 0, -g * std::cos(a)}), a,
              1e-12);
  EXPECT_NEAR(ImuAxisMapping::parse("-y").about_axis({0, 3.0, 0}), -3.0, 0);
  EXPECT_THROW(ImuAxisMapping::parse("z"), std::invalid_argument);
}

}  // namespace
}  // namespace axisbench::devices
