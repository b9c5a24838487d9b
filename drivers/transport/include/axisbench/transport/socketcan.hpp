#pragma once
// SocketCAN (can0, vcan0, ...) through Boost.Asio: a raw CAN socket, non-blocking, with kernel
// receive timestamps, receive filters, error frames subscribed and turned into counters and a
// bus state, and a full tx queue (ENOBUFS/EAGAIN) retried within a bounded budget, then dropped
// and counted. Before the socket is opened, the interface is checked through rtnetlink
// (can_link.hpp): it exists, is up, is CAN, and runs at the bitrate asked for.

#include <memory>
#include <span>
#include <vector>

#include "axisbench/transport/can_link.hpp"
#include "axisbench/transport/transport.hpp"

namespace axisbench::transport {

struct SocketCanParams {
  std::string interface = "vcan0";
  /// Time send() may spend retrying a full tx queue before it drops the frame.
  std::chrono::microseconds tx_retry_budget{500};
  /// Receive filters (id, mask) as in struct can_filter; empty: everything.
  struct Filter {
    std::uint32_t id = 0;
    std::uint32_t mask = 0;
  };
  std::vector<Filter> filters;
  bool receive_error_frames = true;
  int receive_buffer_bytes = 1 << 20;
  /// What the interface must be (check_can_link): bitrate, tx queue for the sender's burst.
  CanLinkRequirements link;
};

class SocketCanTransport final : public Transport {
 public:
  /// Checks the interface (query_link + check_can_link against params.link), then opens and
  /// binds it. Throws CanInterfaceError with the command that fixes it when the interface does
  /// not exist, is down, is not CAN, or runs at another bitrate; std::runtime_error with what to
  /// do when the kernel has no CAN support or the bind fails.
  explicit SocketCanTransport(const SocketCanParams& params);
  ~SocketCanTransport() override;

  TxStatus send(const can::CanFrame& frame) override;
  std::size_t receive(std::span<can::CanFrame> out) override;
  bool wait_readable(std::chrono::microseconds timeout) override;
  const TransportCounters& counters() const override { return counters_; }
  BusState bus_state() const override { return state_; }
  const std::string& name() const override { return params_.interface; }

  /// What the interface check found when the transport opened: its summary line, the warnings
  /// (restart-ms 0, a short tx queue) and what to say in a bus-off.
  const CanLinkVerdict& link_check() const { return link_check_; }

  /// Replaces the receive filters (CAN_RAW_FILTER).
  void set_filters(std::span<const SocketCanParams::Filter> filters);

  /// Offset to add to a monotonic timestamp to get wall-clock microseconds (for candump logs).
  static std::int64_t monotonic_to_wall_offset_us();

 private:
  void handle_error_frame(const std::uint8_t* data, std::uint32_t can_id);

  struct Impl;
  std::unique_ptr<Impl> impl_;
  SocketCanParams params_;
  CanLinkVerdict link_check_;
  TransportCounters counters_;
  BusState state_ = BusState::kActive;
  std::uint32_t kernel_drops_ = 0;
};

}  // namespace axisbench::transport
