// Every command that README.md and docs/*.md show a user typing, run or listed as not run with
// the reason, and each run one checked for what the page says of it: its exit status, the files
// it writes, the key words of what it prints. docs/rig-setup.md has its own convention and test
// (test_rig_setup.cpp: its console blocks run in page order).
//
// A command is a line of a code block (fenced, or indented by four spaces) whose first word,
// after an optional `$ `, is a program: `axisbench`, `plant-emulator`, a path under build/,
// scripts/ or tools/, or a shell tool (sudo, cyclictest, python3, ip, cmake, ctest). A trailing
// `\` continues it; a `# comment` is not part of it. Each one found must have exactly one entry
// in kCommands, and each entry must be found on its page: a new command on a page that is
// neither run nor listed as skipped fails CommandsTest.EveryShownCommandIsRunOrListed.
//
// Run: in a fresh scratch folder (the working folder and $HOME) per group, the group's
// commands in the table's order, `axisbench` through run_cli in this process. `run`,
// `calibrate`, `tune` and `identify` on the built-in emulator get `--virtual-clock` (the
// session is the same; the page's claims are about it, not about its pacing). Where the page
// shows a placeholder (`logs/<session>`, `[--json]`), a folder outside the scratch one (`--out
// /tmp/s`) or a long duration, the entry runs the concrete form and `why` says what it changed
// and why the page's claim does not depend on it.

#include <sys/wait.h>

#include <algorithm>
#include <array>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "../bench/session_test_support.hpp"
#include "doc_commands.hpp"

