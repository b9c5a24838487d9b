#pragma once
// The config's emulator sections ([rig], [imu], [emulator], with [mixer] and [esc] for the
// motors) as the emulator's own parameter types: for the code that builds an emulator (the
// built-in target, plant-emulator). config.hpp does not include the emulator's headers.

#include "axisbench/config/config.hpp"
#include "axisbench/emulator/imu_model.hpp"
#include "axisbench/emulator/rig_model.hpp"
#include "axisbench/emulator/rig_nodes.hpp"

namespace axisbench::bench {

/// The emulated rig: [rig] plus the motors of [mixer] and [esc] (faults are applied later).
emulator::RigParams rig_params(const Config& config);
emulator::ImuParams imu_params(const Config& config);
/// The emulated nodes' profile and telemetry ([emulator]); `store` is left null (the caller
/// owns the saved parameters).
emulator::EmulatorOptions emulator_options(const Config& config);

}  // namespace axisbench::bench
