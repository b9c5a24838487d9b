// The firmware profiles of the emulated rig nodes (ap_periph, am32) on the in-process bus, on a
// virtual clock, against a small test-side bench: a dynamic node-ID allocator
// (dronecan::AllocationServer), hand-made RawCommand / SafetyState / ArmingStatus frames and
// service requests. The assertions are on frames and on the thrust the emulated physics gets.

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "axisbench/dronecan/allocation.hpp"
#include "axisbench/dronecan/messages.hpp"
#include "axisbench/dronecan/protocol.hpp"
#include "axisbench/dronecan/reassembly.hpp"
#include "axisbench/dronecan/transport.hpp"
#include "axisbench/emulator/fault_spec.hpp"
#include "axisbench/emulator/rig_nodes.hpp"
#include "axisbench/transport/inprocess_bus.hpp"
// The emulator's private encoders of the AP_Periph sensor broadcasts (linked in
// axisbench_emulator).
#include "../../plant_emulator/src/periph_sensors.hpp"

namespace axisbench {
namespace {

using dronecan::TransferKind;
using emulator::NodeProfile;

constexpr std::uint8_t kBench = 100;

struct Seen {
  std::uint64_t t_us;
  TransferKind kind;
  std::uint16_t type;
  std::uint8_t source;
  std::vector<std::uint8_t> payload;
  std::uint8_t transfer_id;
};

std::vector<dronecan::DataType> all_types() {
  std::vector<dronecan::DataType> types;
  for (const auto& t : dronecan::bench_data_types()) types.push_back(t);
  for (const auto& t : dronecan::protocol_data_types()) types.push_back(t);
  // The IMU board's sensor broadcasts, so that they are reassembled (CRC-checked) and counted.
  for (const auto& t :
       {emulator::periph::MagneticFieldStrength::kType, emulator::periph::StaticPressure::kType,
        emulator::periph::StaticTemperature::kType, emulator::periph::Fix2::kType,
        emulator::periph::GnssAuxiliary::kType, emulator::periph::GnssStatus::kType}) {
    types.push_back(t);
  }
  return types;
}

// The bench side: allocator, transmitter, everything received kept.
struct Bench {
  std::uint64_t now = 0;
  transport::InProcessBus bus{{}, [this] { return now; }};
  std::unique_ptr<transport::Transport> bench_end = bus.endpoint("bench");
  std::unique_ptr<transport::Transport> rig_end = bus.endpoint("rig");
  rigbus::RigBusParams params;
  emulator::EmulatedRig rig{emulator::RigParams{}, emulator::ImuParams{}, 1};
  emulator::NodeParamStore store;
  std::unique_ptr<emulator::EmulatedRigNodes> nodes;
  dronecan::AllocationServer allocator{dronecan::AllocationServerConfig{kBench}, {}};
  dronecan::Reassembler rx{all_types(), dronecan::ReassemblerConfig{2'000'000, 32, kBench, false}};
  dronecan::Transmitter tx{kBench};
  std::vector<Seen> seen;
  bool allocating = true;
  std::array<can::CanFrame, 64> out{};
  std::array<can::CanFrame, 64> in{};

  std::vector<can::CanFrame> frames;  ///< every frame the nodes sent, as received

  explicit Bench(NodeProfile profile, emulator::BusFaults faults = {}, bool telemetry = true,
                 emulator::NodeParamStore* shared = nullptr) {
    emulator::EmulatorOptions options;
    options.profile = profile;
    options.esc_telemetry = telemetry;
    options.store = shared != nullptr ? shared : &store;
    nodes =
        std::make_unique<emulator::EmulatedRigNodes>(rig, params, *rig_end, faults, 7, 0, options);
  }
  // With the caller's options (keep_powered, wall clock); `options.store` null: this bench's.
  Bench(emulator::EmulatorOptions options, emulator::BusFaults faults = {}) {
    if (options.store == nullptr) options.store = &store;
    nodes =
        std::make_unique<emulator::EmulatedRigNodes>(rig, params, *rig_end, faults, 7, 0, options);
  }

  void send_frames(std::size_t n) {
    for (std::size_t i = 0; i < n; ++i)
      ASSERT_EQ(bench_end->send(out[i]), transport::TxStatus::kOk);
  }
  template <class Msg>
  void broadcast(const Msg& msg, std::uint8_t priority = dronecan::kPriorityLow) {
    std::array<std::uint8_t, Msg::kMaxEncodedSize> buffer;
    const auto size = dronecan::encode(msg, buffer);
    const auto split = tx.send(Msg::kType, priority, std::span(buffer.data(), *size), now, out);
    ASSERT_EQ(split.status, dronecan::SplitStatus::kOk);
    send_frames(split.frames);
  }
  void command(std::array<std::int16_t, 4> raw, std::uint8_t count = 2) {
    dronecan::RawCommand c;
    c.cmd_count = count;
    std::copy_n(raw.begin(), 4, c.cmd.begin());
    broadcast(c, 7);
  }
  template <class Req>
  std::uint8_t request(std::uint8_t node, const Req& req) {
    std::array<std::uint8_t, Req::kMaxEncodedSize + 1> buffer;
    const auto size = dronecan::encode(req, buffer);
    std::uint8_t tid = 0;
    const auto split = tx.send_request(Req::kType, node, dronecan::kPriorityLow,
                                       std::span(buffer.data(), *size), now, out, &tid);
    EXPECT_EQ(split.status, dronecan::SplitStatus::kOk);
    send_frames(split.frames);
    return tid;
  }

