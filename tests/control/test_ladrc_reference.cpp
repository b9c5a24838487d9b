// The C++ linear ADRC against the independent reference of Herbst's discrete LADRC
// (tools/ladrc_reference.py): the same open-loop input sequence, every output step for step.

#include <cmath>
#include <fstream>
#include <limits>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "axisbench/control/linear_adrc_controller.hpp"

namespace axisbench::control {
namespace {

// increment, target, applied, u_unlimited, u_cmd, z1, z2, z3 (tools/ladrc_reference.py COLUMNS).
std::vector<std::vector<double>> read_reference(const std::string& name) {
  std::ifstream file(std::string(AXISBENCH_LADRC_REFERENCE_DIR) + "/" + name);
  std::string line;
  std::getline(file, line);  // header
  std::vector<std::vector<double>> rows;
  while (std::getline(file, line)) {
    std::vector<double> row;
    std::stringstream cells(line);
    std::string cell;
    while (std::getline(cells, cell, ',')) {
      row.push_back(cell == "nan" ? std::numeric_limits<double>::quiet_NaN() : std::stod(cell));
    }
    rows.push_back(row);
  }
  return rows;
}

TEST(LadrcReference, ObserverGainIsHerbstsCurrentFormGain) {
  const LinearAdrcParams params;
  const double t = params.model.step_s;
  const double beta = std::exp(-params.observer_bandwidth * t);
  const Eigen::Vector3d herbst(1.0 - beta * beta * beta,
                               1.5 / t * (1.0 - beta) * (1.0 - beta) * (1.0 + beta),
                               std::pow(1.0 - beta, 3) / (t * t));
  const LinearAdrcController controller(params);
  for (int i = 0; i < 3; ++i) {
    EXPECT_NEAR(controller.observer_gain()(i), herbst(i), 1e-9 * std::abs(herbst(i))) << i;
  }
}

// Drives the controller with the CSV's inputs and compares each step's outputs.
void expect_matches(const std::string& csv, const LinearAdrcParams& params) {
  const auto rows = read_reference(csv);
  ASSERT_EQ(rows.size(), 400u);
  LinearAdrcController controller(params);
  controller.reset(0.0);
  for (std::size_t k = 0; k < rows.size(); ++k) {
    const auto& r = rows[k];
    ASSERT_EQ(r.size(), 8u);
    const double u = controller.step({r[0], r[1], r[2]});
    const AxisStatus& s = controller.status();
    SCOPED_TRACE("step " + std::to_string(k));
    EXPECT_NEAR(s.u_unlimited_nm, r[3], 1e-9);
    EXPECT_NEAR(u, r[4], 1e-9);
    EXPECT_NEAR(s.est_angle_rad, r[5], 1e-12);
    EXPECT_NEAR(s.est_rate_rad_s, r[6], 1e-10);
    EXPECT_NEAR(s.dist_est_nm / controller.params().model.inertia, r[7], 1e-8);
  }
}

TEST(LadrcReference, EveryStepMatchesTheReference) {
  expect_matches("ladrc_reference.csv", LinearAdrcParams{});
}

TEST(LadrcReference, WithTheActuatorModelEveryStepMatchesTheReference) {
  LinearAdrcParams params;
  params.actuator_speedup = 4.0;
  expect_matches("ladrc_lag_reference.csv", params);
}

}  // namespace
}  // namespace axisbench::control
