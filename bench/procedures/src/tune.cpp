#include "axisbench/procedures/tune.hpp"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <sstream>

#include <fmt/format.h>
#include <toml++/toml.h>

#include "axisbench/analysis/report.hpp"
#include "axisbench/control/controller_factory.hpp"
#include "axisbench/platform/files.hpp"
#include "axisbench/procedures/design.hpp"
#include "axisbench/procedures/simulation.hpp"
#include "axisbench/record/session_files.hpp"
#include "axisbench/record/session_reader.hpp"
#include "axisbench/session/profile.hpp"
#include "axisbench/session/session_checks.hpp"

namespace axisbench::bench {
namespace {

[[noreturn]] void plan_error(const std::string& source, const toml::node* node,
                             const std::string& key, const std::string& what) {
  const auto line = node != nullptr ? node->source().begin.line : 0;
  throw ConfigError(key, fmt::format("{}:{}: plan key '{}': {}", source, line, key, what));
}

double plan_number(const std::string& source, const toml::node& node, const std::string& key,
                   double lo, double hi) {
  const auto v = node.value<double>();
  if (!(node.is_number()) || !v || !(*v >= lo && *v <= hi)) {
    plan_error(source, &node, key, fmt::format("must be a number in [{:g}, {:g}]", lo, hi));
  }
  return *v;
}

// The keys a candidate may set: its controller's (the gains and the model they are designed
// on), which its trial applies when its gains take over at a hold. The trials run in one
// session on the base config, so the session's own keys (control.step_s, the
// control.torque_limit_nm the loop clamps to, safety.*, can.*, emulator.*, ...) are the base
// config's for every trial; a candidate that set them would be checked on what never runs.
bool candidate_may_set(const std::string& key) {
  if (key == "control.step_s" || key == "control.torque_limit_nm") return false;
  return key.rfind("control.", 0) == 0 || key.rfind("pid.", 0) == 0 || key.rfind("ladrc.", 0) == 0;
}

std::string candidate_keys() {
  std::string keys;
  for (const auto& name : config_key_names())
    if (candidate_may_set(name)) keys += (keys.empty() ? "" : ", ") + name;
  return keys;
}

std::string toml_text(const toml::node& node) {
  std::ostringstream out;
  node.visit([&out](const auto& value) { out << value; });
  return out.str();
}

TuneCandidate parse_candidate(const std::string& source, const toml::table& c, std::size_t index) {
  TuneCandidate candidate;
  candidate.name = fmt::format("candidate{}", index + 1);
  for (const auto& [k, v] : c) {
    const std::string key = fmt::format("candidate[{}].{}", index, k.str());
    if (k == "name" && v.is_string()) {
      candidate.name = *v.value<std::string>();
    } else if (k == "controller" && v.is_string()) {
      candidate.overrides.push_back("control.controller=" + *v.value<std::string>());
    } else if (k == "predictor_gamma" || k == "feedback_gamma" || k == "guidance_gamma") {
      candidate.overrides.push_back("control." + std::string(k.str()) + "=" + toml_text(v));
    } else if (k == "set" && v.is_table()) {
      for (const auto& [sk, sv] : *v.as_table()) {
        const std::string set_key(sk.str());
        if (!candidate_may_set(set_key))
          plan_error(source, &sv, key + "." + set_key,
                     fmt::format("'{}' is not a key a candidate may set: the trials run in one "
                                 "session on the base config, whose keys other than the "
                                 "controller's hold for every trial (set it with --set or "
                                 "--config); a candidate may set {}",
                                 set_key, candidate_keys()));
        candidate.overrides.push_back(set_key + "=" + toml_text(sv));
      }
    } else {
      plan_error(source, &v, key,
                 "unknown (candidate keys: name, controller, predictor_gamma, "
                 "feedback_gamma, guidance_gamma, set)");
    }
  }
  for (char& ch : candidate.name) {
    if (!std::isalnum(static_cast<unsigned char>(ch)) && ch != '-' && ch != '_') ch = '_';
  }
  return candidate;
}

// [manoeuvre]: the profile, each trial's duration and the hold between trials.
void parse_manoeuvre(const std::string& source, const toml::table& section, TunePlan& plan) {
  for (const auto& [k, v] : section) {
    const std::string key = "manoeuvre." + std::string(k.str());
    if (k == "profile" && v.is_string()) {
      plan.profile_spec = *v.value<std::string>();
      try {
        Profile::parse(plan.profile_spec, 10.0);
      } catch (const std::invalid_argument& e) {
        plan_error(source, &v, key, e.what());
      }
    } else if (k == "duration_s") {
      plan.trial_s = plan_number(source, v, key, 0.5, 3600);
    } else if (k == "hold_s") {
      plan.hold_s = plan_number(source, v, key, 0.2, 600);
    } else {
      plan_error(source, &v, key, "unknown (manoeuvre keys: profile, duration_s, hold_s)");
    }
  }
}

// [limits]: what a trial may do, and what a breach does to the rest.
void parse_limits(const std::string& source, const toml::table& section, TunePlan& plan) {
  for (const auto& [k, v] : section) {
    const std::string key = "limits." + std::string(k.str());
    if (k == "torque_margin") {
      plan.torque_margin = plan_number(source, v, key, 0.05, 1.0);
    } else if (k == "max_error_rad") {
      plan.max_error_rad = plan_number(source, v, key, 1e-4, 1.5);
    } else if (k == "max_command_nm") {
      plan.max_command_nm = plan_number(source, v, key, 0.01, 100);
    } else if (k == "on_breach" && v.is_string()) {
      const auto s = *v.value<std::string>();
      if (s != "continue" && s != "stop")
        plan_error(source, &v, key, "must be \"continue\" or \"stop\"");
      plan.stop_on_breach = s == "stop";
    } else {
      plan_error(source, &v, key,
                 "unknown (limits keys: torque_margin, max_error_rad, max_command_nm, on_breach)");
    }
  }
}

}  // namespace

TunePlan parse_tune_plan(const std::string& text, const std::string& source) {
  toml::table table;
  try {
    table = toml::parse(text, source);
  } catch (const toml::parse_error& e) {
    throw ConfigError("", fmt::format("{}:{}: TOML syntax error: {}", source, e.source().begin.line,
                                      e.description()));
  }
  TunePlan plan;
  for (const auto& [section_key, section] : table) {
    const std::string name(section_key.str());
    if (name == "manoeuvre" && section.is_table()) {
      parse_manoeuvre(source, *section.as_table(), plan);
    } else if (name == "limits" && section.is_table()) {
      parse_limits(source, *section.as_table(), plan);
    } else if (name == "search" && section.is_table()) {
      // How `tune --search` made the plan (cost, constraints, budget): kept for the record in
      // tune.json, never acted on.
      for (const auto& [k, v] : *section.as_table()) {
        plan.search.emplace_back(std::string(k.str()), toml_text(v));
      }
    } else if (name == "candidate" && section.is_array_of_tables()) {
      for (const auto& element : *section.as_array())
        plan.candidates.push_back(
            parse_candidate(source, *element.as_table(), plan.candidates.size()));
    } else {
      plan_error(source, &section, name,
                 "unknown section (plan sections: [manoeuvre], [limits], [[candidate]], "
                 "[search])");
    }
  }
  if (plan.candidates.empty())
    throw ConfigError("candidate", source + ": the plan has no [[candidate]]");
  return plan;
}

TunePlan load_tune_plan(const std::string& path) {
  const auto text = read_whole_file(path);
  if (!text) throw ConfigError("", "cannot read plan " + path);
  return parse_tune_plan(*text, path);
}

double reference_command_peak_nm(const Config& c, const TunePlan& plan) {
  if (c.control.controller != control::ControllerKind::kAdrcEmc) return 0.0;
  // The guidance runs open loop on the target: its command peak needs no plant.
  const Profile profile = Profile::parse(plan.profile_spec, plan.trial_s);
  control::AdrcEmcController guidance(controller_params(c).adrc_emc);
  guidance.reset(profile.at(0.0));
  double peak = 0.0;
  for (double t = 0.0; t < plan.trial_s; t += c.control.step_s) {
    guidance.step({0.0, profile.at(t), 0.0});
    peak = std::max(peak, std::abs(guidance.status().u_ref_nm));
  }
  return peak;
}

namespace {

// The candidate's session, simulated on its config: the figures it predicts, and why they
// refuse it (empty when they do not).
std::string predict(const TunePlan& plan, CandidateCheck& check) {
  const Config& c = check.config;
  SimulationRequest request;
  request.config = c;
  request.profile_spec = plan.profile_spec;
  request.profile_delay_s = engage_time_s(c);
  request.duration_s = engage_time_s(c) + plan.trial_s;
  NullRowSink sink;
  const auto summary = simulate_in_memory(request, sink);
  check.predicted_err_est_max_rad = summary.metrics.err_est.max_abs;
  check.predicted_err_true_max_rad = summary.metrics.err_true.max_abs;
  check.predicted_u_peak_nm = summary.metrics.u_cmd.max_abs;
  check.predicted_sat_fraction = summary.metrics.saturation_fraction();
  const double max_command =
      plan.max_command_nm > 0 ? plan.max_command_nm : c.control.torque_limit_nm;
  if (summary.outcome != SessionOutcome::kCompleted) {
    // The same session engine and monitors as the trial on the rig.
    return "the simulated session did not complete: " + summary.reason;
  }
  if (check.predicted_err_est_max_rad > plan.max_error_rad) {
    return fmt::format(
        "simulation predicts a tracking error of {:.4f} rad, beyond the plan's {:.4f} rad",
        check.predicted_err_est_max_rad, plan.max_error_rad);
  }
  if (check.predicted_u_peak_nm > max_command || check.predicted_sat_fraction > 0.0) {
    return fmt::format(
        "simulation predicts a command peak of {:.3f} N m (limit {:.3f}, saturated {:.1f} %)",
        check.predicted_u_peak_nm, max_command, 100 * check.predicted_sat_fraction);
  }
  return "";
}

// One candidate, refused at the first check it fails: its config, the reference command's
// peak (ADRC-EMC), the base config's minimum margins, the simulated trial.
CandidateCheck check_candidate(const TunePlan& plan, const Config& base,
                               const TuneCandidate& candidate) {
  CandidateCheck check;
  check.name = candidate.name;
  check.config = base;
  try {
    apply_overrides(check.config, candidate.overrides);
    validate(check.config);  // designs the gains: eigenvalues strictly inside the unit circle
  } catch (const ConfigError& e) {
    check.reason = e.what();
    return check;
  }
  check.margins = config_margins(check.config);  // recorded for every designed candidate
  const Config& c = check.config;
  const double limit = c.control.torque_limit_nm;
  (void)Profile::parse(plan.profile_spec, plan.trial_s);  // refused over the trial's duration
  if (c.control.controller == control::ControllerKind::kAdrcEmc) {
    check.u_ref_peak_nm = reference_command_peak_nm(c, plan);
    if (check.u_ref_peak_nm > plan.torque_margin * limit) {
      check.reason = fmt::format(
          "reference command peak {:.3f} N m exceeds {:.2f} x the {:.2f} N m torque limit",
          check.u_ref_peak_nm, plan.torque_margin, limit);
      return check;
    }
  }
  // Every candidate is held to the base config's minimum margins (a candidate's own
  // [candidate.set] cannot lower them), whatever design.enforce_margins says.
  if (const auto shortfalls = margin_shortfalls(check.margins, base.design); !shortfalls.empty()) {
    check.reason = "stability margins: " + describe(shortfalls);
    return check;
  }
  check.reason = predict(plan, check);
  check.accepted = check.reason.empty();
  return check;
}

}  // namespace

std::vector<CandidateCheck> check_candidates(const TunePlan& plan, const Config& base) {
  std::vector<CandidateCheck> out;
  for (const auto& candidate : plan.candidates)
    out.push_back(check_candidate(plan, base, candidate));
  return out;
}

namespace {

struct TrialRecord {
  std::string name;
  std::size_t check_index = 0;
  double start_s = -1.0, end_s = -1.0;
  bool breached = false;
  double breach_s = -1.0, breach_error_rad = 0.0;
  MaxRms err_est, err_true, u_cmd;
  bool has_truth = false;
  bool ran() const { return start_s >= 0.0; }
};

// The trials as a SessionDirector: an initial hold on the base gains, then for each candidate a
// trial and a hold on its gains; on a breach, back to the last good gains and a hold.
class TuneDirector final : public SessionDirector {
 public:
  TuneDirector(const TunePlan& plan, const Config& base, const std::vector<CandidateCheck>& checks,
               Recorder* recorder)
      : plan_(plan),
        profile_(Profile::parse(plan.profile_spec, plan.trial_s)),
        recorder_(recorder) {
    base_ = control::make_controller(controller_spec(base));
    for (std::size_t i = 0; i < checks.size(); ++i) {
      if (!checks[i].accepted) continue;
      controllers_.push_back(control::make_controller(controller_spec(checks[i].config)));
      TrialRecord t;
      t.name = checks[i].name;
      t.check_index = i;
      trials_.push_back(t);
    }
    last_good_ = base_.get();
    hold_angle_ = profile_.at(0.0);
  }

