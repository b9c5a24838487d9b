#include "axisbench/session/session_checks.hpp"

#include <algorithm>
#include <cmath>
#include <span>
#include <stdexcept>

#include <fmt/format.h>

#include "axisbench/emulator/fault_spec.hpp"
#include "axisbench/rigbus/bench_node.hpp"
#include "axisbench/session/excitation.hpp"
#include "axisbench/session/profile.hpp"

namespace axisbench::bench {
namespace {

[[noreturn]] void refuse(const std::string& what) { throw std::invalid_argument(what); }

// `value` must lie in the range of config key `key`; `what` says where the value came from.
void require_key_range(const std::string& key, double value, const std::string& what,
                       const char* unit) {
  const auto range = config_key_range(key);
  if (!range) return;
  if (!(value >= range->lo && value <= range->hi)) {
    refuse(fmt::format("{} makes {} {:g} {}, outside its range [{:g}, {:g}]", what, key, value,
                       unit, range->lo, range->hi));
  }
}

std::string ids_text(const std::vector<std::int64_t>& ids) {
  return fmt::format("[{}]", fmt::join(ids, ", "));
}

double tilt_safe_target_rad(const Config& c) {
  return std::max(0.0, c.safety.tilt_limit_rad - c.safety.tracking_error_limit_rad);
}

void check_profile(const Config& c, const std::string& spec, double duration_s) {
  const Profile profile = Profile::parse(spec, duration_s);
  const double peak = profile.peak_abs();
  if (peak > c.safety.tilt_limit_rad) {
    refuse(
        fmt::format("profile '{}' asks for {:g} rad, beyond safety.tilt_limit_rad ({:g} rad): "
                    "the tilt monitor would abort; keep the target within +-{:g} rad",
                    spec, peak, c.safety.tilt_limit_rad, tilt_safe_target_rad(c)));
  }
  // The tracking monitor lets the angle be safety.tracking_error_limit_rad from the target: a
  // target closer than that to the tilt limit lets an error it accepts trip the tilt monitor
  // (at the limit itself, the accelerometer's noise alone does, every other sample).
  if (peak > tilt_safe_target_rad(c)) {
    refuse(fmt::format(
        "profile '{}' asks for {:g} rad, within safety.tracking_error_limit_rad ({:g} rad) of "
        "safety.tilt_limit_rad ({:g} rad): a tracking error the monitor accepts would tilt the "
        "rig beyond the tilt limit and abort; keep the target within +-{:g} rad",
        spec, peak, c.safety.tracking_error_limit_rad, c.safety.tilt_limit_rad,
        tilt_safe_target_rad(c)));
  }
  if (peak > c.rig.stop_angle_rad) {
    refuse(
        fmt::format("profile '{}' asks for {:g} rad, beyond the rig's stops "
                    "(rig.stop_angle_rad = {:g} rad)",
                    spec, peak, c.rig.stop_angle_rad));
  }
  const double nyquist_hz = 0.5 / c.control.step_s;
  if (profile.max_frequency_hz() > nyquist_hz) {
    refuse(
        fmt::format("profile '{}' has {:g} Hz, beyond the control loop's Nyquist frequency "
                    "{:g} Hz (control.step_s = {:g} s)",
                    spec, profile.max_frequency_hz(), nyquist_hz, c.control.step_s));
  }
}

// A fault with a start time starts before the session ends.
void check_fault_start(const Config& c, const SessionInput& in, const emulator::FaultSpec& f) {
  const double end_s = in.duration_s + c.session.spool_down_s;
  if (emulator::has_start_time(f.kind) && f.at_s >= end_s) {
    refuse(
        fmt::format("fault '{}' starts at {:g} s, after the session ends at {:g} s "
                    "(duration {:g} s + session.spool_down_s {:g} s): it would never act",
                    f.text, f.at_s, end_s, in.duration_s, c.session.spool_down_s));
  }
}

// Faults of which only one acts (the emulator keeps the last): the second is refused.
void check_fault_once(const emulator::FaultSpec& f, std::span<const emulator::FaultSpec> before) {
  using Kind = emulator::FaultSpec::Kind;
  const bool single = f.kind == Kind::kDrop || f.kind == Kind::kBadCrc || f.kind == Kind::kBadDlc ||
                      f.kind == Kind::kForeignFlood || f.kind == Kind::kBabble;
  if (!single) return;
  for (const auto& other : before) {
    if (other.kind == f.kind) {
      refuse(fmt::format("faults '{}' and '{}': only one of this kind acts; give it once",
                         other.text, f.text));
    }
  }
}

// A fault aimed at an ESC aims at a configured one; a foreign flood at a node ID no configured
// node has.
void check_fault_target(const Config& c, const emulator::FaultSpec& f) {
  using Kind = emulator::FaultSpec::Kind;
  if (f.kind == Kind::kEscSilence || f.kind == Kind::kEscRefuse) {
    const auto index = static_cast<std::int64_t>(f.value);
    const auto& indices = c.can.esc_indices;
    if (std::find(indices.begin(), indices.end(), index) == indices.end()) {
      refuse(
          fmt::format("fault '{}': ESC index {} is not in the config (can.esc_indices = "
                      "{}): it would never act",
                      f.text, index, ids_text(indices)));
    }
  } else if (f.kind == Kind::kForeignFlood) {
    const auto node = static_cast<std::int64_t>(f.value);
    std::string key;
    if (node == c.can.bench_node_id) key = "can.bench_node_id";
    if (node == c.can.imu_node_id) key = "can.imu_node_id";
    const auto& escs = c.can.esc_node_ids;
    if (std::find(escs.begin(), escs.end(), node) != escs.end())
      key = fmt::format("can.esc_node_ids = {}", ids_text(escs));
    if (!key.empty()) {
      refuse(
          fmt::format("fault '{}': node {} is a configured node ({}); a foreign flood "
                      "needs a node ID that is not the bench's, the IMU's or an ESC's",
                      f.text, node, key));
    }
  }
}

// The faults that change the emulated rig's parameters, combined, and the specs that did it.
struct FaultedRig {
  double inertia_factor = 1.0, noise_factor = 1.0;
  double imbalance_nm = 0.0;  ///< the rig's own plus every imbalance fault's
  std::vector<std::string> inertia_specs, noise_specs, imbalance_specs;

