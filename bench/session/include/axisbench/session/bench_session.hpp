#pragma once
// The bench session (DESIGN.md section 5): the state machine idle/checks -> calibrating ->
// spool-up -> closed loop -> spool-down -> disarmed, any fault -> aborted, and the real-time
// loop that runs it at the control step T on absolute deadlines. The loop owns the clock (real
// or virtual); one tick() is one control step: poll the bus, close the IMU step, act on the
// operator's signals, run the state (one function per state; the calibration's accumulators
// and the monitors are units of their own: calibration_accumulator.hpp, session_monitors.hpp),
// send the command, hand the row to the recorder. A tick never allocates and never throws once
// the session runs.
//
// Safety: nothing spins unless `armed`; every abort sends zero to every ESC in the step that
// detected it and keeps sending zeros for session.zero_hold_s; the reason and time are kept.
// The end of the session and the operator's first stop spool down over session.spool_down_s
// under control (after a closed loop: the controller steers to the rig's rest angle with the
// torque the falling thrust allows); a second stop or any abort zeroes at once.

#include <array>
#include <atomic>
#include <bitset>
#include <cstdint>
#include <memory>
#include <string>

#include "axisbench/config/config.hpp"
#include "axisbench/control/axis_controller.hpp"
#include "axisbench/devices/imu_link.hpp"
#include "axisbench/devices/mixer.hpp"
#include "axisbench/record/recorder.hpp"
#include "axisbench/record/session_row.hpp"
#include "axisbench/rigbus/bench_node.hpp"
#include "axisbench/session/calibration_accumulator.hpp"
#include "axisbench/session/loop_clock.hpp"
#include "axisbench/session/operator_signals.hpp"
#include "axisbench/session/profile.hpp"
#include "axisbench/session/rig_connection.hpp"
#include "axisbench/session/session_monitors.hpp"

namespace axisbench::bench {

/// Steers the closed loop of a session (tuning: trials of candidate gains). Called in the loop
/// thread at every closed-loop step; must not allocate or block.
class SessionDirector {
 public:
  virtual ~SessionDirector() = default;
  /// Session time the loop closed at (the first closed-loop step).
  virtual void engaged(double t_s) = 0;
  /// The controller for this step. A different one than the last step's takes over bumplessly
  /// (reset at the current angle estimate).
  virtual control::AxisController& controller(double t_s) = 0;
  virtual double target(double t_s) = 0;
  /// Torque added to the controller's command (identification's excitation), N m.
  virtual double command_offset(double /*t_s*/) { return 0.0; }
  /// After each closed-loop step. True when the directed part is over (the session spools down).
  virtual bool observe(const SessionRow& row, bool has_truth) = 0;
};

/// Told once by BenchSession::start(), on the loop's thread, after the target started and
/// before session time zero is taken (so what it costs delays no step): `run` measures the
/// process's threads there.
class SessionStartObserver {
 public:
  virtual ~SessionStartObserver() = default;
  virtual void rig_started() = 0;
};

struct SessionPlan {
  Config config;
  std::string profile_spec = "hold:value=0";
  double duration_s = 10.0;  ///< session time at which spool-down starts
  bool armed = false;        ///< false: a dry run that checks the rig and sends zero commands
  bool calibrate_only = false;
  double accel_level_offset_rad = 0.0;  ///< from the calibration file: tilt read when level
  SessionDirector* director = nullptr;  ///< optional; outlives the session
  /// Optional, outlives the session: every row, in the loop thread, as it is handed to the
  /// recorder (in-memory simulations: tune's and identify's checks, benchmarks). Must not block.
  RowSink* row_sink = nullptr;
  SessionStartObserver* on_started = nullptr;  ///< optional; outlives the session
};

enum class SessionOutcome { kCompleted, kAborted, kRefused };

struct SessionCounters {
  std::uint64_t steps = 0;
  std::uint64_t overruns = 0;
  std::uint64_t skipped_steps = 0;
  std::uint64_t command_tx_failures = 0;
  std::uint64_t rows_not_queued = 0;
  double max_lateness_us = 0.0;
  double max_compute_us = 0.0;
};

struct SessionResult {
  SessionOutcome outcome = SessionOutcome::kCompleted;
  SessionState end_state = SessionState::kDisarmed;
  std::string reason;        ///< why it aborted or was refused; empty when completed
  double reason_t_s = -1.0;  ///< session time of the abort / refusal
  double gyro_bias_rad_s = 0.0;
  double rest_angle_rad = 0.0;  ///< accelerometer angle during calibration (level offset removed)
  double raw_level_rad = 0.0;   ///< raw accelerometer tilt during calibration
  bool operator_stop = false;
  std::string stop_signal;  ///< what the operator's (first or last) stop request was, if any
  /// The loop clock at session time 0 (CLOCK_MONOTONIC us on the real clock): lines the session
  /// up with other logs of the same machine, such as plant-emulator's truth log.
  std::uint64_t clock_start_us = 0;
  SessionCounters counters;
};

class BenchSession {
 public:
  /// Builds the controller, mixer and node. Throws ConfigError / std::invalid_argument on a bad
  /// plan (before anything is sent). `recorder` and `operator_signals` may be null.
  BenchSession(const SessionPlan& plan, LoopClock& clock, RigConnection& rig, Recorder* recorder,
               const OperatorSignals* operator_signals);
  ~BenchSession();