  void poll() {
    for (;;) {
      const std::size_t n = bench_end->receive(in);
      for (std::size_t i = 0; i < n; ++i) {
        frames.push_back(in[i]);
        const auto r = rx.push(in[i]);
        if (r.status != dronecan::RxStatus::kTransfer) continue;
        const auto& t = r.transfer;
        seen.push_back({now,
                        t.kind,
                        t.data_type_id,
                        t.source_node,
                        {t.payload.begin(), t.payload.end()},
                        t.transfer_id});
        // No note_node_seen(): the only nodes here are the allocatees, and a restarted node
        // that saw its own old ID marked "seen" would be refused its table entry as a conflict.
        if (allocating && t.kind == TransferKind::kAnonymousMessage &&
            t.data_type_id == dronecan::Allocation::kType.id) {
          dronecan::Allocation a;
          ASSERT_EQ(dronecan::decode(t.payload, a), dronecan::DecodeStatus::kOk);
          if (const auto reply = allocator.on_allocation(a, 0, now)) broadcast(*reply);
        }
      }
      if (n < in.size()) break;
    }
  }
  // `seconds` of bus time in 1 ms ticks; `each` runs every tick after the nodes stepped.
  template <class Each>
  void run(double seconds, Each&& each) {
    const auto end = now + static_cast<std::uint64_t>(seconds * 1e6);
    while (now < end) {
      now += 1000;
      nodes->step(now);
      poll();
      each();
    }
  }
  void run(double seconds) {
    run(seconds, [] {});
  }
  bool all_allocated() const {
    const auto list = nodes->nodes();
    return std::all_of(list.begin(), list.end(), [](const auto& n) { return n.node_id != 0; });
  }
  // Runs until every node has its ID; returns how long it took.
  double allocate(double limit_s = 20.0) {
    const std::uint64_t start = now;
    while (!all_allocated() && now - start < static_cast<std::uint64_t>(limit_s * 1e6)) run(0.001);
    EXPECT_TRUE(all_allocated());
    return static_cast<double>(now - start) * 1e-6;
  }
  std::uint8_t id_of(std::uint8_t role) const {
    for (const auto& n : nodes->nodes()) {
      if (n.role == role) return n.node_id;
    }
    return 0;
  }
  std::size_t count(TransferKind kind, std::uint16_t type, std::uint8_t source,
                    std::uint64_t after_us = 0) const {
    return static_cast<std::size_t>(std::count_if(seen.begin(), seen.end(), [&](const Seen& s) {
      return s.kind == kind && s.type == type && s.source == source && s.t_us > after_us;
    }));
  }
  template <class Resp>
  std::optional<Resp> response(std::uint8_t source, std::uint8_t tid) const {
    for (const auto& s : seen) {
      if (s.kind == TransferKind::kServiceResponse && s.type == Resp::kType.id &&
          s.source == source && s.transfer_id == tid) {
        Resp r;
        if (dronecan::decode(s.payload, r) == dronecan::DecodeStatus::kOk) return r;
      }
    }
    return std::nullopt;
  }
  template <class Req, class Resp>
  std::optional<Resp> call(std::uint8_t node, const Req& req) {
    const std::uint8_t tid = request(node, req);
    run(0.02);
    return response<Resp>(node, tid);
  }
};

dronecan::GetSetRequest get_by_name(const std::string& name) {
  dronecan::GetSetRequest r;
  r.set_name(name);
  return r;
}
dronecan::GetSetRequest set_integer(const std::string& name, std::int64_t v) {
  auto r = get_by_name(name);
  r.value = dronecan::ParamValue::integer(v);
  return r;
}

TEST(FirmwareNodes, UniqueIdsAreTheContract) {
  const auto id = emulator::emulated_unique_id(emulator::kRoleAm32EscBase + 1);
  const dronecan::UniqueId expected{'A', 'X', 'B', 'E', 'M', 'U', 0x11, 0, 0, 0, 0, 0, 0, 0, 0, 0};
  EXPECT_EQ(id, expected);
  EXPECT_EQ(emulator::kRoleApPeriphImu, 0x01);
  EXPECT_EQ(emulator::kRoleApPeriphEsc, 0x02);
  EXPECT_EQ(emulator::kRoleAm32EscBase, 0x10);
  EXPECT_EQ(emulator::parse_node_profile("ap_periph"), NodeProfile::kApPeriph);
  EXPECT_EQ(emulator::parse_node_profile("AM32"), std::nullopt);
}

TEST(FirmwareNodes, ApPeriphSendsOnlyAllocationUntilItHasAnId) {
  Bench b(NodeProfile::kApPeriph);
  b.allocating = false;
  b.run(5.0);
  ASSERT_FALSE(b.seen.empty());
  for (const auto& s : b.seen) {
    EXPECT_EQ(s.kind, TransferKind::kAnonymousMessage);
    EXPECT_EQ(s.type, dronecan::Allocation::kType.id);
  }
  // Rule B, and rule C: hearing the other node's request restarts a node's timer, so the two
  // share one request every 0.6-1.0 s.
  EXPECT_GE(b.seen.size(), 4u);
  EXPECT_LE(b.seen.size(), 9u);
  b.allocating = true;
  const double took = b.allocate();
  EXPECT_LT(took, 10.0);
  RecordProperty("allocation_s", std::to_string(took));
  const std::uint8_t imu = b.id_of(emulator::kRoleApPeriphImu);
  const std::uint8_t esc = b.id_of(emulator::kRoleApPeriphEsc);
  EXPECT_NE(imu, 0);
  EXPECT_NE(esc, 0);
  EXPECT_NE(imu, esc);
  const std::uint64_t allocated_at = b.now;
  b.run(3.0);
  // NodeStatus at 1 Hz from both, RawIMU at the IMU rate (INS_SAMPLE_RATE, commissioned) with
  // timestamp 0 and, from the 2025 imu.cpp on, the latest gyro rate filled.
  EXPECT_NEAR(static_cast<double>(b.count(TransferKind::kMessage, dronecan::NodeStatus::kType.id,
                                          imu, allocated_at)),
              3.0, 1.0);
  EXPECT_NEAR(static_cast<double>(b.count(TransferKind::kMessage, dronecan::NodeStatus::kType.id,
                                          esc, allocated_at)),
              3.0, 1.0);
  EXPECT_NEAR(static_cast<double>(
                  b.count(TransferKind::kMessage, dronecan::RawImu::kType.id, imu, allocated_at)),
              600.0, 3.0);
  std::size_t with_rate = 0;
  for (const auto& s : b.seen) {
    if (s.type != dronecan::RawImu::kType.id || s.kind != TransferKind::kMessage) continue;
    dronecan::RawImu m;
    ASSERT_EQ(dronecan::decode(s.payload, m), dronecan::DecodeStatus::kOk);
    EXPECT_EQ(m.timestamp_us, 0u);
    if (m.rate_gyro_latest[0] != 0.0F) ++with_rate;
    EXPECT_GT(m.integration_interval, 0.0F);
  }
  EXPECT_GT(with_rate, 300u);  // the gyro's noise: never exactly 0 but by chance
  // The ESC board sends no Status: nobody commands it.
  EXPECT_EQ(b.count(TransferKind::kMessage, dronecan::EscStatus::kType.id, esc), 0u);
  // The nodes' receiver took the allocator's answers, and nothing was rejected.
  EXPECT_GT(b.nodes->rx_counters().transfers, 0u);
  EXPECT_EQ(b.nodes->rx_counters().rejected(), 0u);
}

TEST(FirmwareNodes, ApPeriphEscStaysAtZeroUntilSafetyOff) {
  Bench b(NodeProfile::kApPeriph);
  b.allocate();
  int tick = 0;
  auto commanding = [&] {
    if (++tick % 5 == 0) b.command({3000, -500, 0, 0});
  };
  b.run(1.0, commanding);
  EXPECT_EQ(b.nodes->applied_raw()[0], 0);
  EXPECT_LT(b.rig.state().thrust_n[0], 1e-9);
  EXPECT_GT(b.nodes->counters().refused_commands, 0u);
  dronecan::SafetyState off;
  off.status = dronecan::SafetyState::kStatusSafetyOff;
  b.broadcast(off);
  b.run(0.5, commanding);
  EXPECT_EQ(b.nodes->applied_raw()[0], 3000);
  EXPECT_EQ(b.nodes->applied_raw()[1], 0);  // negative commands clamped to 0
  EXPECT_GT(b.rig.state().thrust_n[0], 0.1);
  // SafetyState stops coming: the outputs stay enabled (no timeout on it).
  b.run(2.0, commanding);
  EXPECT_EQ(b.nodes->applied_raw()[0], 3000);
  // Safety on again: zero.
  dronecan::SafetyState on;
  b.broadcast(on);
  b.run(0.1, commanding);
  EXPECT_EQ(b.nodes->applied_raw()[0], 0);
}

// The RawCommand path reads a cache of OUTn_FUNCTION (and AM32's ESC_INDEX), not the
// parameter table: a set, a restart and an erase must each reach it.
TEST(FirmwareNodes, OutputMappingFollowsItsParametersThroughSetRestartAndErase) {
  Bench b(NodeProfile::kApPeriph);
  b.allocate();
  const std::uint8_t esc = b.id_of(emulator::kRoleApPeriphEsc);
  dronecan::SafetyState off;
  off.status = dronecan::SafetyState::kStatusSafetyOff;
  std::array<std::int16_t, 4> cmd{1000, 2000, 0, 0};
  int tick = 0;
  auto commanding = [&] {
    if (++tick % 5 == 0) b.command(cmd);
  };
  b.broadcast(off);
  b.run(0.1, commanding);
  EXPECT_EQ(b.nodes->applied_raw()[0], 1000);  // commissioned: output 1 is Motor1 (index 0)
  EXPECT_EQ(b.nodes->applied_raw()[1], 2000);
  // Output 1 made Motor2 (34): it takes index 1 from the next command on.
  ASSERT_TRUE((b.call<dronecan::GetSetRequest, dronecan::GetSetResponse>(
      esc, set_integer("OUT1_FUNCTION", 34))));
  b.run(0.1, commanding);
  EXPECT_EQ(b.nodes->applied_raw()[0], 2000);
  EXPECT_EQ(b.nodes->applied_raw()[1], 2000);
  // AP_Periph saved the set: after a restart the mapping is the same.
  b.request(esc, dronecan::RestartNodeRequest{});
  b.run(1.1);
  EXPECT_EQ(b.id_of(emulator::kRoleApPeriphEsc), 0);
  b.allocate();
  b.broadcast(off);
  cmd = {1500, 700, 0, 0};
  b.run(0.1, commanding);
  EXPECT_EQ(b.nodes->applied_raw()[0], 700);
  EXPECT_EQ(b.nodes->applied_raw()[1], 700);
  // Erase: OUTn_FUNCTION back to RCIN n, no output is a motor: a new command moves none
  // (outputs of functions no command covers keep their value, [periph-rc] rcout_esc()).
  dronecan::ExecuteOpcodeRequest erase;
  erase.opcode = dronecan::ExecuteOpcodeRequest::kOpcodeErase;
  ASSERT_TRUE(
      (b.call<dronecan::ExecuteOpcodeRequest, dronecan::ExecuteOpcodeResponse>(esc, erase)));
  cmd = {300, 400, 0, 0};
  b.run(0.1, commanding);
  EXPECT_EQ(b.nodes->applied_raw()[0], 700);
  EXPECT_EQ(b.nodes->applied_raw()[1], 700);

  // AM32: ESC_INDEX set takes effect at once (in RAM, before any save).
  Bench a(NodeProfile::kAm32);
  a.allocate();
  const std::uint8_t esc1 = a.id_of(emulator::kRoleAm32EscBase + 1);
  dronecan::ArmingStatus armed;
  armed.status = dronecan::ArmingStatus::kStatusFullyArmed;
  std::array<std::int16_t, 4> zero{0, 0, 0, 0};
  tick = 0;
  auto arming = [&](const std::array<std::int16_t, 4>& c) {
    return [&a, &tick, &armed, c] {
      if (++tick % 5 == 0) a.command(c);
      if (tick % 250 == 0) a.broadcast(armed);
    };
  };
  a.broadcast(armed);
  a.run(1.5, arming(zero));  // AM32 arms itself after 1 s of zero input
  a.run(0.2, arming({1000, 2000, 0, 0}));
  EXPECT_EQ(a.nodes->applied_raw()[1], 2000);
  ASSERT_TRUE((a.call<dronecan::GetSetRequest, dronecan::GetSetResponse>(
      esc1, set_integer("ESC_INDEX", 0))));
  a.run(0.2, arming({1000, 2000, 0, 0}));
  EXPECT_EQ(a.nodes->applied_raw()[1], 1000);
}

TEST(FirmwareNodes, ApPeriphCommandTimeoutIsEscCmdTimo) {
  Bench b(NodeProfile::kApPeriph);
  b.allocate();
  dronecan::SafetyState off;
  off.status = dronecan::SafetyState::kStatusSafetyOff;
  b.broadcast(off);
  b.command({2000, 2000, 0, 0});
  b.run(0.19);
  EXPECT_EQ(b.nodes->applied_raw()[0], 2000);
  b.run(0.02);
  EXPECT_EQ(b.nodes->applied_raw()[0], 0);
  EXPECT_EQ(b.nodes->counters().command_timeouts, 1u);
  // ESC_CMD_TIMO is a parameter: 0 turns the timeout off.
  const std::uint8_t esc = b.id_of(emulator::kRoleApPeriphEsc);
  const auto r = b.call<dronecan::GetSetRequest, dronecan::GetSetResponse>(
      esc, set_integer("ESC_CMD_TIMO", 0));
  ASSERT_TRUE(r);
  EXPECT_EQ(r->value.integer_value, 0);
  b.command({2000, 2000, 0, 0});
  b.run(1.0);
  EXPECT_EQ(b.nodes->applied_raw()[0], 2000);
}

TEST(FirmwareNodes, ApPeriphStatusOnlyWithTelemetryAndCommandsAtItsRate) {
  for (const bool telemetry : {true, false}) {
    Bench b(NodeProfile::kApPeriph, {}, telemetry);
    b.allocate();
    const std::uint8_t esc = b.id_of(emulator::kRoleApPeriphEsc);
    const std::uint64_t from = b.now;
    int tick = 0;
    b.run(2.0, [&] {
      if (++tick % 2 == 0) b.command({1000, 1000, 0, 0});  // 500 Hz
    });
    const auto status = b.count(TransferKind::kMessage, dronecan::EscStatus::kType.id, esc, from);
    if (telemetry) {
      // ESC_TELEM_RATE 50 Hz, both ESCs of the board: 2 x 100 in 2 s.
      EXPECT_NEAR(static_cast<double>(status), 200.0, 4.0);
    } else {
      EXPECT_EQ(status, 0u);
    }
    // Commands stop: after the timeout's zeroing, no more Status.
    b.run(0.5);
    const std::uint64_t quiet = b.now;
    b.run(1.0);
    EXPECT_EQ(b.count(TransferKind::kMessage, dronecan::EscStatus::kType.id, esc, quiet), 0u);
  }
}

TEST(FirmwareNodes, Am32NeedsFullyArmedAndAZeroFirst) {
  Bench b(NodeProfile::kAm32);
  // Armed and commanded from the start: the ESCs never see 1 s of zero input, they do not arm.
  dronecan::ArmingStatus armed;
  armed.status = dronecan::ArmingStatus::kStatusFullyArmed;
  b.broadcast(armed);
  int tick = 0;
  std::array<std::int16_t, 4> raw{3000, 3000, 0, 0};
  auto commanding = [&] {
    if (++tick % 5 == 0) b.command(raw);
    if (tick % 500 == 0) b.broadcast(armed);
  };
  while (!b.all_allocated() && b.now < 20'000'000) b.run(0.001, commanding);
  ASSERT_TRUE(b.all_allocated());
  RecordProperty("allocation_s", std::to_string(static_cast<double>(b.now) * 1e-6));
  b.run(3.0, commanding);
  EXPECT_EQ(b.nodes->applied_raw()[0], 0);
  EXPECT_LT(b.rig.state().thrust_n[0], 1e-9);
  // Zeros for 1.2 s: it arms itself; then it spins.
  raw = {0, 0, 0, 0};
  b.run(1.2, commanding);
  raw = {3000, 3000, 0, 0};
  b.run(0.5, commanding);
  EXPECT_EQ(b.nodes->applied_raw()[0], 3000);
  EXPECT_EQ(b.nodes->applied_raw()[1], 3000);
  EXPECT_GT(b.rig.state().thrust_n[0], 0.1);
  // DISARMED: input forced to 0 at once.
  dronecan::ArmingStatus disarmed;
  armed = disarmed;
  b.broadcast(disarmed);
  b.run(0.05, commanding);
  EXPECT_EQ(b.nodes->applied_raw()[0], 0);
}

TEST(FirmwareNodes, Am32WithoutArmingStatusNeverSpins) {
  Bench b(NodeProfile::kAm32);
  b.allocate();
  int tick = 0;
  b.run(3.0, [&] {
    if (++tick % 5 == 0) b.command({0, 0, 0, 0});
  });
  b.run(2.0, [&] {
    if (++tick % 5 == 0) b.command({4000, 4000, 0, 0});
  });
  EXPECT_EQ(b.nodes->applied_raw()[0], 0);
  EXPECT_LT(b.rig.state().thrust_n[1], 1e-9);
  // REQUIRE_ARMING 0 (set, not saved): it spins, the zeros before having armed it.
  const std::uint8_t esc0 = b.id_of(emulator::kRoleAm32EscBase);
  auto req = get_by_name("REQUIRE_ARMING");
  req.value = dronecan::ParamValue::boolean(false);
  const auto r = b.call<dronecan::GetSetRequest, dronecan::GetSetResponse>(esc0, req);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->value.tag, dronecan::ParamValue::Tag::kBoolean);
  EXPECT_EQ(r->value.boolean_value, 0);
  b.run(0.3, [&] {
    if (++tick % 5 == 0) b.command({4000, 4000, 0, 0});
  });
  EXPECT_EQ(b.nodes->applied_raw()[0], 4000);
  EXPECT_EQ(b.nodes->applied_raw()[1], 0);  // the other ESC still requires arming
}

TEST(FirmwareNodes, Am32TelemetryAt25HzAndTimeoutAt250ms) {
  Bench b(NodeProfile::kAm32);
  b.allocate();
  const std::uint8_t esc1 = b.id_of(emulator::kRoleAm32EscBase + 1);
  b.run(0.5);  // past the catch-up of the deadlines missed before the allocation
  const std::uint64_t from = b.now;
  b.run(2.0);
  EXPECT_NEAR(static_cast<double>(
                  b.count(TransferKind::kMessage, dronecan::EscStatus::kType.id, esc1, from)),
              50.0, 1.0);
  EXPECT_NEAR(static_cast<double>(
                  b.count(TransferKind::kMessage, dronecan::NodeStatus::kType.id, esc1, from)),
              2.0, 1.0);
  // Status carries ESC_INDEX.
  for (const auto& s : b.seen) {
    if (s.type != dronecan::EscStatus::kType.id || s.source != esc1) continue;
    dronecan::EscStatus m;
    ASSERT_EQ(dronecan::decode(s.payload, m), dronecan::DecodeStatus::kOk);
    EXPECT_EQ(m.esc_index, 1);
  }
  // Armed and spinning, then commands stop: zero after 250 ms.
  dronecan::ArmingStatus armed;
  armed.status = dronecan::ArmingStatus::kStatusFullyArmed;
  b.broadcast(armed);
  b.command({2500, 2500, 0, 0});
  b.run(0.24);
  EXPECT_EQ(b.nodes->applied_raw()[1], 2500);
  b.run(0.02);
  EXPECT_EQ(b.nodes->applied_raw()[1], 0);
}

TEST(FirmwareNodes, EveryNodeAnswersGetNodeInfoWithItsFixedUniqueId) {
  for (const auto profile : {NodeProfile::kApPeriph, NodeProfile::kAm32}) {
    Bench b(profile);
    b.allocate();
    for (const auto& n : b.nodes->nodes()) {
      const auto r = b.call<dronecan::GetNodeInfoRequest, dronecan::GetNodeInfoResponse>(
          n.node_id, dronecan::GetNodeInfoRequest{});
      ASSERT_TRUE(r) << n.name;
      EXPECT_EQ(r->hardware_version.unique_id, emulator::emulated_unique_id(n.role));
      EXPECT_EQ(r->name_view(), n.name);
      if (profile == NodeProfile::kAm32 && n.role != emulator::kRoleApPeriphImu) {
        EXPECT_EQ(r->name_view(), "L431 CAN");
        EXPECT_EQ(r->software_version.major, 2);
        EXPECT_EQ(r->hardware_version.major, 2);
        EXPECT_EQ(r->hardware_version.minor, 3);
      } else {
        EXPECT_EQ(r->name_view().substr(0, 14), "org.ardupilot.");
        EXPECT_EQ(r->software_version.major, 1);
        EXPECT_EQ(r->software_version.minor, 3);
      }
    }
    EXPECT_GT(b.nodes->counters().service_responses, 0u);
  }
}

std::vector<std::string> list_params(Bench& b, std::uint8_t node) {
  std::vector<std::string> names;
  for (std::uint16_t i = 0; i < 64; ++i) {
    dronecan::GetSetRequest r;
    r.index = i;
    const auto resp = b.call<dronecan::GetSetRequest, dronecan::GetSetResponse>(node, r);
    if (!resp) {
      ADD_FAILURE() << "no answer to index " << i;
      break;
    }
    if (resp->name_view().empty()) break;
    names.emplace_back(resp->name_view());
  }
  return names;
}

TEST(FirmwareNodes, ParametersAreListedAndSetAsTheFirmwareDoes) {
  {
    Bench b(NodeProfile::kApPeriph);
    b.allocate();
    const std::uint8_t esc = b.id_of(emulator::kRoleApPeriphEsc);
    EXPECT_EQ(list_params(b, esc),
              (std::vector<std::string>{"FORMAT_VERSION", "CAN_NODE", "OUT1_FUNCTION",
                                        "OUT2_FUNCTION", "ESC_CMD_TIMO", "ESC_TELEM_RATE"}));
    EXPECT_EQ(list_params(b, b.id_of(emulator::kRoleApPeriphImu)),
              (std::vector<std::string>{"FORMAT_VERSION", "CAN_NODE", "INS_SAMPLE_RATE"}));
    // Commissioned: output 1 is Motor1 (33), output 2 Motor2.
    auto r = b.call<dronecan::GetSetRequest, dronecan::GetSetResponse>(
        esc, get_by_name("OUT2_FUNCTION"));
    ASSERT_TRUE(r);
    EXPECT_EQ(r->value.integer_value, 34);
    EXPECT_EQ(r->default_value.tag, dronecan::ParamValue::Tag::kEmpty);  // value and name only
    // No range check, an AP_Int16 cast; a real value for an integer is not answered.
    r = b.call<dronecan::GetSetRequest, dronecan::GetSetResponse>(
        esc, set_integer("ESC_CMD_TIMO", 70000));
    ASSERT_TRUE(r);
    EXPECT_EQ(r->value.integer_value, static_cast<std::int16_t>(70000));
    auto real = get_by_name("ESC_CMD_TIMO");
    real.value = dronecan::ParamValue::real(1.0F);
    EXPECT_FALSE((b.call<dronecan::GetSetRequest, dronecan::GetSetResponse>(esc, real)));
    // Unknown name: the empty answer.
    r = b.call<dronecan::GetSetRequest, dronecan::GetSetResponse>(esc, get_by_name("NOPE"));
    ASSERT_TRUE(r);
    EXPECT_TRUE(r->name_view().empty());
    EXPECT_EQ(r->value.tag, dronecan::ParamValue::Tag::kEmpty);
    // Saved on set: in the store.
    EXPECT_EQ(b.store.get(emulator::emulated_unique_id(emulator::kRoleApPeriphEsc), "ESC_CMD_TIMO"),
              static_cast<std::int16_t>(70000));
  }
  {
    Bench b(NodeProfile::kAm32);
    b.allocate();
    const std::uint8_t esc1 = b.id_of(emulator::kRoleAm32EscBase + 1);
    EXPECT_EQ(list_params(b, esc1),
              (std::vector<std::string>{"CAN_NODE", "ESC_INDEX", "TELEM_RATE", "DEBUG_RATE",
                                        "REQUIRE_ARMING", "REQUIRE_ZERO_THROTTLE", "MOTOR_KV",
                                        "MOTOR_POLES"}));
    auto r =
        b.call<dronecan::GetSetRequest, dronecan::GetSetResponse>(esc1, get_by_name("ESC_INDEX"));
    ASSERT_TRUE(r);
    EXPECT_EQ(r->value.integer_value, 1);          // commissioned
    EXPECT_EQ(r->default_value.integer_value, 0);  // the firmware's default
    EXPECT_EQ(r->max_value.integer_value, 32);
    // A uint8: 300 is stored as 44 (no clamp), and out of range it is reset at the next boot.
    r = b.call<dronecan::GetSetRequest, dronecan::GetSetResponse>(esc1,
                                                                  set_integer("TELEM_RATE", 300));
    ASSERT_TRUE(r);
    EXPECT_EQ(r->value.integer_value, 44);
  }
}

TEST(FirmwareNodes, SaveEraseAndRestartAsTheFirmwareDoes) {
  emulator::NodeParamStore shared;
  Bench b(NodeProfile::kAm32, {}, true, &shared);
  b.allocate();
  const std::uint8_t esc0 = b.id_of(emulator::kRoleAm32EscBase);
  // Set TELEM_RATE 10 and save; set DEBUG_RATE 5 without saving; restart.
  ASSERT_TRUE((b.call<dronecan::GetSetRequest, dronecan::GetSetResponse>(
      esc0, set_integer("TELEM_RATE", 10))));
  dronecan::ExecuteOpcodeRequest save;
  const auto saved =
      b.call<dronecan::ExecuteOpcodeRequest, dronecan::ExecuteOpcodeResponse>(esc0, save);
  ASSERT_TRUE(saved);
  EXPECT_TRUE(saved->ok);
  ASSERT_TRUE((b.call<dronecan::GetSetRequest, dronecan::GetSetResponse>(
      esc0, set_integer("DEBUG_RATE", 5))));
  const std::uint64_t restart_at = b.now;
  // AM32 resets at once and does not answer; it comes back by allocation, same unique ID.
  b.request(esc0, dronecan::RestartNodeRequest{});
  b.run(0.02);
  EXPECT_FALSE((b.response<dronecan::RestartNodeResponse>(esc0, 0)));
  EXPECT_EQ(b.id_of(emulator::kRoleAm32EscBase), 0);
  const double back = b.allocate();
  EXPECT_LT(back, 10.0);
  EXPECT_EQ(b.id_of(emulator::kRoleAm32EscBase), esc0);  // the allocator's table
  EXPECT_EQ(b.nodes->counters().restarts, 1u);
  // Silent meanwhile but for Allocation; uptime from 0 again.
  const std::uint64_t reallocated = b.now;
  for (const auto& s : b.seen) {
    if (s.t_us > restart_at + 1000 && s.t_us < reallocated && s.source == esc0) {
      ADD_FAILURE() << "node " << int(esc0) << " sent type " << s.type << " while restarting";
    }
  }
  b.run(1.1);
  for (const auto& s : b.seen) {
    if (s.t_us > reallocated && s.source == esc0 && s.type == dronecan::NodeStatus::kType.id) {
      dronecan::NodeStatus st;
      ASSERT_EQ(dronecan::decode(s.payload, st), dronecan::DecodeStatus::kOk);
      EXPECT_LE(st.uptime_sec, static_cast<std::uint32_t>((s.t_us - restart_at) / 1'000'000 + 1));
    }
  }
  auto r =
      b.call<dronecan::GetSetRequest, dronecan::GetSetResponse>(esc0, get_by_name("TELEM_RATE"));
  ASSERT_TRUE(r);
  EXPECT_EQ(r->value.integer_value, 10);  // saved
  r = b.call<dronecan::GetSetRequest, dronecan::GetSetResponse>(esc0, get_by_name("DEBUG_RATE"));
  ASSERT_TRUE(r);
  EXPECT_EQ(r->value.integer_value, 0);  // not saved: lost
  // Erase: the firmware defaults, ESC_INDEX 0 included.
  dronecan::ExecuteOpcodeRequest erase;
  erase.opcode = dronecan::ExecuteOpcodeRequest::kOpcodeErase;
  const auto erased =
      b.call<dronecan::ExecuteOpcodeRequest, dronecan::ExecuteOpcodeResponse>(esc0, erase);
  ASSERT_TRUE(erased);
  EXPECT_TRUE(erased->ok);
  EXPECT_EQ(shared.get(emulator::emulated_unique_id(emulator::kRoleAm32EscBase), "TELEM_RATE"), 25);

  // AP_Periph: answers ok, reboots 1 s later.
  Bench p(NodeProfile::kApPeriph);
  p.allocate();
  const std::uint8_t imu = p.id_of(emulator::kRoleApPeriphImu);
  const std::uint8_t tid = p.request(imu, dronecan::RestartNodeRequest{});
  p.run(0.5);
  const auto ok = p.response<dronecan::RestartNodeResponse>(imu, tid);
  ASSERT_TRUE(ok);
  EXPECT_TRUE(ok->ok);
  EXPECT_EQ(p.id_of(emulator::kRoleApPeriphImu), imu);  // still running
  p.run(0.6);
  EXPECT_EQ(p.id_of(emulator::kRoleApPeriphImu), 0);  // rebooted
  p.allocate();
  EXPECT_EQ(p.id_of(emulator::kRoleApPeriphImu), imu);
}

TEST(FirmwareNodes, SavedParametersPersistInTheStateFile) {
  const auto path =
      (std::filesystem::temp_directory_path() / "axisbench-test-emulator-state.txt").string();
  std::filesystem::remove(path);
  {
    emulator::NodeParamStore file(path);
    Bench b(NodeProfile::kApPeriph, {}, true, &file);
    b.allocate();
    ASSERT_TRUE((b.call<dronecan::GetSetRequest, dronecan::GetSetResponse>(
        b.id_of(emulator::kRoleApPeriphEsc), set_integer("ESC_CMD_TIMO", 150))));
  }
  emulator::NodeParamStore again(path);
  EXPECT_EQ(again.get(emulator::emulated_unique_id(emulator::kRoleApPeriphEsc), "ESC_CMD_TIMO"),
            150);
  // The boards' power records are in the file too (lowercase names).
  EXPECT_EQ(again.get(emulator::emulated_unique_id(emulator::kRoleApPeriphEsc), "ram.ESC_CMD_TIMO"),
            150);
  EXPECT_TRUE(again.get(emulator::emulated_unique_id(emulator::kRoleApPeriphImu), "power.node_id"));
  std::size_t lines = 0;
  {
    std::ifstream in(path);
    for (std::string line; std::getline(in, line);) ++lines;
  }
  {
    std::ofstream bad(path, std::ios::app);
    bad << "not a line\n";
  }
  try {
    emulator::NodeParamStore broken(path);
    ADD_FAILURE() << "a malformed line was taken";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("line " + std::to_string(lines + 1)), std::string::npos)
        << e.what();
  }
  std::filesystem::remove(path);
}

