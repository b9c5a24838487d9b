#pragma once
// Which controller runs the axis. The names are the text form everywhere outside the code: the
// config key control.controller, --controller on the command line, the JSON and CSV output.

#include <array>
#include <string>
#include <string_view>
#include <vector>

namespace axisbench::control {

enum class ControllerKind {
  kAdrcEmc,     ///< "adrc-emc": the paper's controller (AdrcEmcController)
  kCascadePid,  ///< "pid": the cascade PID baseline (CascadePidController)
  kLinearAdrc,  ///< "ladrc": the linear ADRC baseline (LinearAdrcController)
};

/// Every kind, in declaration order (the order the names are listed in).
inline constexpr std::array kControllerKinds{ControllerKind::kAdrcEmc, ControllerKind::kCascadePid,
                                             ControllerKind::kLinearAdrc};

/// The name of `kind`: "adrc-emc", "pid" or "ladrc".
std::string_view to_string(ControllerKind kind);

/// The kind named `name`. Throws std::invalid_argument for another text; the message lists the
/// accepted names.
ControllerKind parse_controller_kind(std::string_view name);

/// The accepted names in kControllerKinds order.
std::vector<std::string> controller_names();

}  // namespace axisbench::control
