// `axisbench design`: the stability margins of the controller on its design model, checked
// against design.min_*; design.json, Bode and Nyquist data and figures.

#include "axisbench/procedures/design.hpp"

#include <cmath>
#include <iostream>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "axisbench/cli/exit_status.hpp"
#include "axisbench/config/design_check.hpp"
#include "command.hpp"
#include "console.hpp"
#include "options.hpp"
#include "session_command.hpp"

namespace axisbench::bench::cli {
namespace {

std::string margin_line(double value, const char* format, double omega) {
  if (std::isnan(value)) return "-";
  if (std::isinf(value)) return "none";
  std::string s = fmt::format(fmt::runtime(format), value);
  if (std::isfinite(omega)) s += fmt::format(" at {:.3g} rad/s", omega);
  return s;
}

// One line of a controller's table: name, value, then the verdict against the limit if any.
void print_row(const char* name, const std::string& value, const std::string& tail) {
  std::string line = fmt::format("  {:<24} {:<34} {}", name, value, tail);
  line.erase(line.find_last_not_of(' ') + 1);
  std::cout << line << '\n';
}

// A controller's margins, each beside its minimum (design.min_*) where it has one.
void print_margins(const ControllerDesign& d, const Config::Design& limits) {
  const auto& m = d.margins;
  const auto limit = [](double v, const std::string& text) {
    return v > 0.0 ? text : std::string("(no minimum)");
  };
  auto verdict = [&](const char* key) {
    for (const auto& s : d.shortfalls)
      if (s.key == key) return std::string("BELOW ");
    return std::string("ok    ");
  };
  print_row(
      "gain margin",
      margin_line(m.gain_margin, "{:.3f}", m.gain_margin_omega_rad_s) +
          (std::isfinite(m.gain_margin_db) ? fmt::format(" ({:.1f} dB)", m.gain_margin_db) : ""),
      verdict("design.min_gain_margin") +
          limit(limits.min_gain_margin, fmt::format("min {:g} ({:.1f} dB)", limits.min_gain_margin,
                                                    20.0 * std::log10(limits.min_gain_margin))));
  print_row("gain reduction margin",
            m.gain_reduction_margin == 0.0
                ? std::string("0 (stable down to zero gain)")
                : margin_line(m.gain_reduction_margin, "{:.3f}", m.gain_reduction_omega_rad_s),
            "");
  print_row("phase margin",
            margin_line(m.phase_margin_deg, "{:.1f} deg", m.gain_crossover_omega_rad_s),
            verdict("design.min_phase_margin_deg") +
                limit(limits.min_phase_margin_deg,
                      fmt::format("min {:g} deg", limits.min_phase_margin_deg)));
}

// What the loop suffers before it fails: delay, sensitivity and the disturbance response.
void print_robustness(const control::LoopMargins& m) {
  print_row(
      "delay margin",
      std::isfinite(m.delay_margin_s)
          ? fmt::format("{:.1f} ms ({:.2f} steps)", 1e3 * m.delay_margin_s, m.delay_margin_steps)
          : margin_line(m.delay_margin_s, "{}", NAN),
      "");
  print_row("sensitivity peak Ms",
            margin_line(m.sensitivity_peak, "{:.3f}", m.sensitivity_peak_omega_rad_s), "");
  print_row("disturbance peak",
            margin_line(m.disturbance_peak_rad_per_nm, "{:.4g} rad/(N m)",
                        m.disturbance_peak_omega_rad_s),
            "");
  print_row("0.2 N m torque step peak",
            std::isfinite(m.disturbance_step_peak_rad)
                ? fmt::format("{:.2f} mrad at {:.2f} s", 1e3 * m.disturbance_step_peak_rad,
                              m.disturbance_step_peak_time_s)
                : "-",
            "");
}

// The console table of `axisbench design`.
void print_design(const DesignResult& r) {
  std::cout << fmt::format(
      "design: rig model T = {:g} s, J = {:g} kg m^2, actuator pole {:g} rad/s, "
      "command delay {:g} s{}; ADRC-EMC internal model '{}'\n",
      r.rig.step_s, r.rig.inertia, r.rig.actuator_pole, r.rig.command_delay_s,
      r.rig.pendulum_mgl_nm != 0.0 ? fmt::format(", pendulum {:g} N m", r.rig.pendulum_mgl_nm)
                                   : std::string(),
      r.internal_model);
  for (const auto& d : r.designs) {
    const auto& m = d.margins;
    std::cout << fmt::format("\n{}: {}\n", control::to_string(d.kind),
                             m.status == control::LoopStatus::kStable ? "stable" : "UNSTABLE");
    print_row("spectral radius", fmt::format("{:.4f}", m.spectral_radius), "");
    if (m.status != control::LoopStatus::kStable) continue;
    print_margins(d, r.limits);
    print_robustness(m);
    print_row("gyro-noise command std", fmt::format("{:.4f} N m", d.gyro_noise_command_std_nm),
              "linear, at imu.gyro_noise_density");
  }
  if (!r.folder.empty()) std::cout << "\ndesign: " << (r.folder / "design.json").string() << '\n';
}

// Each design below the minimum margins, on stderr; the default design's says how to meet them.
void print_shortfalls(const DesignResult& result, const Config& config) {
  for (const auto& d : result.designs) {
    if (d.shortfalls.empty()) continue;
    Config as_run = config;
    as_run.control.controller = d.kind;
    std::cerr << "design: " << control::to_string(d.kind)
              << " is below the minimum margins: " << describe(d.shortfalls)
              << (default_design(as_run) ? " (the default design; " + margin_remedy(d.kind) + ")"
                                         : std::string())
              << '\n';
  }
}

class DesignCommand final : public Command {
 public:
  CLI::App& add_to(CLI::App& app) override {
    auto* design = app.add_subcommand(
        "design",
        "Stability margins of the controller on its design model (gain, phase and delay margins, "
        "Ms, disturbance response), checked against design.min_*; Bode and Nyquist data and "
        "figures");
    add_config_options(*design, common_);
    design->add_option("--out", common_.out_dir,
                       "Folder for design.json, the CSVs and figures (default: "
                       "logs/<YYYYmmdd-HHMMSS>-design; must be new or empty, or --force)");
    design->add_flag("--force", common_.force,
                     "Replace an earlier design's files in a non-empty --out folder");
    design->add_flag("--all", all_, "All three controllers, not only control.controller");
    design->add_flag("--json", json_, "Print design.json instead of the table");
    design->add_flag("--no-figures", no_figures_, "Skip the PNG figures (no python3 needed)");
    return *design;
  }

  int run() override {
    DesignRequest request;
    request.config = load_config(common_);
    validate(request.config);
    request.all = all_;
    request.out_dir = common_.out_dir;
    request.force = common_.force;
    request.figures = !no_figures_;
    const DesignResult result = run_design(request);
    if (json_) {
      std::cout << design_json(result).dump(2) << '\n';
    } else {
      print_design(result);
    }
    print_notes(result.notes);
    if (result.passes()) return kExitOk;
    print_shortfalls(result, request.config);
    return kExitPreArm;
  }

 private:
  CommonOptions common_;  ///< --config, --set, --out and --force
  bool all_ = false, json_ = false, no_figures_ = false;
};

}  // namespace

std::unique_ptr<Command> make_design_command() { return std::make_unique<DesignCommand>(); }

}  // namespace axisbench::bench::cli
