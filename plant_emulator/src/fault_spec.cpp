#include "axisbench/emulator/fault_spec.hpp"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <limits>
#include <stdexcept>

#include "axisbench/dronecan/messages.hpp"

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

// A number as a person reads it (1e+308, 0.25, 1e-12): never 300 digits nor 0.000000.
std::string short_number(double v) {
  char text[32];
  std::snprintf(text, sizeof text, "%g", v);
  return text;
}

std::string range_text(double lo, double hi) {
  return "[" + short_number(lo) + ", " + short_number(hi) + "]";
}

// A torque (N m) in [-kMaxFaultTorqueNm, kMaxFaultTorqueNm].
bool parse_torque(std::string_view text, double& out) {
  return parse_number(text, out) && std::abs(out) <= kMaxFaultTorqueNm;
}

std::string bad_torque(std::string_view text) {
  return "bad torque '" + std::string(text) + "' (N m, a number in " +
         range_text(-kMaxFaultTorqueNm, kMaxFaultTorqueNm) + ")";
}

// T of a fault (s, >= 0) into at_s, else refused.
void parse_time(std::string_view text, std::string_view when, double& at_s) {
  if (!parse_number(when, at_s) || at_s < 0.0) refuse(text, "bad time T (s, >= 0)");
}

// Splits the arguments "TARGET@T": T into spec.at_s; returns TARGET.
std::string_view target_before_time(std::string_view text, std::string_view args, FaultSpec& spec) {
  const auto at = args.find('@');
  if (at == std::string_view::npos) refuse(text, "missing '@T'");
  parse_time(text, args.substr(at + 1), spec.at_s);
  return args.substr(0, at);
}

// An integer in [lo, hi] into out, else refused naming `what` ("ESC index").
void parse_integer(std::string_view text, std::string_view number, double lo, double hi,
                   std::string_view what, double& out) {
  if (!parse_number(number, out) || out < lo || out > hi || out != std::floor(out)) {
    refuse(text, "bad " + std::string(what) + " (an integer " + short_number(lo) + "-" +
                     short_number(hi) + ")");
  }
}

// The form line of fault `name` in fault_spec_forms(), trimmed ("" when unknown).
std::string form_of(std::string_view name) {
  std::string_view forms = fault_spec_forms();
  while (!forms.empty()) {
    const auto nl = forms.find('\n');
    std::string_view line = forms.substr(0, nl);
    forms = nl == std::string_view::npos ? std::string_view{} : forms.substr(nl + 1);
    const auto start = line.find_first_not_of(' ');
    if (start == std::string_view::npos) continue;
    line = line.substr(start);
    const auto end = line.find_first_of(":@ ");
    if (line.substr(0, end) == name) return std::string(line.substr(0, line.find(' ')));
  }
  return {};
}

}  // namespace

std::string_view fault_spec_forms() {
  return "  torque-step:NM@T      torque NM (N m, -20..20) from T s on\n"
         "  torque-pulse:NM@T+D   torque NM from T s for D s\n"
         "  imbalance:NM          constant imbalance torque NM\n"
         "  gyro-noise:FACTOR     gyro noise times FACTOR (0.001-1000)\n"
         "  inertia:FACTOR        plant inertia times FACTOR (0.001-1000)\n"
         "  imu-silence@T         IMU stops publishing at T s\n"
         "  imu-stuck@T           IMU repeats its last sample from T s on\n"
         "  imu-nan@T             IMU publishes NaN rates from T s on\n"
         "  esc-silence:INDEX@T   ESC INDEX (0-31) stops publishing at T s\n"
         "  drop:PROB             emulated nodes lose each frame with probability PROB\n"
         "  bad-crc:PROB          emulated nodes corrupt each multi-frame CRC with probability "
         "PROB\n"
         "  bad-dlc:PROB          emulated nodes shorten each frame's DLC with probability PROB\n"
         "  foreign-flood:NODE@T  node NODE (1-127, not configured) floods the bus from T s on\n"
         "  babble@T[+D]          a babbling node holds the bus at full load from T s (for D s)\n"
         "  node-restart:imu|esc@T  the IMU node or every ESC node restarts at T s\n"
         "  node-health:imu|esc:warning|error|critical@T  NodeStatus health from T s on\n"
         "  esc-refuse:INDEX@T    ESC INDEX (0-31) disarms itself at T s (zero output, 0 rpm)\n"
         "  power-cycle@T         every firmware board loses power at T s and boots (RAM lost, "
         "flash kept)";
}

