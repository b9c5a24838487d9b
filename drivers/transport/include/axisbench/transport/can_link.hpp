#pragma once
// What the kernel says about a SocketCAN interface before the bench uses it: does
// it exist, is it up, is it CAN at all (ARPHRD_CAN; IFLA_INFO_KIND "can", "vcan", ...), and, for
// a real controller, its bit timing, restart-ms and tx queue length, from rtnetlink.
//
// Three parts, as libcanard keeps its core apart from the platform:
//  - parse_link_reply(): pure, bytes of an RTM_GETLINK reply in, a CanLinkInfo out. It never
//    reads past the end of what it is given; an attribute whose length does not fit, or is too
//    short for its type, is skipped and counted (CanLinkInfo::malformed_attributes).
//  - query_link(): the thin platform part, one NETLINK_ROUTE request and its reply.
//  - check_can_link(): pure, a reply and what the bench needs in, a verdict out (a refusal, or
//    warnings) whose messages give the `ip` command that fixes the interface.
// Needs no CAN support in the kernel: rtnetlink describes every interface.

#include <cstdint>
#include <optional>
#include <span>
#include <stdexcept>
#include <string>
#include <vector>

namespace axisbench::transport {

/// One interface as RTM_NEWLINK describes it. Fields the reply did not carry stay unset.
struct CanLinkInfo {
  std::string name;             ///< IFLA_IFNAME
  int index = 0;                ///< ifinfomsg.ifi_index
  std::uint16_t link_type = 0;  ///< ifinfomsg.ifi_type: ARPHRD_CAN (280) for any CAN device
  bool up = false;              ///< IFF_UP: administratively up (`ip link set ... up`)
  bool running = false;         ///< IFF_RUNNING: the driver has a carrier
  std::string kind;             ///< IFLA_LINKINFO/IFLA_INFO_KIND: "can", "vcan", "vxcan", ""
  std::optional<std::uint32_t> bitrate;       ///< IFLA_CAN_BITTIMING.bitrate, bit/s
  std::optional<std::uint32_t> sample_point;  ///< IFLA_CAN_BITTIMING, tenths of a percent
  std::optional<std::uint32_t> restart_ms;    ///< IFLA_CAN_RESTART_MS (0: never restarts)
  std::optional<std::uint32_t> can_state;     ///< IFLA_CAN_STATE (enum can_state)
  std::optional<std::uint32_t> txqueuelen;    ///< IFLA_TXQLEN, frames
  std::uint32_t malformed_attributes = 0;     ///< attributes skipped: bad length, too short

  /// A CAN device of any driver (ARPHRD_CAN).
  bool is_can() const;
  /// vcan or vxcan: no controller, no bit timing, no bus-off of its own.
  bool is_virtual() const { return kind == "vcan" || kind == "vxcan"; }
};

enum class LinkReplyStatus : std::uint8_t {
  kLink,             ///< an RTM_NEWLINK: `info` describes the interface
  kNoSuchInterface,  ///< the kernel answered ENODEV
  kKernelError,      ///< another NLMSG_ERROR (`error` holds the errno) or the socket failed
  kMalformed,        ///< too short for a netlink header, or neither a link nor an error
};

struct LinkReply {
  LinkReplyStatus status = LinkReplyStatus::kMalformed;
  int error = 0;  ///< errno, positive, for kKernelError (and ENODEV for kNoSuchInterface)
  CanLinkInfo info;
};

/// Parses the first message of an RTM_GETLINK reply (struct nlmsghdr, then either struct
/// ifinfomsg and its rtattrs, or struct nlmsgerr). Pure, O(bytes.size()), no read outside
/// `bytes`; nlmsg_len beyond bytes.size() is clipped to it and counts as one malformed
/// attribute (the message was cut), as does each attribute that does not fit.
LinkReply parse_link_reply(std::span<const std::uint8_t> bytes);

/// Asks the kernel about interface `name` (RTM_GETLINK by IFLA_IFNAME on a NETLINK_ROUTE
/// socket) and parses the reply. Blocks for one request/response round trip (a few tens of
/// microseconds; bounded by a 1 s receive timeout). Never throws.
LinkReply query_link(const std::string& name);

/// What the bench needs of the interface.
struct CanLinkRequirements {
  std::uint32_t bitrate = 1'000'000;  ///< bit/s the bus must run at (config can.bitrate)
  /// The range can.bitrate allows, quoted in the refusal.
  std::uint32_t bitrate_min = 10'000;
  std::uint32_t bitrate_max = 1'000'000;
  /// Frames the sender may queue in its busiest control step; 0: txqueuelen not checked.
  std::uint32_t tx_burst_frames = 0;
  /// What those frames are ("RawCommand 1, NodeStatus 1, ..."), quoted in the warning.
  std::string tx_burst_detail;
};

struct CanLinkVerdict {
  /// Why the interface cannot be used as it is, with the command that fixes it; unset: usable.
  std::optional<std::string> refusal;
  /// Usable, but: restart-ms 0, txqueuelen below the burst, bitrate not readable.
  std::vector<std::string> warnings;
  /// One line for the log: "can0: CAN (can), up, 1000000 bit/s, sample point 87.5 %, ...".
  std::string summary;
  /// What to tell the operator when the controller goes bus-off, one log line each (under 150
  /// characters): how it comes back and the command that restarts it. Empty for vcan.
  std::vector<std::string> bus_off_advice;
};

/// Judges `reply` about interface `name` against `needs`. Pure. Refuses: no such interface, a
/// kernel error, a malformed reply or any malformed attribute, not ARPHRD_CAN, down, a real
/// controller ("can") without bit timing or at another bitrate than needs.bitrate, a controller
/// bus-off now. Accepts vcan and vxcan as virtual (no bit timing). Warns: restart-ms 0, txqueuelen
/// below needs.tx_burst_frames, a CAN device of another kind whose bitrate the kernel does not
/// give.
CanLinkVerdict check_can_link(const LinkReply& reply, const std::string& name,
                              const CanLinkRequirements& needs);

/// The command that (re)configures real interface `name` at `bitrate`, restarting by itself
/// 100 ms after a bus-off: "sudo ip link set can0 down; sudo ip link set can0 up type can
/// bitrate 1000000 restart-ms 100".
std::string can_link_setup_command(const std::string& name, std::uint32_t bitrate);

/// A refused interface (check_can_link's refusal): the command line exits with its pre-arm
/// status, as for any other set-up the session cannot start with.
class CanInterfaceError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

}  // namespace axisbench::transport
