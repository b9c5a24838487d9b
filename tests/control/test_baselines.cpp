// The baselines on the same interface: PX4-style cascade and linear ADRC.

#include <cmath>
#include <stdexcept>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "axisbench/control/controller_factory.hpp"
#include "axisbench/control/gain_design.hpp"

namespace axisbench::control {
namespace {

// Rigid axis J with a first-order actuator (pole p), exact discretisation by fine Euler steps.
struct LagPlant {
  double j = 0.04, p = 13.8, angle = 0.0, rate = 0.0, torque = 0.0;
  double step(double command_nm, double disturbance_nm, double dt) {
    const int n = 40;
    const double h = dt / n;
    const double start = angle;
    for (int k = 0; k < n; ++k) {
      torque += h * p * (command_nm - torque);
      rate += h * (torque + disturbance_nm) / j;
      angle += h * rate;
    }
    return angle - start;
  }
};

double settle(AxisController& controller, double target, double disturbance, int steps) {
  LagPlant plant;
  controller.reset(0.0);
  double increment = 0.0, applied = 0.0;
  for (int i = 0; i < steps; ++i) {
    applied = controller.step({increment, target, applied});
    increment = plant.step(applied, disturbance, 0.02);
  }
  return plant.angle;
}

TEST(ControllerKinds, EachNameParsesBackToItsKind) {
  std::vector<std::string> names;
  for (const ControllerKind kind : kControllerKinds) {
    EXPECT_EQ(parse_controller_kind(to_string(kind)), kind) << to_string(kind);
    names.emplace_back(to_string(kind));
  }
  EXPECT_EQ(names, (std::vector<std::string>{"adrc-emc", "pid", "ladrc"}));
  EXPECT_EQ(controller_names(), names);
}

TEST(ControllerKinds, AnUnknownNameIsRefusedWithTheAcceptedOnes) {
  for (const char* name : {"lqr", "", "ADRC-EMC", "adrc_emc", "cascade"}) {
    try {
      parse_controller_kind(name);
      FAIL() << name;
    } catch (const std::invalid_argument& e) {
      EXPECT_EQ(std::string(e.what()), "controller '" + std::string(name) +
                                           "' is unknown; accepted: adrc-emc, pid, ladrc");
    }
  }
}

TEST(Baselines, FactoryBuildsTheControllerOfEachKind) {
  ControllerParams params;
  for (const ControllerKind kind : kControllerKinds) {
    const ControllerSpec spec = controller_spec(kind, params);
    EXPECT_EQ(kind_of(spec), kind);
    EXPECT_EQ(make_controller(spec)->kind(), kind);
    EXPECT_EQ(make_controller(kind, params)->name(), to_string(kind));
  }
}

TEST(Baselines, EachRejectsAConstantDisturbanceWithZeroSteadyStateError) {
  ControllerParams params;
  for (const ControllerKind kind : kControllerKinds) {
    SCOPED_TRACE(to_string(kind));
    auto controller = make_controller(kind, params);
    EXPECT_NEAR(settle(*controller, 0.1, 0.2, 1500), 0.1, 1e-4);
    EXPECT_NEAR(controller->status().dist_est_nm, 0.2, 0.01);
  }
}

TEST(Baselines, PidIntegratorIsClampedAndDoesNotWindUpInSaturation) {
  CascadePidParams params;
  params.integrator_limit_nm = 0.5;
  CascadePidController pid(params);
  // A disturbance the torque limit cannot hold: the rig runs away, output pinned at the limit.
  settle(pid, 0.0, -3.0, 200);
  EXPECT_TRUE(pid.status().saturated);
  EXPECT_LE(std::abs(pid.integrator_nm()), 0.5 + 1e-12);
  EXPECT_TRUE(std::isfinite(pid.status().u_cmd_nm));
}

TEST(Baselines, PidHasNoDerivativeKickOnATargetStep) {
  CascadePidParams params;
  params.rate_p = 0.0;
  params.rate_i = 0.0;
  CascadePidController pid(params);
  pid.reset(0.0);
  pid.step({0.0, 0.0, 0.0});
  EXPECT_DOUBLE_EQ(pid.step({0.0, 0.5, 0.0}), 0.0);
}

TEST(Baselines, LadrcObserverPolesSitAtExpOfMinusBandwidthTimesStep) {
  LinearAdrcParams params;
  params.observer_bandwidth = 30.0;
  LinearAdrcController ladrc(params);
  const double z = std::exp(-30.0 * 0.02);
  const auto values = eigenvalues(ladrc.observer_error_matrix());
  std::complex<double> sum = 0.0, product = 1.0;
  for (const auto& v : values) {
    sum += v;
    product *= v;
  }
  EXPECT_NEAR(sum.real(), 3.0 * z, 1e-9);
  EXPECT_NEAR(product.real(), z * z * z, 1e-9);
  for (const auto& v : values) EXPECT_NEAR(std::abs(v), z, 1e-4);
}

TEST(Baselines, BadGainsAreRefusedNamingTheKey) {
  CascadePidParams pid;
  pid.rate_p = -1.0;
  try {
    CascadePidController c(pid);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("pid.rate_p"), std::string::npos);
  }
  LinearAdrcParams ladrc;
  ladrc.observer_bandwidth = 0.0;
  EXPECT_THROW(LinearAdrcController c(ladrc), std::invalid_argument);
}

TEST(Baselines, NonFiniteInputsAreRejectedByEveryController) {
  ControllerParams params;
  for (const ControllerKind kind : kControllerKinds) {
    auto c = make_controller(kind, params);
    c->reset(0.0);
    c->step({0.0, 0.0, 0.0});
    EXPECT_TRUE(std::isfinite(c->step({std::nan(""), std::nan(""), std::nan("")})));
    EXPECT_TRUE(c->status().input_rejected);
    EXPECT_TRUE(std::isfinite(c->status().est_angle_rad));
    EXPECT_EQ(c->status().rejected_inputs, 1u);
  }
}

}  // namespace
}  // namespace axisbench::control