TEST(FirmwareNodes, FaultsRestartHealthAndRefusal) {
  emulator::RigParams rig_params;
  const auto pf = emulator::apply_faults(
      {emulator::parse_fault("node-restart:esc@8"),
       emulator::parse_fault("node-health:imu:error@3"), emulator::parse_fault("esc-refuse:1@20")},
      rig_params);
  Bench b(NodeProfile::kAm32, pf.bus);
  b.allocate();
  ASSERT_LT(b.now, 6'000'000u);
  const std::uint8_t imu = b.id_of(emulator::kRoleApPeriphImu);
  const std::uint8_t esc1 = b.id_of(emulator::kRoleAm32EscBase + 1);
  dronecan::ArmingStatus armed;
  armed.status = dronecan::ArmingStatus::kStatusFullyArmed;
  int tick = 0;
  std::array<std::int16_t, 4> raw{0, 0, 0, 0};
  auto commanding = [&] {
    if (++tick % 5 == 0) b.command(raw);
    if (tick % 500 == 0) b.broadcast(armed);
  };
  auto run_to = [&](double t_s) { b.run(t_s - static_cast<double>(b.now) * 1e-6, commanding); };
  b.broadcast(armed);
  run_to(6.5);  // zeros: the ESCs arm themselves
  raw = {2000, 2000, 0, 0};
  run_to(7.99);
  EXPECT_EQ(b.nodes->applied_raw()[1], 2000);
  // Health from 3 s on, in the IMU's NodeStatus.
  std::size_t statuses = 0;
  for (const auto& s : b.seen) {
    if (s.source != imu || s.type != dronecan::NodeStatus::kType.id) continue;
    dronecan::NodeStatus st;
    ASSERT_EQ(dronecan::decode(s.payload, st), dronecan::DecodeStatus::kOk);
    ++statuses;
    EXPECT_EQ(st.health, s.t_us >= 3'000'000 ? dronecan::NodeStatus::kHealthError
                                             : dronecan::NodeStatus::kHealthOk);
  }
  EXPECT_GE(statuses, 3u);
  // 8 s: the ESCs restart, lose their ID and their arming: zero thrust at once.
  run_to(8.02);
  EXPECT_EQ(b.id_of(emulator::kRoleAm32EscBase + 1), 0);
  EXPECT_EQ(b.nodes->applied_raw()[1], 0);
  EXPECT_EQ(b.nodes->counters().restarts, 2u);
  while (!b.all_allocated() && b.now < 16'000'000) b.run(0.001, commanding);
  ASSERT_TRUE(b.all_allocated());
  EXPECT_EQ(b.id_of(emulator::kRoleAm32EscBase + 1), esc1);
  // Still zero: commanded non-zero since its boot, it never saw its second of zeros.
  b.run(0.5, commanding);
  EXPECT_EQ(b.nodes->applied_raw()[1], 0);
  raw = {0, 0, 0, 0};
  b.run(1.2, commanding);
  raw = {2000, 2000, 0, 0};
  run_to(19.9);
  EXPECT_EQ(b.nodes->applied_raw()[1], 2000);
  // From 20 s ESC 1 refuses: zero output, Status keeps coming, rpm falls to 0.
  run_to(21.0);
  EXPECT_EQ(b.nodes->applied_raw()[1], 0);
  EXPECT_EQ(b.nodes->applied_raw()[0], 2000);
  EXPECT_GT(b.count(TransferKind::kMessage, dronecan::EscStatus::kType.id, esc1, 20'500'000), 10u);
  const auto& last = *std::find_if(b.seen.rbegin(), b.seen.rend(), [&](const Seen& s) {
    return s.source == esc1 && s.type == dronecan::EscStatus::kType.id;
  });
  dronecan::EscStatus st;
  ASSERT_EQ(dronecan::decode(last.payload, st), dronecan::DecodeStatus::kOk);
  EXPECT_EQ(st.rpm, 0);
}

