// Checks of the CAN session tests (scripts/vcan-session-tests.sh), run on the host on the
// folder their results came back to ($AXISBENCH_VCAN_RESULTS):
//  - armed: `axisbench run --arm` against plant-emulator over vcan0 for a 20 s square wave
//    completes; the reference is tracked within bound (the true angle from plant-emulator's
//    truth log, aligned on the release of the rig's lock); the recorded can.log decodes with
//    zero rejected transfers;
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
  // Align the two clocks on the engagement: the bench's first closed-loop row and the
  // emulator's release of the lock (the motors reached the base thrust) are the same instant
  // within a control step.
  double bench_engage = -1, rig_release = -1;
  for (std::size_t r = 0; r < csv.rows.size() && bench_engage < 0; ++r) {
    if (csv.text(r, "state") == "closed_loop") bench_engage = csv.number(r, "t_s");
  }
  for (std::size_t r = 0; r < truth.rows.size() && rig_release < 0; ++r) {
    if (truth.number(r, "held") == 0) rig_release = truth.number(r, "t_s");
  }
  ASSERT_GE(bench_engage, 0);
  ASSERT_GE(rig_release, 0);
  const double offset = rig_release - bench_engage;
  double max_error = 0, max_ref = 0;
  std::size_t t = 0, compared = 0;
  for (std::size_t r = 0; r < csv.rows.size(); ++r) {
    if (csv.text(r, "state") != "closed_loop") continue;
    const double at = csv.number(r, "t_s") + offset;
    while (t + 1 < truth.rows.size() && truth.number(t + 1, "t_s") <= at) ++t;
    const double ref = csv.number(r, "ref_angle_rad");
    max_error = std::max(max_error, std::abs(ref - truth.number(t, "true_angle_rad")));
    max_ref = std::max(max_ref, ref);
    ++compared;
  }
  EXPECT_GT(compared, 700u);
  EXPECT_NEAR(max_ref, 0.1, 0.002);
  // The simulate bound (0.012 rad) plus what a 5 ms truth sample and the alignment can add at
  // the reference's peak rate (0.5 rad/s x 6 ms). Under plain emulation (the qemu VM stage,
  // AXISBENCH_VCAN_IN_VM=1) a guest stall of ~10 ms stretches a control step by half while the
  // reference moves at its fastest. With --rt (as the stage runs) the VM's worst lateness was
  // 2.4 ms and err_est max 0.007 rad; without it, stalls cost 0.014-0.027 rad. The VM stage
  // keeps a margin for a loaded host: 0.02 rad.
  const bool in_vm = std::getenv("AXISBENCH_VCAN_IN_VM") != nullptr;
  EXPECT_LE(max_error, in_vm ? 0.02 : 0.015) << "max lateness " << j["timing"]["lateness_us"]["max"];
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
