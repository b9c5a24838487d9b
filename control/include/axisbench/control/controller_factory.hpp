#pragma once
// Builds a controller from its parameter set; the parameter set's type says which controller.

#include <memory>
#include <type_traits>
#include <variant>

#include "axisbench/control/adrc_emc_controller.hpp"
#include "axisbench/control/cascade_pid_controller.hpp"
#include "axisbench/control/controller_kind.hpp"
#include "axisbench/control/linear_adrc_controller.hpp"

namespace axisbench::control {

/// One controller's parameters, the alternatives in ControllerKind order.
using ControllerSpec = std::variant<AdrcEmcParams, CascadePidParams, LinearAdrcParams>;

static_assert(
    std::is_same_v<std::variant_alternative_t<static_cast<std::size_t>(ControllerKind::kCascadePid),
                                              ControllerSpec>,
                   CascadePidParams> &&
    std::is_same_v<std::variant_alternative_t<static_cast<std::size_t>(ControllerKind::kLinearAdrc),
                                              ControllerSpec>,
                   LinearAdrcParams>);

inline ControllerKind kind_of(const ControllerSpec& spec) {
  return static_cast<ControllerKind>(spec.index());
}

/// The parameters of every controller (a config holds all three sets).
struct ControllerParams {
  AdrcEmcParams adrc_emc;
  CascadePidParams pid;
  LinearAdrcParams ladrc;
};

/// The parameters in `params` of the controller `kind`.
ControllerSpec controller_spec(ControllerKind kind, const ControllerParams& params);

/// Throws std::invalid_argument for bad parameters (as the controller's constructor does).
std::unique_ptr<AxisController> make_controller(const ControllerSpec& spec);

/// make_controller(controller_spec(kind, params)).
std::unique_ptr<AxisController> make_controller(ControllerKind kind,
                                                const ControllerParams& params);

}  // namespace axisbench::control