TEST(FirmwareNodes, StaticProfileTakesTheNewFaults) {
  emulator::RigParams rig_params;
  const auto pf = emulator::apply_faults({emulator::parse_fault("esc-refuse:0@1"),
                                          emulator::parse_fault("node-health:esc:warning@0.5"),
                                          emulator::parse_fault("node-restart:imu@1")},
                                         rig_params);
  Bench b(NodeProfile::kStatic, pf.bus);
  b.allocating = false;
  int tick = 0;
  auto commanding = [&] {
    if (++tick % 5 == 0) b.command({2000, 2000, 0, 0});
  };
  b.run(0.9, commanding);
  EXPECT_EQ(b.nodes->applied_raw()[0], 2000);
  b.run(0.2, commanding);
  EXPECT_EQ(b.nodes->applied_raw()[0], 0);
  EXPECT_EQ(b.nodes->applied_raw()[1], 2000);
  // The IMU is silent for 1 s from 1 s.
  EXPECT_EQ(
      b.count(TransferKind::kMessage, dronecan::RawImu::kType.id, b.params.imu_node_id, 1'005'000),
      0u);
  b.run(1.0, commanding);
  EXPECT_GT(
      b.count(TransferKind::kMessage, dronecan::RawImu::kType.id, b.params.imu_node_id, 2'001'000),
      10u);
  for (const auto& s : b.seen) {
    if (s.type != dronecan::NodeStatus::kType.id) continue;
    dronecan::NodeStatus st;
    ASSERT_EQ(dronecan::decode(s.payload, st), dronecan::DecodeStatus::kOk);
    if (s.source == b.params.esc_node_ids[0] && s.t_us > 600'000) {
      EXPECT_EQ(st.health, dronecan::NodeStatus::kHealthWarning);
    }
    if (s.source == b.params.imu_node_id && s.t_us > 2'000'000) {
      EXPECT_LE(st.uptime_sec, 1u);
    }
  }
}

TEST(FirmwareNodes, FaultSpecsParse) {
  auto f = emulator::parse_fault("node-restart:imu@2.5");
  EXPECT_EQ(f.kind, emulator::FaultSpec::Kind::kNodeRestart);
  EXPECT_EQ(f.value, emulator::FaultSpec::kTargetImu);
  EXPECT_DOUBLE_EQ(f.at_s, 2.5);
  f = emulator::parse_fault("node-health:esc:critical@1");
  EXPECT_EQ(f.kind, emulator::FaultSpec::Kind::kNodeHealth);
  EXPECT_EQ(f.value, emulator::FaultSpec::kTargetEsc);
  EXPECT_EQ(f.level, 3);
  f = emulator::parse_fault("esc-refuse:3@0");
  EXPECT_EQ(f.kind, emulator::FaultSpec::Kind::kEscRefuse);
  EXPECT_EQ(f.value, 3.0);
  EXPECT_TRUE(emulator::is_bus_fault(f.kind));
  EXPECT_TRUE(emulator::has_start_time(f.kind));
  for (const char* bad :
       {"node-restart:gps@1", "node-restart:imu", "node-health:imu@1", "node-health:imu:bad@1",
        "esc-refuse:32@1", "esc-refuse:1.5@1", "esc-refuse:1@-1", "node-restart"}) {
    try {
      emulator::parse_fault(bad);
      ADD_FAILURE() << bad << " was accepted";
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(bad), std::string::npos) << e.what();
    }
  }
}

