#include "axisbench/control/adrc_emc_controller.hpp"

#include <cmath>
#include <stdexcept>
#include <string>

namespace axisbench::control {
namespace {

// The paper's model keeps its closed-form design (and so its gains bit for bit).
PredictorGains predictor_gains_for(const AdrcEmcParams& params, double beta) {
  if (params.internal_model == InternalModel::kExact)
    return design_predictor(exact_axis_model(beta), beta, params.predictor_gammas);
  return design_predictor(beta, params.predictor_gammas);
}

}  // namespace

std::optional<InternalModel> parse_internal_model(std::string_view text) {
  if (text == "paper") return InternalModel::kPaper;
  if (text == "exact") return InternalModel::kExact;
  return std::nullopt;
}

std::string_view to_string(InternalModel model) {
  return model == InternalModel::kExact ? "exact" : "paper";
}

StatePredictor::StatePredictor(double beta, const PredictorGains& gains, InternalModel model)
    : beta_(beta), gains_(gains), exact_(model == InternalModel::kExact) {
  if (exact_) m_ = exact_axis_model(beta);
}

AdrcEmcController::AdrcEmcController(const AdrcEmcParams& params)
    : params_(params),
      model_(params.model),
      predictor_(model_.beta(), predictor_gains_for(params, model_.beta()), params.internal_model),
      guidance_(model_.beta(), design_tracking("guidance", model_.beta(), params.guidance_gammas)),
      feedback_(design_tracking("feedback", model_.beta(), params.feedback_gammas)) {
  const AngleAiding& aiding = params.angle_aiding;
  if (aiding.enabled) {
    const double nyquist_hz = 0.5 / model_.step_s();
    if (!(aiding.crossover_hz > 0.0 && aiding.crossover_hz < nyquist_hz))
      throw std::invalid_argument("angle aiding crossover " + std::to_string(aiding.crossover_hz) +
                                  " Hz: must be > 0 and below " + std::to_string(nyquist_hz) +
                                  " Hz (half the control rate)");
    if (!std::isfinite(aiding.lever_arm_m))
      throw std::invalid_argument("angle aiding lever arm must be finite");
    aiding_gain_ = aiding_gain(aiding.crossover_hz, model_.step_s());
  }
  reset(0.0);
}

void AdrcEmcController::reset(double initial_angle_rad) {
  state_ = PredictorState{};
  state_.x1 = initial_angle_rad;
  reference_ = ReferenceState{};
  reference_.x1 = initial_angle_rad;
  detail_ = AdrcEmcStatus{};
  detail_.predictor = state_;
  detail_.reference = reference_;
  status_ = AxisStatus{};
  status_.target_rad = initial_angle_rad;
  status_.ref_angle_rad = initial_angle_rad;
  status_.est_angle_rad = initial_angle_rad;
  last_h_bar_ = 0.0;
  have_previous_step_ = false;
}

void AdrcEmcController::take_over_from(const AxisController& previous) {
  const auto* other = dynamic_cast<const AdrcEmcController*>(&previous);
  if (other == nullptr || other->model().step_s() != model_.step_s()) {
    AxisController::take_over_from(previous);
    return;
  }
  reset(other->state_.x1);
  const AxisModel& from = other->model_;
  auto torque = [&](double scaled) {
    return model_.torque_to_scaled(from.scaled_to_torque(scaled));
  };
  state_ = other->state_;
  state_.x3 = torque(other->state_.x3);
  state_.xd1 = torque(other->state_.xd1);
  state_.xd2 = torque(other->state_.xd2);
  reference_ = other->reference_;
  reference_.x3 = torque(other->reference_.x3);
  last_h_bar_ = known_term(state_.x1);
  have_previous_step_ = other->have_previous_step_;
  status_.target_rad = other->status_.target_rad;
  status_.u_cmd_nm = other->status_.u_cmd_nm;
}

double AdrcEmcController::known_term(double angle_rad) const {
  if (!params_.use_known_torque) return 0.0;
  return model_.torque_to_scaled(params_.known_torque.at(angle_rad));
}

double AdrcEmcController::step(const AxisStepInput& input) {
  bool have_measurement = false;
  const AxisStepInput in =
      sanitize_input(input, status_.target_rad, status_.u_cmd_nm, status_, have_measurement);
  const double beta = model_.beta();

  // Bring the predictor from the last step to this one with that step's data. On the first step
  // after reset() there is no last step: the state set by reset() is the current one.
  if (have_previous_step_) {
    const double u_applied = model_.torque_to_scaled(in.applied_torque_nm);
    if (have_measurement) {
      detail_.model_error =
          predictor_.update(state_, in.angle_increment_rad, u_applied, last_h_bar_);
    } else {
      predictor_.predict(state_, u_applied, last_h_bar_);
      detail_.model_error = 0.0;
    }
  }
  have_previous_step_ = true;
  detail_.aiding_correction = 0.0;
  if (params_.angle_aiding.enabled && std::isfinite(in.accel_angle_rad)) {
    // The samples cover the step just predicted: the acceleration of that step (still in
    // status_) is the one they read through the lever arm.
    const double max_accel = model_.torque_limit_nm() / model_.params().inertia;
    const double accel_angle = lever_arm_free_angle(
        in.accel_angle_rad, params_.angle_aiding.lever_arm_m, status_.est_accel_rad_s2, max_accel);
    detail_.aiding_correction = aiding_gain_ * (accel_angle - state_.x1);
    state_.x1 += detail_.aiding_correction;
  }

  const double h_bar = known_term(state_.x1);
  const double u_ref = guidance_.command(reference_, in.target_rad);
  // Eq. 15: the Q shift puts xd1 on the third error component; M = [1, 1/beta].
  detail_.e1 = reference_.x1 - state_.x1;
  detail_.e2 = reference_.x2 - state_.x2;
  detail_.e3 = reference_.x3 - state_.xd1 - state_.x3;
  detail_.u_feedback =
      feedback_.k1 * detail_.e1 + feedback_.k2 * detail_.e2 + feedback_.k3 * detail_.e3;
  detail_.u_rejection = state_.xd1 + state_.xd2 / beta;
  detail_.u_ref = u_ref;
  detail_.h_bar = h_bar;
  detail_.predictor = state_;
  detail_.reference = reference_;
  const double u_bar = u_ref + detail_.u_feedback - detail_.u_rejection - h_bar;

  status_.ref_angle_rad = reference_.x1;
  status_.ref_rate_rad_s = model_.scaled_to_rate(reference_.x2);
  status_.est_angle_rad = state_.x1;
  status_.est_rate_rad_s = model_.scaled_to_rate(state_.x2);
  // x2 grows by x3 + xd1 + h_bar per step (eq. 14): that over T^2 is the angular acceleration.
  status_.est_accel_rad_s2 = (state_.x3 + state_.xd1 + h_bar) / (model_.step_s() * model_.step_s());
  status_.u_ref_nm = model_.scaled_to_torque(u_ref);
  status_.dist_est_nm = model_.scaled_to_torque(state_.xd1);
  const double command =
      apply_torque_limit(model_.scaled_to_torque(u_bar), model_.torque_limit_nm(), status_);

  guidance_.update(reference_, u_ref);
  last_h_bar_ = h_bar;
  return command;
}

}  // namespace axisbench::control
