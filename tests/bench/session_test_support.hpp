#pragma once
// Helpers for whole-session tests: run `axisbench run` in-process on the virtual clock into a
// temporary folder and read its files back.

#include <cstdint>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <sstream>
#include <string>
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

class FailingRig final : public RigConnection {
 public:
  FailingRig(std::unique_ptr<RigConnection> inner, LoopClock& clock, std::uint64_t fail_from_us)
      : inner_(std::move(inner)), failing_(inner_->bus(), clock, fail_from_us) {}
  transport::Transport& bus() override { return failing_; }
  bool has_truth() const override { return true; }
  Truth truth() const override { return inner_->truth(); }
  void start(std::uint64_t now_us) override { inner_->start(now_us); }
  void stop() override { inner_->stop(); }
  std::string description() const override { return "failing bus"; }

 private:
  std::unique_ptr<RigConnection> inner_;
  FailingTransport failing_;
};

// The clock of a stalled or starved loop: from session time `at_s` on (only once when
// `once`), every control step takes `compute_us` of virtual time. The session runs on this
// clock, the target (its bus and emulator) on `inner`, which this clock drives: the first
// reading after each sleep_until is the wake-up time (the step's start), and the next one finds
// `compute_us` spent, as a real clock read at the end of a step that long would. Session time
// is counted from `inner`'s time at construction (the session starts there).
class StallingClock final : public LoopClock {
 public:
  StallingClock(VirtualLoopClock& inner, double at_s, std::uint64_t compute_us, bool once = false)
      : inner_(inner), t0_us_(inner.now_us()), at_s_(at_s), compute_us_(compute_us), once_(once) {}

  std::uint64_t now_us() override {
    const std::uint64_t now = inner_.now_us();
    if (reads_since_wake_ < 0) return now;
    if (reads_since_wake_++ == 0) return now;  // the step's start
    reads_since_wake_ = -1;
    if (static_cast<double>(now - t0_us_) * 1e-6 >= at_s_) {
      inner_.spend(compute_us_);
      if (once_) at_s_ = 1e300;
    }
    return inner_.now_us();
  }
  std::uint64_t sleep_until(std::uint64_t t_us) override {
    reads_since_wake_ = 1;  // what this returns is the first reading: the wake-up time
    return inner_.sleep_until(t_us);
  }
  bool is_virtual() const override { return true; }
  bool set_on_tick(std::function<void(std::uint64_t)> hook) override {
    return inner_.set_on_tick(std::move(hook));
  }

 private:
  VirtualLoopClock& inner_;
  std::uint64_t t0_us_;
  double at_s_;
  std::uint64_t compute_us_;
  bool once_;
  int reads_since_wake_ = -1;  ///< -1: not in a step
};

}  // namespace axisbench::bench::testing
