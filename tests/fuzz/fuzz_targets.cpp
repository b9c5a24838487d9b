#include "fuzz_targets.hpp"

#include <array>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <sstream>
#include <stdexcept>
#include <string>
#include <string_view>

#include "axisbench/can/candump.hpp"
#include "axisbench/config/config.hpp"
#include "axisbench/dronecan/describe.hpp"
#include "axisbench/dronecan/messages.hpp"
#include "axisbench/dronecan/reassembly.hpp"
#include "axisbench/emulator/fault_spec.hpp"
#include "axisbench/procedures/tune.hpp"
#include "axisbench/session/profile.hpp"

namespace axisbench::fuzz {
namespace {

// An invariant that must hold whatever the input: report and abort (libFuzzer and the replay
// test both see the abort).
void require(bool ok, const char* what) {
  if (!ok) {
    std::fprintf(stderr, "fuzz invariant broken: %s\n", what);
    std::abort();
  }
}

std::string_view as_text(const std::uint8_t* data, std::size_t size) {
  return {reinterpret_cast<const char*>(data), size};
}

template <typename Msg>
void decode_and_reencode(std::span<const std::uint8_t> payload, bool tao) {
  Msg msg;
  const auto status = [&] {
    if constexpr (std::is_same_v<Msg, dronecan::RawCommand> ||
                  std::is_same_v<Msg, dronecan::RawImu>) {
      return dronecan::decode(payload, msg, tao);
    } else {
      return dronecan::decode(payload, msg);
    }
  }();
  require(dronecan::to_string(status) != nullptr, "DecodeStatus has a name");
  if (status != dronecan::DecodeStatus::kOk) return;
  // What decoded must encode again, into the advertised maximum size.
  std::array<std::uint8_t, Msg::kMaxEncodedSize> out{};
  std::optional<std::size_t> size;
  if constexpr (std::is_same_v<Msg, dronecan::RawCommand> ||
                std::is_same_v<Msg, dronecan::RawImu>) {
    size = dronecan::encode(msg, out, tao);
  } else {
    size = dronecan::encode(msg, out);
  }
  require(size.has_value(), "a decoded message encodes again");
  require(*size <= Msg::kMaxEncodedSize, "encoded size within kMaxEncodedSize");
  // A TAO payload of the same size decodes to the same length again (exact-length rule).
  if (payload.size() == *size) {
    Msg again;
    dronecan::DecodeStatus s2;
    if constexpr (std::is_same_v<Msg, dronecan::RawCommand> ||
                  std::is_same_v<Msg, dronecan::RawImu>) {
      s2 = dronecan::decode(std::span<const std::uint8_t>(out.data(), *size), again, tao);
    } else {
      s2 = dronecan::decode(std::span<const std::uint8_t>(out.data(), *size), again);
    }
    require(s2 == dronecan::DecodeStatus::kOk, "re-encoded message decodes");
  }
}

void decode_all(std::span<const std::uint8_t> payload) {
  for (bool tao : {true, false}) {
    decode_and_reencode<dronecan::RawCommand>(payload, tao);
    decode_and_reencode<dronecan::RawImu>(payload, tao);
  }
  decode_and_reencode<dronecan::EscStatus>(payload, true);
  decode_and_reencode<dronecan::NodeStatus>(payload, true);
}

}  // namespace

int dronecan_frames(const std::uint8_t* data, std::size_t size) {
  // Frame stream: [flags][id: 4 bytes LE][data: dlc bytes][dt: 1 byte, x 256 us] per frame;
  // flags: bits 0-3 dlc (values > 8 are kept: the reassembler must reject them), bit 4 a
  // standard frame, bit 5 "timestamp jumps back", bit 6 expire() after this frame.
  static const auto types = dronecan::bench_data_types();
  dronecan::Reassembler rx(types, dronecan::ReassemblerConfig{2'000'000, 4});
  if (size > 0 && (data[0] & 1U)) {
    std::bitset<128> accepted;
    accepted.set(20).set(30).set(31).set(100);
    rx.set_source_filter(accepted);
  }
  decode_all({data, size});
  std::size_t i = size > 0 ? 1 : 0;
  std::uint64_t now = 1'000'000;
  std::uint64_t pushed = 0;
  while (i + 5 <= size) {
    const std::uint8_t flags = data[i];
    can::CanFrame f;
    f.id = static_cast<std::uint32_t>(data[i + 1]) | static_cast<std::uint32_t>(data[i + 2]) << 8U |
           static_cast<std::uint32_t>(data[i + 3]) << 16U |
           static_cast<std::uint32_t>(data[i + 4]) << 24U;
    f.extended = (flags & 0x10U) == 0;
    f.id &= f.extended ? can::kExtendedIdMask : can::kStandardIdMask;
    f.dlc = static_cast<std::uint8_t>(flags & 0x0FU);
    i += 5;
    const std::size_t n = std::min<std::size_t>(std::min<std::size_t>(f.dlc, 8), size - i);
    for (std::size_t k = 0; k < n; ++k) f.data[k] = data[i + k];
    i += n;
    const std::uint64_t dt = i < size ? static_cast<std::uint64_t>(data[i++]) * 256U : 0;
    now = (flags & 0x20U) ? (now > dt ? now - dt : 0) : now + dt;
    f.timestamp_us = now;
    const auto r = rx.push(f);
    ++pushed;
    require(dronecan::to_string(r.reject) != nullptr, "RxReject has a name");
    if (r.status == dronecan::RxStatus::kTransfer) {
      require(r.transfer.type != nullptr, "transfer has its type");
      require(r.transfer.payload.size() <= r.transfer.type->max_payload, "payload within max");
      require(r.transfer.data_type_id == r.transfer.type->id, "transfer id matches its type");
      decode_all(r.transfer.payload);
      const auto owned = dronecan::DecodedTransfer::from(r.transfer);
      require(!dronecan::describe_text(owned).empty(), "text description");
      require(!dronecan::describe_json(owned).empty(), "json description");
    } else if (r.status == dronecan::RxStatus::kRejected) {
      require(r.reject != dronecan::RxReject::kNone, "a rejection has a reason");
    }
    if (flags & 0x40U) rx.expire(now);
  }
  const auto& c = rx.counters();
  require(c.frames == pushed, "every frame counted");
  require(c.transfers == c.single_frame_transfers + c.multi_frame_transfers,
          "transfer counts add up");
  require(c.transfers + c.rejected() <= c.frames, "transfers + rejections <= frames");
  require(rx.transfers_in_progress() <= rx.config().max_sessions, "sessions bounded");
  (void)dronecan::counters_json(c);
  return 0;
}

int candump_log(const std::uint8_t* data, std::size_t size) {
  const std::string text(as_text(data, size));
  // Line by line: whatever parses formats back to a line that parses to the same frame.
  std::size_t start = 0;
  while (start <= text.size()) {
    const auto end = text.find('\n', start);
    const std::string_view line = std::string_view(text).substr(
        start, end == std::string::npos ? std::string::npos : end - start);
    const auto parsed = can::parse_candump_line(line);
    if (parsed.kind == can::LineKind::kFrame) {
      require(parsed.frame.valid(), "a parsed frame is valid");
      require(parsed.frame.dlc <= can::kMaxDataLength, "dlc <= 8");
      std::array<char, can::kMaxCandumpLineLength> buf{};
      const std::size_t n = can::format_candump_line(parsed.frame, parsed.interface, buf);
      if (n > 0) {
        const auto again = can::parse_candump_line(std::string_view(buf.data(), n));
        require(again.kind == can::LineKind::kFrame, "a formatted line parses");
        require(again.frame == parsed.frame, "format -> parse round trip keeps the frame");
      } else {
        // Only an interface name the writer refuses may stop the round trip.
        require(parsed.interface.empty() || parsed.interface.size() > can::kMaxInterfaceNameLength,
                "format refuses only unwritable interface names");
      }
    } else if (parsed.kind == can::LineKind::kError) {
      require(parsed.error != nullptr && parsed.error[0] != '\0', "an error says what");
    }
    if (end == std::string::npos) break;
    start = end + 1;
  }
  {
    std::istringstream in(text);
    const auto log = can::read_candump(in, "fuzz.log", can::CandumpMode::kLenient);
    for (const auto& e : log.errors)
      require(e.message.rfind("fuzz.log:", 0) == 0, "error names the source");
  }
  try {
    std::istringstream in(text);
    (void)can::read_candump(in, "fuzz.log", can::CandumpMode::kStrict);
  } catch (const can::CandumpParseError&) {
  }
  {
    std::istringstream in(text);
    const auto result = dronecan::decode_log(in, "fuzz.log");
    (void)dronecan::summary_text(result);
    for (const auto& t : result.transfers) (void)dronecan::describe_json(t);
  }
  return 0;
}

int config_text(const std::uint8_t* data, std::size_t size) {
  const std::string text(as_text(data, size));
  const auto split = text.find("\n%%\n");
  const std::string toml = text.substr(0, split);
  bench::Config config;
  try {
    bench::load_config_text(config, toml, "fuzz.toml");
    if (split != std::string::npos) {
      std::istringstream overrides(text.substr(split + 4));
      std::string line;
      while (std::getline(overrides, line)) bench::apply_override(config, line);
    }
    bench::validate(config);
  } catch (const bench::ConfigError&) {
    return 0;  // the documented refusal
  }
  // A valid config survives its own TOML dump.
  const std::string dumped = bench::config_to_toml(config);
  bench::Config again;
  try {
    bench::load_config_text(again, dumped, "dumped.toml");
    bench::validate(again);
  } catch (const bench::ConfigError& e) {
    std::fprintf(stderr, "dumped config refused: %s (key %s)\n%s\n", e.what(), e.key().c_str(),
                 dumped.c_str());
    require(false, "config_to_toml of a valid config loads again");
  }
  require(bench::config_to_toml(again) == dumped, "config_to_toml round trip is stable");
  return 0;
}

int spec_parsers(const std::uint8_t* data, std::size_t size) {
  const std::string_view text = as_text(data, size);
  try {
    const auto p = bench::Profile::parse(text, 20.0);
    const double peak = p.peak_abs();
    require(std::isfinite(peak), "profile peak is finite");
    for (double t : {0.0, 0.013, 1.0, 7.5, 19.99, 1e4}) {
      const double v = p.at(t);
      require(std::isfinite(v), "profile value is finite");
      require(std::fabs(v) <= peak * (1 + 1e-12) + 1e-300, "profile stays within its peak");
    }
  } catch (const std::invalid_argument&) {
  }
  try {
    const auto f = emulator::parse_fault(text);
    emulator::RigParams rig;
    (void)emulator::apply_faults({f}, rig);
    require(std::isfinite(f.value) && std::isfinite(f.at_s), "fault numbers are finite");
  } catch (const std::invalid_argument&) {
  }
  return 0;
}

int tune_plan(const std::uint8_t* data, std::size_t size) {
  try {
    const auto plan = bench::parse_tune_plan(std::string(as_text(data, size)), "fuzz-plan.toml");
    require(std::isfinite(plan.trial_s) && std::isfinite(plan.hold_s), "plan times are finite");
    // What the plan lets through must be a profile the session accepts.
    try {
      (void)bench::Profile::parse(plan.profile_spec, plan.trial_s);
    } catch (const std::invalid_argument& e) {
      std::fprintf(stderr, "plan profile refused later: %s\n", e.what());
      require(false, "a parsed plan's profile parses");
    }
    for (const auto& c : plan.candidates) {
      bench::Config config;
      try {
        for (const auto& o : c.overrides) bench::apply_override(config, o);
        bench::validate(config);
      } catch (const bench::ConfigError&) {
        // a candidate may be refused by the pre-check: that is its job
      }
    }
  } catch (const bench::ConfigError& e) {
    require(e.what()[0] != '\0', "a refusal says why");
  }
  return 0;
}

}  // namespace axisbench::fuzz
