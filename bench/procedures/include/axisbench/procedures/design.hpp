#pragma once
// `axisbench design`: the stability margins of the configured controller (or of all three) on
// the controller's own design model (config/design_check.hpp), checked against the minimums of
// [design], with the loop's frequency response written as CSV (Bode and Nyquist data) and drawn
// by scripts/plot_design.py through the analysis layer's python caller. Nothing spins, nothing
// is simulated: the loop is the linear one of control/loop_margins.hpp.
//
// Returns data only: whether a shortfall makes the command fail is the command line's to decide.

#include <filesystem>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "axisbench/config/config.hpp"
#include "axisbench/config/design_check.hpp"
#include "axisbench/control/loop_margins.hpp"

namespace axisbench::bench {

struct DesignRequest {
  Config config;            ///< validated by the caller
  bool all = false;         ///< the three controllers, not only control.controller
  std::string out_dir;      ///< "" : logs/<YYYYmmdd-HHMMSS>-design
  bool force = false;       ///< replace the files of an earlier design (or session) in out_dir
  bool write_files = true;  ///< false: margins only (no folder, no CSV, no figures)
  bool figures = true;      ///< PNGs through python3 (needs write_files)
  int sweep_points = 400;   ///< frequency points of the CSV, log-spaced up to pi / T
};

/// One controller's design.
struct ControllerDesign {
  control::ControllerKind kind = control::ControllerKind::kAdrcEmc;
  control::LoopMargins margins;
  std::vector<MarginShortfall> shortfalls;  ///< below the config's design.min_*; empty: passes
  std::vector<control::FrequencyPoint> sweep;
  /// The command's std under the gyro's white noise alone (imu.gyro_noise_density) on the design
  /// model (control/loop_noise.hpp): the linear quiet-hold noise, without friction or the rest.
  double gyro_noise_command_std_nm = 0.0;
  std::filesystem::path csv;  ///< frequency-<kind>.csv ("" when no files were written)
};

struct DesignResult {
  std::vector<ControllerDesign> designs;  ///< control.controller first
  control::RigDesignModel rig;
  Config::Design limits;
  std::string internal_model;      ///< control.internal_model (ADRC-EMC's predictor)
  std::filesystem::path folder;    ///< "" when no files were written
  std::vector<std::string> notes;  ///< figure problems (no python3, ...)
  bool passes() const;             ///< no design has a shortfall
};

/// Computes the margins and, when asked, writes design.json, frequency-<kind>.csv and the
/// figures (bode.png, nyquist.png) into the folder. Throws std::invalid_argument for a gain set
/// the controller refuses (validate() refuses those first) or an --out folder that is not
/// empty; std::runtime_error when the folder cannot be written.
DesignResult run_design(const DesignRequest& request);

/// What is known of gains for `kind` that meet the minimum margins, for the messages about a
/// default design below them: `axisbench tune --search` finds such gains for adrc-emc and pid;
/// for ladrc it finds none (docs/results.md: every margin-feasible LADRC lets the 0.2 N m step
/// through beyond the tracking-error limit), and no feasible LADRC design is known.
std::string margin_remedy(control::ControllerKind kind);

/// design.json: the rig, the limits and each controller's margins (NaN as null), shortfalls.
nlohmann::json design_json(const DesignResult& result);

/// The margins of one design as a JSON object (NaN as null), as tune.json records them.
nlohmann::json margins_json(const control::LoopMargins& margins);

}  // namespace axisbench::bench
