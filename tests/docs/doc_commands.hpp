#pragma once
// A page's commands, run: the convention of docs/rig-setup.md ("How this page is tested"),
// extracted from its Markdown and run in this process against the built-in emulator.
//
//   ```console     run: `$ axisbench ...` lines are commands (a trailing `\` continues one on
//                  the next line, `#` starts a comment); the lines after a command, up to the
//                  next `$ `, are what it prints; `$ echo $?` then N checks its exit status
//                  (without one it must exit 0)
//   ```toml FILE   written to FILE in the scratch folder when reached (later commands read it)
//   ```sh          shown, never run: the rig computer's set-up (sudo ip link, the build)
//
// A shown line is compared with the printed lines with runs of spaces taken as one space and
// `…` matching any text (times, dates, paths, counts that vary); each must be found, in the
// order shown, among what the command printed on stdout or stderr (other lines may come between;
// a line of `…` alone only marks that some are left out). Against the emulator every
// command loses `--can IFACE` and `--rt`, `run` and `calibrate` get `--virtual-clock`, and
// every command gets `--set emulator.state_file=emulator-state.txt` (the emulated boards'
// flash, kept from one command to the next as a board keeps it).

#include <fcntl.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include <fmt/format.h>

#include "axisbench/cli/cli.hpp"

