// `axisbench nodes`: the nodes on the bus (running the allocator); --watch, --assign, --rebind.

#include <algorithm>
#include <cstdlib>
#include <iostream>
#include <stdexcept>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "axisbench/cli/exit_status.hpp"
#include "command.hpp"
#include "commissioning_command.hpp"
#include "console.hpp"

namespace axisbench::bench::cli {
namespace {

// The table of `axisbench nodes`: one row a node, then what it publishes. Each column is as
// wide as its widest entry (a real AP_Periph's name is 33 characters).
void print_nodes(const NodesResult& r) {
  std::cout << fmt::format("{} node(s) heard in {:.1f} s\n", r.nodes.size(), r.listened_s);
  if (r.nodes.empty()) return;
  const auto dash = [](const std::string& s) { return s.empty() ? std::string("-") : s; };
  const auto name_of = [](const NodeRow& n) {
    return n.info == "known" ? n.name : "(GetNodeInfo " + n.info + ")";
  };
  std::size_t w_origin = 7, w_name = 4, w_sw = 2, w_hw = 2, w_mode = 4;
  for (const auto& n : r.nodes) {
    w_origin = std::max(w_origin, n.origin.size());
    w_name = std::max(w_name, name_of(n).size());
    w_sw = std::max(w_sw, dash(n.software_version).size());
    w_hw = std::max(w_hw, dash(n.hardware_version).size());
    w_mode = std::max(w_mode, dash(n.mode).size());
  }
  std::cout << fmt::format(
      "{:>4}  {:<{}}  {:<{}}  {:<{}}  {:<{}}  {:<32}  {:<8}  {:<{}}  {:>7}  {}\n", "node",
      "ID from", w_origin, "name", w_name, "sw", w_sw, "hw", w_hw, "unique ID", "health", "mode",
      w_mode, "uptime", "role");
  for (const auto& n : r.nodes) {
    std::cout << fmt::format(
        "{:>4}  {:<{}}  {:<{}}  {:<{}}  {:<{}}  {:<32}  {:<8}  {:<{}}  {:>5} s  {}\n", n.node_id,
        n.origin, w_origin, name_of(n), w_name, dash(n.software_version), w_sw,
        dash(n.hardware_version), w_hw, dash(n.unique_id), dash(n.health), dash(n.mode), w_mode,
        n.uptime_s, n.role);
    std::string published;
    for (const auto& p : n.publishes) {
      // One message has no rate: say how many were heard instead of "0.0 Hz".
      published += (published.empty() ? "" : ", ") +
                   (p.count < 2 ? fmt::format("{} (1 message, no rate yet)", p.type)
                                : fmt::format("{} {:.1f} Hz ({})", p.type, p.rate_hz, p.count));
    }
    std::cout << "      publishes: " << (published.empty() ? "nothing heard" : published) << '\n';
  }
}

std::vector<int> parse_esc_order(const std::string& text) {
  std::vector<int> ids;
  std::size_t at = 0;
  while (at <= text.size()) {
    const std::size_t comma = std::min(text.find(',', at), text.size());
    const std::string item = text.substr(at, comma - at);
    char* end = nullptr;
    const long v = std::strtol(item.c_str(), &end, 10);
    if (item.empty() || end != item.c_str() + item.size() || v < 1 || v > 127) {
      throw std::invalid_argument(fmt::format(
          "--esc-order '{}': '{}' is not a node ID (1..127); give one ID per ESC, comma-separated",
          text, item));
    }
    ids.push_back(static_cast<int>(v));
    at = comma + 1;
  }
  return ids;
}

// --assign without --esc-order: the operator names the node of each ESC at the console.
std::optional<int> ask_esc_node(int motor, const NodesResult& nodes) {
  print_nodes(nodes);
  std::cout << fmt::format("Which node drives ESC {} (motor {})? Node ID: ", motor, motor)
            << std::flush;
  std::string line;
  if (!std::getline(std::cin, line)) return std::nullopt;
  char* end = nullptr;
  const long v = std::strtol(line.c_str(), &end, 10);
  if (line.empty() || end != line.c_str() + line.size() || v < 1 || v > 127)
    throw std::invalid_argument(fmt::format("'{}' is not a node ID (1..127)", line));
  return static_cast<int>(v);
}

class NodesCommand final : public Command {
 public:
  CLI::App& add_to(CLI::App& app) override {
    auto* nodes = app.add_subcommand(
        "nodes",
        "List the nodes on the bus (running the allocator): ID and how it got it, name, versions, "
        "unique ID, health, mode, uptime, what it publishes, its role in the config; --assign "
        "writes each ESC's index");
    add_commissioning_options(*nodes, cli_,
                              "Print one JSON document (with --watch: JSON lines, one object per "
                              "line, one line a refresh)");
    nodes->add_flag("--watch", watch_, "Refresh every second until Ctrl-C");
    nodes->add_option("--listen", listen_s_, "Seconds to listen before the list")
        ->check(finite_in(0.5, 3600.0, " s"))
        ->capture_default_str();
    nodes->add_flag("--assign", assign_,
                    "For each ESC role: which node (asked, or --esc-order), write ESC_INDEX (AM32) "
                    "or OUTn_FUNCTION (AP_Periph), save, restart, check. Spins nothing");
    nodes->add_option("--esc-order", esc_order_,
                      "With --assign: the node ID of each ESC, in motor order, e.g. 30,31");
    nodes->add_flag("--rebind", rebind_,
                    "Restart (RestartNode) each board bound by unique ID that is not at its role's "
                    "node ID, and wait until it is back there. Spins nothing");
    return *nodes;
  }

