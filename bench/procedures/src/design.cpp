#include "axisbench/procedures/design.hpp"

#include <cmath>
#include <fstream>
#include <numbers>
#include <stdexcept>

#include <fmt/format.h>

#include "axisbench/analysis/report.hpp"
#include "axisbench/control/loop_noise.hpp"
#include "axisbench/record/session_files.hpp"

namespace axisbench::bench {
namespace {

nlohmann::json number(double v) {
  if (std::isnan(v)) return nullptr;
  if (std::isinf(v)) return v > 0 ? "inf" : "-inf";
  return v;
}

void write_sweep_csv(const std::filesystem::path& path,
                     const std::vector<control::FrequencyPoint>& sweep) {
  std::ofstream out(path);
  out << "omega_rad_s,f_hz,loop_re,loop_im,loop_abs_db,loop_phase_deg,sensitivity_abs,"
         "disturbance_abs_rad_per_nm\n";
  for (const auto& p : sweep) {
    out << fmt::format("{:.9g},{:.9g},{:.9g},{:.9g},{:.6f},{:.6f},{:.9g},{:.9g}\n", p.omega_rad_s,
                       p.omega_rad_s / (2.0 * std::numbers::pi), p.loop.real(), p.loop.imag(),
                       20.0 * std::log10(std::abs(p.loop)),
                       std::arg(p.loop) * 180.0 / std::numbers::pi, std::abs(p.sensitivity),
                       std::abs(p.disturbance));
  }
  if (!out) throw std::runtime_error("cannot write " + path.string());
}

}  // namespace

bool DesignResult::passes() const {
  for (const auto& d : designs)
    if (!d.shortfalls.empty()) return false;
  return true;
}

nlohmann::json margins_json(const control::LoopMargins& m) {
  return {{"status", m.status == control::LoopStatus::kStable ? "stable" : "unstable"},
          {"spectral_radius", number(m.spectral_radius)},
          {"gain_margin", number(m.gain_margin)},
          {"gain_margin_db", number(m.gain_margin_db)},
          {"gain_margin_omega_rad_s", number(m.gain_margin_omega_rad_s)},
          {"gain_reduction_margin", number(m.gain_reduction_margin)},
          {"gain_reduction_omega_rad_s", number(m.gain_reduction_omega_rad_s)},
          {"phase_margin_deg", number(m.phase_margin_deg)},
          {"gain_crossover_omega_rad_s", number(m.gain_crossover_omega_rad_s)},
          {"delay_margin_s", number(m.delay_margin_s)},
          {"delay_margin_steps", number(m.delay_margin_steps)},
          {"sensitivity_peak", number(m.sensitivity_peak)},
          {"sensitivity_peak_omega_rad_s", number(m.sensitivity_peak_omega_rad_s)},
          {"disturbance_peak_rad_per_nm", number(m.disturbance_peak_rad_per_nm)},
          {"disturbance_peak_omega_rad_s", number(m.disturbance_peak_omega_rad_s)},
          {"disturbance_step_peak_rad", number(m.disturbance_step_peak_rad)},
          {"disturbance_step_peak_time_s", number(m.disturbance_step_peak_time_s)}};
}

nlohmann::json design_json(const DesignResult& r) {
  nlohmann::json designs = nlohmann::json::array();
  for (const auto& d : r.designs) {
    nlohmann::json shortfalls = nlohmann::json::array();
    for (const auto& s : d.shortfalls) {
      shortfalls.push_back({{"key", s.key},
                            {"margin", s.margin},
                            {"value", number(s.value)},
                            {"limit", s.limit},
                            {"text", s.text}});
    }
    designs.push_back({{"controller", control::to_string(d.kind)},
                       {"margins", margins_json(d.margins)},
                       {"gyro_noise_command_std_nm", number(d.gyro_noise_command_std_nm)},
                       {"passes", d.shortfalls.empty()},
                       {"shortfalls", shortfalls},
                       {"csv", d.csv.empty() ? nlohmann::json(nullptr)
                                             : nlohmann::json(d.csv.filename().string())}});
  }
  return {{"rig",
           {{"step_s", r.rig.step_s},
            {"inertia", r.rig.inertia},
            {"actuator_pole", r.rig.actuator_pole},
            {"pendulum_mgl_nm", r.rig.pendulum_mgl_nm},
            {"command_delay_s", r.rig.command_delay_s}}},
          {"limits",
           {{"min_gain_margin", r.limits.min_gain_margin},
            {"min_phase_margin_deg", r.limits.min_phase_margin_deg},
            {"enforce_margins", r.limits.enforce_margins}}},
          {"internal_model", r.internal_model},
          {"disturbance_step_nm", control::MarginOptions{}.disturbance_step_nm},
          {"passes", r.passes()},
          {"designs", designs}};
}

std::string margin_remedy(control::ControllerKind kind) {
  if (kind == control::ControllerKind::kLinearAdrc)
    return "Herbst's form has none; with the actuator model, axisbench tune --search --controller "
           "ladrc --set ladrc.actuator_speedup=4 finds gains that meet them, docs/design.md";
  return fmt::format("axisbench tune --search --controller {} finds gains that meet them",
                     control::to_string(kind));
}

DesignResult run_design(const DesignRequest& request) {
  const Config& config = request.config;
  DesignResult result;
  result.rig = design_rig(config);
  result.limits = config.design;
  result.internal_model = control::to_string(config.control.internal_model);
  std::vector<control::ControllerKind> kinds{config.control.controller};
  if (request.all) {
    for (const auto k : control::kControllerKinds)
      if (k != kinds.front()) kinds.push_back(k);
  }
  const control::ControllerParams params = controller_params(config);
  for (const auto& kind : kinds) {
    ControllerDesign d;
    d.kind = kind;
    const control::ControllerSpec spec = control::controller_spec(kind, params);
    const control::FeedbackLoop loop = control::controller_loop(spec, result.rig);
    d.margins = control::loop_margins(loop);
    d.shortfalls = margin_shortfalls(d.margins, config.design);
    d.sweep = control::frequency_sweep(loop, request.sweep_points);
    d.gyro_noise_command_std_nm =
        control::gyro_noise_command_std(spec, result.rig, config.imu.gyro_noise_density);
    result.designs.push_back(std::move(d));
  }
  if (!request.write_files) return result;

  // Only now, with every design computed, does a folder appear.
  result.folder = make_session_dir(request.out_dir, request.out_dir.empty() ? "design" : "", "logs",
                                   request.force);
  for (auto& d : result.designs) {
    d.csv = result.folder / fmt::format("frequency-{}.csv", control::to_string(d.kind));
    write_sweep_csv(d.csv, d.sweep);
  }
  {
    std::ofstream out(result.folder / "design.json");
    out << design_json(result).dump(2) << '\n';
    if (!out) throw std::runtime_error("cannot write " + (result.folder / "design.json").string());
  }
  if (request.figures) {
    result.notes = run_plot_script("plot_design.py", {result.folder.string()});
  }
  return result;
}

}  // namespace axisbench::bench