// ---------------------------------------------------------------------------------------------
// Boards that stay powered, the AP_Periph quirk, the 2025 firmware facts.

constexpr std::uint64_t kWallUs = 1'750'000'000'000'000ULL;  // a Unix time in 2025

emulator::EmulatorOptions powered(NodeProfile profile, emulator::NodeParamStore& store,
                                  std::uint64_t wall_us, bool keep = true) {
  emulator::EmulatorOptions o;
  o.profile = profile;
  o.store = &store;
  o.keep_powered = keep;
  o.wall_clock_us = wall_us;
  return o;
}

std::size_t allocation_requests(const Bench& b) {
  return b.count(TransferKind::kAnonymousMessage, dronecan::Allocation::kType.id, 0);
}

std::uint32_t last_uptime(const Bench& b, std::uint8_t node) {
  std::uint32_t up = 0;
  for (const auto& s : b.seen) {
    if (s.source != node || s.type != dronecan::NodeStatus::kType.id) continue;
    dronecan::NodeStatus st;
    EXPECT_EQ(dronecan::decode(s.payload, st), dronecan::DecodeStatus::kOk);
    up = st.uptime_sec;
  }
  return up;
}

TEST(FirmwareNodes, KeptPoweredBoardsKeepTheirIdUptimeAndRamAcrossEmulators) {
  for (const auto profile : {NodeProfile::kApPeriph, NodeProfile::kAm32}) {
    emulator::NodeParamStore store;
    std::map<std::uint8_t, std::uint8_t> ids;
    const std::uint8_t esc_role =
        profile == NodeProfile::kAm32 ? emulator::kRoleAm32EscBase : emulator::kRoleApPeriphEsc;
    {
      Bench first(powered(profile, store, kWallUs));
      first.allocate();
      for (const auto& n : first.nodes->nodes()) {
        EXPECT_FALSE(n.restored);
        ids[n.role] = n.node_id;
      }
      if (profile == NodeProfile::kAm32) {
        // A set not saved: in RAM only, and RAM survives while powered.
        ASSERT_TRUE((first.call<dronecan::GetSetRequest, dronecan::GetSetResponse>(
            ids[esc_role], set_integer("DEBUG_RATE", 5))));
      }
      first.run(2.0);
    }
    // The next command, 100 s of wall clock later: the boards are running, not booting.
    Bench next(powered(profile, store, kWallUs + 100'000'000));
    for (const auto& n : next.nodes->nodes()) {
      EXPECT_TRUE(n.restored) << n.name;
      EXPECT_EQ(n.node_id, ids[n.role]) << n.name;
    }
    EXPECT_EQ(next.nodes->counters().restored, next.nodes->nodes().size());
    next.run(3.0);
    EXPECT_EQ(allocation_requests(next), 0u);
    EXPECT_EQ(next.nodes->counters().allocation_requests, 0u);
    const std::uint8_t imu = ids[emulator::kRoleApPeriphImu];
    EXPECT_GT(next.count(TransferKind::kMessage, dronecan::RawImu::kType.id, imu), 500u);
    // Uptime continues: wall clock now minus the boot time (the first emulator booted them at
    // kWallUs), 100 s and more.
    EXPECT_GE(last_uptime(next, imu), 102u);
    EXPECT_LE(last_uptime(next, imu), 104u);
    EXPECT_GE(last_uptime(next, ids[esc_role]), 102u);
    for (const auto& s : next.seen) {
      if (s.type != dronecan::NodeStatus::kType.id) continue;
      dronecan::NodeStatus st;
      ASSERT_EQ(dronecan::decode(s.payload, st), dronecan::DecodeStatus::kOk);
      EXPECT_EQ(st.mode, dronecan::NodeStatus::kModeOperational);
    }
    if (profile == NodeProfile::kAm32) {
      const auto r = next.call<dronecan::GetSetRequest, dronecan::GetSetResponse>(
          ids[esc_role], get_by_name("DEBUG_RATE"));
      ASSERT_TRUE(r);
      EXPECT_EQ(r->value.integer_value, 5);  // RAM kept; not saved, so lost at the next boot
    }
  }
}

TEST(FirmwareNodes, RestoredBoardsStartSafeAndUptimeNeverUnderflows) {
  emulator::NodeParamStore store;
  {
    Bench first(powered(NodeProfile::kApPeriph, store, kWallUs));
    first.allocate();
    dronecan::SafetyState off;
    off.status = dronecan::SafetyState::kStatusSafetyOff;
    first.broadcast(off);
    first.command({2000, 2000, 0, 0});
    first.run(0.05);
    ASSERT_EQ(first.nodes->applied_raw()[0], 2000);
  }
  // A wall clock before the recorded boot (a clock stepped back): uptime 0, not 2^64 us.
  Bench next(powered(NodeProfile::kApPeriph, store, kWallUs - 5'000'000));
  next.command({2000, 2000, 0, 0});
  next.run(2.0);
  EXPECT_EQ(next.nodes->applied_raw()[0], 0);  // safety on again after the last command
  EXPECT_LE(last_uptime(next, next.id_of(emulator::kRoleApPeriphImu)), 2u);
}

TEST(FirmwareNodes, BoardsBootWithoutKeepPoweredOnRestartAndOnPowerCycle) {
  emulator::NodeParamStore store;
  std::uint8_t imu = 0;
  {
    Bench first(powered(NodeProfile::kApPeriph, store, kWallUs));
    first.allocate();
    imu = first.id_of(emulator::kRoleApPeriphImu);
  }
  {
    // keep_powered false (plant-emulator --state, a new process): a power-on.
    Bench cold(powered(NodeProfile::kApPeriph, store, kWallUs + 10'000'000, false));
    for (const auto& n : cold.nodes->nodes()) {
      EXPECT_FALSE(n.restored);
      EXPECT_EQ(n.node_id, 0);
    }
    cold.allocating = false;
    cold.run(1.0);
    EXPECT_GT(allocation_requests(cold), 0u);
  }
  // Powered again (a record from the cold run: it was still asking): it keeps asking.
  {
    Bench still(powered(NodeProfile::kApPeriph, store, kWallUs + 20'000'000));
    EXPECT_EQ(still.id_of(emulator::kRoleApPeriphImu), 0);
    still.allocate();
    imu = still.id_of(emulator::kRoleApPeriphImu);
  }
  {
    // RestartNode on a restored board: it boots, asks again, uptime from 0.
    Bench next(powered(NodeProfile::kApPeriph, store, kWallUs + 30'000'000));
    ASSERT_EQ(next.id_of(emulator::kRoleApPeriphImu), imu);
    next.request(imu, dronecan::RestartNodeRequest{});
    next.run(1.1);
    EXPECT_EQ(next.id_of(emulator::kRoleApPeriphImu), 0);
    next.allocate();
    EXPECT_GT(allocation_requests(next), 0u);
    imu = next.id_of(emulator::kRoleApPeriphImu);
    const std::uint64_t after = next.now;
    next.run(1.5);
    std::uint32_t up = 99;
    for (const auto& s : next.seen) {
      if (s.t_us <= after || s.source != imu || s.type != dronecan::NodeStatus::kType.id) continue;
      dronecan::NodeStatus st;
      ASSERT_EQ(dronecan::decode(s.payload, st), dronecan::DecodeStatus::kOk);
      up = std::min(up, st.uptime_sec);
    }
    EXPECT_LT(up, 10u);
  }
  // power-cycle@1: every board boots.
  emulator::RigParams rig_params;
  const auto pf = emulator::apply_faults({emulator::parse_fault("power-cycle@1")}, rig_params);
  Bench cycled(powered(NodeProfile::kApPeriph, store, kWallUs + 40'000'000), pf.bus);
  cycled.allocating = false;
  cycled.run(0.9);
  EXPECT_EQ(allocation_requests(cycled), 0u);
  EXPECT_NE(cycled.id_of(emulator::kRoleApPeriphEsc), 0);
  cycled.run(0.2);
  EXPECT_EQ(cycled.id_of(emulator::kRoleApPeriphEsc), 0);
  EXPECT_EQ(cycled.id_of(emulator::kRoleApPeriphImu), 0);
  EXPECT_EQ(cycled.nodes->counters().restarts, 2u);
  cycled.run(1.0);
  EXPECT_GT(allocation_requests(cycled), 0u);
}

TEST(FirmwareNodes, PowerCycleParsesAndActsOnTheStaticNodes) {
  const auto f = emulator::parse_fault("power-cycle@2.5");
  EXPECT_EQ(f.kind, emulator::FaultSpec::Kind::kPowerCycle);
  EXPECT_DOUBLE_EQ(f.at_s, 2.5);
  EXPECT_TRUE(emulator::is_bus_fault(f.kind));
  EXPECT_TRUE(emulator::has_start_time(f.kind));
  EXPECT_NE(emulator::fault_spec_forms().find("power-cycle@T"), std::string_view::npos);
  EXPECT_NE(emulator::bus_fault_names().find("power-cycle"), std::string_view::npos);
  for (const char* bad : {"power-cycle", "power-cycle@", "power-cycle@-1", "power-cycle@x"}) {
    EXPECT_THROW(emulator::parse_fault(bad), std::invalid_argument) << bad;
  }
  emulator::RigParams rig_params;
  const auto pf = emulator::apply_faults({emulator::parse_fault("power-cycle@1")}, rig_params);
  EXPECT_DOUBLE_EQ(pf.bus.power_cycle_at_s, 1.0);
  Bench b(NodeProfile::kStatic, pf.bus);
  b.allocating = false;
  b.run(1.5);
  EXPECT_EQ(b.nodes->counters().restarts, 2u);  // as node-restart of both
  EXPECT_EQ(
      b.count(TransferKind::kMessage, dronecan::RawImu::kType.id, b.params.imu_node_id, 1'005'000),
      0u);
}

TEST(FirmwareNodes, StorePowerRecordsAreReservedAndSurviveAnErase) {
  emulator::NodeParamStore store;
  const auto id = emulator::emulated_unique_id(emulator::kRoleApPeriphEsc);
  store.set(id, "ESC_CMD_TIMO", 150);
  const std::vector<std::pair<std::string, std::int64_t>> record{{"power.node_id", 30},
                                                                 {"ram.ESC_CMD_TIMO", 150}};
  store.set_all(id, record);
  EXPECT_TRUE(emulator::NodeParamStore::is_power_record("power.node_id"));
  EXPECT_FALSE(emulator::NodeParamStore::is_power_record("CAN_NODE"));
  store.erase_parameters(id);
  EXPECT_FALSE(store.get(id, "ESC_CMD_TIMO"));
  EXPECT_EQ(store.get(id, "power.node_id"), 30);
  EXPECT_EQ(store.get(id, "ram.ESC_CMD_TIMO"), 150);
}

