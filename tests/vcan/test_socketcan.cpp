// Real SocketCAN on vcan (run directly where the kernel has vcan, else inside the qemu VM
// stage, scripts/vcan-vm.sh; never registered with the host's CTest, never skipped):
// open/bind/filters, send and receive with kernel timestamps, error frames into counters and
// bus states, a flood into a rate-limited tx queue handled and counted, plant-emulator
// serving a bench node, and the interface checks (vcan accepted as virtual, a down
// or missing interface refused with the command that fixes it).
//
// Interfaces: $AXISBENCH_VCAN (default vcan0, plain), $AXISBENCH_VCAN_TBF (default vcan1,
// with `tc qdisc add dev vcan1 root tbf rate 100kbit burst 1600 limit 3000`) and
// $AXISBENCH_VCAN_DOWN (default vcan2, a vcan left down; scripts/vcan-tests.sh makes it). The
// plant-emulator binary is $AXISBENCH_PLANT_EMULATOR (default: plant-emulator on PATH).

#include <linux/can.h>
#include <linux/can/error.h>
#include <net/if.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <cstring>
#include <thread>

#include <gtest/gtest.h>

#include "axisbench/rigbus/bench_node.hpp"
#include "axisbench/transport/clock.hpp"
#include "axisbench/transport/socketcan.hpp"

