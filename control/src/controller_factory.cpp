#include "axisbench/control/controller_factory.hpp"

namespace axisbench::control {
namespace {

std::unique_ptr<AxisController> build(const AdrcEmcParams& params) {
  return std::make_unique<AdrcEmcController>(params);
}
std::unique_ptr<AxisController> build(const CascadePidParams& params) {
  return std::make_unique<CascadePidController>(params);
}
std::unique_ptr<AxisController> build(const LinearAdrcParams& params) {
  return std::make_unique<LinearAdrcController>(params);
}

}  // namespace

ControllerSpec controller_spec(ControllerKind kind, const ControllerParams& params) {
  switch (kind) {
    case ControllerKind::kCascadePid:
      return params.pid;
    case ControllerKind::kLinearAdrc:
      return params.ladrc;
    case ControllerKind::kAdrcEmc:
      break;
  }
  return params.adrc_emc;
}

std::unique_ptr<AxisController> make_controller(const ControllerSpec& spec) {
  return std::visit([](const auto& params) { return build(params); }, spec);
}

std::unique_ptr<AxisController> make_controller(ControllerKind kind,
                                                const ControllerParams& params) {
  return make_controller(controller_spec(kind, params));
}

}  // namespace axisbench::control
