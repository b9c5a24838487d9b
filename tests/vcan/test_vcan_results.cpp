// Checks of the CAN session tests (scripts/vcan-session-tests.sh), run on the host on the
// folder their results came back to ($AXISBENCH_VCAN_RESULTS):
//  - armed: `axisbench run --arm` against plant-emulator over vcan0 for a 20 s square wave
//    completes; the reference is tracked within bound (the true angle from plant-emulator's
//    truth log, lined up on the shared monotonic clock); the recorded can.log decodes with
//    zero rejected frames (frames of a transfer already under way when the log began are
//    truncation, counted apart);
//  - dryrun: without --arm no non-zero RawCommand ever appears in can.log; its session.json
//    names vcan0 as virtual CAN (the interface check);
//  - am32-*: the am32 rig commissioned over vcan0: `nodes` lists its three nodes in their roles,
//    `param set` + `save` + `restart` of ESC 0's TELEM_RATE survives the reboot, then an armed
//    square wave completes and tracks, ESC 0 reporting at its new rate;
//  - dayone-*: the day-one path against one plant-emulator whose boards stay powered: factory
//    boards allocated 124/125, then bound: met where they are, param by the role's ID, --assign
//    read back at the bound ID after the restart, --rebind, an armed run that tracks;
//  - refused-vcan2, refused-vcan9: a session on a down or a missing interface is refused with
//    the pre-arm status and the command that fixes it, and leaves no folder;
//  - fault-*: the fault matrix on vcan (docs/safety.md): each fault ends as it must (aborted
//    with its reason, or completed), the last RawCommand on the bus is zero, the files read
//    back whole; every case prints its row (FAULT-MATRIX | ... |, and to
//    $AXISBENCH_FAULT_MATRIX when set).

#include <cmath>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <iterator>
#include <map>
#include <string>
#include <tuple>

#include <fmt/format.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "../bench/session_test_support.hpp"
#include "../faults/fault_test_support.hpp"
#include "axisbench/cli/cli.hpp"
#include "axisbench/dronecan/describe.hpp"
#include "axisbench/dronecan/protocol.hpp"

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