namespace axisbench::transport {
namespace {

std::string env_or(const char* name, const char* fallback) {
  const char* v = std::getenv(name);
  return v != nullptr && *v != '\0' ? v : fallback;
}

const std::string kVcan = env_or("AXISBENCH_VCAN", "vcan0");
const std::string kVcanTbf = env_or("AXISBENCH_VCAN_TBF", "vcan1");
const std::string kVcanDown = env_or("AXISBENCH_VCAN_DOWN", "vcan2");

SocketCanParams params_for(const std::string& iface) {
  SocketCanParams p;
  p.interface = iface;
  return p;
}

can::CanFrame frame(std::uint32_t id, std::uint8_t dlc) {
  can::CanFrame f;
  f.id = id;
  f.dlc = dlc;
  for (std::uint8_t i = 0; i < dlc; ++i) f.data[i] = static_cast<std::uint8_t>(0xA0 + i);
  return f;
}

std::size_t receive_for(Transport& t, std::span<can::CanFrame> out,
                        std::chrono::milliseconds span) {
  std::size_t n = 0;
  const auto end = monotonic_us() + static_cast<std::uint64_t>(span.count()) * 1000u;
  while (n < out.size() && monotonic_us() < end) {
    if (t.wait_readable(std::chrono::microseconds(20000))) n += t.receive(out.subspan(n));
  }
  return n;
}

// A raw socket that writes frames with any can_id, error flag included (to fake error frames:
// vcan passes them on like any frame).
int raw_socket(const std::string& iface) {
  const int fd = ::socket(PF_CAN, SOCK_RAW, CAN_RAW);
  sockaddr_can addr{};
  addr.can_family = AF_CAN;
  addr.can_ifindex = static_cast<int>(if_nametoindex(iface.c_str()));
  // -1 when it cannot be bound (the caller asserts a socket): unbound, its writes would fail.
  if (fd >= 0 && ::bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0) {
    ::close(fd);
    return -1;
  }
  return fd;
}

TEST(SocketCan, SendAndReceiveWithKernelTimestamps) {
  SocketCanTransport a(params_for(kVcan)), b(params_for(kVcan));
  const std::uint64_t before = monotonic_us();
  ASSERT_EQ(a.send(frame(0x1ABCDE, 8)), TxStatus::kOk);
  ASSERT_EQ(a.send(frame(0x123, 3)), TxStatus::kOk);
  std::array<can::CanFrame, 4> out;
  ASSERT_EQ(receive_for(b, out, std::chrono::milliseconds(2000)), 2u);
  EXPECT_TRUE(can::same_content(out[0], frame(0x1ABCDE, 8)));
  EXPECT_EQ(out[1].id, 0x123u);
  EXPECT_EQ(out[1].dlc, 3);
  EXPECT_GE(out[0].timestamp_us + 1000, before);  // kernel stamp, on the monotonic clock
  EXPECT_LE(out[0].timestamp_us, monotonic_us() + 1000);
  EXPECT_EQ(a.counters().tx_frames, 2u);
  EXPECT_EQ(b.counters().rx_frames, 2u);
}

TEST(SocketCan, ReceiveFiltersKeepOnlyMatchingIds) {
  SocketCanTransport tx(params_for(kVcan));
  SocketCanParams p = params_for(kVcan);
  p.filters = {{0x00000300, 0x00000F00}};
  SocketCanTransport rx(p);
  tx.send(frame(0x100, 1));
  tx.send(frame(0x1300, 2));
  tx.send(frame(0x2200, 1));
  std::array<can::CanFrame, 4> out;
  ASSERT_EQ(receive_for(rx, out, std::chrono::milliseconds(500)), 1u);
  EXPECT_EQ(out[0].id, 0x1300u);
}

TEST(SocketCan, ErrorFramesBecomeCountersAndBusStates) {
  SocketCanTransport t(params_for(kVcan));
  const int fd = raw_socket(kVcan);
  ASSERT_GE(fd, 0);
  can_frame err{};
  err.can_id = CAN_ERR_FLAG | CAN_ERR_CRTL;
  err.can_dlc = CAN_ERR_DLC;
  err.data[1] = CAN_ERR_CRTL_TX_PASSIVE;
  ASSERT_EQ(::write(fd, &err, sizeof err), static_cast<ssize_t>(sizeof err));
  err.can_id = CAN_ERR_FLAG | CAN_ERR_BUSOFF;
  err.data[1] = 0;
  ASSERT_EQ(::write(fd, &err, sizeof err), static_cast<ssize_t>(sizeof err));
  std::array<can::CanFrame, 4> out;
  EXPECT_EQ(receive_for(t, out, std::chrono::milliseconds(500)), 0u);  // not data frames
  EXPECT_EQ(t.counters().error_frames, 2u);
  EXPECT_EQ(t.counters().error_passive_events, 1u);
  EXPECT_EQ(t.counters().bus_off_events, 1u);
  EXPECT_EQ(t.bus_state(), BusState::kBusOff);
  // Bus-off: sends are refused and counted, nothing blocks.
  EXPECT_EQ(t.send(frame(0x10, 1)), TxStatus::kBusOff);
  EXPECT_EQ(t.counters().tx_bus_off, 1u);
  err.can_id = CAN_ERR_FLAG | CAN_ERR_RESTARTED;
  ASSERT_EQ(::write(fd, &err, sizeof err), static_cast<ssize_t>(sizeof err));
  receive_for(t, out, std::chrono::milliseconds(300));
  EXPECT_EQ(t.bus_state(), BusState::kActive);
  EXPECT_EQ(t.counters().restarts, 1u);
  EXPECT_EQ(t.send(frame(0x10, 1)), TxStatus::kOk);
  ::close(fd);
}

TEST(SocketCan, FloodIntoARateLimitedQueueIsBoundedAndCounted) {
  SocketCanParams p = params_for(kVcanTbf);
  p.tx_retry_budget = std::chrono::microseconds(200);
  SocketCanTransport t(p);
  int ok = 0, full = 0;
  for (int i = 0; i < 2000; ++i) {
    const TxStatus s = t.send(frame(0x1000 + static_cast<std::uint32_t>(i), 8));
    if (s == TxStatus::kOk) ++ok;
    if (s == TxStatus::kQueueFull) ++full;
  }
  EXPECT_GT(full, 0) << "tbf on " << kVcanTbf << " never filled: is the qdisc set?";
  EXPECT_EQ(t.counters().tx_queue_full, static_cast<std::uint64_t>(full));
  EXPECT_EQ(t.counters().tx_frames, static_cast<std::uint64_t>(ok));
  EXPECT_EQ(ok + full, 2000);
  // Every refused send was retried within its budget and then given up (never blocking
  // indefinitely): the counts say so, no wall-clock figure is asserted.
  EXPECT_GT(t.counters().tx_retries, 0u);
}

TEST(SocketCan, MissingInterfaceSaysHowToBringOneUp) {
  try {
    SocketCanTransport t(params_for("vcan9"));
    FAIL();
  } catch (const CanInterfaceError& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("no such interface 'vcan9'"), std::string::npos) << what;
    EXPECT_NE(what.find("ip link add dev vcan9 type vcan"), std::string::npos) << what;
    EXPECT_NE(what.find("modprobe vcan"), std::string::npos) << what;
  }
}

TEST(SocketCanInterface, VcanIsAcceptedAsVirtualWithoutBitTiming) {
  const LinkReply r = query_link(kVcan);
  ASSERT_EQ(r.status, LinkReplyStatus::kLink) << std::strerror(r.error);
  EXPECT_EQ(r.info.kind, "vcan");
  EXPECT_TRUE(r.info.is_can());
  EXPECT_TRUE(r.info.up);
  EXPECT_FALSE(r.info.bitrate);
  EXPECT_EQ(r.info.malformed_attributes, 0u);
  // The bench's own requirements: 1 Mbit/s and a burst larger than vcan's txqueuelen (0).
  SocketCanParams p = params_for(kVcan);
  p.link.tx_burst_frames = 9;
  SocketCanTransport t(p);
  EXPECT_NE(t.link_check().summary.find(kVcan + ": virtual CAN (vcan), up"), std::string::npos)
      << t.link_check().summary;
  EXPECT_TRUE(t.link_check().warnings.empty());
  EXPECT_TRUE(t.link_check().bus_off_advice.empty());
}

TEST(SocketCanInterface, DownIsRefusedWithTheCommandThatBringsItUp) {
  const LinkReply r = query_link(kVcanDown);
  ASSERT_EQ(r.status, LinkReplyStatus::kLink)
      << kVcanDown << " missing: scripts/vcan-tests.sh creates it (a vcan left down)";
  ASSERT_FALSE(r.info.up) << kVcanDown << " is up: the test needs it down";
  try {
    SocketCanTransport t(params_for(kVcanDown));
    FAIL() << kVcanDown << " accepted while down";
  } catch (const CanInterfaceError& e) {
    EXPECT_EQ(std::string(e.what()), "virtual CAN interface '" + kVcanDown +
                                         "' is down; bring it up with: sudo ip link set up " +
                                         kVcanDown);
  }
}

TEST(SocketCan, PlantEmulatorServesABenchNode) {
  const std::string emulator = env_or("AXISBENCH_PLANT_EMULATOR", "plant-emulator");
  const pid_t child = fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    // Static nodes at the IDs the bench node below expects (20; 30 and 31): this test is about
    // the transport carrying a session's traffic, not about allocation (the VM's session tests
    // run the AP_Periph boards).
    execlp(emulator.c_str(), emulator.c_str(), "--can", kVcan.c_str(), "--duration", "30",
           "--quiet", "--set", "emulator.profile=static", "--set", "can.imu_unique_id=\"\"",
           "--set", "can.esc_unique_ids=[]", "--set", "can.esc_node_ids=[30, 31]",
           static_cast<char*>(nullptr));
    _exit(127);
  }
  SocketCanTransport bus(params_for(kVcan));
  rigbus::RigBusParams params;
  devices::ImuLink imu(devices::ImuAxisMapping{}, 0.005);
  rigbus::BenchNode node(params, bus, imu);
  const std::uint64_t start = monotonic_us();
  std::uint64_t next = start;
  // 4 s of a bench at 50 Hz: commands out, telemetry in.
  while (monotonic_us() < start + 4'000'000) {
    next += 20000;
    while (monotonic_us() < next) {
      if (bus.wait_readable(std::chrono::microseconds(2000))) node.poll(monotonic_us());
    }
    node.poll(monotonic_us());
    node.send_command({2000, 2000, 0, 0}, monotonic_us());
  }
  const std::uint64_t now = monotonic_us();
  kill(child, SIGTERM);
  int status = 0;
  waitpid(child, &status, 0);
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << "plant-emulator status " << status;
  // Rates are loose: under emulation the emulator's 1 ms ticker may lag.
  EXPECT_GT(node.counters().raw_imu, 200u);
  EXPECT_GT(node.imu_rate().rate_hz(now), 50.0);
  EXPECT_GT(node.esc(0).status.count(), 40u);
  EXPECT_GT(node.esc(1).status.count(), 40u);
  EXPECT_GT(node.esc(0).rpm, 0);  // it heard the commands
  EXPECT_EQ(node.rx_counters().bad_crc, 0u);
  EXPECT_EQ(node.counters().decode_errors, 0u);
}

}  // namespace
}  // namespace axisbench::transport