  /// Starts the rig and the session clock (session time 0 is now).
  void start();
  /// One control step (sleeps to its deadline first). False once the session is over.
  bool tick();
  /// Stops the rig; the result of the whole session.
  SessionResult finish();

  /// Runs start(), tick() until done, finish().
  SessionResult run();

  SessionState state() const { return state_; }
  double session_time_s() const;
  const rigbus::BenchNode& node() const { return *node_; }
  /// The bus parameters the node was built with (roles, bindings, the table loaded at start).
  const rigbus::RigBusParams& bus_params() const { return node_->params(); }
  const devices::ImuLink& imu() const { return imu_; }
  const control::AxisController& controller() const { return *active_; }
  const SessionRow& last_row() const { return row_; }

 private:
  // One control step: the dispatch, then one function per state.
  void step(std::uint64_t now_us, double lateness_us);
  void handle_operator_signals(std::uint64_t now_us, double t_s);
  void stop_if_unrecordable(std::uint64_t now_us);
  void step_idle(std::uint64_t now_us, double t_s);
  void step_checks(std::uint64_t now_us);
  void step_calibrating(std::uint64_t now_us, const devices::ImuStepMeasurement& m);
  void step_spool_up(std::uint64_t now_us, double t_s, const devices::ImuStepMeasurement& m);
  void step_closed_loop(std::uint64_t now_us, double t_s, const devices::ImuStepMeasurement& m);
  void step_spool_down(std::uint64_t now_us, const devices::ImuStepMeasurement& m);
  void step_disarmed(std::uint64_t now_us);
  void send_command(std::uint64_t now_us);
  void send_node_status(std::uint64_t now_us);
  /// ArmingStatus and SafetyState: on every change of "armed and the motors may spin" (so in
  /// the very step of an abort) and at the configured repeat rate.
  void send_arming_state(std::uint64_t now_us);
  void fill_row(std::uint64_t now_us, double t_s, double lateness_us,
                const devices::ImuStepMeasurement& m);
  void after_step(std::uint64_t now_us);
  void hand_over_row(std::uint64_t done_us);
  void count_step(double lateness_us, std::uint64_t done_us);

