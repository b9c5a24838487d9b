#include "axisbench/transport/can_link.hpp"

#include <linux/can/netlink.h>
#include <linux/if_link.h>
#include <linux/netlink.h>
#include <linux/rtnetlink.h>
#include <net/if.h>
#include <net/if_arp.h>
#include <sys/socket.h>
#include <sys/time.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cerrno>
#include <cstring>

#include <fmt/format.h>

namespace axisbench::transport {
namespace {

using Bytes = std::span<const std::uint8_t>;

template <class T>
T read_as(Bytes bytes, std::size_t offset) {
  T value{};
  std::memcpy(&value, bytes.data() + offset, sizeof value);
  return value;
}

// Calls f(type, payload) for each rtattr in `bytes`. A header that does not fit, a length
// shorter than the header or reaching past the end stops the walk (nothing after it can be
// located) and counts one malformed attribute; so do 1-3 stray bytes at the end.
template <class F>
void for_each_attribute(Bytes bytes, std::uint32_t& malformed, F&& f) {
  std::size_t offset = 0;
  while (offset < bytes.size()) {
    if (bytes.size() - offset < sizeof(rtattr)) {
      ++malformed;
      return;
    }
    const auto header = read_as<rtattr>(bytes, offset);
    if (header.rta_len < sizeof(rtattr) || header.rta_len > bytes.size() - offset) {
      ++malformed;
      return;
    }
    // NLA_F_NESTED / NLA_F_NET_BYTEORDER may be set on the type by newer kernels.
    f(static_cast<std::uint16_t>(header.rta_type & NLA_TYPE_MASK),
      bytes.subspan(offset + sizeof(rtattr), header.rta_len - sizeof(rtattr)));
    offset += RTA_ALIGN(header.rta_len);
  }
}

std::string attribute_string(Bytes payload) {
  const auto* begin = reinterpret_cast<const char*>(payload.data());
  return std::string(begin, std::find(begin, begin + payload.size(), '\0'));
}

std::optional<std::uint32_t> attribute_u32(Bytes payload, std::uint32_t& malformed) {
  if (payload.size() < sizeof(std::uint32_t)) {
    ++malformed;
    return std::nullopt;
  }
  return read_as<std::uint32_t>(payload, 0);
}

void parse_can_data(Bytes data, CanLinkInfo& info) {
  for_each_attribute(data, info.malformed_attributes, [&](std::uint16_t type, Bytes payload) {
    switch (type) {
      case IFLA_CAN_BITTIMING:
        if (payload.size() < sizeof(can_bittiming)) {
          ++info.malformed_attributes;
          return;
        }
        {
          const auto bt = read_as<can_bittiming>(payload, 0);
          info.bitrate = bt.bitrate;
          info.sample_point = bt.sample_point;
        }
        return;
      case IFLA_CAN_RESTART_MS:
        info.restart_ms = attribute_u32(payload, info.malformed_attributes);
        return;
      case IFLA_CAN_STATE:
        info.can_state = attribute_u32(payload, info.malformed_attributes);
        return;
      default:
        return;
    }
  });
}

std::string bring_up_vcan_hint(const std::string& iface) {
  return "bring one up with:\n  sudo modprobe vcan\n  sudo ip link add dev " + iface +
         " type vcan\n  sudo ip link set up " + iface +
         "\n(or, for a real adapter: sudo ip link set " + iface +
         " up type can bitrate 1000000 restart-ms 100), or run without --can to use the "
         "built-in emulator";
}

std::string describe_kind(const CanLinkInfo& info) {
  return info.kind.empty() ? std::string("no kind") : "kind " + info.kind;
}

}  // namespace

bool CanLinkInfo::is_can() const { return link_type == ARPHRD_CAN; }

LinkReply parse_link_reply(Bytes bytes) {
  LinkReply reply;
  if (bytes.size() < sizeof(nlmsghdr)) return reply;
  const auto header = read_as<nlmsghdr>(bytes, 0);
  if (header.nlmsg_len < sizeof(nlmsghdr)) return reply;
  const std::size_t length = std::min<std::size_t>(header.nlmsg_len, bytes.size());
  const Bytes message = bytes.first(length);
  if (header.nlmsg_type == NLMSG_ERROR) {
    if (length < NLMSG_LENGTH(sizeof(int))) return reply;
    const int error = -read_as<int>(message, NLMSG_HDRLEN);
    if (error <= 0) return reply;  // an acknowledgement, not an answer about a link
    reply.status =
        error == ENODEV ? LinkReplyStatus::kNoSuchInterface : LinkReplyStatus::kKernelError;
    reply.error = error;
    return reply;
  }
  if (header.nlmsg_type != RTM_NEWLINK || length < NLMSG_LENGTH(sizeof(ifinfomsg))) return reply;
  const auto ifi = read_as<ifinfomsg>(message, NLMSG_HDRLEN);
  CanLinkInfo& info = reply.info;
  // A message longer than what was received was cut: whatever is missing cannot be known.
  if (header.nlmsg_len > bytes.size()) ++info.malformed_attributes;
  info.index = ifi.ifi_index;
  info.link_type = ifi.ifi_type;
  info.up = (ifi.ifi_flags & IFF_UP) != 0;
  info.running = (ifi.ifi_flags & IFF_RUNNING) != 0;
  const std::size_t attributes_at = NLMSG_SPACE(sizeof(ifinfomsg));
  const Bytes attributes = length > attributes_at ? message.subspan(attributes_at) : Bytes{};
  Bytes can_data;
  for_each_attribute(attributes, info.malformed_attributes, [&](std::uint16_t type, Bytes payload) {
    switch (type) {
      case IFLA_IFNAME:
        info.name = attribute_string(payload);
        return;
      case IFLA_TXQLEN:
        info.txqueuelen = attribute_u32(payload, info.malformed_attributes);
        return;
      case IFLA_LINKINFO:
        for_each_attribute(payload, info.malformed_attributes,
                           [&](std::uint16_t inner, Bytes inner_payload) {
                             if (inner == IFLA_INFO_KIND)
                               info.kind = attribute_string(inner_payload);
                             if (inner == IFLA_INFO_DATA) can_data = inner_payload;
                           });
        return;
      default:
        return;
    }
  });
  // IFLA_INFO_DATA means what IFLA_INFO_KIND says; only "can" lays it out as IFLA_CAN_*.
  if (info.kind == "can") parse_can_data(can_data, info);
  reply.status = LinkReplyStatus::kLink;
  return reply;
}

LinkReply query_link(const std::string& name) {
  LinkReply failed;
  failed.status = LinkReplyStatus::kKernelError;
  const int fd = ::socket(AF_NETLINK, SOCK_RAW | SOCK_CLOEXEC, NETLINK_ROUTE);
  if (fd < 0) {
    failed.error = errno;
    return failed;
  }
  timeval timeout{1, 0};
  ::setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &timeout, sizeof timeout);

