#include "axisbench/dronecan/describe.hpp"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <istream>
#include <set>
#include <span>
#include <tuple>
#include <type_traits>
#include <utility>

#include "axisbench/dronecan/protocol.hpp"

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

// A JSON string body (also used quoted in text): quotes, backslashes and control bytes escaped;
// bytes >= 0x80 as \u00XX, so a name that is not UTF-8 still gives valid JSON.
void append_quoted(std::string& out, std::string_view text) {
  constexpr char kHex[] = "0123456789abcdef";
  out += '"';
  for (char ch : text) {
    const auto c = static_cast<unsigned char>(ch);
    if (c == '"' || c == '\\') {
      out += '\\';
      out += ch;
    } else if (c < 0x20 || c >= 0x7F) {
      out += "\\u00";
      out += kHex[c >> 4U];
      out += kHex[c & 0xFU];
    } else {
      out += ch;
    }
  }
  out += '"';
}

// The field sink: the message visitors below describe each message once, in DSDL order, and
// the sink's syntax decides how a field is written: text ` name=value`, or JSON `"name":value`
// (a non-finite real as null).
enum class Syntax : std::uint8_t { kText, kJson };

struct FieldSink {
  std::string& out;
  Syntax syntax;
  bool first = true;
  void key(std::string_view name) {
    if (syntax == Syntax::kText) {
      out.append(" ").append(name).append("=");
      return;
    }
    if (!first) out += ',';
    first = false;
    out.append("\"").append(name).append("\":");
  }
  bool json() const { return syntax == Syntax::kJson; }
  template <class Int>
  void integer(std::string_view name, Int v) {
    key(name);
    append_int(out, v);
  }
  void real(std::string_view name, float v) {
    key(name);
    append_float(out, v, json());
  }
  void text(std::string_view name, std::string_view v) {
    key(name);
    append_quoted(out, v);
  }
  void bytes(std::string_view name, std::span<const std::uint8_t> v) {
    key(name);
    out += '"';
    append_hex(out, v);
    out += '"';
  }
  template <class T>
  void array(std::string_view name, std::span<const T> values) {
    key(name);
    out += '[';
    for (std::size_t i = 0; i < values.size(); ++i) {
      if (i != 0) out += ',';
      if constexpr (std::is_floating_point_v<T>) {
        append_float(out, values[i], json());
      } else {
        append_int(out, values[i]);
      }
    }
    out += ']';
  }
};

void visit(const RawCommand& m, FieldSink& s) { s.array("cmd", m.commands()); }

void visit(const EscStatus& m, FieldSink& s) {
  s.integer("error_count", m.error_count);
  s.real("voltage", m.voltage);
  s.real("current", m.current);
  s.real("temperature", m.temperature);
  s.integer("rpm", m.rpm);
  s.integer("power_rating_pct", unsigned{m.power_rating_pct});
  s.integer("esc_index", unsigned{m.esc_index});
}

void visit(const RawImu& m, FieldSink& s) {
  s.integer("timestamp_us", m.timestamp_us);
  s.real("integration_interval", m.integration_interval);
  s.array("rate_gyro_latest", std::span<const float>(m.rate_gyro_latest));
  s.array("rate_gyro_integral", std::span<const float>(m.rate_gyro_integral));
  s.array("accelerometer_latest", std::span<const float>(m.accelerometer_latest));
  s.array("accelerometer_integral", std::span<const float>(m.accelerometer_integral));
  s.array("covariance", std::span<const float>(m.covariance.data(), m.covariance_count));
}

void visit(const NodeStatus& m, FieldSink& s) {
  s.integer("uptime_sec", m.uptime_sec);
  s.integer("health", unsigned{m.health});
  s.integer("mode", unsigned{m.mode});
  s.integer("sub_mode", unsigned{m.sub_mode});
  s.integer("vendor_specific_status_code", unsigned{m.vendor_specific_status_code});
}

// Builds "prefix.name" for the fields of nested unions (describe allocates its output anyway).
struct Prefixed {
  std::string buf;
  std::string_view operator()(std::string_view prefix, std::string_view name) {
    buf.assign(prefix).append(".").append(name);
    return buf;
  }
};

