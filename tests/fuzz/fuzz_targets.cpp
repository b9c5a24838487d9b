#include "fuzz_targets.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <sstream>
#include <stdexcept>
#include <string>
#include <string_view>
#include <type_traits>
#include <vector>

#include "axisbench/can/candump.hpp"
#include "axisbench/config/config.hpp"
#include "axisbench/dronecan/allocation.hpp"
#include "axisbench/dronecan/describe.hpp"
#include "axisbench/dronecan/messages.hpp"
#include "axisbench/dronecan/protocol.hpp"
#include "axisbench/dronecan/reassembly.hpp"
#include "axisbench/dronecan/service_calls.hpp"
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

// The protocol types (classic CAN layout only): what decodes encodes again within
// kMaxEncodedSize, and decodes to the same value (saturation and void bits make the first
// decode the fixed point, not the input bytes).
template <typename Msg>
void decode_reencode_protocol(std::span<const std::uint8_t> payload) {
  Msg msg;
  const auto status = dronecan::decode(payload, msg);
  require(dronecan::to_string(status) != nullptr, "DecodeStatus has a name");
  if (status != dronecan::DecodeStatus::kOk) return;
  std::array<std::uint8_t, Msg::kMaxEncodedSize + 1> out{};
  const auto size = dronecan::encode(msg, std::span(out).first(Msg::kMaxEncodedSize));
  require(size.has_value(), "a decoded protocol message encodes again");
  require(*size <= Msg::kMaxEncodedSize, "encoded size within kMaxEncodedSize");
  require(*size <= std::max(Msg::kType.max_payload, Msg::kType.max_response_payload),
          "encoded size within the DSDL maximum");
  Msg again;
  require(dronecan::decode(std::span<const std::uint8_t>(out.data(), *size), again) ==
              dronecan::DecodeStatus::kOk,
          "re-encoded protocol message decodes");
  require(again == msg, "protocol decode -> encode -> decode is a fixed point");
}

void decode_all(std::span<const std::uint8_t> payload) {
  for (bool tao : {true, false}) {
    decode_and_reencode<dronecan::RawCommand>(payload, tao);
    decode_and_reencode<dronecan::RawImu>(payload, tao);
  }
  decode_and_reencode<dronecan::EscStatus>(payload, true);
  decode_and_reencode<dronecan::NodeStatus>(payload, true);
  decode_reencode_protocol<dronecan::Allocation>(payload);
  decode_reencode_protocol<dronecan::GetNodeInfoRequest>(payload);
  decode_reencode_protocol<dronecan::GetNodeInfoResponse>(payload);
  decode_reencode_protocol<dronecan::GetSetRequest>(payload);
  decode_reencode_protocol<dronecan::GetSetResponse>(payload);
  decode_reencode_protocol<dronecan::ExecuteOpcodeRequest>(payload);
  decode_reencode_protocol<dronecan::ExecuteOpcodeResponse>(payload);
  decode_reencode_protocol<dronecan::RestartNodeRequest>(payload);
  decode_reencode_protocol<dronecan::RestartNodeResponse>(payload);
  decode_reencode_protocol<dronecan::ArmingStatus>(payload);
  decode_reencode_protocol<dronecan::SafetyState>(payload);
}

std::vector<dronecan::DataType> fuzz_data_types() {
  std::vector<dronecan::DataType> t;
  for (const auto& d : dronecan::bench_data_types()) t.push_back(d);
  for (const auto& d : dronecan::protocol_data_types()) t.push_back(d);
  return t;
}

}  // namespace

