#include "axisbench/config/config.hpp"

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <limits>
#include <map>
#include <sstream>

#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <toml++/toml.h>

#include "axisbench/config/design_check.hpp"
#include "axisbench/platform/files.hpp"

namespace axisbench::bench {
namespace {

// The config key of the RigBusParams field a role-binding conflict blames.
const char* role_binding_key(rigbus::RoleBindingError::Field field) {
  switch (field) {
    case rigbus::RoleBindingError::Field::kImuNodeId:
      return "can.imu_node_id";
    case rigbus::RoleBindingError::Field::kEscNodeIds:
      return "can.esc_node_ids";
    case rigbus::RoleBindingError::Field::kImuUniqueId:
      return "can.imu_unique_id";
    case rigbus::RoleBindingError::Field::kEscUniqueIds:
      return "can.esc_unique_ids";
    case rigbus::RoleBindingError::Field::kAllocationTable:
      return "can.allocation_table";
  }
  return "can.imu_unique_id";
}

struct ConfigKey {
  std::string name;
  std::string allowed;
  double lo = std::numeric_limits<double>::quiet_NaN();  // numbers and integers: the range
  double hi = std::numeric_limits<double>::quiet_NaN();
  std::function<void(const toml::node&)> assign;  // throws ConfigError
  std::function<nlohmann::json()> value;
  std::function<std::string()> toml_value;
  std::string help;  // what the key is, where its name alone could mislead; "" for most keys
  // Set for a key whose value may be derived from another key (an eigenvalue set's other form):
  // true when it is, and then config_to_toml writes it as a comment, not as a key to read back.
  std::function<bool()> derived;
};

ConfigKey with_help(ConfigKey key, std::string help) {
  key.help = std::move(help);
  return key;
}

std::string describe_node(const toml::node& node) {
  std::ostringstream out;
  switch (node.type()) {
    case toml::node_type::string:
      out << "string \"" << *node.value<std::string>() << '"';
      break;
    case toml::node_type::table:
      out << "a table";
      break;
    case toml::node_type::array:
      out << "an array";
      break;
    case toml::node_type::boolean:
      out << "boolean " << (*node.value<bool>() ? "true" : "false");
      break;
    default:
      node.visit([&out](const auto& value) { out << value; });
      break;
  }
  return out.str();
}

std::string range_text(double lo, double hi) { return fmt::format("[{:g}, {:g}]", lo, hi); }

std::optional<double> as_number(const toml::node& node) {
  if (node.is_floating_point() || node.is_integer()) return node.value<double>();
  return std::nullopt;
}

ConfigKey real_key(std::string name, double& target, double lo, double hi) {
  ConfigKey key;
  key.allowed = "a number in " + range_text(lo, hi);
  key.assign = [&target, lo, hi, name, allowed = key.allowed](const toml::node& node) {
    const auto number = as_number(node);
    if (!number) {
      throw ConfigError(name, fmt::format("config key '{}' must be {}, got {}", name, allowed,
                                          describe_node(node)));
    }
    if (!(std::isfinite(*number) && *number >= lo && *number <= hi)) {
      throw ConfigError(name, fmt::format("config key '{}' = {:g} is out of range {}", name,
                                          *number, range_text(lo, hi)));
    }
    target = *number;
  };
  key.value = [&target] { return nlohmann::json(target); };
  key.toml_value = [&target] { return fmt::format("{}", target); };
  key.name = std::move(name);
  key.lo = lo;
  key.hi = hi;
  return key;
}

template <typename Int>
ConfigKey integer_key(std::string name, Int& target, std::int64_t lo, std::int64_t hi) {
  ConfigKey key;
  key.allowed = fmt::format("an integer in [{}, {}]", lo, hi);
  key.assign = [&target, lo, hi, name, allowed = key.allowed](const toml::node& node) {
    if (!node.is_integer()) {
      throw ConfigError(name, fmt::format("config key '{}' must be {}, got {}", name, allowed,
                                          describe_node(node)));
    }
    const std::int64_t v = *node.value<std::int64_t>();
    if (v < lo || v > hi) {
      throw ConfigError(
          name, fmt::format("config key '{}' = {} is out of range [{}, {}]", name, v, lo, hi));
    }
    target = static_cast<Int>(v);
  };
  key.value = [&target] { return nlohmann::json(target); };
  key.toml_value = [&target] { return fmt::format("{}", target); };
  key.name = std::move(name);
  key.lo = static_cast<double>(lo);
  key.hi = static_cast<double>(hi);
  return key;
}

ConfigKey choice_key(std::string name, std::string& target, std::vector<std::string> choices) {
  ConfigKey key;
  std::string list;
  for (const auto& c : choices) list += (list.empty() ? "" : ", ") + c;
  key.allowed = "one of: " + list;
  key.assign = [&target, choices, name, allowed = key.allowed](const toml::node& node) {
    const auto text = node.value<std::string>();
    if (!node.is_string() || !text) {
      throw ConfigError(name, fmt::format("config key '{}' must be {}, got {}", name, allowed,
                                          describe_node(node)));
    }
    if (std::find(choices.begin(), choices.end(), *text) == choices.end()) {
      throw ConfigError(name,
                        fmt::format("config key '{}' = '{}' is not {}", name, *text, allowed));
    }
    target = *text;
  };
  key.value = [&target] { return nlohmann::json(target); };
  key.toml_value = [&target] { return fmt::format("\"{}\"", target); };
  key.name = std::move(name);
  return key;
}

template <std::size_t N>
ConfigKey real_array_key(std::string name, std::array<double, N>& target, double lo, double hi,
                         bool open_interval, const char* note = "") {
  ConfigKey key;
  const std::string interval =
      open_interval ? fmt::format("({:g}, {:g})", lo, hi) : range_text(lo, hi);
  key.allowed = fmt::format("an array of {} numbers in {}{}", N, interval, note);
  key.assign = [&target, lo, hi, open_interval, name,
                allowed = key.allowed](const toml::node& node) {
    const toml::array* array = node.as_array();
    if (array == nullptr) {
      throw ConfigError(name, fmt::format("config key '{}' must be {}, got {}", name, allowed,
                                          describe_node(node)));
    }
    if (array->size() != N) {
      throw ConfigError(name, fmt::format("config key '{}' needs {} numbers, got an array of {}; "
                                          "it must be {}",
                                          name, N, array->size(), allowed));
    }
    std::array<double, N> values{};
    for (std::size_t i = 0; i < N; ++i) {
      const auto number = as_number(*array->get(i));
      const bool inside =
          number && std::isfinite(*number) &&
          (open_interval ? (*number > lo && *number < hi) : (*number >= lo && *number <= hi));
      if (!inside) {
        throw ConfigError(name, fmt::format("config key '{}': element {} is {}; must be {}", name,
                                            i, describe_node(*array->get(i)), allowed));
      }
      values[i] = *number;
    }
    target = values;
  };
  key.value = [&target] { return nlohmann::json(target); };
  key.toml_value = [&target] { return fmt::format("[{}]", fmt::join(target, ", ")); };
  key.name = std::move(name);
  return key;
}

// The two keys of one loop's eigenvalues: `control.<loop>_bandwidth` (rad/s) and
// `control.<loop>_gamma` (per step). Assigning either sets the form; each shows the other's
// value derived at the configured step.
template <std::size_t N>
void add_eigenvalue_keys(std::vector<ConfigKey>& k, const std::string& loop, Eigenvalues<N>& ev,
                         const double& step_s) {
  constexpr const char* kGammaNote =
      " (complementary eigenvalues: 1 - gamma strictly inside the unit circle)";
  ConfigKey bandwidth =
      real_array_key("control." + loop + "_bandwidth", ev.bandwidth_rad_s, 0.0, 1e4, true);
  bandwidth.assign = [inner = bandwidth.assign, &ev](const toml::node& node) {
    inner(node);
    ev.form = EigenvalueForm::kBandwidth;
  };
  bandwidth.value = [&ev, &step_s] {
    nlohmann::json out = nlohmann::json::array();
    for (double w : ev.bandwidths(step_s))
      out.push_back(std::isfinite(w) ? nlohmann::json(w) : nullptr);
    return out;
  };
  // A gamma in (1, 2) is a negative eigenvalue 1 - gamma: no real bandwidth gives it (only a
  // printed comment shows a derived value, so "none" and the reason are said in words).
  bandwidth.toml_value = [&ev, &step_s] {
    std::vector<std::string> words;
    bool none = false;
    for (double w : ev.bandwidths(step_s)) {
      none = none || !std::isfinite(w);
      words.push_back(std::isfinite(w) ? fmt::format("{}", w) : std::string("none"));
    }
    return fmt::format("[{}]{}", fmt::join(words, ", "),
                       none ? " (none: a gamma in (1, 2), a negative eigenvalue 1 - gamma, has no "
                              "real bandwidth)"
                            : "");
  };
  bandwidth.derived = [&ev] { return ev.form != EigenvalueForm::kBandwidth; };
  bandwidth.help = fmt::format(
      "The {} loop's eigenvalues as continuous-time bandwidths, rad/s: gamma = 1 - exp(-w "
      "control.step_s), so the loop is the same at any step (default: Table 1's gammas at "
      "20 ms). Give this or control.{}_gamma, not both.",
      loop, loop);
  ConfigKey gamma =
      real_array_key("control." + loop + "_gamma", ev.gamma, 0.0, 2.0, true, kGammaNote);
  gamma.assign = [inner = gamma.assign, &ev](const toml::node& node) {
    inner(node);
    ev.form = EigenvalueForm::kPerStep;
  };
  gamma.value = [&ev, &step_s] { return nlohmann::json(ev.gammas(step_s)); };
  gamma.toml_value = [&ev, &step_s] {
    return fmt::format("[{}]", fmt::join(ev.gammas(step_s), ", "));
  };
  gamma.derived = [&ev] { return ev.form != EigenvalueForm::kPerStep; };
  gamma.help = fmt::format(
      "The {} loop's eigenvalues per step (paper Table 1's form): they describe a different "
      "loop at another control.step_s. Give this or control.{}_bandwidth, not both; when "
      "not given, derived from the bandwidths.",
      loop, loop);
  k.push_back(std::move(bandwidth));
  k.push_back(std::move(gamma));
}

ConfigKey bool_key(std::string name, bool& target) {
  ConfigKey key;
  key.allowed = "true or false";
  key.assign = [&target, name](const toml::node& node) {
    if (!node.is_boolean()) {
      throw ConfigError(name, fmt::format("config key '{}' must be true or false, got {}", name,
                                          describe_node(node)));
    }
    target = *node.value<bool>();
  };
  key.value = [&target] { return nlohmann::json(target); };
  key.toml_value = [&target] { return std::string(target ? "true" : "false"); };
  key.name = std::move(name);
  return key;
}

ConfigKey text_key(std::string name, std::string& target) {
  ConfigKey key;
  key.allowed = "a string";
  key.assign = [&target, name](const toml::node& node) {
    if (!node.is_string()) {
      throw ConfigError(
          name, fmt::format("config key '{}' must be a string, got {}", name, describe_node(node)));
    }
    target = *node.value<std::string>();
  };
  key.value = [&target] { return nlohmann::json(target); };
  key.toml_value = [&target] { return nlohmann::json(target).dump(); };
  key.name = std::move(name);
  return key;
}

ConfigKey integer_array_key(std::string name, std::vector<std::int64_t>& target, std::int64_t lo,
                            std::int64_t hi, std::size_t max_count) {
  ConfigKey key;
  key.allowed = fmt::format("an array of 1 to {} integers in [{}, {}]", max_count, lo, hi);
  key.assign = [&target, lo, hi, max_count, name, allowed = key.allowed](const toml::node& node) {
    const toml::array* array = node.as_array();
    if (array == nullptr) {
      throw ConfigError(name, fmt::format("config key '{}' must be {}, got {}", name, allowed,
                                          describe_node(node)));
    }
    if (array->empty() || array->size() > max_count) {
      throw ConfigError(name, fmt::format("config key '{}' needs 1 to {} integers, got an array "
                                          "of {}; it must be {}",
                                          name, max_count, array->size(), allowed));
    }
    std::vector<std::int64_t> values;
    for (std::size_t i = 0; i < array->size(); ++i) {
      const auto* element = array->get(i);
      if (!element->is_integer() || *element->value<std::int64_t>() < lo ||
          *element->value<std::int64_t>() > hi) {
        throw ConfigError(name, fmt::format("config key '{}': element {} is {}; must be {}", name,
                                            i, describe_node(*element), allowed));
      }
      values.push_back(*element->value<std::int64_t>());
    }
    target = values;
  };
  key.value = [&target] { return nlohmann::json(target); };
  key.toml_value = [&target] { return fmt::format("[{}]", fmt::join(target, ", ")); };
  key.name = std::move(name);
  return key;
}

// A unique ID: "" (not bound) or 32 hex digits.
void check_unique_id_text(const std::string& name, const std::string& text, const char* which) {
  if (!text.empty() && !rigbus::parse_unique_id(text)) {
    throw ConfigError(name, fmt::format("config key '{}'{}: \"{}\" is not a unique ID; must be "
                                        "\"\" (bound by node ID only) or 32 hex digits",
                                        name, which, text));
  }
}

ConfigKey unique_id_key(std::string name, std::string& target) {
  ConfigKey key = text_key(name, target);
  key.allowed = "a string: \"\" or a unique ID of 32 hex digits";
  key.assign = [&target, name](const toml::node& node) {
    if (!node.is_string()) {
      throw ConfigError(
          name, fmt::format("config key '{}' must be a string, got {}", name, describe_node(node)));
    }
    const std::string text = *node.value<std::string>();
    check_unique_id_text(name, text, "");
    target = text;
  };
  return key;
}

ConfigKey unique_id_array_key(std::string name, std::vector<std::string>& target,
                              std::size_t max_count) {
  ConfigKey key;
  key.allowed = fmt::format(
      "a string list of 0 to {} entries, each \"\" or a unique ID of 32 hex digits", max_count);
  key.assign = [&target, max_count, name, allowed = key.allowed](const toml::node& node) {
    const toml::array* array = node.as_array();
    if (array == nullptr || array->size() > max_count) {
      throw ConfigError(name, fmt::format("config key '{}' must be {}, got {}", name, allowed,
                                          describe_node(node)));
    }
    std::vector<std::string> values;
    for (std::size_t i = 0; i < array->size(); ++i) {
      const auto* element = array->get(i);
      if (!element->is_string()) {
        throw ConfigError(name, fmt::format("config key '{}': element {} is {}; must be {}", name,
                                            i, describe_node(*element), allowed));
      }
      values.push_back(*element->value<std::string>());
      check_unique_id_text(name, values.back(), fmt::format(" element {}", i).c_str());
    }
    target = values;
  };
  key.value = [&target] { return nlohmann::json(target); };
  key.toml_value = [&target] { return nlohmann::json(target).dump(); };
  key.name = std::move(name);
  return key;
}

// true, false, or an array of 1..max_count booleans (one per motor).
ConfigKey bool_or_bool_array_key(std::string name, std::vector<std::uint8_t>& target,
                                 std::size_t max_count) {
  ConfigKey key;
  key.allowed =
      fmt::format("true or false, or a list of 1 to {} booleans (one per ESC)", max_count);
  key.assign = [&target, max_count, name, allowed = key.allowed](const toml::node& node) {
    if (node.is_boolean()) {
      target = {static_cast<std::uint8_t>(*node.value<bool>() ? 1 : 0)};
      return;
    }
    const toml::array* array = node.as_array();
    if (array == nullptr || array->empty() || array->size() > max_count) {
      throw ConfigError(name, fmt::format("config key '{}' must be {}, got {}", name, allowed,
                                          describe_node(node)));
    }
    std::vector<std::uint8_t> values;
    for (std::size_t i = 0; i < array->size(); ++i) {
      if (!array->get(i)->is_boolean()) {
        throw ConfigError(name, fmt::format("config key '{}': element {} is {}; must be {}", name,
                                            i, describe_node(*array->get(i)), allowed));
      }
      values.push_back(static_cast<std::uint8_t>(*array->get(i)->value<bool>() ? 1 : 0));
    }
    target = values;
  };
  key.value = [&target] {
    if (target.size() == 1) return nlohmann::json(target[0] != 0);
    nlohmann::json list = nlohmann::json::array();
    for (std::uint8_t b : target) list.push_back(b != 0);
    return list;
  };
  key.toml_value = [&target] {
    if (target.size() == 1) return std::string(target[0] ? "true" : "false");
    std::vector<std::string> words;
    for (std::uint8_t b : target) words.emplace_back(b != 0 ? "true" : "false");
    return fmt::format("[{}]", fmt::join(words, ", "));
  };
  key.name = std::move(name);
  return key;
}

std::vector<ConfigKey> config_keys(Config& c) {
  std::vector<ConfigKey> k;
  // [control]: the controller's internal model and gains.
  k.push_back(choice_key("control.controller", c.control.controller, control::controller_names()));
  k.push_back(real_key("control.step_s", c.control.step_s, 0.001, 0.1));
  k.push_back(real_key("control.actuator_pole", c.control.actuator_pole, 0.5, 500.0));
  k.push_back(real_key("control.inertia", c.control.inertia, 1e-3, 10.0));
  k.push_back(real_key("control.torque_limit_nm", c.control.torque_limit_nm, 0.01, 20.0));
  // Complementary eigenvalues gamma = 1 - lambda: inside (0, 2) the eigenvalue is strictly inside
  // the unit circle; a bandwidth w > 0 gives gamma = 1 - exp(-w T) in (0, 1).
  add_eigenvalue_keys(k, "guidance", c.control.guidance, c.control.step_s);
  add_eigenvalue_keys(k, "feedback", c.control.feedback, c.control.step_s);
  add_eigenvalue_keys(k, "predictor", c.control.predictor, c.control.step_s);
  k.push_back(choice_key("control.known_torque", c.control.known_torque, {"none", "pendulum"}));
  k.push_back(real_key("control.pendulum_mgl_nm", c.control.pendulum_mgl_nm, -50.0, 50.0));
  k.push_back(with_help(
      choice_key("control.internal_model", c.control.internal_model, {"paper", "exact"}),
      "ADRC-EMC's state predictor: 'paper' runs eq. 14 as written (Euler forward), 'exact' the "
      "zero-order-hold discretisation of the same rig model (docs/design.md)."));
  k.push_back(with_help(
      choice_key("control.predictor_design", c.control.predictor_design, {"eigenvalues", "kalman"}),
      "Beyond the paper: ADRC-EMC's predictor gains placed at control.predictor_* "
      "('eigenvalues', Table 1) or the steady-state Kalman gains of its internal model for "
      "torque steps and drifts of control.kalman_*_bandwidth against the gyro's white noise "
      "('kalman', docs/design.md)."));
  k.push_back(with_help(
      real_key("control.kalman_step_bandwidth", c.control.kalman_step_bandwidth, 0.0, 500.0),
      "Kalman predictor: bandwidth of torque steps (the disturbance as a random "
      "walk), rad/s: where their spectrum meets the gyro noise. 0: none."));
  k.push_back(with_help(
      real_key("control.kalman_ramp_bandwidth", c.control.kalman_ramp_bandwidth, 0.01, 500.0),
      "Kalman predictor: bandwidth of torque drifts (the disturbance's rate as a "
      "random walk), rad/s."));
  k.push_back(with_help(real_key("control.rejection_lead", c.control.rejection_lead, 0.0, 1.0),
                        "Beyond the paper: weight of the disturbance increment's lead xd2 / beta "
                        "in ADRC-EMC's rejection term (1: eq. 15; it carries a fast predictor's "
                        "gyro noise)."));
  k.push_back(
      with_help(real_key("control.command_filter_hz", c.control.command_filter_hz, 0.0, 500.0),
                "Beyond the paper: first-order low-pass on ADRC-EMC's command, Hz (0: none; "
                "below half the control rate)."));
  k.push_back(with_help(bool_key("control.angle_aiding", c.control.angle_aiding),
                        "Beyond the paper (off = eq. 14): ADRC-EMC's angle estimate pulled toward "
                        "the accelerometer angle (lever-arm term removed) at "
                        "control.angle_aiding_crossover_hz, so gyro bias cannot make it drift."));
  k.push_back(with_help(real_key("control.angle_aiding_crossover_hz",
                                 c.control.angle_aiding_crossover_hz, 0.001, 1.0),
                        "Crossover of the angle aiding, Hz: below it the accelerometer sets the "
                        "angle, above it the gyro (vibration rejected)."));
  // [design]: minimum stability margins and the timing they are computed with.
  k.push_back(with_help(real_key("design.min_gain_margin", c.design.min_gain_margin, 0.0, 100.0),
                        "Smallest accepted gain margin (a factor; 2 = 6 dB); 0 turns it off. "
                        "Enforced by axisbench design and tune's pre-check; by run and simulate "
                        "only with design.enforce_margins."));
  k.push_back(
      with_help(real_key("design.min_phase_margin_deg", c.design.min_phase_margin_deg, 0.0, 90.0),
                "Smallest accepted phase margin, degrees; 0 turns it off. Enforced as "
                "design.min_gain_margin is."));
  k.push_back(with_help(bool_key("design.enforce_margins", c.design.enforce_margins),
                        "true: every command refuses a config whose controller is below "
                        "design.min_*; false: run and simulate only warn."));
  k.push_back(with_help(real_key("design.command_delay_s", c.design.command_delay_s, 0.0, 0.1),
                        "Latency from the control tick to the actuator (plus the IMU sample's "
                        "age) that the margins assume, s."));
  // [pid]: the PX4-style cascade baseline.
  k.push_back(real_key("pid.angle_p", c.pid.angle_p, 0.0, 100.0));
  k.push_back(real_key("pid.rate_p", c.pid.rate_p, 0.0, 20.0));
  k.push_back(real_key("pid.rate_i", c.pid.rate_i, 0.0, 100.0));
  k.push_back(real_key("pid.rate_d", c.pid.rate_d, 0.0, 2.0));
  k.push_back(real_key("pid.integrator_limit_nm", c.pid.integrator_limit_nm, 0.0, 20.0));
  k.push_back(real_key("pid.d_cutoff_hz", c.pid.d_cutoff_hz, 0.1, 500.0));
  // [ladrc]: the linear ADRC baseline.
  k.push_back(real_key("ladrc.controller_bandwidth", c.ladrc.controller_bandwidth, 0.1, 200.0));
  k.push_back(real_key("ladrc.observer_bandwidth", c.ladrc.observer_bandwidth, 0.1, 2000.0));
  k.push_back(with_help(real_key("ladrc.actuator_speedup", c.ladrc.actuator_speedup, 0.0, 50.0),
                        "0: the ESO takes the command as the torque (Herbst's LADRC); > 0: it "
                        "models the actuator lag (control.actuator_pole) and drives the modelled "
                        "torque with a pole this many times faster."));
  // [mixer] and [esc]: torque to motor commands (shared by the bench and the emulated ESCs).
  k.push_back(choice_key("mixer.geometry", c.mixer.geometry, {"plus", "x"}));
  k.push_back(real_key("mixer.inter_axis_m", c.mixer.inter_axis_m, 0.05, 5.0));
  k.push_back(real_key("mixer.base_thrust_n", c.mixer.base_thrust_n, 0.0, 200.0));
  k.push_back(real_key("esc.max_thrust_n", c.esc.max_thrust_n, 0.1, 200.0));
  k.push_back(real_key("esc.quadratic_fraction", c.esc.quadratic_fraction, 0.0, 1.0));
  k.push_back(integer_key("esc.command_bits", c.esc.command_bits, 4, 13));
  k.push_back(with_help(
      bool_or_bool_array_key("esc.telemetry", c.esc.telemetry, devices::kMaxMotors),
      "Whether each ESC sends esc.Status (one value: every ESC). Pre-arm and the armed monitors "
      "want Status from an ESC with telemetry; an ESC without it is live by its NodeStatus "
      "(AP_Periph sends Status only with ESC telemetry)."));
  // [rig]: the emulated rig's physics (the truth the controller's model is compared with).
  k.push_back(real_key("rig.inertia", c.rig.inertia, 1e-3, 10.0));
  k.push_back(real_key("rig.actuator_pole", c.rig.actuator_pole, 0.5, 500.0));
  k.push_back(real_key("rig.mass_kg", c.rig.mass_kg, 0.01, 100.0));
  k.push_back(real_key("rig.cog_offset_m", c.rig.cog_offset_m, -0.5, 0.5));
  k.push_back(real_key("rig.viscous_friction", c.rig.viscous_friction, 0.0, 10.0));
  k.push_back(real_key("rig.coulomb_friction_nm", c.rig.coulomb_friction_nm, 0.0, 10.0));
  k.push_back(real_key("rig.imbalance_nm", c.rig.imbalance_nm, -20.0, 20.0));
  k.push_back(real_key("rig.stop_angle_rad", c.rig.stop_angle_rad, 0.05, 3.1));
  k.push_back(real_key("rig.plant_step_s", c.rig.plant_step_s, 1e-5, 0.01));
  k.push_back(real_key("rig.initial_angle_rad", c.rig.initial_angle_rad, -3.1, 3.1));
  k.push_back(real_key("rig.lock_release_fraction", c.rig_lock_release_fraction, 0.0, 1.0));
  // [imu]
  k.push_back(real_key("imu.rate_hz", c.imu.rate_hz, 10.0, 4000.0));
  k.push_back(choice_key("imu.axis", c.imu_axis, {"x", "-x", "y", "-y"}));
  k.push_back(real_key("imu.gyro_noise_density", c.imu.gyro_noise_density, 0.0, 0.1));
  k.push_back(real_key("imu.gyro_bias_rad_s", c.imu.gyro_bias_rad_s, -1.0, 1.0));
  k.push_back(real_key("imu.gyro_bias_walk", c.imu.gyro_bias_walk, 0.0, 0.01));
  k.push_back(real_key("imu.accel_noise_density", c.imu.accel_noise_density, 0.0, 1.0));
  k.push_back(real_key("imu.lever_arm_m", c.imu.lever_arm_m, -1.0, 1.0));
  k.push_back(real_key("imu.vibration_mps2", c.imu.vibration_mps2, 0.0, 50.0));
  k.push_back(real_key("imu.vibration_hz", c.imu.vibration_hz, 0.0, 2000.0));
  // [can]: the rig's DroneCAN bus.
  k.push_back(integer_key("can.bench_node_id", c.can.bench_node_id, 1, 127));
  k.push_back(integer_key("can.imu_node_id", c.can.imu_node_id, 1, 127));
  k.push_back(with_help(
      integer_array_key("can.esc_node_ids", c.can.esc_node_ids, 1, 127, 4),
      "Node ID of each motor's ESC; an ID may repeat (one board carrying several ESC indices, "
      "as an AP_Periph ESC node)."));
  k.push_back(integer_array_key("can.esc_indices", c.can.esc_indices, 0, 19, 4));
  k.push_back(integer_key("can.id_raw_command", c.can.id_raw_command, 0, 65535));
  k.push_back(integer_key("can.id_esc_status", c.can.id_esc_status, 0, 65535));
  k.push_back(integer_key("can.id_raw_imu", c.can.id_raw_imu, 0, 65535));
  k.push_back(integer_key("can.id_node_status", c.can.id_node_status, 0, 65535));
  k.push_back(integer_key("can.priority_raw_command", c.can.priority_raw_command, 0, 31));
  k.push_back(integer_key("can.priority_raw_imu", c.can.priority_raw_imu, 0, 31));
  k.push_back(integer_key("can.priority_esc_status", c.can.priority_esc_status, 0, 31));
  k.push_back(integer_key("can.priority_node_status", c.can.priority_node_status, 0, 31));
  k.push_back(
      with_help(integer_key("can.priority_arming", c.can.priority_arming, 0, 31),
                "Priority of the bench's ArmingStatus (1100) and SafetyState (20000) messages."));
  k.push_back(real_key("can.esc_status_hz", c.can.esc_status_hz, 1.0, 1000.0));
  k.push_back(real_key("can.node_status_hz", c.can.node_status_hz, 0.1, 100.0));
  k.push_back(with_help(
      real_key("can.arming_state_hz", c.can.arming_state_hz, 0.5, 50.0),
      "How often the bench repeats ArmingStatus and SafetyState (also sent on every change): "
      "FULLY_ARMED / SAFETY_OFF from spool-up to the end of spool-down of an armed session, "
      "DISARMED / SAFETY_ON otherwise. ESC firmware (AM32, AP_Periph) holds zero without them."));
  k.push_back(with_help(
      real_key("can.esc_command_timeout_s", c.can.esc_command_timeout_s, 0.005, 5.0),
      "The ESC firmware's own command watchdog (AP_Periph ESC_CMD_TIMO): an ESC that hears no "
      "RawCommand for this long stops its motor; the emulated ESCs apply it. Not the bench's "
      "monitor: that is safety.esc_silence_timeout_s."));
  k.push_back(real_key("can.tx_retry_budget_s", c.can.tx_retry_budget_s, 0.0, 0.01));
  k.push_back(with_help(
      integer_key("can.bitrate", c.can.bitrate, kCanBitrateMin, kCanBitrateMax),
      "The bus's bitrate, bit/s (classic CAN). Before a session on --can the interface's bit "
      "timing (rtnetlink) must match it, or the session is refused with the `ip link` command "
      "that sets it; vcan has none and is accepted as virtual."));
  k.push_back(with_help(bool_key("can.allocator", c.can.allocator),
                        "Run the dynamic node-ID allocator (DroneCAN's centralized allocator, "
                        "as pydronecan's): nodes with CAN_NODE 0 (AP_Periph's and AM32's "
                        "default) get their ID from the bench."));
  k.push_back(with_help(text_key("can.allocation_table", c.can.allocation_table),
                        "The allocator's table file ([[node]] unique_id, node_id), so a node "
                        "gets the same ID every time; \"\" keeps it in memory only. Read at "
                        "start, written after a session that changed it."));
  k.push_back(with_help(unique_id_key("can.imu_unique_id", c.can.imu_unique_id),
                        "Binds the IMU role to a node by its unique ID: the allocator grants "
                        "can.imu_node_id to it. \"\": bound by node ID only."));
  k.push_back(with_help(
      unique_id_array_key("can.esc_unique_ids", c.can.esc_unique_ids, devices::kMaxMotors),
      "Binds each ESC role to a node by unique ID (one per ESC, \"\" entries allowed; empty: "
      "none): the allocator grants that ESC's can.esc_node_ids entry to it."));
  // [emulator]: the emulated rig's nodes (built-in target and plant-emulator).
  k.push_back(with_help(
      choice_key("emulator.profile", c.emulator.profile, {"static", "ap_periph", "am32"}),
      "How the emulated rig's nodes behave (docs/emulator.md): 'static' the configured node IDs "
      "and ESCs that spin on any RawCommand; 'ap_periph' ArduPilot AP_Periph firmware (an IMU "
      "board and one ESC board for every motor, node IDs by allocation, outputs off until "
      "SafetyState SAFETY_OFF); 'am32' AM32 firmware (one ESC node per motor, by allocation, "
      "driven only while ArmingStatus says FULLY_ARMED and after 1 s of zero input)."));
  k.push_back(with_help(bool_key("emulator.esc_telemetry", c.emulator.esc_telemetry),
                        "ap_periph: the ESC board has ESC telemetry and sends esc.Status (at its "
                        "ESC_TELEM_RATE, while commanded); false: it sends none. AM32 always "
                        "sends it (TELEM_RATE)."));
  k.push_back(with_help(text_key("emulator.state_file", c.emulator.state_file),
                        "The built-in emulator's saved node parameters (what ExecuteOpcode save "
                        "or an AP_Periph set stored), kept in this file across sessions and "
                        "commands, as plant-emulator --state FILE; \"\": in memory only."));
  // [session]
  k.push_back(real_key("session.calibration_s", c.session.calibration_s, 0.2, 60.0));
  k.push_back(real_key("session.spool_up_s", c.session.spool_up_s, 0.0, 30.0));
  k.push_back(real_key("session.spool_down_s", c.session.spool_down_s, 0.0, 30.0));
  k.push_back(integer_key("session.seed", c.session.seed, 0, std::int64_t{1} << 53));
  k.push_back(text_key("session.calibration_file", c.session.calibration_file));
  k.push_back(real_key("session.zero_hold_s", c.session.zero_hold_s, 0.05, 10.0));
  k.push_back(with_help(real_key("session.status_line_hz", c.session.status_line_hz, 0.1, 50.0),
                        "How often the live status line on the console is redrawn (a terminal; "
                        "a pipe gets one line a second). No bus message: the ESC Status and "
                        "NodeStatus rates are can.esc_status_hz and can.node_status_hz."));
  k.push_back(with_help(
      real_key("session.wake_ahead_s", c.session.wake_ahead_s, 0.0, 0.005),
      "Real clock only: the loop asks to be woken this long before each step's deadline and "
      "spins on the clock to it, so the kernel's wake-up latency is paid before the deadline "
      "(the step then starts on time unless the wake-up was later than this), at the price of "
      "up to this much of the loop's CPU every step. At most half of control.step_s; 0: sleep "
      "to the deadline (cyclictest's way). docs/performance.md has the figures."));
  // [identify]
  k.push_back(text_key("identify.excitation", c.identify.excitation));
  k.push_back(real_key("identify.duration_s", c.identify.duration_s, 2.0, 3600.0));
  k.push_back(real_key("identify.settle_s", c.identify.settle_s, 0.0, 60.0));
  k.push_back(
      real_key("identify.max_amplitude_fraction", c.identify.max_amplitude_fraction, 0.01, 1.0));
  k.push_back(choice_key("identify.pendulum", c.identify_pendulum_text, {"no", "yes"}));
  k.push_back(text_key("identify.manoeuvre", c.identify.manoeuvre));
  // [safety]: pre-arm checks and the monitors while armed.
  k.push_back(real_key("safety.checks_timeout_s", c.safety.checks_timeout_s, 0.1, 60.0));
  k.push_back(real_key("safety.imu_min_rate_fraction", c.safety.imu_min_rate_fraction, 0.1, 1.0));
  k.push_back(
      real_key("safety.still_rate_limit_rad_s", c.safety.still_rate_limit_rad_s, 1e-4, 1.0));
  k.push_back(with_help(
      real_key("safety.gyro_bias_limit_rad_s", c.safety.gyro_bias_limit_rad_s, 1e-3, 10.0),
      "Calibration refuses a gyro bias beyond this (a turning rig or a broken sensor): 0.35 "
      "rad/s is the widest zero-rate offset of common MEMS gyros (MPU-6000, +-20 deg/s)."));
  k.push_back(with_help(
      real_key("safety.imu_silence_timeout_s", c.safety.imu_silence_timeout_s, 0.002, 5.0),
      "The bench's IMU-silence monitor: armed, the session aborts when no RawIMU has arrived "
      "for this long."));
  k.push_back(integer_key("safety.imu_stuck_samples", c.safety.imu_stuck_samples, 2, 100000));
  k.push_back(with_help(
      real_key("safety.esc_silence_timeout_s", c.safety.esc_silence_timeout_s, 0.005, 5.0),
      "The bench's ESC-silence monitor: armed, the session aborts when an ESC has sent no "
      "Status for this long. Not the ESC's own watchdog: that is can.esc_command_timeout_s."));
  k.push_back(with_help(
      real_key("safety.node_silence_timeout_s", c.safety.node_silence_timeout_s, 1.1, 10.0),
      "Pre-arm and armed: an ESC without telemetry (esc.telemetry false) is live while its "
      "NodeStatus is younger than this (DSDL's offline timeout: 3 s)."));
  k.push_back(with_help(
      real_key("safety.esc_spin_min_throttle", c.safety.esc_spin_min_throttle, 0.01, 1.0),
      "The ESC-refuses-to-spin monitor: armed, an ESC with telemetry commanded at least this "
      "throttle fraction but reporting at most safety.esc_spin_min_rpm for "
      "safety.esc_spin_timeout_s aborts."));
  k.push_back(with_help(
      real_key("safety.esc_spin_timeout_s", c.safety.esc_spin_timeout_s, 0.05, 10.0),
      "How long an ESC may report no speed while commanded (see safety.esc_spin_min_throttle), "
      "s."));
  k.push_back(with_help(
      real_key("safety.esc_spin_min_rpm", c.safety.esc_spin_min_rpm, 0.0, 5000.0),
      "The ESC-refuses-to-spin monitor's floor: an ESC reporting |rpm| at or below this is not "
      "spinning (telemetry noise, a creeping rotor); 0: only exactly 0 rpm."));
  k.push_back(real_key("safety.tilt_limit_rad", c.safety.tilt_limit_rad, 0.01, 1.5));
  k.push_back(
      real_key("safety.tracking_error_limit_rad", c.safety.tracking_error_limit_rad, 0.001, 1.5));
  k.push_back(real_key("safety.overrun_late_us", c.safety.overrun_late_us, 0.0, 1e6));
  k.push_back(with_help(
      real_key("safety.drift_time_constant_s", c.safety.drift_time_constant_s, 0.1, 600.0),
      "Drift watch: time constant of the low-pass filter on (estimate - accelerometer angle) in "
      "closed loop, s."));
  k.push_back(with_help(
      real_key("safety.drift_limit_rad", c.safety.drift_limit_rad, 0.0, 1.5),
      "Drift watch: the session aborts when the filtered |estimate - accelerometer angle| "
      "exceeds this (a warning in the log and on the status line at half); 0 turns it off. The "
      "estimate integrates the gyro alone (paper eq. 14): a residual gyro bias drifts it."));
  k.push_back(with_help(
      real_key("safety.overrun_budget_s", c.safety.overrun_budget_s, 0.001, 100.0),
      "Armed, the session aborts when loop overruns in a row last longer than this (counted in "
      "steps: more than round(budget / control.step_s), at least 1). Replaces "
      "safety.max_consecutive_overruns (steps)."));
  k.push_back(
      with_help(real_key("safety.tx_failure_budget_s", c.safety.tx_failure_budget_s, 0.001, 60.0),
                "Armed, the session aborts when RawCommand fails to go out for this long in a row "
                "(round(budget / control.step_s) steps, at least 1). Replaces "
                "safety.max_consecutive_tx_failures (steps)."));
  return k;
}

std::string section_keys(const std::vector<ConfigKey>& keys, const std::string& section) {
  std::string list;
  for (const auto& key : keys) {
    if (key.name.rfind(section + ".", 0) == 0) list += (list.empty() ? "" : ", ") + key.name;
  }
  return list;
}

[[noreturn]] void unknown_key(const std::vector<ConfigKey>& keys, const std::string& name) {
  const auto dot = name.find('.');
  const std::string section = dot == std::string::npos ? name : name.substr(0, dot);
  const std::string known = section_keys(keys, section);
  if (known.empty()) {
    std::string sections;
    for (const char* s : {"control", "design", "pid", "ladrc", "mixer", "esc", "rig", "imu", "can",
                          "emulator", "session", "identify", "safety"}) {
      sections += (sections.empty() ? "" : ", ") + std::string(s);
    }
    throw ConfigError(name, fmt::format("unknown config key '{}': no section [{}] (sections: {})",
                                        name, section, sections));
  }
  throw ConfigError(name,
                    fmt::format("unknown config key '{}'; keys in [{}]: {}", name, section, known));
}

ConfigKey& find_key(std::vector<ConfigKey>& keys, const std::string& name) {
  for (auto& key : keys) {
    if (key.name == name) return key;
  }
  unknown_key(keys, name);
}

// The key's current name: `name` itself, or the new name of an old one.
std::string current_name(const std::string& name) {
  for (const auto& renamed : renamed_config_keys()) {
    if (name == renamed.old_name) return renamed.new_name;
  }
  return name;
}

// Keys that counted control steps, removed for a key in seconds: the old name is refused (not
// read with a warning as a renamed key is), since its value means something else at another step.
struct StepCountedKey {
  const char* old_name;
  const char* new_name;
};
constexpr std::array<StepCountedKey, 2> kStepCountedKeys{{
    {"safety.max_consecutive_overruns", "safety.overrun_budget_s"},
    {"safety.max_consecutive_tx_failures", "safety.tx_failure_budget_s"},
}};

// Throws for a removed step-counted key, naming the new key and the value that keeps the same
// time at the step configured so far (`config`: what was read before this key).
void refuse_step_counted(const Config& config, const std::string& name, const toml::node& node) {
  for (const auto& key : kStepCountedKeys) {
    if (name != key.old_name) continue;
    const auto steps = as_number(node);
    const double step_s = config.control.step_s;
    const std::string equivalent =
        steps ? fmt::format("; {:g} steps at control.step_s = {:g} s is {} = {:g}", *steps, step_s,
                            key.new_name, *steps * step_s)
              : "";
    throw ConfigError(name, fmt::format("config key '{}' (a count of control steps) is gone: "
                                        "give '{}', in seconds, the same at any control.step_s{}",
                                        name, key.new_name, equivalent));
  }
}

// The other form of an eigenvalue set's key (control.guidance_gamma <-> _bandwidth), or "".
std::string other_eigenvalue_form(const std::string& name) {
  for (const char* loop : {"guidance", "feedback", "predictor"}) {
    const std::string bandwidth = fmt::format("control.{}_bandwidth", loop);
    const std::string gamma = fmt::format("control.{}_gamma", loop);
    if (name == bandwidth) return gamma;
    if (name == gamma) return bandwidth;
  }
  return "";
}

[[noreturn]] void refuse_both_forms(const std::string& where, const std::string& first,
                                    const std::string& second) {
  throw ConfigError(second, fmt::format("{}config keys '{}' and '{}' give the same eigenvalues in "
                                        "two forms (rad/s and per step): give only one",
                                        where, first, second));
}

void add_warning(Config& config, std::string text) {
  if (std::find(config.warnings.begin(), config.warnings.end(), text) == config.warnings.end())
    config.warnings.push_back(std::move(text));
}

// `where` is the source ("bench.toml:9" or "--set can.esc_timeout_s=0.5").
void warn_old_name(Config& config, const std::string& where, const std::string& old_name) {
  add_warning(config, fmt::format("{}: config key '{}' is an old name: it is now '{}' (the old "
                                  "name still works, with this warning)",
                                  where, old_name, current_name(old_name)));
}

[[noreturn]] void refuse_both_names(const std::string& where, const std::string& first,
                                    const std::string& second) {
  const std::string key = current_name(first);
  const std::string& old_name = first == key ? second : first;
  throw ConfigError(key,
                    fmt::format("{}config keys '{}' and '{}' are the same key ('{}' is the old "
                                "name of '{}'): give only '{}'",
                                where, first, second, old_name, key, key));
}

// Re-throws an error about the key `name` was read as, saying which name was given.
[[noreturn]] void rethrow_as_given(const ConfigError& error, const std::string& name) {
  if (name == current_name(name)) throw error;
  throw ConfigError(error.key(),
                    fmt::format("{} (given as its old name '{}')", error.what(), name));
}

// `given`: the name each key was given by in this file, to refuse an old and new name together.
void assign_table(Config& config, std::vector<ConfigKey>& keys, const toml::table& table,
                  const std::string& prefix, const std::string& source_name,
                  std::map<std::string, std::string>& given) {
  for (const auto& [raw_key, node] : table) {
    const std::string name =
        prefix.empty() ? std::string(raw_key.str()) : prefix + "." + std::string(raw_key.str());
    const std::string key_name = current_name(name);
    const auto& where = node.source().begin;
    const std::string located = fmt::format("{}:{}", source_name, where.line);
    try {
      if (const toml::table* sub = node.as_table(); sub != nullptr && prefix.empty()) {
        assign_table(config, keys, *sub, name, source_name, given);
        continue;
      }
      if (const auto [at, fresh] = given.emplace(key_name, name); !fresh && at->second != name)
        refuse_both_names("", at->second, name);
      if (const std::string other = other_eigenvalue_form(key_name); given.count(other) > 0)
        refuse_both_forms("", other, key_name);
      refuse_step_counted(config, key_name, node);
      try {
        find_key(keys, key_name).assign(node);
      } catch (const ConfigError& error) {
        rethrow_as_given(error, name);
      }
      if (key_name != name) warn_old_name(config, located, name);
    } catch (const ConfigError& error) {
      if (error.key() != key_name) throw;  // already located in a nested table
      throw ConfigError(error.key(), fmt::format("{}: {}", located, error.what()));
    }
  }
}

}  // namespace

void load_config_text(Config& config, const std::string& text, const std::string& source_name) {
  toml::table table;
  try {
    table = toml::parse(text, source_name);
  } catch (const toml::parse_error& error) {
    throw ConfigError(
        "", fmt::format("{}:{}:{}: TOML syntax error: {}", source_name, error.source().begin.line,
                        error.source().begin.column, error.description()));
  }
  Config candidate = config;  // all or nothing: a bad file leaves `config` untouched
  auto keys = config_keys(candidate);
  std::map<std::string, std::string> given;
  assign_table(candidate, keys, table, "", source_name, given);
  config = candidate;
}

void load_config_file(Config& config, const std::string& path) {
  const auto text = read_whole_file(path);
  if (!text) throw ConfigError("", fmt::format("cannot read config file '{}'", path));
  load_config_text(config, *text, path);
}

void apply_override(Config& config, const std::string& assignment) {
  const auto eq = assignment.find('=');
  if (eq == std::string::npos || eq == 0) {
    throw ConfigError(
        "", fmt::format("--set '{}': expected key=value, e.g. control.step_s=0.01", assignment));
  }
  std::string name = assignment.substr(0, eq);
  name.erase(name.find_last_not_of(" \t") + 1);
  const std::string value = assignment.substr(eq + 1);
  toml::table parsed;
  try {
    parsed = toml::parse("v = " + value);
  } catch (const toml::parse_error&) {
    // A bare word (controller=pid) is meant as a string.
    parsed = toml::table{{"v", value}};
  }
  refuse_step_counted(config, name, *parsed.get("v"));
  auto keys = config_keys(config);
  ConfigKey& key = find_key(keys, current_name(name));
  try {
    key.assign(*parsed.get("v"));
  } catch (const ConfigError& error) {
    rethrow_as_given(error, name);
  }
  if (key.name != name) warn_old_name(config, "--set " + assignment, name);
}

void apply_overrides(Config& config, const std::vector<std::string>& assignments) {
  std::map<std::string, std::string> given;  // key -> the assignment that gave it
  for (const auto& assignment : assignments) {
    std::string name = assignment.substr(0, assignment.find('='));
    name.erase(name.find_last_not_of(" \t") + 1);
    const auto [at, fresh] = given.emplace(current_name(name), assignment);
    if (const auto other = given.find(other_eigenvalue_form(current_name(name)));
        fresh && other != given.end()) {
      refuse_both_forms(fmt::format("--set {} and --set {}: ", other->second, assignment),
                        other->first, current_name(name));
    }
    if (fresh) continue;
    std::string first = at->second.substr(0, at->second.find('='));
    first.erase(first.find_last_not_of(" \t") + 1);
    if (first != name) {
      refuse_both_names(fmt::format("--set {} and --set {}: ", at->second, assignment), first,
                        name);
    }
  }
  for (const auto& assignment : assignments) apply_override(config, assignment);
}

const std::vector<RenamedKey>& renamed_config_keys() {
  static const std::vector<RenamedKey> kRenamed{
      {"can.esc_timeout_s", "can.esc_command_timeout_s"},
      {"safety.esc_timeout_s", "safety.esc_silence_timeout_s"},
      {"safety.imu_timeout_s", "safety.imu_silence_timeout_s"},
      {"session.status_hz", "session.status_line_hz"},
  };
  return kRenamed;
}

namespace {

bool ratio_is_whole(double a, double b) {
  const double r = a / b;
  return std::abs(r - std::round(r)) < 1e-6 && std::round(r) >= 1.0;
}

bool has_repeats(std::vector<std::int64_t> values) {
  std::sort(values.begin(), values.end());
  return std::adjacent_find(values.begin(), values.end()) != values.end();
}

// The periods fit together: the control step and the IMU period on the plant's step, the
// wake-ahead and the ESC watchdog on the control step, beta below 1.
void check_timing(const Config& c) {
  if (!ratio_is_whole(c.control.step_s, c.rig.plant_step_s)) {
    throw ConfigError("control.step_s",
                      fmt::format("inconsistent pair: control.step_s ({:g}) must be a whole "
                                  "multiple of rig.plant_step_s ({:g})",
                                  c.control.step_s, c.rig.plant_step_s));
  }
  if (c.session.wake_ahead_s > 0.5 * c.control.step_s) {
    throw ConfigError("session.wake_ahead_s",
                      fmt::format("inconsistent pair: session.wake_ahead_s ({:g}) must be at "
                                  "most half of control.step_s ({:g}): the loop would spin "
                                  "through most of every step",
                                  c.session.wake_ahead_s, c.control.step_s));
  }
  // An ESC watchdog shorter than two command periods stops the motor between commands (every
  // late step); the ESC firmware's own is checked at pre-arm (AP_Periph ESC_CMD_TIMO).
  if (c.can.esc_command_timeout_s < 2.0 * c.control.step_s) {
    throw ConfigError("can.esc_command_timeout_s",
                      fmt::format("inconsistent pair: can.esc_command_timeout_s ({:g} s) must be "
                                  "at least two command periods, 2 x control.step_s = {:g} s",
                                  c.can.esc_command_timeout_s, 2.0 * c.control.step_s));
  }
  if (!ratio_is_whole(1.0 / c.imu.rate_hz, c.rig.plant_step_s)) {
    throw ConfigError(
        "imu.rate_hz",
        fmt::format("inconsistent pair: the IMU period 1/imu.rate_hz ({:g} s) must be "
                    "a whole multiple of rig.plant_step_s ({:g})",
                    1.0 / c.imu.rate_hz, c.rig.plant_step_s));
  }
  const double beta = c.control.actuator_pole * c.control.step_s;
  if (!(beta < 1.0)) {
    throw ConfigError("control.actuator_pole",
                      fmt::format("inconsistent pair: beta = control.actuator_pole x "
                                  "control.step_s = {:g} must be below 1",
                                  beta));
  }
}

// The config's mixer, once its base thrust is within the ESCs' range (before the mixer is built,
// which refuses it less clearly) and the differential thrust around it can give the torque
// limit.
devices::Mixer checked_mixer(const Config& c) {
  if (c.mixer.base_thrust_n > c.esc.max_thrust_n) {
    throw ConfigError("mixer.base_thrust_n",
                      fmt::format("inconsistent pair: mixer.base_thrust_n ({:g}) exceeds "
                                  "esc.max_thrust_n ({:g})",
                                  c.mixer.base_thrust_n, c.esc.max_thrust_n));
  }
  devices::Mixer mixer(mixer_params(c));
  const double headroom =
      std::min(c.mixer.base_thrust_n, c.esc.max_thrust_n - c.mixer.base_thrust_n);
  double authority = 0.0;
  for (int m = 0; m < mixer.motor_count(); ++m)
    authority += std::abs(mixer.moment_arm_m(m)) * headroom;
  if (c.control.torque_limit_nm > authority + 1e-9) {
    throw ConfigError("control.torque_limit_nm",
                      fmt::format("inconsistent pair: control.torque_limit_nm ({:g}) exceeds the "
                                  "{:g} N m the motors can give around mixer.base_thrust_n ({:g}) "
                                  "with esc.max_thrust_n ({:g})",
                                  c.control.torque_limit_nm, authority, c.mixer.base_thrust_n,
                                  c.esc.max_thrust_n));
  }
  return mixer;
}

// The monitors can trip: silences of at least two periods, a tilt limit inside the stops; and
// a pendulum torque has its size.
void check_monitor_limits(const Config& c) {
  if (c.safety.imu_silence_timeout_s < 2.0 / c.imu.rate_hz) {
    throw ConfigError("safety.imu_silence_timeout_s",
                      fmt::format("inconsistent pair: safety.imu_silence_timeout_s ({:g} s) must "
                                  "cover at least two IMU periods (imu.rate_hz = {:g})",
                                  c.safety.imu_silence_timeout_s, c.imu.rate_hz));
  }
  if (c.safety.esc_silence_timeout_s < 2.0 / c.can.esc_status_hz) {
    throw ConfigError("safety.esc_silence_timeout_s",
                      fmt::format("inconsistent pair: safety.esc_silence_timeout_s ({:g} s) must "
                                  "cover at least two ESC Status periods (can.esc_status_hz = "
                                  "{:g})",
                                  c.safety.esc_silence_timeout_s, c.can.esc_status_hz));
  }
  if (c.safety.tilt_limit_rad > c.rig.stop_angle_rad) {
    throw ConfigError("safety.tilt_limit_rad",
                      fmt::format("inconsistent pair: safety.tilt_limit_rad ({:g} rad) is beyond "
                                  "the rig's mechanical stops, rig.stop_angle_rad ({:g} rad): the "
                                  "tilt monitor could never trip",
                                  c.safety.tilt_limit_rad, c.rig.stop_angle_rad));
  }
  if (c.control.known_torque == "pendulum" && c.control.pendulum_mgl_nm == 0.0) {
    throw ConfigError("control.pendulum_mgl_nm",
                      "inconsistent pair: control.known_torque = 'pendulum' needs a non-zero "
                      "control.pendulum_mgl_nm");
  }
}

// One entry per motor in every per-ESC list (esc.telemetry: one, or one per ESC).
void check_esc_lists(const Config& c, const devices::Mixer& mixer) {
  const std::size_t escs = c.can.esc_node_ids.size();
  if (escs != static_cast<std::size_t>(mixer.motor_count())) {
    throw ConfigError("can.esc_node_ids",
                      fmt::format("inconsistent pair: can.esc_node_ids has {} entries but "
                                  "mixer.geometry '{}' has {} motors",
                                  escs, c.mixer.geometry, mixer.motor_count()));
  }
  if (c.can.esc_indices.size() != escs) {
    throw ConfigError("can.esc_indices", fmt::format("inconsistent pair: can.esc_indices has {} "
                                                     "entries, can.esc_node_ids {}",
                                                     c.can.esc_indices.size(), escs));
  }
  // ESC node IDs may repeat (one node carrying several ESC indices); the bench and the IMU
  // each have an ID of their own.
  std::vector<std::int64_t> nodes = c.can.esc_node_ids;
  std::sort(nodes.begin(), nodes.end());
  nodes.erase(std::unique(nodes.begin(), nodes.end()), nodes.end());
  nodes.push_back(c.can.bench_node_id);
  nodes.push_back(c.can.imu_node_id);
  if (has_repeats(nodes)) {
    throw ConfigError("can.esc_node_ids",
                      "inconsistent pair: can.bench_node_id, can.imu_node_id and "
                      "can.esc_node_ids must be different node IDs (an ESC node ID may "
                      "repeat within can.esc_node_ids)");
  }
  if (!c.can.esc_unique_ids.empty() && c.can.esc_unique_ids.size() != escs) {
    throw ConfigError("can.esc_unique_ids",
                      fmt::format("inconsistent pair: can.esc_unique_ids has {} entries, "
                                  "can.esc_node_ids {} (give one per ESC, \"\" for none, or "
                                  "an empty array)",
                                  c.can.esc_unique_ids.size(), escs));
  }
  if (c.esc.telemetry.size() != 1 && c.esc.telemetry.size() != escs) {
    throw ConfigError("esc.telemetry",
                      fmt::format("inconsistent pair: esc.telemetry has {} entries, "
                                  "can.esc_node_ids {} (one value for all, or one per ESC)",
                                  c.esc.telemetry.size(), escs));
  }
}

// Roles bound to one board each, ESC indices and data type IDs all different.
void check_bus_bindings(const Config& c) {
  try {
    (void)rigbus::allocation_start_table(rig_bus_params(c));
  } catch (const rigbus::RoleBindingError& error) {
    const std::string key = role_binding_key(error.field());
    throw ConfigError(key, fmt::format("{}: conflicting role bindings: {}", key, error.what()));
  }
  if (has_repeats(c.can.esc_indices)) {
    throw ConfigError("can.esc_indices", "can.esc_indices must all be different");
  }
  if (has_repeats(
          {c.can.id_raw_command, c.can.id_esc_status, c.can.id_raw_imu, c.can.id_node_status})) {
    throw ConfigError("can.id_raw_command",
                      "inconsistent pair: can.id_raw_command, can.id_esc_status, can.id_raw_imu "
                      "and can.id_node_status must all be different");
  }
}

// The controller can be built from the config (a refusal names the eigenvalue key of the loop
// it is about, in the form given), and meets the minimum margins when they are enforced.
void check_controller(const Config& c) {
  try {
    control::make_controller(controller_spec(c));
  } catch (const std::invalid_argument& error) {
    const std::string what = error.what();
    std::string key = "control.controller";
    const auto& ctl = c.control;
    for (const auto& [loop, form] :
         {std::pair{"guidance", ctl.guidance.form}, std::pair{"feedback", ctl.feedback.form},
          std::pair{"predictor", ctl.predictor.form}}) {
      if (what.rfind(loop, 0) == 0) {
        key = fmt::format("control.{}_{}", loop,
                          form == EigenvalueForm::kBandwidth ? "bandwidth" : "gamma");
      }
    }
    throw ConfigError(key, key + ": " + what);
  }
  if (c.design.enforce_margins) {
    const auto shortfalls = margin_shortfalls(config_margins(c), c.design);
    if (!shortfalls.empty()) {
      throw ConfigError(shortfalls.front().key,
                        fmt::format("the {} design is below the minimum margins (design."
                                    "enforce_margins = true): {}",
                                    c.control.controller, describe(shortfalls)));
    }
  }
}

}  // namespace

void validate(const Config& c) {
  check_timing(c);
  const devices::Mixer mixer = checked_mixer(c);
  check_monitor_limits(c);
  check_esc_lists(c, mixer);
  check_bus_bindings(c);
  check_controller(c);
}

nlohmann::json config_to_json(const Config& config) {
  Config copy = config;
  nlohmann::json out = nlohmann::json::object();
  for (const auto& key : config_keys(copy)) {
    const auto dot = key.name.find('.');
    out[key.name.substr(0, dot)][key.name.substr(dot + 1)] = key.value();
  }
  return out;
}

std::string config_to_toml(const Config& config, const std::vector<std::string>& sections) {
  Config copy = config;
  std::string out;
  std::string section;
  for (const auto& key : config_keys(copy)) {
    const auto dot = key.name.find('.');
    if (!sections.empty() &&
        std::find(sections.begin(), sections.end(), key.name.substr(0, dot)) == sections.end()) {
      continue;
    }
    if (key.name.substr(0, dot) != section) {
      section = key.name.substr(0, dot);
      out += fmt::format("{}[{}]\n", out.empty() ? "" : "\n", section);
    }
    if (key.derived && key.derived()) {
      out += fmt::format("# {} = {}  (derived at control.step_s = {:g} s; not read)\n",
                         key.name.substr(dot + 1), key.toml_value(), config.control.step_s);
    } else {
      out += fmt::format("{} = {}\n", key.name.substr(dot + 1), key.toml_value());
    }
  }
  return out;
}

std::vector<std::string> derived_config_keys(const Config& config) {
  Config copy = config;
  std::vector<std::string> names;
  for (const auto& key : config_keys(copy)) {
    if (key.derived && key.derived()) names.push_back(key.name);
  }
  return names;
}

std::int64_t budget_steps(double budget_s, double step_s) {
  return std::max<std::int64_t>(1, std::llround(budget_s / step_s));
}

std::string config_reference() {
  Config defaults;
  std::string out;
  for (const auto& key : config_keys(defaults)) {
    out += fmt::format("  {:<28} {}  (default {})\n", key.name, key.allowed, key.toml_value());
    std::string help = key.help;
    for (const auto& renamed : renamed_config_keys()) {
      if (key.name == renamed.new_name) {
        help += fmt::format("{}Old name: {} (still read, with a warning).", help.empty() ? "" : " ",
                            renamed.old_name);
      }
    }
    if (!help.empty()) out += "      " + help + "\n";
  }
  return out;
}

std::optional<KeyRange> config_key_range(const std::string& name) {
  Config defaults;
  for (const auto& key : config_keys(defaults)) {
    if (key.name == name) {
      if (std::isnan(key.lo)) return std::nullopt;
      return KeyRange{key.lo, key.hi};
    }
  }
  return std::nullopt;
}

std::vector<std::string> config_key_names() {
  Config defaults;
  std::vector<std::string> names;
  for (const auto& key : config_keys(defaults)) names.push_back(key.name);
  return names;
}

control::AxisModelParams axis_model_params(const Config& c) {
  return {c.control.step_s, c.control.actuator_pole, c.control.inertia, c.control.torque_limit_nm};
}

control::ControllerParams controller_params(const Config& c) {
  control::ControllerParams p;
  const auto model = axis_model_params(c);
  p.adrc_emc.model = model;
  p.adrc_emc.guidance_gammas = c.control.guidance.gammas(c.control.step_s);
  p.adrc_emc.feedback_gammas = c.control.feedback.gammas(c.control.step_s);
  p.adrc_emc.predictor_gammas = c.control.predictor.gammas(c.control.step_s);
  p.adrc_emc.use_known_torque = c.control.known_torque == "pendulum";
  p.adrc_emc.known_torque = control::PendulumTorque{c.control.pendulum_mgl_nm};
  p.adrc_emc.internal_model = control::parse_internal_model(c.control.internal_model)
                                  .value_or(control::InternalModel::kPaper);
  p.adrc_emc.predictor_design = control::parse_predictor_design(c.control.predictor_design)
                                    .value_or(control::PredictorDesign::kEigenvalues);
  // The gains depend on the disturbances' noise over the gyro's alone (the bandwidths say it);
  // the density only scales the covariances, so a noiseless emulated gyro takes a unit one.
  const double density = c.imu.gyro_noise_density > 0.0 ? c.imu.gyro_noise_density : 1.0;
  p.adrc_emc.predictor_noise = control::predictor_noise_from_bandwidths(
      density, c.control.step_s, c.control.kalman_step_bandwidth, c.control.kalman_ramp_bandwidth);
  p.adrc_emc.rejection_lead = c.control.rejection_lead;
  p.adrc_emc.command_filter_hz = c.control.command_filter_hz;
  p.adrc_emc.angle_aiding = {c.control.angle_aiding, c.control.angle_aiding_crossover_hz,
                             c.imu.lever_arm_m};
  p.pid = c.pid;
  p.pid.model = model;
  p.ladrc = c.ladrc;
  p.ladrc.model = model;
  return p;
}

control::ControllerKind controller_kind(const Config& c) {
  return control::parse_controller_kind(c.control.controller);
}

control::ControllerSpec controller_spec(const Config& c) {
  return control::controller_spec(controller_kind(c), controller_params(c));
}

devices::MixerParams mixer_params(const Config& c) {
  devices::MixerParams p;
  p.geometry = devices::parse_geometry(c.mixer.geometry);
  p.inter_axis_m = c.mixer.inter_axis_m;
  p.base_thrust_n = c.mixer.base_thrust_n;
  p.curve = devices::ThrustCurve{c.esc.max_thrust_n, c.esc.quadratic_fraction};
  p.command_bits = c.esc.command_bits;
  return p;
}

emulator::RigParams rig_params(const Config& c) {
  emulator::RigParams p = c.rig;
  p.motors = mixer_params(c);
  p.disturbances.clear();
  return p;
}

devices::ImuAxisMapping imu_mapping(const Config& c) {
  return devices::ImuAxisMapping::parse(c.imu_axis);
}

rigbus::RigBusParams rig_bus_params(const Config& c) {
  rigbus::RigBusParams p;
  auto u8 = [](std::int64_t v) { return static_cast<std::uint8_t>(v); };
  auto u16 = [](std::int64_t v) { return static_cast<std::uint16_t>(v); };
  p.bench_node_id = u8(c.can.bench_node_id);
  p.imu_node_id = u8(c.can.imu_node_id);
  p.esc_count =
      static_cast<int>(std::min<std::size_t>(c.can.esc_node_ids.size(), devices::kMaxMotors));
  for (std::size_t k = 0; k < static_cast<std::size_t>(p.esc_count); ++k) {
    p.esc_node_ids[k] = u8(c.can.esc_node_ids[k]);
    p.esc_indices[k] =
        k < c.can.esc_indices.size() ? u8(c.can.esc_indices[k]) : u8(static_cast<std::int64_t>(k));
  }
  p.ids = {u16(c.can.id_raw_command), u16(c.can.id_esc_status), u16(c.can.id_raw_imu),
           u16(c.can.id_node_status)};
  p.priority_raw_command = u8(c.can.priority_raw_command);
  p.priority_raw_imu = u8(c.can.priority_raw_imu);
  p.priority_esc_status = u8(c.can.priority_esc_status);
  p.priority_node_status = u8(c.can.priority_node_status);
  p.priority_arming = u8(c.can.priority_arming);
  p.arming_state_hz = c.can.arming_state_hz;
  p.imu_rate_hz = c.imu.rate_hz;
  p.esc_status_hz = c.can.esc_status_hz;
  p.node_status_hz = c.can.node_status_hz;
  p.esc_command_timeout_s = c.can.esc_command_timeout_s;
  p.allocator = c.can.allocator;
  p.imu_unique_id = rigbus::parse_unique_id(c.can.imu_unique_id);
  for (std::size_t k = 0; k < static_cast<std::size_t>(p.esc_count); ++k) {
    if (k < c.can.esc_unique_ids.size()) {
      p.esc_unique_ids[k] = rigbus::parse_unique_id(c.can.esc_unique_ids[k]);
    }
    const std::size_t at = c.esc.telemetry.size() == 1 ? 0 : k;
    p.esc_telemetry[k] = at >= c.esc.telemetry.size() || c.esc.telemetry[at] != 0;
  }
  return p;
}

emulator::EmulatorOptions emulator_options(const Config& c) {
  emulator::EmulatorOptions o;
  // choice_key() admits only the three names, so the parse cannot fail here.
  o.profile =
      emulator::parse_node_profile(c.emulator.profile).value_or(emulator::NodeProfile::kStatic);
  o.esc_telemetry = c.emulator.esc_telemetry;
  return o;
}

std::string allocation_table_path(const Config& c) {
  const std::string& path = c.can.allocation_table;
  if (path.rfind("~/", 0) == 0) {
    const char* home = std::getenv("HOME");
    if (home == nullptr || *home == '\0') {
      throw ConfigError("can.allocation_table",
                        fmt::format("can.allocation_table '{}' starts with ~/ but $HOME is not "
                                    "set; give an absolute path or \"\"",
                                    path));
    }
    // A missing HOME is never created under it: a typo'd or unset-then-faked HOME would
    // otherwise keep the node IDs in a tree nobody reads.
    std::error_code ec;
    if (!std::filesystem::is_directory(home, ec)) {
      throw ConfigError("can.allocation_table",
                        fmt::format("can.allocation_table '{}' is under $HOME ({}), which is not "
                                    "a folder; set HOME, or give an absolute path or \"\" (kept "
                                    "in memory only)",
                                    path, home));
    }
    return std::string(home) + path.substr(1);
  }
  return path;
}

std::vector<dronecan::AllocationEntry> load_allocation_table(const std::string& path) {
  std::vector<dronecan::AllocationEntry> table;
  if (path.empty() || !std::filesystem::exists(path)) return table;
  toml::table doc;
  try {
    doc = toml::parse_file(path);
  } catch (const toml::parse_error& e) {
    throw ConfigError("can.allocation_table",
                      fmt::format("can.allocation_table: allocation table {}:{}: {}", path,
                                  e.source().begin.line, e.description()));
  }
  const toml::array* nodes = doc["node"].as_array();
  if (nodes == nullptr) {
    if (doc.empty()) return table;
    throw ConfigError(
        "can.allocation_table",
        fmt::format("can.allocation_table: allocation table {}: expected [[node]] entries", path));
  }
  for (std::size_t i = 0; i < nodes->size(); ++i) {
    const auto bad = [&](const std::string& why) {
      return ConfigError(
          "can.allocation_table",
          fmt::format("can.allocation_table: allocation table {}: [[node]] entry {}: {}", path,
                      i + 1, why));
    };
    const toml::table* entry = nodes->get(i)->as_table();
    if (entry == nullptr) throw bad("not a table");
    const auto uid_text = (*entry)["unique_id"].value<std::string>();
    const auto id = (*entry)["node_id"].value<std::int64_t>();
    if (!uid_text) throw bad("unique_id missing (a string of 32 hex digits)");
    const auto uid = rigbus::parse_unique_id(*uid_text);
    if (!uid) throw bad(fmt::format("unique_id \"{}\" is not 32 hex digits", *uid_text));
    if (!id || *id < 1 || *id > 127) throw bad("node_id must be an integer in [1, 127]");
    for (const auto& other : table) {
      if (other.unique_id == *uid) throw bad("unique_id " + *uid_text + " listed twice");
      if (other.node_id == *id) {
        throw bad(fmt::format("node_id {} given to both {} and {}", *id,
                              rigbus::unique_id_hex(other.unique_id), *uid_text));
      }
    }
    table.push_back({*uid, static_cast<std::uint8_t>(*id)});
  }
  return table;
}

void save_allocation_table(const std::string& path,
                           std::span<const dronecan::AllocationEntry> table) {
  if (path.empty()) return;
  toml::array nodes;
  for (const auto& e : table) {
    nodes.push_back(toml::table{{"unique_id", rigbus::unique_id_hex(e.unique_id)},
                                {"node_id", static_cast<std::int64_t>(e.node_id)}});
  }
  toml::table doc{{"node", std::move(nodes)}};
  const std::filesystem::path target(path);
  std::error_code ec;
  if (target.has_parent_path()) std::filesystem::create_directories(target.parent_path(), ec);
  // One temporary file per process: two sessions ending at once never write the same one.
  const std::filesystem::path tmp = fmt::format("{}.{}.tmp", target.string(), ::getpid());
  {
    std::ofstream out(tmp);
    out << "# axisbench allocation table: the node ID the allocator gives each unique ID\n"
        << toml::toml_formatter(doc) << "\n";
    if (!out) throw std::runtime_error("cannot write allocation table " + tmp.string());
  }
  std::filesystem::rename(tmp, target, ec);
  if (ec) {
    throw std::runtime_error("cannot write allocation table " + path + ": " + ec.message());
  }
}

emulator::ImuParams imu_params(const Config& c) {
  emulator::ImuParams p = c.imu;
  p.mapping = imu_mapping(c);
  return p;
}

}  // namespace axisbench::bench