// The armed 20 s square wave of the results' folder `name` completed and tracked (its true
// angle from plant-emulator's NAME-truth.csv), its can.log decoding cleanly.
void expect_armed_square_wave_tracks(const std::string& name) {
  ASSERT_EQ(exit_status(name), kExitOk);
  const auto dir = results() / name;
  const auto j = testing::read_json(dir / "session.json");
  EXPECT_EQ(j["outcome"], "completed") << j["abort_reason"];
  const auto decoded = decode(dir / "can.log");
  EXPECT_EQ(decoded.counters.rejected(), 0u) << dronecan::summary_text(decoded);
  EXPECT_EQ(decoded.decode_errors, 0u);
  EXPECT_EQ(decoded.log_errors.size(), 0u);
  EXPECT_GT(decoded.transfers.size(), 2000u);

  const auto csv = testing::read_csv(dir / "session.csv");
  const auto truth = testing::read_csv(results() / (name + "-truth.csv"), true);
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

TEST(VcanSession, ArmedSquareWaveTracksAndItsCanLogDecodesCleanly) {
  expect_armed_square_wave_tracks("armed");
}

std::string text_of(const std::string& file) {
  std::ifstream in(results() / file);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

// The am32 rig commissioned over vcan0 (vcan-session-tests.sh): plant-emulator's AM32 ESCs with
// their flash in its --state file; `nodes`, `param set` + `save` + `restart` + `get`, then an
// armed session.
TEST(VcanSession, Am32RigCommissionedWithNodesAndParamThenRunsArmed) {
  ASSERT_EQ(exit_status("am32-nodes"), kExitOk) << text_of("am32-nodes.err");
  const auto doc = nlohmann::json::parse(text_of("am32-nodes.out"));
  std::map<int, nlohmann::json> nodes;
  for (const auto& n : doc["nodes"]) nodes[n["node_id"].get<int>()] = n;
  ASSERT_EQ(nodes.size(), 3u) << doc.dump(2);
  EXPECT_EQ(nodes[20]["role"], "IMU") << doc.dump(2);
  EXPECT_EQ(nodes[20]["name"], "org.ardupilot.AXBEMU_periph_imu_1");
  for (const auto& [id, role, uid] :
       {std::tuple{30, "ESC 0", "415842454d5510000000000000000000"},
        std::tuple{31, "ESC 1", "415842454d5511000000000000000000"}}) {
    const auto& n = nodes[id];
    EXPECT_EQ(n["role"], role) << doc.dump(2);
    EXPECT_EQ(n["origin"], "allocated now") << doc.dump(2);  // their bound IDs
    EXPECT_EQ(n["unique_id"], uid);
    EXPECT_EQ(n["name"], "L431 CAN");
    EXPECT_EQ(n["health"], "ok");
  }
  EXPECT_EQ(doc["counters"]["commands_sent"], 0);  // nothing spins while commissioning

  ASSERT_EQ(exit_status("am32-set"), kExitOk) << text_of("am32-set.err");
  EXPECT_NE(text_of("am32-set.out").find("TELEM_RATE was 25"), std::string::npos)
      << text_of("am32-set.out");
  EXPECT_NE(text_of("am32-set.out").find("integer  50"), std::string::npos);
  ASSERT_EQ(exit_status("am32-save"), kExitOk) << text_of("am32-save.err");
  EXPECT_NE(text_of("am32-save.out").find("node 30: parameters saved"), std::string::npos);
  ASSERT_EQ(exit_status("am32-restart"), kExitOk) << text_of("am32-restart.err");
  EXPECT_NE(text_of("am32-restart.out").find("node 30 restarted and is back"), std::string::npos)
      << text_of("am32-restart.out");
  // Read after the reboot: the node runs with what it saved.
  ASSERT_EQ(exit_status("am32-get"), kExitOk) << text_of("am32-get.err");
  EXPECT_NE(text_of("am32-get.out").find("integer  50"), std::string::npos)
      << text_of("am32-get.out");
  EXPECT_NE(text_of("am32-state.txt").find("415842454d5510000000000000000000 TELEM_RATE 50"),
            std::string::npos)
      << text_of("am32-state.txt");

  expect_armed_square_wave_tracks("am32-armed");
  // In the session ESC 0 reports at the TELEM_RATE it was given, ESC 1 at the firmware's 25 Hz.
  const auto decoded = decode(results() / "am32-armed" / "can.log");
  std::map<int, std::vector<std::uint64_t>> status_us;
  for (const auto& transfer : decoded.transfers) {
    if (transfer.data_type_id == dronecan::EscStatus::kType.id)
      status_us[transfer.source_node].push_back(transfer.timestamp_us);
  }
  const auto rate_hz = [&](int node) {
    const auto& t = status_us[node];
    return t.size() < 2 ? 0.0
                        : static_cast<double>(t.size() - 1) /
                              (static_cast<double>(t.back() - t.front()) * 1e-6);
  };
  EXPECT_NEAR(rate_hz(30), 50.0, 5.0);
  EXPECT_NEAR(rate_hz(31), 25.0, 2.5);
}

// The day-one path (vcan-session-tests.sh): one plant-emulator up for every command,
// no power cycle, nothing refused.
TEST(VcanSession, DayOnePathOnPoweredBoardsNeedsNoPowerCycle) {
  ASSERT_EQ(exit_status("dayone-factory"), kExitOk) << text_of("dayone-factory.err");
  const auto factory = nlohmann::json::parse(text_of("dayone-factory.out"));
  std::map<std::string, int> id_of;  // unique ID -> node ID on the factory bus
  for (const auto& n : factory["nodes"]) {
    EXPECT_EQ(n["origin"], "allocated now") << factory.dump(2);
    EXPECT_EQ(n["role"], "not in the config") << factory.dump(2);
    id_of[n["unique_id"].get<std::string>()] = n["node_id"].get<int>();
  }
  const std::string imu = "415842454d5501000000000000000000";
  const std::string esc = "415842454d5502000000000000000000";
  ASSERT_EQ(id_of.size(), 2u) << factory.dump(2);
  EXPECT_GE(id_of[imu], 124);
  EXPECT_GE(id_of[esc], 124);

  ASSERT_EQ(exit_status("dayone-bound"), kExitOk) << text_of("dayone-bound.err");
  const auto bound = nlohmann::json::parse(text_of("dayone-bound.out"));
  for (const auto& n : bound["nodes"]) {
    // The boards kept their IDs: the bench's table tells, and the roles follow them.
    EXPECT_EQ(n["node_id"], id_of[n["unique_id"].get<std::string>()]) << bound.dump(2);
    EXPECT_EQ(n["origin"], "allocated earlier") << bound.dump(2);
    EXPECT_EQ(n["role"], n["unique_id"] == imu ? "IMU" : "ESC 0, 1") << bound.dump(2);
  }
  EXPECT_NE(
      text_of("dayone-bound.err")
          .find(fmt::format("IMU board {} is node {}, not the preferred 20", imu, id_of[imu])),
      std::string::npos)
      << text_of("dayone-bound.err");

  ASSERT_EQ(exit_status("dayone-param"), kExitOk) << text_of("dayone-param.err");
  EXPECT_NE(text_of("dayone-param.out").find("INS_SAMPLE_RATE"), std::string::npos);
  ASSERT_EQ(exit_status("dayone-assign"), kExitOk) << text_of("dayone-assign.err");
  EXPECT_NE(text_of("dayone-assign.out")
                .find(fmt::format("ESC 0: node {} (ap_periph) OUT1_FUNCTION 33 -> 33 (read back "
                                  "after restart as node 30: 33)",
                                  id_of[esc])),
            std::string::npos)
      << text_of("dayone-assign.out");
  ASSERT_EQ(exit_status("dayone-rebind"), kExitOk) << text_of("dayone-rebind.err");
  EXPECT_NE(text_of("dayone-rebind.out")
                .find(fmt::format("IMU board {}: node {} -> 20", imu, id_of[imu])),
            std::string::npos)
      << text_of("dayone-rebind.out");

  // The armed run on the bound boards completes (how well it tracks is the armed and
  // am32-armed cases' to measure: this one is about the path).
  ASSERT_EQ(exit_status("dayone-armed"), kExitOk);
  const auto j = testing::read_json(results() / "dayone-armed" / "session.json");
  EXPECT_EQ(j["outcome"], "completed") << j["abort_reason"];
  EXPECT_GT(j["metrics"]["closed_loop_steps"].get<int>(), 200) << j["metrics"].dump(2);
  const auto decoded = decode(results() / "dayone-armed" / "can.log");
  EXPECT_EQ(decoded.counters.rejected(), 0u) << dronecan::summary_text(decoded);
  for (const auto& r : j["dronecan"]["roles"]) {
    EXPECT_EQ(r["node_id"], r["preferred_node_id"]) << j["dronecan"].dump(2);
    EXPECT_TRUE(r["identity_confirmed"].get<bool>());
  }
  // Allocated by the day's earlier commands, not in this one: no allocation exchange.
  EXPECT_EQ(j["dronecan"]["counters"]["allocations"], 0) << j["dronecan"].dump(2);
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
  // Nor is the rig ever told it is armed: the AP_Periph ESC board would drive its outputs only
  // after SAFETY_OFF, AM32 ESCs only after FULLY_ARMED.
  std::size_t arming = 0;
  for (const auto& transfer : decoded.transfers) {
    if (transfer.data_type_id != dronecan::ArmingStatus::kType.id) continue;
    dronecan::ArmingStatus status;
    ASSERT_EQ(dronecan::decode(transfer.payload, status), dronecan::DecodeStatus::kOk);
    ASSERT_EQ(status.status, dronecan::ArmingStatus::kStatusDisarmed) << "line " << transfer.line;
    ++arming;
  }
  EXPECT_GT(arming, 5u);
  const auto j = testing::read_json(results() / "dryrun" / "session.json");
  EXPECT_FALSE(j["armed"].get<bool>());
  // The dry run's rig (vcan-session-tests.sh): two emulated AP_Periph boards that came up without
  // a node ID; the bench's allocator gave each the ID its role is bound to by unique ID.
  bool imu_known = false, esc_known = false;
  for (const auto& n : j["dronecan"]["nodes"]) {
    if (n["node_id"] == 20) imu_known = n["role"] == "imu" && n["info"] == "known";
    if (n["node_id"] == 30) esc_known = n["role"] == "esc 0, esc 1" && n["info"] == "known";
  }
  EXPECT_TRUE(imu_known && esc_known) << j["dronecan"].dump(2);
  EXPECT_EQ(j["dronecan"]["counters"]["allocations"].get<int>(), 2);
}

// `axisbench identify` over vcan (the VM's bus and timing: guest stalls of several ms shift the
// steps themselves, which the model's regular step grid does not follow). Measured in the VM
// stage (VM on one host core): J -2 … +8 %, p -2 … +13 %, held-out fit 45-79 % against 80-90 %
// in-process, the reported sigma growing with the VM's roughness (J +7.8 % came with sigma
// 16 %). The accuracy requirement is tested in-process (tests/bench/test_identify.cpp: J 5 %,
// p 10 %); here: the truth within three reported standard deviations, and J within 20 %, p
// within 30 % (an identification that works over the bus at all).
TEST(VcanSession, TheInterfaceCheckAcceptsVcanAsVirtualAndRefusesDownOrMissing) {
  const auto j = testing::read_json(results() / "dryrun" / "session.json");
  ASSERT_TRUE(j.contains("can_interface")) << j.dump(2);
  EXPECT_NE(j["can_interface"]["summary"].get<std::string>().find("vcan0: virtual CAN (vcan), up"),
            std::string::npos)
      << j["can_interface"];
  const auto error_of = [](const std::string& name) {
    std::ifstream in(results() / (name + ".err"));
    return std::string(std::istreambuf_iterator<char>(in), {});
  };
  EXPECT_EQ(exit_status("refused-vcan2"), kExitPreArm);
  EXPECT_NE(error_of("refused-vcan2")
                .find("virtual CAN interface 'vcan2' is down; bring it up with: sudo ip link set "
                      "up vcan2"),
            std::string::npos)
      << error_of("refused-vcan2");
  EXPECT_EQ(exit_status("refused-vcan9"), kExitPreArm);
  EXPECT_NE(error_of("refused-vcan9").find("no such interface 'vcan9'"), std::string::npos)
      << error_of("refused-vcan9");
  EXPECT_FALSE(std::filesystem::exists(results() / "refused-vcan2"));
  EXPECT_FALSE(std::filesystem::exists(results() / "refused-vcan9"));
}

TEST(VcanSession, IdentifyOverTheBusFindsTheEmulatedRig) {
  ASSERT_EQ(exit_status("identify"), kExitOk);
  const auto j = testing::read_json(results() / "identify" / "identify.json");
  const auto& e = j["estimates"];
  std::cout << "identify over vcan: " << e.dump() << " fit " << j["fit"].dump() << '\n';
  // On CAN the bench does not know the rig: the truth is the config plant-emulator ran with
  // (the same file), as the session's snapshot shows it.
  const auto rig = testing::read_json(results() / "identify" / "session.json")["config"]["rig"];
  for (const auto& [key, config_key, tolerance] :
       {std::tuple{"inertia_kgm2", "inertia", 0.20},
        std::tuple{"actuator_pole_rad_s", "actuator_pole", 0.30}}) {
    const double value = e[key]["value"].get<double>(), sigma = e[key]["sigma"].get<double>();
    const double t = rig[config_key].get<double>();
    EXPECT_NEAR(value, t, tolerance * t) << key;
    EXPECT_LE(std::abs(value - t), 3.0 * sigma) << key << " " << value << " +- " << sigma;
  }
}

struct VcanFault {
  const char* name;     ///< the case's folder in the results
  const char* monitor;  ///< the table's first column
  const char* fault;    ///< what was done
  double emulator_s;    ///< plant-emulator's --fault time (s after its start); < 0: the script's
                        ///< action, at the time in NAME.action_us
  /// Part of the abort reason, or alternatives separated by '|' (whichever monitor sees the
  /// fault first); nullptr: the session must complete.
  const char* reason;
};

std::ostream& operator<<(std::ostream& out, const VcanFault& f) { return out << f.name; }

class VcanFaultMatrix : public ::testing::TestWithParam<VcanFault> {};

// When the fault happened, in the bench's session time: the emulator's start (its truth log's
// rows carry the shared monotonic clock) plus the fault's time, or the time the script wrote.
double fault_time_s(const VcanFault& f, std::uint64_t clock_start_us) {
  double at_us = NAN;
  if (f.emulator_s >= 0.0) {
    const auto truth = testing::read_csv(results() / (std::string(f.name) + "-truth.csv"), true);
    if (truth.rows.empty()) return NAN;
    at_us = truth.number(0, "monotonic_us") - truth.number(0, "t_s") * 1e6 + f.emulator_s * 1e6;
  } else {
    std::ifstream in(results() / (std::string(f.name) + ".action_us"));
    in >> at_us;
  }
  return (at_us - static_cast<double>(clock_start_us)) * 1e-6;
}

TEST_P(VcanFaultMatrix, EndsAsItMustWithZeroOnTheBusAndItsFilesWhole) {
  const VcanFault& fault = GetParam();
  const auto dir = results() / fault.name;
  ASSERT_TRUE(std::filesystem::exists(dir / "session.json")) << dir;
  const bool must_abort = fault.reason != nullptr;
  EXPECT_EQ(exit_status(fault.name), must_abort ? kExitAborted : kExitOk);
  testing::SessionFiles files;
  files.dir = dir;
  files.json = testing::read_json(dir / "session.json");
  const auto& j = files.json;
  auto figures = testing::measure_session(
      files, fault.monitor, fault.fault,
      fault_time_s(fault, j["timing"]["clock_start_us"].get<std::uint64_t>()),
      /*fault_corrupts_frames=*/std::string(fault.name) == "fault-bad-dlc");
  testing::report(figures);
  EXPECT_TRUE(figures.files_intact);
  EXPECT_TRUE(figures.last_command_zero);
  if (must_abort) {
    EXPECT_EQ(j["outcome"], "aborted");
    bool reason_found = false;
    std::string_view alternatives = fault.reason;
    while (!alternatives.empty()) {
      const auto bar = alternatives.find('|');
      reason_found |= figures.reason.find(alternatives.substr(0, bar)) != std::string::npos;
      alternatives =
          bar == std::string_view::npos ? std::string_view{} : alternatives.substr(bar + 1);
    }
    EXPECT_TRUE(reason_found) << figures.reason << " (expected: " << fault.reason << ")";
    EXPECT_GT(figures.detected_at_s, figures.fault_at_s - 0.05) << "detected before the fault";
    EXPECT_FALSE(std::isnan(figures.zero_on_bus_at_s));
  } else {
    EXPECT_EQ(j["outcome"], "completed") << j["abort_reason"];
  }
  if (std::string(fault.name) == "fault-bus-off") {
    // The error frames reached the transport's counters and its state came back.
    const auto& bus = j["counters"]["bus"];
    EXPECT_GE(bus["bus_off_events"].get<int>(), 1) << bus;
    EXPECT_GE(bus["restarts"].get<int>(), 1) << bus;
    EXPECT_GT(bus["tx_bus_off"].get<int>(), 0) << bus;
    EXPECT_EQ(bus["state"], "error-active") << bus;
  }
}

INSTANTIATE_TEST_SUITE_P(
    Vcan, VcanFaultMatrix,
    ::testing::Values(
        VcanFault{"fault-imu-silence", "IMU silence", "imu-silence@7", 7, "IMU (node 20) silent"},
        VcanFault{"fault-imu-stuck", "IMU stuck", "imu-stuck@7", 7, "stuck"},
        VcanFault{"fault-imu-nan", "non-finite values", "imu-nan@7", 7, "non-finite"},
        VcanFault{"fault-esc-silence", "ESC silence", "esc-silence:1@7", 7,
                  "ESC 1 (node 31) silent"},
        VcanFault{"fault-tilt", "tilt limit", "torque-step:3@7 (tracking limit 1 rad)", 7,
                  "tilt beyond"},
        VcanFault{"fault-tracking", "tracking error", "torque-step:0.6@7, tracking limit 0.01 rad",
                  7, "tracking error"},
        VcanFault{"fault-stall", "loop overruns", "bench process stopped 1.2 s (SIGSTOP/SIGCONT)",
                  -1, "consecutive loop overruns|IMU (node 20) silent"},
        VcanFault{"fault-bus-off", "CAN tx failures: bus-off and recovery",
                  "BUSOFF error frame, writes refused (link down) 0.6 s, RESTARTED error frame", -1,
                  "not sent"},
        VcanFault{"fault-sigint", "operator signal, first", "SIGINT", -1, nullptr},
        VcanFault{"fault-sigint-twice", "operator signal, second",
                  "SIGINT twice, 50 ms apart (time of the second)", -1, "second stop signal"},
        VcanFault{"fault-foreign-flood", "(must not abort) foreign-node flood",
                  "foreign-flood:77@0", 0, nullptr},
        VcanFault{"fault-bad-dlc", "(must not abort) wrong DLC", "bad-dlc:0.01", 0, nullptr}));

}  // namespace
}  // namespace axisbench::bench