  struct Request {
    nlmsghdr header;
    ifinfomsg ifi;
    std::array<std::uint8_t, RTA_SPACE(256)> attributes;
  } request{};
  const std::size_t name_size = std::min<std::size_t>(name.size(), 255) + 1;  // with its NUL
  rtattr name_attribute{};
  name_attribute.rta_type = IFLA_IFNAME;
  name_attribute.rta_len = static_cast<unsigned short>(RTA_LENGTH(name_size));
  std::memcpy(request.attributes.data(), &name_attribute, sizeof name_attribute);
  std::memcpy(request.attributes.data() + RTA_LENGTH(0), name.data(), name_size - 1);
  request.header.nlmsg_len =
      static_cast<std::uint32_t>(NLMSG_SPACE(sizeof(ifinfomsg)) + RTA_SPACE(name_size));
  request.header.nlmsg_type = RTM_GETLINK;
  request.header.nlmsg_flags = NLM_F_REQUEST;
  request.header.nlmsg_seq = 1;
  request.ifi.ifi_family = AF_UNSPEC;

  sockaddr_nl kernel{};
  kernel.nl_family = AF_NETLINK;
  if (::sendto(fd, &request, request.header.nlmsg_len, 0, reinterpret_cast<sockaddr*>(&kernel),
               sizeof kernel) < 0) {
    failed.error = errno;
    ::close(fd);
    return failed;
  }
  // A link's reply is a few kB (its statistics are the largest part).
  std::vector<std::uint8_t> buffer(32 * 1024);
  ssize_t n = 0;
  do {
    n = ::recv(fd, buffer.data(), buffer.size(), 0);
  } while (n < 0 && errno == EINTR);
  const int recv_errno = errno;
  ::close(fd);
  if (n < 0) {
    failed.error = recv_errno;
    return failed;
  }
  return parse_link_reply(Bytes(buffer.data(), static_cast<std::size_t>(n)));
}

