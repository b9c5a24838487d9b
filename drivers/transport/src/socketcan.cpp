#include "axisbench/transport/socketcan.hpp"

#include <linux/can.h>
#include <linux/can/error.h>
#include <linux/can/raw.h>
#include <net/if.h>
#include <poll.h>
#include <sys/socket.h>
#include <time.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <stdexcept>
#include <thread>

#include <boost/asio/generic/raw_protocol.hpp>
#include <boost/asio/io_context.hpp>

#include "axisbench/transport/clock.hpp"

namespace axisbench::transport {
namespace {

std::string no_can_support_hint(const std::string& iface) {
  return "bring one up with:\n  sudo modprobe vcan\n  sudo ip link add dev " + iface +
         " type vcan\n  sudo ip link set up " + iface +
         "\n(or, for a real adapter: " + can_link_setup_command(iface, 1'000'000) +
         "), or run without --can to use the built-in emulator";
}

}  // namespace

struct SocketCanTransport::Impl {
  boost::asio::io_context io;
  boost::asio::generic::raw_protocol::socket socket{io};
};

std::int64_t SocketCanTransport::monotonic_to_wall_offset_us() {
  return static_cast<std::int64_t>(wall_us()) - static_cast<std::int64_t>(monotonic_us());
}

SocketCanTransport::SocketCanTransport(const SocketCanParams& params)
    : impl_(std::make_unique<Impl>()), params_(params) {
  // rtnetlink needs no CAN support in the kernel: a wrong name or a down interface is said as
  // such even where the CAN socket below cannot open.
  link_check_ = check_can_link(query_link(params.interface), params.interface, params.link);
  if (link_check_.refusal) throw CanInterfaceError(*link_check_.refusal);
  using boost::asio::generic::raw_protocol;
  boost::system::error_code ec;
  impl_->socket.open(raw_protocol(PF_CAN, CAN_RAW), ec);
  if (ec) {
    throw std::runtime_error(
        "cannot open a CAN socket (" + ec.message() +
        "): this kernel has no SocketCAN support (try: sudo modprobe can-raw); " +
        no_can_support_hint(params.interface));
  }
  const unsigned index = if_nametoindex(params.interface.c_str());
  if (index == 0) {  // removed since the check above
    throw CanInterfaceError("no such interface '" + params.interface + "'");
  }
  const int fd = impl_->socket.native_handle();
  const int on = 1;
  setsockopt(fd, SOL_SOCKET, SO_TIMESTAMP, &on, sizeof on);
  setsockopt(fd, SOL_SOCKET, SO_RCVBUF, &params.receive_buffer_bytes,
             sizeof params.receive_buffer_bytes);
  // Counts of frames the kernel dropped for this socket arrive as ancillary data.
  setsockopt(fd, SOL_SOCKET, SO_RXQ_OVFL, &on, sizeof on);
  if (params.receive_error_frames) {
    const can_err_mask_t mask = CAN_ERR_MASK;
    setsockopt(fd, SOL_CAN_RAW, CAN_RAW_ERR_FILTER, &mask, sizeof mask);
  }
  set_filters(params.filters);
  sockaddr_can addr{};
  addr.can_family = AF_CAN;
  addr.can_ifindex = static_cast<int>(index);
  impl_->socket.bind(raw_protocol::endpoint(&addr, sizeof addr), ec);
  if (ec) {
    throw std::runtime_error("cannot bind to CAN interface '" + params.interface +
                             "': " + ec.message());
  }
  impl_->socket.non_blocking(true, ec);
}

SocketCanTransport::~SocketCanTransport() = default;

void SocketCanTransport::set_filters(std::span<const SocketCanParams::Filter> filters) {
  const int fd = impl_->socket.native_handle();
  if (filters.empty()) {
    can_filter all{0, 0};
    setsockopt(fd, SOL_CAN_RAW, CAN_RAW_FILTER, &all, sizeof all);
    return;
  }
  std::vector<can_filter> raw;
  for (const auto& f : filters) {
    raw.push_back({f.id | CAN_EFF_FLAG, (f.mask & CAN_EFF_MASK) | CAN_EFF_FLAG | CAN_RTR_FLAG});
  }
  setsockopt(fd, SOL_CAN_RAW, CAN_RAW_FILTER, raw.data(),
             static_cast<socklen_t>(raw.size() * sizeof(can_filter)));
}

TxStatus SocketCanTransport::send(const can::CanFrame& frame) {
  if (state_ == BusState::kBusOff) {
    ++counters_.tx_bus_off;
    return TxStatus::kBusOff;
  }
  can_frame raw{};
  raw.can_id =
      frame.extended ? ((frame.id & CAN_EFF_MASK) | CAN_EFF_FLAG) : (frame.id & CAN_SFF_MASK);
  raw.can_dlc = std::min<std::uint8_t>(frame.dlc, 8);
  std::memcpy(raw.data, frame.data.data(), raw.can_dlc);
  const int fd = impl_->socket.native_handle();
  const std::uint64_t deadline =
      monotonic_us() + static_cast<std::uint64_t>(params_.tx_retry_budget.count());
  for (;;) {
    const ssize_t n = ::write(fd, &raw, sizeof raw);
    if (n == static_cast<ssize_t>(sizeof raw)) {
      ++counters_.tx_frames;
      return TxStatus::kOk;
    }
    const int err = n < 0 ? errno : EIO;
    if (err == ENOBUFS || err == EAGAIN) {
      // The qdisc or the driver queue is full: wait a little, within the budget.
      if (monotonic_us() >= deadline) {
        ++counters_.tx_queue_full;
        return TxStatus::kQueueFull;
      }
      ++counters_.tx_retries;
      pollfd p{fd, POLLOUT, 0};
      ::poll(&p, 1, 0);
      std::this_thread::sleep_for(std::chrono::microseconds(50));
      continue;
    }
    if (err == ENETDOWN) {
      ++counters_.tx_bus_off;
      return TxStatus::kBusOff;
    }
    if (err == EINTR) continue;
    ++counters_.tx_errors;
    return TxStatus::kError;
  }
}

void SocketCanTransport::handle_error_frame(const std::uint8_t* data, std::uint32_t can_id) {
  ++counters_.error_frames;
  if (can_id & CAN_ERR_BUSOFF) {
    if (state_ != BusState::kBusOff) ++counters_.bus_off_events;
    state_ = BusState::kBusOff;
  }
  if (can_id & CAN_ERR_RESTARTED) {
    ++counters_.restarts;
    state_ = BusState::kActive;
  }
  if (can_id & CAN_ERR_CRTL) {
    const std::uint8_t ctrl = data[1];
    if (ctrl & (CAN_ERR_CRTL_RX_PASSIVE | CAN_ERR_CRTL_TX_PASSIVE)) {
      ++counters_.error_passive_events;
      if (state_ != BusState::kBusOff) state_ = BusState::kPassive;
    } else if (ctrl & (CAN_ERR_CRTL_RX_WARNING | CAN_ERR_CRTL_TX_WARNING)) {
      ++counters_.error_warning_events;
      if (state_ == BusState::kActive) state_ = BusState::kWarning;
    }
#ifdef CAN_ERR_CRTL_ACTIVE
    if (ctrl & CAN_ERR_CRTL_ACTIVE) state_ = BusState::kActive;
#endif
    if (ctrl & (CAN_ERR_CRTL_RX_OVERFLOW | CAN_ERR_CRTL_TX_OVERFLOW)) ++counters_.rx_dropped;
  }
}

std::size_t SocketCanTransport::receive(std::span<can::CanFrame> out) {
  const int fd = impl_->socket.native_handle();
  std::size_t count = 0;
  const std::int64_t offset = monotonic_to_wall_offset_us();
  while (count < out.size()) {
    can_frame raw{};
    alignas(cmsghdr) char control[CMSG_SPACE(sizeof(timeval)) + CMSG_SPACE(sizeof(std::uint32_t))];
    iovec iov{&raw, sizeof raw};
    msghdr msg{};
    msg.msg_iov = &iov;
    msg.msg_iovlen = 1;
    msg.msg_control = control;
    msg.msg_controllen = sizeof control;
    const ssize_t n = ::recvmsg(fd, &msg, MSG_DONTWAIT);
    if (n < 0) {
      if (errno == EINTR) continue;
      if (errno != EAGAIN && errno != EWOULDBLOCK) ++counters_.rx_errors;
      break;
    }
    if (n != static_cast<ssize_t>(sizeof raw)) {
      ++counters_.rx_errors;
      continue;
    }
    std::uint64_t stamp = monotonic_us();
    for (cmsghdr* c = CMSG_FIRSTHDR(&msg); c != nullptr; c = CMSG_NXTHDR(&msg, c)) {
      if (c->cmsg_level == SOL_SOCKET && c->cmsg_type == SO_TIMESTAMP) {
        timeval tv{};
        std::memcpy(&tv, CMSG_DATA(c), sizeof tv);
        const auto wall = static_cast<std::int64_t>(tv.tv_sec) * 1'000'000 + tv.tv_usec;
        stamp = static_cast<std::uint64_t>(wall - offset);
      } else if (c->cmsg_level == SOL_SOCKET && c->cmsg_type == SO_RXQ_OVFL) {
        std::uint32_t dropped = 0;
        std::memcpy(&dropped, CMSG_DATA(c), sizeof dropped);
        // The kernel reports a running total for the socket.
        if (dropped > kernel_drops_) counters_.rx_dropped += dropped - kernel_drops_;
        kernel_drops_ = dropped;
      }
    }
    if (raw.can_id & CAN_ERR_FLAG) {
      handle_error_frame(raw.data, raw.can_id);
      continue;
    }
    if (raw.can_id & CAN_RTR_FLAG) {
      ++counters_.rx_errors;
      continue;
    }
    can::CanFrame& f = out[count++];
    f.extended = (raw.can_id & CAN_EFF_FLAG) != 0;
    f.id = raw.can_id & (f.extended ? CAN_EFF_MASK : CAN_SFF_MASK);
    f.dlc = std::min<std::uint8_t>(raw.can_dlc, 8);
    f.data = {};
    std::memcpy(f.data.data(), raw.data, f.dlc);
    f.timestamp_us = stamp;
    ++counters_.rx_frames;
  }
  return count;
}

bool SocketCanTransport::wait_readable(std::chrono::microseconds timeout) {
  pollfd p{impl_->socket.native_handle(), POLLIN, 0};
  const int ms = static_cast<int>((timeout.count() + 999) / 1000);
  return ::poll(&p, 1, ms) > 0 && (p.revents & POLLIN);
}

}  // namespace axisbench::transport
