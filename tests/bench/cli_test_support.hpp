#pragma once
// The command line in this process, for tests: `axisbench ARGS...` through run_cli with
// std::cout and std::cerr captured (restored whatever run_cli throws).

#include <sys/socket.h>
#include <unistd.h>

#include <iostream>
#include <sstream>
#include <string>
#include <vector>

#include <arpa/inet.h>
#include <netinet/in.h>

#include "axisbench/cli/cli.hpp"

namespace axisbench::bench::testing {

struct CliResult {
  int code = -1;
  std::string out, err;
};

inline CliResult cli(const std::vector<std::string>& args) {
  std::vector<std::string> all{"axisbench"};
  all.insert(all.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (auto& a : all) argv.push_back(a.data());
  argv.push_back(nullptr);
  std::ostringstream out, err;
  auto* old_out = std::cout.rdbuf(out.rdbuf());
  auto* old_err = std::cerr.rdbuf(err.rdbuf());
  CliResult r;
  try {
    r.code = run_cli(static_cast<int>(all.size()), argv.data());
  } catch (...) {
    std::cout.rdbuf(old_out);
    std::cerr.rdbuf(old_err);
    throw;
  }
  std::cout.rdbuf(old_out);
  std::cerr.rdbuf(old_err);
  r.out = out.str();
  r.err = err.str();
  return r;
}

// A port of 127.0.0.1 free a moment ago (the kernel's pick for port 0), for --live, which
// refuses port 0.
/// `args` then `--set` and each of `keys` (config overrides, `--set` takes them all).
inline std::vector<std::string> with_keys(std::vector<std::string> args,
                                          const std::vector<std::string>& keys) {
  args.push_back("--set");
  args.insert(args.end(), keys.begin(), keys.end());
  return args;
}

inline std::string free_port() {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  socklen_t size = sizeof a;
  const bool ok = fd >= 0 && ::bind(fd, reinterpret_cast<sockaddr*>(&a), size) == 0 &&
                  ::getsockname(fd, reinterpret_cast<sockaddr*>(&a), &size) == 0;
  if (fd >= 0) ::close(fd);
  return ok ? std::to_string(ntohs(a.sin_port)) : "8765";
}

}  // namespace axisbench::bench::testing
