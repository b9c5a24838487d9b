#pragma once
// The one small interface every CAN transport implements (libcanard's "platform" seam): send a
// frame without blocking, take the frames that arrived, wait for traffic with a bound, and
// count every failure. The bench, the emulated nodes and the tests all talk through it.

#include <chrono>
#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <string_view>

#include "axisbench/can/frame.hpp"

namespace axisbench::transport {

enum class TxStatus : std::uint8_t {
  kOk,
  kQueueFull,  ///< tx queue stayed full for the whole retry budget: frame dropped, counted
  kBusOff,     ///< controller is bus-off: frame dropped, counted
  kError,      ///< another write error: frame dropped, counted
};

std::string_view to_string(TxStatus status);

/// Error state of the CAN controller (from error frames on SocketCAN).
enum class BusState : std::uint8_t { kActive, kWarning, kPassive, kBusOff };

std::string_view to_string(BusState state);

/// Counters, increasing from construction. Every frame not delivered has a counter.
struct TransportCounters {
  std::uint64_t tx_frames = 0;      ///< frames handed to the bus
  std::uint64_t tx_queue_full = 0;  ///< frames dropped: queue full past the retry budget
  std::uint64_t tx_retries = 0;     ///< writes retried after ENOBUFS/EAGAIN
  std::uint64_t tx_bus_off = 0;     ///< frames dropped while bus-off
  std::uint64_t tx_errors = 0;      ///< frames dropped on other write errors
  std::uint64_t rx_frames = 0;      ///< data frames received
  std::uint64_t rx_dropped = 0;     ///< frames lost before reaching us (queue overflow, kernel)
  std::uint64_t rx_errors = 0;      ///< receive errors (short reads, bad frames)
  std::uint64_t error_frames = 0;   ///< CAN error frames seen
  std::uint64_t bus_off_events = 0;
  std::uint64_t error_passive_events = 0;
  std::uint64_t error_warning_events = 0;
  std::uint64_t restarts = 0;        ///< controller restarted after bus-off
  std::uint64_t injected_drops = 0;  ///< in-process bus: frames dropped by fault injection
};

class Transport {
 public:
  virtual ~Transport() = default;

  /// Sends one frame. Never blocks longer than the transport's bounded retry budget; on failure
  /// the frame is dropped, counted, and the status says why.
  virtual TxStatus send(const can::CanFrame& frame) = 0;

  /// Moves up to out.size() received frames into `out` (receive timestamps in monotonic us);
  /// returns how many. Never blocks.
  virtual std::size_t receive(std::span<can::CanFrame> out) = 0;

  /// Waits until a frame can be received or `timeout` passes. Returns true if one can.
  virtual bool wait_readable(std::chrono::microseconds timeout) = 0;

  virtual const TransportCounters& counters() const = 0;
  virtual BusState bus_state() const = 0;
  /// The interface name as in logs ("vcan0", "inproc").
  virtual const std::string& name() const = 0;
};

}  // namespace axisbench::transport
