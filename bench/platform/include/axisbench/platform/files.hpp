#pragma once
// Reading a whole file, the one way the bench does it (config files, tune plans, the files the
// live and report views serve). The callers word the error: they know what the file was for.

#include <filesystem>
#include <optional>
#include <string>

namespace axisbench::bench {

/// The whole content of the file at `path`, its bytes as stored (binary mode: no newline
/// translation); nullopt when it cannot be opened or a read fails part way. An empty file is
/// an empty string, not nullopt.
std::optional<std::string> read_whole_file(const std::filesystem::path& path);

}  // namespace axisbench::bench