// [periph-can]: an allocated AP_Periph board answers every single-frame Allocation with a
// GetNodeInfo response to its source, with its transfer ID and priority.
TEST(FirmwareNodes, ApPeriphAnswersAllocationMessagesWithGetNodeInfo) {
  Bench b(NodeProfile::kApPeriph);
  b.allocate();
  const std::uint8_t imu = b.id_of(emulator::kRoleApPeriphImu);
  const std::uint8_t esc = b.id_of(emulator::kRoleApPeriphEsc);
  b.allocating = false;
  b.run(0.1);
  b.frames.clear();
  b.seen.clear();
  // (During the allocation the first board allocated answered the other's requests already.)
  const auto base = b.nodes->counters().allocation_quirk_responses;
  // An anonymous allocatee's first-stage request, transfer ID 5: the response goes to node 0.
  dronecan::Allocation request;
  request.first_part_of_unique_id = true;
  request.unique_id_count = 6;
  std::array<std::uint8_t, dronecan::Allocation::kMaxEncodedSize> buffer;
  auto size = dronecan::encode(request, buffer);
  can::CanFrame frame;
  ASSERT_EQ(dronecan::make_anonymous_frame(dronecan::Allocation::kType, dronecan::kPriorityLow, 5,
                                           std::span(buffer.data(), *size), b.now, frame),
            dronecan::SplitStatus::kOk);
  ASSERT_EQ(b.bench_end->send(frame), transport::TxStatus::kOk);
  b.run(0.01);
  std::map<std::uint8_t, std::size_t> ends;  // source -> end-of-transfer frames
  for (const auto& f : b.frames) {
    const bool service = (f.id >> 7U) & 1U;
    if (!service || ((f.id >> 16U) & 0xFFU) != dronecan::GetNodeInfoRequest::kType.id) continue;
    EXPECT_EQ((f.id >> 15U) & 1U, 0u);               // a response
    EXPECT_EQ((f.id >> 8U) & 0x7FU, 0u);             // to node 0
    EXPECT_EQ(f.id >> 24U, dronecan::kPriorityLow);  // the message's priority
    EXPECT_EQ(f.data[f.dlc - 1U] & 0x1FU, 5u);       // its transfer ID
    if ((f.data[f.dlc - 1U] & 0x40U) != 0) ++ends[static_cast<std::uint8_t>(f.id & 0x7FU)];
  }
  EXPECT_EQ(ends[imu], 1u);
  EXPECT_EQ(ends[esc], 1u);
  EXPECT_EQ(b.nodes->counters().allocation_quirk_responses - base, 2u);
  // An allocator's single-frame answer (6 unique-ID bytes) from the bench: a GetNodeInfo
  // response to the bench, which decodes as one.
  dronecan::Allocation answer;
  answer.unique_id_count = 6;
  b.broadcast(answer);
  b.run(0.01);
  std::size_t to_bench = 0;
  for (const auto& s : b.seen) {
    if (s.kind != TransferKind::kServiceResponse ||
        s.type != dronecan::GetNodeInfoRequest::kType.id)
      continue;
    dronecan::GetNodeInfoResponse r;
    ASSERT_EQ(dronecan::decode(s.payload, r), dronecan::DecodeStatus::kOk);
    EXPECT_EQ(r.hardware_version.unique_id,
              emulator::emulated_unique_id(s.source == imu ? emulator::kRoleApPeriphImu
                                                           : emulator::kRoleApPeriphEsc));
    ++to_bench;
  }
  EXPECT_EQ(to_bench, 2u);
  // A multi-frame answer (16 bytes): its CRC, checked with GetNodeInfo's signature, fails.
  answer.unique_id_count = 16;
  b.broadcast(answer);
  answer.unique_id_count = 12;
  b.broadcast(answer);
  b.run(0.01);
  EXPECT_EQ(b.nodes->counters().allocation_quirk_responses - base, 4u);
  // AM32 checks the transfer kind: only the (AP_Periph) IMU board answers.
  Bench a(NodeProfile::kAm32);
  a.allocate();
  a.allocating = false;
  a.run(0.1);
  const auto before = a.nodes->counters().allocation_quirk_responses;
  answer.unique_id_count = 6;
  a.broadcast(answer);
  a.run(0.01);
  EXPECT_EQ(a.nodes->counters().allocation_quirk_responses - before, 1u);
}

// [periph-main]: no IMU thread without INS_SAMPLE_RATE; [periph-imu25]: the rate follows it.
TEST(FirmwareNodes, RawImuOnlyWithInsSampleRate) {
  Bench b(NodeProfile::kApPeriph);
  b.allocate();
  const std::uint8_t imu = b.id_of(emulator::kRoleApPeriphImu);
  auto r = b.call<dronecan::GetSetRequest, dronecan::GetSetResponse>(
      imu, get_by_name("INS_SAMPLE_RATE"));
  ASSERT_TRUE(r);
  EXPECT_EQ(r->value.integer_value, 200);  // commissioned: the rig's IMU rate
  // 100 Hz: read on every loop of the thread, at once.
  ASSERT_TRUE((b.call<dronecan::GetSetRequest, dronecan::GetSetResponse>(
      imu, set_integer("INS_SAMPLE_RATE", 100))));
  std::uint64_t from = b.now;
  b.run(2.0);
  EXPECT_NEAR(
      static_cast<double>(b.count(TransferKind::kMessage, dronecan::RawImu::kType.id, imu, from)),
      200.0, 3.0);
  // Erased (firmware default 0) and restarted: no RawIMU at all.
  dronecan::ExecuteOpcodeRequest erase;
  erase.opcode = dronecan::ExecuteOpcodeRequest::kOpcodeErase;
  ASSERT_TRUE(
      (b.call<dronecan::ExecuteOpcodeRequest, dronecan::ExecuteOpcodeResponse>(imu, erase)));
  b.request(imu, dronecan::RestartNodeRequest{});
  b.run(1.1);
  b.allocate();
  from = b.now;
  b.run(2.0);
  EXPECT_EQ(b.count(TransferKind::kMessage, dronecan::RawImu::kType.id, imu, from), 0u);
  EXPECT_GT(b.count(TransferKind::kMessage, dronecan::NodeStatus::kType.id, imu, from), 0u);
}

TEST(FirmwareNodes, ApPeriphNodeStatusAndGetNodeInfoFacts) {
  Bench b(NodeProfile::kApPeriph);
  b.allocate();
  const std::uint64_t allocated = b.now;
  b.run(2.5);
  for (const std::uint8_t role : {emulator::kRoleApPeriphImu, emulator::kRoleApPeriphEsc}) {
    const std::uint8_t id = b.id_of(role);
    bool first = true;
    for (const auto& s : b.seen) {
      if (s.t_us <= allocated || s.source != id || s.type != dronecan::NodeStatus::kType.id)
        continue;
      dronecan::NodeStatus st;
      ASSERT_EQ(dronecan::decode(s.payload, st), dronecan::DecodeStatus::kOk);
      if (first) {
        EXPECT_EQ(st.mode, dronecan::NodeStatus::kModeOperational);
      }
      EXPECT_EQ(st.vendor_specific_status_code, 65535);
      first = false;
    }
    EXPECT_FALSE(first);
    const auto r = b.call<dronecan::GetNodeInfoRequest, dronecan::GetNodeInfoResponse>(
        id, dronecan::GetNodeInfoRequest{});
    ASSERT_TRUE(r);
    EXPECT_EQ(r->software_version.optional_field_flags, 3);
    EXPECT_EQ(r->software_version.vcs_commit, 0x098928a0U);
    EXPECT_EQ(r->software_version.image_crc, 0x415842454d553238ULL);
    EXPECT_EQ(r->hardware_version.major, 0);
    EXPECT_EQ(r->hardware_version.minor, 100);  // APJ_BOARD_ID 100
    EXPECT_EQ(r->name_view().size(), 33u);
    EXPECT_EQ(r->name_view(), role == emulator::kRoleApPeriphImu
                                  ? "org.ardupilot.AXBEMU_periph_imu_1"
                                  : "org.ardupilot.AXBEMU_periph_esc_1");
  }
}

// [periph-par2] load_parameters(): a FORMAT_VERSION other than 2 wipes every parameter at the
// next boot, to the firmware defaults (not the commissioning).
TEST(FirmwareNodes, ApPeriphFormatVersionWipesAtBoot) {
  Bench b(NodeProfile::kApPeriph);
  b.allocate();
  const std::uint8_t esc = b.id_of(emulator::kRoleApPeriphEsc);
  auto r =
      b.call<dronecan::GetSetRequest, dronecan::GetSetResponse>(esc, get_by_name("FORMAT_VERSION"));
  ASSERT_TRUE(r);
  EXPECT_EQ(r->value.integer_value, 2);
  ASSERT_TRUE((b.call<dronecan::GetSetRequest, dronecan::GetSetResponse>(
      esc, set_integer("ESC_CMD_TIMO", 150))));
  ASSERT_TRUE((b.call<dronecan::GetSetRequest, dronecan::GetSetResponse>(
      esc, set_integer("FORMAT_VERSION", 1))));
  // Nothing happens until the boot.
  r = b.call<dronecan::GetSetRequest, dronecan::GetSetResponse>(esc, get_by_name("OUT1_FUNCTION"));
  ASSERT_TRUE(r);
  EXPECT_EQ(r->value.integer_value, 33);
  b.request(esc, dronecan::RestartNodeRequest{});
  b.run(1.1);
  b.allocate();
  const std::uint8_t esc2 = b.id_of(emulator::kRoleApPeriphEsc);
  for (const auto& [name, expected] : std::vector<std::pair<std::string, std::int64_t>>{
           {"FORMAT_VERSION", 2}, {"OUT1_FUNCTION", 51}, {"ESC_CMD_TIMO", 200}}) {
    r = b.call<dronecan::GetSetRequest, dronecan::GetSetResponse>(esc2, get_by_name(name));
    ASSERT_TRUE(r) << name;
    EXPECT_EQ(r->value.integer_value, expected) << name;
  }
  EXPECT_EQ(b.store.get(emulator::emulated_unique_id(emulator::kRoleApPeriphEsc), "FORMAT_VERSION"),
            2);
  // The IMU board kept its parameters.
  r = b.call<dronecan::GetSetRequest, dronecan::GetSetResponse>(b.id_of(emulator::kRoleApPeriphImu),
                                                                get_by_name("INS_SAMPLE_RATE"));
  ASSERT_TRUE(r);
  EXPECT_EQ(r->value.integer_value, 200);
}