namespace {

// "NAME@T" faults (imu-silence@T, ...) into `spec`; false for any other text.
bool parse_time_only(std::string_view text, FaultSpec& spec) {
  for (const auto& [prefix, kind] :
       {std::pair{std::string_view("imu-silence@"), FaultSpec::Kind::kImuSilence},
        std::pair{std::string_view("imu-stuck@"), FaultSpec::Kind::kImuStuck},
        std::pair{std::string_view("imu-nan@"), FaultSpec::Kind::kImuNan},
        std::pair{std::string_view("power-cycle@"), FaultSpec::Kind::kPowerCycle}}) {
    if (text.substr(0, prefix.size()) == prefix) {
      spec.kind = kind;
      parse_time(text, text.substr(prefix.size()), spec.at_s);
      return true;
    }
  }
  return false;
}

// "T+D" (`duration_required`) or "T[+D]": T into spec.at_s, D into spec.duration_s.
void parse_time_and_duration(std::string_view text, std::string_view when, bool duration_required,
                             FaultSpec& spec) {
  const auto plus = when.find('+');
  if (plus == std::string_view::npos && duration_required) refuse(text, "missing '+D'");
  if (plus != std::string_view::npos) {
    if (!parse_number(when.substr(plus + 1), spec.duration_s) || spec.duration_s <= 0.0) {
      refuse(text, "bad duration D (must be > 0)");
    }
    when = when.substr(0, plus);
  }
  parse_time(text, when, spec.at_s);
}

// torque-step:NM@T, torque-pulse:NM@T+D.
void parse_torque_fault(std::string_view text, std::string_view name, std::string_view args,
                        FaultSpec& spec) {
  const auto at = args.find('@');
  if (at == std::string_view::npos) refuse(text, "missing '@T'");
  if (!parse_torque(args.substr(0, at), spec.value)) refuse(text, bad_torque(args.substr(0, at)));
  const bool pulse = name == "torque-pulse";
  spec.kind = pulse ? FaultSpec::Kind::kTorquePulse : FaultSpec::Kind::kTorqueStep;
  if (pulse) {
    parse_time_and_duration(text, args.substr(at + 1), true, spec);
  } else {
    parse_time(text, args.substr(at + 1), spec.at_s);
  }
}

// node-restart:imu|esc@T, node-health:imu|esc:LEVEL@T.
void parse_node_fault(std::string_view text, std::string_view name, std::string_view args,
                      FaultSpec& spec) {
  spec.kind = name == "node-restart" ? FaultSpec::Kind::kNodeRestart : FaultSpec::Kind::kNodeHealth;
  std::string_view what = target_before_time(text, args, spec);
  if (spec.kind == FaultSpec::Kind::kNodeHealth) {
    const auto colon = what.find(':');
    if (colon == std::string_view::npos)
      refuse(text, "missing ':LEVEL' (warning, error or critical)");
    const std::string_view level = what.substr(colon + 1);
    using dronecan::NodeStatus;
    for (const std::uint8_t health :
         {NodeStatus::kHealthWarning, NodeStatus::kHealthError, NodeStatus::kHealthCritical}) {
      if (level == dronecan::health_name(health)) spec.level = health;
    }
    if (spec.level == 0)
      refuse(text, "bad health '" + std::string(level) + "' (warning, error or critical)");
    what = what.substr(0, colon);
  }
  if (what == "imu") {
    spec.value = FaultSpec::kTargetImu;
  } else if (what == "esc") {
    spec.value = FaultSpec::kTargetEsc;
  } else {
    refuse(text, "bad node '" + std::string(what) + "' (imu or esc)");
  }
}

// gyro-noise:FACTOR, inertia:FACTOR.
void parse_factor_fault(std::string_view text, std::string_view name, std::string_view args,
                        FaultSpec& spec) {
  spec.kind = name == "inertia" ? FaultSpec::Kind::kInertia : FaultSpec::Kind::kGyroNoise;
  if (!parse_number(args, spec.value) || !(spec.value >= kMinFaultFactor) ||
      !(spec.value <= kMaxFaultFactor)) {
    refuse(text, "bad factor '" + std::string(args) + "' (a number in " +
                     range_text(kMinFaultFactor, kMaxFaultFactor) + ")");
  }
}

// drop:PROB, bad-crc:PROB, bad-dlc:PROB.
void parse_probability_fault(std::string_view text, std::string_view name, std::string_view args,
                             FaultSpec& spec) {
  spec.kind = name == "drop"      ? FaultSpec::Kind::kDrop
              : name == "bad-crc" ? FaultSpec::Kind::kBadCrc
                                  : FaultSpec::Kind::kBadDlc;
  if (!parse_number(args, spec.value) || spec.value < 0.0 || spec.value > 1.0) {
    refuse(text, "bad probability (0..1)");
  }
}

// "NAME:ARGS" into `spec`; false for an unknown NAME.
bool parse_with_arguments(std::string_view text, std::string_view name, std::string_view args,
                          FaultSpec& spec) {
  if (name == "torque-step" || name == "torque-pulse") {
    parse_torque_fault(text, name, args, spec);
  } else if (name == "imbalance") {
    spec.kind = FaultSpec::Kind::kImbalance;
    if (!parse_torque(args, spec.value)) refuse(text, bad_torque(args));
  } else if (name == "gyro-noise" || name == "inertia") {
    parse_factor_fault(text, name, args, spec);
  } else if (name == "esc-silence" || name == "esc-refuse") {
    spec.kind = name == "esc-silence" ? FaultSpec::Kind::kEscSilence : FaultSpec::Kind::kEscRefuse;
    parse_integer(text, target_before_time(text, args, spec), 0, 31, "ESC index", spec.value);
  } else if (name == "foreign-flood") {
    spec.kind = FaultSpec::Kind::kForeignFlood;
    parse_integer(text, target_before_time(text, args, spec), 1, 127, "node ID", spec.value);
  } else if (name == "node-restart" || name == "node-health") {
    parse_node_fault(text, name, args, spec);
  } else if (name == "drop" || name == "bad-crc" || name == "bad-dlc") {
    parse_probability_fault(text, name, args, spec);
  } else {
    return false;
  }
  return true;
}

}  // namespace

