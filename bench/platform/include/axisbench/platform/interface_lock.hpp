#pragma once
// One lock file per CAN interface, so that two axisbench processes never drive one bus at once
// in a way that matters: an armed `run` holds it for its whole session, and the commissioning
// commands (`nodes`, `param`, `nodes --assign`) hold it while they talk to the nodes. The lock
// is flock(2) on the file: the kernel releases it when the process ends, however it ends
// (return, exception, signal, crash), so a stale file never blocks the next session.
//
// Where the files live: the folder given to the lock, by default interface_lock_dir() (/run/lock
// when writable, else $XDG_RUNTIME_DIR, else /tmp), the one every axisbench process agrees on.
// The file is `axisbench-<interface>.lock` and holds the holder's pid and what it is doing (for
// the refusal message).

#include <filesystem>
#include <stdexcept>
#include <string>

namespace axisbench::bench {

/// The folder the lock files go in by default (see the top of this header).
std::filesystem::path interface_lock_dir();

class InterfaceLock {
 public:
  /// Takes the lock of `interface` for `purpose` ("an armed run", "param set", ...) in folder
  /// `dir` without waiting. Throws InterfaceBusy naming the holder's pid and purpose when
  /// another process (or another InterfaceLock in this one) holds it; std::runtime_error when
  /// the file cannot be opened.
  InterfaceLock(const std::string& interface, const std::string& purpose,
                const std::filesystem::path& dir = interface_lock_dir());
  ~InterfaceLock();
  InterfaceLock(const InterfaceLock&) = delete;
  InterfaceLock& operator=(const InterfaceLock&) = delete;

  const std::filesystem::path& path() const { return path_; }

 private:
  std::filesystem::path path_;
  int fd_ = -1;
};

/// Another session holds the interface.
class InterfaceBusy : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

}  // namespace axisbench::bench