void visit_value(std::string_view prefix, const ParamValue& v, FieldSink& s) {
  Prefixed p;
  switch (v.tag) {
    case ParamValue::Tag::kEmpty:
      s.text(prefix, "empty");
      break;
    case ParamValue::Tag::kInteger:
      s.integer(p(prefix, "integer_value"), v.integer_value);
      break;
    case ParamValue::Tag::kReal:
      s.real(p(prefix, "real_value"), v.real_value);
      break;
    case ParamValue::Tag::kBoolean:
      s.integer(p(prefix, "boolean_value"), unsigned{v.boolean_value});
      break;
    case ParamValue::Tag::kString:
      s.text(p(prefix, "string_value"), v.string_view());
      break;
  }
}

void visit_value(std::string_view prefix, const NumericValue& v, FieldSink& s) {
  Prefixed p;
  switch (v.tag) {
    case NumericValue::Tag::kEmpty:
      s.text(prefix, "empty");
      break;
    case NumericValue::Tag::kInteger:
      s.integer(p(prefix, "integer_value"), v.integer_value);
      break;
    case NumericValue::Tag::kReal:
      s.real(p(prefix, "real_value"), v.real_value);
      break;
  }
}

void visit(const Allocation& m, FieldSink& s) {
  s.integer("node_id", unsigned{m.node_id});
  s.integer("first_part_of_unique_id", unsigned{m.first_part_of_unique_id});
  s.bytes("unique_id", m.unique_id_bytes());
}

void visit(const GetNodeInfoRequest&, FieldSink&) {}

void visit(const GetNodeInfoResponse& m, FieldSink& s) {
  s.integer("status.uptime_sec", m.status.uptime_sec);
  s.integer("status.health", unsigned{m.status.health});
  s.integer("status.mode", unsigned{m.status.mode});
  s.integer("status.sub_mode", unsigned{m.status.sub_mode});
  s.integer("status.vendor_specific_status_code", unsigned{m.status.vendor_specific_status_code});
  const SoftwareVersion& sw = m.software_version;
  s.integer("software_version.major", unsigned{sw.major});
  s.integer("software_version.minor", unsigned{sw.minor});
  s.integer("software_version.optional_field_flags", unsigned{sw.optional_field_flags});
  s.integer("software_version.vcs_commit", sw.vcs_commit);
  s.integer("software_version.image_crc", sw.image_crc);
  const HardwareVersion& hw = m.hardware_version;
  s.integer("hardware_version.major", unsigned{hw.major});
  s.integer("hardware_version.minor", unsigned{hw.minor});
  s.bytes("hardware_version.unique_id", hw.unique_id);
  s.bytes(
      "hardware_version.certificate_of_authenticity",
      std::span<const std::uint8_t>(hw.certificate_of_authenticity.data(), hw.certificate_count));
  s.text("name", m.name_view());
}

void visit(const GetSetRequest& m, FieldSink& s) {
  s.integer("index", unsigned{m.index});
  visit_value("value", m.value, s);
  s.text("name", m.name_view());
}

void visit(const GetSetResponse& m, FieldSink& s) {
  visit_value("value", m.value, s);
  visit_value("default_value", m.default_value, s);
  visit_value("max_value", m.max_value, s);
  visit_value("min_value", m.min_value, s);
  s.text("name", m.name_view());
}

void visit(const ExecuteOpcodeRequest& m, FieldSink& s) {
  s.integer("opcode", unsigned{m.opcode});
  s.integer("argument", m.argument);
}

void visit(const ExecuteOpcodeResponse& m, FieldSink& s) {
  s.integer("argument", m.argument);
  s.integer("ok", unsigned{m.ok});
}

void visit(const RestartNodeRequest& m, FieldSink& s) { s.integer("magic_number", m.magic_number); }

void visit(const RestartNodeResponse& m, FieldSink& s) { s.integer("ok", unsigned{m.ok}); }

void visit(const ArmingStatus& m, FieldSink& s) { s.integer("status", unsigned{m.status}); }

