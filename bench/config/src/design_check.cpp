#include "axisbench/config/design_check.hpp"

#include <cmath>

#include <fmt/format.h>

namespace axisbench::bench {

control::RigDesignModel design_rig(const Config& config) {
  control::RigDesignModel rig = control::rig_design_model(axis_model_params(config));
  if (config.control.known_torque == "pendulum")
    rig.pendulum_mgl_nm = config.control.pendulum_mgl_nm;
  rig.command_delay_s = config.design.command_delay_s;
  return rig;
}

control::LoopMargins config_margins(const Config& config) {
  return control::design_margins(controller_spec(config), design_rig(config));
}

std::vector<MarginShortfall> margin_shortfalls(const control::LoopMargins& m,
                                               const Config::Design& limits) {
  std::vector<MarginShortfall> out;
  if (m.status != control::LoopStatus::kStable) {
    out.push_back({"design.min_gain_margin", "closed-loop stability", m.spectral_radius, 1.0,
                   fmt::format("the closed loop is unstable (spectral radius {:.4f} >= 1): it "
                               "has no margins",
                               m.spectral_radius)});
    return out;
  }
  // Compared as stored: NaN never passes (a comparison with NaN is false).
  if (limits.min_gain_margin > 0.0 && !(m.gain_margin >= limits.min_gain_margin)) {
    out.push_back({"design.min_gain_margin", "gain margin", m.gain_margin, limits.min_gain_margin,
                   fmt::format("gain margin {:.3g} ({:.1f} dB) is below design.min_gain_margin = "
                               "{:g} ({:.1f} dB)",
                               m.gain_margin, m.gain_margin_db, limits.min_gain_margin,
                               20.0 * std::log10(limits.min_gain_margin))});
  }
  if (limits.min_phase_margin_deg > 0.0 && !(m.phase_margin_deg >= limits.min_phase_margin_deg)) {
    out.push_back(
        {"design.min_phase_margin_deg", "phase margin", m.phase_margin_deg,
         limits.min_phase_margin_deg,
         fmt::format("phase margin {:.1f} deg is below design.min_phase_margin_deg = {:g}",
                     m.phase_margin_deg, limits.min_phase_margin_deg)});
  }
  return out;
}

std::string describe(const std::vector<MarginShortfall>& shortfalls) {
  std::string out;
  for (const auto& s : shortfalls) out += (out.empty() ? "" : "; ") + s.text;
  return out;
}

}  // namespace axisbench::bench
