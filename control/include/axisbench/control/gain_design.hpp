#pragma once
// Gain design of the ADRC-EMC unit from complementary eigenvalues gamma = 1 - lambda (paper
// Table 1), by pole placement in closed form. With w = z - 1 the characteristic polynomials are:
//   predictor (eq. 14, states x2 x3 xd1 xd2):
//     w^4 + (beta + l1) w^3 + (beta (l0 + l1) + l2) w^2 + (beta l2 + l3) w + beta l3
//   tracking loops (feedback K on eq. 15's error, guidance K_g of eq. 16): Phi(k) - I is a
//   companion matrix, so  w^3 + beta (1 + k3) w^2 + beta k2 w + beta k1.
// Matching them with prod(w + gamma_k) gives the gains below; tests check every design by
// computing the eigenvalues numerically.

#include <array>
#include <complex>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Core>

#include "axisbench/control/internal_model.hpp"

namespace axisbench::control {

struct PredictorGains {
  double l0 = 0.0, l1 = 0.0, l2 = 0.0, l3 = 0.0;
};

/// Gains of a third-order tracking loop: the feedback K of eq. 15 or the guidance K_g of eq. 16.
struct TrackingGains {
  double k1 = 0.0, k2 = 0.0, k3 = 0.0;
};

using PredictorGammas = std::array<double, 4>;
using TrackingGammas = std::array<double, 3>;

/// The per-step complementary eigenvalue of a continuous-time pole at -bandwidth_rad_s sampled
/// every step_s (the pole's zero-order-hold image z = exp(-w T)): gamma = 1 - exp(-w T), computed
/// as -expm1(-w T). In (0, 1) for every bandwidth > 0 and step > 0; the same w gives the same
/// continuous-time loop at any step.
double gamma_from_bandwidth(double bandwidth_rad_s, double step_s);

/// The inverse of gamma_from_bandwidth: -ln(1 - gamma) / step_s (as -log1p(-gamma) / step_s).
/// NaN for gamma outside (0, 1): an eigenvalue 1 - gamma at or left of 0 has no real
/// continuous-time equivalent.
double bandwidth_from_gamma(double gamma, double step_s);

/// The step at which kTable1*Bandwidths reproduce Table 1's gammas (the paper's 20 ms).
inline constexpr double kTable1StepS = 0.020;
/// Table 1's tracking gammas {0.276, 0.276, 0.276} as bandwidths, rad/s: -log1p(-gamma) / 0.02,
/// written to 17 digits so that gamma_from_bandwidth(w, 0.02) gives Table 1's doubles exactly
/// (tests/control/test_gain_design.cpp checks both).
inline constexpr std::array<double, 3> kTable1TrackingBandwidths{
    16.148194329821035, 16.148194329821035, 16.148194329821035};
/// Table 1's predictor gammas {0.276, 0.3, 0.4, 0.5} as bandwidths, rad/s, likewise.
inline constexpr std::array<double, 4> kTable1PredictorBandwidths{
    16.148194329821035, 17.833747196936617, 25.541281188299536, 34.657359027997266};

/// A gain set refused for one loop: the loop's name as the design was given it ("guidance",
/// "feedback", "predictor", "Kalman predictor") in loop(), so that a caller can tell which of
/// its settings is at fault without reading the message; the message starts with the name.
class LoopDesignError : public std::invalid_argument {
 public:
  LoopDesignError(std::string_view loop, const std::string& message)
      : std::invalid_argument(message), loop_(loop) {}
  const std::string& loop() const { return loop_; }

