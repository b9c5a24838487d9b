// Dynamic node-ID allocation: clients and the server talking through encoded frames (anonymous
// requests, the server's broadcasts, each through a Reassembler and the decoders), the ID
// choice rules, the table, and the faults (a unique ID changing mid-exchange, timeouts,
// conflicts).
#include <array>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "axisbench/dronecan/allocation.hpp"
#include "axisbench/dronecan/reassembly.hpp"

namespace axisbench::dronecan {
namespace {

UniqueId uid(std::uint8_t first) {
  UniqueId u{};
  for (std::size_t i = 0; i < u.size(); ++i) u[i] = static_cast<std::uint8_t>(first + i);
  return u;
}

// A bus of one allocator (node 10) and some allocatees, stepped on a virtual clock. Every
// message goes through encode -> frame -> Reassembler -> decode, as on a real bus.
struct Bus {
  static constexpr std::uint8_t kServerNode = 10;
  std::vector<DataType> types{Allocation::kType};
  AllocationServer server;
  Transmitter server_tx{kServerNode};
  std::vector<AllocationClient> clients;
  std::vector<Reassembler> client_rx;
  Reassembler server_rx{types};
  std::uint64_t now = 0;
  std::size_t frames = 0;

  Bus(AllocationServerConfig cfg, std::vector<AllocationEntry> table = {})
      : server((cfg.own_node_id = kServerNode, cfg), table) {}

  void add(UniqueId id, std::uint8_t preferred, std::uint64_t seed) {
    clients.emplace_back(AllocationClientConfig{id, preferred, seed}, now);
    client_rx.emplace_back(types);
  }

  // Delivers one frame to everyone but its sender (index -1: the server sent it).
  void deliver(const can::CanFrame& f, int sender) {
    ++frames;
    for (std::size_t i = 0; i < clients.size(); ++i) {
      if (static_cast<int>(i) == sender) continue;
      const RxResult r = client_rx[i].push(f);
      if (r.status != RxStatus::kTransfer) continue;
      Allocation a;
      ASSERT_EQ(decode(r.transfer.payload, a), DecodeStatus::kOk);
      clients[i].on_allocation(a, r.transfer.source_node, now);
    }
    if (sender < 0) return;
    const RxResult r = server_rx.push(f);
    ASSERT_EQ(r.status, RxStatus::kTransfer);
    Allocation a;
    ASSERT_EQ(decode(r.transfer.payload, a), DecodeStatus::kOk);
    const auto reply = server.on_allocation(a, r.transfer.source_node, now);
    if (!reply) return;
    std::array<std::uint8_t, Allocation::kMaxEncodedSize> buf{};
    const auto n = encode(*reply, buf);
    ASSERT_TRUE(n);
    std::array<can::CanFrame, 4> out{};
    const auto s = server_tx.send(Allocation::kType, kPriorityLow,
                                  std::span<const std::uint8_t>(buf.data(), *n), now, out);
    ASSERT_EQ(s.status, SplitStatus::kOk);
    for (std::size_t k = 0; k < s.frames; ++k) deliver(out[k], -1);
  }

  void step(std::uint64_t dt_us) {
    now += dt_us;
    for (std::size_t i = 0; i < clients.size(); ++i) {
      const auto req = clients[i].poll(now);
      if (!req) continue;
      std::array<std::uint8_t, Allocation::kMaxEncodedSize> buf{};
      const auto n = encode(*req, buf);
      ASSERT_TRUE(n);
      ASSERT_LE(*n, 7U);  // every request is one frame
      can::CanFrame f;
      ASSERT_EQ(make_anonymous_frame(Allocation::kType, kPriorityLow, 0,
                                     std::span<const std::uint8_t>(buf.data(), *n), now, f),
                SplitStatus::kOk);
      deliver(f, static_cast<int>(i));
    }
  }

  bool all_allocated() const {
    for (const auto& c : clients) {
      if (!c.node_id()) return false;
    }
    return true;
  }

