// The bench as a full DroneCAN node, on the in-process bus and a virtual clock,
// against test-side fake nodes: allocatees as AP_Periph (CAN_NODE 0: anonymous Allocation
// requests, then NodeStatus at 1 Hz and GetNodeInfo answers), and nodes with a static ID.
// Checks: allocation, the registry and GetNodeInfo both ways, the discovery hold, the role
// bindings and the table, restarts, and every kind of bad input counted and named.

#include <algorithm>
#include <cstdio>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "axisbench/dronecan/allocation.hpp"
#include "axisbench/dronecan/protocol.hpp"
#include "axisbench/dronecan/reassembly.hpp"
#include "axisbench/rigbus/bench_node.hpp"
#include "axisbench/transport/inprocess_bus.hpp"

namespace axisbench {
namespace {

using dronecan::UniqueId;

// The emulator helper's fixed unique IDs: "AXBEMU", a role byte, nine zeros.
UniqueId emulator_uid(std::uint8_t role) {
  UniqueId u{'A', 'X', 'B', 'E', 'M', 'U'};
  u[6] = role;
  return u;
}

std::vector<dronecan::DataType> fake_types() {
  return {dronecan::Allocation::kType, dronecan::NodeStatus::kType,
          dronecan::GetNodeInfoRequest::kType};
}

// A rig node as AP_Periph behaves: asks for an ID (or has a static one), then publishes
// NodeStatus at 1 Hz and answers GetNodeInfo.
struct FakeNode {
  UniqueId uid{};
  std::string name;
  std::unique_ptr<transport::Transport> end;
  std::optional<dronecan::AllocationClient> client;
  std::optional<dronecan::Transmitter> tx;
  std::vector<dronecan::DataType> types = fake_types();
  dronecan::Reassembler rx{types};
  bool answer_info = true;
  std::uint8_t health = dronecan::NodeStatus::kHealthOk;
  std::uint32_t uptime_offset_s = 100;
  std::uint64_t start_us = 0;
  std::uint64_t next_status_us = 0;
  std::uint8_t anonymous_tid = 0;
  std::uint64_t info_requests = 0;
  std::optional<std::uint64_t> allocated_us;

  FakeNode(transport::InProcessBus& bus, UniqueId id, std::string node_name, std::uint8_t static_id,
           std::uint64_t seed, std::uint64_t now)
      : uid(id), name(std::move(node_name)), end(bus.endpoint(name)), start_us(now) {
    if (static_id != 0) {
      take_id(static_id, now);
    } else {
      client.emplace(dronecan::AllocationClientConfig{uid, 0, seed}, now);
    }
  }

  void take_id(std::uint8_t id, std::uint64_t now) {
    tx.emplace(id);
    rx.set_local_node(id);
    next_status_us = now;
    allocated_us = now;
  }

  std::optional<std::uint8_t> node_id() const {
    return tx ? std::optional<std::uint8_t>(tx->source_node()) : std::nullopt;
  }

  void send_all(const dronecan::SplitResult& split, std::span<const can::CanFrame> frames) {
    ASSERT_EQ(split.status, dronecan::SplitStatus::kOk);
    for (std::size_t i = 0; i < split.frames; ++i) end->send(frames[i]);
  }

  void step(std::uint64_t now) {
    std::array<can::CanFrame, 64> in{};
    const std::size_t n = end->receive(in);
    for (std::size_t i = 0; i < n; ++i) {
      const auto r = rx.push(in[i]);
      if (r.status != dronecan::RxStatus::kTransfer) continue;
      const auto& t = r.transfer;
      if (t.data_type_id == dronecan::Allocation::kType.id &&
          t.kind != dronecan::TransferKind::kServiceRequest && client && !tx) {
        dronecan::Allocation a;
        ASSERT_EQ(dronecan::decode(t.payload, a), dronecan::DecodeStatus::kOk);
        client->on_allocation(a, t.source_node, now);
        if (client->node_id()) take_id(*client->node_id(), now);
      } else if (t.kind == dronecan::TransferKind::kServiceRequest &&
                 t.data_type_id == dronecan::GetNodeInfoRequest::kType.id) {
        ++info_requests;
        if (answer_info) answer_node_info(t, now);
      }
    }
    if (!tx) {
      if (!client) return;
      const auto req = client->poll(now);
      if (!req) return;
      std::array<std::uint8_t, dronecan::Allocation::kMaxEncodedSize> buf{};
      const auto size = dronecan::encode(*req, buf);
      ASSERT_TRUE(size);
      can::CanFrame f;
      ASSERT_EQ(
          dronecan::make_anonymous_frame(dronecan::Allocation::kType, dronecan::kPriorityLow,
                                         anonymous_tid++, std::span(buf.data(), *size), now, f),
          dronecan::SplitStatus::kOk);
      end->send(f);
      return;
    }
    if (now >= next_status_us) {
      next_status_us += 1'000'000;
      send_status(now, static_cast<std::uint32_t>((now - start_us) / 1'000'000) + uptime_offset_s);
    }
  }

