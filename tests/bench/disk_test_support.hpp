#pragma once
// A small disk for the disk-full tests: a tmpfs mounted for the test (root only), and a filler
// that takes what another process filling the disk would.

#include <fcntl.h>
#include <sys/mount.h>
#include <sys/statvfs.h>
#include <unistd.h>

#include <cstdint>
#include <filesystem>
#include <string>

namespace axisbench::bench::testing {

/// A tmpfs of `size` at `dir`, unmounted at the end. mounted() is false without root.
class TinyDisk {
 public:
  TinyDisk(const std::filesystem::path& dir, const std::string& size) : dir_(dir) {
    std::filesystem::create_directories(dir);
    if (::geteuid() != 0) return;
    mounted_ = ::mount("tmpfs", dir.c_str(), "tmpfs", 0, ("size=" + size).c_str()) == 0;
  }
  ~TinyDisk() {
    if (mounted_) ::umount2(dir_.c_str(), MNT_DETACH);
  }
  TinyDisk(const TinyDisk&) = delete;
  TinyDisk& operator=(const TinyDisk&) = delete;
  bool mounted() const { return mounted_; }

 private:
  std::filesystem::path dir_;
  bool mounted_ = false;
};

/// Takes all but `leave` bytes of the file system of `dir`. False when it could not.
inline bool fill_disk_leaving(const std::filesystem::path& dir, std::uint64_t leave) {
  struct statvfs s {};
  if (::statvfs(dir.c_str(), &s) != 0) return false;
  const std::uint64_t available = static_cast<std::uint64_t>(s.f_bavail) * s.f_frsize;
  if (available <= leave) return true;
  const int fd = ::open((dir / "filler").c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  if (fd < 0) return false;
  const bool filled = ::posix_fallocate(fd, 0, static_cast<off_t>(available - leave)) == 0;
  ::close(fd);
  return filled;
}

}  // namespace axisbench::bench::testing
