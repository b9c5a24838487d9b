#include "axisbench/platform/interface_lock.hpp"

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <stdexcept>
#include <string>

namespace axisbench::bench {

std::filesystem::path interface_lock_dir() {
  if (::access("/run/lock", W_OK) == 0) return "/run/lock";
  if (const char* dir = std::getenv("XDG_RUNTIME_DIR"); dir != nullptr && *dir != '\0') return dir;
  return "/tmp";
}

namespace {

std::string read_holder(int fd) {
  char buffer[256] = {};
  const ssize_t n = ::pread(fd, buffer, sizeof buffer - 1, 0);
  if (n <= 0) return "another process (no details in the lock file)";
  std::string text(buffer, static_cast<std::size_t>(n));
  while (!text.empty() && (text.back() == '\n' || text.back() == ' ')) text.pop_back();
  return text;
}

}  // namespace

InterfaceLock::InterfaceLock(const std::string& interface, const std::string& purpose,
                             const std::filesystem::path& dir)
    : path_(dir / ("axisbench-" + interface + ".lock")) {
  // An interface name is at most IFNAMSIZ-1 characters of [A-Za-z0-9_.-]; a '/' would put the
  // file elsewhere.
  if (interface.empty() || interface.find('/') != std::string::npos)
    throw std::invalid_argument("--can '" + interface + "' is not an interface name");
  fd_ = ::open(path_.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0666);
  if (fd_ < 0) {
    throw std::runtime_error("cannot open the lock file " + path_.string() + ": " +
                             std::strerror(errno) +
                             " (the lock files go in /run/lock when writable, else "
                             "$XDG_RUNTIME_DIR, else /tmp)");
  }
  if (::flock(fd_, LOCK_EX | LOCK_NB) != 0) {
    const int error = errno;
    const std::string holder = read_holder(fd_);
    ::close(fd_);
    fd_ = -1;
    if (error == EWOULDBLOCK) {
      throw InterfaceBusy("CAN interface " + interface + " is in use by " + holder +
                          " (lock file " + path_.string() +
                          "): wait for it to end; nothing was sent");
    }
    throw std::runtime_error("cannot lock " + path_.string() + ": " + std::strerror(error));
  }
  const std::string text = "pid " + std::to_string(::getpid()) + " (axisbench " + purpose + ")\n";
  if (::ftruncate(fd_, 0) != 0 || ::pwrite(fd_, text.data(), text.size(), 0) < 0) {
    // The lock holds without its note: the refusal message then says less, nothing worse.
  }
}

InterfaceLock::~InterfaceLock() {
  if (fd_ >= 0) ::close(fd_);  // closing the last descriptor releases the flock
}

}  // namespace axisbench::bench
