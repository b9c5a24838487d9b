#include "axisbench/dronecan/protocol.hpp"

#include <algorithm>
#include <bit>

#include "axisbench/dronecan/bits.hpp"

namespace axisbench::dronecan {
namespace {

bool same_bits(float a, float b) noexcept {
  return std::bit_cast<std::uint32_t>(a) == std::bit_cast<std::uint32_t>(b);
}

template <class T, std::size_t N>
bool same_prefix(const std::array<T, N>& a, const std::array<T, N>& b, std::size_t n) noexcept {
  return std::equal(a.begin(), a.begin() + static_cast<std::ptrdiff_t>(std::min(n, N)), b.begin());
}

template <std::size_t N>
bool copy_text(std::string_view text, std::array<char, N>& out, std::uint8_t& count) noexcept {
  const std::size_t n = std::min(text.size(), N);
  std::copy_n(text.begin(), n, out.begin());
  count = static_cast<std::uint8_t>(n);
  return n == text.size();
}

std::int64_t saturate(std::int64_t v, std::int64_t lo, std::int64_t hi) noexcept {
  return std::clamp(v, lo, hi);
}

DecodeStatus exact_bytes(std::size_t bits, std::size_t payload_size) noexcept {
  const std::size_t need = (bits + 7U) / 8U;
  if (payload_size < need) return DecodeStatus::kTooShort;
  if (payload_size > need) return DecodeStatus::kTooLong;
  return DecodeStatus::kOk;
}

std::optional<std::size_t> finish(const BitWriter& w) noexcept {
  if (w.overflow()) return std::nullopt;
  return w.byte_length();
}

// A TAO uint8 tail: every remaining whole byte. The fields before it end on a byte boundary
// in every type here, so any leftover bits would be a torn payload.
template <class T, std::size_t N>
DecodeStatus read_tail(BitReader& r, std::array<T, N>& out, std::uint8_t& count) noexcept {
  const std::size_t rest = r.bits_remaining();
  if (rest % 8U != 0 || rest / 8U > N) return DecodeStatus::kBadArrayLength;
  count = static_cast<std::uint8_t>(rest / 8U);
  for (std::size_t i = 0; i < count; ++i) out[i] = static_cast<T>(r.read_unsigned(8));
  return DecodeStatus::kOk;
}

template <class T, std::size_t N>
void write_bytes(BitWriter& w, const std::array<T, N>& data, std::size_t count) noexcept {
  for (std::size_t i = 0; i < count && i < N; ++i) {
    w.write_unsigned(static_cast<std::uint8_t>(data[i]), 8);
  }
}

// --- nested types -----------------------------------------------------------------------------

void write(BitWriter& w, const NodeStatus& m) noexcept {
  std::array<std::uint8_t, NodeStatus::kMaxEncodedSize> b{};
  (void)encode(m, b);
  for (std::uint8_t x : b) w.write_unsigned(x, 8);
}

void write(BitWriter& w, const SoftwareVersion& m) noexcept {
  w.write_unsigned(m.major, 8);
  w.write_unsigned(m.minor, 8);
  w.write_unsigned(m.optional_field_flags, 8);
  w.write_unsigned(m.vcs_commit, 32);
  w.write_unsigned(m.image_crc, 64);
}

void read(BitReader& r, SoftwareVersion& m) noexcept {
  m.major = static_cast<std::uint8_t>(r.read_unsigned(8));
  m.minor = static_cast<std::uint8_t>(r.read_unsigned(8));
  m.optional_field_flags = static_cast<std::uint8_t>(r.read_unsigned(8));
  m.vcs_commit = static_cast<std::uint32_t>(r.read_unsigned(32));
  m.image_crc = r.read_unsigned(64);
}

void write(BitWriter& w, const ParamValue& v) noexcept {
  w.write_unsigned(static_cast<std::uint8_t>(v.tag), 3);
  switch (v.tag) {
    case ParamValue::Tag::kEmpty:
      break;
    case ParamValue::Tag::kInteger:
      w.write_signed(v.integer_value, 64);
      break;
    case ParamValue::Tag::kReal:
      w.write_float32(v.real_value);
      break;
    case ParamValue::Tag::kBoolean:
      w.write_unsigned(v.boolean_value, 8);
      break;
    case ParamValue::Tag::kString:
      w.write_unsigned(std::min<std::size_t>(v.string_count, ParamValue::kMaxString), 8);
      write_bytes(w, v.string_value, v.string_count);
      break;
  }
}

DecodeStatus read(BitReader& r, ParamValue& v) noexcept {
  if (r.bits_remaining() < 3) return DecodeStatus::kTooShort;
  const auto tag = r.read_unsigned(3);
  if (tag > 4) return DecodeStatus::kBadUnionTag;
  v = ParamValue{};
  v.tag = static_cast<ParamValue::Tag>(tag);
  const std::size_t need = v.tag == ParamValue::Tag::kInteger ? 64
                           : v.tag == ParamValue::Tag::kReal  ? 32
                           : v.tag == ParamValue::Tag::kEmpty ? 0
                                                              : 8;
  if (r.bits_remaining() < need) return DecodeStatus::kTooShort;
  switch (v.tag) {
    case ParamValue::Tag::kEmpty:
      break;
    case ParamValue::Tag::kInteger:
      v.integer_value = r.read_signed(64);
      break;
    case ParamValue::Tag::kReal:
      v.real_value = r.read_float32();
      break;
    case ParamValue::Tag::kBoolean:
      v.boolean_value = static_cast<std::uint8_t>(r.read_unsigned(8));
      break;
    case ParamValue::Tag::kString: {
      const auto n = r.read_unsigned(8);
      if (n > ParamValue::kMaxString) return DecodeStatus::kBadArrayLength;
      if (r.bits_remaining() < n * 8U) return DecodeStatus::kTooShort;
      v.string_count = static_cast<std::uint8_t>(n);
      for (std::size_t i = 0; i < n; ++i) {
        v.string_value[i] = static_cast<char>(r.read_unsigned(8));
      }
      break;
    }
  }
  return DecodeStatus::kOk;
}

void write(BitWriter& w, const NumericValue& v) noexcept {
  w.write_unsigned(static_cast<std::uint8_t>(v.tag), 2);
  if (v.tag == NumericValue::Tag::kInteger) w.write_signed(v.integer_value, 64);
  if (v.tag == NumericValue::Tag::kReal) w.write_float32(v.real_value);
}

DecodeStatus read(BitReader& r, NumericValue& v) noexcept {
  if (r.bits_remaining() < 2) return DecodeStatus::kTooShort;
  const auto tag = r.read_unsigned(2);
  if (tag > 2) return DecodeStatus::kBadUnionTag;
  v = NumericValue{};
  v.tag = static_cast<NumericValue::Tag>(tag);
  const std::size_t need =
      v.tag == NumericValue::Tag::kInteger ? 64 : (v.tag == NumericValue::Tag::kReal ? 32 : 0);
  if (r.bits_remaining() < need) return DecodeStatus::kTooShort;
  if (v.tag == NumericValue::Tag::kInteger) v.integer_value = r.read_signed(64);
  if (v.tag == NumericValue::Tag::kReal) v.real_value = r.read_float32();
  return DecodeStatus::kOk;
}

// Void padding: DSDL says write zeros; readers skip it.
void skip(BitReader& r, unsigned bits) noexcept { (void)r.read_unsigned(bits); }

}  // namespace

// --- equality -----------------------------------------------------------------------------------

bool operator==(const Allocation& a, const Allocation& b) noexcept {
  return a.node_id == b.node_id && a.first_part_of_unique_id == b.first_part_of_unique_id &&
         a.unique_id_count == b.unique_id_count &&
         same_prefix(a.unique_id, b.unique_id, a.unique_id_count);
}

bool operator==(const HardwareVersion& a, const HardwareVersion& b) noexcept {
  return a.major == b.major && a.minor == b.minor && a.unique_id == b.unique_id &&
         a.certificate_count == b.certificate_count &&
         same_prefix(a.certificate_of_authenticity, b.certificate_of_authenticity,
                     a.certificate_count);
}

bool operator==(const GetNodeInfoResponse& a, const GetNodeInfoResponse& b) noexcept {
  return a.status == b.status && a.software_version == b.software_version &&
         a.hardware_version == b.hardware_version && a.name_view() == b.name_view();
}

bool operator==(const ParamValue& a, const ParamValue& b) noexcept {
  if (a.tag != b.tag) return false;
  switch (a.tag) {
    case ParamValue::Tag::kEmpty:
      return true;
    case ParamValue::Tag::kInteger:
      return a.integer_value == b.integer_value;
    case ParamValue::Tag::kReal:
      return same_bits(a.real_value, b.real_value);
    case ParamValue::Tag::kBoolean:
      return a.boolean_value == b.boolean_value;
    case ParamValue::Tag::kString:
      return a.string_view() == b.string_view();
  }
  return false;
}

bool operator==(const NumericValue& a, const NumericValue& b) noexcept {
  if (a.tag != b.tag) return false;
  if (a.tag == NumericValue::Tag::kInteger) return a.integer_value == b.integer_value;
  if (a.tag == NumericValue::Tag::kReal) return same_bits(a.real_value, b.real_value);
  return true;
}

bool operator==(const GetSetRequest& a, const GetSetRequest& b) noexcept {
  return a.index == b.index && a.value == b.value && a.name_view() == b.name_view();
}

bool operator==(const GetSetResponse& a, const GetSetResponse& b) noexcept {
  return a.value == b.value && a.default_value == b.default_value && a.max_value == b.max_value &&
         a.min_value == b.min_value && a.name_view() == b.name_view();
}

// --- helpers ------------------------------------------------------------------------------------

bool GetNodeInfoResponse::set_name(std::string_view text) noexcept {
  return copy_text(text, name, name_count);
}
bool GetSetRequest::set_name(std::string_view text) noexcept {
  return copy_text(text, name, name_count);
}
bool GetSetResponse::set_name(std::string_view text) noexcept {
  return copy_text(text, name, name_count);
}

ParamValue ParamValue::integer(std::int64_t v) noexcept {
  ParamValue p;
  p.tag = Tag::kInteger;
  p.integer_value = v;
  return p;
}
ParamValue ParamValue::real(float v) noexcept {
  ParamValue p;
  p.tag = Tag::kReal;
  p.real_value = v;
  return p;
}
ParamValue ParamValue::boolean(bool v) noexcept {
  ParamValue p;
  p.tag = Tag::kBoolean;
  p.boolean_value = v ? 1 : 0;
  return p;
}
ParamValue ParamValue::string(std::string_view v) noexcept {
  ParamValue p;
  p.tag = Tag::kString;
  (void)copy_text(v, p.string_value, p.string_count);
  return p;
}

// --- Allocation ---------------------------------------------------------------------------------

std::optional<std::size_t> encode(const Allocation& msg, std::span<std::uint8_t> out) noexcept {
  if (msg.unique_id_count > msg.unique_id.size()) return std::nullopt;
  BitWriter w(out);
  w.write_unsigned(std::min<std::uint8_t>(msg.node_id, kMaxNodeId), 7);
  w.write_bool(msg.first_part_of_unique_id);
  write_bytes(w, msg.unique_id, msg.unique_id_count);
  return finish(w);
}

DecodeStatus decode(std::span<const std::uint8_t> payload, Allocation& out) noexcept {
  if (payload.empty()) return DecodeStatus::kTooShort;
  BitReader r(payload);
  out.node_id = static_cast<std::uint8_t>(r.read_unsigned(7));
  out.first_part_of_unique_id = r.read_bool();
  return read_tail(r, out.unique_id, out.unique_id_count);
}

// --- GetNodeInfo --------------------------------------------------------------------------------

std::optional<std::size_t> encode(const GetNodeInfoRequest&, std::span<std::uint8_t>) noexcept {
  return std::size_t{0};
}

DecodeStatus decode(std::span<const std::uint8_t> payload, GetNodeInfoRequest&) noexcept {
  return payload.empty() ? DecodeStatus::kOk : DecodeStatus::kTooLong;
}

std::optional<std::size_t> encode(const GetNodeInfoResponse& msg,
                                  std::span<std::uint8_t> out) noexcept {
  const HardwareVersion& hw = msg.hardware_version;
  if (msg.name_count > GetNodeInfoResponse::kMaxName) return std::nullopt;
  BitWriter w(out);
  write(w, msg.status);
  write(w, msg.software_version);
  w.write_unsigned(hw.major, 8);
  w.write_unsigned(hw.minor, 8);
  write_bytes(w, hw.unique_id, hw.unique_id.size());
  w.write_unsigned(hw.certificate_count, 8);
  write_bytes(w, hw.certificate_of_authenticity, hw.certificate_count);
  write_bytes(w, msg.name, msg.name_count);
  return finish(w);
}

DecodeStatus decode(std::span<const std::uint8_t> payload, GetNodeInfoResponse& out) noexcept {
  constexpr std::size_t kFixed = 7 + 15 + 2 + 16 + 1;  // up to the certificate's bytes
  if (payload.size() < kFixed) return DecodeStatus::kTooShort;
  if (decode(payload.first(NodeStatus::kMaxEncodedSize), out.status) != DecodeStatus::kOk) {
    return DecodeStatus::kTooShort;
  }
  BitReader r(payload.subspan(NodeStatus::kMaxEncodedSize));
  read(r, out.software_version);
  HardwareVersion& hw = out.hardware_version;
  hw.major = static_cast<std::uint8_t>(r.read_unsigned(8));
  hw.minor = static_cast<std::uint8_t>(r.read_unsigned(8));
  for (std::uint8_t& b : hw.unique_id) b = static_cast<std::uint8_t>(r.read_unsigned(8));
  const auto cert = r.read_unsigned(8);  // <= 255 by width
  if (r.bits_remaining() < cert * 8U) return DecodeStatus::kTooShort;
  hw.certificate_count = static_cast<std::uint8_t>(cert);
  for (std::size_t i = 0; i < cert; ++i) {
    hw.certificate_of_authenticity[i] = static_cast<std::uint8_t>(r.read_unsigned(8));
  }
  return read_tail(r, out.name, out.name_count);
}

// --- param.GetSet -------------------------------------------------------------------------------

std::optional<std::size_t> encode(const GetSetRequest& msg, std::span<std::uint8_t> out) noexcept {
  if (msg.name_count > GetSetRequest::kMaxName || msg.value.string_count > ParamValue::kMaxString) {
    return std::nullopt;
  }
  BitWriter w(out);
  w.write_unsigned(std::min(msg.index, GetSetRequest::kMaxIndex), 13);
  write(w, msg.value);
  write_bytes(w, msg.name, msg.name_count);
  return finish(w);
}

DecodeStatus decode(std::span<const std::uint8_t> payload, GetSetRequest& out) noexcept {
  if (payload.size() < 2) return DecodeStatus::kTooShort;
  BitReader r(payload);
  out.index = static_cast<std::uint16_t>(r.read_unsigned(13));
  if (const DecodeStatus s = read(r, out.value); s != DecodeStatus::kOk) return s;
  return read_tail(r, out.name, out.name_count);
}

std::optional<std::size_t> encode(const GetSetResponse& msg, std::span<std::uint8_t> out) noexcept {
  if (msg.name_count > GetSetResponse::kMaxName ||
      msg.value.string_count > ParamValue::kMaxString ||
      msg.default_value.string_count > ParamValue::kMaxString) {
    return std::nullopt;
  }
  BitWriter w(out);
  w.write_unsigned(0, 5);
  write(w, msg.value);
  w.write_unsigned(0, 5);
  write(w, msg.default_value);
  w.write_unsigned(0, 6);
  write(w, msg.max_value);
  w.write_unsigned(0, 6);
  write(w, msg.min_value);
  write_bytes(w, msg.name, msg.name_count);
  return finish(w);
}

DecodeStatus decode(std::span<const std::uint8_t> payload, GetSetResponse& out) noexcept {
  BitReader r(payload);
  if (r.bits_remaining() < 5) return DecodeStatus::kTooShort;
  skip(r, 5);
  if (const DecodeStatus s = read(r, out.value); s != DecodeStatus::kOk) return s;
  if (r.bits_remaining() < 5) return DecodeStatus::kTooShort;
  skip(r, 5);
  if (const DecodeStatus s = read(r, out.default_value); s != DecodeStatus::kOk) return s;
  if (r.bits_remaining() < 6) return DecodeStatus::kTooShort;
  skip(r, 6);
  if (const DecodeStatus s = read(r, out.max_value); s != DecodeStatus::kOk) return s;
  if (r.bits_remaining() < 6) return DecodeStatus::kTooShort;
  skip(r, 6);
  if (const DecodeStatus s = read(r, out.min_value); s != DecodeStatus::kOk) return s;
  return read_tail(r, out.name, out.name_count);
}

// --- param.ExecuteOpcode, RestartNode -----------------------------------------------------------

std::optional<std::size_t> encode(const ExecuteOpcodeRequest& msg,
                                  std::span<std::uint8_t> out) noexcept {
  BitWriter w(out);
  w.write_unsigned(msg.opcode, 8);
  w.write_signed(saturate(msg.argument, ExecuteOpcodeRequest::kArgumentMin,
                          ExecuteOpcodeRequest::kArgumentMax),
                 48);
  return finish(w);
}

DecodeStatus decode(std::span<const std::uint8_t> payload, ExecuteOpcodeRequest& out) noexcept {
  if (const DecodeStatus s = exact_bytes(56, payload.size()); s != DecodeStatus::kOk) return s;
  BitReader r(payload);
  out.opcode = static_cast<std::uint8_t>(r.read_unsigned(8));
  out.argument = r.read_signed(48);
  return DecodeStatus::kOk;
}

std::optional<std::size_t> encode(const ExecuteOpcodeResponse& msg,
                                  std::span<std::uint8_t> out) noexcept {
  BitWriter w(out);
  w.write_signed(saturate(msg.argument, ExecuteOpcodeRequest::kArgumentMin,
                          ExecuteOpcodeRequest::kArgumentMax),
                 48);
  w.write_bool(msg.ok);
  return finish(w);
}

DecodeStatus decode(std::span<const std::uint8_t> payload, ExecuteOpcodeResponse& out) noexcept {
  if (const DecodeStatus s = exact_bytes(49, payload.size()); s != DecodeStatus::kOk) return s;
  BitReader r(payload);
  out.argument = r.read_signed(48);
  out.ok = r.read_bool();
  return DecodeStatus::kOk;
}

std::optional<std::size_t> encode(const RestartNodeRequest& msg,
                                  std::span<std::uint8_t> out) noexcept {
  BitWriter w(out);
  w.write_unsigned(std::min<std::uint64_t>(msg.magic_number, (std::uint64_t{1} << 40U) - 1U), 40);
  return finish(w);
}

DecodeStatus decode(std::span<const std::uint8_t> payload, RestartNodeRequest& out) noexcept {
  if (const DecodeStatus s = exact_bytes(40, payload.size()); s != DecodeStatus::kOk) return s;
  BitReader r(payload);
  out.magic_number = r.read_unsigned(40);
  return DecodeStatus::kOk;
}

std::optional<std::size_t> encode(const RestartNodeResponse& msg,
                                  std::span<std::uint8_t> out) noexcept {
  BitWriter w(out);
  w.write_bool(msg.ok);
  return finish(w);
}

DecodeStatus decode(std::span<const std::uint8_t> payload, RestartNodeResponse& out) noexcept {
  if (const DecodeStatus s = exact_bytes(1, payload.size()); s != DecodeStatus::kOk) return s;
  out.ok = (payload[0] & 0x80U) != 0;
  return DecodeStatus::kOk;
}

// --- ArmingStatus, SafetyState ------------------------------------------------------------------

std::optional<std::size_t> encode(const ArmingStatus& msg, std::span<std::uint8_t> out) noexcept {
  if (out.empty()) return std::nullopt;
  out[0] = msg.status;
  return std::size_t{1};
}

DecodeStatus decode(std::span<const std::uint8_t> payload, ArmingStatus& out) noexcept {
  if (const DecodeStatus s = exact_bytes(8, payload.size()); s != DecodeStatus::kOk) return s;
  out.status = payload[0];
  return DecodeStatus::kOk;
}

std::optional<std::size_t> encode(const SafetyState& msg, std::span<std::uint8_t> out) noexcept {
  if (out.empty()) return std::nullopt;
  out[0] = msg.status;
  return std::size_t{1};
}

DecodeStatus decode(std::span<const std::uint8_t> payload, SafetyState& out) noexcept {
  if (const DecodeStatus s = exact_bytes(8, payload.size()); s != DecodeStatus::kOk) return s;
  out.status = payload[0];
  return DecodeStatus::kOk;
}

std::array<DataType, 7> protocol_data_types() noexcept {
  return {Allocation::kType,         ArmingStatus::kType,  SafetyState::kType,
          GetNodeInfoRequest::kType, GetSetRequest::kType, ExecuteOpcodeRequest::kType,
          RestartNodeRequest::kType};
}

}  // namespace axisbench::dronecan