  void enter(SessionState state, std::uint64_t now_us);
  void abort(std::uint64_t now_us, const char* reason);
  void refuse(std::uint64_t now_us, const char* reason);
  /// Room for a reason naming two boards in full: role_problem_text() gives two node names (up
  /// to 80 characters each) and two unique IDs.
  static constexpr std::size_t kReasonChars = 512;
  /// The ESC firmware's own command watchdog, read from each AP_Periph ESC board (GetSet
  /// ESC_CMD_TIMO, one call a step): true once every ESC's is known good. A watchdog that is
  /// off (0) or shorter than two command periods sets `refuse_now` and says so in `why`.
  bool esc_watchdogs_ok(std::uint64_t now_us, std::array<char, kReasonChars>& why,
                        bool& refuse_now);
  /// Motor `motor`'s watchdog: true once known good, or when there is none to ask (AM32, a node
  /// that answers no GetNodeInfo, a board shared with a motor already asked).
  bool esc_watchdog_ok(int motor, std::uint64_t now_us, std::array<char, kReasonChars>& why,
                       bool& refuse_now);
  /// Asks motor `motor`'s board for its ESC_CMD_TIMO (GetSet); kAsking once the call is out.
  void ask_esc_watchdog(int motor, std::uint64_t now_us);
  /// The answer to that call, once there is one: a board that does not answer is asked three
  /// times, then refused.
  bool esc_watchdog_answer(int motor, std::array<char, kReasonChars>& why, bool& refuse_now);
  /// False (with `why`) when an armed session's checks ended too late for calibration,
  /// spool-up and a closed-loop step before plan.duration_s: nothing may spin then.
  bool loop_can_close(std::uint64_t now_us, std::array<char, kReasonChars>& why) const;
  enum class Watchdog : std::uint8_t { kUnknown, kAsking, kOk, kBad };
  /// What motor `motor`'s ESC_CMD_TIMO answer means: kBad (with `why`) for 0 or below two
  /// command periods, kOk otherwise (a board without the parameter included).
  Watchdog esc_timeout_verdict(int motor, const dronecan::GetSetResponse& answer,
                               std::array<char, kReasonChars>& why) const;
  /// A rig node reporting health ERROR or CRITICAL, or a stuck IMU: `why` says which.
  bool rig_node_in_trouble(std::array<char, kReasonChars>& why) const;
  /// The pre-arm checks in order (the first that fails says why): the rig's nodes present,
  /// none in trouble, every role on its bound board, the IMU at its rate, every ESC reporting.
  bool prearm_ok(std::uint64_t now_us, std::array<char, kReasonChars>& why) const;
  bool rig_nodes_present(std::array<char, kReasonChars>& why) const;
  /// A role bound by unique ID runs only on its own board, known by its GetNodeInfo.
  bool roles_on_their_boards(std::array<char, kReasonChars>& why) const;
  bool imu_rate_ok(std::uint64_t now_us, std::array<char, kReasonChars>& why) const;
  /// esc.Status from every ESC with telemetry, NodeStatus from every one without.
  bool escs_reporting(std::uint64_t now_us, std::array<char, kReasonChars>& why) const;
  /// Logs every node on the bus that is in no role of the config, with its unique ID (so the
  /// operator can bind it); returns how many.
  int log_unconfigured_nodes(std::uint64_t now_us) const;
  /// The node's queued events into the session log (health WARNING once per node).
  void log_node_events();
  /// A bus-off of the SocketCAN controller: logs what the interface check says to do about it.
  void log_bus_off(std::uint64_t now_us);
  /// Tracks, per ESC with telemetry, since when it reports 0 rpm while commanded.
  void track_zero_rpm(std::uint64_t now_us);
  /// "the IMU", "ESC 1", "ESC 0, 1", "not in the config": the role a node ID has (made once at
  /// construction, so the loop's log lines allocate nothing).
  const char* role_of(std::uint8_t node_id) const;
  /// Makes role_labels_ again from the node's params (roles follow their boards' node IDs).
  void label_roles();
  /// When a bound role was put on another node: says where its board is, once per role, and
  /// relabels (before arming only: the roles are held from calibration on).
  void follow_roles(std::uint64_t now_us);
  /// Writes the allocation table when it changed (after the loop).
  void save_allocation_table_if_changed();
  void finish_calibration(std::uint64_t now_us);
  void warn_if_bias_may_drift(std::uint64_t now_us, const CalibrationResult& calibration);
  void engage(std::uint64_t now_us, double t_s);
  double closed_loop_target(double t_s);
  /// The longest the spool-down's target takes from the reference at the stop to the rest
  /// angle, s: a stop asks for no manoeuvre sharper than a ramp (a step as large as the profile's
  /// would take the torque limit and, on the accelerometer's lever arm, read as tilt).
  static constexpr double kSpoolDownReturnS = 1.0;
  /// The spool-down's target at `now_us`: a ramp from spool_down_from_rad_ to the rest angle
  /// (calibration's rest_angle_rad) over half of session.spool_down_s, at most
  /// kSpoolDownReturnS, then the rest angle.
  double spool_down_target(std::uint64_t now_us) const;
  /// One step of the active controller towards `target_rad` (the row's target); its command.
  double controller_step(double target_rad, const devices::ImuStepMeasurement& m);
  /// Mixes `torque_nm`, clamped to +-`limit_nm`, around `base_fraction` of the base thrust; the
  /// applied torque is the controller's next input; the row's command columns.
  void command_torque(double torque_nm, double limit_nm, double base_fraction);
  /// Runs the monitors on this step's inputs (`closed_loop`: the closed loop's, after the
  /// controller's step; null in the other armed states); aborts and returns true if one trips.
  bool monitors_trip(std::uint64_t now_us, const devices::ImuStepMeasurement& m,
                     const ClosedLoopInputs* closed_loop);
  MonitorInputs monitor_inputs(std::uint64_t now_us, const devices::ImuStepMeasurement& m) const;
  double state_time_s(std::uint64_t now_us) const;
  bool motors_may_spin() const;
  /// The closed loop, or a spool-down that followed one: the controller steps (the row's target
  /// is the controller's).
  bool controller_running() const;

