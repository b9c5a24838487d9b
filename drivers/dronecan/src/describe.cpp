#include "axisbench/dronecan/describe.hpp"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <istream>
#include <set>
#include <span>
#include <type_traits>
#include <utility>

namespace axisbench::dronecan {
namespace {

void append_float(std::string& out, float v, bool json) {
  if (!std::isfinite(v)) {
    out += json ? "null" : (std::isnan(v) ? "nan" : (v > 0 ? "inf" : "-inf"));
    return;
  }
  char buf[32];
  const auto r = std::to_chars(buf, buf + sizeof buf, v);
  out.append(buf, r.ptr);
}

template <class Int>
void append_int(std::string& out, Int v) {
  char buf[24];
  const auto r = std::to_chars(buf, buf + sizeof buf, v);
  out.append(buf, r.ptr);
}

void append_time(std::string& out, std::uint64_t us) {
  append_int(out, us / 1'000'000U);
  out += '.';
  const auto frac = std::to_string(us % 1'000'000U);
  out.append(6 - frac.size(), '0').append(frac);
}

void append_hex(std::string& out, std::span<const std::uint8_t> bytes) {
  constexpr char kHex[] = "0123456789abcdef";
  for (std::uint8_t b : bytes) {
    out += kHex[b >> 4];
    out += kHex[b & 0xFU];
  }
}

// Field sinks: the message visitors below describe each message once, in DSDL order, and the
// sinks decide the syntax.
struct TextSink {
  std::string& out;
  void key(std::string_view name) { out.append(" ").append(name).append("="); }
  template <class Int>
  void integer(std::string_view name, Int v) {
    key(name);
    append_int(out, v);
  }
  void real(std::string_view name, float v) {
    key(name);
    append_float(out, v, false);
  }
  template <class T>
  void array(std::string_view name, std::span<const T> values) {
    key(name);
    out += '[';
    for (std::size_t i = 0; i < values.size(); ++i) {
      if (i != 0) out += ',';
      if constexpr (std::is_floating_point_v<T>) {
        append_float(out, values[i], false);
      } else {
        append_int(out, values[i]);
      }
    }
    out += ']';
  }
};

struct JsonSink {
  std::string& out;
  bool first = true;
  void key(std::string_view name) {
    if (!first) out += ',';
    first = false;
    out.append("\"").append(name).append("\":");
  }
  template <class Int>
  void integer(std::string_view name, Int v) {
    key(name);
    append_int(out, v);
  }
  void real(std::string_view name, float v) {
    key(name);
    append_float(out, v, true);
  }
  template <class T>
  void array(std::string_view name, std::span<const T> values) {
    key(name);
    out += '[';
    for (std::size_t i = 0; i < values.size(); ++i) {
      if (i != 0) out += ',';
      if constexpr (std::is_floating_point_v<T>) {
        append_float(out, values[i], true);
      } else {
        append_int(out, values[i]);
      }
    }
    out += ']';
  }
};

template <class Sink>
void visit(const RawCommand& m, Sink& s) {
  s.array("cmd", m.commands());
}

template <class Sink>
void visit(const EscStatus& m, Sink& s) {
  s.integer("error_count", m.error_count);
  s.real("voltage", m.voltage);
  s.real("current", m.current);
  s.real("temperature", m.temperature);
  s.integer("rpm", m.rpm);
  s.integer("power_rating_pct", unsigned{m.power_rating_pct});
  s.integer("esc_index", unsigned{m.esc_index});
}

template <class Sink>
void visit(const RawImu& m, Sink& s) {
  s.integer("timestamp_us", m.timestamp_us);
  s.real("integration_interval", m.integration_interval);
  s.array("rate_gyro_latest", std::span<const float>(m.rate_gyro_latest));
  s.array("rate_gyro_integral", std::span<const float>(m.rate_gyro_integral));
  s.array("accelerometer_latest", std::span<const float>(m.accelerometer_latest));
  s.array("accelerometer_integral", std::span<const float>(m.accelerometer_integral));
  s.array("covariance", std::span<const float>(m.covariance.data(), m.covariance_count));
}

template <class Sink>
void visit(const NodeStatus& m, Sink& s) {
  s.integer("uptime_sec", m.uptime_sec);
  s.integer("health", unsigned{m.health});
  s.integer("mode", unsigned{m.mode});
  s.integer("sub_mode", unsigned{m.sub_mode});
  s.integer("vendor_specific_status_code", unsigned{m.vendor_specific_status_code});
}

enum class Kind { kRawCommand, kEscStatus, kRawImu, kNodeStatus, kUnknown };

Kind kind_of(std::uint16_t id, const MessageIds& ids) {
  if (id == ids.raw_command) return Kind::kRawCommand;
  if (id == ids.esc_status) return Kind::kEscStatus;
  if (id == ids.raw_imu) return Kind::kRawImu;
  if (id == ids.node_status) return Kind::kNodeStatus;
  return Kind::kUnknown;
}

std::string_view name_of(Kind k) {
  switch (k) {
    case Kind::kRawCommand:
      return RawCommand::kType.name;
    case Kind::kEscStatus:
      return EscStatus::kType.name;
    case Kind::kRawImu:
      return RawImu::kType.name;
    case Kind::kNodeStatus:
      return NodeStatus::kType.name;
    case Kind::kUnknown:
      break;
  }
  return {};
}

// Decodes the payload as `kind` and feeds its fields to `sink`; returns the decode status.
template <class Sink>
DecodeStatus decode_into(Kind kind, std::span<const std::uint8_t> payload, Sink& sink) {
  DecodeStatus st = DecodeStatus::kOk;
  switch (kind) {
    case Kind::kRawCommand: {
      RawCommand m;
      if ((st = decode(payload, m)) == DecodeStatus::kOk) visit(m, sink);
      break;
    }
    case Kind::kEscStatus: {
      EscStatus m;
      if ((st = decode(payload, m)) == DecodeStatus::kOk) visit(m, sink);
      break;
    }
    case Kind::kRawImu: {
      RawImu m;
      if ((st = decode(payload, m)) == DecodeStatus::kOk) visit(m, sink);
      break;
    }
    case Kind::kNodeStatus: {
      NodeStatus m;
      if ((st = decode(payload, m)) == DecodeStatus::kOk) visit(m, sink);
      break;
    }
    case Kind::kUnknown:
      break;
  }
  return st;
}

}  // namespace

DecodedTransfer DecodedTransfer::from(const RxTransfer& t, std::size_t line) {
  DecodedTransfer d;
  d.timestamp_us = t.timestamp_us;
  d.last_frame_us = t.last_frame_us;
  d.source_node = t.source_node;
  d.data_type_id = t.data_type_id;
  d.priority = t.priority;
  d.transfer_id = t.transfer_id;
  d.line = line;
  d.payload.assign(t.payload.begin(), t.payload.end());
  return d;
}

std::string describe_text(const DecodedTransfer& t, const MessageIds& ids) {
  std::string out;
  out.reserve(160);
  append_time(out, t.timestamp_us);
  out += " node ";
  append_int(out, unsigned{t.source_node});
  out += ' ';
  const Kind kind = kind_of(t.data_type_id, ids);
  if (kind == Kind::kUnknown) {
    out += "dtid ";
    append_int(out, unsigned{t.data_type_id});
  } else {
    out.append(name_of(kind));
  }
  out += " tid ";
  append_int(out, unsigned{t.transfer_id});
  const std::size_t fields_at = out.size();
  TextSink sink{out};
  const DecodeStatus st = decode_into(kind, t.payload, sink);
  if (kind == Kind::kUnknown || st != DecodeStatus::kOk) {
    out.resize(fields_at);
    if (st != DecodeStatus::kOk) out.append(" error=\"").append(to_string(st)).append("\"");
    out += " payload=";
    append_hex(out, t.payload);
  }
  return out;
}

std::string describe_json(const DecodedTransfer& t, const MessageIds& ids) {
  std::string out;
  out.reserve(200);
  out += "{\"t\":";
  append_time(out, t.timestamp_us);
  out += ",\"t_us\":";  // exact; "t" as a double keeps only ~0.2 us at epoch times
  append_int(out, t.timestamp_us);
  out += ",\"node\":";
  append_int(out, unsigned{t.source_node});
  const Kind kind = kind_of(t.data_type_id, ids);
  out += ",\"type\":";
  if (kind == Kind::kUnknown) {
    out += "null";
  } else {
    out.append("\"").append(name_of(kind)).append("\"");
  }
  out += ",\"dtid\":";
  append_int(out, unsigned{t.data_type_id});
  out += ",\"tid\":";
  append_int(out, unsigned{t.transfer_id});
  out += ",\"prio\":";
  append_int(out, unsigned{t.priority});
  const std::size_t fields_at = out.size();
  out += ",\"fields\":{";
  JsonSink sink{out};
  const DecodeStatus st = decode_into(kind, t.payload, sink);
  if (kind == Kind::kUnknown || st != DecodeStatus::kOk) {
    out.resize(fields_at);
    if (st != DecodeStatus::kOk) out.append(",\"error\":\"").append(to_string(st)).append("\"");
    out += ",\"payload\":\"";
    append_hex(out, t.payload);
    out += "\"}";
  } else {
    out += "}}";
  }
  return out;
}

std::string counters_json(const RxCounters& counters) {
  std::string out = "{";
  bool first = true;
  for (const auto& [name, value] : counters.named()) {
    if (!first) out += ',';
    first = false;
    out.append("\"").append(name).append("\":");
    append_int(out, value);
  }
  out += '}';
  return out;
}

LogDecodeResult decode_log(std::istream& in, std::string_view source_name,
                           const LogDecodeOptions& options) {
  const auto types = bench_data_types(options.ids);
  Reassembler rx(types, options.reassembly);
  rx.set_source_filter(options.accepted_sources);
  can::CandumpReader reader(in, std::string(source_name), options.mode);
  reader.set_max_errors_kept(options.max_log_errors_kept);
  reader.set_give_up_after(options.give_up_after_malformed);
  LogDecodeResult result;
  can::CandumpEntry entry;
  // (source node, data type id) pairs whose first start-of-transfer frame has been read.
  std::set<std::pair<std::uint8_t, std::uint16_t>> started;
  while (reader.next(entry)) {
    const can::CanFrame& frame = entry.frame;
    if (frame.extended && frame.dlc >= 1 && frame.dlc <= can::kMaxDataLength) {
      const CanIdFields id = parse_can_id(frame.id);
      const bool registered = std::any_of(
          types.begin(), types.end(), [&](const DataType& t) { return t.id == id.data_type_id; });
      if (id.kind == TransferKind::kMessage && registered &&
          options.accepted_sources.test(id.source_node)) {
        const auto key = std::make_pair(id.source_node, id.data_type_id);
        if (parse_tail_byte(frame.data[frame.dlc - 1U]).start_of_transfer) {
          started.insert(key);
        } else if (!started.contains(key)) {
          ++result.truncated_at_start;
          continue;
        }
      }
    }
    // Time comes from the log itself; sweeping each frame keeps silent senders' stale
    // transfers counted as timeouts at the right moment.
    rx.expire(entry.frame.timestamp_us);
    const RxResult r = rx.push(entry.frame);
    if (r.status != RxStatus::kTransfer) continue;
    result.transfers.push_back(DecodedTransfer::from(r.transfer, entry.line));
    std::string discard;
    TextSink sink{discard};
    const Kind kind = kind_of(r.transfer.data_type_id, options.ids);
    if (decode_into(kind, r.transfer.payload, sink) != DecodeStatus::kOk) ++result.decode_errors;
  }
  result.counters = rx.counters();
  result.log_errors = reader.errors();
  result.malformed_lines = reader.error_count();
  result.gave_up = reader.gave_up();
  result.lines = reader.lines_read();
  result.frames = reader.frames_read();
  result.incomplete_at_end = rx.transfers_in_progress();
  return result;
}

std::string summary_text(const LogDecodeResult& r) {
  std::string out;
  out += "lines " + std::to_string(r.lines) + ", frames " + std::to_string(r.frames) +
         ", malformed lines " + std::to_string(std::max(r.malformed_lines, r.log_errors.size())) +
         (r.gave_up ? " (stopped reading: no frame parsed)" : "") + "\n";
  out += "transfers " + std::to_string(r.transfers.size()) + " (single-frame " +
         std::to_string(r.counters.single_frame_transfers) + ", multi-frame " +
         std::to_string(r.counters.multi_frame_transfers) + "), undecodable " +
         std::to_string(r.decode_errors) + ", incomplete at end " +
         std::to_string(r.incomplete_at_end) + ", truncated at start " +
         std::to_string(r.truncated_at_start) + " frames\n";
  std::string rejected;
  for (const auto& [name, value] : r.counters.named()) {
    if (value == 0 || name == "frames" || name == "transfers" || name == "single_frame_transfers" ||
        name == "multi_frame_transfers") {
      continue;
    }
    rejected.append(rejected.empty() ? "" : ", ")
        .append(name)
        .append(" ")
        .append(std::to_string(value));
  }
  out += "rejections: " + (rejected.empty() ? std::string("none") : rejected) + "\n";
  return out;
}

}  // namespace axisbench::dronecan
