#pragma once
// Helpers for whole-session tests: run `axisbench run` in-process on the virtual clock into a
// temporary folder and read its files back.

#include <cstdint>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <memory>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "axisbench/cli/cli.hpp"
#include "axisbench/procedures/session_runner.hpp"
#include "axisbench/session/loop_clock.hpp"
#include "axisbench/session/rig_connection.hpp"

namespace axisbench::bench::testing {

struct CsvTable {
  std::vector<std::string> header;
  std::vector<std::vector<std::string>> rows;
  int column(const std::string& name) const {
    for (std::size_t i = 0; i < header.size(); ++i) {
      if (header[i] == name) return static_cast<int>(i);
    }
    return -1;
  }
  double number(std::size_t row, const std::string& name) const {
    return std::stod(rows[row][static_cast<std::size_t>(column(name))]);
  }
  const std::string& text(std::size_t row, const std::string& name) const {
    return rows[row][static_cast<std::size_t>(column(name))];
  }
};

/// Parses a CSV; every row must have as many fields as the header (a torn last line fails).
inline CsvTable read_csv(const std::filesystem::path& path, bool allow_torn_last_line = false) {
  CsvTable t;
  std::ifstream in(path);
  std::string line;
  auto split = [](const std::string& l) {
    std::vector<std::string> out;
    std::stringstream ss(l);
    std::string field;
    while (std::getline(ss, field, ',')) out.push_back(field);
    return out;
  };
  if (std::getline(in, line)) t.header = split(line);
  std::vector<std::string> lines;
  while (std::getline(in, line)) lines.push_back(line);
  for (std::size_t i = 0; i < lines.size(); ++i) {
    auto fields = split(lines[i]);
    if (fields.size() != t.header.size()) {
      if (allow_torn_last_line && i + 1 == lines.size()) break;
      throw std::runtime_error(path.string() + ": row " + std::to_string(i + 2) + " has " +
                               std::to_string(fields.size()) + " fields");
    }
    t.rows.push_back(std::move(fields));
  }
  return t;
}

inline nlohmann::json read_json(const std::filesystem::path& path) {
  std::ifstream in(path);
  return nlohmann::json::parse(in);
}

struct SessionFiles {
  int exit_code = -1;
  std::filesystem::path dir;
  nlohmann::json json;
  CsvTable csv;
};

inline std::filesystem::path fresh_dir(const std::string& name) {
  const auto dir = std::filesystem::temp_directory_path() / ("axisbench_test_" + name);
  std::filesystem::remove_all(dir);
  return dir;
}

/// The emulated rig on the `static` profile (configured node IDs, no allocation, ESCs that spin
/// on any RawCommand) instead of the default AP_Periph boards: the default role bindings are
/// those boards' unique IDs, with both ESCs on the ESC board's node, so they go too. Only for a
/// test whose subject needs the static nodes; say why at the call.
inline std::vector<std::string> static_nodes(std::vector<std::string> more = {}) {
  std::vector<std::string> o{"emulator.profile=static", "can.imu_unique_id=\"\"",
                             "can.esc_unique_ids=[]", "can.esc_node_ids=[30, 31]"};
  o.insert(o.end(), more.begin(), more.end());
  return o;
}
inline void use_static_nodes(Config& config) {
  for (const auto& s : static_nodes()) apply_override(config, s);
}

/// A fresh session folder `name` (made here) and recorder options writing into it, without the
/// console's status line.
inline RecorderOptions quiet_recorder_options(const std::string& name) {
  RecorderOptions ro;
  ro.dir = fresh_dir(name);
  std::filesystem::create_directories(ro.dir);
  ro.status_line = false;
  return ro;
}

/// Runs a built-in-emulator session on the virtual clock.
inline SessionFiles run_virtual(const std::string& name, const std::string& profile,
                                double duration, std::vector<std::string> faults = {},
                                std::vector<std::string> overrides = {}) {
  RunOptions o;
  for (const auto& s : overrides) apply_override(o.config, s);
  o.config.session.calibration_file = (fresh_dir(name + "_cal") / "none.json").string();
  o.profile_spec = profile;
  o.duration_s = duration;
  o.faults = std::move(faults);
  o.virtual_clock = true;
  o.quiet = true;
  o.out_dir = fresh_dir(name).string();
  static OperatorSignals no_signals;
  SessionFiles f;
  f.exit_code = exit_status(run_session(o, no_signals));
  f.dir = o.out_dir;
  f.json = read_json(f.dir / "session.json");
  f.csv = read_csv(f.dir / "session.csv");
  return f;
}

// A transport that refuses every send from a given time on (a bus that went away).
class FailingTransport final : public transport::Transport {
 public:
  FailingTransport(transport::Transport& inner, LoopClock& clock, std::uint64_t fail_from_us)
      : inner_(inner), clock_(clock), fail_from_us_(fail_from_us) {}
  transport::TxStatus send(const can::CanFrame& f) override {
    if (clock_.now_us() >= fail_from_us_) {
      ++counters_.tx_queue_full;
      return transport::TxStatus::kQueueFull;
    }
    return inner_.send(f);
  }
  std::size_t receive(std::span<can::CanFrame> out) override { return inner_.receive(out); }
  bool wait_readable(std::chrono::microseconds t) override { return inner_.wait_readable(t); }
  const transport::TransportCounters& counters() const override { return counters_; }
  transport::BusState bus_state() const override { return transport::BusState::kActive; }
  const std::string& name() const override { return inner_.name(); }

