#pragma once
// The bench configuration: one TOML file whose every key has a default (the paper's Table 1
// rig), a type and an allowed range. Any key can be overridden with `--set key=value`. Every bad
// key or value is refused with a ConfigError that names the key and what is allowed.

#include <array>
#include <cstdint>
#include <optional>
#include <span>
#include <stdexcept>
#include <string>
#include <vector>

#include <nlohmann/json_fwd.hpp>

#include "axisbench/control/controller_factory.hpp"
#include "axisbench/control/gain_design.hpp"
#include "axisbench/devices/imu_link.hpp"
#include "axisbench/devices/mixer.hpp"
#include "axisbench/rigbus/rig_bus_params.hpp"

namespace axisbench::bench {

class ConfigError : public std::runtime_error {
 public:
  ConfigError(std::string key, const std::string& message)
      : std::runtime_error(message), key_(std::move(key)) {}
  /// The offending key ("" when the error is not about one key, e.g. a TOML syntax error).
  const std::string& key() const { return key_; }

 private:
  std::string key_;
};

/// How a set of ADRC-EMC eigenvalues was given: as continuous-time bandwidths (rad/s, the same
/// loop at any control.step_s) or as per-step complementary eigenvalues gamma (Table 1's form,
/// tied to the step it was designed at).
enum class EigenvalueForm { kBandwidth, kPerStep };

/// One loop's eigenvalues in the form they were given; the other form is derived at the step.
template <std::size_t N>
struct Eigenvalues {
  std::array<double, N> bandwidth_rad_s{};  ///< read in the bandwidth form
  std::array<double, N> gamma{};            ///< read in the per-step form
  EigenvalueForm form = EigenvalueForm::kBandwidth;