  // Runs until every client has an ID (or `limit_us`); returns the time it took.
  std::uint64_t run(std::uint64_t limit_us = 20'000'000) {
    const std::uint64_t start = now;
    while (!all_allocated() && now - start < limit_us) step(1'000);
    return now - start;
  }
};

TEST(Allocation, WholeExchangeWithoutPreferenceGives125) {
  Bus bus({});
  bus.add(uid(0x10), 0, 7);
  const std::uint64_t took = bus.run();
  ASSERT_TRUE(bus.clients[0].node_id());
  EXPECT_EQ(*bus.clients[0].node_id(), 125);  // the DSDL: highest free ID
  // Rule B then D twice: the first request after 600..1000 ms, the others within 400 ms each.
  EXPECT_GE(took, 600'000U);
  EXPECT_LE(took, 1'000'000U + 2 * 400'000U + 2'000U);
  EXPECT_EQ(bus.clients[0].counters().requests, 3U);
  EXPECT_EQ(bus.clients[0].counters().confirmations, 2U);
  const auto& c = bus.server.counters();
  EXPECT_EQ(c.first_stage, 1U);
  EXPECT_EQ(c.second_stage, 1U);
  EXPECT_EQ(c.third_stage, 1U);
  EXPECT_EQ(c.allocated, 1U);
  EXPECT_EQ(c.new_entries, 1U);
  ASSERT_EQ(bus.server.table().size(), 1U);
  EXPECT_EQ(bus.server.table()[0], (AllocationEntry{uid(0x10), 125}));
  EXPECT_EQ(bus.server.table_generation(), 1U);
  // Once allocated the client is silent.
  bus.step(5'000'000);
  EXPECT_EQ(bus.clients[0].counters().requests, 3U);
}

TEST(Allocation, PreferredIdHonouredWhenFreeElseUpwardThenDownward) {
  {
    Bus bus({});
    bus.add(uid(0x10), 42, 1);
    bus.run();
    EXPECT_EQ(bus.clients[0].node_id(), 42);
  }
  {
    AllocationServerConfig cfg;
    cfg.static_nodes.set(42).set(43);
    Bus bus(cfg);
    bus.server.note_node_seen(44);  // a static node seen on the bus
    bus.add(uid(0x10), 42, 1);
    bus.run();
    EXPECT_EQ(bus.clients[0].node_id(), 45);  // first free above the preferred
  }
  {
    AllocationServerConfig cfg;
    cfg.static_nodes.set(125).set(124);
    Bus bus(cfg);
    bus.add(uid(0x10), 124, 1);
    bus.run();
    EXPECT_EQ(bus.clients[0].node_id(), 123);  // nothing free above: downward from the preferred
  }
  {
    AllocationServerConfig cfg;
    cfg.min_node_id = 120;
    Bus bus(cfg);  // the server itself is node 10: outside the range anyway
    bus.add(uid(0x10), 5, 1);
    bus.run();
    EXPECT_EQ(bus.clients[0].node_id(), 120);  // the preferred is below the range: clamped up
  }
}

TEST(Allocation, TableReuseAndTextRoundTrip) {
  Bus first({});
  first.add(uid(0x10), 42, 3);
  first.run();
  ASSERT_EQ(first.clients[0].node_id(), 42);
  const std::string text = allocation_table_to_text(first.server.table());
  EXPECT_NE(text.find("101112131415161718191a1b1c1d1e1f 42\n"), std::string::npos);
  const auto table = allocation_table_from_text(text);
  ASSERT_EQ(table.size(), 1U);
  // A new server with the saved table gives the same ID, whatever the node now prefers.
  Bus again({}, table);
  again.add(uid(0x10), 7, 99);
  again.run();
  EXPECT_EQ(again.clients[0].node_id(), 42);
  EXPECT_EQ(again.server.counters().new_entries, 0U);
  EXPECT_EQ(again.server.table_generation(), 0U);
  // ...and another node preferring 42 does not get it.
  again.add(uid(0x40), 42, 5);
  again.run();
  EXPECT_EQ(again.clients[1].node_id(), 43);
}

TEST(Allocation, TwoUniqueIdsAtOnceGetDistinctIds) {
  Bus bus({});
  bus.add(uid(0x10), 0, 11);
  bus.add(uid(0x80), 0, 12345);
  bus.run(30'000'000);
  ASSERT_TRUE(bus.all_allocated());
  EXPECT_NE(*bus.clients[0].node_id(), *bus.clients[1].node_id());
  EXPECT_EQ(bus.server.table().size(), 2U);
  EXPECT_EQ(bus.server.lookup(uid(0x10)), bus.clients[0].node_id());
  EXPECT_EQ(bus.server.lookup(uid(0x80)), bus.clients[1].node_id());
  // Each saw the other's anonymous requests (rule C).
  EXPECT_GT(bus.clients[0].counters().other_allocatees, 0U);
}

Allocation request(bool first, std::span<const std::uint8_t> bytes, std::uint8_t preferred = 0) {
  Allocation a;
  a.node_id = preferred;
  a.first_part_of_unique_id = first;
  for (std::uint8_t b : bytes) a.unique_id[a.unique_id_count++] = b;
  return a;
}

TEST(AllocationServer, UniqueIdChangingMidExchangeIsCountedAndRestarted) {
  AllocationServerConfig cfg;
  cfg.own_node_id = 10;
  AllocationServer s(cfg, {});
  const UniqueId a = uid(0x10);
  const UniqueId b = uid(0x50);
  const std::span<const std::uint8_t> sa(a), sb(b);
  ASSERT_TRUE(s.on_allocation(request(true, sa.first(6)), 0, 0));
  ASSERT_TRUE(s.on_allocation(request(false, sa.subspan(6, 6)), 0, 100'000));
  EXPECT_EQ(s.query_length(), 12U);
  // B's first stage: the query restarts with B's bytes.
  const auto echo = s.on_allocation(request(true, sb.first(6)), 0, 200'000);
  ASSERT_TRUE(echo);
  EXPECT_EQ(echo->unique_id[0], 0x50);
  EXPECT_EQ(s.counters().unique_id_changed, 1U);
  EXPECT_EQ(s.query_length(), 6U);
  // A's third stage no longer fits: out of sequence, no answer.
  EXPECT_FALSE(s.on_allocation(request(false, sa.subspan(12, 4)), 0, 250'000));
  EXPECT_EQ(s.counters().out_of_sequence, 1U);
  ASSERT_TRUE(s.on_allocation(request(false, sb.subspan(6, 6)), 0, 300'000));
  const auto done = s.on_allocation(request(false, sb.subspan(12, 4), 33), 0, 400'000);
  ASSERT_TRUE(done);
  EXPECT_EQ(done->node_id, 33);
  EXPECT_EQ(done->unique_id_count, 16);
  EXPECT_EQ(s.lookup(b), 33);
  EXPECT_FALSE(s.lookup(a));
  // A repeated first stage of the same ID is not a change.
  ASSERT_TRUE(s.on_allocation(request(true, sa.first(6)), 0, 500'000));
  ASSERT_TRUE(s.on_allocation(request(true, sa.first(6)), 0, 600'000));
  EXPECT_EQ(s.counters().unique_id_changed, 1U);
}

TEST(AllocationServer, StageOlderThanTheFollowupTimeoutRestarts) {
  AllocationServerConfig cfg;
  cfg.own_node_id = 10;
  AllocationServer s(cfg, {});
  const UniqueId a = uid(0x10);
  const std::span<const std::uint8_t> sa(a);
  ASSERT_TRUE(s.on_allocation(request(true, sa.first(6)), 0, 1'000'000));
  // 500 ms is still in time; 500.001 ms is not.
  ASSERT_TRUE(s.on_allocation(request(false, sa.subspan(6, 6)), 0, 1'500'000));
  EXPECT_FALSE(s.on_allocation(request(false, sa.subspan(12, 4)), 0, 2'000'001));
  EXPECT_EQ(s.counters().query_timeouts, 1U);
  EXPECT_EQ(s.counters().out_of_sequence, 1U);
  EXPECT_EQ(s.query_length(), 0U);
  // Malformed: a first stage of 5 bytes, a later stage of 7.
  EXPECT_FALSE(s.on_allocation(request(true, sa.first(5)), 0, 3'000'000));
  EXPECT_FALSE(s.on_allocation(request(false, sa.first(7)), 0, 3'000'000));
  EXPECT_EQ(s.counters().malformed, 2U);
  // Another allocator's (non-anonymous) Allocation is ignored.
  EXPECT_FALSE(s.on_allocation(request(true, sa.first(6)), 11, 3'000'000));
  EXPECT_EQ(s.counters().other_allocator, 1U);
}

TEST(AllocationServer, ConflictsAreRefusedAndNamed) {
  AllocationServerConfig cfg;
  cfg.own_node_id = 10;
  cfg.static_nodes.set(5);
  const std::vector<AllocationEntry> table{{uid(0x10), 5}, {uid(0x20), 6}};
  AllocationServer s(cfg, table);
  s.note_node_seen(6);
  for (const UniqueId& id : {uid(0x10), uid(0x20)}) {
    const std::span<const std::uint8_t> b(id);
    ASSERT_TRUE(s.on_allocation(request(true, b.first(6)), 0, 0));
    ASSERT_TRUE(s.on_allocation(request(false, b.subspan(6, 6)), 0, 1));
    EXPECT_FALSE(s.on_allocation(request(false, b.subspan(12, 4)), 0, 2));
  }
  EXPECT_EQ(s.counters().conflicts, 2U);
  ASSERT_TRUE(s.last_conflict());
  EXPECT_EQ(s.last_conflict()->node_id, 6);
  EXPECT_FALSE(s.last_conflict()->is_static);
  EXPECT_EQ(s.counters().allocated, 0U);

  // A table giving one ID to two nodes, or two IDs to one node, is refused at construction.
  try {
    AllocationServer bad(cfg, std::vector<AllocationEntry>{{uid(0x10), 7}, {uid(0x30), 7}});
    FAIL() << "no throw";
  } catch (const std::invalid_argument& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("101112131415161718191a1b1c1d1e1f"), std::string::npos) << what;
    EXPECT_NE(what.find("303132333435363738393a3b3c3d3e3f"), std::string::npos) << what;
  }
  EXPECT_THROW(AllocationServer(cfg, std::vector<AllocationEntry>{{uid(1), 7}, {uid(1), 8}}),
               std::invalid_argument);
  AllocationServerConfig zero;
  EXPECT_THROW(AllocationServer(zero, {}), std::invalid_argument);
}

TEST(AllocationServer, NoFreeIdIsCounted) {
  AllocationServerConfig cfg;
  cfg.own_node_id = 10;
  cfg.min_node_id = 100;
  cfg.max_node_id = 100;
  AllocationServer s(cfg, std::vector<AllocationEntry>{{uid(0x70), 100}});
  const UniqueId a = uid(0x10);
  const std::span<const std::uint8_t> sa(a);
  ASSERT_TRUE(s.on_allocation(request(true, sa.first(6)), 0, 0));
  ASSERT_TRUE(s.on_allocation(request(false, sa.subspan(6, 6)), 0, 1));
  EXPECT_FALSE(s.on_allocation(request(false, sa.subspan(12, 4)), 0, 2));
  EXPECT_EQ(s.counters().no_free_id, 1U);
}

TEST(AllocationClient, FollowsTheAllocateeRules) {
  AllocationClient c(AllocationClientConfig{uid(0x10), 42, 9}, 0);
  EXPECT_GE(c.next_request_us(), 600'000U);
  EXPECT_LE(c.next_request_us(), 1'000'000U);
  EXPECT_FALSE(c.poll(c.next_request_us() - 1));
  const auto first = c.poll(c.next_request_us());
  ASSERT_TRUE(first);
  EXPECT_TRUE(first->first_part_of_unique_id);
  EXPECT_EQ(first->node_id, 42);
  EXPECT_EQ(first->unique_id_count, 6);
  // A matching echo of 6 bytes: the next request comes within the followup delay.
  const std::uint64_t t = 2'000'000;
  Allocation echo;
  for (std::uint8_t i = 0; i < 6; ++i) echo.unique_id[echo.unique_id_count++] = 0x10 + i;
  c.on_allocation(echo, 10, t);
  EXPECT_EQ(c.confirmed_bytes(), 6U);
  EXPECT_LE(c.next_request_us(), t + 400'000U);
  const auto second = c.poll(c.next_request_us());
  ASSERT_TRUE(second);
  EXPECT_FALSE(second->first_part_of_unique_id);
  EXPECT_EQ(second->unique_id[0], 0x16);
  // An echo of someone else's ID resets to the first stage.
  Allocation other = echo;
  other.unique_id[0] = 0x99;
  c.on_allocation(other, 10, 3'000'000);
  EXPECT_EQ(c.counters().mismatches, 1U);
  EXPECT_EQ(c.confirmed_bytes(), 0U);
  EXPECT_GE(c.next_request_us(), 3'600'000U);  // rule C restarted the timer
  // A full echo with node ID 0 is not an allocation; with an ID it is.
  Allocation full;
  for (std::uint8_t i = 0; i < 16; ++i) full.unique_id[full.unique_id_count++] = 0x10 + i;
  c.on_allocation(full, 10, 3'100'000);
  EXPECT_FALSE(c.node_id());
  full.node_id = 42;
  c.on_allocation(full, 10, 3'200'000);
  EXPECT_EQ(c.node_id(), 42);
  EXPECT_FALSE(c.poll(10'000'000));
  EXPECT_THROW(AllocationClient(AllocationClientConfig{uid(1), 128, 1}, 0), std::invalid_argument);
}

TEST(AllocationTableText, RejectsBadLines) {
  EXPECT_TRUE(allocation_table_from_text("# nothing\n\n").empty());
  EXPECT_THROW(allocation_table_from_text("1011 5\n"), std::invalid_argument);
  EXPECT_THROW(allocation_table_from_text("zz1112131415161718191a1b1c1d1e1f 5\n"),
               std::invalid_argument);
  EXPECT_THROW(allocation_table_from_text("101112131415161718191a1b1c1d1e1f 0\n"),
               std::invalid_argument);
  EXPECT_THROW(allocation_table_from_text("101112131415161718191a1b1c1d1e1f 128\n"),
               std::invalid_argument);
  EXPECT_THROW(allocation_table_from_text("101112131415161718191a1b1c1d1e1f 5\n"
                                          "202122232425262728292a2b2c2d2e2f 5\n"),
               std::invalid_argument);
  const auto t = allocation_table_from_text("101112131415161718191A1B1C1D1E1F 5\r\n");
  ASSERT_EQ(t.size(), 1U);
  EXPECT_EQ(t[0], (AllocationEntry{uid(0x10), 5}));
}

}  // namespace
}  // namespace axisbench::dronecan
