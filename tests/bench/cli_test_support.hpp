#pragma once
// The command line in this process, for tests: `axisbench ARGS...` through run_cli with
// std::cout and std::cerr captured (restored whatever run_cli throws).

#include <iostream>
#include <sstream>
#include <string>
#include <vector>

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

}  // namespace axisbench::bench::testing
