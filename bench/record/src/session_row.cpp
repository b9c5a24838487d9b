#include "axisbench/record/session_row.hpp"

namespace axisbench::bench {

std::string_view state_name(SessionState state) {
  switch (state) {
    case SessionState::idle:
      return "idle";
    case SessionState::checks:
      return "checks";
    case SessionState::calibrating:
      return "calibrating";
    case SessionState::spool_up:
      return "spool_up";
    case SessionState::closed_loop:
      return "closed_loop";
    case SessionState::spool_down:
      return "spool_down";
    case SessionState::disarmed:
      return "disarmed";
    case SessionState::aborted:
      return "aborted";
  }
  return "unknown";
}

}  // namespace axisbench::bench
