// The operator's console: the live line fits 100 columns with units; to a pipe each
// status is a line of its own; a closed pipe stops the printing and nothing else.

#include <signal.h>
#include <unistd.h>

#include <cstdio>
#include <string>

#include <gtest/gtest.h>

#include "axisbench/record/recorder.hpp"

namespace axisbench::bench {
namespace {

SessionRow busy_row() {
  SessionRow r;
  r.t_s = 86399.99;
  r.state = SessionState::kClosedLoop;
  r.target_rad = -0.3499;
  r.est_angle_rad = -0.3498;
  r.meas_angle_rad = -0.3512;
  r.err_est_rad = -0.0101;
  r.u_cmd_nm = -1.5;
  r.imu_rate_hz = 1000;
  r.esc_rate_hz = 500;
  return r;
}

TEST(Console, StatusLineFitsOneHundredColumnsAndNamesItsUnits) {
  const std::string line = status_line_text(busy_row());
  EXPECT_LE(line.size(), 100u) << line;
  for (const char* unit : {"s ", " rad", " mrad", " N m", " Hz"})
    EXPECT_NE(line.find(unit), std::string::npos) << unit << " in " << line;
  EXPECT_NE(line.find("closed_loop"), std::string::npos);
}

struct Pipe {
  int read_fd = -1;
  std::FILE* write = nullptr;
  Pipe() {
    int fds[2];
    EXPECT_EQ(::pipe(fds), 0);
    read_fd = fds[0];
    write = ::fdopen(fds[1], "w");
  }
  ~Pipe() {
    if (write != nullptr) std::fclose(write);
    if (read_fd >= 0) ::close(read_fd);
  }
  std::string read_all() {
    std::fclose(write);
    write = nullptr;
    std::string text;
    char buffer[256];
    ssize_t n;
    while ((n = ::read(read_fd, buffer, sizeof buffer)) > 0)
      text.append(buffer, static_cast<std::size_t>(n));
    return text;
  }
};

TEST(Console, ToAPipeEveryStatusIsALine) {
  Pipe out, err;
  Console console(out.write, err.write);
  EXPECT_FALSE(console.redraws());
  console.status("one");
  console.event("! ", "an event");
  console.status("two");
  console.close();
  EXPECT_EQ(out.read_all(), "one\ntwo\n");
  EXPECT_EQ(err.read_all(), "! an event\n");
}

TEST(Console, AClosedPipeStopsThePrintingOnly) {
  const auto old = ::signal(SIGPIPE, SIG_IGN);  // the process's handler, as installed by the CLI
  Pipe out, err;
  ::close(out.read_fd);
  out.read_fd = -1;
  Console console(out.write, err.write);
  console.status("lost");
  EXPECT_FALSE(console.status_ok());
  console.status("never written");
  console.event("", "events still reach stderr");
  EXPECT_TRUE(console.events_ok());
  EXPECT_EQ(err.read_all(), "events still reach stderr\n");
  ::signal(SIGPIPE, old);
}

}  // namespace
}  // namespace axisbench::bench
