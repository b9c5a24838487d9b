#pragma once
// The session folder of DESIGN.md section 6: logs/<YYYYmmdd-HHMMSS>[-label]/ with session.csv
// and session.json.

#include <filesystem>
#include <string>

#include <nlohmann/json.hpp>

namespace axisbench::bench {

/// The software version recorded in every session.json (project version + git describe).
std::string software_version();

/// True when `relative_path` (relative to a session folder) names a file or folder that a bench
/// command writes there: what `--force` may remove.
bool is_session_file(const std::filesystem::path& relative_path, bool is_folder);

/// Creates the session folder and returns it: `out_dir` itself when given, else
/// `logs_root`/<YYYYmmdd-HHMMSS>[-label], with -2, -3, ... appended when that name is taken
/// (the folder is made with mkdir, which fails if it exists, so concurrent processes never
/// share one). An existing `out_dir` must be empty: else std::invalid_argument, unless `force`,
/// which first removes everything in it, only when it holds a session (session.json,
/// session.csv, can.log, session.log or design.json) and nothing but a session's own files
/// (is_session_file): else std::invalid_argument listing what else is there, nothing removed.
/// Throws std::runtime_error when the folder cannot be
/// created or is not writable.
std::filesystem::path make_session_dir(const std::string& out_dir, const std::string& label,
                                       const std::filesystem::path& logs_root = "logs",
                                       bool force = false);

/// Disk space set aside for the last write of a session (its final session.json), so that a
/// recorder that fills the disk does not also cost the session its record: a file of `bytes`
/// really allocated (posix_fallocate) at construction, removed by release() just before that
/// write, and by the destructor. Best effort: when the space cannot be had, reserved() is false
/// and nothing else changes.
class DiskReserve {
 public:
  DiskReserve(std::filesystem::path path, std::size_t bytes);
  ~DiskReserve();
  DiskReserve(const DiskReserve&) = delete;
  DiskReserve& operator=(const DiskReserve&) = delete;

  /// Frees the space (idempotent).
  void release();
  bool reserved() const { return reserved_; }

 private:
  std::filesystem::path path_;
  bool reserved_ = false;
};

/// Disk space set aside at the end of a file that is only appended to (session.log), so that the
/// lines logged after the disk filled up (the abort that names the full disk, the end of the
/// session) still land: `bytes` past the file's end really allocated (fallocate with
/// FALLOC_FL_KEEP_SIZE: the file's size does not change, appends use the blocks), and what is
/// left unused given back by release() and the destructor (a truncate to the file's size frees
/// the blocks past it on tmpfs, ext4 and xfs). Best effort, as DiskReserve: when the file system
/// cannot set space aside, nothing changes. Call release() only
/// once nothing writes the file any more.
class AppendReserve {
 public:
  AppendReserve(const std::filesystem::path& path, std::size_t bytes);
  ~AppendReserve();
  AppendReserve(const AppendReserve&) = delete;
  AppendReserve& operator=(const AppendReserve&) = delete;

  /// Gives back the unused space (idempotent).
  void release();

 private:
  int fd_ = -1;
  bool reserved_ = false;
};

/// Writes `json` to `path` atomically (temporary file + rename), so a reader never sees half a
/// file. Throws std::runtime_error on failure.
void write_json_atomically(const std::filesystem::path& path, const nlohmann::json& json);

}  // namespace axisbench::bench
