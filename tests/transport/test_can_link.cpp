// The SocketCAN interface checks: RTM_NEWLINK replies built here byte by byte as the
// kernel lays them out (struct nlmsghdr, struct ifinfomsg, rtattrs 4-byte aligned, IFLA_LINKINFO
// nesting IFLA_INFO_KIND and IFLA_INFO_DATA with struct can_bittiming), parsed and judged; cut
// and corrupted replies counted or refused, never read past the end (each parse gets a buffer
// of exactly its size: ASan runs of this suite would catch an over-read). And live on this
// machine: `lo` is not CAN, a missing name is no such interface (no CAN module needed).

#include <linux/can/netlink.h>
#include <linux/if_link.h>
#include <linux/netlink.h>
#include <linux/rtnetlink.h>
#include <net/if.h>
#include <net/if_arp.h>

#include <cerrno>
#include <cstring>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "axisbench/transport/can_link.hpp"
#include "axisbench/transport/socketcan.hpp"

namespace axisbench::transport {
namespace {

// An rtnetlink message as the kernel writes it: nla_put() pads every attribute to 4 bytes, a
// nest's length covers its attributes, nlmsg_len the whole message.
class Netlink {
 public:
  explicit Netlink(std::uint16_t type) {
    nlmsghdr h{};
    h.nlmsg_type = type;
    h.nlmsg_seq = 1;
    append(&h, sizeof h);
  }
  static Netlink link(std::uint16_t link_type, unsigned flags, int index = 4) {
    Netlink m(RTM_NEWLINK);
    ifinfomsg ifi{};
    ifi.ifi_family = AF_UNSPEC;
    ifi.ifi_type = link_type;
    ifi.ifi_index = index;
    ifi.ifi_flags = flags;
    m.append(&ifi, sizeof ifi);
    return m;
  }
  static std::vector<std::uint8_t> error(int err) {
    Netlink m(NLMSG_ERROR);
    nlmsgerr e{};
    e.error = -err;
    e.msg.nlmsg_type = RTM_GETLINK;
    m.append(&e, sizeof e);
    return m.bytes();
  }
  Netlink& attr(std::uint16_t type, const void* data, std::size_t size) {
    rtattr a{};
    a.rta_type = type;
    a.rta_len = static_cast<unsigned short>(RTA_LENGTH(size));
    append(&a, sizeof a);
    append(data, size);
    pad();
    return *this;
  }
  Netlink& u32(std::uint16_t type, std::uint32_t value) { return attr(type, &value, sizeof value); }
  Netlink& u8(std::uint16_t type, std::uint8_t value) { return attr(type, &value, sizeof value); }
  Netlink& text(std::uint16_t type, const std::string& s) {
    return attr(type, s.c_str(), s.size() + 1);
  }
  Netlink& begin(std::uint16_t type) {
    nests_.push_back(bytes_.size());
    rtattr a{};
    a.rta_type = type;
    append(&a, sizeof a);
    return *this;
  }
  Netlink& end() {
    const std::size_t at = nests_.back();
    nests_.pop_back();
    const auto len = static_cast<unsigned short>(bytes_.size() - at);
    std::memcpy(bytes_.data() + at, &len, sizeof len);
    return *this;
  }
  std::vector<std::uint8_t> bytes() const {
    std::vector<std::uint8_t> out = bytes_;
    const auto len = static_cast<std::uint32_t>(out.size());
    std::memcpy(out.data(), &len, sizeof len);
    return out;
  }

