#include "axisbench/record/session_row.hpp"

namespace axisbench::bench {

std::string_view state_name(SessionState state) {
  switch (state) {
    case SessionState::kIdle:
      return "idle";
    case SessionState::kChecks:
      return "checks";
    case SessionState::kCalibrating:
      return "calibrating";
    case SessionState::kSpoolUp:
      return "spool_up";
    case SessionState::kClosedLoop:
      return "closed_loop";
    case SessionState::kSpoolDown:
      return "spool_down";
    case SessionState::kDisarmed:
      return "disarmed";
    case SessionState::kAborted:
      return "aborted";
  }
  return "unknown";
}

}  // namespace axisbench::bench
