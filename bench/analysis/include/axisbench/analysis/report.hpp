#pragma once
// `axisbench report`: figures a bench engineer compares, from a session folder's files alone:
// tracking errors, the step response of every target step, command and saturation, the
// disturbance estimate (against the truth where the plant was emulated), message rates and
// losses, loop lateness, end state. Written as report.json and report.md, with PNG figures
// drawn by scripts/plot_session.py.

#include <cmath>
#include <filesystem>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

namespace axisbench::bench {

/// One step of the target and how `y` answered it (times in s from the step).
struct StepResponse {
  double t_s = 0.0;
  double from = 0.0, to = 0.0;
  double rise_time_s = NAN;         ///< 10 % to 90 % of the step; NaN if 90 % never reached
  double overshoot_pct = 0.0;       ///< beyond the new value, in % of the step
  double settling_time_s = NAN;     ///< last exit from the +-band (2 %) band; NaN if not settled
  double steady_state_error = 0.0;  ///< to - y, mean over the last 10 % of the segment
};

/// The step responses of `y` to every change of `target` while `active`. A step lasts until
/// the next change or the end of the active stretch; steps smaller than `min_step` are ignored.
std::vector<StepResponse> step_responses(const std::vector<double>& t,
                                         const std::vector<double>& target,
                                         const std::vector<double>& y,
                                         const std::vector<bool>& active, double band = 0.02,
                                         double min_step = 1e-6);

/// Runs the plotting script `script_name` of scripts/ (or of $AXISBENCH_SCRIPTS) as
/// `/usr/bin/python3 SCRIPT ARGS...`, each of `args` one argument as it is (no shell: any
/// character of a path is safe), and waits for it. The one place that calls python. Returns a
/// note when the figures could not be drawn (script missing, python3 not started, the script
/// failing: the note ends with the last line it wrote on stderr, e.g. "cannot write
/// out/tracking.png: No space left on device"), empty when the script ran.
std::vector<std::string> run_plot_script(const std::string& script_name,
                                         const std::vector<std::string>& args);

/// Every figure of the report of one session folder.
nlohmann::json session_report(const std::filesystem::path& session_dir);

/// Writes report.json, report.md and (when `figures`) the PNGs into `out_dir` (default: the
/// session folder). Returns a note per figure problem (e.g. no python3), empty when all is well.
std::vector<std::string> write_session_report(const std::filesystem::path& session_dir,
                                              const std::filesystem::path& out_dir, bool figures);

/// Several sessions: one comparison table (report.md / report.json) and overlaid error plots in
/// `out_dir`, plus each session's own report in its folder.
std::vector<std::string> write_comparison_report(
    const std::vector<std::filesystem::path>& session_dirs, const std::filesystem::path& out_dir,
    bool figures);

}  // namespace axisbench::bench