  void send_status(std::uint64_t now, std::uint32_t uptime) {
    dronecan::NodeStatus s;
    s.uptime_sec = uptime;
    s.health = health;
    std::array<std::uint8_t, 7> buf{};
    const auto size = dronecan::encode(s, buf);
    std::array<can::CanFrame, 2> frames{};
    send_all(tx->send(dronecan::NodeStatus::kType, dronecan::kPriorityLowest,
                      std::span(buf.data(), *size), now, frames),
             frames);
  }

  void answer_node_info(const dronecan::RxTransfer& t, std::uint64_t now) {
    dronecan::GetNodeInfoResponse info;
    info.software_version.major = 1;
    info.software_version.minor = 5;
    info.hardware_version.major = 2;
    info.hardware_version.unique_id = uid;
    info.set_name("org.ardupilot.ap_periph");
    std::array<std::uint8_t, dronecan::GetNodeInfoResponse::kMaxEncodedSize> buf{};
    const auto size = dronecan::encode(info, buf);
    std::array<can::CanFrame, 64> frames{};
    send_all(tx->send_response(dronecan::GetNodeInfoResponse::kType, t.source_node, t.transfer_id,
                               t.priority, std::span(buf.data(), *size), now, frames),
             frames);
  }
};

struct Fixture {
  std::uint64_t now = 0;
  transport::InProcessBus bus{{}, [this] { return now; }};
  std::unique_ptr<transport::Transport> bench_end = bus.endpoint("bench");
  std::unique_ptr<transport::Transport> raw_end = bus.endpoint("raw");  // hand-made frames
  devices::ImuLink imu{devices::ImuAxisMapping{}, 0.005};
  std::unique_ptr<rigbus::BenchNode> node;
  std::vector<std::unique_ptr<FakeNode>> fakes;

