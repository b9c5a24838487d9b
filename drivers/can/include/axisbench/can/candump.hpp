// candump `-L` log files: the raw-traffic format that canplayer, candump-based tools and
// python-can read. One frame per line:
//
//   (1700000000.123456) vcan0 1F00A3C1#0102030405
//
// `(seconds.microseconds)` then the interface name, then the identifier in hex (3 digits for a
// standard frame, 8 for an extended one), `#`, and 0..8 data bytes as hex pairs. candump writes
// wall-clock (epoch) time there; this library keeps the value as integer microseconds in
// `CanFrame::timestamp_us` and never interprets it, so no precision is lost to a double.
// Remote (`R`) and CAN FD (`##`) frames are rejected with a message saying so.
#pragma once

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <iosfwd>
#include <span>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

#include "axisbench/can/frame.hpp"

namespace axisbench::can {

/// Longest interface name the writer accepts (Linux IFNAMSIZ - 1).
inline constexpr std::size_t kMaxInterfaceNameLength = 15;
/// Longest line `format_candump_line` produces, without the newline:
/// "(" up to 14 digits (UINT64_MAX microseconds) "." 6 digits ") " name " " 8 digits "#"
/// 16 digits.
inline constexpr std::size_t kMaxCandumpLineLength =
    1 + 14 + 1 + 6 + 2 + kMaxInterfaceNameLength + 1 + 8 + 1 + 2 * kMaxDataLength;

// ---------------------------------------------------------------------------------------------
// Writing

/// Formats `frame` as one candump -L line, without a newline, into `out`.
///
/// The timestamp field is `frame.timestamp_us` written as seconds with 6 decimals (seconds
/// zero-padded to 10 digits, as candump does); hex digits are upper case. Returns the number of
/// characters written, or 0 (with `out` unspecified) when `out` is too small, the frame is not
/// `valid()`, or `interface` is empty, longer than kMaxInterfaceNameLength or contains
/// whitespace. No heap, O(line length); a buffer of kMaxCandumpLineLength always suffices.
std::size_t format_candump_line(const CanFrame& frame, std::string_view interface,
                                std::span<char> out) noexcept;

/// Same as above, returning a new string; empty when the frame or name is rejected.
std::string format_candump_line(const CanFrame& frame, std::string_view interface);

/// Appends frames to a stream as candump -L lines.
///
/// Holds a reference to the stream (the caller keeps it alive and owns flushing policy).
/// `timestamp_offset_us` is added to every frame's timestamp before formatting: pass
/// (wall clock - monotonic clock) at session start to log epoch time from monotonic stamps.
/// Not thread-safe; the per-frame path allocates nothing.
class CandumpWriter {
 public:
  /// Throws std::invalid_argument when `interface` would make unreadable lines (empty, too long,
  /// or containing whitespace).
  CandumpWriter(std::ostream& out, std::string interface, std::int64_t timestamp_offset_us = 0);

  /// Writes one line plus '\n'. Returns false (and writes nothing) when the frame is not
  /// `valid()` or its offset timestamp would be negative; returns false when the stream is in a
  /// failed state after the write.
  bool write(const CanFrame& frame);

  std::size_t frames_written() const noexcept { return written_; }
  std::size_t frames_rejected() const noexcept { return rejected_; }
  const std::string& interface() const noexcept { return interface_; }

