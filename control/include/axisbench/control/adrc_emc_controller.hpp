#pragma once
// The one-axis ADRC-EMC control unit (paper section 3.2, DESIGN.md section 2): the state
// predictor with the second-order disturbance rejector (eq. 14), the control law (eq. 15) and
// the model-based reference generator (eq. 16), all in the scaled units of eq. 10.

#include <array>
#include <optional>
#include <string_view>

#include "axisbench/control/angle_aiding.hpp"
#include "axisbench/control/axis_controller.hpp"
#include "axisbench/control/axis_model.hpp"
#include "axisbench/control/gain_design.hpp"
#include "axisbench/control/internal_model.hpp"

namespace axisbench::control {

/// Predictor state (scaled units): x1 angle, x2 angle increment per step, x3 actuator state,
/// xd1 and xd2 the disturbance and its increment.
struct PredictorState {
  double x1 = 0.0, x2 = 0.0, x3 = 0.0, xd1 = 0.0, xd2 = 0.0;
};

/// Reference-generator state (scaled units): angle, increment, actuator state.
struct ReferenceState {
  double x1 = 0.0, x2 = 0.0, x3 = 0.0;
};

/// Which discretisation of the design model the state predictor runs (internal_model.hpp).
enum class InternalModel {
  kPaper,  ///< eq. 14 as written (Euler forward; the increment predicted as x2)
  kExact,  ///< the zero-order-hold model of the double integrator with actuator lag
};

/// How the state predictor's gains are chosen.
enum class PredictorDesign {
  kEigenvalues,  ///< placed at 1 - gamma (paper Table 1; AdrcEmcParams::predictor_gammas)
  kKalman,       ///< the steady-state Kalman gains for AdrcEmcParams::predictor_noise
};

/// Every internal model and predictor design, in the order their names are listed.
inline constexpr std::array kInternalModels{InternalModel::kPaper, InternalModel::kExact};
inline constexpr std::array kPredictorDesigns{PredictorDesign::kEigenvalues,
                                              PredictorDesign::kKalman};

/// "eigenvalues" | "kalman"; nullopt for another text.
std::optional<PredictorDesign> parse_predictor_design(std::string_view text);
std::string_view to_string(PredictorDesign design);

/// "paper" | "exact"; nullopt for another text.
std::optional<InternalModel> parse_internal_model(std::string_view text);
std::string_view to_string(InternalModel model);

/// The state predictor of eq. 14. Holds the model and gains only; the state is passed in.
///
/// With InternalModel::kPaper it is eq. 14 term by term. With InternalModel::kExact the same five
/// states and gains run the exact model: the predicted increment over the step is
///   y_hat = x2 + phi_2 x3 + beta phi_3 u_bar + (xd1 + h_bar) / 2
/// (x2 = T omega at the tick), the model error e_m = y_bar - y_hat, and
///   x1'  = x1 + y_hat
///   x2'  = x2 + phi_1 x3 + beta phi_2 u_bar + xd1 + h_bar + l1 e_m
///   x3'  = e^-beta x3 + (1 - e^-beta) u_bar + beta l0 e_m
///   xd1' = xd1 + xd2 + l2 e_m,   xd2' = xd2 + l3 e_m
/// with the gains of design_predictor(exact_axis_model(beta), ...).
class StatePredictor {
 public:
  /// The paper's predictor (eq. 14).
  StatePredictor(double beta, const PredictorGains& gains) : beta_(beta), gains_(gains) {}
  /// A predictor running `model` (InternalModel::kPaper gives the constructor above).
  StatePredictor(double beta, const PredictorGains& gains, InternalModel model);