FaultSpec parse_fault(std::string_view text) {
  FaultSpec spec;
  spec.text = std::string(text);
  if (parse_time_only(text, spec)) return spec;
  // A known fault without its arguments ("babble", "imu-silence", "torque-step"): say what it
  // needs rather than what character is missing.
  if (const std::string form = form_of(text); !form.empty()) {
    refuse(text, "'" + std::string(text) + "' needs its arguments: " + form);
  }
  if (text.substr(0, 7) == "babble@") {
    spec.kind = FaultSpec::Kind::kBabble;
    parse_time_and_duration(text, text.substr(7), false, spec);
    return spec;
  }
  const auto colon = text.find(':');
  if (colon == std::string_view::npos) refuse(text, "missing ':'");
  const std::string_view name = text.substr(0, colon);
  if (parse_with_arguments(text, name, text.substr(colon + 1), spec)) return spec;
  if (const std::string form = form_of(name); !form.empty()) {
    refuse(text, "'" + std::string(name) + "' takes the form " + form);
  }
  refuse(text, "unknown fault '" + std::string(name) + "'");
}

bool is_bus_fault(FaultSpec::Kind kind) {
  switch (kind) {
    case FaultSpec::Kind::kTorqueStep:
    case FaultSpec::Kind::kTorquePulse:
    case FaultSpec::Kind::kImbalance:
    case FaultSpec::Kind::kGyroNoise:
    case FaultSpec::Kind::kInertia:
      return false;
    default:
      return true;
  }
}

std::string_view bus_fault_names() {
  return "imu-silence, imu-stuck, imu-nan, esc-silence, drop, bad-crc, bad-dlc, foreign-flood, "
         "babble, node-restart, node-health, esc-refuse, power-cycle";
}