  void add(const emulator::FaultSpec& f) {
    using Kind = emulator::FaultSpec::Kind;
    if (f.kind == Kind::kInertia) {
      inertia_factor *= f.value;
      inertia_specs.push_back(f.text);
    } else if (f.kind == Kind::kGyroNoise) {
      noise_factor *= f.value;
      noise_specs.push_back(f.text);
    } else if (f.kind == Kind::kImbalance) {
      imbalance_nm += f.value;
      imbalance_specs.push_back(f.text);
    }
  }
};

std::string faults_named(const std::vector<std::string>& specs) {
  return fmt::format("fault{} '{}'", specs.size() > 1 ? "s" : "", fmt::join(specs, "', '"));
}

// The rig's parameters with the faults applied stay within their keys' ranges.
void check_faulted_rig(const Config& c, const FaultedRig& r) {
  if (!r.inertia_specs.empty()) {
    require_key_range("rig.inertia", c.rig.inertia * r.inertia_factor,
                      fmt::format("{} (rig.inertia {:g} x {:g})", faults_named(r.inertia_specs),
                                  c.rig.inertia, r.inertia_factor),
                      "kg m^2");
  }
  if (!r.noise_specs.empty()) {
    if (c.imu.gyro_noise_density == 0.0) {
      refuse(
          fmt::format("{}: imu.gyro_noise_density is 0, so no factor makes gyro noise; set "
                      "imu.gyro_noise_density instead",
                      faults_named(r.noise_specs)));
    }
    require_key_range(
        "imu.gyro_noise_density", c.imu.gyro_noise_density * r.noise_factor,
        fmt::format("{} (imu.gyro_noise_density {:g} x {:g})", faults_named(r.noise_specs),
                    c.imu.gyro_noise_density, r.noise_factor),
        "rad/s/sqrt(Hz)");
  }
  if (!r.imbalance_specs.empty()) {
    require_key_range("rig.imbalance_nm", r.imbalance_nm,
                      fmt::format("{} (with rig.imbalance_nm {:g})",
                                  faults_named(r.imbalance_specs), c.rig.imbalance_nm),
                      "N m");
  }
}

// Each fault acts within the session on something configured; together they leave the rig's
// parameters within range.
void check_faults(const Config& c, const SessionInput& in) {
  std::vector<emulator::FaultSpec> faults;
  for (const auto& text : in.faults) faults.push_back(emulator::parse_fault(text));
  FaultedRig rig;
  rig.imbalance_nm = c.rig.imbalance_nm;
  for (std::size_t i = 0; i < faults.size(); ++i) {
    check_fault_start(c, in, faults[i]);
    check_fault_once(faults[i], std::span(faults).first(i));
    check_fault_target(c, faults[i]);
    rig.add(faults[i]);
  }
  check_faulted_rig(c, rig);
}

}  // namespace

Config load_session_config(const std::string& file, const std::vector<std::string>& overrides) {
  Config config;
  if (!file.empty()) load_config_file(config, file);
  apply_overrides(config, overrides);
  try {
    validate(config);
    validate_config_specs(config);
  } catch (const ConfigError& error) {
    if (file.empty() && overrides.empty()) throw;
    std::string source = file.empty() ? std::string() : "in " + file;
    if (!overrides.empty()) {
      source += fmt::format("{}with --set {}", source.empty() ? "" : " ",
                            fmt::join(overrides, " --set "));
    }
    throw ConfigError(error.key(), fmt::format("{}: {}", source, error.what()));
  }
  return config;
}

void validate_config_specs(const Config& c) {
  try {
    Profile::parse(c.identify.manoeuvre, 20.0);
  } catch (const std::invalid_argument& e) {
    throw ConfigError(
        "identify.manoeuvre",
        fmt::format("config key 'identify.manoeuvre' must be a target profile: {}", e.what()));
  }
  try {
    Excitation::parse(c.identify.excitation);
  } catch (const std::invalid_argument& e) {
    throw ConfigError(
        "identify.excitation",
        fmt::format("config key 'identify.excitation' must be an excitation: {}", e.what()));
  }
}

bool allocates_on_cold_bus(const Config& c) {
  const bool bound = !c.can.imu_unique_id.empty() ||
                     std::any_of(c.can.esc_unique_ids.begin(), c.can.esc_unique_ids.end(),
                                 [](const std::string& id) { return !id.empty(); });
  return c.emulator.profile != "static" && c.emulator.state_file.empty() && c.can.allocator &&
         bound;
}

double shortest_session_duration_s(const Config& c, bool cold_bus_allocation) {
  // On a cold bus nothing has an ID before the allocator has listened: a lower bound of the
  // checks (the allocation itself takes 0.6-1 s a stage more; the session ends before arming
  // when its checks took too long).
  const double allocation_s =
      cold_bus_allocation ? static_cast<double>(rigbus::kListenBeforeAllocatingUs) * 1e-6 : 0.0;
  const double checks_s = allocation_s + std::max(2.0 / c.imu.rate_hz, 1.0 / c.can.esc_status_hz);
  const double loop_closes_s =
      checks_s + c.session.calibration_s + c.session.spool_up_s + c.control.step_s;
  return std::ceil(loop_closes_s * 10.0 - 1e-9) / 10.0;
}

double engage_time_s(const Config& config) {
  return config.session.calibration_s + config.session.spool_up_s;
}

void check_session_input(const Config& config, const SessionInput& in) {
  validate(config);
  validate_config_specs(config);
  if (!std::isfinite(in.duration_s) || in.duration_s <= 0.0) {
    refuse(fmt::format("--duration {}: must be a finite number of seconds above 0", in.duration_s));
  }
  if (!in.calibrate_only) {
    const double shortest = shortest_session_duration_s(config, in.cold_bus_allocation);
    if (in.loop_closes && in.duration_s < shortest) {
      refuse(fmt::format(
          "--duration {:g} s ends before the loop closes: the pre-arm checks{}, calibration "
          "(session.calibration_s = {:g} s) and spool-up (session.spool_up_s = {:g} s) come "
          "first; the shortest duration with a closed loop is {:g} s",
          in.duration_s,
          in.cold_bus_allocation ? " (node-ID allocation on the emulator's cold bus: at least "
                                   "the allocator's 1.1 s of listening)"
                                 : "",
          config.session.calibration_s, config.session.spool_up_s, shortest));
    }
    check_profile(config, in.profile_spec, in.duration_s);
  }
  check_faults(config, in);
}

}  // namespace axisbench::bench