  /// Advances `state` by one step with the measured increment y_bar, the applied scaled command
  /// u_bar and the known term h_bar of that step. Returns the model error e_m = y_bar - y_hat
  /// (y_hat = x2 in the paper's model).
  double update(PredictorState& state, double y_bar, double u_bar, double h_bar) const {
    const PredictorState s = state;
    if (exact_) {
      const double y_hat = predicted_increment(s, u_bar, h_bar);
      const double e_m = y_bar - y_hat;
      state.x1 = s.x1 + y_hat;
      state.x2 = s.x2 + m_.phi(1, 2) * s.x3 + m_.gamma(1) * u_bar + s.xd1 + h_bar + gains_.l1 * e_m;
      state.x3 = m_.phi(2, 2) * s.x3 + m_.gamma(2) * u_bar + beta_ * gains_.l0 * e_m;
      state.xd1 = s.xd1 + s.xd2 + gains_.l2 * e_m;
      state.xd2 = s.xd2 + gains_.l3 * e_m;
      return e_m;
    }
    const double e_m = y_bar - s.x2;
    state.x1 = s.x1 + s.x2;
    state.x2 = s.x2 + s.x3 + s.xd1 + h_bar + gains_.l1 * e_m;
    state.x3 = (1.0 - beta_) * s.x3 + beta_ * u_bar + beta_ * gains_.l0 * e_m;
    state.xd1 = s.xd1 + s.xd2 + gains_.l2 * e_m;
    state.xd2 = s.xd2 + gains_.l3 * e_m;
    return e_m;
  }

  /// Advances `state` with no measurement (e_m taken as zero).
  void predict(PredictorState& state, double u_bar, double h_bar) const {
    update(state, exact_ ? predicted_increment(state, u_bar, h_bar) : state.x2, u_bar, h_bar);
  }

  const PredictorGains& gains() const { return gains_; }
  InternalModel internal_model() const {
    return exact_ ? InternalModel::kExact : InternalModel::kPaper;
  }

 private:
  double predicted_increment(const PredictorState& s, double u_bar, double h_bar) const {
    return s.x2 + m_.increment_row(2) * s.x3 + m_.increment_input * u_bar +
           m_.disturbance_increment * (s.xd1 + h_bar);
  }

  double beta_;
  PredictorGains gains_;
  bool exact_ = false;
  DiscreteAxisModel m_{};  // used when exact_
};

/// The reference generator of eq. 16.
class ReferenceGenerator {
 public:
  ReferenceGenerator(double beta, const TrackingGains& gains) : beta_(beta), gains_(gains) {}

  /// u_ref = -K_g x_ref + kg1 * target (scaled units); exactly 0 when the reference rests on the
  /// target (x1 == target, x2 == x3 == 0).
  double command(const ReferenceState& ref, double target) const {
    // kg1 * (target - x1), not kg1 * target - kg1 * x1: where the compiler fuses a multiply-add
    // (GCC on aarch64 does by default), the latter leaves the rounding error of one product
    // (~1e-18) instead of the exact zero a reference at rest on its target must command.
    return gains_.k1 * (target - ref.x1) - gains_.k2 * ref.x2 - gains_.k3 * ref.x3;
  }

  /// x_ref <- Phi(K_g) x_ref + (0, 0, beta kg1) target, written as the guidance model driven by
  /// its own command u_ref (the same canonical model as the predictor's).
  void update(ReferenceState& ref, double u_ref) const {
    const ReferenceState r = ref;
    ref.x1 = r.x1 + r.x2;
    ref.x2 = r.x2 + r.x3;
    ref.x3 = (1.0 - beta_) * r.x3 + beta_ * u_ref;
  }

  const TrackingGains& gains() const { return gains_; }