void visit(const SafetyState& m, FieldSink& s) { s.integer("status", unsigned{m.status}); }

enum class Kind {
  kRawCommand,
  kEscStatus,
  kRawImu,
  kNodeStatus,
  kAllocation,
  kArmingStatus,
  kSafetyState,
  kGetNodeInfoRequest,
  kGetNodeInfoResponse,
  kGetSetRequest,
  kGetSetResponse,
  kExecuteOpcodeRequest,
  kExecuteOpcodeResponse,
  kRestartNodeRequest,
  kRestartNodeResponse,
  kUnknown
};

Kind kind_of(std::uint16_t id, TransferKind transfer, const MessageIds& ids) {
  if (transfer == TransferKind::kServiceRequest || transfer == TransferKind::kServiceResponse) {
    const bool req = transfer == TransferKind::kServiceRequest;
    if (id == GetNodeInfoRequest::kType.id) {
      return req ? Kind::kGetNodeInfoRequest : Kind::kGetNodeInfoResponse;
    }
    if (id == GetSetRequest::kType.id) return req ? Kind::kGetSetRequest : Kind::kGetSetResponse;
    if (id == ExecuteOpcodeRequest::kType.id) {
      return req ? Kind::kExecuteOpcodeRequest : Kind::kExecuteOpcodeResponse;
    }
    if (id == RestartNodeRequest::kType.id) {
      return req ? Kind::kRestartNodeRequest : Kind::kRestartNodeResponse;
    }
    return Kind::kUnknown;
  }
  if (id == ids.raw_command) return Kind::kRawCommand;
  if (id == ids.esc_status) return Kind::kEscStatus;
  if (id == ids.raw_imu) return Kind::kRawImu;
  if (id == ids.node_status) return Kind::kNodeStatus;
  if (id == Allocation::kType.id) return Kind::kAllocation;
  if (transfer == TransferKind::kAnonymousMessage) return Kind::kUnknown;
  if (id == ArmingStatus::kType.id) return Kind::kArmingStatus;
  if (id == SafetyState::kType.id) return Kind::kSafetyState;
  return Kind::kUnknown;
}

