// `axisbench decode`: every DroneCAN transfer of a candump -L log, one a line, then counters.

#include <filesystem>
#include <fstream>
#include <iostream>

#include <fmt/format.h>

#include "axisbench/cli/exit_status.hpp"
#include "axisbench/dronecan/describe.hpp"
#include "command.hpp"

namespace axisbench::bench::cli {
namespace {

int decode_file(const std::string& path, bool json, bool strict) {
  // A binary or foreign file is refused after this many lines without one frame; of the
  // malformed lines of a real log, the first kErrorsShown are printed, the rest counted.
  constexpr std::size_t kGiveUpAfter = 1000;
  constexpr std::size_t kErrorsShown = 20;
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec)) {
    std::cerr << "decode: " << path << " is a directory, not a candump -L log (give a file, e.g. "
              << (std::filesystem::path(path) / "can.log").string() << ")\n";
    return kExitConfig;
  }
  std::ifstream in(path);
  if (!in) {
    std::cerr << "decode: cannot read " << path << '\n';
    return kExitConfig;
  }
  dronecan::LogDecodeOptions options;
  options.mode = strict ? can::CandumpMode::kStrict : can::CandumpMode::kLenient;
  options.max_log_errors_kept = kErrorsShown;
  options.give_up_after_malformed = kGiveUpAfter;
  const auto result = dronecan::decode_log(in, path, options);
  for (const auto& error : result.log_errors) std::cerr << error.message << '\n';
  if (result.malformed_lines > result.log_errors.size()) {
    std::cerr << fmt::format("decode: ... and {} more malformed lines (the first {} shown)\n",
                             result.malformed_lines - result.log_errors.size(),
                             result.log_errors.size());
  }
  if (result.gave_up || (result.frames == 0 && result.malformed_lines > 0)) {
    std::cerr << fmt::format(
        "decode: {}: no line parsed as candump -L in the {} {} lines{}: not a candump log?\n", path,
        result.gave_up ? "first" : "file's", result.lines,
        result.gave_up ? " (stopped reading)" : "");
    return kExitConfig;
  }
  for (const auto& transfer : result.transfers) {
    std::cout << (json ? dronecan::describe_json(transfer, options.ids)
                       : dronecan::describe_text(transfer, options.ids))
              << '\n';
  }
  if (json) {
    std::cout << fmt::format(
        "{{\"summary\":{{\"lines\":{},\"frames\":{},\"malformed_lines\":{},"
        "\"decode_errors\":{},\"incomplete_at_end\":{},\"truncated_at_start\":{},"
        "\"counters\":{}}}}}\n",
        result.lines, result.frames, result.malformed_lines, result.decode_errors,
        result.incomplete_at_end, result.truncated_at_start,
        dronecan::counters_json(result.counters));
  } else {
    std::cout << "--- summary\n" << dronecan::summary_text(result);
  }
  return kExitOk;
}

class DecodeCommand final : public Command {
 public:
  CLI::App& add_to(CLI::App& app) override {
    auto* decode = app.add_subcommand(
        "decode", "Print every DroneCAN transfer of a candump -L log, one a line, then counters");
    decode->add_option("FILE", path_, "candump -L log (e.g. a session's can.log)")->required();
    decode->add_flag("--json", json_, "One JSON object a line, and a summary object");
    decode->add_flag("--strict", strict_, "Stop at the first malformed line");
    return *decode;
  }

  int run() override { return decode_file(path_, json_, strict_); }

 private:
  std::string path_;
  bool json_ = false, strict_ = false;
};

}  // namespace

std::unique_ptr<Command> make_decode_command() { return std::make_unique<DecodeCommand>(); }

}  // namespace axisbench::bench::cli
