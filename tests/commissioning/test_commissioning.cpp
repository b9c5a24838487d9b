// The commissioning commands against the built-in emulator on the virtual clock, in
// the ap_periph and am32 profiles: `nodes`, `param list/get/set/save/erase/restart`,
// `nodes --assign`, the interface lock, and the bad input each refuses with its exit status.
// Nothing here spins a motor: every frame the bench sends is checked for ArmingStatus,
// SafetyState and RawCommand.

#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <iostream>
#include <memory>
#include <span>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include <fmt/format.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "../bench/cli_test_support.hpp"
#include "../bench/session_test_support.hpp"
#include "axisbench/cli/cli.hpp"
#include "axisbench/config/config.hpp"
#include "axisbench/dronecan/messages.hpp"
#include "axisbench/platform/interface_lock.hpp"
#include "axisbench/procedures/commissioning.hpp"
#include "axisbench/transport/transport.hpp"

namespace axisbench::bench {
namespace {

namespace fs = std::filesystem;

constexpr const char* kImuBoard = "415842454d5501000000000000000000";
constexpr const char* kEscBoard = "415842454d5502000000000000000000";
constexpr const char* kAm32Esc0 = "415842454d5510000000000000000000";
constexpr const char* kAm32Esc1 = "415842454d5511000000000000000000";

using testing::cli;
using testing::CliResult;
using testing::with_keys;

// The config keys of a profile's rig, its roles bound to the emulated boards, with the saved
// parameters in `state` (so they outlive one command, as on a real rig).
std::vector<std::string> rig_keys(const std::string& profile, const fs::path& state) {
  std::vector<std::string> keys{
      "emulator.profile=" + profile, fmt::format("can.imu_unique_id=\"{}\"", kImuBoard),
      // In memory only: every command starts from a cold bus and the bindings.
      "can.allocation_table=\"\"", fmt::format("emulator.state_file=\"{}\"", state.string()),
      "safety.checks_timeout_s=10"};
  if (profile == "ap_periph") {
    keys.push_back(fmt::format("can.esc_unique_ids=[\"{0}\", \"{0}\"]", kEscBoard));
    keys.push_back("can.esc_node_ids=[30, 30]");
  } else {
    keys.push_back(fmt::format("can.esc_unique_ids=[\"{}\", \"{}\"]", kAm32Esc0, kAm32Esc1));
    keys.push_back("can.esc_node_ids=[30, 31]");
  }
  return keys;
}

fs::path state_file(const std::string& name) {
  const fs::path dir = testing::fresh_dir("commissioning_" + name);
  fs::create_directories(dir);
  return dir / "emulator-state.txt";
}

const nlohmann::json* node_of(const nlohmann::json& doc, int id) {
  for (const auto& n : doc["nodes"])
    if (n["node_id"] == id) return &n;
  return nullptr;
}

double rate_of(const nlohmann::json& node, const std::string& type) {
  for (const auto& p : node["publishes"])
    if (p["type"] == type) return p["rate_hz"].get<double>();
  return 0.0;
}

// Counts the frames the bench sends that could make a motor spin, at the bus: a RigOpener that
// opens the procedure's rig (open_commissioning_rig) and hands the bench that rig's bus seen
// through this tap.
class SpinTap {
 public:
  RigOpener opener() {
    return [this](const CommissioningOptions& o, LoopClock& clock) {
      return std::make_unique<testing::RigOverBus<TappedBus>>(open_commissioning_rig(o, clock),
                                                              *this);
    };
  }
  int sent = 0, arming = 0, safety = 0, raw_command = 0;

 private:
  void on_sent(const can::CanFrame& frame) {
    ++sent;
    const auto f = dronecan::parse_can_id(frame.id);
    if (f.kind != dronecan::TransferKind::kMessage) return;
    if (f.data_type_id == dronecan::ArmingStatus::kType.id) ++arming;
    if (f.data_type_id == dronecan::SafetyState::kType.id) ++safety;
    if (f.data_type_id == dronecan::MessageIds{}.raw_command) ++raw_command;
  }

