// The day-one path of docs/rig-setup.md on the built-in emulator whose boards stay powered
// between the commands (emulator.state_file), never power-cycled: the command line in this
// process, in one fresh folder that holds the allocation table, the state file, the rig's config
// and the calibration. Factory boards are allocated 124 and 125; bound by unique ID they are
// followed there (runs, calibration, param, --assign) until a restart brings each to its role's
// ID. Then boards numbered by another allocator (a hand-written state file): `nodes --rebind`.
// Then a bound ID held by another board: refused, naming both boards.

#include <chrono>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "../bench/cli_test_support.hpp"
#include "../bench/session_test_support.hpp"
#include "../docs/doc_commands.hpp"
#include "axisbench/cli/cli.hpp"

namespace axisbench::bench {
namespace {

namespace fs = std::filesystem;
using testing::cli;
using testing::CliResult;

constexpr const char* kImuBoard = "415842454d5501000000000000000000";
constexpr const char* kEscBoard = "415842454d5502000000000000000000";

// One rig's folder: everything a command keeps (the table, the boards' state, the calibration)
// is in it, and every command reads the same keys.
struct RigFolder {
  fs::path dir;
  std::vector<std::string> keys;

  explicit RigFolder(const std::string& name) : dir(testing::fresh_dir("day_one_" + name)) {
    fs::create_directories(dir);
    keys = {fmt::format("emulator.state_file=\"{}\"", (dir / "emulator-state.txt").string()),
            fmt::format("can.allocation_table=\"{}\"", (dir / "allocation.toml").string()),
            fmt::format("session.calibration_file=\"{}\"", (dir / "calibration.json").string())};
  }
  fs::path state() const { return dir / "emulator-state.txt"; }
  fs::path config() const { return dir / "rig.toml"; }

  // rig.toml as docs/rig-setup.md writes it once `nodes` has shown the boards: each role bound
  // to its board's unique ID, both ESC roles on the one AP_Periph ESC board.
  void write_bound_config() const {
    std::ofstream(config()) << fmt::format(
        "[can]\nimu_node_id = 20\nimu_unique_id = \"{0}\"\nesc_node_ids = [30, 30]\n"
        "esc_unique_ids = [\"{1}\", \"{1}\"]\n",
        kImuBoard, kEscBoard);
  }

  // ARGS --config rig.toml (once written) --set KEYS... EXTRA...
  std::vector<std::string> with(std::vector<std::string> args,
                                const std::vector<std::string>& extra = {}) const {
    if (fs::exists(config())) {
      args.push_back("--config");
      args.push_back(config().string());
    }
    args.push_back("--set");
    args.insert(args.end(), keys.begin(), keys.end());
    args.insert(args.end(), extra.begin(), extra.end());
    return args;
  }
  CliResult run(std::vector<std::string> args, const std::vector<std::string>& extra = {}) const {
    return cli(with(std::move(args), extra));
  }

  // Boards powered since a minute ago with the node IDs given (0: not powered), as another
  // allocator or a board's CAN_NODE left them: power records only, the rest as commissioned.
  void power_boards(int imu_id, int esc_id) const {
    const auto boot_ms = std::chrono::duration_cast<std::chrono::milliseconds>(
                             std::chrono::system_clock::now().time_since_epoch())
                             .count() -
                         60'000;
    std::ofstream out(state());
    out << "# axisbench plant emulator: saved parameters of the emulated nodes\n";
    if (imu_id != 0) {
      out << fmt::format(
          "{0} power.boot_unix_ms {1}\n{0} power.imu_thread 1\n{0} power.node_id {2}\n", kImuBoard,
          boot_ms, imu_id);
    }
    if (esc_id != 0)
      out << fmt::format("{0} power.boot_unix_ms {1}\n{0} power.node_id {2}\n", kEscBoard, boot_ms,
                         esc_id);
  }