  int run() override {
    if (!esc_order_.empty() && !assign_)
      throw std::invalid_argument("--esc-order goes with --assign");
    if (int(assign_) + int(watch_) + int(rebind_) > 1)
      throw std::invalid_argument("--assign, --watch and --rebind: give one");
    if (rebind_) return rebind();
    if (assign_) return assign();
    if (watch_) return watch();
    return list();
  }

 private:
  int rebind() const {
    const RebindResult r = rebind_roles(commissioning_options(cli_), listen_s_);
    for (const auto& s : r.steps) {
      std::cout << fmt::format("{} board {}: node {} -> {} (restarted, back in {:.1f} s)\n",
                               s.roles, s.unique_id, s.from, s.to, s.back_s);
    }
    if (r.status == CommissioningStatus::kOk && !r.message.empty()) std::cout << r.message << '\n';
    print_notes(r.notes);
    if (r.status != CommissioningStatus::kOk) std::cerr << "nodes --rebind: " << r.message << '\n';
    return commissioning_exit(r.status);
  }

  int assign() const {
    const CommissioningOptions options = commissioning_options(cli_);
    const std::vector<int> order =
        esc_order_.empty() ? std::vector<int>{} : parse_esc_order(esc_order_);
    const AssignResult r = assign_escs(options, order, ask_esc_node);
    print_notes(r.notes, "note: ");
    for (const auto& s : r.steps) {
      // A value is shown as read back only when it was (a failure can stop before).
      const std::string back =
          !s.read_back ? std::string("not read back")
                       : fmt::format("read back after restart{}: {}",
                                     s.back_as != s.node_id ? fmt::format(" as node {}", s.back_as)
                                                            : std::string(),
                                     s.after);
      std::cout << fmt::format("ESC {}: node {} ({}) {} {} -> {} ({})\n", s.motor, s.node_id,
                               s.firmware, s.param, s.before, s.value, back);
    }
    if (r.status != CommissioningStatus::kOk) std::cerr << "nodes --assign: " << r.message << '\n';
    return commissioning_exit(r.status);
  }

  int watch() const {
    CommissioningOptions options = commissioning_options(cli_);
    options.real_clock = true;
    install_signal_handlers();
    watch_nodes(options, 1.0, 0.0, operator_signals(), [&](const NodesResult& r) {
      if (cli_.json) {
        std::cout << nodes_json(r).dump() << std::endl;
      } else {
        std::cout << fmt::format("--- {:.0f} s\n", r.listened_s);
        print_nodes(r);
        std::cout << std::flush;
      }
    });
    return kExitOk;
  }

  int list() const {
    const NodesResult r = list_nodes(commissioning_options(cli_), listen_s_);
    if (cli_.json) {
      std::cout << nodes_json(r).dump(2) << '\n';
    } else {
      print_nodes(r);
    }
    print_notes(r.notes);
    return kExitOk;
  }

  CommissioningCli cli_;
  bool watch_ = false, assign_ = false, rebind_ = false;
  double listen_s_ = kDefaultListenS;
  std::string esc_order_;
};

}  // namespace

std::unique_ptr<Command> make_nodes_command() { return std::make_unique<NodesCommand>(); }

}  // namespace axisbench::bench::cli
