// Bus faults beyond the monitors' own, in-process bus on the virtual clock: a flood
// from a foreign node ID (counted, ignored, session unaffected), frames with a wrong DLC
// (counted), a babbling node at full bus load (the bench aborts, the motors stop), and the new
// fault specs. The in-process bus has no error states, hence no bus-off: that case is covered on
// SocketCAN (tests/vcan/test_socketcan.cpp, error frames injected on vcan).

#include <gtest/gtest.h>

#include "axisbench/cli/cli.hpp"
#include "axisbench/emulator/fault_spec.hpp"
#include "fault_test_support.hpp"

namespace axisbench::bench {
namespace {

using testing::run_virtual;

TEST(FaultSpecs, TheBusFloodFaultsParse) {
  using emulator::FaultSpec;
  using emulator::parse_fault;
  auto f = parse_fault("foreign-flood:77@5");
  EXPECT_EQ(f.kind, FaultSpec::Kind::kForeignFlood);
  EXPECT_EQ(f.value, 77.0);
  EXPECT_EQ(f.at_s, 5.0);
  f = parse_fault("bad-dlc:0.25");
  EXPECT_EQ(f.kind, FaultSpec::Kind::kBadDlc);
  EXPECT_EQ(f.value, 0.25);
  f = parse_fault("babble@6");
  EXPECT_EQ(f.kind, FaultSpec::Kind::kBabble);
  EXPECT_EQ(f.at_s, 6.0);
  EXPECT_LT(f.duration_s, 0.0);
  f = parse_fault("babble@6+0.5");
  EXPECT_EQ(f.duration_s, 0.5);
  for (const char* bad : {"foreign-flood:0@5", "foreign-flood:128@5", "foreign-flood:7.5@1",
                          "foreign-flood:77", "bad-dlc:1.5", "bad-dlc:-0.1", "babble@", "babble@-1",
                          "babble@3+0", "babble@3+x", "babble:3"}) {
    EXPECT_THROW(parse_fault(bad), std::invalid_argument) << bad;
  }
  emulator::RigParams rig;
  const auto p = emulator::apply_faults(
      {parse_fault("foreign-flood:77@5"), parse_fault("bad-dlc:0.1"), parse_fault("babble@6+1")},
      rig);
  EXPECT_TRUE(p.has_bus_faults);
  EXPECT_EQ(p.bus.foreign_node_id, 77);
  EXPECT_EQ(p.bus.foreign_flood_at_s, 5.0);
  EXPECT_EQ(p.bus.bad_dlc_probability, 0.1);
  EXPECT_EQ(p.bus.babble_at_s, 6.0);
  EXPECT_EQ(p.bus.babble_until_s, 7.0);
}

TEST(BusFaults, AForeignNodeFloodIsCountedIgnoredAndChangesNothing) {
  // Node 77 sends RawIMU with NaN rates, an ESC Status for index 0 and a critical NodeStatus
  // at the IMU rate. From the start, during the pre-arm checks: the session still passes them
  // and completes; it is later than without the flood, by design: node 77 never answers
  // GetNodeInfo, and the allocator holds the rig's boards until it has given node 77 up (three
  // timeouts, as pydronecan's allocator waits for discovery).
  const auto early =
      run_virtual("flood_early", "square:low=0,high=0.1,period=4", 12.0, {"foreign-flood:77@0"});
  ASSERT_EQ(early.exit_code, kExitOk) << early.json.dump(2);
  EXPECT_GT(early.json["dronecan"]["counters"]["foreign_messages"].get<double>(), 1000.0);
  // From 3.5 s (the boards allocated, calibrating) against the same session without it: the
  // flood must change nothing.
  const auto base = run_virtual("flood_base", "square:low=0,high=0.1,period=4", 12.0);
  const auto s =
      run_virtual("flood", "square:low=0,high=0.1,period=4", 12.0, {"foreign-flood:77@3.5"});
  ASSERT_EQ(s.exit_code, kExitOk) << s.json.dump(2);
  EXPECT_EQ(s.json["outcome"], "completed");
  const auto& rx = s.json["counters"]["rx"];
  // The bench takes every node's NodeStatus (its node registry), so the flood is not filtered
  // by source: ~200 Hz of RawIMU counted as foreign and ignored, of ESC Status counted
  // as unexpected and ignored; node 77's critical health is in no role, so nothing aborts.
  EXPECT_EQ(rx["source_filtered"], 0);
  EXPECT_GT(s.json["dronecan"]["counters"]["foreign_messages"].get<double>(), 8 * 200 * 0.9);
  EXPECT_GT(s.json["counters"]["unexpected_esc_index"].get<double>(), 8 * 200 * 0.9);
  EXPECT_EQ(s.json["counters"]["imu_non_finite"], 0);
  EXPECT_EQ(s.json["counters"]["decode_errors"], 0);
  EXPECT_EQ(s.json["counters"]["raw_imu"], base.json["counters"]["raw_imu"]);
  EXPECT_EQ(s.json["counters"]["rows_written"], s.json["counters"]["steps"]);
  // Tracking as without the flood (the flood only shifts frame times on the wire).
  const double e0 = base.json["metrics"]["err_true_max_rad"].get<double>();
  const double e1 = s.json["metrics"]["err_true_max_rad"].get<double>();
  EXPECT_NEAR(e1, e0, 0.1 * e0 + 1e-4);
  std::printf("foreign flood: %s frames filtered, err_true_max %.5f rad (without: %.5f)\n",
              rx["source_filtered"].dump().c_str(), e1, e0);
}

TEST(BusFaults, FramesWithAWrongDlcAreCountedAndTheSessionCarriesOn) {
  const auto s = run_virtual("bad_dlc", "hold:value=0", 10.0, {"bad-dlc:0.01"});
  ASSERT_EQ(s.exit_code, kExitOk) << s.json.dump(2);
  const auto& rx = s.json["counters"]["rx"];
  std::uint64_t rejected = 0;
  for (const auto& [name, value] : rx.items()) {
    if (name != "frames" && name != "transfers" && name != "single_frame_transfers" &&
        name != "multi_frame_transfers") {
      rejected += value.get<std::uint64_t>();
    }
  }
  // A shortened frame loses its tail byte: the frame or its transfer is rejected and counted
  // (wrong toggle, missed start, bad CRC, empty frame), or the payload fails to decode.
  const auto decode_errors = s.json["counters"]["decode_errors"].get<std::uint64_t>();
  EXPECT_GT(rejected + decode_errors, 50u) << rx.dump(2);
  std::printf("bad dlc 1%%: %llu frames/transfers rejected, %llu decode errors: %s\n",
              static_cast<unsigned long long>(rejected),
              static_cast<unsigned long long>(decode_errors), rx.dump().c_str());
  EXPECT_EQ(s.json["counters"]["rows_written"], s.json["counters"]["steps"]);
}

TEST(BusFaults, AWrongDlcOnEveryFrameIsRefusedBeforeArming) {
  const auto s = run_virtual("bad_dlc_all", "hold:value=0", 6.0, {"bad-dlc:1"});
  EXPECT_EQ(s.exit_code, kExitPreArm) << s.json.dump(2);
  for (std::size_t i = 0; i < s.csv.rows.size(); ++i) EXPECT_EQ(s.csv.number(i, "esc_cmd_0"), 0.0);
}

// The babble at 9 s, 3 s into the closed loop (the default rig's cold bus takes ~3 s to pass
// the pre-arm checks, then 2 s calibration and 1 s spool-up).
TEST(BusFaults, ABabblingNodeAtFullLoadAbortsAndTheMotorsStop) {
  const auto s = run_virtual("babble", "hold:value=0", 15.0, {"babble@9"});
  ASSERT_EQ(s.exit_code, kExitAborted) << s.json.dump(2);
  auto f = testing::measure_session(s, "babbling node (full bus load)", "babble@9", 9.0);
  // Either the bench's RawCommand is refused (tx-failure monitor) or the IMU's frames are
  // (IMU silence): whichever comes first.
  const bool tx = f.reason.find("RawCommand not sent") != std::string::npos;
  const bool imu = f.reason.find("IMU (node 20) silent") != std::string::npos;
  EXPECT_TRUE(tx || imu) << f.reason;
  EXPECT_LE(f.detected_at_s, 9.0 + 0.05 + 2 * 0.02 + 0.002);
  EXPECT_LE(f.zero_row_at_s, f.detected_at_s + 1e-3);
  EXPECT_GT(s.json["counters"]["bus"]["tx_queue_full"].get<int>(), 0);
  // The zeros cannot get through the jammed bus: the ESCs stop on their own command timeout.
  // One AP_Periph board drives both motors: its ESC_CMD_TIMO zeroes both outputs at once (one
  // timeout counted per board).
  EXPECT_GE(s.json["counters"]["emulator"]["command_timeouts"].get<int>(), 1)
      << s.json["counters"].dump(2);
  f.notes =
      "zeros cannot get through; the emulated ESC board zeroed both outputs on its command "
      "timeout (" +
      s.json["counters"]["emulator"]["command_timeouts"].dump() + ")";
  testing::report(f);
}

TEST(BusFaults, AfterTheBabbleStopsTheHeldZerosReachTheEscs) {
  // 0.3 s of babble: the bench aborts and keeps sending zeros (session.zero_hold_s = 0.5 s);
  // once the bus is free the zeros get through.
  const auto s = run_virtual("babble_recovers", "hold:value=0", 15.0, {"babble@9+0.3"});
  ASSERT_EQ(s.exit_code, kExitAborted) << s.json.dump(2);
  auto f = testing::measure_session(s, "babbling node, stops after 0.3 s", "babble@9+0.3", 9.0);
  testing::report(f);
  EXPECT_TRUE(f.last_command_zero);
  EXPECT_GE(f.zero_on_bus_at_s, 9.3 - 0.001);
  EXPECT_LE(f.zero_on_bus_at_s, 9.3 + 0.03);
}

}  // namespace
}  // namespace axisbench::bench
