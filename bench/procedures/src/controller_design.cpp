#include <nlohmann/json.hpp>

#include "axisbench/control/adrc_emc_controller.hpp"
#include "axisbench/control/cascade_pid_controller.hpp"
#include "axisbench/control/gain_design.hpp"
#include "axisbench/control/linear_adrc_controller.hpp"
#include "axisbench/procedures/simulation.hpp"

namespace axisbench::bench {
namespace {

nlohmann::json eigen_json(const Eigen::MatrixXd& matrix) {
  nlohmann::json list = nlohmann::json::array();
  for (const auto& value : control::eigenvalues(matrix)) {
    list.push_back({{"re", value.real()}, {"im", value.imag()}, {"abs", std::abs(value)}});
  }
  return list;
}

nlohmann::json tracking_json(const control::TrackingGains& g, double beta,
                             const std::array<double, 3>& gammas) {
  return {{"gamma", gammas},
          {"k", {g.k1, g.k2, g.k3}},
          {"eigenvalues", eigen_json(control::tracking_loop_matrix(beta, g))}};
}

// The design figures of each controller, added to `j`.
void add_design(nlohmann::json& j, const control::AdrcEmcController& adrc) {
  const double beta = adrc.model().beta();
  const auto& p = adrc.params();
  const auto& l = adrc.predictor_gains();
  j["beta"] = beta;
  const control::DiscreteAxisModel model = p.internal_model == control::InternalModel::kExact
                                               ? control::exact_axis_model(beta)
                                               : control::paper_axis_model(beta);
  j["predictor"] = {{"design", std::string(control::to_string(p.predictor_design))},
                    {"gamma", p.predictor_gammas},
                    {"l", {l.l0, l.l1, l.l2, l.l3}},
                    {"internal_model", std::string(control::to_string(p.internal_model))},
                    {"eigenvalues", eigen_json(control::predictor_loop_matrix(model, beta, l))}};
  if (p.predictor_design == control::PredictorDesign::kKalman) {
    j["predictor"]["noise"] = {{"measurement", p.predictor_noise.measurement},
                               {"step", p.predictor_noise.step},
                               {"ramp", p.predictor_noise.ramp}};
    j["predictor"].erase("gamma");  // not read by a Kalman design
  }
  j["feedback"] = tracking_json(adrc.feedback_gains(), beta, p.feedback_gammas);
  j["guidance"] = tracking_json(adrc.guidance_gains(), beta, p.guidance_gammas);
  j["known_torque"] = p.use_known_torque ? "pendulum" : "none";
}

void add_design(nlohmann::json& j, const control::CascadePidController& pid) {
  const auto& p = pid.params();
  j["gains"] = {{"angle_p", p.angle_p},
                {"rate_p", p.rate_p},
                {"rate_i", p.rate_i},
                {"rate_d", p.rate_d},
                {"integrator_limit_nm", p.integrator_limit_nm},
                {"d_cutoff_hz", p.d_cutoff_hz}};
}

void add_design(nlohmann::json& j, const control::LinearAdrcController& ladrc) {
  const auto& p = ladrc.params();
  const auto& l = ladrc.observer_gain();
  j["gains"] = {{"controller_bandwidth", p.controller_bandwidth},
                {"observer_bandwidth", p.observer_bandwidth},
                {"observer_l", {l(0), l(1), l(2)}}};
  j["observer_eigenvalues"] = eigen_json(ladrc.observer_error_matrix());
}

}  // namespace

nlohmann::json controller_design_json(const control::AxisController& controller) {
  nlohmann::json j;
  j["name"] = std::string(controller.name());
  std::visit([&j](const auto* c) { add_design(j, *c); }, controller.self());
  return j;
}

}  // namespace axisbench::bench