namespace axisbench::bench {
namespace {

namespace fs = std::filesystem;
using testing::shell_words;

struct Documented {
  const char* page;
  const char* shown;  ///< the command as the page shows it, compared word by word
  const char* group;  ///< the CTest case that runs it; "" = not run
  const char* run;    ///< what is run ("" = `shown`); `!` + a shell command: run by /bin/sh
  const char* why;    ///< not run: why; run otherwise than shown: what changed, and why it may
  int exit_status = 0;
  std::vector<std::string> files = {};  ///< written, relative to the scratch folder (`*` = any)
  std::vector<std::string> words = {};  ///< printed, on stdout or stderr
};

constexpr const char* kRoot = "root: apt-get installs Debian packages";
constexpr const char* kRig = "a rig on can0 (hardware); docs.RigSetup runs the emulator form";
constexpr const char* kBrowser =
    "a browser on the live view (serves until stopped); test_live and the browser tests run it";
constexpr const char* kRealTime =
    "real-time timing measurements: SCHED_FIFO (root), minutes, figures of the machine; "
    "scripts/performance.sh and scripts/loop-timing.sh make them";

// In the order each group runs them (a command that reads a session comes after it).
const std::vector<Documented>& commands() {
  static const std::vector<Documented> kCommands = {
      // README.md: the two commands.
      {"README.md", "scripts/demo.sh", "", "",
       "root (apt-get), a build and a 20 s real-time session: Commands.ReadmeRun runs its `run`"},
      {"README.md", "scripts/test.sh", "", "",
       "root, the whole CTest suite and the qemu VM stage (about 15 min)"},
      // README.md: using it.
      {"README.md",
       "build/bench/axisbench run",
       "readme_run",
       "",
       "",
       0,
       {"logs/*/session.csv", "logs/*/can.log", "logs/*/session.log", "logs/*/session.json"},
       {"outcome completed (end state disarmed)"}},
      {"README.md",
       "build/bench/axisbench run --fault imu-silence@8",
       "readme_run",
       "",
       "",
       3,
       {},
       {"ABORT in closed_loop: IMU (node 20) silent", "(all ESCs zeroed)"}},
      {"README.md", "build/bench/axisbench run --can can0", "", "", kRig},
      {"README.md",
       "build/bench/axisbench run --can loopback --rt",
       "readme_run",
       "run --can loopback --rt --duration 1",
       "--duration 1 (default 20, in real time): the dry run is the same from its first step",
       0,
       {},
       {"no rig behind the bus", "outcome completed"}},
      {"README.md",
       "build/bench/axisbench run --can can0 --arm --rt --label step01 --profile step:amp=0.1,at=5",
       "", "", kRig},
      {"README.md",
       "build/bench/axisbench run --can can0 --arm --rt --set session.wake_ahead_s=0.00015", "", "",
       kRig},
      {"README.md",
       "build/bench/axisbench calibrate --can can0",
       "readme_rig",
       "calibrate",
       "against the built-in emulator (no rig here), as docs.RigSetup runs it",
       0,
       {"logs/calibration.json"},
       {"calibrated: gyro bias"}},
      {"README.md",
       "build/bench/axisbench nodes --can can0 [--rebind]",
       "readme_rig",
       "nodes",
       "against the built-in emulator (no rig here); --rebind: docs.RigSetup",
       0,
       {},
       {"2 node(s) heard", "IMU", "ESC 0, 1"}},
      {"README.md",
       "build/bench/axisbench tune --plan plan.toml [--fault inertia:1.6]",
       "readme_tune",
       "tune --plan plan.toml --fault inertia:1.6 --out tuned",
       "plan.toml written first (Commands.ReadmeTuneAndIdentify: one candidate, a slow feedback "
       "that meets the minimum margins)",
       0,
       {"tuned/tune.json", "tuned/best.toml"},
       {"Best: **slower**"}},
      {"README.md",
       "build/bench/axisbench identify [--excitation prbs:amp=0.3,band=5]",
       "readme_tune",
       "identify --excitation prbs:amp=0.3,band=5 --out id",
       "--out id",
       0,
       {"id/identified.toml", "id/tune-plan.toml", "id/identify.json"},
       {}},
      {"README.md",
       "build/bench/plant-emulator --can vcan0 [--fault esc-silence:1@10] [--truth t.csv]", "", "",
       "vcan0: a kernel with CAN; the VM stage (scripts/vcan-session-tests.sh) runs it"},
      {"README.md", "build/bench/axisbench run --live", "", "", kBrowser},
      {"README.md",
       "build/bench/axisbench simulate --profile square:low=0,high=0.1,period=4 --duration 20",
       "readme_square",
       "",
       "",
       0,
       {"logs/*/session.csv", "logs/*/report.md"},
       {"outcome completed (end state disarmed)"}},
      {"README.md",
       "build/bench/axisbench simulate --profile hold:value=0 --duration 10 --fault "
       "torque-step:0.2@6",
       "readme_sim",
       "simulate --profile hold:value=0 --duration 10 --fault torque-step:0.2@6 --out hold",
       "--out hold: a folder the report below names",
       0,
       {"hold/session.csv"},
       {"outcome completed"}},
      {"README.md",
       "build/bench/axisbench simulate --controller pid --seed 3 --set rig.cog_offset_m=0.004 "
       "--out /tmp/s",
       "readme_sim",
       "simulate --controller pid --seed 3 --set rig.cog_offset_m=0.004 --out s",
       "--out s in the scratch folder",
       0,
       {"s/session.csv", "s/can.log", "s/session.json"},
       {"square:low=0,high=0.05,period=4", "outcome completed (end state disarmed)"}},
      {"README.md",
       "build/bench/axisbench decode logs/<session>/can.log [--json]",
       "readme_sim",
       "decode s/can.log --json",
       "the session above (s)",
       0,
       {},
       {"\"type\":\"uavcan.equipment.esc.RawCommand\""}},
      {"README.md",
       "build/bench/axisbench report logs/<a> logs/<b> --out /tmp/cmp",
       "readme_sim",
       "report s hold --out cmp",
       "the two sessions above; --out in the scratch folder",
       0,
       {"cmp/report.md", "cmp/report.json"},
       {"report: cmp/report.md"}},
      {"README.md",
       "build/bench/axisbench config --keys",
       "readme_rig",
       "",
       "",
       0,
       {},
       {"safety.tracking_error_limit_rad", "control.step_s"}},
      {"README.md",
       "build/bench/axisbench config --set control.step_s=0.01",
       "readme_rig",
       "",
       "",
       0,
       {},
       {"step_s = 0.01"}},
      {"README.md",
       "scripts/plot_session.py logs/<session>",
       "readme_sim",
       "!/usr/bin/python3 {src}/scripts/plot_session.py s",
       "the session above (s); needs Debian's python3-matplotlib (scripts/setup.sh installs "
       "it): not run without it",
       0,
       {"s/tracking.png"}},
      // README.md: builds.
      {"README.md", "scripts/setup.sh release", "", "", kRoot},
      {"README.md", "scripts/setup.sh debug", "", "", kRoot},
      {"README.md", "scripts/setup.sh asan", "", "", kRoot},
      {"README.md", "scripts/test.sh asan", "", "", "root, an ASan build (about 25 min)"},
      {"README.md", "build/benchmarks/bench_core", "", "",
       "a benchmark: timings of the machine, not behaviour"},
      {"README.md", "scripts/format.sh [--fix]", "", "",
       "clang-format over every source (about 45 s here): scripts/test.sh checks it"},
      {"README.md", "scripts/clang-tidy.sh [--changed BASE]", "", "",
       "clang-tidy over the build's sources (minutes): a stage of .ci/run"},
      {"README.md", "scripts/cross-arm64.sh", "", "",
       "root (multiarch packages), an arm64 build and its tests under qemu (6-18 min)"},
      // docs/design.md.
      {"docs/design.md",
       "axisbench design [--config FILE] [--set key=value]... [--all] [--json] [--out DIR] "
       "[--no-figures]",
       "design",
       "design --all --no-figures --out d",
       "the synopsis with --all and --out; --no-figures: python3-matplotlib is not everywhere",
       4,
       {"d/design.json", "d/frequency-adrc-emc.csv", "d/frequency-pid.csv",
        "d/frequency-ladrc.csv"},
       {"design: adrc-emc is below the minimum margins: gain margin 1.54 (3.8 dB)",
        "ladrc.actuator_speedup=4 finds gains that meet them"}},
      {"docs/design.md",
       "axisbench design --set control.internal_model=exact --set "
       "control.predictor_gamma=[0.4,0.5,0.6,0.7]",
       "design",
       "",
       "",
       4,
       {},
       {"1.64", "19.4"}},
      {"docs/design.md",
       "axisbench simulate --profile hold:value=0 --duration 14 --fault torque-step:0.2@8 --set "
       "control.internal_model=exact --set control.predictor_gamma=[0.4,0.5,0.6,0.7]",
       "", "", "run by docs.Figures.DesignTorqueStepRowIsWhatTheCommandGives"},
      {"docs/design.md",
       "axisbench tune --search [--controller adrc-emc|pid|ladrc] [--budget 200] [--jobs CORES]",
       "design",
       "tune --search --controller pid --budget 8 --no-robustness --out search --set "
       "pid.angle_p=3.393 --set pid.rate_p=0.8001 --set pid.rate_i=8.743 --set pid.rate_d=0.07035",
       "a budget of 8 (200: minutes) from docs/results.md's tuned cascade (the configured gains "
       "are the first candidate, feasible): search.json and the plan are written whatever the "
       "budget",
       0,
       {"search/search.json", "search/tune-plan.toml"},
       {}},
      {"docs/design.md",
       "axisbench design --no-figures --set design.command_delay_s=0.006 --set "
       "control.internal_model=exact --set control.predictor_design=kalman --set "
       "control.feedback_gamma=[0.122842,0.187548,0.280453] --set "
       "control.kalman_step_bandwidth=74.0795 --set control.kalman_ramp_bandwidth=73.1191 --set "
       "control.rejection_lead=0.080506 --set control.command_filter_hz=12.0349",
       "design",
       "",
       "",
       4,
       {},
       {"1.681", "25.3 deg", "16.67 mrad"}},
      {"docs/design.md",
       "axisbench tune --search --front --controller adrc-emc --budget 300 --seed 1 "
       "--noise-scale 0.002 --set control.internal_model=exact --set "
       "control.predictor_design=kalman --set safety.tracking_error_limit_rad=0.3 --set "
       "safety.tilt_limit_rad=0.55",
       "", "",
       "a search of 300 candidates (minutes); the design group runs tune --search --front at a "
       "small budget, CliInput.TuneSearchOptionsAndTheIdentifiedRig checks --noise-scale"},
      {"docs/design.md", "scripts/noise-budget.sh [BUILD_DIR]", "", "",
       "a campaign: some 300 simulated quiet holds (about 3 min on 2 cores), and it rewrites the "
       "page's generated noise budget"},
      {"docs/design.md",
       "axisbench tune --search --front --controller pid --budget 300",
       "design",
       "tune --search --front --controller pid --budget 8 --no-robustness --out front --set "
       "pid.angle_p=3.393 --set pid.rate_p=0.8001 --set pid.rate_i=8.743 --set pid.rate_d=0.07035",
       "a budget of 8 (300: minutes) from docs/results.md's tuned cascade, as above: the front's "
       "files are written whatever the budget (front.png only with python3-matplotlib)",
       0,
       {"front/front.json", "front/front-plan.toml"},
       {"search: the front, 1 of 1 feasible gain sets", "front-plan.toml (1 candidates)"}},
      // docs/live.md.
      {"docs/live.md", "build/bench/axisbench run --live", "", "", kBrowser},
      {"docs/live.md", "build/bench/axisbench run --can can0 --arm --rt --live 0.0.0.0:8765", "",
       "", kRig},
      {"docs/live.md", "build/bench/axisbench simulate --live 9000", "", "", kBrowser},
      {"docs/live.md", "build/bench/axisbench report sessions/2026-12-15_* --serve", "", "",
       kBrowser},
      {"docs/live.md",
       "build/bench/axisbench report sessions/run-a sessions/run-b --serve 0.0.0.0:9000", "", "",
       kBrowser},
      // docs/performance.md.
      {"docs/performance.md",
       "cyclictest -m -p 80 --policy=fifo -a 0 --mainaffinity=1 -t 1 -v -i 1000 -l 20000", "", "",
       kRealTime},
      {"docs/performance.md",
       "axisbench run --rt --cpu 0 [--can loopback] --profile hold:value=0 --duration 20 --set "
       "control.step_s=0.001 --set imu.rate_hz=500 --set safety.still_rate_limit_rad_s=0.08",
       "", "", kRealTime},
      {"docs/performance.md",
       "axisbench run --rt --cpu 0 [--can loopback] --profile hold:value=0 --duration 20 --set "
       "control.step_s=0.001 --set imu.rate_hz=500 --set safety.still_rate_limit_rad_s=0.08 "
       "--set session.wake_ahead_s=0.00015",
       "", "", kRealTime},
      {"docs/performance.md",
       "axisbench run --rt --cpu 0 [--can loopback] --profile hold:value=0 --duration 60 --set "
       "control.step_s=0.02",
       "", "", kRealTime},
      {"docs/performance.md",
       "axisbench run --rt --cpu 0 [--can loopback] --profile hold:value=0 --duration 60 --set "
       "control.step_s=0.02 --set session.wake_ahead_s=0.00015",
       "", "", kRealTime},
  };
  return kCommands;
}

// The pages of the test: README.md and docs/*.md but docs/rig-setup.md (docs.RigSetup).
std::vector<std::string> pages() {
  std::vector<std::string> names{"README.md"};
  std::set<std::string> docs;
  for (const auto& e : fs::directory_iterator(fs::path(AXISBENCH_SOURCE_DIR) / "docs"))
    if (e.path().extension() == ".md" && e.path().filename() != "rig-setup.md")
      docs.insert("docs/" + e.path().filename().string());
  names.insert(names.end(), docs.begin(), docs.end());
  return names;
}

std::string read_page(const std::string& relative) {
  std::ifstream in(fs::path(AXISBENCH_SOURCE_DIR) / relative);
  std::ostringstream text;
  text << in.rdbuf();
  return text.str();
}

std::string joined_words(const std::string& command) {
  std::string key;
  for (const auto& w : shell_words(command)) key += (key.empty() ? "" : " ") + w;
  return key;
}

bool is_program(const std::string& word) {
  static const std::array<const char*, 8> kTools{
      "axisbench", "plant-emulator", "sudo", "cyclictest", "python3", "ip", "cmake", "ctest"};
  for (const char* prefix : {"build/", "scripts/", "tools/"})
    if (word.rfind(prefix, 0) == 0) return true;
  for (const char* tool : kTools)
    if (word == tool) return true;
  return false;
}

struct Found {
  int line;
  std::string key;  ///< the command's words joined by one space
};

// The commands of a page's code blocks (see the top of this file).
std::vector<Found> page_commands(const std::string& page) {
  std::vector<Found> found;
  std::istringstream in(page);
  std::vector<std::string> lines;
  for (std::string l; std::getline(in, l);) lines.push_back(l);
  bool fenced = false;
  for (std::size_t i = 0; i < lines.size(); ++i) {
    std::string t = testing::trim(lines[i]);
    if (t.rfind("```", 0) == 0) {
      fenced = !fenced;
      continue;
    }
    if (!fenced && lines[i].rfind("    ", 0) != 0) continue;
    if (t.rfind("$ ", 0) == 0) t = t.substr(2);
    const std::size_t first = i;
    while (!t.empty() && t.back() == '\\' && i + 1 < lines.size()) {
      t.pop_back();
      t += ' ' + testing::trim(lines[++i]);
    }
    const auto words = shell_words(t);
    if (!words.empty() && is_program(words[0]))
      found.push_back({static_cast<int>(first + 1), joined_words(t)});
  }
  return found;
}

// What breaks the rule of the top of this file for `texts` (page name -> text) and `listed`:
// a command shown with no entry (or two), an entry whose command no page shows.
std::vector<std::string> listing_problems(
    const std::vector<std::pair<std::string, std::string>>& texts,
    const std::vector<Documented>& listed) {
  std::vector<std::string> problems;
  std::set<std::string> seen;
  for (const auto& page_text : texts) {
    // Not a structured binding: clang before 16 cannot capture one in the lambda below.
    const std::string& page = page_text.first;
    for (const auto& f : page_commands(page_text.second)) {
      const auto entries = std::count_if(listed.begin(), listed.end(), [&](const Documented& c) {
        return page == c.page && f.key == joined_words(c.shown);
      });
      if (entries != 1)
        problems.push_back(
            fmt::format("{}:{}: `{}` has {} entries in kCommands (run it, or list "
                        "it with the reason it is not run)",
                        page, f.line, f.key, entries));
      seen.insert(page + ": " + f.key);
    }
  }
  for (const auto& c : listed) {
    if (seen.count(std::string(c.page) + ": " + joined_words(c.shown)) == 0)
      problems.push_back(
          fmt::format("kCommands lists `{}` on {}, which no longer shows it", c.shown, c.page));
    if (std::string(c.group).empty() && std::string(c.why).empty())
      problems.push_back(fmt::format("`{}` is neither run nor says why not", c.shown));
  }
  return problems;
}

TEST(Commands, EveryShownCommandIsRunOrListed) {
  std::vector<std::pair<std::string, std::string>> texts;
  for (const auto& page : pages()) texts.emplace_back(page, read_page(page));
  const auto problems = listing_problems(texts, commands());
  std::string all;
  for (const auto& p : problems) all += p + '\n';
  EXPECT_TRUE(problems.empty()) << all;
}

TEST(Commands, ACommandNeitherRunNorListedIsNamedAndSoIsAStaleEntry) {
  const std::string page =
      "Text.\n\n    build/bench/axisbench simulate --duration 5   # shown\n"
      "    design: printed output, not a command\n\n"
      "```sh\nscripts/new.sh \\\n  --flag\n```\n";
  const std::vector<Documented> listed = {
      {"page.md", "build/bench/axisbench simulate --duration 5", "", "", "a reason"},
      {"page.md", "build/bench/axisbench gone", "g", "", ""}};
  const auto problems = listing_problems({{"page.md", page}}, listed);
  ASSERT_EQ(problems.size(), 2u);
  EXPECT_EQ(problems[0],
            "page.md:7: `scripts/new.sh --flag` has 0 entries in kCommands (run it, or list it "
            "with the reason it is not run)");
  EXPECT_EQ(problems[1],
            "kCommands lists `build/bench/axisbench gone` on page.md, which no longer shows it");
}

// Whether `pattern` (a path relative to `dir`, one `*` for any one folder) exists.
bool exists(const fs::path& dir, const std::string& pattern) {
  const auto star = pattern.find('*');
  if (star == std::string::npos) return fs::exists(dir / pattern);
  const fs::path parent = dir / pattern.substr(0, star);
  const std::string rest = pattern.substr(star + 2);
  if (!fs::is_directory(parent)) return false;
  for (const auto& e : fs::directory_iterator(parent))
    if (e.is_directory() && fs::exists(e.path() / rest)) return true;
  return false;
}

bool have_matplotlib() {
  return std::system("/usr/bin/python3 -c 'import matplotlib' >/dev/null 2>&1") == 0;
}

// A shell command (`!...` of an entry) in `dir`; its exit status and what it printed.
testing::Printed run_shell(std::string command, const fs::path& dir) {
  for (auto at = command.find("{src}"); at != std::string::npos; at = command.find("{src}"))
    command.replace(at, 5, AXISBENCH_SOURCE_DIR);
  const fs::path out = dir / ".shell-output";
  const int status = std::system(
      fmt::format("cd '{}' && {} >'{}' 2>&1", dir.string(), command, out.string()).c_str());
  testing::Printed p;
  p.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  std::ifstream in(out);
  for (std::string l; std::getline(in, l);) p.out.push_back(testing::squeeze(l));
  return p;
}

std::vector<std::string> args_of(const Documented& c) {
  std::vector<std::string> args = shell_words(std::string(c.run).empty() ? c.shown : c.run);
  if (!args.empty() && (args[0] == "axisbench" || args[0] == "build/bench/axisbench"))
    args.erase(args.begin());
  const bool on_can = std::find(args.begin(), args.end(), "--can") != args.end();
  static const std::set<std::string> kSessions{"run", "calibrate", "tune", "identify"};
  if (!args.empty() && kSessions.count(args[0]) > 0 && !on_can)
    args.insert(args.begin() + 1, "--virtual-clock");
  return args;
}

// One entry, run in `dir`: what differs from what the page says of it.
std::vector<std::string> check(const Documented& c, const fs::path& dir) {
  const std::string shown = std::string(c.run).empty() ? c.shown : c.run;
  if (shown[0] == '!' && !have_matplotlib()) {
    std::cout << "not run (no python3-matplotlib): " << c.shown << '\n';
    return {};
  }
  const testing::Printed p =
      shown[0] == '!' ? run_shell(shown.substr(1), dir) : testing::run_captured(args_of(c), dir);
  std::string printed;
  for (const auto& l : p.out) printed += "  | " + l + '\n';
  for (const auto& l : p.err) printed += "  ! " + l + '\n';
  std::vector<std::string> failures;
  const std::string where = fmt::format("{}: `{}` (run as `{}`)", c.page, c.shown, shown);
  if (p.code != c.exit_status)
    failures.push_back(fmt::format("{} exited {}, not {}", where, p.code, c.exit_status));
  for (const auto& f : c.files)
    if (!exists(dir, f)) failures.push_back(fmt::format("{} did not write {}", where, f));
  for (const auto& w : c.words) {
    const std::string want = testing::squeeze(w);
    const auto has = [&](const std::vector<std::string>& lines) {
      return std::any_of(lines.begin(), lines.end(),
                         [&](const std::string& l) { return l.find(want) != std::string::npos; });
    };
    if (!has(p.out) && !has(p.err))
      failures.push_back(fmt::format("{} did not print '{}'", where, w));
  }
  if (!failures.empty()) failures.back() += "; it printed:\n" + printed;
  return failures;
}

void run_group(const std::string& group,
               const std::vector<std::pair<std::string, std::string>>& files_first = {}) {
  const fs::path dir = testing::fresh_dir("docs_" + group);
  fs::create_directories(dir);
  for (const auto& [name, text] : files_first) std::ofstream(dir / name) << text;
  const testing::InFolder scope(dir);
  int run = 0;
  for (const auto& c : commands()) {
    if (group != c.group) continue;
    ++run;
    for (const auto& f : check(c, dir)) ADD_FAILURE() << f;
  }
  EXPECT_GT(run, 0) << "no command in group " << group;
}

TEST(Commands, ReadmeRun) { run_group("readme_run"); }
TEST(Commands, ReadmeRigCommandsOnTheEmulator) { run_group("readme_rig"); }
TEST(Commands, ReadmeSimulateSquareWave) { run_group("readme_square"); }
TEST(Commands, ReadmeSimulateAndItsFiles) { run_group("readme_sim"); }
TEST(Commands, ReadmeTuneAndIdentify) {
  run_group("readme_tune", {{"plan.toml",
                             "[manoeuvre]\nprofile = \"square:low=0,high=0.1,period=4\"\n"
                             "duration_s = 8.0\nhold_s = 2.0\n[limits]\nmax_error_rad = 0.05\n"
                             "[[candidate]]\nname = \"slower\"\n"
                             "feedback_gamma = [0.15, 0.15, 0.15]\n"
                             "predictor_gamma = [0.3, 0.4, 0.5, 0.6]\n"}});
}
TEST(Commands, Design) { run_group("design"); }

}  // namespace
}  // namespace axisbench::bench
