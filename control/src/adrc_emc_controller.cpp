#include "axisbench/control/adrc_emc_controller.hpp"

#include <cmath>
#include <stdexcept>
#include <string>

namespace axisbench::control {
namespace {

// The paper's model keeps its closed-form design (and so its gains bit for bit).
PredictorGains predictor_gains_for(const AdrcEmcParams& params, double beta) {
  if (params.predictor_design == PredictorDesign::kKalman) {
    const DiscreteAxisModel model = params.internal_model == InternalModel::kExact
                                        ? exact_axis_model(beta)
                                        : paper_axis_model(beta);
    return design_predictor_kalman(model, beta, params.predictor_noise);
  }
  if (params.internal_model == InternalModel::kExact)
    return design_predictor(exact_axis_model(beta), beta, params.predictor_gammas);
  return design_predictor(beta, params.predictor_gammas);
}

}  // namespace

std::optional<PredictorDesign> parse_predictor_design(std::string_view text) {
  if (text == "eigenvalues") return PredictorDesign::kEigenvalues;
  if (text == "kalman") return PredictorDesign::kKalman;
  return std::nullopt;
}

std::string_view to_string(PredictorDesign design) {
  return design == PredictorDesign::kKalman ? "kalman" : "eigenvalues";
}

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

double adrc_emc_control_law(const TrackingGains& feedback, double beta, double rejection_lead,
                            const PredictorState& predictor, const ReferenceState& reference,
                            double u_ref, double h_bar, AdrcEmcStatus& status) {
  // Eq. 15: the Q shift puts xd1 on the third error component; M = [1, lead / beta].
  status.e1 = reference.x1 - predictor.x1;
  status.e2 = reference.x2 - predictor.x2;
  status.e3 = reference.x3 - predictor.xd1 - predictor.x3;
  status.u_feedback = feedback.k1 * status.e1 + feedback.k2 * status.e2 + feedback.k3 * status.e3;
  status.u_rejection = predictor.xd1 + rejection_lead * predictor.xd2 / beta;
  status.u_ref = u_ref;
  status.h_bar = h_bar;
  status.predictor = predictor;
  status.reference = reference;
  return u_ref + status.u_feedback - status.u_rejection - h_bar;
}

double command_filter_factor(double corner_hz, double step_s) {
  constexpr double kTwoPi = 6.283185307179586;
  return corner_hz > 0.0 ? -std::expm1(-kTwoPi * corner_hz * step_s) : 1.0;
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
  if (!(std::isfinite(params.rejection_lead) && params.rejection_lead >= 0.0 &&
        params.rejection_lead <= 1.0))
    throw std::invalid_argument("rejection lead " + std::to_string(params.rejection_lead) +
                                ": must lie in [0, 1]");
  const double nyquist_hz = 0.5 / model_.step_s();
  if (!(std::isfinite(params.command_filter_hz) && params.command_filter_hz >= 0.0 &&
        params.command_filter_hz < nyquist_hz))
    throw std::invalid_argument("command filter " + std::to_string(params.command_filter_hz) +
                                " Hz: must be 0 (off) or below " + std::to_string(nyquist_hz) +
                                " Hz (half the control rate)");
  filter_factor_ = command_filter_factor(params.command_filter_hz, model_.step_s());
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
  filtered_command_nm_ = 0.0;
}

void AdrcEmcController::take_over_from(const AxisController& previous) {
  const ControllerRef ref = previous.self();
  const auto* const* same_kind = std::get_if<const AdrcEmcController*>(&ref);
  const AdrcEmcController* other = same_kind != nullptr ? *same_kind : nullptr;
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
  filtered_command_nm_ = other->filtered_command_nm_;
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
  const double u_bar = adrc_emc_control_law(feedback_, beta, params_.rejection_lead, state_,
                                            reference_, u_ref, h_bar, detail_);

  status_.ref_angle_rad = reference_.x1;
  status_.ref_rate_rad_s = model_.scaled_to_rate(reference_.x2);
  status_.est_angle_rad = state_.x1;
  status_.est_rate_rad_s = model_.scaled_to_rate(state_.x2);
  // x2 grows by x3 + xd1 + h_bar per step (eq. 14): that over T^2 is the angular acceleration.
  status_.est_accel_rad_s2 = (state_.x3 + state_.xd1 + h_bar) / (model_.step_s() * model_.step_s());
  status_.u_ref_nm = model_.scaled_to_torque(u_ref);
  status_.dist_est_nm = model_.scaled_to_torque(state_.xd1);
  // Off, the command is eq. 15's exactly (f + (u - f) may round away from u).
  const double unfiltered_nm = model_.scaled_to_torque(u_bar);
  filtered_command_nm_ =
      params_.command_filter_hz > 0.0
          ? filtered_command_nm_ + filter_factor_ * (unfiltered_nm - filtered_command_nm_)
          : unfiltered_nm;
  const double command =
      apply_torque_limit(filtered_command_nm_, model_.torque_limit_nm(), status_);

  guidance_.update(reference_, u_ref);
  last_h_bar_ = h_bar;
  return command;
}

}  // namespace axisbench::control