std::string_view name_of(Kind k) {
  switch (k) {
    case Kind::kAllocation:
      return Allocation::kType.name;
    case Kind::kArmingStatus:
      return ArmingStatus::kType.name;
    case Kind::kSafetyState:
      return SafetyState::kType.name;
    case Kind::kGetNodeInfoRequest:
    case Kind::kGetNodeInfoResponse:
      return GetNodeInfoRequest::kType.name;
    case Kind::kGetSetRequest:
    case Kind::kGetSetResponse:
      return GetSetRequest::kType.name;
    case Kind::kExecuteOpcodeRequest:
    case Kind::kExecuteOpcodeResponse:
      return ExecuteOpcodeRequest::kType.name;
    case Kind::kRestartNodeRequest:
    case Kind::kRestartNodeResponse:
      return RestartNodeRequest::kType.name;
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

template <class Msg>
DecodeStatus decode_visit(std::span<const std::uint8_t> payload, FieldSink& sink) {
  Msg m;
  const DecodeStatus st = decode(payload, m);
  if (st == DecodeStatus::kOk) visit(m, sink);
  return st;
}

const char* kind_name(TransferKind k) {
  switch (k) {
    case TransferKind::kMessage:
      return "message";
    case TransferKind::kAnonymousMessage:
      return "anonymous";
    case TransferKind::kServiceRequest:
      return "request";
    case TransferKind::kServiceResponse:
      return "response";
  }
  return "unknown";
}

bool is_service(TransferKind k) {
  return k == TransferKind::kServiceRequest || k == TransferKind::kServiceResponse;
}

// Decodes the payload as `kind` and feeds its fields to `sink`; returns the decode status.
DecodeStatus decode_into(Kind kind, std::span<const std::uint8_t> payload, FieldSink& sink) {
  switch (kind) {
    case Kind::kAllocation:
      return decode_visit<Allocation>(payload, sink);
    case Kind::kArmingStatus:
      return decode_visit<ArmingStatus>(payload, sink);
    case Kind::kSafetyState:
      return decode_visit<SafetyState>(payload, sink);
    case Kind::kGetNodeInfoRequest:
      return decode_visit<GetNodeInfoRequest>(payload, sink);
    case Kind::kGetNodeInfoResponse:
      return decode_visit<GetNodeInfoResponse>(payload, sink);
    case Kind::kGetSetRequest:
      return decode_visit<GetSetRequest>(payload, sink);
    case Kind::kGetSetResponse:
      return decode_visit<GetSetResponse>(payload, sink);
    case Kind::kExecuteOpcodeRequest:
      return decode_visit<ExecuteOpcodeRequest>(payload, sink);
    case Kind::kExecuteOpcodeResponse:
      return decode_visit<ExecuteOpcodeResponse>(payload, sink);
    case Kind::kRestartNodeRequest:
      return decode_visit<RestartNodeRequest>(payload, sink);
    case Kind::kRestartNodeResponse:
      return decode_visit<RestartNodeResponse>(payload, sink);
    case Kind::kRawCommand:
      return decode_visit<RawCommand>(payload, sink);
    case Kind::kEscStatus:
      return decode_visit<EscStatus>(payload, sink);
    case Kind::kRawImu:
      return decode_visit<RawImu>(payload, sink);
    case Kind::kNodeStatus:
      return decode_visit<NodeStatus>(payload, sink);
    case Kind::kUnknown:
      break;
  }
  return DecodeStatus::kOk;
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
  d.kind = t.kind;
  d.destination_node = t.destination_node;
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
  const Kind kind = kind_of(t.data_type_id, t.kind, ids);
  if (kind == Kind::kUnknown) {
    out += is_service(t.kind) ? "service " : "dtid ";
    append_int(out, unsigned{t.data_type_id});
  } else {
    out.append(name_of(kind));
  }
  if (t.kind != TransferKind::kMessage) {
    out.append(" ").append(kind_name(t.kind));
    if (is_service(t.kind)) {
      out += " to ";
      append_int(out, unsigned{t.destination_node});
    }
  }
  out += " tid ";
  append_int(out, unsigned{t.transfer_id});
  const std::size_t fields_at = out.size();
  FieldSink sink{out, Syntax::kText};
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
  const Kind kind = kind_of(t.data_type_id, t.kind, ids);
  out += ",\"type\":";
  if (kind == Kind::kUnknown) {
    out += "null";
  } else {
    out.append("\"").append(name_of(kind)).append("\"");
  }
  if (t.kind != TransferKind::kMessage) {
    out.append(",\"kind\":\"").append(kind_name(t.kind)).append("\"");
    if (is_service(t.kind)) {
      out += ",\"dst\":";
      append_int(out, unsigned{t.destination_node});
    }
  }
  out += ",\"dtid\":";
  append_int(out, unsigned{t.data_type_id});
  out += ",\"tid\":";
  append_int(out, unsigned{t.transfer_id});
  out += ",\"prio\":";
  append_int(out, unsigned{t.priority});
  const std::size_t fields_at = out.size();
  out += ",\"fields\":{";
  FieldSink sink{out, Syntax::kJson};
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

namespace {

// The data types a log is decoded with: the bench's own (at options.ids), then the protocol's
// and the named ones whose ID (and service flag) none before took.
std::vector<DataType> log_data_types(const MessageIds& ids) {
  std::vector<DataType> types;
  for (const DataType& t : bench_data_types(ids)) types.push_back(t);
  for (const DataType& t : protocol_data_types()) {
    const bool clash = std::any_of(types.begin(), types.end(), [&](const DataType& o) {
      return o.id == t.id && o.service == t.service;
    });
    if (!clash) types.push_back(t);
  }
  for (const DataType& t : named_data_types()) {
    if (std::none_of(types.begin(), types.end(), [&](const DataType& o) { return o.id == t.id; }))
      types.push_back(t);
  }
  return types;
}

// The transfers a log starts in the middle of: a frame of a session (source, data type ID,
// kind, destination) the reassembler would take, read before that session's first
// start-of-transfer frame.
class StartWatch {
 public:
  StartWatch(const std::vector<DataType>& types, const std::bitset<128>& accepted)
      : types_(types), accepted_(accepted) {}
  /// True when `frame` continues a transfer whose start the log does not hold.
  bool cut_at_start(const can::CanFrame& frame) {
    if (!frame.extended || frame.dlc < 1 || frame.dlc > can::kMaxDataLength) return false;
    const CanIdFields id = parse_can_id(frame.id);
    const bool service = is_service(id.kind);
    const bool registered = std::any_of(types_.begin(), types_.end(), [&](const DataType& t) {
      return t.id == id.data_type_id && t.service == service;
    });
    if (id.kind == TransferKind::kAnonymousMessage || !registered ||
        !accepted_.test(id.source_node)) {
      return false;
    }
    const auto key = std::make_tuple(id.source_node, id.data_type_id, id.kind, id.destination_node);
    if (parse_tail_byte(frame.data[frame.dlc - 1U]).start_of_transfer) {
      started_.insert(key);
      return false;
    }
    return !started_.contains(key);
  }

 private:
  const std::vector<DataType>& types_;
  const std::bitset<128>& accepted_;
  std::set<std::tuple<std::uint8_t, std::uint16_t, TransferKind, std::uint8_t>> started_;
};

}  // namespace

LogDecodeResult decode_log(std::istream& in, std::string_view source_name,
                           const LogDecodeOptions& options) {
  const std::vector<DataType> types = log_data_types(options.ids);
  ReassemblerConfig rx_config = options.reassembly;
  rx_config.promiscuous = true;  // a log shows every node's calls, not only ours
  Reassembler rx(types, rx_config);
  rx.set_source_filter(options.accepted_sources);
  can::CandumpReader reader(in, std::string(source_name), options.mode);
  reader.set_max_errors_kept(options.max_log_errors_kept);
  reader.set_give_up_after(options.give_up_after_malformed);
  LogDecodeResult result;
  StartWatch start_watch(types, options.accepted_sources);
  can::CandumpEntry entry;
  std::string discard;
  while (reader.next(entry)) {
    if (start_watch.cut_at_start(entry.frame)) {
      ++result.truncated_at_start;
      continue;
    }
    // Time comes from the log itself; sweeping each frame keeps silent senders' stale
    // transfers counted as timeouts at the right moment.
    rx.expire(entry.frame.timestamp_us);
    const RxResult r = rx.push(entry.frame);
    if (r.status != RxStatus::kTransfer) continue;
    result.transfers.push_back(DecodedTransfer::from(r.transfer, entry.line));
    discard.clear();
    FieldSink sink{discard, Syntax::kText};
    const Kind kind = kind_of(r.transfer.data_type_id, r.transfer.kind, options.ids);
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
  // Only when there are any: a log of the bench's own traffic has no service line.
  const std::uint64_t service = r.counters.service_requests + r.counters.service_responses;
  const std::string kinds =
      service + r.counters.anonymous_transfers == 0
          ? std::string()
          : ", of which anonymous " + std::to_string(r.counters.anonymous_transfers) +
                ", service requests " + std::to_string(r.counters.service_requests) +
                ", responses " + std::to_string(r.counters.service_responses);
  out += "transfers " + std::to_string(r.transfers.size()) + " (single-frame " +
         std::to_string(r.counters.single_frame_transfers) + ", multi-frame " +
         std::to_string(r.counters.multi_frame_transfers) + ")" + kinds + ", undecodable " +
         std::to_string(r.decode_errors) + ", incomplete at end " +
         std::to_string(r.incomplete_at_end) + ", truncated at start " +
         std::to_string(r.truncated_at_start) + " frames\n";
  std::string rejected;
  for (const auto& [name, value] : r.counters.named()) {
    if (value == 0 || name == "frames" || name == "transfers" || name == "single_frame_transfers" ||
        name == "multi_frame_transfers" || name == "anonymous_transfers" ||
        name == "service_requests" || name == "service_responses") {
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