  void set_recorder(Recorder* r) { recorder_ = r; }
  void set_watcher(SessionWatcher* w) { watcher_ = w; }
  const std::vector<TrialRecord>& trials() const { return trials_; }

  void engaged(double t_s) override {
    phase_ = Phase::kHold;
    phase_start_ = t_s;
    current_ = last_good_;
  }
  control::AxisController& controller(double) override { return *current_; }
  double target(double t_s) override {
    return phase_ == Phase::kTrial ? profile_.at(t_s - phase_start_) : hold_angle_;
  }

  bool observe(const SessionRow& row, bool has_truth) override {
    const double t = row.t_s;
    const double in_phase = t - phase_start_;
    switch (phase_) {
      case Phase::kTrial: {
        TrialRecord& trial = trials_[index_];
        trial.err_est.add(row.err_est_rad);
        trial.u_cmd.add(row.u_cmd_nm);
        if (has_truth) {
          trial.has_truth = true;
          trial.err_true.add(row.ref_angle_rad - row.true_angle_rad);
        }
        if (std::abs(row.err_est_rad) > plan_.max_error_rad) {
          trial.breached = true;
          trial.breach_s = t;
          trial.breach_error_rad = row.err_est_rad;
          trial.end_s = t;
          event(t, EventLevel::kWarning,
                "trial {}/{} '{}' cut short at {:.2f} s: tracking error {:+.4f} rad beyond {:.4f}; "
                "back to the last good gains",
                index_ + 1, trials_.size(), trial.name, t, row.err_est_rad, plan_.max_error_rad);
          current_ = last_good_;
          start(Phase::kHold, t);
          if (watcher_ != nullptr) watcher_->trial_running(-1, t);
          stop_after_hold_ = plan_.stop_on_breach;
        } else if (in_phase >= plan_.trial_s) {
          trial.end_s = t;
          last_good_ = controllers_[index_].get();
          event(t, EventLevel::kInfo, "trial {}/{} '{}' done: err_est max {:.4f} RMS {:.4f} rad",
                index_ + 1, trials_.size(), trial.name, trial.err_est.max_abs, trial.err_est.rms());
          start(Phase::kHold, t);
          if (watcher_ != nullptr) watcher_->trial_running(-1, t);
        }
        return false;
      }
      case Phase::kHold:
        if (in_phase < plan_.hold_s) return false;
        if (stop_after_hold_ || next_ >= trials_.size()) {
          phase_ = Phase::kDone;
          return true;
        }
        index_ = next_++;
        current_ = controllers_[index_].get();  // gains change at the hold, bumplessly
        trials_[index_].start_s = t;
        event(t, EventLevel::kInfo, "{} trial {}/{} '{}' starts", progress(index_), index_ + 1,
              trials_.size(), trials_[index_].name);
        start(Phase::kTrial, t);
        if (watcher_ != nullptr) watcher_->trial_running(static_cast<int>(index_), t);
        return false;
      case Phase::kDone:
        return true;
    }
    return false;
  }

