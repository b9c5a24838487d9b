#include "axisbench/procedures/identify.hpp"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <fstream>
#include <map>
#include <numbers>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "axisbench/analysis/report.hpp"
#include "axisbench/control/controller_factory.hpp"
#include "axisbench/control/rig_identification.hpp"
#include "axisbench/procedures/simulation.hpp"
#include "axisbench/record/session_files.hpp"
#include "axisbench/record/session_reader.hpp"
#include "axisbench/record/session_row.hpp"
#include "axisbench/session/bench_session.hpp"
#include "axisbench/session/excitation.hpp"
#include "axisbench/session/profile.hpp"
#include "axisbench/session/session_checks.hpp"

namespace axisbench::bench {

double check_excitation(const Config& c, const Excitation& excitation) {
  const double limit = c.control.torque_limit_nm;
  const double nyquist_hz = 0.5 / c.control.step_s;
  if (excitation.max_frequency_hz() > nyquist_hz) {
    throw std::invalid_argument(fmt::format(
        "excitation '{}' reaches {:g} Hz, beyond the control loop's Nyquist frequency {:g} Hz "
        "(control.step_s = {:g} s)",
        excitation.spec(), excitation.max_frequency_hz(), nyquist_hz, c.control.step_s));
  }
  if (excitation.peak_nm() > c.identify.max_amplitude_fraction * limit) {
    throw std::invalid_argument(
        fmt::format("excitation peak {:.3g} N m exceeds identify.max_amplitude_fraction ({:g}) x "
                    "the {:g} N m torque limit",
                    excitation.peak_nm(), c.identify.max_amplitude_fraction, limit));
  }
  // Simulate the session on the configured rig with the current gains.
  SimulationRequest request;
  request.config = c;
  request.profile_spec = "hold:value=0";
  const double start = engage_time_s(c) + c.identify.settle_s;
  request.duration_s = start + c.identify.duration_s;
  request.command_offset = [&excitation, start](double t) { return excitation.at(t - start); };
  struct PeakSink final : RowSink {
    double peak_angle = 0.0, peak_error = 0.0;
    std::uint64_t saturated = 0;
    void on_row(const SessionRow& r) override {
      if (r.state != SessionState::kClosedLoop) return;
      peak_angle = std::max(peak_angle, std::abs(r.true_angle_rad));
      peak_error = std::max(peak_error, std::abs(r.err_est_rad));
      saturated += (std::abs(r.u_applied_nm) >= c_limit - 1e-9) ? 1 : 0;
    }
    double c_limit = 0.0;
  } sink;
  sink.c_limit = limit;
  const auto simulated = simulate_in_memory(request, sink);
  if (simulated.outcome != SessionOutcome::kCompleted) {
    throw std::invalid_argument(fmt::format(
        "excitation '{}': the simulated session (the same engine and monitors as on the rig) did "
        "not complete: {}",
        excitation.spec(), simulated.reason));
  }
  if (sink.peak_angle > 0.8 * c.safety.tilt_limit_rad) {
    throw std::invalid_argument(
        fmt::format("excitation '{}' would tilt the rig to {:.3f} rad (simulated), beyond 0.8 x "
                    "safety.tilt_limit_rad ({:.3f})",
                    excitation.spec(), sink.peak_angle, c.safety.tilt_limit_rad));
  }
  if (sink.peak_error > 0.8 * c.safety.tracking_error_limit_rad) {
    throw std::invalid_argument(fmt::format(
        "excitation '{}' would drive the tracking error to {:.3f} rad (simulated), beyond 0.8 x "
        "safety.tracking_error_limit_rad ({:.3f})",
        excitation.spec(), sink.peak_error, c.safety.tracking_error_limit_rad));
  }
  if (sink.saturated > 0) {
    throw std::invalid_argument(
        fmt::format("excitation '{}' would saturate the command ({} steps, simulated)",
                    excitation.spec(), sink.saturated));
  }
  return sink.peak_angle;
}

namespace {

// Holds the angle, then adds the excitation for its duration, then ends the closed loop.
class IdentifyDirector final : public SessionDirector {
 public:
  IdentifyDirector(const Config& c, const Excitation& e, control::AxisController& controller)
      : excitation_(e),
        controller_(controller),
        settle_s_(c.identify.settle_s),
        duration_s_(c.identify.duration_s) {}
  void engaged(double t_s) override { start_s_ = t_s + settle_s_; }
  control::AxisController& controller(double) override { return controller_; }
  double target(double) override { return 0.0; }
  double command_offset(double t_s) override {
    return t_s >= start_s_ && t_s < start_s_ + duration_s_ ? excitation_.at(t_s - start_s_) : 0.0;
  }
  bool observe(const SessionRow& row, bool) override { return row.t_s >= start_s_ + duration_s_; }
  double start_s() const { return start_s_; }
  double end_s() const { return start_s_ + duration_s_; }