bool has_start_time(FaultSpec::Kind kind) {
  switch (kind) {
    case FaultSpec::Kind::kTorqueStep:
    case FaultSpec::Kind::kTorquePulse:
    case FaultSpec::Kind::kImuSilence:
    case FaultSpec::Kind::kImuStuck:
    case FaultSpec::Kind::kImuNan:
    case FaultSpec::Kind::kEscSilence:
    case FaultSpec::Kind::kForeignFlood:
    case FaultSpec::Kind::kBabble:
    case FaultSpec::Kind::kNodeRestart:
    case FaultSpec::Kind::kNodeHealth:
    case FaultSpec::Kind::kEscRefuse:
    case FaultSpec::Kind::kPowerCycle:
      return true;
    default:
      return false;
  }
}

namespace {

void earliest(double& at_s, double t_s) { at_s = std::min(at_s, t_s); }

std::size_t node_target(const FaultSpec& f) { return f.value == FaultSpec::kTargetEsc ? 1U : 0U; }

// A fault on the bus (is_bus_fault()) into `bus`: of several @T faults of one kind and target,
// the earliest wins.
void apply_bus_fault(const FaultSpec& f, BusFaults& bus) {
  const auto index = static_cast<std::size_t>(f.value);  // ESC index (esc-* faults)
  switch (f.kind) {
    case FaultSpec::Kind::kImuSilence:
      earliest(bus.imu_silence_at_s, f.at_s);
      break;
    case FaultSpec::Kind::kImuStuck:
      earliest(bus.imu_stuck_at_s, f.at_s);
      break;
    case FaultSpec::Kind::kImuNan:
      earliest(bus.imu_nan_at_s, f.at_s);
      break;
    case FaultSpec::Kind::kEscSilence:
      earliest(bus.esc_silence_at_s[index], f.at_s);
      break;
    case FaultSpec::Kind::kEscRefuse:
      earliest(bus.esc_refuse_at_s[index], f.at_s);
      break;
    case FaultSpec::Kind::kPowerCycle:
      earliest(bus.power_cycle_at_s, f.at_s);
      break;
    case FaultSpec::Kind::kDrop:
      bus.drop_probability = f.value;
      break;
    case FaultSpec::Kind::kBadCrc:
      bus.bad_crc_probability = f.value;
      break;
    case FaultSpec::Kind::kBadDlc:
      bus.bad_dlc_probability = f.value;
      break;
    case FaultSpec::Kind::kForeignFlood:
      bus.foreign_node_id = static_cast<int>(f.value);
      bus.foreign_flood_at_s = f.at_s;
      break;
    case FaultSpec::Kind::kBabble:
      earliest(bus.babble_at_s, f.at_s);
      bus.babble_until_s =
          f.duration_s > 0.0 ? f.at_s + f.duration_s : std::numeric_limits<double>::infinity();
      break;
    case FaultSpec::Kind::kNodeRestart:
      earliest(bus.node_restart_at_s[node_target(f)], f.at_s);
      break;
    case FaultSpec::Kind::kNodeHealth:
      if (f.at_s < bus.node_health_at_s[node_target(f)]) {
        bus.node_health_at_s[node_target(f)] = f.at_s;
        bus.node_health_level[node_target(f)] = static_cast<std::uint8_t>(f.level);
      }
      break;
    default:
      break;
  }
}

// A fault of the plant itself into `rig` and `out`.
void apply_plant_fault(const FaultSpec& f, RigParams& rig, PlantFaults& out) {
  switch (f.kind) {
    case FaultSpec::Kind::kTorqueStep:
      rig.disturbances.push_back({f.value, f.at_s, -1.0});
      break;
    case FaultSpec::Kind::kTorquePulse:
      rig.disturbances.push_back({f.value, f.at_s, f.duration_s});
      break;
    case FaultSpec::Kind::kImbalance:
      rig.imbalance_nm += f.value;
      break;
    case FaultSpec::Kind::kGyroNoise:
      out.gyro_noise_factor *= f.value;
      break;
    case FaultSpec::Kind::kInertia:
      rig.inertia *= f.value;
      break;
    default:
      break;
  }
}

}  // namespace

PlantFaults apply_faults(const std::vector<FaultSpec>& faults, RigParams& rig) {
  PlantFaults out;
  for (const auto& f : faults) {
    if (is_bus_fault(f.kind)) {
      apply_bus_fault(f, out.bus);
      out.has_bus_faults = true;
    } else {
      apply_plant_fault(f, rig, out);
    }
  }
  return out;
}

}  // namespace axisbench::emulator
