#pragma once
// The checks a session's input passes before any folder is created or anything spins, in one
// place for every command that runs a session (run, calibrate, simulate, tune, identify): the
// config, the duration, the target profile and the faults. Each refusal throws, naming the
// option, spec or key, why, and what is allowed; none of them needs the rig.

#include <string>
#include <vector>

#include "axisbench/config/config.hpp"

namespace axisbench::bench {

/// The config of a session command: the defaults, then `file` (when not empty), then each
/// `--set` override in order; then the relations between keys (validate()) and the keys that
/// hold specs (validate_config_specs()). A relation that fails names the file and the overrides
/// it came from. Throws ConfigError.
Config load_session_config(const std::string& file, const std::vector<std::string>& overrides);

/// The keys that hold specs parse: identify.manoeuvre (a target profile) and identify.excitation
/// (an excitation). Throws ConfigError naming the key.
void validate_config_specs(const Config& config);

/// The shortest session duration that gives a closed loop with `config`, s: the pre-arm checks
/// (two IMU samples and an ESC Status at the configured rates, after the allocator's listening
/// time with `cold_bus_allocation`), session.calibration_s, session.spool_up_s and one control
/// step, rounded up to 0.1 s. A lower bound: a real bus's checks may take longer, and then the
/// session ends before arming, saying so.
double shortest_session_duration_s(const Config& config, bool cold_bus_allocation = false);

/// Session time at which the loop of a session with `config` closes, as the plans of `tune` and
/// `identify` count it: calibration then spool-up (the pre-arm checks, a few IMU periods, come
/// first and are left out).
double engage_time_s(const Config& config);

struct SessionInput {
  std::string profile_spec;  ///< the target profile of the closed loop
  double duration_s = 20.0;  ///< session time at which the loop opens
  std::vector<std::string> faults;
  bool calibrate_only = false;  ///< `calibrate`: no closed loop, no profile
  bool loop_closes = true;      ///< false: nothing behind the bus (loopback), the loop idles
  /// The roles get their node IDs by allocation on a cold bus (the built-in emulator's boards
  /// boot with the session): the pre-arm checks take at least the allocator's listening time.
  bool cold_bus_allocation = false;
};

/// Whether `config`'s roles wait for node-ID allocation when their boards boot with the session
/// (the built-in emulator without a state file keeping them powered; a firmware profile, the
/// allocator on, a role bound by unique ID).
bool allocates_on_cold_bus(const Config& config);

/// Refuses, before anything starts, input with which the session cannot do what it was asked:
/// an invalid config; a duration that is not finite or ends before the loop would close (the
/// pre-arm checks, with the allocator's listening time on a cold bus, then calibration and
/// spool-up; a session whose checks take longer is ended before arming by the session); a
/// profile whose peak is beyond safety.tilt_limit_rad or rig.stop_angle_rad, or whose frequency
/// is beyond the Nyquist frequency of control.step_s; a fault whose magnitude takes the rig
/// outside the config's ranges, that starts after the session's end, names an ESC index not in
/// can.esc_indices, floods from a configured node ID, or is given twice where only one acts.
/// Throws ConfigError (config) or std::invalid_argument (the rest), both exit status 2.
void check_session_input(const Config& config, const SessionInput& input);

}  // namespace axisbench::bench
