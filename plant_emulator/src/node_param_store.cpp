// The emulated nodes' saved parameters and power records (NodeParamStore, rig_nodes.hpp).

#include <algorithm>
#include <cctype>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <stdexcept>

#include "axisbench/emulator/rig_nodes.hpp"

namespace axisbench::emulator {
namespace {

std::string hex(const dronecan::UniqueId& id) {
  std::string out;
  char b[3];
  for (auto v : id) {
    std::snprintf(b, sizeof b, "%02x", static_cast<unsigned>(v));
    out += b;
  }
  return out;
}

}  // namespace

NodeParamStore::NodeParamStore(std::string path) : path_(std::move(path)) {
  std::ifstream in(path_);
  if (!in) return;  // first run: created on the first save
  std::string line;
  int number = 0;
  while (std::getline(in, line)) {
    ++number;
    if (line.empty() || line[0] == '#') continue;
    std::istringstream fields(line);
    std::string uid, name, value, extra;
    fields >> uid >> name >> value;
    const bool hex_ok = uid.size() == 32 && std::all_of(uid.begin(), uid.end(), [](char c) {
                          return std::isxdigit(static_cast<unsigned char>(c)) != 0;
                        });
    std::size_t used = 0;
    std::int64_t v = 0;
    bool number_ok = false;
    try {
      v = std::stoll(value, &used);
      number_ok = used == value.size();
    } catch (const std::exception&) {
      number_ok = false;
    }
    if (!hex_ok || name.empty() || !number_ok || (fields >> extra)) {
      throw std::runtime_error("emulator state file '" + path_ + "' line " +
                               std::to_string(number) +
                               ": expected '<32 hex digits> <NAME> <integer>', got '" + line + "'");
    }
    std::transform(uid.begin(), uid.end(), uid.begin(),
                   [](char c) { return static_cast<char>(std::tolower(c)); });
    values_[uid + " " + name] = v;
  }
}

std::optional<std::int64_t> NodeParamStore::get(const dronecan::UniqueId& node,
                                                std::string_view name) const {
  const auto it = values_.find(hex(node) + " " + std::string(name));
  if (it == values_.end()) return std::nullopt;
  return it->second;
}

void NodeParamStore::set(const dronecan::UniqueId& node, std::string_view name,
                         std::int64_t value) {
  values_[hex(node) + " " + std::string(name)] = value;
  write();
}

void NodeParamStore::set_all(const dronecan::UniqueId& node,
                             std::span<const std::pair<std::string, std::int64_t>> values) {
  const std::string prefix = hex(node) + " ";
  bool changed = false;
  for (const auto& [name, value] : values) {
    auto [it, inserted] = values_.try_emplace(prefix + name, value);
    if (!inserted && it->second != value) {
      it->second = value;
      changed = true;
    }
    changed = changed || inserted;
  }
  if (changed) write();
}

void NodeParamStore::erase_parameters(const dronecan::UniqueId& node) {
  const std::string prefix = hex(node) + " ";
  for (auto it = values_.lower_bound(prefix);
       it != values_.end() && it->first.compare(0, prefix.size(), prefix) == 0;) {
    if (is_power_record(std::string_view(it->first).substr(prefix.size()))) {
      ++it;
    } else {
      it = values_.erase(it);
    }
  }
  write();
}

bool NodeParamStore::is_power_record(std::string_view name) noexcept {
  return !name.empty() && std::islower(static_cast<unsigned char>(name[0])) != 0;
}

void NodeParamStore::write() const {
  if (path_.empty()) return;
  std::ofstream out(path_, std::ios::trunc);
  out << "# axisbench plant emulator: saved parameters of the emulated nodes\n"
         "# <unique ID> <parameter> <value>\n";
  for (const auto& [key, value] : values_) out << key << ' ' << value << '\n';
  if (!out) throw std::runtime_error("emulator state file '" + path_ + "': cannot be written");
}

}  // namespace axisbench::emulator