 private:
  std::ostream* out_;
  std::string interface_;
  std::int64_t offset_us_;
  std::size_t written_ = 0;
  std::size_t rejected_ = 0;
};

// ---------------------------------------------------------------------------------------------
// Reading

/// What one line of a log turned out to be.
enum class LineKind : std::uint8_t {
  kFrame,    ///< A data frame; `frame` and `interface` are set.
  kIgnored,  ///< Blank, or a comment starting with '#' or ';' (after leading whitespace).
  kError,    ///< Malformed; `error` says what is wrong.
};

/// Result of parsing one line. `interface` views the input line; `error` is a static string.
struct ParsedLine {
  LineKind kind = LineKind::kIgnored;
  CanFrame frame{};
  std::string_view interface {};
  const char* error = "";
};

/// Parses one line (with or without its '\n' / "\r\n"). Pure, no heap, O(line length).
/// Leading and trailing whitespace is tolerated; anything else after the data field is an error.
ParsedLine parse_candump_line(std::string_view line) noexcept;

/// One frame read from a log, with the interface it was logged on and its 1-based line number.
struct CandumpEntry {
  CanFrame frame{};
  std::string interface;
  std::size_t line = 0;
};

/// One malformed line. `message` is complete and ready to print:
/// "<source>:<line>: <what is wrong>", e.g. "can.log:17: bad hex in data field".
struct CandumpError {
  std::size_t line = 0;
  std::string message;
};

/// Thrown by strict-mode reading at the first malformed line.
class CandumpParseError : public std::runtime_error {
 public:
  explicit CandumpParseError(CandumpError error)
      : std::runtime_error(error.message), line_(error.line) {}
  std::size_t line() const noexcept { return line_; }

 private:
  std::size_t line_;
};

enum class CandumpMode : std::uint8_t {
  kStrict,   ///< Throw CandumpParseError at the first malformed line.
  kLenient,  ///< Record every malformed line in errors() and go on.
};

/// Streams frames out of a candump -L log, one line at a time (memory does not grow with the
/// file, except for the lenient error list).
///
/// Holds a reference to `in`; the caller keeps it alive. `source_name` prefixes error messages.
class CandumpReader {
 public:
  CandumpReader(std::istream& in, std::string source_name,
                CandumpMode mode = CandumpMode::kLenient);

  /// Advances to the next frame and stores it in `out`. Returns false at end of input.
  /// Strict mode throws CandumpParseError on a malformed line; both modes throw
  /// std::runtime_error when the stream reports a read error (badbit).
  bool next(CandumpEntry& out);

  /// The malformed lines kept (the first set_max_errors_kept() of them; all by default).
  const std::vector<CandumpError>& errors() const noexcept { return errors_; }
  /// Every malformed line read, kept or not.
  std::size_t error_count() const noexcept { return error_count_; }
  /// Keep at most `n` malformed lines in errors() (the rest are only counted).
  void set_max_errors_kept(std::size_t n) noexcept { max_errors_kept_ = n; }
  /// Lenient mode: stop (next() returns false, gave_up() true) once `n` malformed lines were
  /// read before any frame: the input is not a candump log (a binary file, another format),
  /// and reading all of it would only repeat that. 0 (the default): never.
  void set_give_up_after(std::size_t n) noexcept { give_up_after_ = n; }
  bool gave_up() const noexcept { return gave_up_; }
  std::size_t lines_read() const noexcept { return line_; }
  std::size_t frames_read() const noexcept { return frames_; }
  const std::string& source_name() const noexcept { return source_; }

 private:
  std::istream* in_;
  std::string source_;
  CandumpMode mode_;
  std::string buffer_;
  std::size_t line_ = 0;
  std::size_t frames_ = 0;
  std::vector<CandumpError> errors_;
  std::size_t error_count_ = 0;
  std::size_t max_errors_kept_ = static_cast<std::size_t>(-1);
  std::size_t give_up_after_ = 0;
  bool gave_up_ = false;
};

/// A whole log in memory.
struct CandumpLog {
  std::vector<CandumpEntry> entries;
  std::vector<CandumpError> errors;  ///< Lenient mode only; strict mode throws instead.
  std::size_t lines = 0;
};

/// Reads a whole stream; see CandumpReader for modes and errors.
CandumpLog read_candump(std::istream& in, std::string_view source_name,
                        CandumpMode mode = CandumpMode::kLenient);

/// Opens and reads a file; error messages are prefixed with `path` as given.
/// Throws std::runtime_error when the file cannot be opened.
CandumpLog read_candump_file(const std::filesystem::path& path,
                             CandumpMode mode = CandumpMode::kLenient);

}  // namespace axisbench::can