  // A transport over the rig's bus that tells the tap of every frame the bench sent.
  class TappedBus final : public transport::Transport {
   public:
    TappedBus(transport::Transport& inner, SpinTap& tap) : inner_(inner), tap_(tap) {}
    transport::TxStatus send(const can::CanFrame& f) override {
      const transport::TxStatus status = inner_.send(f);
      if (status == transport::TxStatus::kOk) tap_.on_sent(f);
      return status;
    }
    std::size_t receive(std::span<can::CanFrame> out) override { return inner_.receive(out); }
    bool wait_readable(std::chrono::microseconds t) override { return inner_.wait_readable(t); }
    const transport::TransportCounters& counters() const override { return inner_.counters(); }
    transport::BusState bus_state() const override { return inner_.bus_state(); }
    const std::string& name() const override { return inner_.name(); }

   private:
    transport::Transport& inner_;
    SpinTap& tap_;
  };
};

CommissioningOptions options_for(const std::vector<std::string>& keys) {
  CommissioningOptions o;
  for (const auto& k : keys) apply_override(o.config, k);
  return o;
}

void expect_nothing_spins(const SpinTap& tap) {
  EXPECT_GT(tap.sent, 0);
  EXPECT_EQ(tap.arming, 0);
  EXPECT_EQ(tap.safety, 0);
  EXPECT_EQ(tap.raw_command, 0);
}

TEST(Nodes, ApPeriphBoardsListedWithEveryField) {
  const auto keys = rig_keys("ap_periph", state_file("nodes_periph"));
  const auto r = cli(with_keys({"nodes", "--json", "--listen", "8"}, keys));
  ASSERT_EQ(r.code, kExitOk) << r.err;
  const auto doc = nlohmann::json::parse(r.out);
  ASSERT_EQ(doc["nodes"].size(), 2u) << doc.dump(2);
  const auto* imu = node_of(doc, 20);
  const auto* esc = node_of(doc, 30);
  ASSERT_NE(imu, nullptr) << doc.dump(2);
  ASSERT_NE(esc, nullptr) << doc.dump(2);
  EXPECT_EQ((*imu)["name"], "org.ardupilot.AXBEMU_periph_imu_1");
  EXPECT_EQ((*imu)["software_version"], "1.3");
  EXPECT_EQ((*imu)["hardware_version"], "0.100");  // APJ_BOARD_ID 100, as sitl_periph_universal
  EXPECT_EQ((*imu)["unique_id"], kImuBoard);
  EXPECT_EQ((*imu)["health"], "ok");
  EXPECT_EQ((*imu)["mode"], "operational");
  EXPECT_EQ((*imu)["role"], "IMU");
  EXPECT_EQ((*imu)["origin"], "allocated now");  // its bound ID, from can.imu_unique_id
  EXPECT_GE((*imu)["uptime_s"].get<int>(), 1);
  const Config defaults;
  EXPECT_NEAR(rate_of(*imu, "uavcan.equipment.ahrs.RawIMU"), defaults.imu.rate_hz,
              0.05 * defaults.imu.rate_hz)
      << imu->dump(2);
  EXPECT_NEAR(rate_of(*imu, "uavcan.protocol.NodeStatus"), 1.0, 0.1) << imu->dump(2);
  EXPECT_EQ((*esc)["name"], "org.ardupilot.AXBEMU_periph_esc_1");
  EXPECT_EQ((*esc)["unique_id"], kEscBoard);
  EXPECT_EQ((*esc)["origin"], "allocated now");
  EXPECT_EQ((*esc)["role"], "ESC 0, 1");  // one board, two RawCommand indices
  // Not commanded: the board sends no esc.Status, only its NodeStatus.
  EXPECT_EQ(rate_of(*esc, "uavcan.equipment.esc.Status"), 0.0) << esc->dump(2);
  EXPECT_NEAR(rate_of(*esc, "uavcan.protocol.NodeStatus"), 1.0, 0.1);
  EXPECT_EQ(doc["counters"]["commands_sent"], 0);
}

TEST(Nodes, Am32EscsListedAndANodeOutsideTheConfigSaysSo) {
  auto keys = rig_keys("am32", state_file("nodes_am32"));
  keys.push_back("can.esc_unique_ids=[\"" + std::string(kAm32Esc0) + "\", \"\"]");
  keys.push_back("can.esc_node_ids=[30, 41]");  // ESC 1 expected elsewhere: its node is not
  SpinTap tap;
  const NodesResult r = list_nodes(options_for(keys), 8.0, tap.opener());
  expect_nothing_spins(tap);
  ASSERT_EQ(r.nodes.size(), 3u) << nodes_json(r).dump(2);
  int am32 = 0;
  for (const auto& n : r.nodes) {
    if (n.name != "L431 CAN") continue;
    ++am32;
    EXPECT_EQ(n.software_version, "2.16");
    EXPECT_EQ(n.hardware_version, "2.3");
    EXPECT_EQ(n.health, "ok");
    double status_hz = 0.0;
    for (const auto& p : n.publishes)
      if (p.type == "uavcan.equipment.esc.Status") status_hz = p.rate_hz;
    EXPECT_NEAR(status_hz, 25.0, 2.0) << nodes_json(r).dump(2);  // TELEM_RATE
    if (n.node_id == 30) {
      EXPECT_EQ(n.role, "ESC 0");
      EXPECT_EQ(n.unique_id, kAm32Esc0);
    } else {
      EXPECT_EQ(n.role, "not in the config");
      EXPECT_EQ(n.origin, "allocated now");
      EXPECT_EQ(n.unique_id, kAm32Esc1);
    }
  }
  EXPECT_EQ(am32, 2);
  // The printed table says the same.
  const auto text = cli(with_keys({"nodes"}, keys));
  ASSERT_EQ(text.code, kExitOk) << text.err;
  EXPECT_NE(text.out.find("not in the config"), std::string::npos) << text.out;
  EXPECT_NE(text.out.find("L431 CAN"), std::string::npos) << text.out;
}

// The boards stay powered between the two commands (emulator.state_file): the second meets
// them with the IDs the first gave, which the table tells.
TEST(Nodes, AnUnboundNodeIsAllocatedNowThenAllocatedEarlier) {
  const fs::path state = state_file("nodes_table");
  auto keys = rig_keys("ap_periph", state);
  keys.push_back("can.imu_unique_id=\"\"");
  keys.push_back(
      fmt::format("can.allocation_table=\"{}\"", (state.parent_path() / "table.toml").string()));
  for (const char* origin : {"allocated now", "allocated earlier"}) {
    const auto r = cli(with_keys({"nodes", "--json"}, keys));
    ASSERT_EQ(r.code, kExitOk) << r.err;
    const auto doc = nlohmann::json::parse(r.out);
    int imu_boards = 0;
    for (const auto& n : doc["nodes"]) {
      if (n["unique_id"] != kImuBoard) continue;
      ++imu_boards;
      EXPECT_EQ(n["origin"], origin) << doc.dump(2);
      EXPECT_EQ(n["role"], "not in the config");
    }
    EXPECT_EQ(imu_boards, 1) << doc.dump(2);
    EXPECT_EQ((*node_of(doc, 30))["origin"], origin);
  }
}

TEST(Param, Am32ListGetSetSaveRestartRoundTrip) {
  const auto keys = rig_keys("am32", state_file("param_am32"));
  SpinTap tap;
  const RigOpener tapped = tap.opener();
  auto o = options_for(keys);
  ParamRequest list{30, ParamAction::kList, "", ""};
  const ParamResult listed = param_command(o, list, tapped);
  ASSERT_EQ(listed.status, CommissioningStatus::kOk) << listed.message;
  ASSERT_EQ(listed.entries.size(), 8u);
  EXPECT_EQ(listed.entries[1].name, "ESC_INDEX");
  EXPECT_EQ(listed.entries[1].value, dronecan::ParamValue::integer(0));
  EXPECT_EQ(listed.entries[1].max_value.integer_value, 32);
  EXPECT_STREQ(type_name(listed.entries[4].value), "boolean");  // REQUIRE_ARMING
  EXPECT_EQ(listed.entries[4].name, "REQUIRE_ARMING");

  const auto got = cli(with_keys({"param", "--node", "30", "get", "TELEM_RATE"}, keys));
  ASSERT_EQ(got.code, kExitOk) << got.err;
  EXPECT_NE(got.out.find("TELEM_RATE"), std::string::npos);
  EXPECT_NE(got.out.find("integer  25"), std::string::npos) << got.out;

  // AM32 keeps a set in RAM until ExecuteOpcode save: the board stays powered between the
  // commands (emulator.state_file), so the next command reads the RAM value; a restart loads
  // the flash again.
  const auto set_ram = cli(with_keys({"param", "--node", "30", "set", "TELEM_RATE", "40"}, keys));
  ASSERT_EQ(set_ram.code, kExitOk) << set_ram.err;
  EXPECT_NE(set_ram.out.find("TELEM_RATE was 25"), std::string::npos) << set_ram.out;
  EXPECT_NE(set_ram.out.find("integer  40"), std::string::npos) << set_ram.out;
  EXPECT_NE(
      cli(with_keys({"param", "--node", "30", "get", "TELEM_RATE"}, keys)).out.find("integer  40"),
      std::string::npos);
  ASSERT_EQ(cli(with_keys({"param", "--node", "30", "restart"}, keys)).code, kExitOk);
  EXPECT_NE(
      cli(with_keys({"param", "--node", "30", "get", "TELEM_RATE"}, keys)).out.find("integer  25"),
      std::string::npos);
  const auto set =
      cli(with_keys({"param", "--node", "30", "set", "TELEM_RATE", "50", "--save"}, keys));
  ASSERT_EQ(set.code, kExitOk) << set.err;
  EXPECT_NE(set.out.find("integer  50"), std::string::npos) << set.out;
  EXPECT_NE(set.out.find("saved"), std::string::npos) << set.out;
  ParamRequest set_bool{30, ParamAction::kSet, "REQUIRE_ZERO_THROTTLE", "false"};
  set_bool.save = true;
  const ParamResult set_b = param_command(o, set_bool, tapped);
  ASSERT_EQ(set_b.status, CommissioningStatus::kOk) << set_b.message;
  EXPECT_EQ(set_b.entries.at(0).value, dronecan::ParamValue::boolean(false));
  const auto save = cli(with_keys({"param", "--node", "30", "save"}, keys));
  ASSERT_EQ(save.code, kExitOk) << save.err;
  const auto restart = cli(with_keys({"param", "--node", "30", "restart"}, keys));
  ASSERT_EQ(restart.code, kExitOk) << restart.err;
  EXPECT_NE(restart.out.find("restarted and is back"), std::string::npos) << restart.out;
  // After the restart (and in a new command) the node runs with what was saved.
  ParamRequest get{30, ParamAction::kGet, "TELEM_RATE", ""};
  const ParamResult after = param_command(o, get, tapped);
  ASSERT_EQ(after.status, CommissioningStatus::kOk) << after.message;
  EXPECT_EQ(after.entries.at(0).value, dronecan::ParamValue::integer(50));
  get.name = "REQUIRE_ZERO_THROTTLE";
  EXPECT_EQ(param_command(o, get, tapped).entries.at(0).value,
            dronecan::ParamValue::boolean(false));
  // The other ESC kept its own.
  get.node_id = 31;
  get.name = "TELEM_RATE";
  EXPECT_EQ(param_command(o, get, tapped).entries.at(0).value, dronecan::ParamValue::integer(25));
  // Erase: the firmware defaults from the next boot.
  ParamRequest erase{30, ParamAction::kErase, "", ""};
  ASSERT_EQ(param_command(o, erase, tapped).status, CommissioningStatus::kOk);
  get.node_id = 30;
  EXPECT_EQ(param_command(o, get, tapped).entries.at(0).value, dronecan::ParamValue::integer(25));
  expect_nothing_spins(tap);
}

// param --json: each value as its type's JSON (an integer a number, a boolean true or false,
// a string a string), an empty one (no default, no bound) as null.
void expect_json_values_typed(const nlohmann::json& parameters) {
  ASSERT_FALSE(parameters.empty());
  for (const auto& p : parameters) {
    SCOPED_TRACE(p.dump());
    const std::string type = p["type"];
    for (const char* field : {"value", "default"}) {
      const auto& v = p[field];
      if (v.is_null()) continue;
      if (type == "integer") {
        EXPECT_TRUE(v.is_number_integer());
      }
      if (type == "real") {
        EXPECT_TRUE(v.is_number());
      }
      if (type == "boolean") {
        EXPECT_TRUE(v.is_boolean());
      }
      if (type == "string") {
        EXPECT_TRUE(v.is_string());
      }
    }
    EXPECT_FALSE(p["value"].is_null());
    for (const char* field : {"min", "max"})
      EXPECT_TRUE(p[field].is_null() || p[field].is_number());
    for (const char* field : {"value", "default", "min", "max"}) EXPECT_NE(p[field], "(empty)");
  }
}

TEST(Param, Am32ListJsonGivesNumbersBooleansAndNull) {
  const auto keys = rig_keys("am32", state_file("param_json_am32"));
  const auto list = cli(with_keys({"param", "--node", "30", "list", "--json"}, keys));
  ASSERT_EQ(list.code, kExitOk) << list.err;
  const auto doc = nlohmann::json::parse(list.out);
  expect_json_values_typed(doc["parameters"]);
  bool boolean_seen = false;
  for (const auto& p : doc["parameters"]) boolean_seen = boolean_seen || p["value"].is_boolean();
  EXPECT_TRUE(boolean_seen) << doc.dump(2);
}

TEST(Param, ApPeriphSetIsSavedAtOnceAndSurvivesTheRestart) {
  const auto keys = rig_keys("ap_periph", state_file("param_periph"));
  const auto list = cli(with_keys({"param", "--node", "30", "list", "--json"}, keys));
  ASSERT_EQ(list.code, kExitOk) << list.err;
  const auto doc = nlohmann::json::parse(list.out);
  std::vector<std::string> names;
  for (const auto& p : doc["parameters"]) names.push_back(p["name"]);
  EXPECT_EQ(names, (std::vector<std::string>{"FORMAT_VERSION", "CAN_NODE", "OUT1_FUNCTION",
                                             "OUT2_FUNCTION", "ESC_CMD_TIMO", "ESC_TELEM_RATE"}));
  EXPECT_EQ(doc["parameters"][2]["value"], 33);  // commissioned: Motor1
  expect_json_values_typed(doc["parameters"]);
  const auto set = cli(with_keys({"param", "--node", "30", "set", "ESC_CMD_TIMO", "300"}, keys));
  ASSERT_EQ(set.code, kExitOk) << set.err;
  EXPECT_NE(set.out.find("ESC_CMD_TIMO was 200"), std::string::npos) << set.out;
  const auto restart = cli(with_keys({"param", "--node", "30", "restart"}, keys));
  ASSERT_EQ(restart.code, kExitOk) << restart.err;
  const auto get = cli(with_keys({"param", "--node", "30", "get", "ESC_CMD_TIMO"}, keys));
  ASSERT_EQ(get.code, kExitOk) << get.err;
  EXPECT_NE(get.out.find("integer  300"), std::string::npos) << get.out;
}

TEST(Param, BadInputIsNamedAndRefused) {
  const auto am32 = rig_keys("am32", state_file("param_bad_am32"));
  const auto periph = rig_keys("ap_periph", state_file("param_bad_periph"));
  struct Case {
    std::vector<std::string> args;
    const std::vector<std::string>* keys;
    int code;
    std::string words;
  };
  const std::vector<Case> cases = {
      {{"get", "TELEM_RAT"}, &am32, kExitConfig, "node 30 has no parameter 'TELEM_RAT'"},
      {{"set", "ESC_INDEX", "40"},
       &am32,
       kExitConfig,
       "ESC_INDEX = 40 is out of range: the node takes [0, 32]"},
      {{"set", "ESC_INDEX", "two"}, &am32, kExitConfig, "'two' is not an integer"},
      {{"set", "REQUIRE_ARMING", "maybe"}, &am32, kExitConfig, "give true or false"},
      {{"frobnicate"}, &am32, kExitConfig, "'frobnicate' is not an action"},
      {{"get"}, &am32, kExitConfig, "param get takes NAME"},
      // AP_Periph reports no range and casts to int16: the bench says what it stored.
      {{"set", "OUT1_FUNCTION", "70000"},
       &periph,
       kExitNode,
       "node 30 stored OUT1_FUNCTION = 4464, not 70000"},
      {{"get", "ESC_CMD_TIMO_TOO_LONG_NAME"}, &periph, kExitConfig, "has no parameter"},
  };
  for (const auto& c : cases) {
    std::vector<std::string> args{"param", "--node", "30"};
    args.insert(args.end(), c.args.begin(), c.args.end());
    const auto r = cli(with_keys(args, *c.keys));
    EXPECT_EQ(r.code, c.code) << c.args[0] << ": " << r.err;
    EXPECT_NE(r.err.find(c.words), std::string::npos) << r.err;
  }
  const auto missing = cli(with_keys({"param", "--node", "55", "list"}, am32));
  EXPECT_EQ(missing.code, kExitNode);
  EXPECT_NE(missing.err.find("node 55 was not heard within 10 s"), std::string::npos)
      << missing.err;
}

TEST(Param, SetOutcomeTellsAReadOnlyParameterFromACastOne) {
  const auto v = [](std::int64_t x) { return dronecan::ParamValue::integer(x); };
  EXPECT_EQ(classify_set(v(5), v(1), v(5)), SetOutcome::kApplied);
  EXPECT_EQ(classify_set(v(5), v(1), v(1)), SetOutcome::kKept);  // read-only or refused
  EXPECT_EQ(classify_set(v(300), v(1), v(44)), SetOutcome::kChanged);
  // Another type back is not the value asked.
  EXPECT_EQ(classify_set(v(1), v(0), dronecan::ParamValue::boolean(true)), SetOutcome::kChanged);
}

TEST(Param, ANodeThatStopsAnsweringMidListIsNamed) {
  const auto keys = rig_keys("am32", state_file("param_midlist"));
  auto o = options_for(keys);
  ParamRequest list{30, ParamAction::kList, "", ""};
  const ParamResult whole = param_command(o, list);
  ASSERT_EQ(whole.status, CommissioningStatus::kOk) << whole.message;
  ASSERT_GE(whole.entries.size(), 5u);
  // The same cold bus again (virtual clock: the same times; a state file of its own, as the
  // first command's boards stay powered in theirs), the ESC nodes restarting between the
  // answers for index 2 and 3; a restarted AM32 answers nothing until it has an ID again.
  const double t = 0.5 * (whole.entries[2].t_s + whole.entries[3].t_s);
  o = options_for(rig_keys("am32", state_file("param_midlist_cut")));
  o.faults = {fmt::format("node-restart:esc@{:.4f}", t)};
  const ParamResult cut = param_command(o, list);
  EXPECT_EQ(cut.status, CommissioningStatus::kNodeFailed);
  // The request for index 3 may have been taken just before the restart.
  ASSERT_GE(cut.entries.size(), 3u);
  ASSERT_LE(cut.entries.size(), 4u);
  EXPECT_NE(cut.message.find(
                fmt::format("node 30 stopped answering at parameter index {}", cut.entries.size())),
            std::string::npos)
      << cut.message;
  EXPECT_GE(cut.counters["calls_unanswered"].get<int>(), 2);
}

// Interface names of this process's own (no two test processes share a lock): "vl<pid>" and
// "vl<pid>b", at most 15 characters as Linux allows.
std::string own_interface(const char* suffix = "") {
  return "vl" + std::to_string(::getpid()) + suffix;
}

TEST(Lock, ACommandRefusesAnInterfaceAnArmedRunHolds) {
  const fs::path dir = testing::fresh_dir("commissioning_lock");
  fs::create_directories(dir);
  const std::string held = own_interface(), other = own_interface("b");
  {
    // In the folder every axisbench process takes its locks in (the commands' default).
    const InterfaceLock armed(held, "run --arm");
    for (const std::vector<std::string>& args :
         {std::vector<std::string>{"nodes", "--can", held},
          std::vector<std::string>{"param", "--node", "30", "--can", held, "list"},
          std::vector<std::string>{"nodes", "--can", held, "--assign", "--esc-order", "30,31"},
          std::vector<std::string>{"run", "--can", held, "--arm", "--duration", "5", "--out",
                                   (dir / "run").string()}}) {
      const auto r = cli(args);
      EXPECT_EQ(r.code, kExitPreArm) << args[0] << ": " << r.err;
      EXPECT_NE(r.err.find("CAN interface " + held + " is in use by pid " +
                           std::to_string(::getpid()) + " (axisbench run --arm)"),
                std::string::npos)
          << r.err;
    }
    EXPECT_FALSE(fs::exists(dir / "run"));  // refused before any session folder
    // Another interface is free.
    EXPECT_NO_THROW(InterfaceLock(other, "param list"));
  }
  // Released with its holder: taken again at once.
  EXPECT_NO_THROW(InterfaceLock(held, "param list"));
  for (const auto& name : {held, other})
    fs::remove(interface_lock_dir() / ("axisbench-" + name + ".lock"));
}

TEST(Lock, TheFolderGivenHoldsTheLockFile) {
  const fs::path a = testing::fresh_dir("commissioning_lock_a"),
                 b = testing::fresh_dir("commissioning_lock_b");
  fs::create_directories(a);
  fs::create_directories(b);
  const InterfaceLock held("vcan0", "run --arm", a);
  EXPECT_EQ(held.path(), a / "axisbench-vcan0.lock");
  EXPECT_TRUE(fs::exists(held.path()));
  EXPECT_THROW(InterfaceLock("vcan0", "param list", a), InterfaceBusy);
  // The same interface's lock in another folder is another lock.
  EXPECT_NO_THROW(InterfaceLock("vcan0", "param list", b));
  EXPECT_THROW(InterfaceLock("vcan0", "param list", a / "missing"), std::runtime_error);
}

TEST(Assign, Am32EscsSwappedAreAssignedSavedAndThenRunArmed) {
  const fs::path state = state_file("assign_am32");
  const auto keys = rig_keys("am32", state);
  auto o = options_for(keys);
  // A rig whose ESCs came with each other's index: ESC_INDEX swapped, saved.
  for (const auto& [node, index] : {std::pair{30, "1"}, std::pair{31, "0"}}) {
    ParamRequest set{node, ParamAction::kSet, "ESC_INDEX", index};
    set.save = true;
    ASSERT_EQ(param_command(o, set).status, CommissioningStatus::kOk);
  }
  SpinTap tap;
  const AssignResult r = assign_escs(o, {30, 31}, nullptr, tap.opener());
  ASSERT_EQ(r.status, CommissioningStatus::kOk) << r.message;
  ASSERT_EQ(r.steps.size(), 2u);
  EXPECT_EQ(r.steps[0].param, "ESC_INDEX");
  EXPECT_EQ(r.steps[0].before, 1);
  EXPECT_EQ(r.steps[0].after, 0);
  EXPECT_EQ(r.steps[1].before, 0);
  EXPECT_EQ(r.steps[1].after, 1);
  EXPECT_TRUE(r.notes.empty());
  expect_nothing_spins(tap);
  // The rig as assigned runs an armed square-wave session and tracks.
  const auto s = testing::run_virtual("commissioning_assign_run", "square:low=0,high=0.1,period=4",
                                      14.0, {}, keys);
  ASSERT_EQ(s.exit_code, kExitOk) << s.json.dump(2);
  EXPECT_LT(s.json["metrics"]["err_true_max_rad"].get<double>(), 0.012);
}

// The whole order is checked before anything is written: an order whose
// second node is no ESC (the IMU board) leaves the first ESC's parameter as it was, and no
// value is reported read back.
TEST(Assign, AnOrderWithANodeThatIsNoEscWritesNothing) {
  const auto keys = rig_keys("ap_periph", state_file("assign_not_esc"));
  auto o = options_for(keys);
  ASSERT_EQ(param_command(o, {30, ParamAction::kSet, "OUT1_FUNCTION", "51"}).status,
            CommissioningStatus::kOk);
  const AssignResult r = assign_escs(o, {30, 20}, nullptr);
  EXPECT_EQ(r.status, CommissioningStatus::kBadInput) << r.message;
  EXPECT_NE(r.message.find("node 20 has neither ESC_INDEX (AM32) nor OUT1_FUNCTION"),
            std::string::npos)
      << r.message;
  EXPECT_TRUE(r.steps.empty());
  const ParamResult got = param_command(o, {30, ParamAction::kGet, "OUT1_FUNCTION", ""});
  ASSERT_EQ(got.status, CommissioningStatus::kOk) << got.message;
  EXPECT_EQ(got.entries.at(0).value, dronecan::ParamValue::integer(51));
}

TEST(Assign, ApPeriphBoardGetsOutputFunctionsFromTheOrder) {
  const auto keys = rig_keys("ap_periph", state_file("assign_periph"));
  auto o = options_for(keys);
  // Factory state: outputs on RCIN (51, 52), saved at once by AP_Periph.
  for (const auto& [name, value] :
       {std::pair{"OUT1_FUNCTION", "51"}, std::pair{"OUT2_FUNCTION", "52"}})
    ASSERT_EQ(param_command(o, {30, ParamAction::kSet, name, value}).status,
              CommissioningStatus::kOk);
  // The operator answers on stdin: the board for both ESCs.
  std::istringstream answers("30\n30\n");
  auto* old_in = std::cin.rdbuf(answers.rdbuf());
  const auto r = cli(with_keys({"nodes", "--assign"}, keys));
  std::cin.rdbuf(old_in);
  ASSERT_EQ(r.code, kExitOk) << r.err;
  EXPECT_NE(r.out.find("ESC 0: node 30 (ap_periph) OUT1_FUNCTION 51 -> 33"), std::string::npos)
      << r.out;
  EXPECT_NE(r.out.find("ESC 1: node 30 (ap_periph) OUT2_FUNCTION 52 -> 34"), std::string::npos)
      << r.out;
  const auto s = testing::run_virtual("commissioning_assign_periph_run",
                                      "square:low=0,high=0.1,period=4", 14.0, {}, keys);
  ASSERT_EQ(s.exit_code, kExitOk) << s.json.dump(2);
  EXPECT_LT(s.json["metrics"]["err_true_max_rad"].get<double>(), 0.012);
  // Bad orders are refused before anything is written.
  EXPECT_EQ(cli(with_keys({"nodes", "--assign", "--esc-order", "30"}, keys)).code, kExitConfig);
  EXPECT_EQ(cli(with_keys({"nodes", "--assign", "--esc-order", "30,x"}, keys)).code, kExitConfig);
  EXPECT_EQ(cli(with_keys({"nodes", "--esc-order", "30,30"}, keys)).code, kExitConfig);
}

}  // namespace
}  // namespace axisbench::bench