  SessionPlan plan_;
  Profile profile_;
  LoopClock& clock_;
  RigConnection& rig_;
  Recorder* recorder_;
  const OperatorSignals* signals_;
  std::uint64_t step_us_;
  /// The controller's angular acceleration over the interval this step's IMU samples cover
  /// (predicted by the previous step), for the lever-arm correction of the accelerometer angle.
  double accel_over_imu_interval_rad_s2_ = 0.0;
  double step_s_;
  devices::Mixer mixer_;
  devices::ImuLink imu_;
  std::unique_ptr<rigbus::BenchNode> node_;
  std::array<std::string, 128> role_labels_;  ///< role_of() by node ID
  std::uint64_t roles_generation_ = 0;        ///< the node's RoleMap generation labelled
  std::bitset<1 + devices::kMaxMotors> role_move_told_{};
  std::uint64_t role_conflict_since_us_ = 0;  ///< when the roles' current conflict began, 0: none
  std::array<Watchdog, devices::kMaxMotors> esc_watchdog_{};  ///< esc_watchdogs_ok()
  std::array<std::uint8_t, devices::kMaxMotors> esc_watchdog_asked_{};
  std::unique_ptr<control::AxisController> controller_;
  control::AxisController* active_ = nullptr;  ///< the controller of the closed loop

  SessionState state_ = SessionState::kChecks;
  std::uint64_t t0_us_ = 0;
  std::uint64_t state_since_us_ = 0;
  std::uint64_t step_index_ = 0;
  std::uint64_t zero_until_us_ = 0;
  std::uint64_t next_recorder_sync_us_ = 0;  ///< virtual clock: when to wait for the recorder
  std::uint64_t next_node_status_us_ = 0;
  std::uint64_t next_arming_state_us_ = 0;
  int arming_state_sent_ = -1;  ///< -1 before the first; else the armed flag last published
  bool finished_ = false;
  bool spool_down_controlled_ = false;     ///< the spool-down followed a closed loop
  double spool_down_from_rad_ = 0.0;       ///< the controller's reference when it began
  double spool_down_from_fraction_ = 1.0;  ///< of the base thrust, when it began
  int signals_handled_ = 0;
  double bias_ = 0.0;
  double applied_torque_ = 0.0;
  CalibrationAccumulator calibration_;
  SessionMonitors monitors_;
  // Engagement window: mean accelerometer angle over the last steps of spool-up.
  std::array<double, 16> engage_window_{};
  std::size_t engage_count_ = 0;
  std::uint64_t non_finite_at_arm_ = 0;
  // Rig node restarts seen when the session armed (the monitor counts the ones after it).
  std::uint32_t imu_restarts_at_arm_ = 0;
  std::array<std::uint32_t, devices::kMaxMotors> esc_restarts_at_arm_{};
  std::array<std::uint64_t, devices::kMaxMotors> zero_rpm_since_us_{};  ///< 0: not at 0 rpm
  std::array<double, devices::kMaxMotors> commanded_throttle_{};        ///< last sent, per motor
  std::bitset<128> health_warned_{};  ///< nodes whose health WARNING was logged
  std::string allocation_table_path_;
  std::uint64_t table_generation_saved_ = 0;
  std::uint64_t consecutive_overruns_ = 0;
  std::uint64_t consecutive_tx_failures_ = 0;
  transport::TxStatus last_tx_failure_ = transport::TxStatus::kOk;
  std::uint64_t bus_off_events_logged_ = 0;
  std::array<char, kReasonChars> reason_{};
  std::array<char, 64> stop_signal_{};
  SessionResult result_;
  SessionRow row_;
  devices::MixerOutput out_;
};

}  // namespace axisbench::bench
