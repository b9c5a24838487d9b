#pragma once
// Builds the controller named on the command line from one parameter set.

#include <memory>
#include <string_view>

#include "axisbench/control/adrc_emc_controller.hpp"
#include "axisbench/control/cascade_pid_controller.hpp"
#include "axisbench/control/linear_adrc_controller.hpp"

namespace axisbench::control {

struct ControllerParams {
  AdrcEmcParams adrc_emc;
  CascadePidParams pid;
  LinearAdrcParams ladrc;
};

/// `kind` is "adrc-emc", "pid" or "ladrc". Throws std::invalid_argument for another name (the
/// message lists the accepted ones) or for bad parameters of the chosen controller.
std::unique_ptr<AxisController> make_controller(std::string_view kind,
                                                const ControllerParams& params);

}  // namespace axisbench::control