  explicit Fixture(const rigbus::RigBusParams& params = {}) {
    node = std::make_unique<rigbus::BenchNode>(params, *bench_end, imu);
  }
  FakeNode& add(UniqueId uid, std::string name, std::uint8_t static_id = 0) {
    fakes.push_back(
        std::make_unique<FakeNode>(bus, uid, std::move(name), static_id, fakes.size() + 7, now));
    return *fakes.back();
  }
  void tick() {
    now += 1000;
    for (auto& f : fakes) f->step(now);
    node->poll(now);
    if (now % 1'000'000 == 0) node->send_node_status(now, 0, 0);
    raw_end->receive(sink);  // the raw endpoint only sends
  }
  // Runs until `done()` or `limit_s` of bus time; returns whether done.
  template <class Done>
  bool run_until(Done&& done, double limit_s) {
    const auto end = now + static_cast<std::uint64_t>(limit_s * 1e6);
    while (now < end) {
      tick();
      if (done()) return true;
    }
    return false;
  }
  void run(double seconds) {
    run_until([] { return false; }, seconds);
  }
  bool all_known() const {
    return std::all_of(fakes.begin(), fakes.end(), [&](const auto& f) {
      return f->node_id() && node->directory().node(*f->node_id()).info_known;
    });
  }
  std::vector<rigbus::NodeEvent> events() {
    std::vector<rigbus::NodeEvent> out;
    node->directory().drain_events([&](const rigbus::NodeEvent& e) { out.push_back(e); });
    return out;
  }
  static bool has(const std::vector<rigbus::NodeEvent>& es, rigbus::NodeEventKind kind,
                  std::uint8_t node_id) {
    return std::any_of(es.begin(), es.end(),
                       [&](const auto& e) { return e.kind == kind && e.node_id == node_id; });
  }
  void send_raw(const can::CanFrame& f) { ASSERT_EQ(raw_end->send(f), transport::TxStatus::kOk); }
  std::array<can::CanFrame, 64> sink{};
};

TEST(BenchNodeBus, TwoAnonymousNodesAreAllocatedAndKnownFromAColdBus) {
  Fixture f;
  f.add(emulator_uid(0x01), "imu_board");
  f.add(emulator_uid(0x02), "esc_board");
  ASSERT_TRUE(f.run_until([&] { return f.all_known(); }, 10.0));
  const double cold_to_known_s = static_cast<double>(f.now) * 1e-6;
  // The figure the issue asks for (virtual clock; AP_Periph's request timer and the bench's
  // listening second dominate it).
  std::printf("cold bus to all nodes allocated and known: %.3f s\n", cold_to_known_s);
  EXPECT_GT(cold_to_known_s, 1.1);  // nothing is answered in the listening second
  EXPECT_LT(cold_to_known_s, 6.0);

  // Highest free IDs first (DSDL findFreeNodeID without a preference), never a static role's
  // (20, 30, 31) nor the bench's (100).
  std::vector<std::uint8_t> ids{*f.fakes[0]->node_id(), *f.fakes[1]->node_id()};
  std::sort(ids.begin(), ids.end());
  EXPECT_EQ(ids, (std::vector<std::uint8_t>{124, 125}));
  for (const auto& fake : f.fakes) {
    const auto& r = f.node->directory().node(*fake->node_id());
    EXPECT_EQ(r.origin, rigbus::NodeOrigin::kAllocatedNow);
    EXPECT_EQ(r.name_view(), "org.ardupilot.ap_periph");
    EXPECT_EQ(r.unique_id, fake->uid);
    EXPECT_EQ(r.software_version.minor, 5);
    EXPECT_EQ(r.hardware_major, 2);
    EXPECT_EQ(fake->info_requests, 1u);  // asked once
  }
  EXPECT_EQ(f.node->counters().allocations, 2u);
  EXPECT_EQ(f.node->allocator().table().size(), 2u);
  EXPECT_EQ(f.node->service_calls().answered, 2u);
  EXPECT_EQ(f.node->service_calls().unanswered, 0u);
  EXPECT_EQ(f.node->last_discovery_us(), f.now);
  // Nothing more is asked later.
  f.run(5.0);
  EXPECT_EQ(f.node->service_calls().requests, 2u);
  EXPECT_EQ(f.node->rx_counters().rejected(), 0u);
}

TEST(BenchNodeBus, AnswersGetNodeInfoAboutItself) {
  rigbus::RigBusParams params;
  Fixture f(params);
  FakeNode& asker = f.add(emulator_uid(0x03), "asker", 42);
  f.run(1.0);  // the bench has sent a NodeStatus
  std::array<can::CanFrame, 2> frames{};
  const auto split =
      asker.tx->send_request(dronecan::GetNodeInfoRequest::kType, params.bench_node_id,
                             dronecan::kPriorityLow, {}, f.now, frames);
  ASSERT_EQ(split.status, dronecan::SplitStatus::kOk);
  // Capture the response at a raw receiver with a Reassembler acting as node 42.
  std::vector<dronecan::DataType> types = fake_types();
  dronecan::ReassemblerConfig cfg;
  cfg.local_node = 42;
  dronecan::Reassembler rx(types, cfg);
  auto probe = f.bus.endpoint("probe");
  asker.end->send(frames[0]);
  std::vector<can::CanFrame> in;
  for (int k = 0; k < 5; ++k) {  // the response's frames take their time on the wire
    f.tick();
    std::array<can::CanFrame, 64> got_now{};
    const std::size_t n = probe->receive(got_now);
    in.insert(in.end(), got_now.begin(), got_now.begin() + static_cast<std::ptrdiff_t>(n));
  }
  std::optional<dronecan::GetNodeInfoResponse> got;
  for (std::size_t i = 0; i < in.size(); ++i) {
    const auto r = rx.push(in[i]);
    if (r.status == dronecan::RxStatus::kTransfer &&
        r.transfer.kind == dronecan::TransferKind::kServiceResponse) {
      dronecan::GetNodeInfoResponse info;
      ASSERT_EQ(dronecan::decode(r.transfer.payload, info), dronecan::DecodeStatus::kOk);
      EXPECT_EQ(r.transfer.source_node, params.bench_node_id);
      EXPECT_EQ(r.transfer.transfer_id, 0);
      got = info;
    }
  }
  ASSERT_TRUE(got);
  EXPECT_EQ(got->name_view(), rigbus::kBenchNodeName);
  EXPECT_EQ(got->hardware_version.unique_id, params.bench_unique_id);
  EXPECT_EQ(got->status.uptime_sec, 0u);
  EXPECT_EQ(f.node->counters().node_info_served, 1u);
}

TEST(BenchNodeBus, ARoleBoundByUniqueIdGetsItsConfiguredId) {
  rigbus::RigBusParams params;
  params.imu_unique_id = emulator_uid(0x01);
  params.esc_count = 4;
  params.esc_node_ids = {30, 30, 30, 30};  // one board carrying four ESC indices
  params.esc_unique_ids = {emulator_uid(0x02), {}, {}, {}};
  Fixture f(params);
  f.add(emulator_uid(0x01), "imu_board");
  f.add(emulator_uid(0x02), "esc_board");
  ASSERT_TRUE(f.run_until([&] { return f.all_known(); }, 10.0));
  EXPECT_EQ(*f.fakes[0]->node_id(), 20);
  EXPECT_EQ(*f.fakes[1]->node_id(), 30);
  EXPECT_EQ(f.node->directory().node(20).origin, rigbus::NodeOrigin::kAllocatedNow);
  EXPECT_EQ(f.node->directory().node(30).origin, rigbus::NodeOrigin::kAllocatedNow);
  // The bound IDs came from the start table: nothing new was added.
  EXPECT_EQ(f.node->allocator().counters().new_entries, 0u);
}

TEST(BenchNodeBus, ANodeInTheTableGetsItsIdBackAfterARestart) {
  rigbus::RigBusParams params;
  params.allocation_table = {{emulator_uid(0x10), 77}};
  Fixture f(params);
  f.add(emulator_uid(0x10), "am32_0");
  ASSERT_TRUE(f.run_until([&] { return f.all_known(); }, 10.0));
  EXPECT_EQ(*f.fakes[0]->node_id(), 77);
  // The node reboots: a new allocation exchange, its NodeStatus seen before (uptime back).
  f.fakes.clear();
  f.run(0.5);
  FakeNode& again = f.add(emulator_uid(0x10), "am32_0_again");
  again.uptime_offset_s = 0;
  ASSERT_TRUE(
      f.run_until([&] { return f.all_known() && f.node->counters().restarts_seen == 1; }, 10.0));
  EXPECT_EQ(*again.node_id(), 77);
  EXPECT_EQ(f.node->directory().node(77).restarts, 1u);
  EXPECT_EQ(f.node->allocator().counters().conflicts, 0u);
  const auto es = f.events();
  EXPECT_TRUE(Fixture::has(es, rigbus::NodeEventKind::kRestart, 77));
  // Asked again after the restart.
  EXPECT_EQ(f.node->service_calls().answered, 2u);
}

TEST(BenchNodeBus, AllocationWaitsForDiscoveryOfNodesAlreadyOnTheBus) {
  Fixture f;
  FakeNode& mute = f.add(emulator_uid(0x04), "mute", 50);  // never answers GetNodeInfo
  mute.answer_info = false;
  f.add(emulator_uid(0x01), "imu_board");
  ASSERT_TRUE(f.run_until([&] { return f.fakes[1]->node_id().has_value(); }, 10.0));
  // Three attempts a second apart from its first NodeStatus, then given up; only then the
  // allocatee was answered.
  EXPECT_EQ(mute.info_requests, rigbus::NodeDirectory::kMaxInfoAttempts);
  EXPECT_EQ(f.node->service_calls().unanswered, rigbus::NodeDirectory::kMaxInfoAttempts);
  EXPECT_TRUE(f.node->directory().node(50).info_given_up);
  EXPECT_GT(f.node->counters().allocation_held, 0u);
  EXPECT_GE(*f.fakes[1]->allocated_us, 3'000'000u);
  EXPECT_NE(*f.fakes[1]->node_id(), 50);
  EXPECT_TRUE(Fixture::has(f.events(), rigbus::NodeEventKind::kInfoGivenUp, 50));
}

TEST(BenchNodeBus, BadInputIsCountedDroppedAndNamed) {
  rigbus::RigBusParams params;
  Fixture f(params);
  FakeNode& other = f.add(emulator_uid(0x05), "other", 60);
  f.run(2.0);
  ASSERT_TRUE(f.node->directory().node(60).info_known);
  f.events();
  std::array<can::CanFrame, 4> frames{};
  const std::array<std::uint8_t, 1> one{0};

  // A node claiming the bench's own ID.
  dronecan::Transmitter impostor(params.bench_node_id);
  auto split = impostor.send(dronecan::NodeStatus::kType, dronecan::kPriorityLowest,
                             std::array<std::uint8_t, 7>{}, f.now, frames);
  ASSERT_EQ(split.status, dronecan::SplitStatus::kOk);
  f.send_raw(frames[0]);
  // A response from a node the bench asked nothing (wrong node / unsolicited).
  split = other.tx->send_response(dronecan::RestartNodeRequest::kType, params.bench_node_id, 3,
                                  dronecan::kPriorityLow, one, f.now, frames);
  ASSERT_EQ(split.status, dronecan::SplitStatus::kOk);
  other.end->send(frames[0]);
  // A service frame of a type the bench does not know, and one for another node.
  dronecan::DataType unknown{200, 0x1234, 4, "x.Unknown", true, 4};
  split = other.tx->send_request(unknown, params.bench_node_id, dronecan::kPriorityLow, one, f.now,
                                 frames);
  ASSERT_EQ(split.status, dronecan::SplitStatus::kOk);
  other.end->send(frames[0]);
  split = other.tx->send_request(dronecan::GetNodeInfoRequest::kType, 61, dronecan::kPriorityLow,
                                 {}, f.now, frames);
  ASSERT_EQ(split.status, dronecan::SplitStatus::kOk);
  other.end->send(frames[0]);
  // A service the bench knows but does not serve.
  split =
      other.tx->send_request(dronecan::RestartNodeRequest::kType, params.bench_node_id,
                             dronecan::kPriorityLow, std::array<std::uint8_t, 5>{}, f.now, frames);
  ASSERT_EQ(split.status, dronecan::SplitStatus::kOk);
  other.end->send(frames[0]);
  // An Allocation exchange whose unique ID changes after its first stage.
  const auto anonymous = [&](std::uint8_t first, bool first_part) {
    dronecan::Allocation a;
    a.first_part_of_unique_id = first_part;
    a.unique_id_count = 6;
    for (std::uint8_t i = 0; i < 6; ++i) a.unique_id[i] = static_cast<std::uint8_t>(first + i);
    std::array<std::uint8_t, dronecan::Allocation::kMaxEncodedSize> buf{};
    const auto size = dronecan::encode(a, buf);
    can::CanFrame fr;
    EXPECT_EQ(dronecan::make_anonymous_frame(dronecan::Allocation::kType, dronecan::kPriorityLow,
                                             first, std::span(buf.data(), *size), f.now, fr),
              dronecan::SplitStatus::kOk);
    return fr;
  };
  f.send_raw(anonymous(1, true));
  f.tick();
  f.send_raw(anonymous(9, true));
  f.tick();

  const auto& c = f.node->counters();
  EXPECT_EQ(c.own_id_claims, 1u);
  EXPECT_EQ(c.requests_unserved, 1u);
  EXPECT_EQ(f.node->service_calls().unsolicited, 1u);
  EXPECT_EQ(f.node->rx_counters().unknown_service, 1u);
  EXPECT_EQ(f.node->rx_counters().other_destination, 1u);
  EXPECT_EQ(f.node->allocator().counters().unique_id_changed, 1u);
  // Every one named in the log, with the node it came from.
  const auto es = f.events();
  EXPECT_TRUE(Fixture::has(es, rigbus::NodeEventKind::kOwnIdClaimed, params.bench_node_id));
  EXPECT_TRUE(Fixture::has(es, rigbus::NodeEventKind::kWrongResponder, 60));
  EXPECT_TRUE(Fixture::has(es, rigbus::NodeEventKind::kServiceUnknown, 60));
  EXPECT_TRUE(Fixture::has(es, rigbus::NodeEventKind::kServiceNotForUs, 60));
  EXPECT_TRUE(Fixture::has(es, rigbus::NodeEventKind::kUniqueIdChanged, 0));
  // The impostor's NodeStatus did not enter the registry.
  EXPECT_FALSE(f.node->directory().node(params.bench_node_id).seen);
}

TEST(BenchNodeBus, HealthChangesAndRestartsOfARigNodeAreEvents) {
  Fixture f;
  FakeNode& n = f.add(emulator_uid(0x06), "n", 20);
  f.run(1.5);
  n.health = dronecan::NodeStatus::kHealthError;
  f.run(1.0);
  auto es = f.events();
  ASSERT_TRUE(Fixture::has(es, rigbus::NodeEventKind::kHealthChanged, 20));
  EXPECT_EQ(f.node->directory().node(20).status.health, dronecan::NodeStatus::kHealthError);
  EXPECT_EQ(f.node->directory().node(20).origin, rigbus::NodeOrigin::kStatic);
  n.uptime_offset_s = 0;
  n.start_us = f.now;
  f.run(1.0);
  EXPECT_EQ(f.node->directory().node(20).restarts, 1u);
  EXPECT_EQ(f.node->counters().restarts_seen, 1u);
}

TEST(RigBusParams, BindingConflictsAreRefusedNamingBoth) {
  rigbus::RigBusParams p;
  p.imu_unique_id = emulator_uid(1);
  p.esc_unique_ids[0] = emulator_uid(2);
  p.esc_node_ids[0] = p.imu_node_id;  // one ID, two unique IDs
  try {
    (void)rigbus::allocation_start_table(p);
    FAIL() << "no throw";
  } catch (const std::invalid_argument& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("the IMU"), std::string::npos) << what;
    EXPECT_NE(what.find("ESC 0"), std::string::npos) << what;
    EXPECT_NE(what.find(rigbus::unique_id_hex(emulator_uid(2))), std::string::npos) << what;
  }
  rigbus::RigBusParams q;
  // An entry at the IMU's static ID (a firmware session's table read by a static one): the
  // static node wins, the entry is set aside for the caller, not refused, not allocated.
  q.allocation_table = {{emulator_uid(3), q.imu_node_id}, {emulator_uid(4), 90}};
  std::vector<dronecan::AllocationEntry> aside;
  const auto kept = rigbus::allocation_start_table(q, &aside);
  ASSERT_EQ(kept.size(), 1u);
  EXPECT_EQ(kept[0].node_id, 90);
  ASSERT_EQ(aside.size(), 1u);
  EXPECT_EQ(aside[0].unique_id, emulator_uid(3));
  EXPECT_EQ(aside[0].node_id, q.imu_node_id);
  EXPECT_EQ(rigbus::allocation_start_table(q).size(), 1u);  // without a set-aside list too
  q.allocation_table = {{emulator_uid(3), q.bench_node_id}};
  EXPECT_THROW((void)rigbus::allocation_start_table(q), std::invalid_argument);
  q.allocation_table = {};
  q.esc_node_ids[1] = q.bench_node_id;
  EXPECT_THROW((void)rigbus::allocation_start_table(q), std::invalid_argument);
  // A binding replaces a stale table entry for its ID.
  rigbus::RigBusParams r;
  r.imu_unique_id = emulator_uid(1);
  r.allocation_table = {{emulator_uid(9), r.imu_node_id}, {emulator_uid(8), 90}};
  const auto table = rigbus::allocation_start_table(r);
  ASSERT_EQ(table.size(), 2u);
  EXPECT_EQ(table[0].node_id, 90);
  EXPECT_EQ(table[1].unique_id, emulator_uid(1));
  EXPECT_EQ(table[1].node_id, r.imu_node_id);
  EXPECT_FALSE(rigbus::static_role_ids(r).test(r.imu_node_id));
  EXPECT_TRUE(rigbus::static_role_ids(r).test(30));
  EXPECT_EQ(rigbus::parse_unique_id(rigbus::unique_id_hex(emulator_uid(7))), emulator_uid(7));
  EXPECT_FALSE(rigbus::parse_unique_id("xyz"));
}

// A node's origin and its GetNodeInfo state have one text each, the console's, the session
// log's and session.json's alike (rigbus::to_string, info_state).
TEST(NodeDirectory, OriginAndInfoStateHaveOneTextEach) {
  EXPECT_STREQ(rigbus::to_string(rigbus::NodeOrigin::kAllocatedNow), "allocated now");
  EXPECT_STREQ(rigbus::to_string(rigbus::NodeOrigin::kAllocatedEarlier), "allocated earlier");
  rigbus::NodeRecord r;
  EXPECT_STREQ(rigbus::info_state(r), "pending");
  r.info_given_up = true;
  EXPECT_STREQ(rigbus::info_state(r), "unanswered");
  r.info_known = true;
  EXPECT_STREQ(rigbus::info_state(r), "known");
}

}  // namespace
}  // namespace axisbench
