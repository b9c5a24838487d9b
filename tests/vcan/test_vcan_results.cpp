// Checks of the CAN session tests (scripts/vcan-session-tests.sh), run on the host on the
// folder their results came back to ($AXISBENCH_VCAN_RESULTS):
//  - armed: `axisbench run --arm` against plant-emulator over vcan0 for a 20 s square wave
//    completes; the reference is tracked within bound (the true angle from plant-emulator's
//    truth log, lined up on the shared monotonic clock); the recorded can.log decodes with
//    zero rejected frames (frames of a transfer already under way when the log began are
//    truncation, counted apart);
//  - dryrun: without --arm no non-zero RawCommand ever appears in can.log.

#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>

#include "../bench/session_test_support.hpp"
#include "axisbench/bench/cli.hpp"
#include "axisbench/dronecan/describe.hpp"

namespace axisbench::bench {
namespace {

std::filesystem::path results() {
  const char* dir = std::getenv("AXISBENCH_VCAN_RESULTS");
  return dir != nullptr ? dir : "/tmp/vcan-results";
}

int exit_status(const std::string& name) {
  std::ifstream in(results() / (name + ".status"));
  int status = -1;
  in >> status;
  return status;
}

dronecan::LogDecodeResult decode(const std::filesystem::path& log) {
  std::ifstream in(log);
  return dronecan::decode_log(in, log.string());
}

TEST(VcanSession, ArmedSquareWaveTracksAndItsCanLogDecodesCleanly) {
  ASSERT_EQ(exit_status("armed"), kExitOk);
  const auto dir = results() / "armed";
  const auto j = testing::read_json(dir / "session.json");
  EXPECT_EQ(j["outcome"], "completed") << j["abort_reason"];
  const auto decoded = decode(dir / "can.log");
  EXPECT_EQ(decoded.counters.rejected(), 0u) << dronecan::summary_text(decoded);
  EXPECT_EQ(decoded.decode_errors, 0u);
  EXPECT_EQ(decoded.log_errors.size(), 0u);
  EXPECT_GT(decoded.transfers.size(), 2000u);

  const auto csv = testing::read_csv(dir / "session.csv");
  const auto truth = testing::read_csv(results() / "armed-truth.csv", true);
  // Both processes stamp on the machine's CLOCK_MONOTONIC: the session's clock at t = 0 is in
  // session.json, every truth row carries its own monotonic time. The truth (200 Hz) is
  // interpolated to each control step.
  const auto clock_start_us = j["timing"]["clock_start_us"].get<std::uint64_t>();
  ASSERT_GT(clock_start_us, 0u);
  double max_error = 0, max_ref = 0, max_drift = 0;
  std::size_t t = 0, compared = 0;
  for (std::size_t r = 0; r < csv.rows.size(); ++r) {
    if (csv.text(r, "state") != "closed_loop") continue;
    const double at_us = static_cast<double>(clock_start_us) + csv.number(r, "t_s") * 1e6;
    while (t + 2 < truth.rows.size() && truth.number(t + 1, "monotonic_us") <= at_us) ++t;
    const double t0 = truth.number(t, "monotonic_us"), t1 = truth.number(t + 1, "monotonic_us");
    ASSERT_LE(t0, at_us) << "the truth log starts after the session";
    ASSERT_GE(t1, at_us) << "the truth log ends before the session";
    const double a0 = truth.number(t, "true_angle_rad"), a1 = truth.number(t + 1, "true_angle_rad");
    const double true_angle = a0 + (a1 - a0) * (at_us - t0) / (t1 - t0);
    const double ref = csv.number(r, "ref_angle_rad");
    max_error = std::max(max_error, std::abs(ref - true_angle));
    max_drift = std::max(max_drift, std::abs(csv.number(r, "est_angle_rad") - true_angle));
    max_ref = std::max(max_ref, ref);
    ++compared;
  }
  EXPECT_GT(compared, 700u);
  EXPECT_NEAR(max_ref, 0.1, 0.002);
  // ref - true = err_est + (est - true). err_est is bounded as in simulate (0.012 rad); est - true
  // is the gyro integral's drift (bias estimate, noise). Under plain emulation (the qemu VM
  // stage, AXISBENCH_VCAN_IN_VM=1, --rt) guest stalls delay the loop and bunch the IMU's
  // samples; a 20 s run measured err_est max 0.0058, |est - true| 0.0044 and ref - true
  // 0.0064 rad (worst lateness 6.7 ms). Before the IMU link counted bunched samples in full,
  // bunching alone cost up to 0.015 rad. The VM keeps a margin for a loaded host.
  const bool in_vm = std::getenv("AXISBENCH_VCAN_IN_VM") != nullptr;
  EXPECT_LE(max_error, in_vm ? 0.02 : 0.015) << "max lateness " << j["timing"]["lateness_us"]["max"]
                                             << " us, max |est - true| " << max_drift;
  EXPECT_LE(j["metrics"]["err_est_max_rad"].get<double>(), in_vm ? 0.02 : 0.012);
}

TEST(VcanSession, WithoutArmNoNonZeroRawCommandEverAppears) {
  ASSERT_EQ(exit_status("dryrun"), kExitOk);
  const auto decoded = decode(results() / "dryrun" / "can.log");
  std::size_t commands = 0;
  for (const auto& transfer : decoded.transfers) {
    if (transfer.data_type_id != dronecan::RawCommand::kType.id) continue;
    dronecan::RawCommand cmd;
    ASSERT_EQ(dronecan::decode(transfer.payload, cmd), dronecan::DecodeStatus::kOk);
    for (auto v : cmd.commands()) ASSERT_EQ(v, 0) << "line " << transfer.line;
    ++commands;
  }
  EXPECT_GT(commands, 100u);
  const auto j = testing::read_json(results() / "dryrun" / "session.json");
  EXPECT_FALSE(j["armed"].get<bool>());
}

}  // namespace
}  // namespace axisbench::bench
