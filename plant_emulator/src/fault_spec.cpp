#include "axisbench/emulator/fault_spec.hpp"

#include <charconv>
#include <cmath>
#include <stdexcept>

namespace axisbench::emulator {
namespace {

bool parse_number(std::string_view text, double& out) {
  if (text.empty()) return false;
  const char* end = text.data() + text.size();
  auto [ptr, ec] = std::from_chars(text.data(), end, out);
  return ec == std::errc() && ptr == end && std::isfinite(out);
}

[[noreturn]] void refuse(std::string_view text, std::string_view why) {
  throw std::invalid_argument("fault '" + std::string(text) + "': " + std::string(why) +
                              "; accepted forms:\n" + std::string(fault_spec_forms()));
}

}  // namespace

std::string_view fault_spec_forms() {
  return "  torque-step:NM@T      torque NM (N m) from T s on\n"
         "  torque-pulse:NM@T+D   torque NM from T s for D s\n"
         "  imbalance:NM          constant imbalance torque NM\n"
         "  gyro-noise:FACTOR     gyro noise times FACTOR (> 0)\n"
         "  inertia:FACTOR        plant inertia times FACTOR (> 0)";
}

FaultSpec parse_fault(std::string_view text) {
  const auto colon = text.find(':');
  if (colon == std::string_view::npos) refuse(text, "missing ':'");
  const std::string_view name = text.substr(0, colon);
  const std::string_view args = text.substr(colon + 1);
  FaultSpec spec;
  spec.text = std::string(text);
  if (name == "torque-step" || name == "torque-pulse") {
    const auto at = args.find('@');
    if (at == std::string_view::npos) refuse(text, "missing '@T'");
    if (!parse_number(args.substr(0, at), spec.value)) refuse(text, "bad torque");
    std::string_view when = args.substr(at + 1);
    if (name == "torque-pulse") {
      spec.kind = FaultSpec::Kind::torque_pulse;
      const auto plus = when.find('+');
      if (plus == std::string_view::npos) refuse(text, "missing '+D'");
      if (!parse_number(when.substr(plus + 1), spec.duration_s) || spec.duration_s <= 0.0) {
        refuse(text, "bad duration D (must be > 0)");
      }
      when = when.substr(0, plus);
    } else {
      spec.kind = FaultSpec::Kind::torque_step;
    }
    if (!parse_number(when, spec.at_s) || spec.at_s < 0.0) refuse(text, "bad time T (s, >= 0)");
    return spec;
  }
  if (name == "imbalance") {
    spec.kind = FaultSpec::Kind::imbalance;
    if (!parse_number(args, spec.value)) refuse(text, "bad torque");
    return spec;
  }
  if (name == "gyro-noise" || name == "inertia") {
    spec.kind = name == "inertia" ? FaultSpec::Kind::inertia : FaultSpec::Kind::gyro_noise;
    if (!parse_number(args, spec.value) || spec.value <= 0.0) refuse(text, "bad factor (> 0)");
    return spec;
  }
  refuse(text, "unknown fault '" + std::string(name) + "'");
}

PlantFaults apply_faults(const std::vector<FaultSpec>& faults, RigParams& rig) {
  PlantFaults out;
  for (const auto& f : faults) {
    switch (f.kind) {
      case FaultSpec::Kind::torque_step:
        rig.disturbances.push_back({f.value, f.at_s, -1.0});
        break;
      case FaultSpec::Kind::torque_pulse:
        rig.disturbances.push_back({f.value, f.at_s, f.duration_s});
        break;
      case FaultSpec::Kind::imbalance:
        rig.imbalance_nm += f.value;
        break;
      case FaultSpec::Kind::gyro_noise:
        out.gyro_noise_factor *= f.value;
        break;
      case FaultSpec::Kind::inertia:
        rig.inertia *= f.value;
        break;
    }
  }
  return out;
}

}  // namespace axisbench::emulator
