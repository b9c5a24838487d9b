#include "axisbench/session/rig_connection.hpp"

#include <chrono>

#include <nlohmann/json.hpp>

#include "axisbench/config/emulator_config.hpp"
#include "axisbench/platform/threads.hpp"
#include "axisbench/session/session_budget.hpp"
#include "axisbench/transport/socketcan.hpp"

namespace axisbench::bench {

nlohmann::json RigConnection::counters_json() const { return nlohmann::json::object(); }

namespace {

class SocketCanRig final : public RigConnection {
 public:
  SocketCanRig(const Config& config, const std::string& iface) {
    transport::SocketCanParams p;
    p.interface = iface;
    p.tx_retry_budget =
        std::chrono::microseconds(static_cast<std::int64_t>(config.can.tx_retry_budget_s * 1e6));
    p.link.bitrate = static_cast<std::uint32_t>(config.can.bitrate);
    p.link.bitrate_min = static_cast<std::uint32_t>(kCanBitrateMin);
    p.link.bitrate_max = static_cast<std::uint32_t>(kCanBitrateMax);
    const TxBurst burst = busiest_step_tx_burst(config);
    p.link.tx_burst_frames = burst.frames;
    p.link.tx_burst_detail = burst.detail;
    transport_ = std::make_unique<transport::SocketCanTransport>(p);
  }
  const transport::CanLinkVerdict* interface_check() const override {
    return &transport_->link_check();
  }
  transport::Transport& bus() override { return *transport_; }
  void start(std::uint64_t) override {}
  void stop() override {}
  std::string description() const override { return "SocketCAN " + transport_->name(); }

 private:
  std::unique_ptr<transport::SocketCanTransport> transport_;
};

class BuiltInRig final : public RigConnection {
 public:
  BuiltInRig(const Config& config, const std::vector<emulator::FaultSpec>& faults, LoopClock& clock)
      : clock_(clock),
        bus_(transport::InProcessBusParams{}, [&clock] { return clock.now_us(); }),
        bench_end_(bus_.endpoint("bench")),
        rig_end_(bus_.endpoint("rig")),
        rig_params_(rig_params(config)),
        plant_faults_(emulator::apply_faults(faults, rig_params_)),
        rig_(rig_params_, imu_params(config), static_cast<std::uint64_t>(config.session.seed),
             plant_faults_.gyro_noise_factor),
        bus_params_(rig_bus_params(config)),
        emulator_options_(emulator_options(config)),
        seed_(static_cast<std::uint64_t>(config.session.seed)) {
    // Saved node parameters last as long as this emulator, over its sessions; with
    // emulator.state_file also across processes (`axisbench param ... save`, then `run`), and
    // the boards stay powered between the commands as a rig's do: each keeps its node ID, its
    // uptime and its RAM, and asks for an ID only at a boot (RestartNode, power-cycle@T).
    if (!config.emulator.state_file.empty()) {
      param_store_ = emulator::NodeParamStore(config.emulator.state_file);
      emulator_options_.keep_powered = true;
    }
    emulator_options_.store = &param_store_;
    // As over CAN, the rig rests on its lock until the motors are nearly up to the base thrust.
    rig_.set_auto_hold(config.rig.lock_release_fraction * config.mixer.base_thrust_n);
  }
  ~BuiltInRig() override { stop(); }

  transport::Transport& bus() override { return *bench_end_; }
  bool has_truth() const override { return true; }
  Truth truth() const override {
    return {truth_angle_.load(std::memory_order_relaxed),
            truth_dist_.load(std::memory_order_relaxed),
            truth_bias_.load(std::memory_order_relaxed)};
  }