// Cold bus to "every node has its ID", over seeds, and the emulated nodes' own bus load once
// they run (RawCommand at 400 Hz, SafetyState/ArmingStatus at 2 Hz from the test bench), as
// properties for the report; bounded so that a regression fails.
TEST(FirmwareNodes, AllocationTimeAndBusLoadFromAColdBus) {
  for (const auto profile : {NodeProfile::kApPeriph, NodeProfile::kAm32}) {
    double worst = 0.0, sum = 0.0;
    constexpr int kSeeds = 8;
    double load = 0.0;
    for (int seed = 1; seed <= kSeeds; ++seed) {
      Bench b(profile);
      b.nodes = std::make_unique<emulator::EmulatedRigNodes>(
          b.rig, b.params, *b.rig_end, emulator::BusFaults{}, static_cast<std::uint64_t>(seed), 0,
          emulator::EmulatorOptions{profile, true, &b.store});
      const double took = b.allocate();
      worst = std::max(worst, took);
      sum += took;
      if (seed != 1) continue;
      dronecan::SafetyState off;
      off.status = dronecan::SafetyState::kStatusSafetyOff;
      dronecan::ArmingStatus armed;
      armed.status = dronecan::ArmingStatus::kStatusFullyArmed;
      int tick = 0;
      b.run(2.0, [&] {
        if (++tick % 500 == 0) {
          b.broadcast(off);
          b.broadcast(armed);
        }
      });
      const auto frames_before = b.nodes->counters().frames_sent;
      b.run(5.0, [&] {
        if (++tick % 500 == 0) {
          b.broadcast(off);
          b.broadcast(armed);
        }
        if (tick % 5 == 0 || tick % 5 == 2 || tick % 5 == 4) b.command({1500, 1500, 0, 0});
      });
      const auto frames = b.nodes->counters().frames_sent - frames_before;
      // Worst-case stuffed bits of a full 8-byte frame: an upper bound on the nodes' load.
      const std::uint64_t bits = frames * transport::frame_bits(8);
      load = static_cast<double>(bits) / 5.0 / 1e6;
      RecordProperty(std::string(emulator::to_string(profile)) + "_frames_per_s",
                     std::to_string(static_cast<double>(frames) / 5.0));
    }
    RecordProperty(std::string(emulator::to_string(profile)) + "_allocation_mean_s",
                   std::to_string(sum / kSeeds));
    RecordProperty(std::string(emulator::to_string(profile)) + "_allocation_worst_s",
                   std::to_string(worst));
    RecordProperty(std::string(emulator::to_string(profile)) + "_load_upper_bound",
                   std::to_string(load));
    EXPECT_LT(worst, 15.0);
    EXPECT_LT(load, 0.6);
  }
}

// ---------------------------------------------------------------------------------------------
// The IMU board's sensor broadcasts (plant_emulator/src/periph_sensors.cpp).
//
// Expected bytes worked out by hand from the DSDL layouts (periph_sensors.hpp): DSDL writes each
// field at the next bit, no alignment; a field of N bits goes out as its bytes from the least
// significant on, each byte most significant bit first, and a last partial byte contributes its
// N % 8 low bits (the bits.hpp rule); the payload is zero-padded to a byte. float32 is the IEEE
// bit pattern (little-endian bytes); float16 as libcanard rounds it. The same values were
// cross-checked once with pydronecan (dronecan/pydronecan@08cda37a, Message._pack(tao=True)),
// which gave these bytes exactly.

using Bytes = std::vector<std::uint8_t>;

template <class Msg>
Bytes encoded(const Msg& msg) {
  std::array<std::uint8_t, Msg::kMaxEncodedSize> buffer{};
  const auto size = emulator::periph::encode(msg, buffer);
  EXPECT_TRUE(size.has_value());
  return {buffer.begin(), buffer.begin() + static_cast<std::ptrdiff_t>(size.value_or(0))};
}

TEST(PeriphSensors, MagneticFieldStrengthHasNoCovarianceLength) {
  // float16: 0.25 = 2^-2: exponent 13 -> 0x3400; 0.4375 = 1.75 * 2^-2: 0x3400 | 0.75 * 1024 =
  // 0x3700; each little-endian. The covariance is the last field: tail array optimisation, no
  // length prefix, so an empty one is nothing and the payload is 48 bits.
  emulator::periph::MagneticFieldStrength board{{0.25F, 0.0F, 0.4375F}, {}, 0};
  EXPECT_EQ(encoded(board), (Bytes{0x00, 0x34, 0x00, 0x00, 0x00, 0x37}));
  // -1.0 = 0xBC00, 0.5 = 0x3800; two covariance entries 1.0 = 0x3C00, 2.0 = 0x4000 follow with
  // no 4-bit count in front (which would have shifted them by 4 bits).
  emulator::periph::MagneticFieldStrength with_cov{{-1.0F, 0.5F, 0.0F}, {1.0F, 2.0F}, 2};
  EXPECT_EQ(encoded(with_cov), (Bytes{0x00, 0xBC, 0x00, 0x38, 0x00, 0x00, 0x00, 0x3C, 0x00, 0x40}));
  with_cov.covariance_count = 10;  // beyond float16[<=9]
  std::array<std::uint8_t, 32> buffer{};
  EXPECT_FALSE(emulator::periph::encode(with_cov, buffer));
}

TEST(PeriphSensors, StaticPressureIsFloat32AndTemperatureFloat16) {
  // 101325 needs 17 significant bits (float16 has 11 and ends at 65504): the DSDL has float32.
  // 101325 = 1.546 * 2^16: exponent 127 + 16 = 0x8F, mantissa 101325 * 2^7 - 2^23 = 0x45E680:
  // 0 10001111 1000101'1110'0110'1000'0000 = 0x47C5E680 -> 80 E6 C5 47; variance 0 -> 00 00,
  // 2.0 -> 0x4000.
  EXPECT_EQ(encoded(emulator::periph::StaticPressure{101325.0F, 0.0F}),
            (Bytes{0x80, 0xE6, 0xC5, 0x47, 0x00, 0x00}));
  EXPECT_EQ(encoded(emulator::periph::StaticPressure{101325.0F, 2.0F}),
            (Bytes{0x80, 0xE6, 0xC5, 0x47, 0x00, 0x40}));
  // 288.15 K = 1.1256 * 2^8: exponent 23 = 10111b, mantissa 0.1256 * 1024 = 128.6 -> 129 =
  // 0x081: 0 10111 0010000001 = 0x5C81 (288.25 K, the nearest float16) -> 81 5C; 0.5 -> 0x3800.
  EXPECT_EQ(encoded(emulator::periph::StaticTemperature{288.15F, 0.0F}),
            (Bytes{0x81, 0x5C, 0x00, 0x00}));
  EXPECT_EQ(encoded(emulator::periph::StaticTemperature{288.15F, 0.5F}),
            (Bytes{0x81, 0x5C, 0x00, 0x38}));
  std::array<std::uint8_t, 5> short_buffer{};
  EXPECT_FALSE(emulator::periph::encode(emulator::periph::StaticPressure{}, short_buffer));
}

TEST(PeriphSensors, Fix2LayoutWithCovarianceLengthAndNoEcef) {
  // What the board sends without a fix: timestamp (uint56, bytes 0-6) the uptime, everything
  // else 0 but the covariance length 6. Bit offsets: gnss_timestamp 56, gnss_time_standard 112,
  // void13 115, num_leap_seconds 128, longitude 136 (int37), latitude 173, height_ellipsoid 210
  // (int27), height_msl 237, ned_velocity 264 (3 x float32), sats_used 360 (uint6), status 366
  // (uint2), mode 368 (uint4), sub_mode 372 (uint6), covariance length 378 (6 bits: not the
  // last field), 6 x float16 384-479, pdop 480-495; ecef_position_velocity[<=1] is the last
  // field: empty and, with the tail array optimisation, no bits. 496 bits = 62 bytes. Byte 47
  // (bits 376-383) = sub_mode's 2 low bits 00, then the length 000110: 0x06.
  emulator::periph::Fix2 board;
  board.timestamp_us = 0x0123456789ABCDULL;
  board.covariance_count = 6;
  Bytes expected(62, 0x00);
  const Bytes stamp{0xCD, 0xAB, 0x89, 0x67, 0x45, 0x23, 0x01};
  std::copy(stamp.begin(), stamp.end(), expected.begin());
  expected[47] = 0x06;
  EXPECT_EQ(encoded(board), expected);

  // Every field set, the signed ones at their edges:
  //  0-6   timestamp 0x0123456789ABCD;  7-13 gnss_timestamp 0x11223344556677
  //  14    gnss_time_standard UTC 2 = 010, void13: 010'00000 = 0x40; 15 = 0x00
  //  16    num_leap_seconds 18 = 0x12
  //  17-20 longitude -1: 37 one bits (136-172): FF FF FF FF, then byte 21's top 5 bits
  //  21    11111 + latitude 0 (173-209) -> 0xF8; 22-25 0x00
  //  26    bits 208-209 latitude 00, height_ellipsoid -1 (27 ones, 210-236): 00'111111 = 0x3F
  //  27-28 FF FF; 29: bits 232-236 ones, then height_msl 1 from bit 237: its low byte 0x01 goes
  //        out MSB first at 237-244, so 11111'000 = 0xF8, 30 = 0000'1'000 = 0x08; 31-32 0x00
  //  33-44 ned_velocity 1.0 (0x3F800000), -0.5 (0xBF000000), 0: 00 00 80 3F 00 00 00 BF 0...
  //  45    sats_used 12 = 001100, status 3D_FIX = 11: 0x33
  //  46    mode RTK 2 = 0010, sub_mode RTK_FIXED 1 = 000001's top 4 bits 0000: 0x20
  //  47    sub_mode's low 2 bits 01, covariance length 2 = 000010: 01'000010 = 0x42
  //  48-51 covariance 1.0 = 0x3C00, 0.25 = 0x3400; 52-53 pdop 1.5 = 0x3E00. 54 bytes.
  emulator::periph::Fix2 rich;
  rich.timestamp_us = 0x0123456789ABCDULL;
  rich.gnss_timestamp_us = 0x11223344556677ULL;
  rich.gnss_time_standard = emulator::periph::Fix2::kTimeStandardUtc;
  rich.num_leap_seconds = 18;
  rich.longitude_deg_1e8 = -1;
  rich.latitude_deg_1e8 = 0;
  rich.height_ellipsoid_mm = -1;
  rich.height_msl_mm = 1;
  rich.ned_velocity = {1.0F, -0.5F, 0.0F};
  rich.sats_used = 12;
  rich.status = emulator::periph::Fix2::kStatus3dFix;
  rich.mode = 2;
  rich.sub_mode = 1;
  rich.covariance[0] = 1.0F;
  rich.covariance[1] = 0.25F;
  rich.covariance_count = 2;
  rich.pdop = 1.5F;
  EXPECT_EQ(encoded(rich), (Bytes{0xCD, 0xAB, 0x89, 0x67, 0x45, 0x23, 0x01, 0x77, 0x66, 0x55, 0x44,
                                  0x33, 0x22, 0x11, 0x40, 0x00, 0x12, 0xFF, 0xFF, 0xFF, 0xFF, 0xF8,
                                  0x00, 0x00, 0x00, 0x00, 0x3F, 0xFF, 0xFF, 0xF8, 0x08, 0x00, 0x00,
                                  0x00, 0x00, 0x80, 0x3F, 0x00, 0x00, 0x00, 0xBF, 0x00, 0x00, 0x00,
                                  0x00, 0x33, 0x20, 0x42, 0x00, 0x3C, 0x00, 0x34, 0x00, 0x3E}));
  rich.covariance_count = 37;
  std::array<std::uint8_t, emulator::periph::Fix2::kMaxEncodedSize> buffer{};
  EXPECT_FALSE(emulator::periph::encode(rich, buffer));
  rich.covariance_count = 36;  // the largest: exactly kMaxEncodedSize
  EXPECT_EQ(emulator::periph::encode(rich, buffer), emulator::periph::Fix2::kMaxEncodedSize);
}