std::string can_link_setup_command(const std::string& name, std::uint32_t bitrate) {
  return fmt::format(
      "sudo ip link set {0} down; sudo ip link set {0} up type can bitrate {1} "
      "restart-ms 100",
      name, bitrate);
}

namespace {

// What the kernel's reply alone refuses: no such interface, an unreadable description, a link
// that is not CAN. True when it refuses (`v` then says why).
bool refuse_reply(const LinkReply& reply, const std::string& name, CanLinkVerdict& v) {
  const CanLinkInfo& info = reply.info;
  switch (reply.status) {
    case LinkReplyStatus::kNoSuchInterface:
      v.refusal = "no such interface '" + name + "' (`ip link` lists them; is the adapter " +
                  "plugged in?); " + bring_up_vcan_hint(name);
      v.summary = name + ": no such interface";
      return true;
    case LinkReplyStatus::kKernelError:
      v.refusal = fmt::format("cannot ask the kernel about interface '{}' (rtnetlink: {})", name,
                              std::strerror(reply.error));
      v.summary = name + ": not readable";
      return true;
    case LinkReplyStatus::kMalformed:
      v.refusal = "the kernel's description of interface '" + name +
                  "' could not be read (a malformed rtnetlink reply)";
      v.summary = name + ": not readable";
      return true;
    case LinkReplyStatus::kLink:
      break;
  }
  if (info.malformed_attributes > 0) {
    v.refusal = fmt::format(
        "the kernel's description of interface '{}' is cut or malformed ({} attributes "
        "skipped): its set-up cannot be checked",
        name, info.malformed_attributes);
    v.summary = name + ": not readable";
    return true;
  }
  if (!info.is_can()) {
    v.refusal = fmt::format(
        "'{}' is not a CAN interface (link type {}, {}): give --can a SocketCAN interface "
        "(`ip -details link show` gives each one's kind: can or vcan)",
        name, info.link_type, describe_kind(info));
    v.summary = name + ": not a CAN interface";
    return true;
  }
  return false;
}

// A virtual CAN interface has no bit timing to check: it only has to be up.
CanLinkVerdict virtual_link_verdict(const CanLinkInfo& info, const std::string& name) {
  CanLinkVerdict v;
  v.summary = fmt::format("{}: virtual CAN ({}), {}: no bit timing (accepted, no bitrate to check)",
                          name, info.kind, info.up ? "up" : "down");
  if (!info.up) {
    v.refusal = fmt::format(
        "virtual CAN interface '{0}' is down; bring it up with: sudo ip "
        "link set up {0}",
        name);
  }
  return v;
}

std::string physical_link_summary(const CanLinkInfo& info, const std::string& name) {
  std::string timing = "bitrate unknown";
  if (info.bitrate) {
    timing = fmt::format("{} bit/s", *info.bitrate);
    if (info.sample_point)
      timing += fmt::format(", sample point {:.1f} %", *info.sample_point / 10.0);
  }
  return fmt::format("{}: CAN ({}), {}, {}, restart-ms {}, txqueuelen {}", name,
                     info.kind.empty() ? "no kind" : info.kind, info.up ? "up" : "down", timing,
                     info.restart_ms ? fmt::format("{}", *info.restart_ms) : "?",
                     info.txqueuelen ? fmt::format("{}", *info.txqueuelen) : "?");
}

// What a real CAN interface's state refuses: down, no bit timing, another bitrate, bus-off
// now (an adapter that gives the kernel no bit timing is only warned of). True when it refuses.
bool refuse_physical(const CanLinkInfo& info, const std::string& name,
                     const CanLinkRequirements& needs, const std::string& setup,
                     CanLinkVerdict& v) {
  if (!info.up) {
    v.refusal = fmt::format("CAN interface '{}' is down; bring it up with: {}", name, setup);
    return true;
  }
  if (info.kind == "can" && (!info.bitrate || *info.bitrate == 0)) {
    v.refusal = fmt::format(
        "CAN interface '{}' has no bit timing (the kernel gives no IFLA_CAN_BITTIMING); set it "
        "with: {}",
        name, setup);
    return true;
  }
  if (info.bitrate && *info.bitrate != needs.bitrate) {
    v.refusal = fmt::format(
        "CAN interface '{}' runs at {} bit/s but can.bitrate is {} (allowed {}..{}): set the "
        "interface with: {} (or set can.bitrate to the bus's bitrate)",
        name, *info.bitrate, needs.bitrate, needs.bitrate_min, needs.bitrate_max, setup);
    return true;
  }
  if (!info.bitrate) {
    v.warnings.push_back(fmt::format(
        "CAN interface '{}' ({}) gives no bit timing to the kernel: its bitrate is not checked; "
        "make sure the adapter runs at can.bitrate = {} bit/s",
        name, describe_kind(info), needs.bitrate));
  }
  if (info.can_state && *info.can_state == CAN_STATE_BUS_OFF) {
    v.refusal = fmt::format(
        "CAN interface '{}' is bus-off now (check the wiring, termination and every node's "
        "bitrate); restart it with: sudo ip link set {} type can restart, or with automatic "
        "restarts: {}",
        name, name, setup);
    return true;
  }
  return false;
}

// What in an accepted interface may stop the session later: no automatic restart after a
// bus-off, a tx queue shorter than one step's burst.
void add_link_advice(const CanLinkInfo& info, const std::string& name,
                     const CanLinkRequirements& needs, const std::string& setup,
                     CanLinkVerdict& v) {
  if (info.restart_ms && *info.restart_ms == 0) {
    v.warnings.push_back(fmt::format(
        "CAN interface '{}' has restart-ms 0 (the kernel's default): after a bus-off the "
        "controller stays off until restarted by hand; to have it restart by itself: {}",
        name, setup));
    v.bus_off_advice = {
        fmt::format("restart-ms is 0 on {0}: it stays bus-off until restarted: sudo ip link set "
                    "{0} type can restart",
                    name),
        fmt::format("to have {} restart by itself after a bus-off: {}", name, setup)};
  } else if (info.restart_ms) {
    v.bus_off_advice = {fmt::format(
        "{} restarts by itself after restart-ms {}; if it keeps going bus-off, check the "
        "wiring, termination and every node's bitrate",
        name, *info.restart_ms)};
  }
  if (needs.tx_burst_frames > 0 && info.txqueuelen && *info.txqueuelen < needs.tx_burst_frames) {
    v.warnings.push_back(fmt::format(
        "CAN interface '{}' has txqueuelen {}, below the {} frames the bench may queue in one "
        "control step ({}): the rest wait within can.tx_retry_budget_s or are dropped and "
        "counted; raise it with: sudo ip link set {} txqueuelen {}",
        name, *info.txqueuelen, needs.tx_burst_frames, needs.tx_burst_detail, name,
        needs.tx_burst_frames));
  }
}

}  // namespace

CanLinkVerdict check_can_link(const LinkReply& reply, const std::string& name,
                              const CanLinkRequirements& needs) {
  CanLinkVerdict v;
  if (refuse_reply(reply, name, v)) return v;
  const CanLinkInfo& info = reply.info;
  if (info.is_virtual()) return virtual_link_verdict(info, name);
  const std::string setup = can_link_setup_command(name, needs.bitrate);
  v.summary = physical_link_summary(info, name);
  if (refuse_physical(info, name, needs, setup, v)) return v;
  add_link_advice(info, name, needs, setup, v);
  return v;
}

}  // namespace axisbench::transport
