#pragma once
// Helpers for the tests that run the real `axisbench` binary as a child process.

#include <sys/types.h>
#include <sys/wait.h>

#include <chrono>
#include <filesystem>
#include <thread>

#include "session_test_support.hpp"

namespace axisbench::bench::testing {

struct Child {
  pid_t pid = -1;
  int output = -1;  ///< read end of the child's stdout/stderr pipe, when it has one (-1: none)
  std::filesystem::path dir;
};

/// Waits (bounded: 60 s, asserting nothing about time) until the session in `c.dir` has written
/// `rows` closed-loop rows.
inline bool wait_for_closed_loop(const Child& c, std::size_t rows) {
  for (int i = 0; i < 600; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    try {
      const auto csv = read_csv(c.dir / "session.csv", true);
      std::size_t closed = 0;
      for (std::size_t r = 0; r < csv.rows.size(); ++r)
        closed += csv.text(r, "state") == "closed_loop";
      if (closed >= rows) return true;
    } catch (const std::exception&) {
    }
  }
  return false;
}

/// The child's exit status, or minus the signal that ended it.
inline int wait_exit(const Child& c) {
  int status = 0;
  waitpid(c.pid, &status, 0);
  return WIFEXITED(status) ? WEXITSTATUS(status) : -WTERMSIG(status);
}

}  // namespace axisbench::bench::testing
