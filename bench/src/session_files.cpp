#include "axisbench/bench/session_files.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <chrono>
#include <ctime>
#include <fstream>
#include <stdexcept>
#include <utility>

#include <fmt/format.h>

#ifndef AXISBENCH_VERSION
#define AXISBENCH_VERSION "unknown"
#endif

namespace axisbench::bench {

std::string software_version() { return AXISBENCH_VERSION; }

namespace {
std::filesystem::path g_last_session_dir;
}

const std::filesystem::path& last_session_dir() { return g_last_session_dir; }

std::filesystem::path make_session_dir(const std::string& out_dir, const std::string& label,
                                       const std::filesystem::path& logs_root) {
  std::filesystem::path dir;
  if (!out_dir.empty()) {
    dir = out_dir;
  } else {
    const std::time_t now = std::chrono::system_clock::to_time_t(std::chrono::system_clock::now());
    std::tm local{};
    localtime_r(&now, &local);
    char stamp[32];
    std::strftime(stamp, sizeof stamp, "%Y%m%d-%H%M%S", &local);
    dir = logs_root / (label.empty() ? std::string(stamp) : std::string(stamp) + "-" + label);
  }
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec)
    throw std::runtime_error(
        fmt::format("cannot create session folder {}: {}", dir.string(), ec.message()));
  if (::access(dir.c_str(), W_OK) != 0) {
    throw std::runtime_error(fmt::format("session folder {} is not writable", dir.string()));
  }
  g_last_session_dir = dir;
  return dir;
}

DiskReserve::DiskReserve(std::filesystem::path path, std::size_t bytes) : path_(std::move(path)) {
  const int fd = ::open(path_.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) return;
  reserved_ = ::posix_fallocate(fd, 0, static_cast<off_t>(bytes)) == 0;
  ::close(fd);
  if (!reserved_) release();
}

DiskReserve::~DiskReserve() { release(); }

void DiskReserve::release() {
  std::error_code ignored;
  std::filesystem::remove(path_, ignored);
  reserved_ = false;
}

void write_json_atomically(const std::filesystem::path& path, const nlohmann::json& json) {
  const std::filesystem::path tmp = path.string() + ".tmp";
  {
    std::ofstream out(tmp);
    out << json.dump(2) << '\n';
    out.flush();
    if (!out) {
      out.close();
      std::error_code ignored;
      std::filesystem::remove(tmp, ignored);  // keep the last complete session.json, no debris
      throw std::runtime_error("cannot write " + tmp.string() + " (disk full?)");
    }
  }
  std::error_code ec;
  std::filesystem::rename(tmp, path, ec);
  if (ec)
    throw std::runtime_error(
        fmt::format("cannot rename {} to {}: {}", tmp.string(), path.string(), ec.message()));
}

}  // namespace axisbench::bench
