#include "axisbench/control/controller_kind.hpp"

#include <stdexcept>

namespace axisbench::control {

std::string_view to_string(ControllerKind kind) {
  switch (kind) {
    case ControllerKind::kAdrcEmc:
      return "adrc-emc";
    case ControllerKind::kCascadePid:
      return "pid";
    case ControllerKind::kLinearAdrc:
      return "ladrc";
  }
  return "?";
}

ControllerKind parse_controller_kind(std::string_view name) {
  std::string accepted;
  for (const ControllerKind kind : kControllerKinds) {
    if (name == to_string(kind)) return kind;
    accepted += (accepted.empty() ? "" : ", ") + std::string(to_string(kind));
  }
  throw std::invalid_argument("controller '" + std::string(name) +
                              "' is unknown; accepted: " + accepted);
}

std::vector<std::string> controller_names() {
  std::vector<std::string> names;
  for (const ControllerKind kind : kControllerKinds) names.emplace_back(to_string(kind));
  return names;
}

}  // namespace axisbench::control
