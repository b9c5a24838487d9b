#pragma once
// Fault and disturbance specifications, as given on the command line (`--fault SPEC`):
//   torque-step:NM@T      a torque of NM from T s on
//   torque-pulse:NM@T+D   a torque of NM from T s for D s
//   imbalance:NM          a constant thrust-imbalance torque
//   gyro-noise:FACTOR     gyro noise times FACTOR
//   inertia:FACTOR        plant inertia times FACTOR
// and, on the bus side (the emulated nodes):
//   imu-silence@T         the IMU node stops publishing at T s
//   imu-stuck@T           the IMU keeps publishing its last sample from T s on
//   imu-nan@T             the IMU publishes NaN rates from T s on (a failing sensor)
//   esc-silence:INDEX@T   the ESC with RawCommand index INDEX stops publishing at T s
//   drop:PROB             every frame the emulated nodes send is lost with probability PROB
//   bad-crc:PROB          every multi-frame transfer they send has a bad CRC with probability PROB
//   bad-dlc:PROB          every frame they send arrives with a shorter DLC with probability PROB
//   foreign-flood:NODE@T  from T s on, node NODE (not in the config) floods the bus with RawIMU
//                         (NaN rates), ESC Status and NodeStatus at the IMU rate: to be ignored
//   babble@T[+D]          from T s on (for D s), a babbling node keeps the bus at full load with
//                         top-priority frames: everyone's sends are refused
//   node-restart:imu|esc@T
//                         at T s the IMU node (imu) or every ESC node (esc) restarts as after a
//                         RestartNode request: it goes silent, its uptime starts again from 0,
//                         it asks for a node ID again (firmware profiles) with the same unique
//                         ID; the static profile's nodes are silent for 1 s instead
//   node-health:imu|esc:warning|error|critical@T
//                         from T s on the node(s) report that health in NodeStatus (and in
//                         GetNodeInfo's status)
//   power-cycle@T         at T s every firmware board loses power and boots: RAM lost (its node
//                         ID, RAM parameters, arming), flash kept; as node-restart of both in
//                         the static profile
//   esc-refuse:INDEX@T    from T s on the ESC driving RawCommand index INDEX (0-31) disarms
//                         itself: its output stays zero whatever it is commanded, it keeps
//                         publishing NodeStatus and Status, and its rpm falls to 0
// Times are seconds from the session's start (the CSV's t_s).

#include <array>
#include <cstdint>
#include <limits>
#include <string>
#include <string_view>
#include <vector>

#include "axisbench/emulator/rig_model.hpp"

namespace axisbench::emulator {

struct FaultSpec {
  static constexpr double kTargetImu = 0.0;
  static constexpr double kTargetEsc = 1.0;
  enum class Kind {
    kTorqueStep,
    kTorquePulse,
    kImbalance,
    kGyroNoise,
    kInertia,
    kImuSilence,
    kImuStuck,
    kImuNan,
    kEscSilence,
    kDrop,
    kBadCrc,
    kBadDlc,
    kForeignFlood,
    kBabble,
    kNodeRestart,
    kNodeHealth,
    kEscRefuse,
    kPowerCycle
  };
  Kind kind = Kind::kTorqueStep;
  double value = 0.0;  ///< N m, a factor, a probability, an ESC index or a node ID; for
                       ///< node-restart and node-health the target (kTargetImu, kTargetEsc)
  int level = 0;       ///< node-health: the NodeStatus health (1 warning, 2 error, 3 critical)
  double at_s = 0.0;
  double duration_s = -1.0;
  std::string text;  ///< as given
};

/// Bounds parse_fault() enforces on magnitudes: torques (N m) within +-kMaxFaultTorqueNm, factors
/// (gyro-noise, inertia) in [kMinFaultFactor, kMaxFaultFactor]. What the factor does to the
/// configured rig is checked against the config's ranges by the bench (session checks).
inline constexpr double kMaxFaultTorqueNm = 20.0;
inline constexpr double kMinFaultFactor = 1e-3;
inline constexpr double kMaxFaultFactor = 1e3;

/// The accepted forms, one per line, for error messages and --help.
std::string_view fault_spec_forms();

/// Parses one spec; throws std::invalid_argument naming the spec, why, and listing the accepted
/// forms.
FaultSpec parse_fault(std::string_view text);

/// Faults that act on the emulated rig's CAN nodes (not on its physics).
bool is_bus_fault(FaultSpec::Kind kind);
/// Their names, comma-separated, for messages.
std::string_view bus_fault_names();
/// Faults that start at a time T (`@T`); the others act for the whole session.
bool has_start_time(FaultSpec::Kind kind);

/// The faults the emulated bus nodes inject (times in s from the session start; infinity: never).
struct BusFaults {
  double imu_silence_at_s = std::numeric_limits<double>::infinity();
  double imu_stuck_at_s = std::numeric_limits<double>::infinity();
  double imu_nan_at_s = std::numeric_limits<double>::infinity();
  std::array<double, 32> esc_silence_at_s = filled_infinity();  ///< by RawCommand ESC index
  double drop_probability = 0.0;
  double bad_crc_probability = 0.0;
  double bad_dlc_probability = 0.0;
  int foreign_node_id = 0;  ///< 0: no foreign flood
  double foreign_flood_at_s = std::numeric_limits<double>::infinity();
  double babble_at_s = std::numeric_limits<double>::infinity();
  double babble_until_s = std::numeric_limits<double>::infinity();
  /// node-restart and node-health, by target: [0] the IMU node, [1] the ESC nodes.
  std::array<double, 2> node_restart_at_s{std::numeric_limits<double>::infinity(),
                                          std::numeric_limits<double>::infinity()};
  std::array<double, 2> node_health_at_s{std::numeric_limits<double>::infinity(),
                                         std::numeric_limits<double>::infinity()};
  std::array<std::uint8_t, 2> node_health_level{0, 0};
  std::array<double, 32> esc_refuse_at_s = filled_infinity();         ///< by RawCommand ESC index
  double power_cycle_at_s = std::numeric_limits<double>::infinity();  ///< every board boots

  static std::array<double, 32> filled_infinity() {
    std::array<double, 32> a{};
    a.fill(std::numeric_limits<double>::infinity());
    return a;
  }
};

/// What a set of faults does beyond the rig parameters.
struct PlantFaults {
  double gyro_noise_factor = 1.0;
  BusFaults bus;
  bool has_bus_faults = false;
};

/// Applies the faults to the rig parameters (torques, imbalance, inertia) and returns the rest.
PlantFaults apply_faults(const std::vector<FaultSpec>& faults, RigParams& rig);

}  // namespace axisbench::emulator