int dronecan_frames(const std::uint8_t* data, std::size_t size) {
  // Frame stream: [flags][id: 4 bytes LE][data: dlc bytes][dt: 1 byte, x 256 us] per frame;
  // flags: bits 0-3 dlc (values > 8 are kept: the reassembler must reject them), bit 4 a
  // standard frame, bit 5 "timestamp jumps back", bit 6 expire() after this frame.
  // First byte: bit 0 a source filter, bit 1 the reassembler is node 42 (services to it are
  // taken), bit 2 promiscuous. Allocation transfers also go through an allocation server and a
  // client, service responses through a call table.
  static const auto kTypes = fuzz_data_types();
  dronecan::ReassemblerConfig config{2'000'000, 4};
  if (size > 0 && (data[0] & 2U)) config.local_node = 42;
  if (size > 0 && (data[0] & 4U)) config.promiscuous = true;
  dronecan::Reassembler rx(kTypes, config);
  dronecan::AllocationServerConfig server_config;
  server_config.own_node_id = 42;
  server_config.static_nodes.set(20).set(30);
  dronecan::AllocationServer server(server_config, {});
  dronecan::UniqueId client_id{};
  for (std::size_t k = 0; k < client_id.size() && k + 1 < size; ++k) client_id[k] = data[k + 1];
  dronecan::AllocationClient client(dronecan::AllocationClientConfig{client_id, 0, size}, 0);
  dronecan::ServiceCallTable calls;
  for (std::uint8_t k = 0; k < 4; ++k)
    (void)calls.start(11, static_cast<std::uint8_t>(20 + k), k, 0);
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
      const bool response = r.transfer.kind == dronecan::TransferKind::kServiceResponse;
      require(r.transfer.payload.size() <= r.transfer.type->max_payload_for(response),
              "payload within max");
      require(r.transfer.data_type_id == r.transfer.type->id, "transfer id matches its type");
      require(config.promiscuous || r.transfer.destination_node == config.local_node ||
                  r.transfer.kind == dronecan::TransferKind::kMessage ||
                  r.transfer.kind == dronecan::TransferKind::kAnonymousMessage,
              "a service transfer is for us");
      require(r.transfer.kind != dronecan::TransferKind::kAnonymousMessage ||
                  r.transfer.frame_count == 1,
              "anonymous transfers are single-frame");
      decode_all(r.transfer.payload);
      dronecan::Allocation alloc;
      if (r.transfer.type->id == dronecan::Allocation::kType.id && !r.transfer.type->service &&
          dronecan::decode(r.transfer.payload, alloc) == dronecan::DecodeStatus::kOk) {
        const auto reply = server.on_allocation(alloc, r.transfer.source_node, now);
        if (reply) {
          require(reply->unique_id_count <= 16, "server echo within 16 bytes");
          require(reply->node_id == 0 ||
                      (reply->node_id >= 1 && reply->node_id <= 125 && reply->node_id != 42 &&
                       reply->node_id != 20 && reply->node_id != 30),
                  "allocated IDs are free ones");
          client.on_allocation(*reply, 42, now);
        }
        client.on_allocation(alloc, r.transfer.source_node, now);
        (void)client.poll(now);
      }
      if (response) {
        (void)calls.on_response(r.transfer.data_type_id, r.transfer.source_node,
                                r.transfer.transfer_id, now);
      }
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
  require(c.anonymous_transfers + c.service_requests + c.service_responses <= c.transfers,
          "transfer kinds within transfers");
  for (std::size_t a = 0; a < server.table().size(); ++a) {
    for (std::size_t b = 0; b < a; ++b) {
      require(server.table()[a].node_id != server.table()[b].node_id, "one node ID per entry");
      require(server.table()[a].unique_id != server.table()[b].unique_id, "one entry per node");
    }
  }
  const auto& sc = calls.counters();
  require(sc.answered + calls.size() == sc.requests, "every call answered or pending");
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
      // The lines after "%%" as one --set list, the way the commands apply theirs.
      std::istringstream lines(text.substr(split + 4));
      std::vector<std::string> overrides;
      for (std::string line; std::getline(lines, line);) overrides.push_back(line);
      bench::apply_overrides(config, overrides);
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
        bench::apply_overrides(config, c.overrides);  // as tune's check_candidate does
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
