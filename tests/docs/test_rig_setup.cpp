// docs/rig-setup.md, run: every ```console block's commands in page order against the
// built-in emulator on its virtual clock, in one scratch folder and $HOME, each checked for its
// exit status and the output lines the page shows (the convention: doc_commands.hpp and the
// page's "How this page is tested"). Then the checker itself on small pages that break it.

#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include <gtest/gtest.h>

#include "../bench/session_test_support.hpp"
#include "doc_commands.hpp"

namespace axisbench::bench {
namespace {

namespace fs = std::filesystem;
using testing::run_doc;

std::string read_page(const char* relative) {
  std::ifstream in(fs::path(AXISBENCH_SOURCE_DIR) / relative);
  std::ostringstream text;
  text << in.rdbuf();
  return text.str();
}

std::string joined(const std::vector<std::string>& failures) {
  std::string all;
  for (const auto& f : failures) all += f + '\n';
  return all;
}

TEST(RigSetup, EveryCommandRunsAndPrintsWhatThePageShows) {
  const std::string page = read_page("docs/rig-setup.md");
  ASSERT_FALSE(page.empty());
  int commands = 0;
  const auto failures =
      run_doc("docs/rig-setup.md", page, testing::fresh_dir("docs_rig_setup"), &commands);
  EXPECT_TRUE(failures.empty()) << joined(failures);
  // The page's steps: nodes, --assign, param, calibrate, a dry run, an armed run.
  EXPECT_GE(commands, 12);
}

// The checker, on pages that break it: each must fail, naming the line.
std::vector<std::string> check(const std::string& name, const std::string& page) {
  return run_doc("page.md", page, testing::fresh_dir("docs_check_" + name));
}

TEST(DocCommands, AnOptionTheProgramDoesNotHaveFails) {
  const auto f = check("option", "```console\n$ axisbench nodes --no-such-option\n```\n");
  ASSERT_EQ(f.size(), 1u) << joined(f);
  EXPECT_NE(f[0].find("page.md:2: `axisbench nodes --no-such-option` exited 2, the "
                      "page shows 0"),
            std::string::npos)
      << f[0];
}

TEST(DocCommands, AShownLineNotPrintedFailsAndEllipsisMatchesWhatVaries) {
  const std::string ok =
      "```console\n$ axisbench nodes\n2 node(s) heard in … s\n"
      "node ID from name …\n  20   allocated   now  …  IMU\n```\n";
  EXPECT_TRUE(check("shown_ok", ok).empty()) << joined(check("shown_ok", ok));
  const auto f = check("shown_bad", "```console\n$ axisbench nodes\n3 node(s) heard in … s\n```\n");
  ASSERT_EQ(f.size(), 1u) << joined(f);
  EXPECT_NE(f[0].find("did not print, in this order:\n  > 3 node(s) heard in … s"),
            std::string::npos)
      << f[0];
  // Out of order: the table's header before the count line.
  EXPECT_EQ(check("order",
                  "```console\n$ axisbench nodes\nnode ID from …\n"
                  "2 node(s) heard in … s\n```\n")
                .size(),
            1u);
}

TEST(DocCommands, ExitStatusIsCheckedByEchoDollarQuestion) {
  const std::string refused =
      "```console\n$ axisbench param --node 30 get NOPE\n"
      "param: node 30 has no parameter 'NOPE' …\n$ echo $?\n2\n```\n";
  EXPECT_TRUE(check("exit_ok", refused).empty()) << joined(check("exit_ok", refused));
  const auto f =
      check("exit_bad", "```console\n$ axisbench param --node 30 get NOPE\n$ echo $?\n0\n```\n");
  ASSERT_EQ(f.size(), 1u) << joined(f);
  EXPECT_NE(f[0].find("exited 2, the page shows 0"), std::string::npos) << f[0];
}

TEST(DocCommands, CommandsOutsideTheConventionAreNamed) {
  const auto f = check("convention",
                       "```\nplain\n```\n"
                       "```sh\naxisbench nodes\n```\n"
                       "```console\n$ sudo ip link set can0 up\n```\n"
                       "    axisbench nodes --can can0\n");
  ASSERT_EQ(f.size(), 4u) << joined(f);
  EXPECT_NE(f[0].find("page.md:1: a code block without a language"), std::string::npos) << f[0];
  EXPECT_NE(f[1].find("page.md:5: an axisbench command in a ```sh block is never run"),
            std::string::npos)
      << f[1];
  EXPECT_NE(f[2].find("page.md:8: a console block runs axisbench commands only"), std::string::npos)
      << f[2];
  EXPECT_NE(f[3].find("page.md:10: an axisbench command outside a ```console block"),
            std::string::npos)
      << f[3];
}

TEST(DocCommands, TheEmulatorFormOfACommand) {
  using testing::emulator_args;
  EXPECT_EQ(emulator_args("axisbench run --can can0 --arm --rt --duration 20 \\\n"
                          "  --set 'safety.tilt_limit_rad=0.15'  # lowered"),
            (std::vector<std::string>{"run", "--virtual-clock", "--arm", "--duration", "20",
                                      "--set", "safety.tilt_limit_rad=0.15", "--set",
                                      "emulator.state_file=emulator-state.txt"}));
  EXPECT_EQ(emulator_args("axisbench param --can=can0 --node 30 set NAME \"a b\""),
            (std::vector<std::string>{"param", "--node", "30", "set", "NAME", "a b", "--set",
                                      "emulator.state_file=emulator-state.txt"}));
}

TEST(DocCommands, AFileBlockIsWrittenBeforeTheCommandsAfterIt) {
  const std::string page =
      "```toml rig.toml\n[can]\nimu_node_id = 21\n```\n"
      "```console\n$ axisbench nodes --config rig.toml\n"
      " 21  allocated now  …  IMU\n```\n";
  // The IMU role at 21, bound to the IMU board's unique ID (the default binding): granted 21.
  const auto f = check("file", page);
  EXPECT_TRUE(f.empty()) << joined(f);
}

}  // namespace
}  // namespace axisbench::bench