namespace axisbench::bench::testing {

/// One command of a console block, or one file of a toml block, in page order.
struct DocStep {
  int line = 0;      ///< 1-based line of the page where it starts
  std::string file;  ///< a toml block: the file it is written to; "" for a command
  std::string text;  ///< the command as shown (continuations joined), or the file's text
  std::vector<std::string> shown;  ///< the output lines shown after the command
  int exit_status = 0;             ///< from a following `$ echo $?`, else 0
};

struct DocParse {
  std::vector<DocStep> steps;
  std::vector<std::string> problems;  ///< "LINE: what breaks the convention"
};

inline std::string trim(const std::string& s) {
  const auto b = s.find_first_not_of(" \t");
  if (b == std::string::npos) return {};
  return s.substr(b, s.find_last_not_of(" \t") - b + 1);
}

/// Runs of spaces and tabs as one space, none at either end.
inline std::string squeeze(const std::string& s) {
  std::string out;
  bool space = false;
  for (const char c : trim(s)) {
    if (c == ' ' || c == '\t') {
      space = true;
      continue;
    }
    if (space) out += ' ';
    space = false;
    out += c;
  }
  return out;
}

inline constexpr std::string_view kEllipsis = "\xE2\x80\xA6";  // …

/// Whether printed `line` is shown `pattern` (both squeezed; `…` in the pattern matches any text).
inline bool line_matches(const std::string& pattern, const std::string& line) {
  std::vector<std::string> parts;
  std::size_t from = 0;
  for (std::size_t at; (at = pattern.find(kEllipsis, from)) != std::string::npos;
       from = at + kEllipsis.size())
    parts.push_back(pattern.substr(from, at - from));
  parts.push_back(pattern.substr(from));
  if (parts.size() == 1) return pattern == line;
  if (line.compare(0, parts.front().size(), parts.front()) != 0) return false;
  std::size_t pos = parts.front().size();
  for (std::size_t i = 1; i + 1 < parts.size(); ++i) {
    const auto at = line.find(parts[i], pos);
    if (at == std::string::npos) return false;
    pos = at + parts[i].size();
  }
  const std::string& last = parts.back();
  return line.size() >= pos + last.size() &&
         line.compare(line.size() - last.size(), last.size(), last) == 0;
}

/// The page's steps, and every place it breaks the convention (an untagged code block, a
/// console line that is not an axisbench command, an axisbench command outside a console
/// block, which would then go untested).
inline DocParse parse_doc(const std::string& page) {
  DocParse r;
  std::istringstream in(page);
  std::vector<std::string> lines;
  for (std::string l; std::getline(in, l);) lines.push_back(l);
  const auto problem = [&](std::size_t i, const std::string& what) {
    r.problems.push_back(fmt::format("{}: {}", i + 1, what));
  };
  for (std::size_t i = 0; i < lines.size(); ++i) {
    const std::string t = trim(lines[i]);
    if (t.rfind("```", 0) != 0) {
      // Outside a fenced block: an indented command would be shown but never run.
      if (lines[i].rfind("    ", 0) == 0 &&
          (t.rfind("axisbench ", 0) == 0 || t.rfind("$ axisbench ", 0) == 0))
        problem(i, "an axisbench command outside a ```console block is never run: " + t);
      continue;
    }
    std::istringstream info(t.substr(3));
    std::string lang, file;
    info >> lang >> file;
    std::vector<std::string> body;
    const std::size_t open = i;
    for (++i; i < lines.size() && trim(lines[i]) != "```"; ++i) body.push_back(lines[i]);
    if (i == lines.size()) problem(open, "a code block that is never closed");
    if (lang.empty()) {
      problem(open, "a code block without a language: console (run), sh (not run) or toml");
    } else if (lang == "toml") {
      if (!file.empty()) {
        std::string text;
        for (const auto& b : body) text += b + '\n';
        r.steps.push_back({static_cast<int>(open + 1), file, text, {}, 0});
      }
    } else if (lang == "console") {
      for (std::size_t j = 0; j < body.size(); ++j) {
        const std::string b = trim(body[j]);
        const int at = static_cast<int>(open + 2 + j);
        if (b.rfind("$ ", 0) != 0) {
          if (r.steps.empty() || !r.steps.back().file.empty() ||
              r.steps.back().line <= static_cast<int>(open)) {
            problem(open + 1 + j, "output before any command in a console block: " + b);
          } else if (!b.empty()) {
            r.steps.back().shown.push_back(b);
          }
          continue;
        }
        std::string command = b.substr(2);
        while (!command.empty() && command.back() == '\\' && j + 1 < body.size()) {
          command.pop_back();
          command += ' ' + trim(body[++j]);
        }
        if (command == "echo $?") {
          if (r.steps.empty() || !r.steps.back().file.empty() || j + 1 >= body.size()) {
            problem(open + 1 + j, "`echo $?` without a command before it and a number after");
            continue;
          }
          const std::string n = trim(body[++j]);
          char* end = nullptr;
          const long v = std::strtol(n.c_str(), &end, 10);
          if (n.empty() || *end != '\0') {
            problem(open + 1 + j, "`echo $?` is followed by '" + n + "', not an exit status");
            continue;
          }
          r.steps.back().exit_status = static_cast<int>(v);
          continue;
        }
        if (command.rfind("axisbench ", 0) != 0) {
          problem(open + 1 + j,
                  "a console block runs axisbench commands only (shell set-up goes in a ```sh "
                  "block): " +
                      command);
          continue;
        }
        r.steps.push_back({at, "", command, {}, 0});
      }
    } else {
      for (std::size_t j = 0; j < body.size(); ++j) {
        const std::string b = trim(body[j]);
        if (b.rfind("axisbench ", 0) == 0 || b.rfind("$ axisbench ", 0) == 0)
          problem(open + 1 + j,
                  "an axisbench command in a ```" + lang + " block is never run: " + b);
      }
    }
  }
  return r;
}

/// The words of a command as a POSIX shell splits them ('...', "...", \x, a # comment).
inline std::vector<std::string> shell_words(const std::string& command) {
  std::vector<std::string> words;
  std::string word;
  bool in_word = false;
  char quote = 0;
  for (std::size_t i = 0; i < command.size(); ++i) {
    const char c = command[i];
    if (quote != 0) {
      if (c == quote) {
        quote = 0;
      } else if (quote == '"' && c == '\\' && i + 1 < command.size()) {
        word += command[++i];
      } else {
        word += c;
      }
      continue;
    }
    if (c == '\\' && i + 1 < command.size() && command[i + 1] == '\n') {
      ++i;  // a line continuation
      continue;
    }
    if (c == ' ' || c == '\t' || c == '\n') {
      if (in_word) words.push_back(word);
      word.clear();
      in_word = false;
      continue;
    }
    if (c == '#' && !in_word) break;
    in_word = true;
    if (c == '\'' || c == '"') {
      quote = c;
    } else if (c == '\\' && i + 1 < command.size()) {
      word += command[++i];
    } else {
      word += c;
    }
  }
  if (in_word) words.push_back(word);
  return words;
}

/// The arguments after `axisbench` of a page's command as run against the built-in emulator
/// (see the top of this file).
inline std::vector<std::string> emulator_args(const std::string& command) {
  const auto words = shell_words(command);
  std::vector<std::string> args;
  for (std::size_t i = 1; i < words.size(); ++i) {
    if (words[i] == "--can") {
      ++i;
      continue;
    }
    if (words[i].rfind("--can=", 0) == 0 || words[i] == "--rt") continue;
    args.push_back(words[i]);
  }
  if (!args.empty() && (args[0] == "run" || args[0] == "calibrate"))
    args.insert(args.begin() + 1, "--virtual-clock");
  args.push_back("--set");
  args.push_back("emulator.state_file=emulator-state.txt");
  return args;
}

struct Printed {
  int code = -1;
  std::vector<std::string> out, err;  ///< squeezed lines
};

/// `axisbench ARGS...` through run_cli with file descriptors 1 and 2 captured, so what the
/// session console writes on stdout/stderr (FILE*) is caught as well as std::cout/std::cerr.
inline Printed run_captured(const std::vector<std::string>& args,
                            const std::filesystem::path& scratch) {
  std::vector<std::string> all{"axisbench"};
  all.insert(all.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (auto& a : all) argv.push_back(a.data());
  argv.push_back(nullptr);
  const auto out_path = scratch / ".stdout", err_path = scratch / ".stderr";
  std::cout.flush();
  std::cerr.flush();
  std::fflush(nullptr);
  const int saved_out = ::dup(1), saved_err = ::dup(2);
  const int out_fd = ::open(out_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  const int err_fd = ::open(err_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  ::dup2(out_fd, 1);
  ::dup2(err_fd, 2);
  ::close(out_fd);
  ::close(err_fd);
  const auto restore = [&] {
    std::cout.flush();
    std::cerr.flush();
    std::fflush(nullptr);
    ::dup2(saved_out, 1);
    ::dup2(saved_err, 2);
    ::close(saved_out);
    ::close(saved_err);
  };
  Printed p;
  try {
    p.code = run_cli(static_cast<int>(all.size()), argv.data());
  } catch (...) {
    restore();
    throw;
  }
  restore();
  const auto read_lines = [](const std::filesystem::path& path) {
    std::vector<std::string> lines;
    std::ifstream in(path);
    for (std::string l; std::getline(in, l);) {
      // A terminal's status line redraw ("\r...") leaves its last text.
      if (const auto cr = l.rfind('\r'); cr != std::string::npos) l = l.substr(cr + 1);
      lines.push_back(squeeze(l));
    }
    return lines;
  };
  p.out = read_lines(out_path);
  p.err = read_lines(err_path);
  return p;
}

/// The shown lines not found in what was printed, in the order shown (each stream read on from
/// its last match).
inline std::vector<std::string> missing_lines(const std::vector<std::string>& shown,
                                              const Printed& p) {
  std::vector<std::string> missing;
  std::size_t out_at = 0, err_at = 0;
  const auto find_from = [](const std::vector<std::string>& lines, std::size_t& at,
                            const std::string& pattern) {
    for (std::size_t k = at; k < lines.size(); ++k) {
      if (line_matches(pattern, lines[k])) {
        at = k + 1;
        return true;
      }
    }
    return false;
  };
  for (const auto& s : shown) {
    const std::string pattern = squeeze(s);
    if (pattern == kEllipsis) continue;  // marks lines left out
    if (!find_from(p.out, out_at, pattern) && !find_from(p.err, err_at, pattern))
      missing.push_back(s);
  }
  return missing;
}

/// Makes `dir` (created if need be) the working folder and $HOME of what runs while it lives, and
/// gives both back however it ends.
class InFolder {
 public:
  explicit InFolder(const std::filesystem::path& dir) {
    std::filesystem::create_directories(dir);
    if (const char* h = std::getenv("HOME")) home_ = h;
    ::setenv("HOME", dir.c_str(), 1);
    std::filesystem::current_path(dir);
  }
  ~InFolder() {
    std::filesystem::current_path(cwd_);
    if (home_) {
      ::setenv("HOME", home_->c_str(), 1);
    } else {
      ::unsetenv("HOME");
    }
  }
  InFolder(const InFolder&) = delete;
  InFolder& operator=(const InFolder&) = delete;

 private:
  std::filesystem::path cwd_ = std::filesystem::current_path();
  std::optional<std::string> home_;
};

/// Runs a page's steps in order in `scratch` (the working folder and $HOME of every command);
/// one message per failure, naming the page's line.
inline std::vector<std::string> run_doc(const std::string& page_name, const std::string& page,
                                        const std::filesystem::path& scratch,
                                        int* commands_run = nullptr) {
  const DocParse parsed = parse_doc(page);
  std::vector<std::string> failures;
  for (const auto& p : parsed.problems) failures.push_back(page_name + ":" + p);
  std::filesystem::create_directories(scratch);
  const InFolder scope(scratch);
  int run = 0;
  for (const auto& step : parsed.steps) {
    const std::string where = fmt::format("{}:{}", page_name, step.line);
    if (!step.file.empty()) {
      std::ofstream(scratch / step.file) << step.text;
      continue;
    }
    const Printed p = run_captured(emulator_args(step.text), scratch);
    ++run;
    std::string printed;
    for (const auto& l : p.out) printed += "  | " + l + '\n';
    for (const auto& l : p.err) printed += "  ! " + l + '\n';
    if (p.code != step.exit_status) {
      failures.push_back(fmt::format("{}: `{}` exited {}, the page shows {}; it printed:\n{}",
                                     where, step.text, p.code, step.exit_status, printed));
      continue;
    }
    const auto missing = missing_lines(step.shown, p);
    if (!missing.empty()) {
      std::string list;
      for (const auto& m : missing) list += "  > " + m + '\n';
      failures.push_back(fmt::format("{}: `{}` did not print, in this order:\n{}it printed:\n{}",
                                     where, step.text, list, printed));
    }
  }
  if (commands_run != nullptr) *commands_run = run;
  return failures;
}

}  // namespace axisbench::bench::testing
