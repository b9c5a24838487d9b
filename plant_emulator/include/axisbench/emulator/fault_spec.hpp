#pragma once
// Fault and disturbance specifications, as given on the command line (`--fault SPEC`):
//   torque-step:NM@T      a torque of NM from T s on
//   torque-pulse:NM@T+D   a torque of NM from T s for D s
//   imbalance:NM          a constant thrust-imbalance torque
//   gyro-noise:FACTOR     gyro noise times FACTOR
//   inertia:FACTOR        plant inertia times FACTOR
// Times are seconds from the session's start (the CSV's t_s).

#include <string>
#include <string_view>
#include <vector>

#include "axisbench/emulator/rig_model.hpp"

namespace axisbench::emulator {

struct FaultSpec {
  enum class Kind { torque_step, torque_pulse, imbalance, gyro_noise, inertia };
  Kind kind = Kind::torque_step;
  double value = 0.0;       ///< N m, or a factor
  double at_s = 0.0;
  double duration_s = -1.0;
  std::string text;         ///< as given
};

/// The accepted forms, one per line, for error messages and --help.
std::string_view fault_spec_forms();

/// Parses one spec; throws std::invalid_argument naming the spec and listing the accepted forms.
FaultSpec parse_fault(std::string_view text);

/// Plant-side effect of a set of faults.
struct PlantFaults {
  double gyro_noise_factor = 1.0;
};

/// Applies the faults to the rig parameters (torques, imbalance, inertia) and returns the rest.
PlantFaults apply_faults(const std::vector<FaultSpec>& faults, RigParams& rig);

}  // namespace axisbench::emulator
