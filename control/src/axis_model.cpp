#include "axisbench/control/axis_model.hpp"

#include <stdexcept>
#include <string>

namespace axisbench::control {
namespace {
void require_range(const char* name, double value, double lo, double hi) {
  if (!(value >= lo && value <= hi)) {
    throw std::invalid_argument(std::string(name) + " = " + std::to_string(value) +
                                " is out of range [" + std::to_string(lo) + ", " +
                                std::to_string(hi) + "]");
  }
}
}  // namespace

AxisModel::AxisModel(const AxisModelParams& params) : params_(params) {
  require_range("step_s", params.step_s, 0.001, 0.1);
  require_range("actuator_pole", params.actuator_pole, 0.1, 1000.0);
  require_range("inertia", params.inertia, 1e-4, 100.0);
  require_range("torque_limit_nm", params.torque_limit_nm, 1e-3, 100.0);
  beta_ = params.actuator_pole * params.step_s;
  if (!(beta_ > 0.0 && beta_ < 1.0)) {
    throw std::invalid_argument("beta = actuator_pole * step_s = " + std::to_string(beta_) +
                                " must lie in (0, 1): the actuator pole is too fast for the step");
  }
  torque_scale_ = params.step_s * params.step_s / params.inertia;
}

}  // namespace axisbench::control
