// The emulated rig's nodes over the in-process bus, driven by a test client (the bench's own
// node) on a virtual clock: commands reach the ESCs, RawIMU and Status arrive at their rates,
// an ESC that hears no command stops its motor, bus faults act.

#include <gtest/gtest.h>

#include "axisbench/emulator/rig_nodes.hpp"
#include "axisbench/rigbus/bench_node.hpp"
#include "axisbench/transport/inprocess_bus.hpp"

namespace axisbench {
namespace {

struct Fixture {
  std::uint64_t now = 0;
  transport::InProcessBus bus{{}, [this] { return now; }};
  std::unique_ptr<transport::Transport> bench_end = bus.endpoint("bench");
  std::unique_ptr<transport::Transport> rig_end = bus.endpoint("rig");
  rigbus::RigBusParams params;
  emulator::EmulatedRig rig{emulator::RigParams{}, emulator::ImuParams{}, 1};
  devices::ImuLink imu{devices::ImuAxisMapping{}, 0.005};
  rigbus::BenchNode node{params, *bench_end, imu};
  std::unique_ptr<emulator::EmulatedRigNodes> nodes;

  explicit Fixture(emulator::BusFaults faults = {}) {
    nodes = std::make_unique<emulator::EmulatedRigNodes>(rig, params, *rig_end, faults, 1, 0);
  }
  // Runs `seconds` of bus time in 1 ms ticks, sending `raw` every 20 ms while `commanding`.
  void run(double seconds, std::array<std::int16_t, 4> raw, bool commanding = true) {
    const auto end = now + static_cast<std::uint64_t>(seconds * 1e6);
    while (now < end) {
      now += 1000;
      nodes->step(now);
      node.poll(now);
      if (commanding && now % 20000 == 0) node.send_command(raw, now);
    }
  }
};

TEST(RigNodes, CommandsReachTheEscsAndTelemetryArrivesAtItsRates) {
  Fixture f;
  f.run(2.0, {3000, 3100, 0, 0});
  EXPECT_EQ(f.nodes->applied_raw()[0], 3000);
  EXPECT_EQ(f.nodes->applied_raw()[1], 3100);
  EXPECT_NEAR(f.node.imu_rate().rate_hz(f.now), 200.0, 5.0);
  EXPECT_NEAR(static_cast<double>(f.node.counters().raw_imu), 400.0, 2.0);
  for (int k = 0; k < 2; ++k) {
    EXPECT_NEAR(f.node.esc(k).status.rate_hz(f.now), 50.0, 2.0);
    EXPECT_GT(f.node.esc(k).rpm, 0);
    EXPECT_LT(f.node.esc_node_status(k).age_s(f.now), 1.01);
  }
  EXPECT_EQ(f.node.rx_counters().rejected(), 0u);
  // The bench asks each node for its GetNodeInfo; the static emulated nodes are not DroneCAN
  // nodes for services and drop those requests, counted.
  EXPECT_EQ(f.nodes->rx_counters().rejected(), f.nodes->rx_counters().service_ignored);
  EXPECT_GT(f.node.service_calls().requests, 0u);
  EXPECT_GT(f.nodes->counters().commands, 90u);
  // The gyro integral came through: the rig is held (thrust below base), so only the bias.
  const auto m = f.imu.take_step(f.now, 2.0, 0.0);
  EXPECT_NEAR(m.angle_increment_rad / m.covered_s, 0.01, 2e-3);
}

TEST(RigNodes, AnEscThatHearsNoCommandStopsItsMotor) {
  Fixture f;
  f.run(0.5, {3000, 3000, 0, 0});
  EXPECT_EQ(f.nodes->applied_raw()[0], 3000);
  f.run(0.2, {}, false);  // 200 ms of silence: still within the 250 ms timeout
  EXPECT_EQ(f.nodes->applied_raw()[0], 3000);
  f.run(0.1, {}, false);
  EXPECT_EQ(f.nodes->applied_raw()[0], 0);
  EXPECT_EQ(f.nodes->applied_raw()[1], 0);
  EXPECT_EQ(f.nodes->counters().command_timeouts, 2u);
  f.run(0.5, {}, false);
  EXPECT_LT(f.rig.state().thrust_n[0], 0.01);
}

TEST(RigNodes, BusFaultsSilenceAndCorrupt) {
  emulator::BusFaults faults;
  faults.imu_silence_at_s = 1.0;
  faults.esc_silence_at_s[1] = 0.5;
  faults.bad_crc_probability = 0.5;
  Fixture f(faults);
  f.run(2.0, {1000, 1000, 0, 0});
  EXPECT_GT(f.node.imu_rate().age_s(f.now), 0.99);
  EXPECT_GT(f.node.esc(1).status.age_s(f.now), 1.49);
  EXPECT_LT(f.node.esc(0).status.age_s(f.now), 0.03);
  EXPECT_GT(f.node.rx_counters().bad_crc, 0u);
  EXPECT_EQ(f.node.rx_counters().bad_crc, f.nodes->counters().injected_bad_crc);
}

TEST(RigNodes, LostRawImuTransfersAreToldToTheImuLinkByTheirTransferIds) {
  emulator::BusFaults faults;
  faults.drop_probability = 0.03;  // of every frame: a RawIMU transfer (7 frames) fails ~20 %
  Fixture f(faults);
  f.run(2.0, {1000, 1000, 0, 0});
  const auto published = f.nodes->counters().raw_imu;
  const auto received = f.node.counters().raw_imu;
  ASSERT_GT(published - received, 20u);
  // Every loss but one at the very end (no later sample to tell) is known.
  EXPECT_LE(published - received - f.imu.counters().lost_samples, 1u);
  EXPECT_GE(published - received, f.imu.counters().lost_samples);
  // The lost stretches are guessed, not dropped: the rate over the whole run is the bias.
  const auto m = f.imu.take_step(f.now, 2.0, 0.0);
  EXPECT_NEAR(m.covered_s, 2.0, 0.01);
  EXPECT_NEAR(m.angle_increment_rad / m.covered_s, 0.01, 2e-3);
}

TEST(RigNodes, FramesFromForeignNodesAreCountedAndIgnored) {
  // A node not in the config enters the bench's registry by its NodeStatus (pre-arm lists it,
  // so it can be bound); its RawIMU is counted and ignored.
  Fixture f;
  auto intruder = f.bus.endpoint("intruder");
  dronecan::Transmitter tx(77);
  std::array<std::uint8_t, 7> status{};
  std::array<can::CanFrame, 8> frames;
  ASSERT_EQ(tx.send(dronecan::NodeStatus::kType, 24, status, 0, frames).status,
            dronecan::SplitStatus::kOk);
  intruder->send(frames[0]);
  std::array<std::uint8_t, dronecan::RawImu::kMaxEncodedSize> imu{};
  const auto size = dronecan::encode(dronecan::RawImu{}, imu);
  ASSERT_TRUE(size);
  // Three transfers of 7 frames: within the in-process bus's 5 ms transmit backlog.
  for (int i = 0; i < 3; ++i) {
    const auto split =
        tx.send(dronecan::RawImu::kType, 16, std::span(imu.data(), *size), 0, frames);
    ASSERT_EQ(split.status, dronecan::SplitStatus::kOk);
    for (std::size_t k = 0; k < split.frames; ++k) intruder->send(frames[k]);
  }
  f.run(0.1, {0, 0, 0, 0});
  EXPECT_TRUE(f.node.directory().node(77).status_seen);
  EXPECT_EQ(f.node.counters().foreign_messages, 3u);
}

}  // namespace
}  // namespace axisbench
