#include "axisbench/record/session_files.hpp"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstring>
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

// Files a session folder can hold: what make_session_dir(force) clears, and what makes a
// folder recognisably a session folder.
bool looks_like_session_folder(const std::filesystem::path& dir) {
  std::error_code ec;
  for (const char* name : {"session.json", "session.csv", "can.log", "session.log"}) {
    if (std::filesystem::exists(dir / name, ec)) return true;
  }
  return false;
}

// mkdir(2) of the last component: true when this call created it, false when it existed
// (EEXIST); throws for any other failure.
bool create_exclusively(const std::filesystem::path& dir) {
  if (::mkdir(dir.c_str(), 0755) == 0) return true;
  if (errno == EEXIST) return false;
  throw std::runtime_error(
      fmt::format("cannot create session folder {}: {}", dir.string(), std::strerror(errno)));
}

void create_parents(const std::filesystem::path& dir) {
  if (!dir.has_parent_path()) return;
  std::error_code ec;
  std::filesystem::create_directories(dir.parent_path(), ec);
  if (ec)
    throw std::runtime_error(fmt::format("cannot create the folder {} of {}: {}",
                                         dir.parent_path().string(), dir.string(), ec.message()));
}

// The --out folder: created if absent, used if empty, refused if not empty (unless `force`,
// which clears it first, and only when it is a session folder).
void claim_out_dir(const std::filesystem::path& dir, bool force) {
  create_parents(dir);
  if (create_exclusively(dir)) return;
  std::error_code ec;
  if (!std::filesystem::is_directory(dir, ec)) {
    throw std::invalid_argument(fmt::format(
        "--out {} exists and is not a folder; give a new or empty folder", dir.string()));
  }
  if (std::filesystem::is_empty(dir, ec)) return;
  if (!force) {
    throw std::invalid_argument(
        fmt::format("--out {} is not empty (an earlier session?): refusing to overwrite it; give a "
                    "new or empty folder, or --force to replace its session",
                    dir.string()));
  }
  if (!looks_like_session_folder(dir)) {
    throw std::invalid_argument(fmt::format(
        "--out {} is not empty and holds no session (no session.json, session.csv, can.log or "
        "session.log): --force replaces only a session folder; give a new or empty folder",
        dir.string()));
  }
  // Old and new files must never mix: everything of the old session goes (csv, json, log,
  // reports, figures, tune trials).
  for (const auto& entry : std::filesystem::directory_iterator(dir)) {
    std::filesystem::remove_all(entry.path(), ec);
    if (ec)
      throw std::runtime_error(
          fmt::format("--force: cannot remove {}: {}", entry.path().string(), ec.message()));
  }
}

// logs_root/<stamp>[-label], or with -2, -3, ... appended when a concurrent (or same-second)
// session took the name: mkdir fails with EEXIST and the next name is tried, so two processes
// never share a folder.
std::filesystem::path claim_default_dir(const std::filesystem::path& logs_root,
                                        const std::string& label) {
  const std::time_t now = std::chrono::system_clock::to_time_t(std::chrono::system_clock::now());
  std::tm local{};
  localtime_r(&now, &local);
  char stamp[32];
  std::strftime(stamp, sizeof stamp, "%Y%m%d-%H%M%S", &local);
  const std::string base = label.empty() ? std::string(stamp) : std::string(stamp) + "-" + label;
  create_parents(logs_root / base);
  for (int n = 1; n < 10000; ++n) {
    const auto dir = logs_root / (n == 1 ? base : fmt::format("{}-{}", base, n));
    if (create_exclusively(dir)) return dir;
  }
  throw std::runtime_error(fmt::format(
      "cannot create a session folder in {}: {}-2 ... -9999 all exist", logs_root.string(), base));
}

}  // namespace

std::filesystem::path make_session_dir(const std::string& out_dir, const std::string& label,
                                       const std::filesystem::path& logs_root, bool force) {
  std::filesystem::path dir;
  if (!out_dir.empty()) {
    dir = out_dir;
    claim_out_dir(dir, force);
  } else {
    dir = claim_default_dir(logs_root, label);
  }
  if (::access(dir.c_str(), W_OK) != 0) {
    throw std::runtime_error(fmt::format("session folder {} is not writable", dir.string()));
  }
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