  void start(std::uint64_t now_us) override {
    // The boards' uptime runs on between commands (and processes) in wall-clock time.
    emulator_options_.wall_clock_us =
        static_cast<std::uint64_t>(std::chrono::duration_cast<std::chrono::microseconds>(
                                       std::chrono::system_clock::now().time_since_epoch())
                                       .count());
    nodes_ = std::make_unique<emulator::EmulatedRigNodes>(
        rig_, bus_params_, *rig_end_, plant_faults_.bus, seed_, now_us, emulator_options_);
    if (clock_.set_on_tick([this](std::uint64_t t) { step(t); })) return;
    running_ = true;
    // Not the loop: SCHED_OTHER, off the loop's CPU, whether or not --rt came first.
    thread_ = HelperThread("ab-emulator", [this, now_us] {
      std::uint64_t next = now_us;
      while (running_.load(std::memory_order_relaxed)) {
        next += 1000;
        transport::sleep_until_us(next);
        step(transport::monotonic_us());
      }
    });
  }

  void stop() override {
    running_ = false;
    if (thread_.joinable()) thread_.join();
    clock_.set_on_tick({});
  }

  std::string description() const override { return "built-in emulator (in-process bus)"; }

  nlohmann::json counters_json() const override {
    if (!nodes_) return nlohmann::json::object();
    const auto& c = nodes_->counters();
    return {{"commands", c.commands},
            {"command_timeouts", c.command_timeouts},
            {"raw_imu", c.raw_imu},
            {"esc_status", c.esc_status},
            {"node_status", c.node_status},
            {"frames_sent", c.frames_sent},
            {"tx_failures", c.tx_failures},
            {"injected_drops", c.injected_drops},
            {"injected_bad_crc", c.injected_bad_crc},
            {"rx_rejected", nodes_->rx_counters().rejected()},
            {"boards_restored", c.restored},
            {"allocation_quirk_responses", c.allocation_quirk_responses}};
  }

 private:
  void step(std::uint64_t now_us) {
    nodes_->step(now_us);
    truth_angle_.store(rig_.state().angle_rad, std::memory_order_relaxed);
    truth_dist_.store(rig_.torques().disturbance_nm, std::memory_order_relaxed);
    truth_bias_.store(rig_.imu().bias_about_axis(), std::memory_order_relaxed);
  }

  LoopClock& clock_;
  transport::InProcessBus bus_;
  std::unique_ptr<transport::Transport> bench_end_, rig_end_;
  emulator::RigParams rig_params_;
  emulator::PlantFaults plant_faults_;
  emulator::EmulatedRig rig_;
  rigbus::RigBusParams bus_params_;
  emulator::NodeParamStore param_store_;
  emulator::EmulatorOptions emulator_options_;
  std::uint64_t seed_;
  std::unique_ptr<emulator::EmulatedRigNodes> nodes_;
  std::atomic<bool> running_{false};
  HelperThread thread_;
  std::atomic<double> truth_angle_{0.0}, truth_dist_{0.0}, truth_bias_{0.0};
};

// The bench alone on an in-process bus: nothing answers and no other thread runs behind it, so
// a session against it measures the loop's own cost and timing (scripts/loop-timing.sh). Every
// frame the loop sends takes its wire time (a backlog is refused and counted as on the built-in
// bus) and reaches no one.
class LoopbackRig final : public RigConnection {
 public:
  explicit LoopbackRig(LoopClock& clock)
      : bus_(transport::InProcessBusParams{}, [&clock] { return clock.now_us(); }),
        bench_end_(bus_.endpoint("bench")) {}
  transport::Transport& bus() override { return *bench_end_; }
  bool has_rig() const override { return false; }
  void start(std::uint64_t) override {}
  void stop() override {}
  std::string description() const override {
    return "loopback in-process bus (no rig, no emulator: a dry run, zero commands)";
  }

 private:
  transport::InProcessBus bus_;
  std::unique_ptr<transport::Transport> bench_end_;
};

}  // namespace

std::unique_ptr<RigConnection> make_loopback_rig(LoopClock& clock) {
  return std::make_unique<LoopbackRig>(clock);
}

std::unique_ptr<RigConnection> make_socketcan_rig(const Config& config, const std::string& iface) {
  return std::make_unique<SocketCanRig>(config, iface);
}

std::unique_ptr<RigConnection> make_builtin_rig(const Config& config,
                                                const std::vector<emulator::FaultSpec>& faults,
                                                LoopClock& clock) {
  return std::make_unique<BuiltInRig>(config, faults, clock);
}

}  // namespace axisbench::bench