TEST(PeriphSensors, GnssAuxiliaryAndStatus) {
  // Auxiliary: 7 x float16, uint7 sats_visible at bit 112, uint6 sats_used at 119: 125 bits, 16
  // bytes. hdop = vdop = 655.35 (AP_GPS's unknown 65535 * 0.01) = 1.28 * 2^9: exponent 24 =
  // 11000b, mantissa 0.27998 * 1024 = 286.7 -> 287 = 0x11F: 0 11000 0100011111 = 0x611F (655.5,
  // the nearest float16) -> 1F 61 at bytes 4-5 and 6-7.
  emulator::periph::GnssAuxiliary board{};
  board.hdop = 655.35F;
  board.vdop = 655.35F;
  EXPECT_EQ(encoded(board), (Bytes{0x00, 0x00, 0x00, 0x00, 0x1F, 0x61, 0x1F, 0x61, 0x00, 0x00, 0x00,
                                   0x00, 0x00, 0x00, 0x00, 0x00}));
  // gdop 1.0 = 0x3C00; sats_visible 9 = 0001001, sats_used 5 = 000101: byte 14 = 0001001'0 =
  // 0x12, byte 15 = 00101 + 3 padding bits = 0x28.
  emulator::periph::GnssAuxiliary sats{};
  sats.gdop = 1.0F;
  sats.sats_visible = 9;
  sats.sats_used = 5;
  EXPECT_EQ(encoded(sats), (Bytes{0x00, 0x3C, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00,
                                  0x00, 0x00, 0x00, 0x12, 0x28}));
  // gnss.Status: uint32 error_codes (bytes 0-3), bool healthy at bit 32, uint23 status at 33-55.
  // Healthy and ARMABLE (2): 1 then 0x02 MSB first at 33-40: byte 4 = 1'0000001 = 0x81, byte 5
  // = 0 (0x02's last bit) + 0x00's first 7 bits, byte 6 = 0.
  EXPECT_EQ(encoded(emulator::periph::GnssStatus{0, true, 2}),
            (Bytes{0x00, 0x00, 0x00, 0x00, 0x81, 0x00, 0x00}));
  // error_codes 0x12345678 -> 78 56 34 12; not healthy; status 0x400003: low byte 0x03 at 33-40
  // (byte 4 = 0'0000001 = 0x01, byte 5 = 1'0000000 = 0x80), middle byte 0x00 at 41-48, the 7
  // high bits 1000000 at 49-55: byte 6 = 0'1000000 = 0x40.
  EXPECT_EQ(encoded(emulator::periph::GnssStatus{0x12345678, false, 0x400003}),
            (Bytes{0x78, 0x56, 0x34, 0x12, 0x01, 0x80, 0x40}));
}

struct SensorFrames {
  std::map<std::uint16_t, std::size_t> frames;  ///< by data type ID
  std::size_t wrong_priority = 0;
  std::size_t wrong_source = 0;
};

constexpr std::array<std::uint16_t, 6> kSensorTypes{1001, 1028, 1029, 1061, 1063, 20003};

bool is_periph_sensor(std::uint16_t type) {
  return std::find(kSensorTypes.begin(), kSensorTypes.end(), type) != kSensorTypes.end();
}

// The message frames of the sensor types among `frames` (CAN ID: priority 24-28, data type ID
// 8-23, service flag bit 7, source 0-6).
SensorFrames sensor_frames(const std::vector<can::CanFrame>& frames, std::uint8_t source) {
  SensorFrames out;
  for (const auto& f : frames) {
    if ((f.id & 0x80U) != 0) continue;
    const auto type = static_cast<std::uint16_t>((f.id >> 8U) & 0xFFFFU);
    if (!is_periph_sensor(type)) continue;
    ++out.frames[type];
    if (((f.id >> 24U) & 0x1FU) != dronecan::kPriorityLow) ++out.wrong_priority;
    if ((f.id & 0x7FU) != source) ++out.wrong_source;
  }
  return out;
}

// [periph-mag], [periph-baro], [periph-gps]: the IMU board sends what a universal AP_Periph
// board does out of the box, at the firmware's priority, on fixed phases from its boot, and
// nothing before it has its node ID.
TEST(FirmwareNodes, ImuBoardSendsMagBaroAndGnssAtTheirRates) {
  Bench b(NodeProfile::kApPeriph);
  b.allocating = false;
  b.run(3.0);
  for (const auto& s : b.seen) EXPECT_FALSE(is_periph_sensor(s.type)) << s.type;
  EXPECT_TRUE(sensor_frames(b.frames, 0).frames.empty());  // anonymous or not: none
  b.allocating = true;
  b.allocate();
  const std::uint8_t imu = b.id_of(emulator::kRoleApPeriphImu);
  const std::uint8_t esc = b.id_of(emulator::kRoleApPeriphEsc);
  const std::uint64_t from = b.now;
  const std::size_t first_frame = b.frames.size();
  b.run(4.0);
  const auto count = [&](std::uint16_t type, std::uint8_t source) {
    return b.count(TransferKind::kMessage, type, source, from);
  };
  // 4 s: 25 Hz, 10 Hz, 5 Hz (a phase may fall either side of the window's ends).
  EXPECT_NEAR(static_cast<double>(count(1001, imu)), 100.0, 1.0);
  EXPECT_NEAR(static_cast<double>(count(1028, imu)), 40.0, 1.0);
  EXPECT_NEAR(static_cast<double>(count(1029, imu)), 40.0, 1.0);
  EXPECT_NEAR(static_cast<double>(count(1063, imu)), 20.0, 1.0);
  EXPECT_EQ(count(1061, imu), count(1063, imu));
  EXPECT_EQ(count(20003, imu), count(1063, imu));
  for (const std::uint16_t type : kSensorTypes) {
    EXPECT_EQ(count(type, esc), 0u) << type;  // the ESC board has none of these sensors
  }
  // Frames: single-frame but Fix2 (62 bytes + CRC: 10 frames) and Auxiliary (16 + 2: 3 frames);
  // all at priority LOW, from the IMU board.
  const auto frames = sensor_frames(
      {b.frames.begin() + static_cast<std::ptrdiff_t>(first_frame), b.frames.end()}, imu);
  EXPECT_EQ(frames.wrong_priority, 0u);
  EXPECT_EQ(frames.wrong_source, 0u);
  EXPECT_EQ(frames.frames.at(1063), 10 * count(1063, imu));
  EXPECT_EQ(frames.frames.at(1061), 3 * count(1061, imu));
  EXPECT_EQ(frames.frames.at(1001), count(1001, imu));
  EXPECT_EQ(frames.frames.at(20003), count(20003, imu));
  // Constant contents (the encoders' bytes are checked above), on fixed phases from the boot at
  // bus time 0: mag at 7 + 40k ms, baro at 20 + 100k, GNSS at 130 + 200k. Fix2's timestamp is
  // the board's uptime (micros64()) as it sends, exactly on the phase; the bench receives each
  // transfer once its last frame is off the wire (1 Mbit/s), polled every 1 ms: a few ms later.
  const auto after_phase = [](std::uint64_t t_us, std::uint64_t period, std::uint64_t phase) {
    return (t_us + period - phase) % period;
  };
  std::size_t fixes = 0;
  for (const auto& s : b.seen) {
    if (s.t_us <= from || s.source != imu) continue;
    if (s.type == 1001) {
      EXPECT_EQ(s.payload, (Bytes{0x00, 0x34, 0x00, 0x00, 0x00, 0x37}));
      EXPECT_LT(after_phase(s.t_us, 40'000, 7'000), 5'000u);
    } else if (s.type == 1028) {
      EXPECT_EQ(s.payload, (Bytes{0x80, 0xE6, 0xC5, 0x47, 0x00, 0x00}));
      EXPECT_LT(after_phase(s.t_us, 100'000, 20'000), 5'000u);
    } else if (s.type == 1029) {
      EXPECT_EQ(s.payload, (Bytes{0x81, 0x5C, 0x00, 0x00}));
    } else if (s.type == 1063) {
      ASSERT_EQ(s.payload.size(), 62u);
      std::uint64_t stamp = 0;
      for (std::size_t i = 0; i < 7; ++i) stamp |= std::uint64_t{s.payload[i]} << (8U * i);
      EXPECT_EQ(stamp % 200'000, 130'000u);
      EXPECT_LT(s.t_us - stamp, 5'000u);
      EXPECT_EQ(s.payload[47], 0x06);  // covariance length 6, status NO_FIX, sats_used 0
      EXPECT_EQ(std::count(s.payload.begin() + 7, s.payload.end(), 0), 54);
      ++fixes;
    } else if (s.type == 1061) {
      EXPECT_EQ(s.payload, (Bytes{0x00, 0x00, 0x00, 0x00, 0x1F, 0x61, 0x1F, 0x61, 0x00, 0x00, 0x00,
                                  0x00, 0x00, 0x00, 0x00, 0x00}));
    } else if (s.type == 20003) {
      EXPECT_EQ(s.payload, (Bytes{0x00, 0x00, 0x00, 0x00, 0x81, 0x00, 0x00}));
    }
  }
  EXPECT_EQ(fixes, count(1063, imu));
  // The bench side's receiver took every transfer: signatures (the multi-frame CRCs), lengths
  // and toggles right. (Its other_destination counts the service frames to other nodes: the
  // GetNodeInfo answers to node 0 of the AP_Periph Allocation quirk.)
  const auto& rx = b.rx.counters();
  EXPECT_EQ(rx.bad_crc, 0u);
  EXPECT_EQ(rx.too_long, 0u);
  EXPECT_EQ(rx.unknown_data_type, 0u);
  EXPECT_EQ(rx.wrong_toggle + rx.missed_start + rx.unexpected_transfer_id + rx.short_frame, 0u);
}

// The IMU board of the am32 profile is the same AP_Periph board; silenced, it sends none.
TEST(FirmwareNodes, ImuBoardSensorsInAm32ProfileAndSilencedWithTheBoard) {
  emulator::BusFaults faults;
  faults.imu_silence_at_s = 8.0;
  Bench b(NodeProfile::kAm32, faults);
  b.allocate();
  const std::uint8_t imu = b.id_of(emulator::kRoleApPeriphImu);
  ASSERT_LT(b.now, 7'000'000u);
  b.run(8.0 - static_cast<double>(b.now) * 1e-6);
  const std::uint64_t silenced = b.now;
  EXPECT_GT(b.count(TransferKind::kMessage, 1001, imu), 0u);
  EXPECT_GT(b.count(TransferKind::kMessage, 1063, imu), 0u);
  b.run(1.0);
  for (const std::uint16_t type : kSensorTypes) {
    EXPECT_EQ(b.count(TransferKind::kMessage, type, imu, silenced), 0u) << type;
  }
}

}  // namespace
}  // namespace axisbench
