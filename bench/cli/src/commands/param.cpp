// `axisbench param`: a node's parameters (list, get, set, save, erase, restart).

#include <cmath>
#include <iostream>
#include <map>
#include <stdexcept>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "command.hpp"
#include "commissioning_command.hpp"
#include "console.hpp"

namespace axisbench::bench::cli {
namespace {

void print_param(const ParamEntry& e) {
  std::string line = e.index >= 0 ? fmt::format("{:>4}  ", e.index) : std::string();
  line += fmt::format("{:<24} {:<8} {}", e.name, type_name(e.value), format_value(e.value));
  if (e.default_value.tag != dronecan::ParamValue::Tag::kEmpty)
    line += fmt::format("  (default {})", format_value(e.default_value));
  if (e.min_value.tag != dronecan::NumericValue::Tag::kEmpty ||
      e.max_value.tag != dronecan::NumericValue::Tag::kEmpty) {
    line += fmt::format("  [{}, {}]", format_value(e.min_value), format_value(e.max_value));
  }
  std::cout << line << '\n';
}

// A parameter value as JSON: integers and reals as numbers (a real at its float's shortest
// decimal), booleans as booleans, strings as strings, an empty value as null.
nlohmann::json param_value_json(const dronecan::ParamValue& v) {
  using Tag = dronecan::ParamValue::Tag;
  switch (v.tag) {
    case Tag::kInteger:
      return v.integer_value;
    case Tag::kReal:
      return std::isfinite(v.real_value)
                 ? nlohmann::json(std::stod(fmt::format("{}", v.real_value)))
                 : nlohmann::json(nullptr);
    case Tag::kBoolean:
      return v.boolean_value != 0;
    case Tag::kString:
      return std::string(v.string_view());
    case Tag::kEmpty:
      break;
  }
  return nullptr;
}

nlohmann::json param_value_json(const dronecan::NumericValue& v) {
  if (v.tag == dronecan::NumericValue::Tag::kInteger) return v.integer_value;
  if (v.tag == dronecan::NumericValue::Tag::kReal)
    return param_value_json(dronecan::ParamValue::real(v.real_value));
  return nullptr;
}

class ParamCommand final : public Command {
 public:
  CLI::App& add_to(CLI::App& app) override {
    auto* param = app.add_subcommand(
        "param", "A node's parameters: list | get NAME | set NAME VALUE | save | erase | restart");
    add_commissioning_options(*param, cli_, "Print one JSON document");
    param->add_option("--node", node_, "Node ID")
        ->required()
        ->check(kDecimalInteger)
        ->check(CLI::Range(1, 127));
    param->add_option("ACTION", args_, "list | get NAME | set NAME VALUE | save | erase | restart")
        ->required();
    param->add_flag("--save", save_,
                    "With set: save (ExecuteOpcode save) once the node took the value; AM32 keeps "
                    "a set in RAM until then");
    param->add_flag("--force", force_,
                    "With set: allow FORMAT_VERSION, which makes AP_Periph erase every parameter "
                    "at its next boot");
    return *param;
  }

  int run() override {
    const ParamRequest request = parse_request();
    const ParamResult r = param_command(commissioning_options(cli_), request);
    print_notes(r.notes, "note: ");
    if (cli_.json) {
      print_json(r);
    } else {
      print_text(request, r);
    }
    if (r.status != CommissioningStatus::kOk) std::cerr << "param: " << r.message << '\n';
    return commissioning_exit(r.status);
  }

 private:
  // The action and its words, --save and --force checked against it.
  ParamRequest parse_request() const {
    static const std::map<std::string, std::pair<ParamAction, std::size_t>> kActions = {
        {"list", {ParamAction::kList, 1}},   {"get", {ParamAction::kGet, 2}},
        {"set", {ParamAction::kSet, 3}},     {"save", {ParamAction::kSave, 1}},
        {"erase", {ParamAction::kErase, 1}}, {"restart", {ParamAction::kRestart, 1}}};
    const auto it = args_.empty() ? kActions.end() : kActions.find(args_[0]);
    if (it == kActions.end()) {
      throw std::invalid_argument(fmt::format(
          "param: '{}' is not an action: list | get NAME | set NAME VALUE | save | erase | restart",
          args_.empty() ? "" : args_[0]));
    }
    if (args_.size() != it->second.second) {
      throw std::invalid_argument(
          fmt::format("param {} takes {}", args_[0],
                      it->second.second == 1 ? "nothing more"
                                             : (it->second.second == 2 ? "NAME" : "NAME VALUE")));
    }
    ParamRequest request;
    request.node_id = node_;
    request.action = it->second.first;
    if (args_.size() > 1) request.name = args_[1];
    if (args_.size() > 2) request.value = args_[2];
    if (save_ && request.action != ParamAction::kSet)
      throw std::invalid_argument("--save goes with param set (param save saves on its own)");
    request.save = save_;
    if (force_ && request.action != ParamAction::kSet)
      throw std::invalid_argument("--force goes with param set (of FORMAT_VERSION)");
    request.force = force_;
    return request;
  }

  void print_json(const ParamResult& r) const {
    nlohmann::json entries = nlohmann::json::array();
    for (const auto& e : r.entries) {
      entries.push_back({{"index", e.index},
                         {"name", e.name},
                         {"type", type_name(e.value)},
                         {"value", param_value_json(e.value)},
                         {"default", param_value_json(e.default_value)},
                         {"min", param_value_json(e.min_value)},
                         {"max", param_value_json(e.max_value)}});
    }
    std::cout << nlohmann::json{{"node", node_},
                                {"node_now", r.node_id},
                                {"notes", r.notes},
                                {"action", args_[0]},
                                {"ok", r.status == CommissioningStatus::kOk},
                                {"message", r.message},
                                {"parameters", entries},
                                {"counters", r.counters}}
                     .dump(2)
              << '\n';
  }

  static void print_text(const ParamRequest& request, const ParamResult& r) {
    if (request.action == ParamAction::kSet && r.before) {
      std::cout << fmt::format("{} was {}\n", request.name, format_value(r.before->value));
    }
    for (const auto& e : r.entries) print_param(e);
    if (r.status == CommissioningStatus::kOk && !r.message.empty()) std::cout << r.message << '\n';
  }

  CommissioningCli cli_;
  int node_ = 0;
  std::vector<std::string> args_;
  bool save_ = false, force_ = false;
};

}  // namespace

std::unique_ptr<Command> make_param_command() { return std::make_unique<ParamCommand>(); }

}  // namespace axisbench::bench::cli