 private:
  std::string loop_;
};

/// Throws LoopDesignError unless every gamma is finite and 0 < gamma < 2 (so that the
/// eigenvalue 1 - gamma lies strictly inside the unit circle). The message names `loop`, the
/// index and the value, e.g. "feedback: gamma[1] = 2.1 gives eigenvalue -1.1, ...".
void check_complementary_eigenvalues(std::string_view loop, const double* gammas, int count);

/// Predictor gains placing the eigenvalues of eq. 14's loop at 1 - gamma. Throws as above, or if
/// beta is not in (0, 1).
PredictorGains design_predictor(double beta, const PredictorGammas& gammas);

/// Predictor gains for a predictor that runs `model` (paper_axis_model or exact_axis_model of
/// the same beta): the error of the corrected states (x2, x3, xd1, xd2) evolves with
/// predictor_loop_matrix(model, beta, gains), whose eigenvalues this places at 1 - gamma by
/// Ackermann's formula (the pair is observable for every beta in (0, 1)). The correction of x3
/// is beta * l0 * e_m in both models, as in eq. 14. For the paper's model it gives
/// design_predictor(beta, gammas) to rounding. Throws as design_predictor does, or when the
/// placement leaves the loop unstable (numerically lost observability).
PredictorGains design_predictor(const DiscreteAxisModel& model, double beta,
                                const PredictorGammas& gammas);

/// The noise model of a steady-state Kalman predictor, per control step in the scaled units of
/// eq. 10: the measured increment is y_bar = C x + v with Var v = `measurement`; the disturbance
/// xd1 is a random walk of per-step variance `step` (a torque that changes in steps) and its
/// increment xd2 one of variance `ramp` (a torque that drifts); the actuator state x3 has none
/// (it follows the known command). Gains depend on the ratios to `measurement` alone.
struct PredictorNoise {
  double measurement = 0.0;
  double step = 0.0;
  double ramp = 0.0;
};

/// The PredictorNoise of gyro white noise of density `gyro_noise_density` (rad/s/sqrt(Hz))
/// integrated over the step (Var v = n^2 T) and disturbances of bandwidths `step_bandwidth` and
/// `ramp_bandwidth` (rad/s): step = Var v (w1 T)^4, ramp = Var v (w2 T)^6, the process noise for
/// which the Kalman predictor of that disturbance alone (two and three integrators from the noise
/// to the increment) has its poles at about w from the origin of the s-plane (Butterworth
/// pattern). A bandwidth is where the disturbance's increment spectrum meets the gyro's floor.
PredictorNoise predictor_noise_from_bandwidths(double gyro_noise_density, double step_s,
                                               double step_bandwidth, double ramp_bandwidth);

/// The steady-state Kalman gains of a predictor running `model` under `noise`: L = A P C^T /
/// (C P C^T + r) with P the stabilising solution of the discrete Riccati equation of the
/// predictor's error system (x2, x3, xd1, xd2) (predictor_loop_matrix's A and C), returned as
/// (l1, l0 = L_x3 / beta, l2, l3). These gains minimise the steady-state error covariance of
/// every state over all gains (predictor_error_covariance). Throws std::invalid_argument naming
/// the quantity unless beta is in (0, 1), measurement > 0, step >= 0 and ramp > 0 (finite), or
/// when the Riccati iteration does not converge.
PredictorGains design_predictor_kalman(const DiscreteAxisModel& model, double beta,
                                       const PredictorNoise& noise);

/// The steady-state covariance of the predictor's error (x2, x3, xd1, xd2) with `gains` under
/// `noise`: Sigma = M Sigma M^T + Q + r L L^T with M = predictor_loop_matrix(model, beta, gains).
/// Throws std::invalid_argument when M is not stable.
Eigen::Matrix4d predictor_error_covariance(const DiscreteAxisModel& model, double beta,
                                           const PredictorGains& gains,
                                           const PredictorNoise& noise);

/// Tracking-loop gains placing the eigenvalues of Phi(k) at 1 - gamma. `loop` names the loop in
/// errors ("feedback" or "guidance").
TrackingGains design_tracking(std::string_view loop, double beta, const TrackingGammas& gammas);

/// The 4x4 closed-loop matrix of the predictor's corrected states (x2, x3, xd1, xd2), eq. 14.
Eigen::Matrix4d predictor_loop_matrix(double beta, const PredictorGains& gains);

/// The same for a predictor running `model`: A - L C with A the model's (x2, x3, xd1, xd2) block
/// (disturbance on x2, ramp model), C the predicted increment's row (increment_row, and
/// disturbance_increment on xd1) and L = (l1, beta l0, l2, l3). Equals the matrix above for
/// paper_axis_model(beta).
Eigen::Matrix4d predictor_loop_matrix(const DiscreteAxisModel& model, double beta,
                                      const PredictorGains& gains);

/// Phi(k) of eq. 16 (also the closed-loop matrix of the tracking error under eq. 15).
Eigen::Matrix3d tracking_loop_matrix(double beta, const TrackingGains& gains);

/// Eigenvalues of a square matrix, sorted by real part then imaginary part.
std::vector<std::complex<double>> eigenvalues(const Eigen::MatrixXd& matrix);

/// Largest eigenvalue magnitude (spectral radius).
double spectral_radius(const Eigen::MatrixXd& matrix);

}  // namespace axisbench::control
