#include "axisbench/platform/files.hpp"

#include <fstream>
#include <sstream>

namespace axisbench::bench {

std::optional<std::string> read_whole_file(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return std::nullopt;
  std::ostringstream text;
  // operator<< on an empty file's rdbuf sets failbit on the output stream though nothing went
  // wrong; only the input stream's badbit says a read failed.
  text << in.rdbuf();
  if (in.bad()) return std::nullopt;
  return std::move(text).str();
}

}  // namespace axisbench::bench