 private:
  void append(const void* data, std::size_t size) {
    const auto* p = static_cast<const std::uint8_t*>(data);
    bytes_.insert(bytes_.end(), p, p + size);
  }
  void pad() { bytes_.resize(RTA_ALIGN(bytes_.size()), 0); }
  std::vector<std::uint8_t> bytes_;
  std::vector<std::size_t> nests_;
};

can_bittiming timing(std::uint32_t bitrate) {
  // What the kernel computed for a gs_usb adapter (48 MHz clock) at 1 Mbit/s: 87.5 %.
  can_bittiming bt{};
  bt.bitrate = bitrate;
  bt.sample_point = 875;
  bt.tq = 20;
  bt.prop_seg = 21;
  bt.phase_seg1 = 21;
  bt.phase_seg2 = 6;
  bt.sjw = 1;
  bt.brp = 1;
  return bt;
}

struct CanDevice {
  std::string name = "can0";
  bool up = true;
  std::uint32_t bitrate = 1'000'000;
  bool with_timing = true;
  std::uint32_t restart_ms = 100;
  std::uint32_t state = CAN_STATE_ERROR_ACTIVE;
  std::uint32_t txqueuelen = 10;
};

// The attributes in the order rtnl_fill_ifinfo() and can_fill_info() put them, with the ones
// the parser does not read (MTU, operstate, bit-timing constants, clock) among them.
std::vector<std::uint8_t> can_reply(const CanDevice& d) {
  Netlink m = Netlink::link(ARPHRD_CAN, d.up ? (IFF_UP | IFF_RUNNING | IFF_NOARP) : IFF_NOARP);
  m.text(IFLA_IFNAME, d.name).u32(IFLA_TXQLEN, d.txqueuelen).u8(IFLA_OPERSTATE, d.up ? 6 : 2);
  m.u32(IFLA_MTU, 16).begin(IFLA_LINKINFO).text(IFLA_INFO_KIND, "can");
  m.begin(IFLA_INFO_DATA);
  if (d.with_timing) {
    const can_bittiming bt = timing(d.bitrate);
    m.attr(IFLA_CAN_BITTIMING, &bt, sizeof bt);
    const can_bittiming_const limits{"gs_usb", 1, 16, 1, 8, 4, 1, 1024, 1};
    m.attr(IFLA_CAN_BITTIMING_CONST, &limits, sizeof limits);
  }
  const can_clock clock{48'000'000};
  m.attr(IFLA_CAN_CLOCK, &clock, sizeof clock);
  m.u32(IFLA_CAN_STATE, d.state);
  const can_ctrlmode mode{0, 0};
  m.attr(IFLA_CAN_CTRLMODE, &mode, sizeof mode);
  m.u32(IFLA_CAN_RESTART_MS, d.restart_ms);
  m.end().end();
  return m.bytes();
}

std::vector<std::uint8_t> vcan_reply(bool up) {
  Netlink m = Netlink::link(ARPHRD_CAN, up ? (IFF_UP | IFF_RUNNING | IFF_NOARP) : IFF_NOARP);
  m.text(IFLA_IFNAME, "vcan0").u32(IFLA_TXQLEN, 0).u32(IFLA_MTU, 72);
  m.begin(IFLA_LINKINFO).text(IFLA_INFO_KIND, "vcan").end();
  return m.bytes();
}

LinkReply parse(const std::vector<std::uint8_t>& bytes) {
  // Exactly the bytes given, on the heap: a read past the end is a heap overflow for ASan.
  std::vector<std::uint8_t> exact(bytes);
  exact.shrink_to_fit();
  return parse_link_reply(exact);
}

CanLinkRequirements needs(std::uint32_t burst = 9) {
  CanLinkRequirements r;
  r.bitrate = 1'000'000;
  r.tx_burst_frames = burst;
  r.tx_burst_detail = "RawCommand 1, NodeStatus 1";
  return r;
}

const std::string kSetup =
    "sudo ip link set can0 down; sudo ip link set can0 up type can bitrate 1000000 restart-ms "
    "100";

bool contains(const std::string& text, const std::string& part) {
  return text.find(part) != std::string::npos;
}

TEST(CanLink, RealControllerUpAtOneMegabitIsAccepted) {
  const LinkReply r = parse(can_reply({}));
  ASSERT_EQ(r.status, LinkReplyStatus::kLink);
  EXPECT_EQ(r.info.name, "can0");
  EXPECT_EQ(r.info.index, 4);
  EXPECT_TRUE(r.info.is_can());
  EXPECT_FALSE(r.info.is_virtual());
  EXPECT_TRUE(r.info.up);
  EXPECT_EQ(r.info.kind, "can");
  EXPECT_EQ(r.info.bitrate, 1'000'000u);
  EXPECT_EQ(r.info.sample_point, 875u);
  EXPECT_EQ(r.info.restart_ms, 100u);
  EXPECT_EQ(r.info.can_state, static_cast<std::uint32_t>(CAN_STATE_ERROR_ACTIVE));
  EXPECT_EQ(r.info.txqueuelen, 10u);
  EXPECT_EQ(r.info.malformed_attributes, 0u);

  const CanLinkVerdict v = check_can_link(r, "can0", needs());
  EXPECT_FALSE(v.refusal) << *v.refusal;
  EXPECT_TRUE(v.warnings.empty()) << v.warnings.front();
  EXPECT_EQ(v.summary,
            "can0: CAN (can), up, 1000000 bit/s, sample point 87.5 %, restart-ms 100, "
            "txqueuelen 10");
  ASSERT_EQ(v.bus_off_advice.size(), 1u);
  EXPECT_TRUE(contains(v.bus_off_advice[0], "restarts by itself after restart-ms 100"));
}

TEST(CanLink, WrongBitrateIsRefusedWithTheCommandThatSetsIt) {
  CanDevice d;
  d.bitrate = 500'000;
  const CanLinkVerdict v = check_can_link(parse(can_reply(d)), "can0", needs());
  ASSERT_TRUE(v.refusal);
  EXPECT_TRUE(contains(*v.refusal, "runs at 500000 bit/s but can.bitrate is 1000000"))
      << *v.refusal;
  EXPECT_TRUE(contains(*v.refusal, "allowed 10000..1000000")) << *v.refusal;
  EXPECT_TRUE(contains(*v.refusal, kSetup)) << *v.refusal;
  // The other way round: the bench configured for 500 kbit/s, the bus at 1 Mbit/s.
  CanLinkRequirements slow = needs();
  slow.bitrate = 500'000;
  const CanLinkVerdict w = check_can_link(parse(can_reply({})), "can0", slow);
  ASSERT_TRUE(w.refusal);
  EXPECT_TRUE(contains(*w.refusal, "up type can bitrate 500000 restart-ms 100")) << *w.refusal;
}

TEST(CanLink, DownIsRefusedWithTheCommandThatBringsItUp) {
  CanDevice d;
  d.up = false;
  const LinkReply r = parse(can_reply(d));
  EXPECT_FALSE(r.info.up);
  const CanLinkVerdict v = check_can_link(r, "can0", needs());
  ASSERT_TRUE(v.refusal);
  EXPECT_EQ(*v.refusal, "CAN interface 'can0' is down; bring it up with: " + kSetup);
}

TEST(CanLink, NoBitTimingOnARealControllerIsRefused) {
  CanDevice d;
  d.with_timing = false;
  const CanLinkVerdict v = check_can_link(parse(can_reply(d)), "can0", needs());
  ASSERT_TRUE(v.refusal);
  EXPECT_TRUE(contains(*v.refusal, "has no bit timing")) << *v.refusal;
  EXPECT_TRUE(contains(*v.refusal, kSetup)) << *v.refusal;
}

TEST(CanLink, RestartMsZeroWarnsAndTellsTheBusOffCommand) {
  CanDevice d;
  d.restart_ms = 0;
  const CanLinkVerdict v = check_can_link(parse(can_reply(d)), "can0", needs());
  EXPECT_FALSE(v.refusal);
  ASSERT_EQ(v.warnings.size(), 1u);
  EXPECT_TRUE(contains(v.warnings[0], "restart-ms 0 (the kernel's default)")) << v.warnings[0];
  EXPECT_TRUE(contains(v.warnings[0], kSetup)) << v.warnings[0];
  ASSERT_EQ(v.bus_off_advice.size(), 2u);
  EXPECT_EQ(v.bus_off_advice[0],
            "restart-ms is 0 on can0: it stays bus-off until restarted: sudo ip link set can0 "
            "type can restart");
  EXPECT_EQ(v.bus_off_advice[1], "to have can0 restart by itself after a bus-off: " + kSetup);
  for (const auto& line : v.bus_off_advice) EXPECT_LT(line.size(), 150u) << line;
}

TEST(CanLink, BusOffNowIsRefused) {
  CanDevice d;
  d.state = CAN_STATE_BUS_OFF;
  const CanLinkVerdict v = check_can_link(parse(can_reply(d)), "can0", needs());
  ASSERT_TRUE(v.refusal);
  EXPECT_TRUE(contains(*v.refusal, "is bus-off now")) << *v.refusal;
  EXPECT_TRUE(contains(*v.refusal, "sudo ip link set can0 type can restart")) << *v.refusal;
}

TEST(CanLink, ShortTxQueueWarnsWithTheLengthNeeded) {
  const LinkReply r = parse(can_reply({}));  // txqueuelen 10
  EXPECT_TRUE(check_can_link(r, "can0", needs(10)).warnings.empty());
  EXPECT_TRUE(check_can_link(r, "can0", needs(0)).warnings.empty());  // 0: not checked
  const CanLinkVerdict v = check_can_link(r, "can0", needs(11));
  EXPECT_FALSE(v.refusal);
  ASSERT_EQ(v.warnings.size(), 1u);
  EXPECT_TRUE(contains(v.warnings[0], "txqueuelen 10, below the 11 frames")) << v.warnings[0];
  EXPECT_TRUE(contains(v.warnings[0], "(RawCommand 1, NodeStatus 1)")) << v.warnings[0];
  EXPECT_TRUE(contains(v.warnings[0], "sudo ip link set can0 txqueuelen 11")) << v.warnings[0];
}

TEST(CanLink, VcanIsVirtualAndAcceptedWithoutBitTiming) {
  const LinkReply r = parse(vcan_reply(true));
  ASSERT_EQ(r.status, LinkReplyStatus::kLink);
  EXPECT_TRUE(r.info.is_can());
  EXPECT_TRUE(r.info.is_virtual());
  EXPECT_FALSE(r.info.bitrate);
  EXPECT_FALSE(r.info.restart_ms);
  // vcan's txqueuelen is 0 (no queue at all): never held against the burst.
  const CanLinkVerdict v = check_can_link(r, "vcan0", needs(50));
  EXPECT_FALSE(v.refusal) << *v.refusal;
  EXPECT_TRUE(v.warnings.empty());
  EXPECT_TRUE(v.bus_off_advice.empty());
  EXPECT_TRUE(contains(v.summary, "vcan0: virtual CAN (vcan), up")) << v.summary;

  const CanLinkVerdict down = check_can_link(parse(vcan_reply(false)), "vcan0", needs());
  ASSERT_TRUE(down.refusal);
  EXPECT_EQ(*down.refusal,
            "virtual CAN interface 'vcan0' is down; bring it up with: sudo ip link set up vcan0");
}

TEST(CanLink, ANonCanInterfaceIsRefused) {
  Netlink m = Netlink::link(ARPHRD_ETHER, IFF_UP | IFF_RUNNING);
  m.text(IFLA_IFNAME, "eth0").u32(IFLA_TXQLEN, 1000);
  m.begin(IFLA_LINKINFO).text(IFLA_INFO_KIND, "veth").end();
  const LinkReply r = parse(m.bytes());
  EXPECT_FALSE(r.info.is_can());
  EXPECT_EQ(r.info.kind, "veth");
  const CanLinkVerdict v = check_can_link(r, "eth0", needs());
  ASSERT_TRUE(v.refusal);
  EXPECT_TRUE(contains(*v.refusal, "'eth0' is not a CAN interface (link type 1, kind veth)"))
      << *v.refusal;
}

TEST(CanLink, InfoDataIsReadOnlyForKindCan) {
  // A vxcan's IFLA_INFO_DATA holds its peer, not IFLA_CAN_*: attribute 1 there is not bit timing.
  const can_bittiming bt = timing(125'000);
  Netlink m = Netlink::link(ARPHRD_CAN, IFF_UP | IFF_RUNNING);
  m.text(IFLA_IFNAME, "vxcan0").begin(IFLA_LINKINFO).text(IFLA_INFO_KIND, "vxcan");
  m.begin(IFLA_INFO_DATA).attr(IFLA_CAN_BITTIMING, &bt, sizeof bt).end().end();
  const LinkReply r = parse(m.bytes());
  EXPECT_FALSE(r.info.bitrate);
  EXPECT_TRUE(r.info.is_virtual());
  EXPECT_FALSE(check_can_link(r, "vxcan0", needs()).refusal);
}

TEST(CanLink, NestedFlagOnLinkInfoIsUnderstood) {
  std::vector<std::uint8_t> bytes = can_reply({});
  // Newer kernels may set NLA_F_NESTED on nests: find IFLA_LINKINFO's header and set it.
  const std::size_t at = NLMSG_SPACE(sizeof(ifinfomsg));
  std::size_t offset = at;
  bool found = false;
  while (offset + sizeof(rtattr) <= bytes.size()) {
    rtattr a{};
    std::memcpy(&a, bytes.data() + offset, sizeof a);
    if (a.rta_type == IFLA_LINKINFO) {
      a.rta_type = static_cast<unsigned short>(a.rta_type | NLA_F_NESTED);
      std::memcpy(bytes.data() + offset, &a, sizeof a);
      found = true;
      break;
    }
    offset += RTA_ALIGN(a.rta_len);
  }
  ASSERT_TRUE(found);
  EXPECT_EQ(parse(bytes).info.bitrate, 1'000'000u);
}

TEST(CanLink, ErrorsFromTheKernel) {
  const LinkReply missing = parse(Netlink::error(ENODEV));
  EXPECT_EQ(missing.status, LinkReplyStatus::kNoSuchInterface);
  const CanLinkVerdict v = check_can_link(missing, "can7", needs());
  ASSERT_TRUE(v.refusal);
  EXPECT_TRUE(contains(*v.refusal, "no such interface 'can7'")) << *v.refusal;
  EXPECT_TRUE(contains(*v.refusal, "sudo ip link add dev can7 type vcan")) << *v.refusal;

  const LinkReply denied = parse(Netlink::error(EPERM));
  EXPECT_EQ(denied.status, LinkReplyStatus::kKernelError);
  EXPECT_EQ(denied.error, EPERM);
  const CanLinkVerdict d = check_can_link(denied, "can0", needs());
  ASSERT_TRUE(d.refusal);
  EXPECT_TRUE(contains(*d.refusal, std::strerror(EPERM))) << *d.refusal;

  // An acknowledgement (error 0) and an unrelated message type are no answer about a link.
  EXPECT_EQ(parse(Netlink::error(0)).status, LinkReplyStatus::kMalformed);
  EXPECT_EQ(parse(Netlink(RTM_NEWADDR).bytes()).status, LinkReplyStatus::kMalformed);
  EXPECT_TRUE(check_can_link(parse({}), "can0", needs()).refusal);
}

TEST(CanLink, EveryTruncationIsCountedOrRefusedNeverReadPast) {
  const std::vector<std::uint8_t> whole = can_reply({});
  for (std::size_t n = 0; n < whole.size(); ++n) {
    // Cut after n bytes; nlmsg_len still says the whole size (the parser clips to the buffer).
    const std::vector<std::uint8_t> cut(whole.begin(), whole.begin() + static_cast<long>(n));
    const LinkReply r = parse(cut);
    if (n < NLMSG_LENGTH(sizeof(ifinfomsg))) {
      EXPECT_EQ(r.status, LinkReplyStatus::kMalformed) << n;
    } else {
      ASSERT_EQ(r.status, LinkReplyStatus::kLink) << n;
      EXPECT_GE(r.info.malformed_attributes, 1u) << n;
      // What was read before the cut is the true value.
      EXPECT_EQ(r.info.txqueuelen.value_or(10), 10u) << n;
      EXPECT_EQ(r.info.bitrate.value_or(1'000'000), 1'000'000u) << n;
    }
    const CanLinkVerdict v = check_can_link(r, "can0", needs());
    ASSERT_TRUE(v.refusal) << n;
    if (r.status == LinkReplyStatus::kLink) {
      EXPECT_TRUE(contains(*v.refusal, "cut or malformed")) << *v.refusal;
    }
  }
}

TEST(CanLink, BadAttributeLengthsAreCountedAndSkipped) {
  // IFLA_TXQLEN with 2 bytes, a bit timing of 8 bytes (shorter than struct can_bittiming),
  // restart-ms fine: the two short ones counted, neither value taken.
  Netlink m = Netlink::link(ARPHRD_CAN, IFF_UP | IFF_RUNNING);
  const std::uint16_t two = 10;
  m.text(IFLA_IFNAME, "can0").attr(IFLA_TXQLEN, &two, sizeof two);
  m.begin(IFLA_LINKINFO).text(IFLA_INFO_KIND, "can").begin(IFLA_INFO_DATA);
  const std::uint32_t short_timing[2] = {1'000'000, 875};
  m.attr(IFLA_CAN_BITTIMING, short_timing, sizeof short_timing);
  m.u32(IFLA_CAN_RESTART_MS, 100).end().end();
  const LinkReply r = parse(m.bytes());
  ASSERT_EQ(r.status, LinkReplyStatus::kLink);
  EXPECT_EQ(r.info.malformed_attributes, 2u);
  EXPECT_FALSE(r.info.txqueuelen);
  EXPECT_FALSE(r.info.bitrate);
  EXPECT_EQ(r.info.restart_ms, 100u);
  const CanLinkVerdict v = check_can_link(r, "can0", needs());
  ASSERT_TRUE(v.refusal);
  EXPECT_TRUE(contains(*v.refusal, "(2 attributes skipped)")) << *v.refusal;

  // An attribute whose length runs past the message, and one shorter than its own header:
  // counted, and the walk stops there (nothing after it can be located).
  for (const unsigned short bad_len :
       {static_cast<unsigned short>(400), static_cast<unsigned short>(2)}) {
    std::vector<std::uint8_t> bytes = can_reply({});
    const std::size_t at = NLMSG_SPACE(sizeof(ifinfomsg));  // IFLA_IFNAME, the first
    std::memcpy(bytes.data() + at, &bad_len, sizeof bad_len);
    const LinkReply b = parse(bytes);
    ASSERT_EQ(b.status, LinkReplyStatus::kLink);
    EXPECT_EQ(b.info.malformed_attributes, 1u) << bad_len;
    EXPECT_TRUE(b.info.name.empty());
    EXPECT_FALSE(b.info.bitrate);
  }

  // nlmsg_len shorter than the bytes received: what lies beyond it is not read.
  std::vector<std::uint8_t> bytes = can_reply({});
  const auto header_only = static_cast<std::uint32_t>(NLMSG_SPACE(sizeof(ifinfomsg)));
  std::memcpy(bytes.data(), &header_only, sizeof header_only);
  const LinkReply h = parse(bytes);
  ASSERT_EQ(h.status, LinkReplyStatus::kLink);
  EXPECT_TRUE(h.info.name.empty());
  EXPECT_EQ(h.info.malformed_attributes, 0u);
}

// Live, on this machine's kernel (no CAN module here: rtnetlink answers anyway).
TEST(CanLinkLive, LoopbackIsNotACanInterface) {
  const LinkReply r = query_link("lo");
  ASSERT_EQ(r.status, LinkReplyStatus::kLink) << std::strerror(r.error);
  EXPECT_EQ(r.info.name, "lo");
  EXPECT_EQ(r.info.link_type, ARPHRD_LOOPBACK);
  EXPECT_EQ(r.info.index, static_cast<int>(if_nametoindex("lo")));
  const CanLinkVerdict v = check_can_link(r, "lo", needs());
  ASSERT_TRUE(v.refusal);
  EXPECT_TRUE(contains(*v.refusal, "'lo' is not a CAN interface")) << *v.refusal;
}

TEST(CanLinkLive, AMissingNameIsNoSuchInterface) {
  ASSERT_EQ(if_nametoindex("axb-none0"), 0u);
  const LinkReply r = query_link("axb-none0");
  EXPECT_EQ(r.status, LinkReplyStatus::kNoSuchInterface) << std::strerror(r.error);
  const CanLinkVerdict v = check_can_link(r, "axb-none0", needs());
  ASSERT_TRUE(v.refusal);
  EXPECT_TRUE(contains(*v.refusal, "no such interface 'axb-none0'")) << *v.refusal;
}

TEST(CanLinkLive, TheTransportRefusesBeforeOpeningASocket) {
  // The check runs before the CAN socket opens, so this kernel (no CAN) still says what is
  // wrong with the name rather than "no SocketCAN support".
  SocketCanParams p;
  p.interface = "lo";
  try {
    SocketCanTransport t(p);
    FAIL() << "lo accepted";
  } catch (const CanInterfaceError& e) {
    EXPECT_TRUE(contains(e.what(), "'lo' is not a CAN interface")) << e.what();
  }
  p.interface = "axb-none0";
  EXPECT_THROW(SocketCanTransport{p}, CanInterfaceError);
}

}  // namespace
}  // namespace axisbench::transport
