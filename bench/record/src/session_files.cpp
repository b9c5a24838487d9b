#include "axisbench/record/session_files.hpp"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstring>
#include <ctime>
#include <fstream>
#include <set>
#include <stdexcept>
#include <utility>
#include <vector>

#include <fmt/format.h>
#include <fmt/ranges.h>

#ifndef AXISBENCH_VERSION
#define AXISBENCH_VERSION "unknown"
#endif

namespace axisbench::bench {

std::string software_version() { return AXISBENCH_VERSION; }

bool is_session_file(const std::filesystem::path& relative_path, bool is_folder) {
  // Every name a bench command writes in its folder (session, report, design, tune, search,
  // identify and their figures), with the `.tmp` of an atomic write and the hidden disk reserve;
  // and the folders of a tune (trial-<k>-<name>/, comparison/) holding the same kinds.
  static const std::set<std::string, std::less<>> kFiles = {
      "session.json",      "session.csv",        "can.log",          "session.log",
      "report.md",         "report.json",        "design.json",      "tune-plan.toml",
      "tune.md",           "tune.json",          "search.json",      "front.json",
      "identify.md",       "identify.json",      "identify-fit.csv", "identified.toml",
      "best.toml",         "tracking.png",       "disturbance.png",  "command.png",
      "lateness.png",      "bode.png",           "nyquist.png",      "identify-fit.png",
      "identify-bode.png", "errors_overlay.png", "front.png",        ".session.json.reserve"};
  const auto is_tune_folder = [](const std::string& name) {
    return name == "comparison" || name.starts_with("trial-");
  };
  const std::vector<std::filesystem::path> parts(relative_path.begin(), relative_path.end());
  if (parts.size() == 2)
    return is_tune_folder(parts[0].string()) && is_session_file(parts[1], is_folder);
  if (parts.size() != 1) return false;
  std::string name = parts[0].string();
  if (is_folder) return is_tune_folder(name);
  if (name.ends_with(".tmp")) name.resize(name.size() - 4);
  // design's Bode data, one per controller kind: frequency-<kind>.csv.
  if (name.starts_with("frequency-") && name.ends_with(".csv")) return true;
  return kFiles.contains(name);
}

namespace {

// What makes a folder recognisably a session folder (the files every session writes, or
// design's own).
bool looks_like_session_folder(const std::filesystem::path& dir) {
  std::error_code ec;
  for (const char* name :
       {"session.json", "session.csv", "can.log", "session.log", "design.json"}) {
    if (std::filesystem::exists(dir / name, ec)) return true;
  }
  return false;
}

// The entries of `dir` (recursively) that no bench command writes, as paths relative to `dir`
// (a folder with a '/' after it); at most `limit` of them.
std::vector<std::string> foreign_entries(const std::filesystem::path& dir, std::size_t limit) {
  std::vector<std::string> foreign;
  std::error_code ec;
  auto it = std::filesystem::recursive_directory_iterator(dir, ec);
  for (; !ec && it != std::filesystem::recursive_directory_iterator(); it.increment(ec)) {
    const auto relative = std::filesystem::relative(it->path(), dir, ec).string();
    const bool is_folder = it->is_directory(ec) && !it->is_symlink(ec);
    if (is_session_file(relative, is_folder)) continue;
    foreign.push_back(is_folder ? relative + "/" : relative);
    if (is_folder) it.disable_recursion_pending();
    if (foreign.size() >= limit) break;
  }
  return foreign;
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
        "--out {} is not empty and holds no session (no session.json, session.csv, can.log, "
        "session.log or design.json): --force replaces only a session folder; give a new or empty "
        "folder",
        dir.string()));
  }
  // Old and new files must never mix, and nothing but a session's own files may go: anything
  // else there (notes, other folders) refuses the whole replacement before a file is removed.
  constexpr std::size_t kListed = 10;
  if (const auto foreign = foreign_entries(dir, kListed + 1); !foreign.empty()) {
    const bool more = foreign.size() > kListed;
    throw std::invalid_argument(fmt::format(
        "--out {} holds what no session writes: {}{}; --force replaces only a session's own "
        "files: move those away or give a new or empty folder",
        dir.string(),
        fmt::join(foreign.begin(),
                  foreign.begin() + static_cast<std::ptrdiff_t>(std::min(foreign.size(), kListed)),
                  ", "),
        more ? ", ..." : ""));
  }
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

AppendReserve::AppendReserve(const std::filesystem::path& path, std::size_t bytes) {
  fd_ = ::open(path.c_str(), O_WRONLY | O_CLOEXEC);
  if (fd_ < 0) return;
  struct stat st {};
  reserved_ = ::fstat(fd_, &st) == 0 &&
              ::fallocate(fd_, FALLOC_FL_KEEP_SIZE, st.st_size, static_cast<off_t>(bytes)) == 0;
  if (!reserved_) release();
}

AppendReserve::~AppendReserve() { release(); }

void AppendReserve::release() {
  if (fd_ < 0) return;
  struct stat st {};
  // The size is the writer's: truncating to it only drops the allocation past the end.
  if (reserved_ && ::fstat(fd_, &st) == 0) (void)::ftruncate(fd_, st.st_size);
  ::close(fd_);
  fd_ = -1;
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
