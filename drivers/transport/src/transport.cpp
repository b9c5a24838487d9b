#include "axisbench/transport/transport.hpp"

namespace axisbench::transport {

std::string_view to_string(TxStatus status) {
  switch (status) {
    case TxStatus::kOk:
      return "ok";
    case TxStatus::kQueueFull:
      return "tx queue full";
    case TxStatus::kBusOff:
      return "bus-off or interface down";
    case TxStatus::kError:
      return "write error";
  }
  return "?";
}

std::string_view to_string(BusState state) {
  switch (state) {
    case BusState::kActive:
      return "error-active";
    case BusState::kWarning:
      return "error-warning";
    case BusState::kPassive:
      return "error-passive";
    case BusState::kBusOff:
      return "bus-off";
  }
  return "?";
}

}  // namespace axisbench::transport