 private:
  transport::Transport& inner_;
  LoopClock& clock_;
  std::uint64_t fail_from_us_;
  transport::TransportCounters counters_;
};

// The rig `inner` with its bus seen through a `Bus`, a transport built over inner's bus as
// Bus(inner->bus(), args...); everything else is inner's.
template <class Bus>
class RigOverBus final : public RigConnection {
 public:
  template <class... Args>
  explicit RigOverBus(std::unique_ptr<RigConnection> inner, Args&&... args)
      : inner_(std::move(inner)), bus_(inner_->bus(), std::forward<Args>(args)...) {}
  transport::Transport& bus() override { return bus_; }
  const Bus& wrapped_bus() const { return bus_; }
  bool has_truth() const override { return inner_->has_truth(); }
  bool has_rig() const override { return inner_->has_rig(); }
  Truth truth() const override { return inner_->truth(); }
  void start(std::uint64_t now_us) override { inner_->start(now_us); }
  void stop() override { inner_->stop(); }
  std::string description() const override { return inner_->description(); }
  nlohmann::json counters_json() const override { return inner_->counters_json(); }
  const transport::CanLinkVerdict* interface_check() const override {
    return inner_->interface_check();
  }

 private:
  std::unique_ptr<RigConnection> inner_;
  Bus bus_;
};

/// A rig whose bus refuses every send from loop time `fail_from_us` on.
using FailingRig = RigOverBus<FailingTransport>;

// The steps of a stalled or starved loop, for a VirtualLoopClock: from session time `at_s` on
// (only once when `once`), every control step takes `compute_us` of virtual time. Session time
// is counted from `start_us` (the clock's start, where the session starts).
class StallingSteps final : public StepTime {
 public:
  StallingSteps(double at_s, std::uint64_t compute_us, bool once = false,
                std::uint64_t start_us = VirtualLoopClock::kStartUs)
      : start_us_(start_us), at_s_(at_s), compute_us_(compute_us), once_(once) {}

  std::uint64_t step_us(std::uint64_t wake_us) override {
    if (static_cast<double>(wake_us - start_us_) * 1e-6 < at_s_) return 0;
    if (once_) at_s_ = 1e300;
    return compute_us_;
  }

 private:
  std::uint64_t start_us_;
  double at_s_;
  std::uint64_t compute_us_;
  bool once_;
};

}  // namespace axisbench::bench::testing