 private:
  const Excitation& excitation_;
  control::AxisController& controller_;
  double settle_s_, duration_s_, start_s_ = 1e300;
};

nlohmann::json estimate_json(const control::Estimate& e) {
  return {{"value", e.value}, {"sigma", e.sigma}};
}

// The closed-loop steps of the excitation window (session.csv's rows): the input of the fit,
// with the median IMU age as the measurement lag.
control::IdentificationData identification_data(const SessionTable& csv, double step_s,
                                                const IdentifyDirector& director,
                                                const Excitation& excitation) {
  control::IdentificationData data;
  data.step_s = step_s;
  const auto& t = csv.at("t_s");
  std::vector<double> ages;
  for (std::size_t r = 0; r < csv.rows; ++r) {
    if (csv.state[r] != state_name(SessionState::kClosedLoop) || t[r] < director.start_s() ||
        t[r] >= director.end_s())
      continue;
    data.torque_nm.push_back(csv.at("u_applied_nm")[r]);
    data.rate_rad_s.push_back(csv.at("gyro_rate_rad_s")[r]);
    data.window_s.push_back(csv.at("imu_covered_us")[r] * 1e-6);
    data.step_time_s.push_back(t[r]);
    data.angle_rad.push_back(csv.at("est_angle_rad")[r]);
    data.excitation_nm.push_back(excitation.at(t[r] - director.start_s()));
    ages.push_back(csv.at("imu_age_us")[r]);
  }
  std::nth_element(ages.begin(), ages.begin() + static_cast<long>(ages.size() / 2), ages.end());
  data.measurement_lag_s = ages.empty() ? 0.0 : ages[ages.size() / 2] * 1e-6;
  return data;
}

// identify.json but for the proposals: the excitation, the estimates, the fit and, on the
// built-in emulator, its truth for comparison (not used by the estimate).
nlohmann::json identify_json(const RunOptions& options, const Config& config,
                             const Excitation& excitation, double predicted_angle,
                             const IdentifyDirector& director,
                             const control::IdentificationData& data,
                             const control::IdentificationResult& result) {
  nlohmann::json j;
  j["excitation"] = excitation.spec();
  j["predicted_peak_angle_rad"] = predicted_angle;
  j["window_s"] = {director.start_s(), director.end_s()};
  j["samples"] = result.samples;
  j["estimates"] = {{"inertia_kgm2", estimate_json(result.inertia)},
                    {"actuator_pole_rad_s", estimate_json(result.actuator_pole)},
                    {"beta",
                     {{"value", result.actuator_pole.value * data.step_s},
                      {"sigma", result.actuator_pole.sigma * data.step_s}}},
                    {"constant_torque_nm", estimate_json(result.constant_torque)},
                    {"viscous_nms", estimate_json(result.viscous)},
                    {"coulomb_nm", estimate_json(result.coulomb)}};
  if (result.pendulum) j["estimates"]["pendulum_mgl_nm"] = estimate_json(*result.pendulum);
  j["fit"] = {{"residual_rms_rad_s", result.residual_rms},
              {"command_delay_s", result.command_delay_s},
              {"command_delay_sigma_s", result.command_delay_sigma_s},
              {"measurement_lag_s", data.measurement_lag_s},
              {"fit_percent_holdout", result.fit_percent_holdout},
              {"whiteness_fraction", result.whiteness_fraction}};
  if (options.can_interface.empty()) {
    j["truth"] = {{"inertia_kgm2", config.rig.inertia},
                  {"actuator_pole_rad_s", config.rig.actuator_pole},
                  {"viscous_nms", config.rig.viscous_friction},
                  {"coulomb_nm", config.rig.coulomb_friction_nm},
                  {"constant_torque_nm", config.rig.imbalance_nm},
                  {"faults", options.faults}};
  }
  return j;
}

// An eigenvalue set proposed for tune: guidance and feedback gamma g, g, g.
struct Proposal {
  std::string name;
  double gamma = 0.0;
  double u_ref_peak_nm = 0.0;  ///< the manoeuvre's reference command peak with it
};

// Starting from `gamma`, scaled down (x 0.95, at most 40 times) until the manoeuvre's reference
// command peak keeps a 0.8 margin under the torque limit with the identified model.
Proposal scaled_proposal(std::string name, double gamma, const Config& identified,
                         const Profile& manoeuvre) {
  Proposal p{std::move(name), gamma, 0.0};
  for (int attempt = 0; attempt < 40; ++attempt, p.gamma *= 0.95) {
    Config c = identified;
    const double g = p.gamma;
    c.control.guidance.set_gammas({g, g, g});
    c.control.feedback.set_gammas({g, g, g});
    try {
      validate(c);
    } catch (const ConfigError&) {
      continue;
    }
    control::AdrcEmcController guidance(controller_params(c).adrc_emc);
    guidance.reset(manoeuvre.at(0.0));
    p.u_ref_peak_nm = 0.0;
    for (double tt = 0.0; tt < 8.0; tt += c.control.step_s) {
      guidance.step({0.0, manoeuvre.at(tt), 0.0});
      p.u_ref_peak_nm = std::max(p.u_ref_peak_nm, std::abs(guidance.status().u_ref_nm));
    }
    if (p.u_ref_peak_nm <= 0.8 * c.control.torque_limit_nm) break;
  }
  return p;
}

// Guidance and feedback at the identified actuator frequency beta = p T (paper 3.2.4), and a
// gentler set at 0.8 of it.
std::vector<Proposal> proposals(const Config& config, const control::IdentificationResult& result,
                                double beta) {
  Config identified = config;
  identified.control.inertia = result.inertia.value;
  identified.control.actuator_pole = result.actuator_pole.value;
  const Profile manoeuvre = Profile::parse(config.identify.manoeuvre, 20.0);
  std::vector<Proposal> out;
  for (const auto& [name, factor] : {std::pair{"at-actuator", 1.0}, std::pair{"gentle", 0.8}})
    out.push_back(scaled_proposal(name, std::min(beta * factor, 1.5), identified, manoeuvre));
  return out;
}

nlohmann::json proposals_json(const std::vector<Proposal>& proposals) {
  nlohmann::json out = nlohmann::json::array();
  for (const auto& p : proposals) {
    const double g = p.gamma;
    out.push_back({{"name", p.name},
                   {"guidance_gamma", {g, g, g}},
                   {"feedback_gamma", {g, g, g}},
                   {"u_ref_peak_nm", p.u_ref_peak_nm}});
  }
  return out;
}

// tune-plan.toml: the manoeuvre and limits, one candidate per proposal with the identified model.
std::string tune_plan_toml(const std::string& session, const Config& config,
                           const std::vector<Proposal>& proposals,
                           const control::IdentificationResult& result) {
  std::string plan = fmt::format(
      "# Proposed by axisbench identify ({}): the identified model and eigenvalue sets\n"
      "[manoeuvre]\nprofile = {}\nduration_s = 8.0\nhold_s = 2.0\n\n[limits]\ntorque_margin = "
      "0.8\nmax_error_rad = 0.03\n",
      session, toml_quoted(config.identify.manoeuvre));
  for (const auto& p : proposals) {
    const double g = p.gamma;
    plan += fmt::format(
        "\n[[candidate]]\nname = \"{}\"\nguidance_gamma = [{:.4f}, {:.4f}, {:.4f}]\nfeedback_gamma "
        "= [{:.4f}, {:.4f}, {:.4f}]\n"
        "[candidate.set]\n\"control.inertia\" = {:.6g}\n\"control.actuator_pole\" = {:.6g}\n",
        p.name, g, g, g, g, g, g, result.inertia.value, result.actuator_pole.value);
  }
  return plan;
}

// identified.toml: the estimates as config, for the controller and for the emulator.
std::string identified_toml(const std::string& session,
                            const control::IdentificationResult& result) {
  return fmt::format(
      "# axisbench identify ({}): estimates +- 1 sigma\n[control]\ninertia = {:.6g}          # +- "
      "{:.2g}\nactuator_pole = {:.6g}    # +- {:.2g} rad/s\n\n"
      "[rig]   # the same figures, for the emulator\ninertia = {:.6g}\nactuator_pole = "
      "{:.6g}\nimbalance_nm = {:.6g}\nviscous_friction = {:.6g}\ncoulomb_friction_nm = {:.6g}\n",
      session, result.inertia.value, result.inertia.sigma, result.actuator_pole.value,
      result.actuator_pole.sigma, result.inertia.value, result.actuator_pole.value,
      result.constant_torque.value, std::max(result.viscous.value, 0.0),
      std::max(result.coulomb.value, 0.0));
}

// identify-fit.csv: the held-out rate increments, measured and predicted one step ahead.
void write_fit_csv(const std::filesystem::path& path, const control::IdentificationResult& result) {
  std::ofstream fit(path);
  fit << "k,measured_rate_increment_rad_s,predicted_rate_increment_rad_s\n";
  for (std::size_t k = 0; k < result.holdout_measured.size(); ++k) {
    fit << fmt::format("{},{:.9g},{:.9g}\n", k, result.holdout_measured[k],
                       result.holdout_predicted[k]);
  }
}

// identify.md: the estimates with their 3-sigma and the emulator's truth, the fit, the figures.
std::string identify_markdown(const std::string& session, const Config& config,
                              const Excitation& excitation, const nlohmann::json& j,
                              const control::IdentificationResult& result, double beta) {
  auto row = [&](const char* name, const char* unit, const control::Estimate& e,
                 const char* truth_key) {
    std::string truth = "—";
    if (j.contains("truth") && truth_key != nullptr)
      truth = fmt::format("{:.5g}", j["truth"][truth_key].get<double>());
    return fmt::format("| {} | {:.5g} | {:.2g} | {} | {} |\n", name, e.value, 3 * e.sigma, unit,
                       truth);
  };
  std::string md = fmt::format(
      "# Identification {}\n\nExcitation `{}` for {:.0f} s on the closed loop ({} samples).\n\n"
      "| parameter | estimate | ± 3σ | unit | emulator truth |\n|---|---|---|---|---|\n",
      session, excitation.spec(), config.identify.duration_s, result.samples);
  md += row("inertia J", "kg·m²", result.inertia, "inertia_kgm2");
  md += row("actuator pole p", "rad/s", result.actuator_pole, "actuator_pole_rad_s");
  md += row("constant torque", "N·m", result.constant_torque, "constant_torque_nm");
  md += row("viscous friction", "N·m·s/rad", result.viscous, "viscous_nms");
  md += row("Coulomb friction", "N·m", result.coulomb, "coulomb_nm");
  if (result.pendulum) md += row("pendulum m·g·l", "N·m", *result.pendulum, nullptr);
  md += fmt::format(
      "\nFit: residual RMS {:.3g} rad/s; held-out fit {:.1f} %; residual whiteness {:.0f} % of "
      "lags 1–20 inside ±1.96/√N.\n\n"
      "Proposed for `tune` (`tune-plan.toml`): guidance and feedback γ at β = p·T = {:.3f}, scaled "
      "to keep the "
      "reference peak under 0.8 × the torque "
      "limit.\n\n![fit](identify-fit.png)\n![bode](identify-bode.png)\n",
      result.residual_rms, result.fit_percent_holdout, 100 * result.whiteness_fraction, beta);
  return md;
}

}  // namespace

ProcedureResult run_identify(const RunOptions& options, const std::string& excitation_spec,
                             const OperatorSignals& signals) {
  ProcedureOutput& output = output_or_silent(options.output);
  Config config = options.config;
  validate(config);
  const Excitation excitation =
      Excitation::parse(excitation_spec.empty() ? config.identify.excitation : excitation_spec);
  const double predicted_angle =
      check_excitation(config, excitation);  // refuses before anything starts
  auto controller = control::make_controller(controller_spec(config));
  IdentifyDirector director(config, excitation, *controller);
  RunOptions o = options;
  o.kind = "identify";
  o.director = &director;
  o.profile_spec = "hold:value=0";
  o.duration_s =
      engage_time_s(config) + config.identify.settle_s + config.identify.duration_s + 60.0;
  o.label = o.label.empty() ? "identify" : o.label;
  const ProcedureResult session = run_session(o, signals);
  const auto& dir = session.folder;
  if (session.outcome != SessionOutcome::kCompleted) {
    output.warn(
        fmt::format("identify: the session did not complete ({}); no estimate\n", session.reason));
    return session;
  }

  const control::IdentificationData data = identification_data(
      read_session_csv(dir / "session.csv"), config.control.step_s, director, excitation);
  control::IdentificationOptions io;
  io.estimate_pendulum = config.identify_pendulum_text == "yes";
  const auto result = control::identify_rig(data, io);
  const double beta = std::clamp(result.actuator_pole.value * data.step_s, 0.02, 0.9);
  const std::vector<Proposal> proposed = proposals(config, result, beta);
  nlohmann::json j =
      identify_json(options, config, excitation, predicted_angle, director, data, result);
  j["proposals"] = proposals_json(proposed);
  const std::string name = dir.filename().string();
  write_json_atomically(dir / "identify.json", j);
  std::ofstream(dir / "tune-plan.toml") << tune_plan_toml(name, config, proposed, result);
  std::ofstream(dir / "identified.toml") << identified_toml(name, result);
  write_fit_csv(dir / "identify-fit.csv", result);
  const std::string md = identify_markdown(name, config, excitation, j, result, beta);
  std::ofstream(dir / "identify.md") << md;
  for (const auto& note : run_plot_script("plot_identify.py", {dir.string()}))
    output.warn("identify: " + note + '\n');
  if (!options.quiet) output.say(md);
  return session;
}

}  // namespace axisbench::bench