 private:
  enum class Phase { kHold, kTrial, kDone };
  void start(Phase p, double t) {
    phase_ = p;
    phase_start_ = t;
  }
  // "[###-------]" (a fixed buffer: no allocation in the loop).
  const char* progress(std::size_t done) {
    const std::size_t width = progress_.size() - 3;
    const std::size_t filled = trials_.empty() ? 0 : done * width / trials_.size();
    progress_[0] = '[';
    for (std::size_t i = 0; i < width; ++i) progress_[i + 1] = i < filled ? '#' : '-';
    progress_[width + 1] = ']';
    progress_[width + 2] = '\0';
    return progress_.data();
  }
  template <typename... Args>
  void event(double t, EventLevel level, fmt::format_string<Args...> f, Args&&... args) {
    if (recorder_ != nullptr)
      recorder_->event(static_cast<std::uint64_t>(t * 1e6), level, f, std::forward<Args>(args)...);
  }

  SessionWatcher* watcher_ = nullptr;  ///< `--live`: told when each trial starts and ends
  const TunePlan& plan_;
  Profile profile_;
  Recorder* recorder_;
  std::unique_ptr<control::AxisController> base_;
  std::vector<std::unique_ptr<control::AxisController>> controllers_;
  std::vector<TrialRecord> trials_;
  control::AxisController* last_good_ = nullptr;
  control::AxisController* current_ = nullptr;
  Phase phase_ = Phase::kHold;
  double phase_start_ = 0.0;
  double hold_angle_ = 0.0;
  std::size_t index_ = 0, next_ = 0;
  bool stop_after_hold_ = false;
  std::array<char, 24> progress_{};
};

// Copies the rows of `source` with start_s <= t_s < end_s into `dir`/session.csv.
void write_trial_csv(const std::filesystem::path& source, const std::filesystem::path& dir,
                     double start_s, double end_s) {
  std::ifstream in(source);
  std::ofstream out(dir / "session.csv");
  std::string line;
  std::getline(in, line);
  out << line << '\n';
  while (std::getline(in, line)) {
    const double t = std::strtod(line.c_str(), nullptr);
    if (t >= start_s - 1e-9 && t < end_s - 1e-9) out << line << '\n';
  }
}

nlohmann::json check_json(const CandidateCheck& c) {
  return {{"name", c.name},
          {"accepted", c.accepted},
          {"reason", c.reason.empty() ? nlohmann::json(nullptr) : nlohmann::json(c.reason)},
          {"u_ref_peak_nm", c.u_ref_peak_nm},
          {"margins", margins_json(c.margins)},
          {"predicted",
           {{"err_est_max_rad", c.predicted_err_est_max_rad},
            {"err_true_max_rad", c.predicted_err_true_max_rad},
            {"u_peak_nm", c.predicted_u_peak_nm},
            {"sat_fraction", c.predicted_sat_fraction}}}};
}

// What the pre-check said of each candidate, one line each.
std::string check_listing(const std::vector<CandidateCheck>& checks) {
  std::string listing =
      fmt::format("tune: checking {} candidates before anything spins\n", checks.size());
  for (const auto& c : checks) {
    if (c.accepted) {
      fmt::format_to(std::back_inserter(listing),
                     "  accepted  {:<16} u_ref peak {:.3f} N m, predicted err_est max {:.4f} rad, "
                     "command {:.3f} N m\n",
                     c.name, c.u_ref_peak_nm, c.predicted_err_est_max_rad, c.predicted_u_peak_nm);
    } else {
      fmt::format_to(std::back_inserter(listing), "  REFUSED   {:<16} {}\n", c.name, c.reason);
    }
  }
  return listing;
}

nlohmann::json plan_json(const TunePlan& plan) {
  nlohmann::json search = nlohmann::json::object();
  for (const auto& [k, v] : plan.search) search[k] = v;
  return {{"profile", plan.profile_spec},
          {"trial_s", plan.trial_s},
          {"hold_s", plan.hold_s},
          {"torque_margin", plan.torque_margin},
          {"max_error_rad", plan.max_error_rad},
          {"on_breach", plan.stop_on_breach ? "stop" : "continue"},
          {"search", search}};
}

// Trial `k` as its own session folder in `dir` (its rows of session.csv, a session.json with
// the config and gains that ran); returns its tune.json entry. `session` is the tune
// session's session.json.
nlohmann::json write_trial(const std::filesystem::path& dir, std::size_t k, const TrialRecord& t,
                           const CandidateCheck& check, const nlohmann::json& session,
                           const TunePlan& plan) {
  nlohmann::json tj = check_json(check);
  tj["ran"] = t.ran();
  if (!t.ran()) return tj;
  const auto trial_dir = dir / fmt::format("trial-{}-{}", k + 1, t.name);
  std::filesystem::create_directories(trial_dir);
  write_trial_csv(dir / "session.csv", trial_dir, t.start_s, t.end_s >= 0 ? t.end_s : 1e300);
  nlohmann::json sj = session;
  sj["kind"] = "tune-trial";
  sj["candidate"] = t.name;
  // The session's config with the candidate's controller keys, the only ones it may set.
  sj["config"] = config_to_json(check.config);
  sj["controller"] =
      controller_design_json(*control::make_controller(controller_spec(check.config)));
  sj["trial"] = {{"start_s", t.start_s}, {"end_s", t.end_s}, {"breached", t.breached}};
  sj["end_state"] = t.breached ? "cut_short" : (t.end_s >= 0 ? "completed" : "interrupted");
  sj["abort_reason"] =
      t.breached ? nlohmann::json(fmt::format(
                       "tracking error {:+.4f} rad beyond the plan's {:.4f} rad at {:.2f} s",
                       t.breach_error_rad, plan.max_error_rad, t.breach_s))
                 : nlohmann::json(nullptr);
  write_json_atomically(trial_dir / "session.json", sj);
  tj["folder"] = trial_dir.filename().string();
  tj["measured"] = {{"err_est_max_rad", t.err_est.max_abs},
                    {"err_est_rms_rad", t.err_est.rms()},
                    {"u_peak_nm", t.u_cmd.max_abs}};
  if (t.has_truth) {
    tj["measured"]["err_true_max_rad"] = t.err_true.max_abs;
    tj["measured"]["err_true_rms_rad"] = t.err_true.rms();
  }
  tj["outcome"] = sj["end_state"];
  if (t.breached) tj["breach"] = {{"t_s", t.breach_s}, {"err_est_rad", t.breach_error_rad}};
  if (!t.breached && t.end_s >= 0) {
    // Ranked by the true error where the plant is emulated, else by the estimated one.
    tj["ranked_by"] = t.has_truth ? "err_true_rms_rad" : "err_est_rms_rad";
    tj["rank_score_rad"] = tj["measured"][tj["ranked_by"].get<std::string>()];
  }
  return tj;
}

std::string max_rms(const nlohmann::json& measured, const std::string& error) {
  if (!measured.contains(error + "_max_rad")) return "—";
  return fmt::format("{:.4f} / {:.4f}", measured[error + "_max_rad"].get<double>(),
                     measured[error + "_rms_rad"].get<double>());
}

// tune.md: the candidates with what was predicted and measured, each error column named for
// the error it is, then the ranking (`ranked`: indices into tune["trials"], best first).
std::string tune_markdown(const std::string& name, const TunePlan& plan, const nlohmann::json& tune,
                          const std::vector<CandidateCheck>& checks,
                          const std::vector<std::size_t>& ranked) {
  std::string md = fmt::format(
      "# Tuning session {}\n\nManoeuvre `{}`, {:.1f} s a trial, holds of {:.1f} s; error limit "
      "{:.4f} rad (on err_est).\n\n",
      name, plan.profile_spec, plan.trial_s, plan.hold_s, plan.max_error_rad);
  md +=
      "## Candidates\n\n`err_est`: the reference minus the predictor's estimate, the error the "
      "trials are cut on; `err_true`: the reference minus the emulator's true angle (emulated "
      "rigs only), the error they are ranked on where there is one.\n\n"
      "| candidate | checked | u_ref peak (N·m) | predicted err_est max (rad) | predicted u peak "
      "(N·m) | measured err_est max / RMS (rad) | measured err_true max / RMS (rad) | outcome "
      "|\n|---|---|---|---|---|---|---|---|\n";
  for (const auto& tj : tune["trials"]) {
    const nlohmann::json measured = tj.value("measured", nlohmann::json::object());
    md += fmt::format("| {} | accepted | {:.3f} | {:.4f} | {:.3f} | {} | {} | {} |\n",
                      tj["name"].get<std::string>(), tj["u_ref_peak_nm"].get<double>(),
                      tj["predicted"]["err_est_max_rad"].get<double>(),
                      tj["predicted"]["u_peak_nm"].get<double>(), max_rms(measured, "err_est"),
                      max_rms(measured, "err_true"), tj.value("outcome", "not run"));
  }
  for (const auto& c : checks) {
    if (!c.accepted)
      md += fmt::format("| {} | **refused**: {} | | | | | | never run |\n", c.name, c.reason);
  }
  md += "\n## Ranking (completed trials, by err_true RMS where emulated, else err_est RMS)\n\n";
  for (std::size_t i = 0; i < ranked.size(); ++i) {
    const auto& tj = tune["trials"][ranked[i]];
    const std::string by = tj["ranked_by"].get<std::string>();
    md += fmt::format("{}. {} — {} RMS {:.5f} rad\n", i + 1, tj["name"].get<std::string>(),
                      by.substr(0, by.find("_rms")), tj["rank_score_rad"].get<double>());
  }
  return md;
}

// best.toml: every key of the gain sections, written by the config's own TOML writer, so the
// file reads back as the config that ran (pid.d_cutoff_hz and all).
void write_best(const std::filesystem::path& dir, const CandidateCheck& best) {
  std::ofstream(dir / "best.toml") << fmt::format("# axisbench tune: best candidate '{}' of {}\n",
                                                  best.name, dir.filename().string())
                                   << config_to_toml(best.config, {"control", "pid", "ladrc"});
}

// The one session of the trials: a hold at the manoeuvre's start angle, long enough for every
// accepted trial and its hold, directed by `director`.
RunOptions trials_session(const RunOptions& options, const TunePlan& plan,
                          const std::vector<CandidateCheck>& checks, std::size_t accepted,
                          TuneDirector& director) {
  RunOptions o = options;
  o.kind = "tune";
  o.director = &director;
  if (o.watcher != nullptr) {
    nlohmann::json planned = nlohmann::json::array();
    for (const auto& c : checks) {
      if (c.accepted)
        planned.push_back({{"name", c.name}, {"control", config_to_json(c.config)["control"]}});
    }
    o.watcher->trials_planned(planned);
    director.set_watcher(o.watcher);
  }
  o.profile_spec =
      fmt::format("hold:value={}", Profile::parse(plan.profile_spec, plan.trial_s).at(0.0));
  o.duration_s = engage_time_s(o.config) + plan.hold_s +
                 static_cast<double>(accepted) * (plan.trial_s + plan.hold_s) + 60.0;
  return o;
}

}  // namespace

ProcedureResult run_tune(const TunePlan& plan, const RunOptions& options,
                         const OperatorSignals& signals) {
  // The manoeuvre and the faults, against the longest session the plan can give, before the
  // candidates are simulated (run_session checks the session it runs again).
  check_session_input(
      options.config,
      {plan.profile_spec,
       engage_time_s(options.config) + plan.hold_s +
           static_cast<double>(plan.candidates.size()) * (plan.trial_s + plan.hold_s) + 60.0,
       options.faults, false});
  const auto checks = check_candidates(plan, options.config);
  const auto accepted = static_cast<std::size_t>(
      std::count_if(checks.begin(), checks.end(), [](const auto& c) { return c.accepted; }));
  ProcedureOutput& output = output_or_silent(options.output);
  output.say(check_listing(checks));
  if (accepted == 0) {
    output.warn("tune: every candidate was refused; nothing runs\n");
    return {{}, SessionOutcome::kRefused, "every candidate was refused by the pre-check"};
  }
  TuneDirector director(plan, options.config, checks, nullptr);
  const ProcedureResult tune_session =
      run_session(trials_session(options, plan, checks, accepted, director), signals,
                  [&director](Recorder& r) { director.set_recorder(&r); });
  const auto& dir = tune_session.folder;

  // Each trial as its own session folder, then the ranked comparison.
  nlohmann::json tune = {{"plan", plan_json(plan)},
                         {"candidates", nlohmann::json::array()},
                         {"trials", nlohmann::json::array()}};
  for (const auto& c : checks) tune["candidates"].push_back(check_json(c));
  const auto session = read_json_file(dir / "session.json");
  std::vector<std::filesystem::path> trial_dirs;
  std::vector<std::size_t> ranked;
  const auto& trials = director.trials();
  for (std::size_t k = 0; k < trials.size(); ++k) {
    auto tj = write_trial(dir, k, trials[k], checks[trials[k].check_index], session, plan);
    if (tj.contains("folder")) trial_dirs.push_back(dir / tj["folder"].get<std::string>());
    if (tj.contains("rank_score_rad")) ranked.push_back(k);
    tune["trials"].push_back(std::move(tj));
  }
  std::stable_sort(ranked.begin(), ranked.end(), [&tune](std::size_t a, std::size_t b) {
    return tune["trials"][a]["rank_score_rad"].get<double>() <
           tune["trials"][b]["rank_score_rad"].get<double>();
  });
  std::string md = tune_markdown(dir.filename().string(), plan, tune, checks, ranked);
  if (!ranked.empty()) {
    const auto& best = checks[trials[ranked.front()].check_index];
    write_best(dir, best);
    tune["best"] = best.name;
    md += fmt::format("\nBest: **{}**, gains in `best.toml`.\n", best.name);
  }
  write_json_atomically(dir / "tune.json", tune);
  std::ofstream(dir / "tune.md") << md;
  if (!trial_dirs.empty()) write_comparison_report(trial_dirs, dir / "comparison", false);
  if (!options.quiet) output.say(md);
  return tune_session;
}

}  // namespace axisbench::bench
