#include "axisbench/control/controller_factory.hpp"

#include <stdexcept>
#include <string>

namespace axisbench::control {

std::unique_ptr<AxisController> make_controller(std::string_view kind,
                                                const ControllerParams& params) {
  if (kind == "adrc-emc") return std::make_unique<AdrcEmcController>(params.adrc_emc);
  if (kind == "pid") return std::make_unique<CascadePidController>(params.pid);
  if (kind == "ladrc") return std::make_unique<LinearAdrcController>(params.ladrc);
  throw std::invalid_argument("controller '" + std::string(kind) +
                              "' is unknown; accepted: adrc-emc, pid, ladrc");
}

}  // namespace axisbench::control
