// Whole sessions on the virtual clock with the bench as a full DroneCAN node: the
// built-in emulator's default AP_Periph boards plus a test-side allocatee (an AP_Periph-like node
// with CAN_NODE 0) spliced into the bench's transport. The allocatee gets its ID from the bench
// during the session, becomes known by GetNodeInfo, and appears in the nodes table; a pre-arm
// refusal names what is missing and counts the nodes on the bus that are in no role.

#include <deque>
#include <optional>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "axisbench/dronecan/allocation.hpp"
#include "axisbench/dronecan/protocol.hpp"
#include "axisbench/dronecan/reassembly.hpp"
#include "axisbench/session/bench_session.hpp"
#include "axisbench/session/node_report.hpp"
#include "session_test_support.hpp"

namespace axisbench::bench {
namespace {

dronecan::UniqueId fake_uid() {
  // The emulated boards' pattern with a role byte no emulated node has (the IMU board is 0x01).
  return {'A', 'X', 'B', 'E', 'M', 'U', 0x7E};
}

// The bench's transport with one more node behind it: frames the bench sends reach the
// allocatee too; what the allocatee sends is handed to the bench with the inner bus's frames.
class AllocateeTransport final : public transport::Transport {
 public:
  AllocateeTransport(transport::Transport& inner, LoopClock& clock)
      : inner_(inner), clock_(clock), client_({fake_uid(), 0, 3}, clock.now_us()) {}

  transport::TxStatus send(const can::CanFrame& f) override {
    take(f);
    return inner_.send(f);
  }
  std::size_t receive(std::span<can::CanFrame> out) override {
    step(clock_.now_us());
    std::size_t n = inner_.receive(out);
    while (n < out.size() && !outbox_.empty()) {
      out[n++] = outbox_.front();
      outbox_.pop_front();
    }
    return n;
  }
  bool wait_readable(std::chrono::microseconds t) override { return inner_.wait_readable(t); }
  const transport::TransportCounters& counters() const override { return inner_.counters(); }
  transport::BusState bus_state() const override { return inner_.bus_state(); }
  const std::string& name() const override { return inner_.name(); }

  std::optional<std::uint8_t> node_id() const { return client_.node_id(); }
  std::uint64_t info_requests = 0;

 private:
  void queue(std::span<const can::CanFrame> frames, std::size_t n) {
    for (std::size_t i = 0; i < n; ++i) {
      can::CanFrame f = frames[i];
      f.timestamp_us = clock_.now_us();
      outbox_.push_back(f);
    }
  }
  void take(const can::CanFrame& f) {
    const auto r = rx_.push(f);
    if (r.status != dronecan::RxStatus::kTransfer) return;
    const auto& t = r.transfer;
    if (t.kind == dronecan::TransferKind::kMessage &&
        t.data_type_id == dronecan::Allocation::kType.id && !tx_) {
      dronecan::Allocation a;
      if (dronecan::decode(t.payload, a) != dronecan::DecodeStatus::kOk) return;
      client_.on_allocation(a, t.source_node, clock_.now_us());
      if (client_.node_id()) {
        tx_.emplace(*client_.node_id());
        rx_.set_local_node(*client_.node_id());
      }
    } else if (t.kind == dronecan::TransferKind::kServiceRequest &&
               t.data_type_id == dronecan::GetNodeInfoRequest::kType.id && tx_) {
      ++info_requests;
      dronecan::GetNodeInfoResponse info;
      info.hardware_version.unique_id = fake_uid();
      info.software_version.major = 1;
      info.set_name("org.ardupilot.ap_periph");
      std::array<std::uint8_t, dronecan::GetNodeInfoResponse::kMaxEncodedSize> buf{};
      const auto size = dronecan::encode(info, buf);
      std::array<can::CanFrame, 64> frames{};
      const auto split =
          tx_->send_response(dronecan::GetNodeInfoResponse::kType, t.source_node, t.transfer_id,
                             t.priority, std::span(buf.data(), *size), clock_.now_us(), frames);
      queue(frames, split.frames);
    }
  }
  void step(std::uint64_t now) {
    if (!tx_) {
      const auto req = client_.poll(now);
      if (!req) return;
      std::array<std::uint8_t, dronecan::Allocation::kMaxEncodedSize> buf{};
      const auto size = dronecan::encode(*req, buf);
      std::array<can::CanFrame, 1> f{};
      if (dronecan::make_anonymous_frame(dronecan::Allocation::kType, dronecan::kPriorityLow,
                                         tid_++, std::span(buf.data(), *size), now,
                                         f[0]) == dronecan::SplitStatus::kOk) {
        queue(f, 1);
      }
      return;
    }
    if (now < next_status_us_) return;
    next_status_us_ = now + 1'000'000;
    dronecan::NodeStatus s;
    s.uptime_sec = static_cast<std::uint32_t>(now / 1'000'000);
    std::array<std::uint8_t, 7> buf{};
    const auto size = dronecan::encode(s, buf);
    std::array<can::CanFrame, 1> frames{};
    const auto split = tx_->send(dronecan::NodeStatus::kType, dronecan::kPriorityLowest,
                                 std::span(buf.data(), *size), now, frames);
    queue(frames, split.frames);
  }

