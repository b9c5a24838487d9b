// The SocketCAN interface checks at the command line, on this machine's kernel: a
// session on `--can lo` or on a missing name is refused with the pre-arm exit status and the
// reason, before any session folder; can.bitrate out of range is refused as bad input; the
// busiest step's frame count the tx queue is checked against; a bus-off in a session on an
// interface with restart-ms 0 logs the command that restarts it. The netlink parser and the
// verdicts on recorded replies: tests/transport/test_can_link.cpp; on vcan: tests/vcan.

#include <filesystem>
#include <fstream>
#include <iostream>
#include <iterator>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "axisbench/cli/cli.hpp"
#include "axisbench/record/recorder.hpp"
#include "axisbench/session/bench_session.hpp"
#include "axisbench/session/session_budget.hpp"
#include "session_test_support.hpp"

namespace axisbench::bench {
namespace {

namespace fs = std::filesystem;

struct CliResult {
  int code = -1;
  std::string err;
};

// Runs `axisbench ARGS...` in this process, capturing std::cerr.
CliResult cli(std::vector<std::string> args) {
  args.insert(args.begin(), "axisbench");
  std::vector<char*> argv;
  for (auto& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  std::ostringstream err;
  auto* old_err = std::cerr.rdbuf(err.rdbuf());
  CliResult r;
  try {
    r.code = run_cli(static_cast<int>(args.size()), argv.data());
  } catch (...) {
    std::cerr.rdbuf(old_err);
    throw;
  }
  std::cerr.rdbuf(old_err);
  r.err = err.str();
  return r;
}

TEST(CanInterface, ASessionOnANonCanInterfaceIsRefusedBeforeItsFolder) {
  for (const std::string command : {"run", "calibrate"}) {
    const fs::path out = testing::fresh_dir("can_interface_lo_" + command);
    const auto r = cli({command, "--can", "lo", "--out", out.string(), "--quiet"});
    EXPECT_EQ(r.code, kExitPreArm) << command << ": " << r.err;
    EXPECT_NE(r.err.find("'lo' is not a CAN interface"), std::string::npos) << r.err;
    EXPECT_FALSE(fs::exists(out)) << "a session folder was created for a refused interface";
  }
}

TEST(CanInterface, AMissingInterfaceIsRefusedWithHowToBringOneUp) {
  const fs::path out = testing::fresh_dir("can_interface_missing");
  const auto r = cli({"run", "--can", "axb-none0", "--arm", "--out", out.string(), "--quiet"});
  EXPECT_EQ(r.code, kExitPreArm) << r.err;
  EXPECT_NE(r.err.find("no such interface 'axb-none0'"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("sudo ip link add dev axb-none0 type vcan"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(out));
}

TEST(CanInterface, BitrateOutOfRangeIsBadInputNamingTheKey) {
  const fs::path out = testing::fresh_dir("can_interface_bitrate");
  const auto r =
      cli({"run", "--can", "lo", "--set", "can.bitrate=2000000", "--out", out.string(), "--quiet"});
  EXPECT_EQ(r.code, kExitConfig) << r.err;
  EXPECT_NE(r.err.find("can.bitrate"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("1000000"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(out));
}

TEST(CanInterface, TheBusiestStepCountsEveryFrameTheBenchMayQueue) {
  Config c;  // two ESCs at indices 0, 1: a RawCommand of 4 bytes, one frame
  TxBurst b = busiest_step_tx_burst(c);
  EXPECT_EQ(b.frames, 9u);
  EXPECT_EQ(b.detail,
            "RawCommand 1, NodeStatus 1, ArmingStatus 1, SafetyState 1, GetNodeInfo requests 2, "
            "Allocation answer 3");
  // Index 4: five 14-bit commands, 9 bytes: a two-frame transfer (9 + 2 CRC bytes, 7 a frame).
  c.can.esc_indices = {0, 4};
  c.can.allocator = false;
  b = busiest_step_tx_burst(c);
  EXPECT_EQ(b.frames, 2u + 1 + 1 + 1 + 2);
  EXPECT_EQ(b.detail.find("Allocation"), std::string::npos) << b.detail;
  EXPECT_EQ(b.detail.rfind("RawCommand 2, ", 0), 0u) << b.detail;
}

// What a controller's bus-off error frame does to SocketCanTransport, from `from_us` on: one
// bus_off_events, the state bus-off, every send refused as kBusOff; named can0. The frames
// before it go to the built-in emulator's bus.
class BusOffTransport final : public transport::Transport {
 public:
  BusOffTransport(transport::Transport& inner, LoopClock& clock, std::uint64_t from_us)
      : inner_(inner), clock_(clock), from_us_(from_us) {}
  transport::TxStatus send(const can::CanFrame& f) override {
    if (!off()) return inner_.send(f);
    ++counters_.tx_bus_off;
    return transport::TxStatus::kBusOff;
  }
  std::size_t receive(std::span<can::CanFrame> out) override {
    if (off()) counters_.bus_off_events = 1;
    return inner_.receive(out);
  }
  bool wait_readable(std::chrono::microseconds t) override { return inner_.wait_readable(t); }
  const transport::TransportCounters& counters() const override { return counters_; }
  transport::BusState bus_state() const override {
    return counters_.bus_off_events > 0 ? transport::BusState::kBusOff
                                        : transport::BusState::kActive;
  }
  const std::string& name() const override { return name_; }

 private:
  bool off() const { return clock_.now_us() >= from_us_; }
  transport::Transport& inner_;
  LoopClock& clock_;
  std::uint64_t from_us_;
  transport::TransportCounters counters_;
  std::string name_ = "can0";
};

// The built-in emulator behind a can0 whose check found restart-ms 0.
class BusOffRig final : public RigConnection {
 public:
  BusOffRig(std::unique_ptr<RigConnection> inner, LoopClock& clock, std::uint64_t from_us)
      : inner_(std::move(inner)), bus_(inner_->bus(), clock, from_us) {
    transport::LinkReply reply;
    reply.status = transport::LinkReplyStatus::kLink;
    reply.info.name = "can0";
    reply.info.link_type = 280;  // ARPHRD_CAN
    reply.info.up = reply.info.running = true;
    reply.info.kind = "can";
    reply.info.bitrate = 1'000'000;
    reply.info.sample_point = 875;
    reply.info.restart_ms = 0;
    reply.info.txqueuelen = 10;
    check_ = transport::check_can_link(reply, "can0", {});
  }
  transport::Transport& bus() override { return bus_; }
  bool has_truth() const override { return true; }
  Truth truth() const override { return inner_->truth(); }
  void start(std::uint64_t now_us) override { inner_->start(now_us); }
  void stop() override { inner_->stop(); }
  std::string description() const override { return "SocketCAN can0 (bus-off)"; }
  const transport::CanLinkVerdict* interface_check() const override { return &check_; }

 private:
  std::unique_ptr<RigConnection> inner_;
  BusOffTransport bus_;
  transport::CanLinkVerdict check_;
};

TEST(CanInterface, ABusOffWithRestartMsZeroLogsTheCommandThatRestartsIt) {
  Config config;
  VirtualLoopClock clock;
  BusOffRig rig(make_builtin_rig(config, {}, clock), clock, clock.now_us() + 6'000'000);
  ASSERT_EQ(rig.interface_check()->warnings.size(), 1u);  // restart-ms 0, at pre-arm
  const fs::path dir = testing::fresh_dir("can_interface_bus_off");
  fs::create_directories(dir);
  RecorderOptions ro;
  ro.dir = dir;
  ro.motor_count = 2;
  ro.with_truth = true;
  ro.status_line = false;
  SessionResult result;
  {
    Recorder recorder(ro);
    SessionPlan plan;
    plan.config = config;
    plan.profile_spec = "hold:value=0";
    plan.duration_s = 10.0;
    plan.armed = true;
    BenchSession session(plan, clock, rig, &recorder, nullptr);
    result = session.run();
    recorder.stop();
  }
  // The armed session aborts on the refused RawCommands (the tx failure monitor) ...
  ASSERT_EQ(result.outcome, SessionOutcome::kAborted) << result.reason;
  EXPECT_NE(result.reason.find("bus bus-off"), std::string::npos) << result.reason;
  // ... and its log says, at the bus-off, how to bring the controller back.
  std::ifstream in(dir / "session.log");
  const std::string log(std::istreambuf_iterator<char>(in), {});
  EXPECT_NE(log.find("CAN bus-off on can0: restart-ms is 0 on can0: it stays bus-off until "
                     "restarted: sudo ip link set can0 type can restart"),
            std::string::npos)
      << log;
  EXPECT_NE(log.find("CAN bus-off on can0: to have can0 restart by itself after a bus-off: "
                     "sudo ip link set can0 down; sudo ip link set can0 up type can bitrate "
                     "1000000 restart-ms 100"),
            std::string::npos)
      << log;
}

}  // namespace
}  // namespace axisbench::bench