 private:
  double beta_;
  TrackingGains gains_;
};

struct AdrcEmcParams {
  AxisModelParams model;
  TrackingGammas guidance_gammas{0.276, 0.276, 0.276};
  TrackingGammas feedback_gammas{0.276, 0.276, 0.276};
  PredictorGammas predictor_gammas{0.276, 0.300, 0.400, 0.500};
  /// Beyond the paper: PredictorDesign::kKalman takes the predictor's gains from
  /// design_predictor_kalman(internal model, beta, predictor_noise) instead of predictor_gammas.
  PredictorDesign predictor_design = PredictorDesign::kEigenvalues;
  PredictorNoise predictor_noise;
  /// Beyond the paper: the weight of the disturbance increment's lead xd2 / beta in the
  /// rejection term (1: eq. 15). The lead makes up for the actuator lag on a drifting torque and
  /// carries most of a fast predictor's gyro noise (docs/design.md, the noise budget).
  double rejection_lead = 1.0;
  /// Beyond the paper: a first-order low-pass on the command at this corner, Hz (0: none, eq. 15
  /// as written). The predictor reads the torque applied, so it stays consistent.
  double command_filter_hz = 0.0;
  /// The known torque h of the rig; when `use_known_torque` is false h_bar is zero.
  bool use_known_torque = false;
  PendulumTorque known_torque;
  /// The predictor's model; the reference generator and the control law stay eq. 15-16.
  InternalModel internal_model = InternalModel::kPaper;
  /// Beyond the paper: after each predictor update x1 += k (accel angle - x1), the accelerometer
  /// angle with the lever-arm term removed (lever_arm_free_angle, with the predictor's
  /// acceleration over the samples' interval); k = aiding_gain(crossover, T). Off: eq. 14.
  AngleAiding angle_aiding;
};

/// Everything inside the unit at the current step, for logs and tests.
struct AdrcEmcStatus {
  PredictorState predictor;
  ReferenceState reference;
  double model_error = 0.0;  ///< e_m of the last predictor update (scaled)
  double h_bar = 0.0;        ///< known term used this step (scaled)
  double u_ref = 0.0;        ///< scaled
  double u_feedback = 0.0;   ///< K e (scaled)
  double u_rejection = 0.0;  ///< xd1 + xd2 / beta (scaled)
  double e1 = 0.0, e2 = 0.0, e3 = 0.0;
  double aiding_correction = 0.0;  ///< what angle aiding added to x1 this step, rad
};

/// Eq. 15 in scaled units with the rejection lead: fills `status`'s e1..e3, u_feedback,
/// u_rejection and returns u_bar = u_ref + K e - (xd1 + lead xd2 / beta) - h_bar. The one
/// control law of the unit and of its linear model (loop_margins.hpp).
double adrc_emc_control_law(const TrackingGains& feedback, double beta, double rejection_lead,
                            const PredictorState& predictor, const ReferenceState& reference,
                            double u_ref, double h_bar, AdrcEmcStatus& status);

/// The per-step factor of AdrcEmcParams::command_filter_hz at `step_s`: 1 - exp(-2 pi f T), 1
/// when the filter is off (f = 0).
double command_filter_factor(double corner_hz, double step_s);

class AdrcEmcController final : public AxisController {
 public:
  /// Designs all gains; throws std::invalid_argument naming the loop or parameter on a bad set
  /// (angle_aiding.crossover_hz must be > 0 and below the Nyquist rate 1 / (2 T) when enabled).
  explicit AdrcEmcController(const AdrcEmcParams& params);

  void reset(double initial_angle_rad) override;
  /// From another ADRC-EMC unit: its predictor and reference states, converted through physical
  /// units (so a different inertia model is handled), continue here.
  void take_over_from(const AxisController& previous) override;
  double step(const AxisStepInput& input) override;
  const AxisStatus& status() const override { return status_; }
  ControllerRef self() const override { return this; }

  const AdrcEmcStatus& detail() const { return detail_; }
  const AxisModel& model() const { return model_; }
  const PredictorGains& predictor_gains() const { return predictor_.gains(); }
  const StatePredictor& predictor() const { return predictor_; }
  const TrackingGains& feedback_gains() const { return feedback_; }
  const TrackingGains& guidance_gains() const { return guidance_.gains(); }
  const AdrcEmcParams& params() const { return params_; }

 private:
  double known_term(double angle_rad) const;

  AdrcEmcParams params_;
  AxisModel model_;
  StatePredictor predictor_;
  ReferenceGenerator guidance_;
  TrackingGains feedback_;

  PredictorState state_;
  ReferenceState reference_;
  AdrcEmcStatus detail_;
  AxisStatus status_;
  double last_h_bar_ = 0.0;
  bool have_previous_step_ = false;
  double aiding_gain_ = 0.0;
  double filter_factor_ = 1.0;
  double filtered_command_nm_ = 0.0;  ///< the command filter's state (the last unlimited command)
};

}  // namespace axisbench::control
