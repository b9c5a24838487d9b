#pragma once
// The one-axis ADRC-EMC control unit (paper section 3.2, DESIGN.md section 2): the state
// predictor with the second-order disturbance rejector (eq. 14), the control law (eq. 15) and
// the model-based reference generator (eq. 16), all in the scaled units of eq. 10.

#include "axisbench/control/axis_controller.hpp"
#include "axisbench/control/axis_model.hpp"
#include "axisbench/control/gain_design.hpp"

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

/// The state predictor of eq. 14. Holds the model and gains only; the state is passed in.
class StatePredictor {
 public:
  StatePredictor(double beta, const PredictorGains& gains) : beta_(beta), gains_(gains) {}

  /// Advances `state` by one step with the measured increment y_bar, the applied scaled command
  /// u_bar and the known term h_bar of that step. Returns the model error e_m = y_bar - x2.
  double update(PredictorState& state, double y_bar, double u_bar, double h_bar) const {
    const double e_m = y_bar - state.x2;
    const PredictorState s = state;
    state.x1 = s.x1 + s.x2;
    state.x2 = s.x2 + s.x3 + s.xd1 + h_bar + gains_.l1 * e_m;
    state.x3 = (1.0 - beta_) * s.x3 + beta_ * u_bar + beta_ * gains_.l0 * e_m;
    state.xd1 = s.xd1 + s.xd2 + gains_.l2 * e_m;
    state.xd2 = s.xd2 + gains_.l3 * e_m;
    return e_m;
  }

  /// Advances `state` with no measurement (e_m taken as zero).
  void predict(PredictorState& state, double u_bar, double h_bar) const {
    update(state, state.x2, u_bar, h_bar);
  }

  const PredictorGains& gains() const { return gains_; }

 private:
  double beta_;
  PredictorGains gains_;
};

/// The reference generator of eq. 16.
class ReferenceGenerator {
 public:
  ReferenceGenerator(double beta, const TrackingGains& gains) : beta_(beta), gains_(gains) {}

  /// u_ref = -K_g x_ref + kg1 * target (scaled units).
  double command(const ReferenceState& ref, double target) const {
    return -gains_.k1 * ref.x1 - gains_.k2 * ref.x2 - gains_.k3 * ref.x3 + gains_.k1 * target;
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
  /// The known torque h of the rig; when `use_known_torque` is false h_bar is zero.
  bool use_known_torque = false;
  PendulumTorque known_torque;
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
};

class AdrcEmcController final : public AxisController {
 public:
  /// Designs all gains; throws std::invalid_argument naming the loop or parameter on a bad set.
  explicit AdrcEmcController(const AdrcEmcParams& params);

  void reset(double initial_angle_rad) override;
  /// From another ADRC-EMC unit: its predictor and reference states, converted through physical
  /// units (so a different inertia model is handled), continue here.
  void take_over_from(const AxisController& previous) override;
  double step(const AxisStepInput& input) override;
  const AxisStatus& status() const override { return status_; }
  std::string_view name() const override { return "adrc-emc"; }

  const AdrcEmcStatus& detail() const { return detail_; }
  const AxisModel& model() const { return model_; }
  const PredictorGains& predictor_gains() const { return predictor_.gains(); }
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
};

}  // namespace axisbench::control
