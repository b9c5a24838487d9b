#pragma once
// The stability margins of a configured controller (control/loop_margins.hpp on the controller's
// own design model) and their check against the minimums of [design]. Where the check is
// enforced: `axisbench design` and tune's candidate pre-check always; validate() (so run,
// simulate and every other command) only with design.enforce_margins = true, otherwise run and
// simulate warn. The defaults are the issue-15 comparison's (gain margin 2 = 6 dB, phase margin
// 35 deg), which the paper's Table 1 design does not meet (gain margin 1.54): enforced
// everywhere by default, the default config would refuse itself. docs/design.md.
//
// Pure computation; each margins call evaluates the loop on a few thousand frequencies (a few
// milliseconds).

#include <string>
#include <vector>

#include "axisbench/config/config.hpp"
#include "axisbench/control/loop_margins.hpp"

namespace axisbench::bench {

/// The rig the margins assume: the controller's model of it (control.step_s, control.inertia,
/// control.actuator_pole; the pendulum of control.pendulum_mgl_nm when control.known_torque =
/// "pendulum") with the latency design.command_delay_s.
control::RigDesignModel design_rig(const Config& config);

/// Margins of the controller control.controller with the config's gains. Throws
/// std::invalid_argument for a bad gain set (as make_controller does); validate() refuses those
/// first.
control::LoopMargins config_margins(const Config& config);

/// One margin below its minimum.
struct MarginShortfall {
  std::string key;     ///< the [design] key of the limit ("design.min_gain_margin")
  std::string margin;  ///< "gain margin", "phase margin", "closed-loop stability"
  double value = 0.0;  ///< the design's (spectral radius for an unstable loop)
  double limit = 0.0;
  std::string text;  ///< "gain margin 1.54 (3.8 dB) is below design.min_gain_margin = 2 (6.0 dB)"
};

/// The margins of `margins` below `limits` (a limit of 0 is off). An unstable loop is one
/// shortfall, keyed design.min_gain_margin (no margin exists). Empty when every check passes.
std::vector<MarginShortfall> margin_shortfalls(const control::LoopMargins& margins,
                                               const Config::Design& limits);

/// The texts of `shortfalls` joined with "; ".
std::string describe(const std::vector<MarginShortfall>& shortfalls);

}  // namespace axisbench::bench
