#include "axisbench/can/candump.hpp"

#include <fstream>
#include <istream>
#include <limits>
#include <ostream>
#include <type_traits>
#include <utility>

namespace axisbench::can {

static_assert(std::is_trivially_copyable_v<CanFrame>);

namespace {

constexpr char kHexDigits[] = "0123456789ABCDEF";

bool is_space(char c) noexcept { return c == ' ' || c == '\t' || c == '\r' || c == '\n'; }

int hex_value(char c) noexcept {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}

bool interface_ok(std::string_view name) noexcept {
  if (name.empty() || name.size() > kMaxInterfaceNameLength) return false;
  for (char c : name) {
    if (is_space(c) || c == '\0') return false;
  }
  return true;
}

// Writes `value` as decimal, zero-padded to at least `min_digits`; returns chars written or 0.
std::size_t put_decimal(std::uint64_t value, std::size_t min_digits, char* out,
                        std::size_t room) noexcept {
  char digits[20];
  std::size_t n = 0;
  do {
    digits[n++] = static_cast<char>('0' + value % 10U);
    value /= 10U;
  } while (value != 0U);
  while (n < min_digits && n < sizeof digits) digits[n++] = '0';
  if (n > room) return 0;
  for (std::size_t i = 0; i < n; ++i) out[i] = digits[n - 1 - i];
  return n;
}

std::string_view trim(std::string_view s) noexcept {
  while (!s.empty() && is_space(s.front())) s.remove_prefix(1);
  while (!s.empty() && is_space(s.back())) s.remove_suffix(1);
  return s;
}

ParsedLine fail(const char* what) noexcept {
  ParsedLine r;
  r.kind = LineKind::kError;
  r.error = what;
  return r;
}

std::string make_message(std::string_view source, std::size_t line, std::string_view what) {
  std::string m;
  m.reserve(source.size() + what.size() + 24);
  m.append(source).append(":").append(std::to_string(line)).append(": ").append(what);
  return m;
}

}  // namespace

std::size_t format_candump_line(const CanFrame& frame, std::string_view interface,
                                std::span<char> out) noexcept {
  if (!frame.valid() || !interface_ok(interface)) return 0;
  char* p = out.data();
  std::size_t room = out.size();
  auto put = [&](char c) {
    if (room == 0) return false;
    *p++ = c;
    --room;
    return true;
  };
  if (!put('(')) return 0;
  std::size_t n = put_decimal(frame.timestamp_us / 1'000'000U, 10, p, room);
  if (n == 0) return 0;
  p += n;
  room -= n;
  if (!put('.')) return 0;
  n = put_decimal(frame.timestamp_us % 1'000'000U, 6, p, room);
  if (n == 0) return 0;
  p += n;
  room -= n;
  if (!put(')') || !put(' ')) return 0;
  for (char c : interface) {
    if (!put(c)) return 0;
  }
  if (!put(' ')) return 0;
  const int id_digits = frame.extended ? 8 : 3;
  for (int i = id_digits - 1; i >= 0; --i) {
    if (!put(kHexDigits[(frame.id >> (4 * i)) & 0xFU])) return 0;
  }
  if (!put('#')) return 0;
  for (std::uint8_t b : frame.payload()) {
    if (!put(kHexDigits[b >> 4]) || !put(kHexDigits[b & 0xFU])) return 0;
  }
  return static_cast<std::size_t>(p - out.data());
}

std::string format_candump_line(const CanFrame& frame, std::string_view interface) {
  char buf[kMaxCandumpLineLength];
  const std::size_t n = format_candump_line(frame, interface, buf);
  return std::string(buf, n);
}

CandumpWriter::CandumpWriter(std::ostream& out, std::string interface,
                             std::int64_t timestamp_offset_us)
    : out_(&out), interface_(std::move(interface)), offset_us_(timestamp_offset_us) {
  if (!interface_ok(interface_)) {
    throw std::invalid_argument("candump writer: bad interface name '" + interface_ + "' (1.." +
                                std::to_string(kMaxInterfaceNameLength) +
                                " characters, no whitespace)");
  }
}

bool CandumpWriter::write(const CanFrame& frame) {
  CanFrame shifted = frame;
  if (offset_us_ < 0) {
    // -(offset + 1) + 1 avoids negating INT64_MIN.
    const auto back = static_cast<std::uint64_t>(-(offset_us_ + 1)) + 1U;
    if (frame.timestamp_us < back) {
      ++rejected_;
      return false;
    }
    shifted.timestamp_us = frame.timestamp_us - back;
  } else {
    shifted.timestamp_us = frame.timestamp_us + static_cast<std::uint64_t>(offset_us_);
  }
  char buf[kMaxCandumpLineLength + 1];
  const std::size_t n = format_candump_line(shifted, interface_, std::span<char>(buf, sizeof buf));
  if (n == 0) {
    ++rejected_;
    return false;
  }
  buf[n] = '\n';
  out_->write(buf, static_cast<std::streamsize>(n + 1));
  if (!*out_) return false;
  ++written_;
  return true;
}

namespace {

// The fields of a candump -L line, in order: each consumes its part of `s` and gives the
// reason it is malformed, or nullptr.

// "(seconds.micros)", up to 6 decimals.
const char* parse_timestamp(std::string_view& s, std::uint64_t& timestamp_us) noexcept {
  if (s.front() != '(') return "expected '(' at the start of the timestamp";
  s.remove_prefix(1);
  std::uint64_t seconds = 0;
  std::size_t digits = 0;
  while (!s.empty() && s.front() >= '0' && s.front() <= '9') {
    const auto d = static_cast<std::uint64_t>(s.front() - '0');
    constexpr std::uint64_t kMaxSeconds = std::numeric_limits<std::uint64_t>::max() / 1'000'000U;
    if (seconds > (kMaxSeconds - d) / 10U) return "timestamp out of range";
    seconds = seconds * 10U + d;
    ++digits;
    s.remove_prefix(1);
  }
  if (digits == 0) return "bad timestamp: expected digits after '('";
  if (s.empty() || s.front() != '.') return "bad timestamp: expected '.' after the seconds";
  s.remove_prefix(1);
  std::uint64_t micros = 0;
  digits = 0;
  while (!s.empty() && s.front() >= '0' && s.front() <= '9') {
    if (++digits > 6) return "bad timestamp: more than 6 decimals";
    micros = micros * 10U + static_cast<std::uint64_t>(s.front() - '0');
    s.remove_prefix(1);
  }
  if (digits == 0) return "bad timestamp: expected decimals after '.'";
  for (std::size_t i = digits; i < 6; ++i) micros *= 10U;
  if (s.empty() || s.front() != ')') return "bad timestamp: expected ')'";
  s.remove_prefix(1);
  timestamp_us = seconds * 1'000'000U + micros;
  return nullptr;
}

// " name " between the timestamp and the frame.
const char* parse_interface(std::string_view& s, std::string_view& name) noexcept {
  if (s.empty() || !is_space(s.front())) return "expected a space after the timestamp";
  while (!s.empty() && is_space(s.front())) s.remove_prefix(1);
  std::size_t n = 0;
  while (n < s.size() && !is_space(s[n])) ++n;
  if (n == 0) return "missing interface name";
  name = s.substr(0, n);
  // The writer refuses such names (interface_ok), so a line read must not carry one either.
  if (name.find('\0') != std::string_view::npos) return "NUL byte in the interface name";
  s.remove_prefix(n);
  while (!s.empty() && is_space(s.front())) s.remove_prefix(1);
  if (s.empty()) return "missing frame after the interface name";
  return nullptr;
}

// "ID#": 3 hex digits (standard) or 8 (extended).
const char* parse_identifier(std::string_view& s, CanFrame& frame) noexcept {
  std::uint32_t id = 0;
  std::size_t n = 0;
  while (n < s.size() && s[n] != '#' && !is_space(s[n])) {
    const int v = hex_value(s[n]);
    if (v < 0) return "bad hex in CAN id";
    if (n < 8) id = (id << 4) | static_cast<std::uint32_t>(v);
    ++n;
  }
  if (n == 0) return "missing CAN id";
  if (n >= s.size() || s[n] != '#') return "missing '#' between CAN id and data";
  if (n == 3) {
    frame.extended = false;
    if (id > kStandardIdMask) return "standard CAN id exceeds 0x7FF";
  } else if (n == 8) {
    frame.extended = true;
    if (id > kExtendedIdMask) return "CAN id exceeds 29 bits (error frame?)";
  } else {
    return "CAN id must have 3 (standard) or 8 (extended) hex digits";
  }
  frame.id = id;
  s.remove_prefix(n + 1);
  return nullptr;
}

// Up to 8 data bytes in hex; CAN FD, remote frames and DLC suffixes are refused.
const char* parse_data(std::string_view& s, CanFrame& frame) noexcept {
  if (!s.empty() && s.front() == '#') return "CAN FD frames ('##') are not supported";
  if (!s.empty() && (s.front() == 'R' || s.front() == 'r')) {
    return "remote (RTR) frames are not supported";
  }
  std::size_t n = 0;
  while (n < s.size() && !is_space(s[n])) {
    if (s[n] == '_') return "DLC suffix ('_') is not supported";
    if (hex_value(s[n]) < 0) return "bad hex in data field";
    ++n;
  }
  if (n % 2 != 0) return "odd number of hex digits in data field";
  if (n > 2 * kMaxDataLength) return "more than 8 data bytes";
  frame.dlc = static_cast<std::uint8_t>(n / 2);
  for (std::size_t i = 0; i < frame.dlc; ++i) {
    frame.data[i] = static_cast<std::uint8_t>((hex_value(s[2 * i]) << 4) | hex_value(s[2 * i + 1]));
  }
  s.remove_prefix(n);
  return nullptr;
}

}  // namespace

ParsedLine parse_candump_line(std::string_view line) noexcept {
  std::string_view s = trim(line);
  if (s.empty() || s.front() == '#' || s.front() == ';') return ParsedLine{};
  ParsedLine r;
  r.kind = LineKind::kFrame;
  const char* error = parse_timestamp(s, r.frame.timestamp_us);
  if (error == nullptr) error = parse_interface(s, r.interface);
  if (error == nullptr) error = parse_identifier(s, r.frame);
  if (error == nullptr) error = parse_data(s, r.frame);
  if (error == nullptr && !trim(s).empty()) error = "unexpected text after data field";
  return error != nullptr ? fail(error) : r;
}

CandumpReader::CandumpReader(std::istream& in, std::string source_name, CandumpMode mode)
    : in_(&in), source_(std::move(source_name)), mode_(mode) {}

bool CandumpReader::next(CandumpEntry& out) {
  while (std::getline(*in_, buffer_)) {
    ++line_;
    const ParsedLine p = parse_candump_line(buffer_);
    if (p.kind == LineKind::kIgnored) continue;
    if (p.kind == LineKind::kError) {
      CandumpError e{line_, make_message(source_, line_, p.error)};
      if (mode_ == CandumpMode::kStrict) throw CandumpParseError(std::move(e));
      ++error_count_;
      if (errors_.size() < max_errors_kept_) errors_.push_back(std::move(e));
      if (frames_ == 0 && give_up_after_ > 0 && error_count_ >= give_up_after_) {
        gave_up_ = true;  // nothing parsed so far: not a candump log, stop reading it
        return false;
      }
      continue;
    }
    out.frame = p.frame;
    out.interface.assign(p.interface);
    out.line = line_;
    ++frames_;
    return true;
  }
  if (in_->bad()) throw std::runtime_error(source_ + ": read error");
  return false;
}

CandumpLog read_candump(std::istream& in, std::string_view source_name, CandumpMode mode) {
  CandumpReader reader(in, std::string(source_name), mode);
  CandumpLog log;
  CandumpEntry entry;
  while (reader.next(entry)) log.entries.push_back(entry);
  log.errors = reader.errors();
  log.lines = reader.lines_read();
  return log;
}

CandumpLog read_candump_file(const std::filesystem::path& path, CandumpMode mode) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error(path.string() + ": cannot open for reading");
  return read_candump(in, path.string(), mode);
}

}  // namespace axisbench::can
