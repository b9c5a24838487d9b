#pragma once
// What `run` talks to: always a CAN transport, behind which is either a rig (or plant-emulator)
// on a SocketCAN interface, or the built-in emulator on an in-process bus, or nothing (the
// loopback rig). The built-in emulator runs on its own thread at 1 kHz on the real clock (a
// HelperThread, threads.hpp: SCHED_OTHER, never on the loop's CPU), or, on the virtual clock, at
// every tick of the loop's sleep. It also exposes the truth (true angle, true disturbance).

#include <atomic>
#include <memory>
#include <string>
#include <thread>

#include "axisbench/config/config.hpp"
#include "axisbench/emulator/rig_nodes.hpp"
#include "axisbench/session/loop_clock.hpp"
#include "axisbench/transport/can_link.hpp"
#include "axisbench/transport/inprocess_bus.hpp"

namespace axisbench::bench {

struct Truth {
  double angle_rad = 0.0;
  double disturbance_nm = 0.0;
  double gyro_bias_rad_s = 0.0;  ///< the emulated gyro's bias about the axis now
};

class RigConnection {
 public:
  virtual ~RigConnection() = default;
  virtual transport::Transport& bus() = 0;
  virtual bool has_truth() const { return false; }
  /// False when nothing is behind the bus (the loopback rig): the session skips the checks
  /// and runs dry (idle) to its end.
  virtual bool has_rig() const { return true; }
  virtual Truth truth() const { return {}; }
  /// Starts whatever runs behind the bus, at loop time `now_us` (session time zero).
  virtual void start(std::uint64_t now_us) = 0;
  virtual void stop() = 0;
  virtual std::string description() const = 0;
  /// Counters of whatever runs behind the bus, for session.json (empty for a real rig).
  virtual nlohmann::json counters_json() const;
  /// What the SocketCAN interface check found when the rig opened (its summary, warnings for
  /// pre-arm, what to say in a bus-off); nullptr for the in-process rigs.
  virtual const transport::CanLinkVerdict* interface_check() const { return nullptr; }
};

/// The rig on a SocketCAN interface, checked first (can_link.hpp: exists, up, CAN, bitrate
/// can.bitrate; txqueuelen against busiest_step_tx_burst()). Throws
/// transport::CanInterfaceError with the `ip link` command that fixes the interface, or
/// std::runtime_error when the kernel has no CAN support.
std::unique_ptr<RigConnection> make_socketcan_rig(const Config& config, const std::string& iface);

/// `--can` name of the loopback rig.
inline constexpr const char* kLoopbackInterface = "loopback";

/// The bench alone on an in-process bus (no rig, no emulator, no thread behind it): what the loop
/// costs and how late it wakes with nothing else in the process (scripts/loop-timing.sh).
std::unique_ptr<RigConnection> make_loopback_rig(LoopClock& clock);

/// The built-in emulator on an in-process bus, with `faults` (torque and bus faults). On a
/// virtual clock it installs itself as the clock's tick hook.
std::unique_ptr<RigConnection> make_builtin_rig(const Config& config,
                                                const std::vector<emulator::FaultSpec>& faults,
                                                LoopClock& clock);

}  // namespace axisbench::bench
