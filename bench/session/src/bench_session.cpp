#include "axisbench/session/bench_session.hpp"

#include <algorithm>
#include <cmath>
#include <csignal>

#include "axisbench/control/angle_aiding.hpp"
#include "axisbench/control/controller_factory.hpp"
#include "axisbench/dronecan/messages.hpp"
#include "axisbench/session/session_budget.hpp"
#include "format_into.hpp"

namespace axisbench::bench {
namespace {

std::uint64_t seconds_to_us(double s) { return static_cast<std::uint64_t>(std::llround(s * 1e6)); }

CalibrationLimits calibration_limits(const Config::Safety& safety) {
  CalibrationLimits limits;
  limits.still_rate_limit_rad_s = safety.still_rate_limit_rad_s;
  limits.tilt_limit_rad = safety.tilt_limit_rad;
  limits.gyro_bias_limit_rad_s = safety.gyro_bias_limit_rad_s;
  return limits;  // the tilt spread limit: the unit's own
}

}  // namespace

const char* stop_signal_description(int signo) noexcept {
  switch (signo) {
    case 0:
      return "stop request";
    case SIGINT:
      return "SIGINT (Ctrl-C)";
    case SIGTERM:
      return "SIGTERM";
    case SIGHUP:
      return "SIGHUP (the terminal or SSH session hung up)";
    case SIGQUIT:
      return "SIGQUIT";
    case SIGPIPE:
      return "SIGPIPE (sent by another process)";
    default:
      return "a stop signal";
  }
}

BenchSession::BenchSession(const SessionPlan& plan, LoopClock& clock, RigConnection& rig,
                           Recorder* recorder, const OperatorSignals* operator_signals)
    : plan_(plan),
      profile_(Profile::parse(plan.profile_spec, plan.duration_s)),
      clock_(clock),
      rig_(rig),
      recorder_(recorder),
      signals_(operator_signals),
      step_us_(seconds_to_us(plan.config.control.step_s)),
      step_s_(plan.config.control.step_s),
      mixer_(mixer_params(plan.config)),
      imu_(imu_mapping(plan.config), 1.0 / plan.config.imu.rate_hz),
      calibration_(plan.config.control.step_s),
      monitors_(plan.config) {
  validate(plan.config);
  rigbus::RigBusParams bus = rig_bus_params(plan.config);
  allocation_table_path_ = allocation_table_path(plan.config);
  bus.allocation_table = load_allocation_table(allocation_table_path_);
  try {
    node_ = std::make_unique<rigbus::BenchNode>(bus, rig.bus(), imu_);
  } catch (const std::invalid_argument& e) {
    // Bindings against the config were checked by validate(): what is left is the table file.
    throw ConfigError("can.allocation_table",
                      fmt::format("can.allocation_table {}: {}", allocation_table_path_, e.what()));
  }
  if (recorder_ != nullptr) node_->set_tap(recorder_);
  label_roles();
  controller_ = control::make_controller(controller_spec(plan.config));
  active_ = controller_.get();
  out_ = mixer_.zero();
}

BenchSession::~BenchSession() = default;

double BenchSession::session_time_s() const {
  return static_cast<double>(clock_.now_us() - t0_us_) * 1e-6;
}

double BenchSession::state_time_s(std::uint64_t now_us) const {
  return static_cast<double>(now_us - state_since_us_) * 1e-6;
}

bool BenchSession::controller_running() const {
  return state_ == SessionState::kClosedLoop ||
         (state_ == SessionState::kSpoolDown && spool_down_controlled_);
}

bool BenchSession::motors_may_spin() const {
  return state_ == SessionState::kSpoolUp || state_ == SessionState::kClosedLoop ||
         state_ == SessionState::kSpoolDown;
}

void BenchSession::start() {
  rig_.start(clock_.now_us());
  if (plan_.on_started != nullptr) plan_.on_started->rig_started();
  t0_us_ = clock_.now_us();
  result_.clock_start_us = t0_us_;
  state_since_us_ = t0_us_;
  next_node_status_us_ = t0_us_;
  imu_.reset(t0_us_);
  // With nothing behind the bus there is nothing to check or calibrate: a dry run to the end.
  state_ = rig_.has_rig() ? SessionState::kChecks : SessionState::kIdle;
  if (recorder_ != nullptr) {
    recorder_->event(
        0, EventLevel::kInfo, "session start: {} on {}, {}",
        plan_.calibrate_only ? "calibration" : (plan_.armed ? "armed" : "dry run (not armed)"),
        rig_.description(), plan_.profile_spec);
    if (!rig_.has_rig()) {
      recorder_->event(0, EventLevel::kInfo,
                       "no rig behind the bus: no checks, no calibration; the loop idles "
                       "(zero commands) to {:.3f} s",
                       plan_.duration_s);
    }
    const auto& p = node_->params();
    for (const dronecan::AllocationEntry& e : node_->set_aside_entries()) {
      std::string roles;
      if (e.node_id == p.imu_node_id) roles = "the IMU";
      for (int k = 0; k < p.esc_count; ++k) {
        const auto kk = static_cast<std::size_t>(k);
        if (p.esc_node_ids[kk] != e.node_id) continue;
        roles += fmt::format("{}ESC {}", roles.empty() ? "" : ", ", p.esc_indices[kk]);
      }
      recorder_->event(0, EventLevel::kWarning,
                       "allocation table {}: its entry node {} = {} is stale here: {} has node "
                       "ID {} as a static node (no unique ID bound), and the static node wins; "
                       "the entry stays in the file, unused in this session",
                       allocation_table_path_, e.node_id, rigbus::unique_id_hex(e.unique_id), roles,
                       e.node_id);
    }
  }
}

void BenchSession::enter(SessionState state, std::uint64_t now_us) {
  if (recorder_ != nullptr) {
    recorder_->event(now_us - t0_us_, EventLevel::kInfo, "{:.3f} s: {} -> {}",
                     static_cast<double>(now_us - t0_us_) * 1e-6, state_name(state_),
                     state_name(state));
  }
  // The loop closed: the spool-down keeps it closed, from where its reference is now. From
  // spool-up it never was: zero torque.
  if (state == SessionState::kSpoolDown) {
    spool_down_controlled_ = state_ == SessionState::kClosedLoop;
    spool_down_from_rad_ = active_->status().ref_angle_rad;
    // A stop during spool-up falls from the thrust reached, never back up to the base.
    const double spool_up_s = plan_.config.session.spool_up_s;
    spool_down_from_fraction_ = state_ == SessionState::kSpoolUp && spool_up_s > 0.0
                                    ? std::min(1.0, state_time_s(now_us) / spool_up_s)
                                    : 1.0;
  }
  state_ = state;
  state_since_us_ = now_us;
  if (state == SessionState::kDisarmed || state == SessionState::kAborted) {
    zero_until_us_ = now_us + seconds_to_us(plan_.config.session.zero_hold_s);
  }
}

void BenchSession::abort(std::uint64_t now_us, const char* reason) {
  if (state_ == SessionState::kAborted) return;
  format_into(reason_, "{}", reason);
  result_.reason_t_s = static_cast<double>(now_us - t0_us_) * 1e-6;
  result_.outcome = SessionOutcome::kAborted;
  if (recorder_ != nullptr) {
    recorder_->event(now_us - t0_us_, EventLevel::kError,
                     "{:.3f} s: ABORT in {}: {} (all ESCs zeroed)", result_.reason_t_s,
                     state_name(state_), reason);
  }
  enter(SessionState::kAborted, now_us);
}

void BenchSession::refuse(std::uint64_t now_us, const char* reason) {
  format_into(reason_, "pre-arm check refused: {}", reason);
  result_.reason_t_s = static_cast<double>(now_us - t0_us_) * 1e-6;
  result_.outcome = SessionOutcome::kRefused;
  if (recorder_ != nullptr) {
    recorder_->event(now_us - t0_us_, EventLevel::kError, "{:.3f} s: {}", result_.reason_t_s,
                     reason_.data());
  }
  enter(SessionState::kDisarmed, now_us);
}

const char* BenchSession::role_of(std::uint8_t node_id) const {
  return role_labels_[node_id & 0x7FU].c_str();
}

void BenchSession::label_roles() {
  for (std::size_t id = 0; id < role_labels_.size(); ++id) {
    const auto node_id = static_cast<std::uint8_t>(id);
    const std::string role = rigbus::role_label(node_->params(), node_id);
    role_labels_[id] = node_id == node_->params().imu_node_id
                           ? "the " + role  // "the IMU" (or "the IMU, ESC 0")
                           : (role.empty() ? "not in the config" : role);
  }
  roles_generation_ = node_->roles().generation();
}

void BenchSession::follow_roles(std::uint64_t now_us) {
  if (node_->roles().generation() == roles_generation_) return;
  label_roles();
  if (recorder_ == nullptr) return;
  const auto roles = node_->roles().roles();
  for (std::size_t i = 0; i < roles.size(); ++i) {
    const rigbus::RoleSlot& r = roles[i];
    if (!r.moved() || !r.unique_id || role_move_told_.test(i)) continue;
    // One line a board: the roles it holds ("ESC 0, 1") told together.
    for (std::size_t j = 0; j < roles.size(); ++j) {
      if (roles[j].unique_id == r.unique_id) role_move_told_.set(j);
    }
    recorder_->event(now_us - t0_us_, EventLevel::kWarning, "{}",
                     rigbus::moved_role_note(r, rigbus::roles_of_board(roles, *r.unique_id)));
  }
}

namespace {

std::array<char, 33> hex_of(const dronecan::UniqueId& id) {
  constexpr char kHex[] = "0123456789abcdef";
  std::array<char, 33> out{};
  for (std::size_t i = 0; i < id.size(); ++i) {
    out[2 * i] = kHex[id[i] >> 4U];
    out[2 * i + 1] = kHex[id[i] & 0xFU];
  }
  return out;
}

}  // namespace

int BenchSession::log_unconfigured_nodes(std::uint64_t now_us) const {
  const auto& dir = node_->directory();
  int n = 0;
  for (unsigned id = 1; id < 128; ++id) {
    const auto node_id = static_cast<std::uint8_t>(id);
    const auto& r = dir.node(node_id);
    if (!r.seen || node_id == node_->params().bench_node_id ||
        std::string_view(role_of(node_id)) != "not in the config") {
      continue;
    }
    ++n;
    if (recorder_ == nullptr) continue;
    const auto hex = hex_of(r.unique_id);
    recorder_->event(now_us - t0_us_, EventLevel::kWarning,
                     "node {} on the bus is not in the config: '{}', unique ID {}, ID {}; bind "
                     "it with can.imu_unique_id or can.esc_unique_ids",
                     id, r.name_view(), r.unique_id_known ? hex.data() : "unknown",
                     rigbus::to_string(r.origin));
  }
  return n;
}

bool BenchSession::esc_watchdogs_ok(std::uint64_t now_us, std::array<char, kReasonChars>& why,
                                    bool& refuse_now) {
  for (int k = 0; k < mixer_.motor_count(); ++k) {
    if (!esc_watchdog_ok(k, now_us, why, refuse_now)) return false;
  }
  return true;
}

bool BenchSession::esc_watchdog_ok(int motor, std::uint64_t now_us,
                                   std::array<char, kReasonChars>& why, bool& refuse_now) {
  const auto& c = plan_.config;
  const auto& p = node_->params();
  const auto kk = static_cast<std::size_t>(motor);
  Watchdog& state = esc_watchdog_[kk];
  if (state == Watchdog::kOk) return true;
  const std::uint8_t id = p.esc_node_ids[kk];
  // One board carrying several motors answers once for all of them.
  for (std::size_t j = 0; j < kk && state == Watchdog::kUnknown; ++j) {
    if (p.esc_node_ids[j] == id) state = esc_watchdog_[j];
  }
  if (state == Watchdog::kOk) return true;
  const auto& rec = node_->directory().node(id);
  // AM32 has no such parameter (a fixed 250 ms in DroneCAN.c DroneCAN_update()); a node that
  // answers no GetNodeInfo (the static emulator, whose watchdog is can.esc_command_timeout_s,
  // checked with the config) cannot be asked.
  if (rec.info_given_up || (rec.info_known && !rec.name_view().starts_with("org.ardupilot."))) {
    state = Watchdog::kOk;
    return true;
  }
  if (!rec.info_known) {
    // A role bound by unique ID has its board's identity (pre-arm waits for it). A role bound
    // by node ID only is not held up by a node slow to answer GetNodeInfo, or deaf to it.
    if (!node_->configured().esc_unique_ids[kk]) return true;
    format_into(why, "ESC {} (node {}): waiting for its GetNodeInfo", c.can.esc_indices[kk], id);
    return false;
  }
  if (state == Watchdog::kUnknown) {
    ask_esc_watchdog(motor, now_us);
    format_into(why, "ESC {} (node {}): reading its ESC_CMD_TIMO", c.can.esc_indices[kk], id);
    return false;
  }
  return esc_watchdog_answer(motor, why, refuse_now);
}

void BenchSession::ask_esc_watchdog(int motor, std::uint64_t now_us) {
  const auto kk = static_cast<std::size_t>(motor);
  dronecan::GetSetRequest req;
  req.set_name("ESC_CMD_TIMO");
  std::array<std::uint8_t, dronecan::GetSetRequest::kMaxEncodedSize> buffer{};
  const auto size = dronecan::encode(req, buffer);
  if (size &&
      node_->start_call(dronecan::GetSetRequest::kType, node_->params().esc_node_ids[kk],
                        std::span(buffer.data(), *size), now_us) == rigbus::CallState::kPending) {
    esc_watchdog_[kk] = Watchdog::kAsking;
    ++esc_watchdog_asked_[kk];
  }
}

bool BenchSession::esc_watchdog_answer(int motor, std::array<char, kReasonChars>& why,
                                       bool& refuse_now) {
  const auto kk = static_cast<std::size_t>(motor);
  const std::int64_t index = plan_.config.can.esc_indices[kk];
  const std::uint8_t id = node_->params().esc_node_ids[kk];
  Watchdog& state = esc_watchdog_[kk];
  const rigbus::CallState call = node_->call_state();
  if (call == rigbus::CallState::kPending) {
    format_into(why, "ESC {} (node {}): reading its ESC_CMD_TIMO", index, id);
    return false;
  }
  dronecan::GetSetResponse r;
  const bool answered = call == rigbus::CallState::kAnswered &&
                        dronecan::decode(node_->call_response(), r) == dronecan::DecodeStatus::kOk;
  if (!answered) {
    state = esc_watchdog_asked_[kk] < 3 ? Watchdog::kUnknown : Watchdog::kBad;
    format_into(why, "ESC {} (node {}) did not answer GetSet ESC_CMD_TIMO ({} tries)", index, id,
                esc_watchdog_asked_[kk]);
    refuse_now = state == Watchdog::kBad;
    return false;
  }
  state = esc_timeout_verdict(motor, r, why);
  if (state == Watchdog::kBad) {
    refuse_now = true;
    return false;
  }
  return true;
}

BenchSession::Watchdog BenchSession::esc_timeout_verdict(
    int motor, const dronecan::GetSetResponse& r, std::array<char, kReasonChars>& why) const {
  const auto& c = plan_.config;
  const auto kk = static_cast<std::size_t>(motor);
  const std::uint8_t id = node_->params().esc_node_ids[kk];
  const double step_ms = c.control.step_s * 1e3;
  if (r.name_count == 0) return Watchdog::kOk;  // a board without the parameter: nothing to read
  const std::int64_t ms =
      r.value.tag == dronecan::ParamValue::Tag::kInteger ? r.value.integer_value : std::int64_t{-1};
  if (ms == 0) {
    format_into(why,
                "ESC {} (node {}) has ESC_CMD_TIMO 0: no command timeout, so a bench that stops "
                "sending leaves its last command running; set it: axisbench param --node {} "
                "set ESC_CMD_TIMO 200",
                c.can.esc_indices[kk], id, id);
    return Watchdog::kBad;
  }
  if (static_cast<double>(ms) < 2.0 * step_ms) {
    format_into(why,
                "ESC {} (node {}) has ESC_CMD_TIMO {} ms, below two command periods ({:g} ms "
                "at control.step_s {:g}): a late step would stop the motor; set it: axisbench "
                "param --node {} set ESC_CMD_TIMO 200",
                c.can.esc_indices[kk], id, ms, 2.0 * step_ms, c.control.step_s, id);
    return Watchdog::kBad;
  }
  return Watchdog::kOk;
}

bool BenchSession::rig_node_in_trouble(std::array<char, kReasonChars>& why) const {
  // What the armed monitors abort on in their first step (node health ERROR or CRITICAL, a
  // stuck IMU) refuses before anything spins instead.
  const auto& c = plan_.config;
  const auto& p = node_->params();
  const auto& dir = node_->directory();
  const auto bad_health = [](std::uint8_t h) {
    return h == dronecan::NodeStatus::kHealthError || h == dronecan::NodeStatus::kHealthCritical;
  };
  const auto& imu = dir.node(p.imu_node_id);
  if (imu.status_seen && bad_health(imu.status.health)) {
    format_into(why, "IMU (node {}) reports health {}", p.imu_node_id,
                dronecan::health_name(imu.status.health));
    return true;
  }
  for (int k = 0; k < mixer_.motor_count(); ++k) {
    const auto kk = static_cast<std::size_t>(k);
    const auto& esc = dir.node(p.esc_node_ids[kk]);
    if (esc.status_seen && bad_health(esc.status.health)) {
      format_into(why, "ESC {} (node {}) reports health {}", c.can.esc_indices[kk],
                  p.esc_node_ids[kk], dronecan::health_name(esc.status.health));
      return true;
    }
  }
  if (node_->imu_identical_run() >= static_cast<std::uint64_t>(c.safety.imu_stuck_samples)) {
    format_into(why,
                "IMU (node {}) stuck: {} identical samples in a row (safety.imu_stuck_samples "
                "{})",
                p.imu_node_id, node_->imu_identical_run(), c.safety.imu_stuck_samples);
    return true;
  }
  return false;
}

bool BenchSession::prearm_ok(std::uint64_t now_us, std::array<char, kReasonChars>& why) const {
  // Presence first: a node that never sent NodeStatus (an AP_Periph still without an ID) is
  // named as absent, not as a slow IMU.
  return rig_nodes_present(why) && !rig_node_in_trouble(why) && roles_on_their_boards(why) &&
         imu_rate_ok(now_us, why) && escs_reporting(now_us, why);
}

bool BenchSession::rig_nodes_present(std::array<char, kReasonChars>& why) const {
  const auto& c = plan_.config;
  const auto& p = node_->params();
  const auto& dir = node_->directory();
  if (!dir.node(p.imu_node_id).status_seen) {
    format_into(why, "IMU (node {}) not reporting: not present (no NodeStatus)", p.imu_node_id);
    return false;
  }
  for (int k = 0; k < mixer_.motor_count(); ++k) {
    const auto kk = static_cast<std::size_t>(k);
    if (!dir.node(p.esc_node_ids[kk]).status_seen) {
      format_into(why, "ESC {} (node {}) not reporting: not present (no NodeStatus)",
                  c.can.esc_indices[kk], p.esc_node_ids[kk]);
      return false;
    }
  }
  return true;
}

bool BenchSession::roles_on_their_boards(std::array<char, kReasonChars>& why) const {
  const auto& dir = node_->directory();
  for (const rigbus::RoleSlot& r : node_->roles().roles()) {
    if (r.problem != rigbus::RoleProblem::kNone) {
      format_into(why, "{}", rigbus::role_problem_text(r, dir));
      return false;
    }
    if (!r.identity_confirmed) {
      const auto& rec = dir.node(r.node_id);
      format_into(why, "{} (node {}): {}, not the bound unique ID {}", r.name, r.node_id,
                  rec.unique_id_known
                      ? "another board, unique ID " + rigbus::unique_id_hex(rec.unique_id)
                      : (rec.info_given_up ? std::string("no answer to GetNodeInfo")
                                           : std::string("unique ID not known yet")),
                  r.unique_id ? rigbus::unique_id_hex(*r.unique_id) : "?");
      return false;
    }
  }
  return true;
}

bool BenchSession::imu_rate_ok(std::uint64_t now_us, std::array<char, kReasonChars>& why) const {
  const auto& c = plan_.config;
  const auto& p = node_->params();
  const auto& imu = node_->directory().node(p.imu_node_id);
  const double imu_rate = node_->imu_rate().rate_hz(now_us);
  const double need = c.safety.imu_min_rate_fraction * c.imu.rate_hz;
  if (imu_rate >= need) return true;
  if (imu_rate == 0.0 && node_->counters().foreign_messages == 0 && imu.info_known &&
      imu.name_view().starts_with("org.ardupilot.")) {
    // AP_Periph publishes RawIMU only with INS_SAMPLE_RATE set (imu.cpp; default 0).
    format_into(why,
                "IMU (node {}) publishes no RawIMU: on AP_Periph set INS_SAMPLE_RATE "
                "(axisbench param --node {} set INS_SAMPLE_RATE {:.0f})",
                p.imu_node_id, p.imu_node_id, c.imu.rate_hz);
    return false;
  }
  format_into(why, "IMU (node {}) at {:.0f} Hz, need at least {:.0f} Hz", p.imu_node_id, imu_rate,
              need);
  return false;
}

bool BenchSession::escs_reporting(std::uint64_t now_us, std::array<char, kReasonChars>& why) const {
  const auto& c = plan_.config;
  const auto& p = node_->params();
  for (int k = 0; k < mixer_.motor_count(); ++k) {
    const auto kk = static_cast<std::size_t>(k);
    if (!p.esc_telemetry[kk]) {
      if (node_->esc_node_status(k).age_s(now_us) > c.safety.node_silence_timeout_s) {
        format_into(why, "ESC {} (node {}, no telemetry) sent no NodeStatus for {:.1f} s",
                    c.can.esc_indices[kk], p.esc_node_ids[kk],
                    std::min(node_->esc_node_status(k).age_s(now_us), 1e6));
        return false;
      }
      continue;
    }
    if (node_->esc(k).status.age_s(now_us) <= c.safety.esc_silence_timeout_s) continue;
    const auto& rec = node_->directory().node(p.esc_node_ids[kk]);
    const std::int64_t index = c.can.esc_indices[kk];
    if (rec.info_known && rec.name_view().starts_with("org.ardupilot.")) {
      // AP_Periph reports (and drives) RawCommand index i on the output whose OUTn_FUNCTION
      // is Motor(i+1) = 33 + i (Tools/AP_Periph/rc_out.cpp rcout_esc()); with none, the
      // board is silent for that index, whatever else it does.
      format_into(why,
                  "ESC {} (node {}) not reporting esc.Status (telemetry): on this AP_Periph "
                  "board an output drives ESC index {} only if its OUTn_FUNCTION is {} "
                  "(Motor{}); read them with `axisbench param --node {} get OUT1_FUNCTION` "
                  "(OUT2_FUNCTION, ...)",
                  index, p.esc_node_ids[kk], index, 33 + index, index + 1, p.esc_node_ids[kk]);
    } else {
      format_into(why, "ESC {} (node {}) not reporting esc.Status (telemetry)", index,
                  p.esc_node_ids[kk]);
    }
    return false;
  }
  return true;
}

void BenchSession::finish_calibration(std::uint64_t now_us) {
  const CalibrationResult cal =
      calibration_.finish(plan_.accel_level_offset_rad, calibration_limits(plan_.config.safety));
  if (cal.measured) {
    bias_ = cal.gyro_bias_rad_s;
    result_.gyro_bias_rad_s = bias_;
    result_.raw_level_rad = cal.raw_level_rad;
    result_.rest_angle_rad = cal.rest_angle_rad;
  }
  if (cal.refused()) {
    refuse(now_us, cal.refusal.data());
    return;
  }
  if (recorder_ == nullptr) return;
  recorder_->event(now_us - t0_us_, EventLevel::kInfo,
                   "calibrated: gyro bias {:+.6f} rad/s, accelerometer angle {:+.4f} rad", bias_,
                   result_.rest_angle_rad);
  warn_if_bias_may_drift(now_us, cal);
}

void BenchSession::warn_if_bias_may_drift(std::uint64_t now_us, const CalibrationResult& cal) {
  // On a rig the IMU's noise is not in the config: the residual of the bias is the standard
  // error of the mean of the rates just averaged (their spread / sqrt(steps)); with the
  // config's bias walk, the drift it allows over the rest of the session (session_budget.hpp).
  // The built-in emulator's figure comes from the config, before the session (run_session).
  if (rig_.has_truth() || plan_.calibrate_only || !cal.rate_residual_rad_s) return;
  const double residual = *cal.rate_residual_rad_s;
  const double rest_s = plan_.duration_s - static_cast<double>(now_us - t0_us_) * 1e-6;
  const double drift = gyro_drift_rad(residual, plan_.config.imu.gyro_bias_walk, rest_s);
  if (drift > kDriftFractionOfTiltLimit * plan_.config.safety.tilt_limit_rad) {
    recorder_->event(now_us - t0_us_, EventLevel::kWarning,
                     "gyro bias residual ~{:.1e} rad/s (measured): the estimate may drift "
                     "~{:.2f} rad in {:.0f} s, beyond {:.0f} % of the tilt limit; the drift "
                     "watch aborts beyond {:.2f} rad (safety.drift_limit_rad, 0 = off)",
                     residual, drift, rest_s, kDriftFractionOfTiltLimit * 100.0,
                     plan_.config.safety.drift_limit_rad);
  }
}

MonitorInputs BenchSession::monitor_inputs(std::uint64_t now_us,
                                           const devices::ImuStepMeasurement& m) const {
  MonitorInputs in;
  in.imu_age_s = node_->imu_rate().age_s(now_us);
  in.imu_identical_run = node_->imu_identical_run();
  in.esc_count = mixer_.motor_count();
  const auto& p = node_->params();
  const auto& dir = node_->directory();
  const auto& imu_node = dir.node(p.imu_node_id);
  in.imu_node_restarts = imu_node.restarts - imu_restarts_at_arm_;
  in.imu_node_health = imu_node.status.health;
  for (int k = 0; k < in.esc_count; ++k) {
    const auto kk = static_cast<std::size_t>(k);
    in.esc_age_s[kk] = node_->esc(k).status.age_s(now_us);
    in.esc_node_age_s[kk] = node_->esc_node_status(k).age_s(now_us);
    const auto& esc_node = dir.node(p.esc_node_ids[kk]);
    in.esc_node_restarts[kk] = esc_node.restarts - esc_restarts_at_arm_[kk];
    in.esc_node_health[kk] = esc_node.status.health;
    in.esc_zero_rpm_s[kk] = zero_rpm_since_us_[kk] != 0 && now_us > zero_rpm_since_us_[kk]
                                ? static_cast<double>(now_us - zero_rpm_since_us_[kk]) * 1e-6
                                : 0.0;
    in.esc_commanded_throttle[kk] = commanded_throttle_[kk];
  }
  in.angle_increment_rad = m.angle_increment_rad;
  in.accel_tilt_rad = m.accel_tilt_rad;
  const std::uint64_t non_finite = imu_.counters().non_finite;
  in.imu_non_finite_since_arm =
      non_finite > non_finite_at_arm_ ? non_finite - non_finite_at_arm_ : 0;
  in.accel_angle_rad = m.accel_tilt_rad - plan_.accel_level_offset_rad;
  in.est_angle_rad = active_->status().est_angle_rad;
  // The deadlines this step already missed when it started count now, not after the step:
  // a loop that wakes from a long stall names the stall before what it finds on the bus.
  const std::uint64_t deadline = t0_us_ + step_index_ * step_us_;
  const std::uint64_t missed = now_us > deadline ? (now_us - deadline) / step_us_ : 0;
  in.consecutive_overruns = consecutive_overruns_ + (missed > 0 ? 1 + missed : 0);
  in.consecutive_tx_failures = consecutive_tx_failures_;
  in.last_tx_failure = last_tx_failure_;
  in.bus_state = node_->bus().bus_state();
  in.recorder_write_failed = recorder_ != nullptr && recorder_->write_failed();
  return in;
}

bool BenchSession::monitors_trip(std::uint64_t now_us, const devices::ImuStepMeasurement& m,
                                 const ClosedLoopInputs* closed_loop) {
  MonitorInputs in = monitor_inputs(now_us, m);
  if (closed_loop != nullptr) {
    in.closed_loop = *closed_loop;
    // The accelerometer imu.lever_arm_m above the pivot also reads the tangential acceleration
    // as tilt: put it back (alpha from the controller's predictor), so that a fast manoeuvre is
    // not read as tilt by the tilt monitor and the drift watch (the correction angle aiding
    // makes too).
    const double max_accel = plan_.config.control.torque_limit_nm / plan_.config.control.inertia;
    in.accel_angle_rad =
        control::lever_arm_free_angle(in.accel_angle_rad, plan_.config.imu.lever_arm_m,
                                      accel_over_imu_interval_rad_s2_, max_accel);
  }
  if (monitors_.check(in) == Monitor::kNone) {
    const DriftWatch& drift = monitors_.drift();
    if (drift.warning_began && recorder_ != nullptr) {
      recorder_->event(now_us - t0_us_, EventLevel::kWarning,
                       "{:.3f} s: drift watch: the angle estimate is {:+.3f} rad from the "
                       "accelerometer (filtered), half the {:.3f} rad limit: the gyro bias has "
                       "moved since calibration",
                       static_cast<double>(now_us - t0_us_) * 1e-6, drift.filtered_rad,
                       plan_.config.safety.drift_limit_rad);
    }
    return false;
  }
  abort(now_us, monitors_.reason());
  return true;
}

void BenchSession::log_bus_off(std::uint64_t now_us) {
  const std::uint64_t events = node_->bus().counters().bus_off_events;
  if (events == bus_off_events_logged_) return;
  bus_off_events_logged_ = events;
  const transport::CanLinkVerdict* link = rig_.interface_check();
  if (recorder_ == nullptr || link == nullptr) return;
  // The advice lines were written when the rig opened: nothing is formatted but into the
  // recorder's fixed event buffer.
  for (const auto& line : link->bus_off_advice) {
    recorder_->event(now_us - t0_us_, EventLevel::kWarning, "{:.3f} s: CAN bus-off on {}: {}",
                     static_cast<double>(now_us - t0_us_) * 1e-6, node_->bus().name(), line);
  }
}

void BenchSession::step(std::uint64_t now_us, double lateness_us) {
  node_->poll(now_us);
  log_node_events();
  log_bus_off(now_us);
  const double t_s = static_cast<double>(now_us - t0_us_) * 1e-6;
  const bool calibrating = state_ == SessionState::kChecks || state_ == SessionState::kCalibrating;
  const devices::ImuStepMeasurement m = imu_.take_step(now_us, step_s_, calibrating ? 0.0 : bias_);
  handle_operator_signals(now_us, t_s);
  stop_if_unrecordable(now_us);

  row_ = SessionRow{};
  out_ = mixer_.zero();
  switch (state_) {
    case SessionState::kIdle:
      step_idle(now_us, t_s);
      break;
    case SessionState::kChecks:
      step_checks(now_us);
      break;
    case SessionState::kCalibrating:
      step_calibrating(now_us, m);
      break;
    case SessionState::kSpoolUp:
      step_spool_up(now_us, t_s, m);
      break;
    case SessionState::kClosedLoop:
      step_closed_loop(now_us, t_s, m);
      break;
    case SessionState::kSpoolDown:
      step_spool_down(now_us, m);
      break;
    case SessionState::kDisarmed:
    case SessionState::kAborted:
      step_disarmed(now_us);
      break;
  }
  if (!motors_may_spin()) out_ = mixer_.zero();  // an abort in this step zeroes this step

  send_command(now_us);
  send_arming_state(now_us);
  send_node_status(now_us);
  fill_row(now_us, t_s, lateness_us, m);
}

// The first stop spools down, the second zeroes at once.
void BenchSession::handle_operator_signals(std::uint64_t now_us, double t_s) {
  const int signals = signals_ != nullptr ? signals_->stops.load(std::memory_order_acquire) : 0;
  if (signals <= signals_handled_) return;
  signals_handled_ = signals;
  result_.operator_stop = true;
  const char* why = stop_signal_description(signals_->last_signal.load());
  format_into(stop_signal_, "{}", why);
  if (signals >= 2 && motors_may_spin()) {
    std::array<char, 160> text{};
    format_into(text, "operator: second stop signal ({}), motors zeroed at once", why);
    abort(now_us, text.data());
  } else if (state_ == SessionState::kSpoolUp || state_ == SessionState::kClosedLoop) {
    if (recorder_ != nullptr)
      recorder_->event(now_us - t0_us_, EventLevel::kWarning,
                       "{:.3f} s: operator stop ({}): spooling down", t_s, why);
    enter(SessionState::kSpoolDown, now_us);
  } else if (!motors_may_spin() && state_ != SessionState::kDisarmed &&
             state_ != SessionState::kAborted) {
    // Stopped before anything spun (checks, calibration, a dry run): said, not only shown as
    // a state change.
    if (recorder_ != nullptr)
      recorder_->event(now_us - t0_us_, EventLevel::kWarning,
                       "{:.3f} s: operator stop ({}) in {}: nothing was armed, the session ends",
                       t_s, why, state_name(state_));
    enter(SessionState::kDisarmed, now_us);
  }
}

// A record that cannot be written ends the session in every state; the monitors cover the
// ones where the motors may spin.
void BenchSession::stop_if_unrecordable(std::uint64_t now_us) {
  if (recorder_ == nullptr || !recorder_->write_failed()) return;
  if (state_ == SessionState::kChecks || state_ == SessionState::kCalibrating) {
    refuse(now_us, "the session files cannot be written (disk full?)");
  } else if (state_ == SessionState::kIdle) {
    abort(now_us, "the recorder cannot write the session files (disk full?)");
  }
}

// A dry run: calibrated, nothing spins, until the session's end.
void BenchSession::step_idle(std::uint64_t now_us, double t_s) {
  if (t_s >= plan_.duration_s) enter(SessionState::kDisarmed, now_us);
}

void BenchSession::step_checks(std::uint64_t now_us) {
  std::array<char, kReasonChars> why{};
  follow_roles(now_us);
  bool refuse_now = false;  // a finding no wait can change
  const bool ready = prearm_ok(now_us, why) && esc_watchdogs_ok(now_us, why, refuse_now);
  // A role conflict (two boards with one unique ID, a bound ID held by another board) that
  // outlasts a node's offline timeout is no reboot in progress: refused then, not at the
  // checks' timeout.
  const rigbus::RoleSlot* conflict = nullptr;
  for (const rigbus::RoleSlot& r : node_->roles().roles()) {
    if (r.problem != rigbus::RoleProblem::kNone && conflict == nullptr) conflict = &r;
  }
  if (conflict == nullptr) {
    role_conflict_since_us_ = 0;
  } else if (role_conflict_since_us_ == 0) {
    role_conflict_since_us_ = now_us;
  } else if (now_us - role_conflict_since_us_ >= rigbus::kNodeOfflineUs) {
    format_into(why, "{}", rigbus::role_problem_text(*conflict, node_->directory()));
    refuse_now = true;
  }
  if (refuse_now) {
    refuse(now_us, why.data());
    return;
  }
  if (ready && !loop_can_close(now_us, why)) {
    refuse(now_us, why.data());
    return;
  }
  if (ready) {
    // From here on the IMU's samples are the calibration's: its role stays on this node.
    node_->hold_roles(true);
    monitors_.set_node_ids(node_->params().imu_node_id, node_->params().esc_node_ids);
    enter(SessionState::kCalibrating, now_us);
  } else if (state_time_s(now_us) > plan_.config.safety.checks_timeout_s) {
    const int strangers = log_unconfigured_nodes(now_us);
    if (strangers > 0) {
      std::array<char, kReasonChars> text{};
      format_into(text, "{}; {} node(s) on the bus not in the config (unique IDs in session.log)",
                  why.data(), strangers);
      refuse(now_us, text.data());
    } else {
      refuse(now_us, why.data());
    }
  }
}

// An armed session whose checks ended too late for calibration, spool-up and one closed-loop
// step within --duration would spin the motors for nothing: it ends here, before arming, with
// the duration that would have closed the loop (the checks' time is the rig's: node-ID
// allocation on a cold bus takes seconds).
bool BenchSession::loop_can_close(std::uint64_t now_us, std::array<char, kReasonChars>& why) const {
  if (!plan_.armed || plan_.calibrate_only) return true;
  const auto& c = plan_.config;
  const double checks_s = static_cast<double>(now_us - t0_us_) * 1e-6;
  const double closes_s = checks_s + c.session.calibration_s + c.session.spool_up_s;
  if (closes_s + c.control.step_s <= plan_.duration_s) return true;
  format_into(why,
              "--duration {:g} s ends before the loop closes: the checks took {:.2f} s (node-ID "
              "allocation included), then calibration (session.calibration_s = {:g} s) and "
              "spool-up (session.spool_up_s = {:g} s) close it at {:.2f} s; nothing was armed; "
              "give --duration {:g} or more (a second of closed loop)",
              plan_.duration_s, checks_s, c.session.calibration_s, c.session.spool_up_s, closes_s,
              std::ceil((closes_s + c.control.step_s) * 10.0) / 10.0 + 1.0);
  return false;
}

void BenchSession::step_calibrating(std::uint64_t now_us, const devices::ImuStepMeasurement& m) {
  std::array<char, kReasonChars> trouble{};
  if (rig_node_in_trouble(trouble)) {
    refuse(now_us, trouble.data());
    return;
  }
  calibration_.add(m);
  if (state_time_s(now_us) < plan_.config.session.calibration_s) return;
  finish_calibration(now_us);
  if (state_ != SessionState::kCalibrating) return;  // refused
  if (plan_.calibrate_only) {
    enter(SessionState::kDisarmed, now_us);
    return;
  }
  non_finite_at_arm_ = imu_.counters().non_finite;
  imu_restarts_at_arm_ = node_->directory().node(node_->params().imu_node_id).restarts;
  for (int k = 0; k < mixer_.motor_count(); ++k) {
    const auto kk = static_cast<std::size_t>(k);
    esc_restarts_at_arm_[kk] = node_->directory().node(node_->params().esc_node_ids[kk]).restarts;
  }
  enter(plan_.armed ? SessionState::kSpoolUp : SessionState::kIdle, now_us);
}

void BenchSession::step_spool_up(std::uint64_t now_us, double t_s,
                                 const devices::ImuStepMeasurement& m) {
  if (monitors_trip(now_us, m, nullptr)) return;
  const double spool_up_s = plan_.config.session.spool_up_s;
  const double fraction = spool_up_s > 0 ? state_time_s(now_us) / spool_up_s : 1.0;
  engage_window_[engage_count_++ % engage_window_.size()] =
      m.accel_tilt_rad - plan_.accel_level_offset_rad;
  if (fraction < 1.0) {
    out_ = mixer_.mix(0.0, fraction);
    return;
  }
  engage(now_us, t_s);
  step_closed_loop(now_us, t_s, m);  // this step is the first of the closed loop
}

// Closes the loop at the mean accelerometer angle over the last steps of spool-up.
void BenchSession::engage(std::uint64_t now_us, double t_s) {
  double sum = 0.0;
  const std::size_t n = std::min(engage_count_, engage_window_.size());
  for (std::size_t i = 0; i < n; ++i) sum += engage_window_[i];
  if (plan_.director != nullptr) {
    plan_.director->engaged(t_s);
    active_ = &plan_.director->controller(t_s);
  }
  active_->reset(n > 0 ? sum / static_cast<double>(n) : result_.rest_angle_rad);
  applied_torque_ = 0.0;
  enter(SessionState::kClosedLoop, now_us);
}

void BenchSession::step_closed_loop(std::uint64_t now_us, double t_s,
                                    const devices::ImuStepMeasurement& m) {
  if (t_s >= plan_.duration_s) {
    enter(SessionState::kSpoolDown, now_us);
    step_spool_down(now_us, m);  // this step is the first of the spool-down
    return;
  }
  const double offset = plan_.director != nullptr ? plan_.director->command_offset(t_s) : 0.0;
  const double u = controller_step(closed_loop_target(t_s), m);
  const auto& status = active_->status();
  const ClosedLoopInputs loop{status.input_rejected || !std::isfinite(u),
                              status.ref_angle_rad - status.est_angle_rad};
  if (monitors_trip(now_us, m, &loop)) return;
  command_torque(u + offset, plan_.config.control.torque_limit_nm, 1.0);
}

double BenchSession::controller_step(double target_rad, const devices::ImuStepMeasurement& m) {
  row_.target_rad = target_rad;
  // The step's accelerometer samples cover the interval the previous step predicted: its
  // acceleration, not the one predicted now for the next interval, is what they read.
  accel_over_imu_interval_rad_s2_ = active_->status().est_accel_rad_s2;
  return active_->step({m.angle_increment_rad, target_rad, applied_torque_,
                        m.accel_tilt_rad - plan_.accel_level_offset_rad});
}

void BenchSession::command_torque(double torque_nm, double limit_nm, double base_fraction) {
  out_ = mixer_.mix(std::clamp(torque_nm, -limit_nm, limit_nm), base_fraction);
  applied_torque_ = out_.applied_torque_nm;
  const auto& status = active_->status();
  row_.u_applied_nm = out_.applied_torque_nm;
  row_.u_ref_nm = status.u_ref_nm;
  row_.u_cmd_nm = status.u_cmd_nm;
  row_.u_sat = status.saturated;
  row_.dist_est_nm = status.dist_est_nm;
}

// The profile's target, or the director's with its controller (taking over bumplessly: states
// carried over where possible).
double BenchSession::closed_loop_target(double t_s) {
  if (plan_.director == nullptr) return profile_.at(t_s);
  control::AxisController& wanted = plan_.director->controller(t_s);
  if (&wanted != active_) {
    wanted.take_over_from(*active_);
    active_ = &wanted;
  }
  return plan_.director->target(t_s);
}

// The thrust falls linearly, from the base to zero over session.spool_down_s. After a closed loop
// the controller keeps running, its target a ramp from the reference at the stop to the rig's rest
// angle (over half the spool-down, at most kSpoolDownReturnS), its torque within what the falling
// thrust allows (no motor asked below zero or above its maximum), so that a stop mid-manoeuvre
// brings the rig back rather than letting it coast on its rate. The monitors are those of spool-up:
// the return to rest is no tracking task (tracking error and drift watch stay off), and the tilt
// monitor reads the accelerometer without the predictor's lever-arm term (a rig that came to
// rest on its lock or stop while the predictor still expects it to move is not tilted).
void BenchSession::step_spool_down(std::uint64_t now_us, const devices::ImuStepMeasurement& m) {
  const double spool_down_s = plan_.config.session.spool_down_s;
  const double fraction =
      spool_down_s > 0 ? spool_down_from_fraction_ - state_time_s(now_us) / spool_down_s : 0.0;
  const double u = spool_down_controlled_ && fraction > 0.0
                       ? controller_step(spool_down_target(now_us), m)
                       : 0.0;
  if (monitors_trip(now_us, m, nullptr)) return;
  if (fraction <= 0.0) {
    enter(SessionState::kDisarmed, now_us);
    return;
  }
  const double authority = mixer_.torque_authority_nm(fraction);
  command_torque(u, std::min(plan_.config.control.torque_limit_nm, authority), fraction);
}

double BenchSession::spool_down_target(std::uint64_t now_us) const {
  const double ramp_s = std::min(0.5 * plan_.config.session.spool_down_s, kSpoolDownReturnS);
  const double left = ramp_s > 0.0 ? std::max(0.0, 1.0 - state_time_s(now_us) / ramp_s) : 0.0;
  return result_.rest_angle_rad + left * (spool_down_from_rad_ - result_.rest_angle_rad);
}

// Disarmed or aborted: zeros for session.zero_hold_s, then the session is over.
void BenchSession::step_disarmed(std::uint64_t now_us) {
  if (now_us >= zero_until_us_) finished_ = true;
}

void BenchSession::track_zero_rpm(std::uint64_t now_us) {
  const auto& p = node_->params();
  const double min_raw = plan_.config.safety.esc_spin_min_throttle * devices::kRawCommandMax;
  for (int k = 0; k < mixer_.motor_count(); ++k) {
    const auto kk = static_cast<std::size_t>(k);
    commanded_throttle_[kk] = static_cast<double>(out_.raw[kk]) / devices::kRawCommandMax;
    const bool refusing =
        motors_may_spin() && p.esc_telemetry[kk] && static_cast<double>(out_.raw[kk]) >= min_raw &&
        std::abs(static_cast<double>(node_->esc(k).rpm)) <= plan_.config.safety.esc_spin_min_rpm;
    if (!refusing) {
      zero_rpm_since_us_[kk] = 0;
    } else if (zero_rpm_since_us_[kk] == 0) {
      zero_rpm_since_us_[kk] = now_us;
    }
  }
}

void BenchSession::log_node_events() {
  node_->directory().drain_events([&](const rigbus::NodeEvent& e) {
    if (recorder_ == nullptr) return;
    const std::uint64_t t = e.t_us > t0_us_ ? e.t_us - t0_us_ : 0;
    const auto hex = hex_of(e.unique_id);
    using K = rigbus::NodeEventKind;
    switch (e.kind) {
      case K::kHealthChanged:
        if (e.detail == dronecan::NodeStatus::kHealthWarning && !health_warned_.test(e.node_id)) {
          health_warned_.set(e.node_id);
          recorder_->event(t, EventLevel::kWarning, "node {} ({}) reports health {}", e.node_id,
                           role_of(e.node_id),
                           dronecan::health_name(dronecan::NodeStatus::kHealthWarning));
        } else if (e.detail >= dronecan::NodeStatus::kHealthError) {
          recorder_->event(t, EventLevel::kWarning, "node {} ({}) reports health {}", e.node_id,
                           role_of(e.node_id),
                           dronecan::health_name(static_cast<std::uint8_t>(e.detail)));
        }
        return;
      case K::kNewNode:
      case K::kInfoKnown:
        recorder_->event(t, EventLevel::kInfo, "node {} ({}): {}{}{}", e.node_id,
                         role_of(e.node_id), rigbus::to_string(e.kind),
                         e.kind == K::kInfoKnown ? ", unique ID " : "",
                         e.kind == K::kInfoKnown ? hex.data() : "");
        return;
      case K::kInfoGivenUp:
        // Informative: a node without GetNodeInfo (the static emulator) is no fault.
        recorder_->event(t, EventLevel::kInfo, "node {} ({}) did not answer GetNodeInfo ({} tries)",
                         e.node_id, role_of(e.node_id), e.detail);
        return;
      case K::kAllocated:
        recorder_->event(t, EventLevel::kInfo, "allocator: node ID {} ({}) to unique ID {}{}",
                         e.node_id, role_of(e.node_id), hex.data(),
                         e.detail == 0 ? ""
                         : rigbus::bound_by_unique_id(node_->configured(), e.node_id, e.unique_id)
                             ? " (bound by unique ID)"
                             : " (from the table)");
        return;
      case K::kWrongResponder:
        recorder_->event(t, EventLevel::kWarning,
                         "bus: a service response from node {} matched no call ({})", e.node_id,
                         dronecan::to_string(static_cast<dronecan::ResponseMatch>(e.detail)));
        return;
      case K::kAllocationRefused:
        recorder_->event(t, EventLevel::kWarning,
                         "allocator: refused unique ID {}: its table ID {} is {}", hex.data(),
                         e.node_id, e.detail != 0 ? "a static node's" : "in use by another node");
        return;
      default:
        recorder_->event(t, EventLevel::kWarning, "bus: {} (node {}, data type ID {})",
                         rigbus::to_string(e.kind), e.node_id, e.detail);
        return;
    }
  });
}

void BenchSession::save_allocation_table_if_changed() {
  if (allocation_table_path_.empty() ||
      node_->allocation_record_generation() == table_generation_saved_) {
    return;
  }
  try {
    // The table as loaded with what this session's allocator gave: the entries set aside at
    // start (a static node's ID in this config) stay unless their unique ID got another ID.
    const auto& table = node_->allocation_record();
    save_allocation_table(allocation_table_path_, table);
    table_generation_saved_ = node_->allocation_record_generation();
    if (recorder_ != nullptr) {
      recorder_->event(clock_.now_us() - t0_us_, EventLevel::kInfo,
                       "allocation table saved to {} ({} entries)", allocation_table_path_,
                       table.size());
    }
  } catch (const std::exception& e) {
    if (recorder_ != nullptr) {
      recorder_->event(clock_.now_us() - t0_us_, EventLevel::kWarning, "{}", e.what());
    }
  }
}

void BenchSession::send_command(std::uint64_t now_us) {
  track_zero_rpm(now_us);
  const auto tx = node_->send_command(out_.raw, now_us);
  if (tx == transport::TxStatus::kOk) {
    consecutive_tx_failures_ = 0;
    return;
  }
  ++consecutive_tx_failures_;
  last_tx_failure_ = tx;
  ++result_.counters.command_tx_failures;
}

void BenchSession::send_arming_state(std::uint64_t now_us) {
  // A dry run never says FULLY_ARMED; an armed session says it from spool-up to the end of
  // spool-down, and DISARMED again in the step that leaves those states.
  const int armed = plan_.armed && motors_may_spin() ? 1 : 0;
  if (armed == arming_state_sent_ && now_us < next_arming_state_us_) return;
  node_->send_arming_state(now_us, armed == 1);
  arming_state_sent_ = armed;
  const double hz = plan_.config.can.arming_state_hz;
  next_arming_state_us_ = now_us + static_cast<std::uint64_t>(1e6 / hz);
}

void BenchSession::send_node_status(std::uint64_t now_us) {
  if (now_us < next_node_status_us_) return;
  node_->send_node_status(now_us, result_.outcome == SessionOutcome::kCompleted ? 0 : 2, 0);
  next_node_status_us_ += 1'000'000;
}

// The step's row; the closed loop has already set the target and its command columns.
void BenchSession::fill_row(std::uint64_t now_us, double t_s, double lateness_us,
                            const devices::ImuStepMeasurement& m) {
  const auto& status = active_->status();
  row_.t_s = t_s;
  row_.step = step_index_;
  row_.state = state_;
  if (!controller_running()) row_.target_rad = profile_.at(t_s);
  row_.ref_angle_rad = status.ref_angle_rad;
  row_.est_angle_rad = status.est_angle_rad;
  row_.meas_angle_rad = m.accel_tilt_rad - plan_.accel_level_offset_rad;
  row_.gyro_rate_rad_s = m.rate_rad_s;
  row_.err_est_rad = status.ref_angle_rad - status.est_angle_rad;
  row_.err_meas_rad = status.ref_angle_rad - row_.meas_angle_rad;
  row_.esc_cmd = out_.raw;
  row_.loop_late_us = lateness_us;
  row_.imu_age_us = m.age_s * 1e6;
  row_.imu_covered_us = m.covered_s * 1e6;
  row_.imu_rate_hz = node_->imu_rate().rate_hz(now_us);
  row_.drift_rad = monitors_.drift().filtered_rad;
  row_.drift_warning = monitors_.drift().warning;
  double slowest = 1e9;
  for (int k = 0; k < mixer_.motor_count(); ++k)
    slowest = std::min(slowest, node_->esc(k).status.rate_hz(now_us));
  row_.esc_rate_hz = slowest;
  const auto& bus = node_->bus().counters();
  row_.bus_tx_frames = bus.tx_frames;
  row_.bus_rx_frames = bus.rx_frames;
  row_.bus_tx_failures = bus.tx_queue_full + bus.tx_bus_off + bus.tx_errors;
  row_.bus_rx_lost = bus.rx_dropped + bus.rx_errors;
  row_.bus_error_frames = bus.error_frames;
  row_.decode_errors = node_->counters().decode_errors;
  if (rig_.has_truth()) {
    const Truth truth = rig_.truth();
    row_.true_angle_rad = truth.angle_rad;
    row_.true_dist_nm = truth.disturbance_nm;
  }
}

void BenchSession::after_step(std::uint64_t now_us) {
  if (state_ == SessionState::kClosedLoop && plan_.director != nullptr &&
      plan_.director->observe(row_, rig_.has_truth())) {
    enter(SessionState::kSpoolDown, now_us);
  }
}

bool BenchSession::tick() {
  if (finished_) return false;
  const std::uint64_t deadline = t0_us_ + step_index_ * step_us_;
  const std::uint64_t now = clock_.sleep_until(deadline);
  const double lateness = static_cast<double>(now - deadline);
  step(now, lateness);
  after_step(now);
  const std::uint64_t done = clock_.now_us();
  row_.compute_us = static_cast<double>(done - now);
  hand_over_row(done);
  count_step(lateness, done);
  return !finished_;
}

void BenchSession::hand_over_row(std::uint64_t done_us) {
  if (recorder_ != nullptr && !recorder_->push_row(row_)) ++result_.counters.rows_not_queued;
  if (plan_.row_sink != nullptr) plan_.row_sink->on_row(row_);
  // On the virtual clock the session outruns the recorder's real-time flushes: wait for it
  // every flush interval of session time, so a write failure aborts as on the real clock.
  if (recorder_ != nullptr && clock_.is_virtual() && done_us >= next_recorder_sync_us_) {
    recorder_->sync();
    next_recorder_sync_us_ = done_us + seconds_to_us(recorder_->flush_interval_s());
  }
}

// Overrun policy: skip the deadlines already missed, keep the grid (no drift). A skipped
// deadline is a step that did not run on time: it counts as an overrun too, so one long stall
// (a starved or stopped process) trips the overrun monitor like that many late steps.
void BenchSession::count_step(double lateness_us, std::uint64_t done_us) {
  auto& counters = result_.counters;
  ++counters.steps;
  counters.max_lateness_us = std::max(counters.max_lateness_us, lateness_us);
  counters.max_compute_us = std::max(counters.max_compute_us, row_.compute_us);
  const double late_limit = plan_.config.safety.overrun_late_us > 0.0
                                ? plan_.config.safety.overrun_late_us
                                : 0.5 * static_cast<double>(step_us_);
  const std::uint64_t next = step_index_ + 1;
  std::uint64_t skipped = 0;
  while (t0_us_ + (next + skipped) * step_us_ <= done_us) ++skipped;
  if (lateness_us > late_limit || skipped > 0) {
    ++counters.overruns;
    consecutive_overruns_ += 1 + skipped;
  } else {
    consecutive_overruns_ = 0;
  }
  counters.skipped_steps += skipped;
  step_index_ = next + skipped;
}

SessionResult BenchSession::finish() {
  rig_.stop();
  save_allocation_table_if_changed();  // after the loop: file I/O never delays a step
  result_.end_state = state_;
  result_.reason = reason_.data();
  result_.stop_signal = stop_signal_.data();
  if (result_.outcome == SessionOutcome::kCompleted && state_ == SessionState::kAborted) {
    result_.outcome = SessionOutcome::kAborted;
  }
  if (recorder_ != nullptr) {
    recorder_->event(clock_.now_us() - t0_us_, EventLevel::kInfo, "session end: {}{}{}",
                     state_name(state_), result_.reason.empty() ? "" : ": ", reason_.data());
  }
  return result_;
}

SessionResult BenchSession::run() {
  start();
  while (tick()) {
  }
  return finish();
}

}  // namespace axisbench::bench