  void set_bandwidths(const std::array<double, N>& w) {
    bandwidth_rad_s = w;
    form = EigenvalueForm::kBandwidth;
  }
  void set_gammas(const std::array<double, N>& g) {
    gamma = g;
    form = EigenvalueForm::kPerStep;
  }
  /// The per-step gammas at `step_s`: given, or 1 - exp(-w step_s).
  std::array<double, N> gammas(double step_s) const {
    if (form == EigenvalueForm::kPerStep) return gamma;
    std::array<double, N> g{};
    for (std::size_t i = 0; i < N; ++i)
      g[i] = control::gamma_from_bandwidth(bandwidth_rad_s[i], step_s);
    return g;
  }
  /// The bandwidths at `step_s`: given, or -ln(1 - gamma) / step_s (NaN for a gamma >= 1).
  std::array<double, N> bandwidths(double step_s) const {
    if (form == EigenvalueForm::kBandwidth) return bandwidth_rad_s;
    std::array<double, N> w{};
    for (std::size_t i = 0; i < N; ++i) w[i] = control::bandwidth_from_gamma(gamma[i], step_s);
    return w;
  }
};

/// The range of can.bitrate, bit/s: the classic CAN bitrates SocketCAN drivers take.
inline constexpr std::int64_t kCanBitrateMin = 10'000;
inline constexpr std::int64_t kCanBitrateMax = 1'000'000;

struct Config {
  struct Control {
    control::ControllerKind controller = control::ControllerKind::kAdrcEmc;
    double step_s = 0.020;
    double actuator_pole = 13.8;  // beta = 0.276 at 20 ms
    double inertia = 0.04;
    double torque_limit_nm = 1.5;
    // Table 1, given as the bandwidths that map back to its gammas exactly at 20 ms, so that
    // another control.step_s alone gives the same continuous-time loop.
    Eigenvalues<3> guidance{control::kTable1TrackingBandwidths, {0.276, 0.276, 0.276}};
    Eigenvalues<3> feedback{control::kTable1TrackingBandwidths, {0.276, 0.276, 0.276}};
    Eigenvalues<4> predictor{control::kTable1PredictorBandwidths, {0.276, 0.300, 0.400, 0.500}};
    std::string known_torque = "none";  // "none" | "pendulum"
    double pendulum_mgl_nm = 0.0;
    control::InternalModel internal_model = control::InternalModel::kPaper;  // ADRC-EMC's predictor
    // Beyond the paper: the predictor's gains placed ("eigenvalues", control.predictor_*) or the
    // steady-state Kalman gains for disturbances of these bandwidths against the gyro's noise.
    control::PredictorDesign predictor_design = control::PredictorDesign::kEigenvalues;
    double kalman_step_bandwidth = 15.0;  // rad/s, torque steps (xd1 random walk)
    double kalman_ramp_bandwidth = 10.0;  // rad/s, torque drifts (xd2 random walk)
    double rejection_lead = 1.0;          // weight of xd2 / beta in the rejection (1: eq. 15)
    double command_filter_hz = 0.0;       // first-order low-pass on the command (0: none, eq. 15)
    bool angle_aiding = false;            // beyond the paper: x1 aided by the accelerometer
    double angle_aiding_crossover_hz = 0.05;
  } control;
  /// Minimum stability margins of a design (axisbench design, tune's pre-check; docs/design.md
  /// says where they are enforced) and the timing the margins are computed with.
  struct Design {
    double min_gain_margin = 2.0;        ///< 6 dB; 0 turns the check off
    double min_phase_margin_deg = 35.0;  ///< 0 turns the check off
    /// Refuse, in validate(), a config whose controller is below the minimums (run, simulate,
    /// every command). Off by default: the paper's Table 1 design has a gain margin of 1.54.
    bool enforce_margins = false;
    double command_delay_s = 0.0;  ///< latency tick -> actuator assumed by the margins, s
  } design;
  control::CascadePidParams pid;    // .model unused: taken from [control]
  control::LinearAdrcParams ladrc;  // .model unused: taken from [control]
  struct Mixer {
    std::string geometry = "plus";
    double inter_axis_m = 0.5;
    double base_thrust_n = 4.0;
  } mixer;
  struct Esc {
    double max_thrust_n = 10.0;
    double quadratic_fraction = 0.8;
    int command_bits = 12;
    /// esc.telemetry: whether each ESC sends esc.Status (one entry: every ESC). An ESC without
    /// telemetry has its NodeStatus as liveness (AP_Periph sends Status only with telemetry).
    /// (Bytes 0/1, not std::vector<bool>: GCC 12 warns inside its bit references.)
    std::vector<std::uint8_t> telemetry{1};
  } esc;
  /// The emulated rig's physics, the truth the controller's model is compared with
  /// (emulator_config.hpp: rig_params() adds the motors of [mixer] and [esc]).
  struct Rig {
    double inertia = 0.04;        ///< kg m^2 about the pivot
    double actuator_pole = 13.8;  ///< rad/s, each motor's thrust lag
    double mass_kg = 2.5;
    double cog_offset_m = 0.0;        ///< CoG below the pivot (> 0: stable pendulum)
    double viscous_friction = 0.002;  ///< N m per rad/s
    double coulomb_friction_nm = 0.004;
    double imbalance_nm = 0.0;     ///< constant torque (e.g. unequal props)
    double stop_angle_rad = 0.7;   ///< mechanical stops at +-this angle
    double plant_step_s = 0.0005;  ///< the emulator's RK4 step
    double initial_angle_rad = 0.0;
    /// The emulated rig rests on its lock until the mean motor thrust reaches this fraction of
    /// the base thrust (0: no lock, always free). Used where nobody tells the rig the session
    /// phase (over the bus).
    double lock_release_fraction = 0.95;
  } rig;
  /// The IMU: its rate and axis (the bench reads both) and the emulated sensor's errors
  /// (emulator_config.hpp: imu_params()).
  struct Imu {
    double rate_hz = 200.0;
    std::string axis = "x";              ///< the sensor axis about the rig's: x, -x, y, -y
    double gyro_noise_density = 3e-4;    ///< rad/s/sqrt(Hz)
    double gyro_bias_rad_s = 0.01;       ///< constant bias about every axis
    double gyro_bias_walk = 2e-5;        ///< rad/s/sqrt(s)
    double accel_noise_density = 0.003;  ///< m/s^2/sqrt(Hz)
    double lever_arm_m = 0.05;           ///< IMU height above the pivot
    double vibration_mps2 = 0.3;         ///< at full throttle
    double vibration_hz = 87.0;
  } imu;
  struct Can {
    std::int64_t bench_node_id = 100;
    std::int64_t imu_node_id = 20;
    /// Both motors on the emulated AP_Periph ESC board (one node carrying several ESC indices,
    /// as one AP_Periph board driving several ESCs).
    std::vector<std::int64_t> esc_node_ids{30, 30};
    std::vector<std::int64_t> esc_indices{0, 1};
    std::int64_t id_raw_command = 1030;
    std::int64_t id_esc_status = 1034;
    std::int64_t id_raw_imu = 1003;
    std::int64_t id_node_status = 341;
    /// 7, one above HIGH (8), as ArduPilot's AP_DroneCAN sends it so that it wins over the
    /// other outputs (libraries/AP_DroneCAN/AP_DroneCAN.cpp, init():
    /// `esc_raw.set_priority(CANARD_TRANSFER_PRIORITY_HIGH - 1)`).
    std::int64_t priority_raw_command = 7;
    std::int64_t priority_raw_imu = 16;
    std::int64_t priority_esc_status = 24;
    std::int64_t priority_node_status = 31;
    std::int64_t priority_arming = 24;
    double esc_status_hz = 50.0;
    double node_status_hz = 1.0;
    /// ArmingStatus and SafetyState repeat rate (also sent on every change).
    double arming_state_hz = 2.0;
    /// The ESC firmware's own command watchdog (AP_Periph ESC_CMD_TIMO): an ESC that hears no
    /// RawCommand for this long stops its motor. The emulated ESCs apply it.
    double esc_command_timeout_s = 0.25;
    double tx_retry_budget_s = 0.0005;
    /// The bus's bitrate, bit/s: a SocketCAN interface (--can) running at another is refused.
    std::int64_t bitrate = 1'000'000;
    /// Run the dynamic node-ID allocator (nodes with CAN_NODE 0 ask for an ID).
    bool allocator = true;
    /// Where the allocator keeps its table ("" = in memory only); "~/" is $HOME.
    std::string allocation_table = "~/.local/share/axisbench/allocation.toml";
    /// Role bindings by unique ID (32 hex digits; "" = bound by node ID only): the allocator
    /// grants the role's node ID to that unique ID; esc_unique_ids is empty or one per ESC (""
    /// entries allowed). The defaults are the emulated AP_Periph boards' fixed IDs
    /// (docs/emulator.md: "AXBEMU", the board's role byte, zeros), bound as a lab binds its own
    /// boards once, so that a default session against the built-in emulator works out of the
    /// box. A real rig: its boards' IDs (session.log names those of nodes in no role), or "", [].
    std::string imu_unique_id = "415842454d5501000000000000000000";
    std::vector<std::string> esc_unique_ids{"415842454d5502000000000000000000",
                                            "415842454d5502000000000000000000"};
  } can;
  /// The built-in emulator and plant-emulator: how the emulated rig's nodes behave on the bus
  /// (docs/emulator.md).
  struct Emulator {
    /// "static" (configured node IDs, the bench's own assumptions), "ap_periph" (ArduPilot
    /// AP_Periph IMU and ESC boards, the default: every session exercises node-ID allocation
    /// and SafetyState arming as a real rig does) or "am32" (one AM32 ESC per motor, the
    /// AP_Periph IMU).
    std::string profile = "ap_periph";
    /// The AP_Periph ESC board has ESC telemetry (esc.Status); AM32 always sends it.
    bool esc_telemetry = true;
    /// The built-in emulator's saved node parameters (NodeParamStore file, as
    /// `plant-emulator --state FILE`); "" keeps them in memory for the process's life.
    std::string state_file;
  } emulator;
  struct Session {
    double calibration_s = 2.0;
    double spool_up_s = 1.0;
    double spool_down_s = 1.0;
    std::int64_t seed = 1;
    std::string calibration_file = "logs/calibration.json";
    double zero_hold_s = 0.5;     ///< zeros keep being sent this long after an abort
    double status_line_hz = 4.0;  ///< live status line rate (console, not a bus message)
    /// Real clock: wake this long before each step's deadline and spin to it (0: sleep all
    /// the way). RealLoopClock says what it buys and costs.
    double wake_ahead_s = 0.0;
  } session;
  struct Identify {
    std::string excitation = "multisine:amp=0.5,f0=1,f1=8,n=12";
    double duration_s = 24.0;             ///< length of the excitation
    double settle_s = 2.0;                ///< hold before it
    double max_amplitude_fraction = 0.5;  ///< excitation peak <= this x control.torque_limit_nm
    std::string manoeuvre = "square:low=0,high=0.1,period=4";  ///< for the proposed tune plan
  } identify;
  std::string identify_pendulum_text = "no";  ///< identify.pendulum: also estimate m g l
  struct Safety {
    /// Pre-arm: the IMU and every ESC present and heard within this. A cold bus with dynamic
    /// node-ID allocation needs seconds (AP_Periph and AM32 ask about once a second per stage,
    /// three stages, 0.6-1 s apart; the allocator first listens 1.1 s): the emulated AP_Periph
    /// boards pass at 3.0-4.0 s, the AM32 ESCs at 3.9-5.0 s (seeds 1-8, docs/emulator.md), near
    /// the protocol's worst case (~5.1 s). 10 s is twice that, room for a real board's boot.
    double checks_timeout_s = 10.0;
    double imu_min_rate_fraction = 0.8;    ///< pre-arm: IMU rate at least this x imu.rate_hz
    double still_rate_limit_rad_s = 0.02;  ///< calibration: |gyro rate - bias| must stay below
    /// Calibration: |gyro bias| at most this. 0.35 rad/s (20 deg/s) is the widest zero-rate
    /// offset among common MEMS gyros' datasheets (MPU-6000 initial ZRO tolerance +-20 deg/s;
    /// ICM-42688-P +-0.5, BMI088 +-1); beyond it the rig turns or the sensor is broken.
    double gyro_bias_limit_rad_s = 0.35;
    double imu_silence_timeout_s = 0.05;  ///< armed: abort after this long without RawIMU
    std::int64_t imu_stuck_samples = 20;  ///< armed: abort after this many identical samples
    double esc_silence_timeout_s = 0.2;   ///< armed: abort after this long without an ESC Status
    /// Armed: an ESC without telemetry aborts after this long without its NodeStatus (DSDL
    /// NodeStatus OFFLINE_TIMEOUT_MS).
    double node_silence_timeout_s = 3.0;
    /// Armed: an ESC with telemetry commanded at least this throttle fraction but reporting
    /// 0 rpm for longer than esc_spin_timeout_s aborts (it disarmed itself).
    double esc_spin_min_throttle = 0.1;
    double esc_spin_timeout_s = 0.5;
    /// An ESC reporting at most this speed counts as not spinning, rpm: telemetry noise or a
    /// rotor creeping (coasting, or turned by the other rotor's air) must not hide an ESC that
    /// refuses; far below the slowest commanded speed (~2000 rpm at the 10 % floor above).
    double esc_spin_min_rpm = 300.0;
    double tilt_limit_rad = 0.35;  ///< abort beyond this angle (estimate or accelerometer)
    double tracking_error_limit_rad = 0.1;
    double overrun_late_us = 0.0;  ///< a step later than this is an overrun; 0: T/2
    /// Drift watch (closed loop): the estimate minus the accelerometer angle, low-pass filtered
    /// with this time constant, s (long against the lever-arm and vibration terms of the
    /// accelerometer, short against a gyro-bias drift).
    double drift_time_constant_s = 5.0;
    /// Abort when the filtered |estimate - accelerometer| exceeds this, rad (warning at half);
    /// 0 turns the drift watch off. 0.1: with angle aiding the hour's filtered maximum is 0.005
    /// (docs/safety.md); without it every bias-walk hour trips it well before the tilt limit.
    double drift_limit_rad = 0.1;
    /// Overruns in a row may last this long (budget_steps at the step); 5 steps at 20 ms.
    double overrun_budget_s = 0.1;
    /// RawCommand may fail to go out this long in a row (budget_steps); 3 steps at 20 ms.
    double tx_failure_budget_s = 0.06;
  } safety;
  /// Not a key: what loading noticed that is allowed but should change (a key given by its old
  /// name). Each text once; the command line prints them and a session writes them to
  /// session.log.
  std::vector<std::string> warnings;
};

/// Every key with its allowed values and default, one per line ("control.step_s  a number in
/// [0.001, 0.1]  (default 0.02)"), for --help and docs.
std::string config_reference();
/// The dotted names of every key.
std::vector<std::string> config_key_names();
/// The allowed range of a number or integer key (nullopt for other keys and unknown names).
struct KeyRange {
  double lo, hi;
};
std::optional<KeyRange> config_key_range(const std::string& name);

/// Reads a TOML file over the defaults. Throws ConfigError (unknown key, wrong type, out of
/// range, a key given by its old and new name) naming the key and, for file errors, the file
/// and line. An old key name adds a warning to `config.warnings`.
void load_config_file(Config& config, const std::string& path);
/// Same, from TOML text; `source_name` appears in messages.
void load_config_text(Config& config, const std::string& text, const std::string& source_name);

/// Applies one `key=value` override. The value is read as TOML (so 0.1, 3, [1, 2], "x");
/// a bare word that is not TOML is taken as a string.
void apply_override(Config& config, const std::string& assignment);
/// Applies `--set` overrides in order, after refusing a key given by both its old and its new
/// name among them (ConfigError naming both).
void apply_overrides(Config& config, const std::vector<std::string>& assignments);

/// A key renamed to say what it is. Its old name is still read, in files and overrides, and adds
/// a warning naming the new one to Config::warnings; giving both names in one file, or both
/// among the overrides, is refused. The effective config (config_to_toml, config_to_json) uses
/// the new names only.
struct RenamedKey {
  const char* old_name;
  const char* new_name;
};
const std::vector<RenamedKey>& renamed_config_keys();

/// Checks the relations between keys (inconsistent pairs) and designs the controller once to
/// refuse bad gain sets; with design.enforce_margins also computes the controller's stability
/// margins and refuses a design below design.min_* (design_check.hpp). Throws ConfigError naming
/// the key(s).
void validate(const Config& config);

/// The keys whose values were derived rather than given (the other form of each eigenvalue set:
/// control.*_gamma when the bandwidths were given, and the reverse), for session.json.
std::vector<std::string> derived_config_keys(const Config& config);

/// A budget in seconds as whole control steps: round(budget_s / step_s), at least 1.
std::int64_t budget_steps(double budget_s, double step_s);

/// Every key and its value, as a JSON object of sections (derived keys with their derived
/// values; a bandwidth that has no real equivalent, for a gamma >= 1, is null).
nlohmann::json config_to_json(const Config& config);
/// Every key and its value, as a TOML document; with `sections`, those sections only (in the
/// config's order), every key of each.
std::string config_to_toml(const Config& config, const std::vector<std::string>& sections = {});
/// `text` as a TOML string value, quoted and escaped (toml++'s formatter), for any file that
/// writes a free text (a path, a label) into TOML: it reads back as `text`.
std::string toml_quoted(const std::string& text);

// Typed parameter sets for the modules, derived from the config.
control::AxisModelParams axis_model_params(const Config& config);
control::ControllerParams controller_params(const Config& config);
/// The parameters of the controller control.controller names.
control::ControllerSpec controller_spec(const Config& config);
devices::MixerParams mixer_params(const Config& config);
devices::ImuAxisMapping imu_mapping(const Config& config);
/// Node IDs, ESC indices, priorities, data type IDs and rates of the rig's bus, the role
/// bindings and esc.telemetry (the allocation table is not read here: see
/// load_allocation_table()).
rigbus::RigBusParams rig_bus_params(const Config& config);

/// can.allocation_table with a leading "~/" replaced by $HOME ("" stays "").
std::string allocation_table_path(const Config& config);
/// Reads an allocation table file ([[node]] unique_id = "32 hex", node_id = N). A missing file
/// is an empty table. Throws ConfigError (key can.allocation_table) naming the file and the
/// entry for a malformed entry, a node ID outside 1..127, or an ID or unique ID listed twice.
std::vector<dronecan::AllocationEntry> load_allocation_table(const std::string& path);
/// Writes the table (creating its folder) through a temporary file renamed over the old one, so
/// a crash leaves the old table or the new one. Throws std::runtime_error naming the file.
void save_allocation_table(const std::string& path,
                           std::span<const dronecan::AllocationEntry> table);

}  // namespace axisbench::bench