  // The node ID a board's power record holds (-1: no record).
  int powered_at(const char* board) const {
    std::ifstream in(state());
    for (std::string line; std::getline(in, line);) {
      std::istringstream words(line);
      std::string uid, name;
      long value = 0;
      if (words >> uid >> name >> value && uid == board && name == "power.node_id")
        return static_cast<int>(value);
    }
    return -1;
  }
};

const nlohmann::json* node_of(const nlohmann::json& doc, int id) {
  for (const auto& n : doc["nodes"])
    if (n["node_id"] == id) return &n;
  return nullptr;
}

const nlohmann::json* role_of(const nlohmann::json& session, const std::string& role) {
  for (const auto& r : session["dronecan"]["roles"])
    if (r["role"] == role) return &r;
  return nullptr;
}

bool has_note(const nlohmann::json& notes, const std::string& words) {
  for (const auto& n : notes)
    if (n.get<std::string>().find(words) != std::string::npos) return true;
  return false;
}

// `nodes --json` parsed; fails the test on a bad exit.
nlohmann::json nodes_json(const RigFolder& rig) {
  const auto r = rig.run({"nodes", "--json", "--listen", "4"});
  EXPECT_EQ(r.code, kExitOk) << r.err;
  return r.code == kExitOk ? nlohmann::json::parse(r.out) : nlohmann::json::object();
}

// A session's exit status and its session.json.
struct Session {
  CliResult cli;
  nlohmann::json json;
};
Session session(const RigFolder& rig, const std::string& command, const std::string& out,
                bool arm) {
  std::vector<std::string> args{command, "--virtual-clock", "--out", (rig.dir / out).string()};
  if (command == "run") {
    args.insert(args.end(), {"--duration", "8"});
    if (arm) args.push_back("--arm");
  }
  Session s;
  s.cli = rig.run(args);
  if (fs::exists(rig.dir / out / "session.json"))
    s.json = testing::read_json(rig.dir / out / "session.json");
  return s;
}

void expect_roles_at(const nlohmann::json& session, int imu, int esc) {
  for (const auto& [role, id] :
       {std::pair<std::string, int>{"IMU", imu}, {"ESC 0", esc}, {"ESC 1", esc}}) {
    const auto* r = role_of(session, role);
    ASSERT_NE(r, nullptr) << session["dronecan"].dump(2);
    EXPECT_EQ((*r)["node_id"], id) << role << ": " << session["dronecan"]["roles"].dump(2);
    EXPECT_EQ((*r)["identity_confirmed"], true) << role;
    EXPECT_EQ((*r)["problem"], "none") << role;
  }
}

TEST(DayOne, FactoryBoardsAreAllocatedFollowedByUniqueIdAndRestartedToTheirRolesIds) {
  const RigFolder rig("factory");
  // (a) The roles not bound yet, the boards as the factory left them: two free IDs from 125 down.
  {
    const auto unbound = rig.run({"nodes", "--json", "--listen", "4"},
                                 {"can.imu_unique_id=\"\"", "can.esc_unique_ids=[]"});
    ASSERT_EQ(unbound.code, kExitOk) << unbound.err;
    const auto doc = nlohmann::json::parse(unbound.out);
    ASSERT_EQ(doc["nodes"].size(), 2u) << doc.dump(2);
    const auto* imu = node_of(doc, 124);
    const auto* esc = node_of(doc, 125);
    ASSERT_NE(imu, nullptr) << doc.dump(2);
    ASSERT_NE(esc, nullptr) << doc.dump(2);
    EXPECT_EQ((*imu)["unique_id"], kImuBoard);
    EXPECT_EQ((*imu)["origin"], "allocated now");
    EXPECT_EQ((*imu)["role"], "not in the config");
    EXPECT_EQ((*esc)["unique_id"], kEscBoard);
    EXPECT_EQ((*esc)["origin"], "allocated now");
    EXPECT_EQ((*esc)["role"], "not in the config");
    EXPECT_EQ(rig.powered_at(kImuBoard), 124);
    EXPECT_EQ(rig.powered_at(kEscBoard), 125);
  }
  // (b) Bound: the boards stay where they are, in their roles, each with a note.
  rig.write_bound_config();
  {
    const auto doc = nodes_json(rig);
    const auto* imu = node_of(doc, 124);
    const auto* esc = node_of(doc, 125);
    ASSERT_NE(imu, nullptr) << doc.dump(2);
    ASSERT_NE(esc, nullptr) << doc.dump(2);
    EXPECT_EQ(doc["nodes"].size(), 2u) << doc.dump(2);
    EXPECT_EQ((*imu)["origin"], "allocated earlier");
    EXPECT_EQ((*imu)["role"], "IMU");
    EXPECT_EQ((*esc)["origin"], "allocated earlier");
    EXPECT_EQ((*esc)["role"], "ESC 0, 1");
    EXPECT_TRUE(has_note(doc["notes"],
                         fmt::format("IMU board {} is node 124, not the preferred 20", kImuBoard)))
        << doc["notes"].dump(2);
    EXPECT_TRUE(has_note(doc["notes"], fmt::format("ESC 0, 1 board {} is node 125, not the "
                                                   "preferred 30",
                                                   kEscBoard)))
        << doc["notes"].dump(2);
  }
  // (c) A dry run finds the roles on their boards.
  {
    const auto dry = session(rig, "run", "run_dry", false);
    ASSERT_EQ(dry.cli.code, kExitOk) << dry.cli.err;
    EXPECT_EQ(dry.json["outcome"], "completed") << dry.json["abort_reason"];
    expect_roles_at(dry.json, 124, 125);
  }
  // (d) Calibration, on the IMU at 124.
  {
    const auto cal = session(rig, "calibrate", "calibrate", false);
    ASSERT_EQ(cal.cli.code, kExitOk) << cal.cli.err;
    EXPECT_TRUE(fs::exists(rig.dir / "calibration.json"));
    expect_roles_at(cal.json, 124, 125);
  }
  // (e) The IMU role's ID answers from its board's.
  {
    const auto get = rig.run({"param", "--node", "20", "get", "INS_SAMPLE_RATE", "--json"});
    ASSERT_EQ(get.code, kExitOk) << get.err;
    const auto doc = nlohmann::json::parse(get.out);
    EXPECT_EQ(doc["node"], 20);
    EXPECT_EQ(doc["node_now"], 124);
    ASSERT_EQ(doc["parameters"].size(), 1u) << doc.dump(2);
    EXPECT_EQ(doc["parameters"][0]["name"], "INS_SAMPLE_RATE");
    EXPECT_EQ(doc["parameters"][0]["value"], 200);
    EXPECT_TRUE(has_note(doc["notes"], fmt::format("IMU board {} is node 124", kImuBoard)))
        << doc.dump(2);
  }
  // (f) --assign by the ESC roles' ID: written on the board at 125, which its restart brings to
  // 30, where it is read back.
  {
    const auto assign = rig.run({"nodes", "--assign", "--esc-order", "30,30"});
    ASSERT_EQ(assign.code, kExitOk) << assign.err;
    EXPECT_NE(assign.out.find("ESC 0: node 125 (ap_periph) OUT1_FUNCTION 33 -> 33 (read back "
                              "after restart as node 30: 33)"),
              std::string::npos)
        << assign.out;
    EXPECT_NE(assign.out.find("ESC 1: node 125 (ap_periph) OUT2_FUNCTION 34 -> 34 (read back "
                              "after restart as node 30: 34)"),
              std::string::npos)
        << assign.out;
    EXPECT_EQ(rig.powered_at(kEscBoard), 30);
    EXPECT_EQ(rig.powered_at(kImuBoard), 124);
  }
  // (g) The IMU board's restart, by the ID it has: back at its role's.
  {
    const auto restart = rig.run({"param", "--node", "124", "restart"});
    ASSERT_EQ(restart.code, kExitOk) << restart.err;
    EXPECT_NE(restart.out.find("node 124 restarted and is back as node 20"), std::string::npos)
        << restart.out;
    EXPECT_EQ(rig.powered_at(kImuBoard), 20);
  }
  // (h) Armed, every role at its own ID.
  {
    const auto armed = session(rig, "run", "run_armed", true);
    ASSERT_EQ(armed.cli.code, kExitOk) << armed.cli.err;
    EXPECT_EQ(armed.json["outcome"], "completed") << armed.json["abort_reason"];
    EXPECT_EQ(armed.json["armed"], true);
    expect_roles_at(armed.json, 20, 30);
    EXPECT_EQ(armed.json["dronecan"]["counters"]["role_moves"], 0);
    EXPECT_EQ(armed.cli.err.find("not the preferred"), std::string::npos) << armed.cli.err;
  }
  EXPECT_EQ(rig.powered_at(kImuBoard), 20);
  EXPECT_EQ(rig.powered_at(kEscBoard), 30);
}

// The bench gave the boards 124 and 125; binding them replaced the table's entries with the
// roles' IDs. The boards still run with what this bench gave: not "allocated elsewhere".
TEST(DayOne, BoardsThisBenchAllocatedAreNotAllocatedElsewhereOnceBound) {
  const RigFolder rig("bound_twice");
  ASSERT_EQ(
      rig.run({"nodes", "--listen", "4"}, {"can.imu_unique_id=\"\"", "can.esc_unique_ids=[]"}).code,
      kExitOk);
  rig.write_bound_config();
  for (int pass = 0; pass < 2; ++pass) {
    const auto doc = nodes_json(rig);
    for (const int id : {124, 125}) {
      const auto* n = node_of(doc, id);
      ASSERT_NE(n, nullptr) << doc.dump(2);
      EXPECT_EQ((*n)["origin"], "allocated earlier") << "pass " << pass << ", node " << id;
    }
  }
}

TEST(DayOne, BoardsNumberedByAnotherAllocatorAreRebound) {
  const RigFolder rig("elsewhere");
  rig.power_boards(50, 51);  // IDs this bench never gave
  rig.write_bound_config();
  {
    const auto doc = nodes_json(rig);
    ASSERT_EQ(doc["nodes"].size(), 2u) << doc.dump(2);
    const auto* imu = node_of(doc, 50);
    const auto* esc = node_of(doc, 51);
    ASSERT_NE(imu, nullptr) << doc.dump(2);
    ASSERT_NE(esc, nullptr) << doc.dump(2);
    EXPECT_EQ((*imu)["origin"], "allocated elsewhere");
    EXPECT_EQ((*imu)["role"], "IMU");
    EXPECT_EQ((*esc)["origin"], "allocated elsewhere");
    EXPECT_EQ((*esc)["role"], "ESC 0, 1");
    EXPECT_EQ(doc["counters"]["allocations"], 0);  // nothing asked
  }
  {
    const auto rebind = rig.run({"nodes", "--rebind", "--listen", "4"});
    ASSERT_EQ(rebind.code, kExitOk) << rebind.err;
    EXPECT_NE(rebind.out.find(fmt::format("IMU board {}: node 50 -> 20", kImuBoard)),
              std::string::npos)
        << rebind.out;
    EXPECT_NE(rebind.out.find(fmt::format("ESC 0, 1 board {}: node 51 -> 30", kEscBoard)),
              std::string::npos)
        << rebind.out;
    EXPECT_EQ(rig.powered_at(kImuBoard), 20);
    EXPECT_EQ(rig.powered_at(kEscBoard), 30);
  }
  // Done once: a second --rebind has nothing to do.
  const auto again = rig.run({"nodes", "--rebind", "--listen", "4"});
  EXPECT_EQ(again.code, kExitOk) << again.err;
  EXPECT_NE(again.out.find("every bound board is at its role's node ID"), std::string::npos)
      << again.out;
  const auto armed = session(rig, "run", "run_armed", true);
  ASSERT_EQ(armed.cli.code, kExitOk) << armed.cli.err;
  EXPECT_EQ(armed.json["outcome"], "completed") << armed.json["abort_reason"];
  expect_roles_at(armed.json, 20, 30);
}

TEST(DayOne, ABoundIdHeldByAnotherBoardIsRefusedNamingBoth) {
  const RigFolder rig("taken");
  rig.power_boards(124, 20);  // the ESC board at the IMU role's ID
  rig.write_bound_config();
  // The console as the operator sees it: file descriptors 1 and 2 (the session's status and
  // warnings are written there, not through std::cout).
  const auto refused = testing::run_captured(
      rig.with({"run", "--virtual-clock", "--duration", "8", "--out", (rig.dir / "run").string()}),
      rig.dir);
  EXPECT_EQ(refused.code, kExitPreArm);
  const auto json = testing::read_json(rig.dir / "run" / "session.json");
  EXPECT_EQ(json["outcome"], "refused");
  const std::string reason = json["abort_reason"].get<std::string>();
  EXPECT_EQ(reason.rfind("pre-arm check refused: IMU: ", 0), 0u) << reason;
  EXPECT_NE(reason.find("its node ID 20 is held by another board"), std::string::npos) << reason;
  EXPECT_NE(reason.find(kEscBoard), std::string::npos) << reason;
  EXPECT_NE(reason.find(kImuBoard), std::string::npos) << reason;
  // Refused once the conflict outlasted a node's offline timeout (3 s), not at the checks'
  // timeout (10 s): no reboot was in progress.
  EXPECT_LT(json["abort_time_s"].get<double>(), 8.0) << json.dump(2);
  // The operator reads it whole on the console and in session.log too.
  std::string console;
  for (const auto& l : refused.out) console += l + '\n';
  for (const auto& l : refused.err) console += l + '\n';
  EXPECT_NE(console.find(reason), std::string::npos) << console;
  std::ifstream log(rig.dir / "run" / "session.log");
  const std::string log_text((std::istreambuf_iterator<char>(log)), {});
  EXPECT_NE(log_text.find(reason), std::string::npos) << log_text;

  const auto rebind = rig.run({"nodes", "--rebind", "--listen", "4"});
  EXPECT_EQ(rebind.code, kExitConfig) << rebind.err;
  EXPECT_NE(rebind.err.find("its node ID 20 is held by another board"), std::string::npos)
      << rebind.err;
  EXPECT_NE(rebind.err.find(kEscBoard), std::string::npos) << rebind.err;
  EXPECT_NE(rebind.err.find(kImuBoard), std::string::npos) << rebind.err;
  EXPECT_EQ(rebind.out.find("restarted"), std::string::npos) << rebind.out;
  // Nothing was restarted: both boards run where they were.
  EXPECT_EQ(rig.powered_at(kImuBoard), 124);
  EXPECT_EQ(rig.powered_at(kEscBoard), 20);
}

}  // namespace
}  // namespace axisbench::bench
