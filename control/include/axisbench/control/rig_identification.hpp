#pragma once
// Identification of the one-axis rig model the controller uses (paper eqs. 5-7 for one axis):
//   J domega/dt = u_m + tau0 - b omega - c sign(omega) + k sin(theta),   du_m/dt = p (u - u_m)
// from a recorded session: per control step the applied torque u (N m, held over the step), the
// mean gyro rate over the step and the angle. For a trial actuator pole p the actuator state u_m
// follows from u exactly (first-order lag, zero-order hold), and the rest is linear in
// (T/J, T tau0/J, -T b/J, -T c/J, T k/J): least squares on the rate increments. p and the
// command's transport delay to the actuator are the values that minimise the residual
// (golden-section searches, the linear parameters re-fitted at each point); their covariance
// comes from the residual's curvature in (p, delay), and the linear parameters' uncertainty is
// their least-squares covariance (delta method) plus what the uncertainty of (p, delay) moves
// them by. With the excitation known, instrumental variables replace plain least squares
// (closed-loop data). Pure computation.

#include <optional>
#include <string>
#include <vector>

namespace axisbench::control {

struct IdentificationData {
  double step_s = 0.02;
  std::vector<double> torque_nm;   ///< applied over step k
  std::vector<double> rate_rad_s;  ///< mean rate over step k (angle increment / T)
  std::vector<double> angle_rad;   ///< at step k
  /// How much older than the step time the rate windows end (the newest gyro sample's age), s:
  /// the median, when window_s gives each window's length.
  double measurement_lag_s = 0.0;
  /// The time each step's gyro increment covers (s), when known: samples arrive in bunches on a
  /// real bus, so a step's increment may span more or less than T. Empty: T for every step.
  std::vector<double> window_s;
  /// When each step ran (s, the session's t_s), when known: on a loaded machine steps run late
  /// or are skipped, and step k's torque holds from its own start to the next. Empty: k T.
  std::vector<double> step_time_s;
  /// The excitation part of torque_nm, when known: then the fit uses instrumental variables
  /// (the excitation's actuator response and past rates), which removes the bias a closed loop
  /// gives plain least squares (the feedback part of the command reacts to the gyro noise).
  std::vector<double> excitation_nm;
};

struct Estimate {
  double value = 0.0;
  double sigma = 0.0;  ///< one standard deviation
};

struct IdentificationOptions {
  bool estimate_pendulum = false;  ///< include k sin(theta) (a CoG offset)
  bool estimate_coulomb = true;
  double pole_min = 1.0, pole_max = 200.0;  ///< search range of p, rad/s
  double holdout_fraction = 0.25;           ///< last part kept out of the fit, for validation
  double max_delay_s = 0.008;               ///< search range of the command delay: [0, max]
};

struct IdentificationResult {
  Estimate inertia;                    ///< J, kg m^2
  Estimate actuator_pole;              ///< p, rad/s
  Estimate constant_torque;            ///< tau0, N m (imbalance)
  Estimate viscous;                    ///< b, N m s/rad
  Estimate coulomb;                    ///< c, N m
  std::optional<Estimate> pendulum;    ///< k = m g l, N m
  double residual_rms = 0.0;           ///< of the rate increments, rad/s
  double command_delay_s = 0.0;        ///< transport delay of the command to the actuator (fitted)
  double command_delay_sigma_s = 0.0;  ///< its standard deviation (0 when held at a range edge)
  double fit_percent_holdout = 0.0;    ///< 100 (1 - |y - yhat| / |y - mean y|) on the held-out part
  double whiteness_fraction =
      0.0;  ///< residual autocorrelations (lags 1..20) inside +-1.96/sqrt(N)
  std::size_t samples = 0;
  /// One-step predictions of the rate increment over the held-out part (for the fit plot).
  std::vector<double> holdout_measured, holdout_predicted;
};

/// Throws std::invalid_argument when there are too few samples (< 50) or the excitation is too
/// poor to separate the parameters (singular normal equations).
IdentificationResult identify_rig(const IdentificationData& data,
                                  const IdentificationOptions& options = {});

}  // namespace axisbench::control