  transport::Transport& inner_;
  LoopClock& clock_;
  dronecan::AllocationClient client_;
  std::vector<dronecan::DataType> types_{dronecan::Allocation::kType,
                                         dronecan::GetNodeInfoRequest::kType};
  dronecan::Reassembler rx_{types_};
  std::optional<dronecan::Transmitter> tx_;
  std::deque<can::CanFrame> outbox_;
  std::uint8_t tid_ = 0;
  std::uint64_t next_status_us_ = 0;
};

using RigWithAllocatee = testing::RigOverBus<AllocateeTransport>;

Config memory_only_config() {
  Config config;
  config.can.allocation_table = "";  // no file written by a test
  return config;
}

TEST(SessionNodes, AnAllocateeGetsItsIdFromTheBenchDuringAnArmedSession) {
  const Config config = memory_only_config();
  VirtualLoopClock clock;
  RigWithAllocatee rig(make_builtin_rig(config, {}, clock), clock);
  SessionPlan plan;
  plan.config = config;
  plan.duration_s = 8.0;
  plan.armed = true;
  BenchSession session(plan, clock, rig, nullptr, nullptr);
  const auto result = session.run();
  EXPECT_EQ(result.outcome, SessionOutcome::kCompleted) << result.reason;
  ASSERT_TRUE(rig.wrapped_bus().node_id());
  EXPECT_EQ(*rig.wrapped_bus().node_id(), 125);  // the highest free ID, no preference
  EXPECT_EQ(rig.wrapped_bus().info_requests, 1u);
  const auto& r = session.node().directory().node(125);
  EXPECT_EQ(r.origin, rigbus::NodeOrigin::kAllocatedNow);
  EXPECT_TRUE(r.info_known);
  EXPECT_EQ(r.name_view(), "org.ardupilot.ap_periph");

  const auto j = dronecan_json(session.node());
  bool listed = false;
  for (const auto& n : j["nodes"]) {
    if (n["node_id"] != 125) continue;
    listed = true;
    EXPECT_EQ(n["origin"], "allocated now");
    EXPECT_TRUE(n["role"].is_null());
    EXPECT_EQ(n["unique_id"], rigbus::unique_id_hex(fake_uid()));
    EXPECT_EQ(n["info"], "known");
  }
  EXPECT_TRUE(listed) << j.dump(2);
  EXPECT_EQ(j["counters"]["allocations"], 3);  // the IMU board, the ESC board, the allocatee
  // The AP_Periph boards (20, 30) answer GetNodeInfo as the allocatee does: once each; the ESC
  // board also the pre-arm's GetSet of its ESC_CMD_TIMO.
  EXPECT_EQ(j["counters"]["service_unanswered"], 0);
  EXPECT_EQ(j["counters"]["service_answered"], 4);
}

TEST(SessionNodes, APreArmRefusalNamesTheAbsentRoleAndCountsTheStrangers) {
  const Config rig_config = memory_only_config();
  Config config = rig_config;
  // The IMU role at 21 and bound by node ID only: the IMU board, unbound, is allocated an ID
  // of no role, as the allocatee is.
  config.can.imu_node_id = 21;
  config.can.imu_unique_id = "";
  VirtualLoopClock clock;
  RigWithAllocatee rig(make_builtin_rig(rig_config, {}, clock), clock);
  SessionPlan plan;
  plan.config = config;
  plan.duration_s = 12.0;
  plan.armed = true;
  BenchSession session(plan, clock, rig, nullptr, nullptr);
  const auto result = session.run();
  EXPECT_EQ(result.outcome, SessionOutcome::kRefused);
  EXPECT_NE(result.reason.find("IMU (node 21) not reporting: not present (no NodeStatus)"),
            std::string::npos)
      << result.reason;
  EXPECT_NE(result.reason.find("2 node(s) on the bus not in the config"), std::string::npos)
      << result.reason;
}

}  // namespace
}  // namespace axisbench::bench
