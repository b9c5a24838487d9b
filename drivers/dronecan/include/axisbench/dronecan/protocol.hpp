// The DroneCAN protocol-level types a rig node needs beyond the bench's four messages:
// node-ID allocation, node info, parameters, restart, and the arming/safety broadcasts.
// Layouts as the public DSDL (github.com/dronecan/DSDL) defines them; signatures and maximum
// sizes as pydronecan computes them from those definitions (see tests/dronecan/test_protocol.cpp
// for the versions and the golden payloads).
//
// Classic CAN layout only: the last dynamic array of the top-level type uses tail array
// optimization (no length prefix: its length follows from the payload size); dynamic arrays
// nested elsewhere (HardwareVersion.certificate_of_authenticity, param.Value.string_value) keep
// their prefix. Unions carry a tag of ceil(log2(fields)) bits before the active field. Integer
// fields saturate on encode (DSDL's default cast mode); void fields are written as zero and
// ignored on decode, as pydronecan and libcanard do.
//
// Decoding checks lengths exactly, like messages.hpp: a fixed-size type must be exactly its
// size; a TAO tail takes the remaining whole bytes and must not exceed its bound. No heap, every
// call O(payload size).
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <span>
#include <string_view>

#include "axisbench/dronecan/messages.hpp"
#include "axisbench/dronecan/transport.hpp"

namespace axisbench::dronecan {

/// A node's 128-bit unique ID (uavcan.protocol.HardwareVersion.unique_id).
using UniqueId = std::array<std::uint8_t, 16>;

/// uavcan.protocol.dynamic_node_id.Allocation (message 1): `uint7 node_id`,
/// `bool first_part_of_unique_id`, `uint8[<=16] unique_id` (TAO). Sent anonymously by a node
/// asking for an ID (up to 6 unique-ID bytes per request, so every request is one frame), and
/// by the allocator (non-anonymous) echoing the unique-ID bytes it has so far.
struct Allocation {
  static constexpr DataType kType{1, 0x0B2A812620A11D40ULL, 18,
                                  "uavcan.protocol.dynamic_node_id.Allocation"};
  static constexpr std::size_t kMaxEncodedSize = 17;  ///< TAO: 1 + 16 bytes.
  static constexpr std::size_t kMaxUniqueIdInRequest = 6;
  // DSDL constants (milliseconds there), as microseconds.
  static constexpr std::uint64_t kMinRequestPeriodUs = 600'000;
  static constexpr std::uint64_t kMaxRequestPeriodUs = 1'000'000;
  static constexpr std::uint64_t kMaxFollowupDelayUs = 400'000;
  static constexpr std::uint64_t kFollowupTimeoutUs = 500'000;

  std::uint8_t node_id = 0;  ///< uint7: preferred (anonymous) or allocated (from the allocator).
  bool first_part_of_unique_id = false;
  std::array<std::uint8_t, 16> unique_id{};
  std::uint8_t unique_id_count = 0;  ///< Valid entries of `unique_id`, 0..16.

  std::span<const std::uint8_t> unique_id_bytes() const noexcept {
    return {unique_id.data(), unique_id_count};
  }
  friend bool operator==(const Allocation& a, const Allocation& b) noexcept;
};

/// uavcan.protocol.SoftwareVersion (nested), 15 bytes.
struct SoftwareVersion {
  static constexpr std::uint8_t kFlagVcsCommit = 1;
  static constexpr std::uint8_t kFlagImageCrc = 2;
  std::uint8_t major = 0;
  std::uint8_t minor = 0;
  std::uint8_t optional_field_flags = 0;
  std::uint32_t vcs_commit = 0;
  std::uint64_t image_crc = 0;
  friend bool operator==(const SoftwareVersion&, const SoftwareVersion&) noexcept = default;
};

/// uavcan.protocol.HardwareVersion (nested): 18 bytes + 1 + the certificate (length-prefixed,
/// as it is not the tail of GetNodeInfo's response).
struct HardwareVersion {
  static constexpr std::size_t kMaxCertificate = 255;
  std::uint8_t major = 0;
  std::uint8_t minor = 0;
  UniqueId unique_id{};
  std::array<std::uint8_t, kMaxCertificate> certificate_of_authenticity{};
  std::uint8_t certificate_count = 0;
  friend bool operator==(const HardwareVersion& a, const HardwareVersion& b) noexcept;
};

/// uavcan.protocol.GetNodeInfo (service 1). The request is empty.
struct GetNodeInfoRequest {
  static constexpr DataType kType{1,  0xEE468A8121C46A9EULL, 0, "uavcan.protocol.GetNodeInfo", true,
                                  377};
  static constexpr std::size_t kMaxEncodedSize = 0;
  friend bool operator==(const GetNodeInfoRequest&, const GetNodeInfoRequest&) noexcept = default;
};

/// GetNodeInfo response: NodeStatus, SoftwareVersion, HardwareVersion, `uint8[<=80] name`
/// (TAO), e.g. "org.ardupilot.ap_periph".
struct GetNodeInfoResponse {
  static constexpr DataType kType = GetNodeInfoRequest::kType;
  static constexpr std::size_t kMaxName = 80;
  static constexpr std::size_t kMaxEncodedSize = 7 + 15 + 18 + 1 + 255 + 80;  // 376

  NodeStatus status{};
  SoftwareVersion software_version{};
  HardwareVersion hardware_version{};
  std::array<char, kMaxName> name{};
  std::uint8_t name_count = 0;

  std::string_view name_view() const noexcept { return {name.data(), name_count}; }
  /// Copies `text`, cut to kMaxName bytes. Returns false when it was cut.
  bool set_name(std::string_view text) noexcept;
  friend bool operator==(const GetNodeInfoResponse& a, const GetNodeInfoResponse& b) noexcept;
};

/// uavcan.protocol.param.Value (nested union, 3-bit tag): empty, int64, float32, uint8 boolean,
/// uint8[<=128] string (length-prefixed: Value is never the tail of GetSet).
struct ParamValue {
  enum class Tag : std::uint8_t { kEmpty = 0, kInteger = 1, kReal = 2, kBoolean = 3, kString = 4 };
  static constexpr std::size_t kMaxString = 128;
  Tag tag = Tag::kEmpty;
  std::int64_t integer_value = 0;
  float real_value = 0;
  std::uint8_t boolean_value = 0;
  std::array<char, kMaxString> string_value{};
  std::uint8_t string_count = 0;

  static ParamValue integer(std::int64_t v) noexcept;
  static ParamValue real(float v) noexcept;
  static ParamValue boolean(bool v) noexcept;
  /// Cut to kMaxString bytes.
  static ParamValue string(std::string_view v) noexcept;
  std::string_view string_view() const noexcept { return {string_value.data(), string_count}; }
  /// Equal tags and equal active fields (floats by bit pattern).
  friend bool operator==(const ParamValue& a, const ParamValue& b) noexcept;
};

/// uavcan.protocol.param.NumericValue (nested union, 2-bit tag): empty, int64, float32.
struct NumericValue {
  enum class Tag : std::uint8_t { kEmpty = 0, kInteger = 1, kReal = 2 };
  Tag tag = Tag::kEmpty;
  std::int64_t integer_value = 0;
  float real_value = 0;
  friend bool operator==(const NumericValue& a, const NumericValue& b) noexcept;
};

/// uavcan.protocol.param.GetSet (service 11) request: `uint13 index`, Value, `uint8[<=92] name`
/// (TAO). An empty name means "by index"; a non-empty value means "set".
struct GetSetRequest {
  static constexpr DataType kType{
      11, 0xA7B622F939D1A4D5ULL, 224, "uavcan.protocol.param.GetSet", true, 371};
  static constexpr std::size_t kMaxName = 92;
  static constexpr std::uint16_t kMaxIndex = 8191;
  static constexpr std::size_t kMaxEncodedSize = 2 + 1 + 128 + 92;  // 223 (TAO name)

  std::uint16_t index = 0;  ///< uint13, saturated on encode.
  ParamValue value{};
  std::array<char, kMaxName> name{};
  std::uint8_t name_count = 0;

  std::string_view name_view() const noexcept { return {name.data(), name_count}; }
  bool set_name(std::string_view text) noexcept;  ///< Cut to kMaxName; false when cut.
  friend bool operator==(const GetSetRequest& a, const GetSetRequest& b) noexcept;
};

/// GetSet response: void5, Value value, void5, Value default_value, void6, NumericValue
/// max_value, void6, NumericValue min_value, `uint8[<=92] name` (TAO). An empty name (and empty
/// value) means "no such parameter".
struct GetSetResponse {
  static constexpr DataType kType = GetSetRequest::kType;
  static constexpr std::size_t kMaxName = 92;
  static constexpr std::size_t kMaxEncodedSize = 130 + 130 + 9 + 9 + 92;  // 370

  ParamValue value{};
  ParamValue default_value{};
  NumericValue max_value{};
  NumericValue min_value{};
  std::array<char, kMaxName> name{};
  std::uint8_t name_count = 0;

  std::string_view name_view() const noexcept { return {name.data(), name_count}; }
  bool set_name(std::string_view text) noexcept;
  friend bool operator==(const GetSetResponse& a, const GetSetResponse& b) noexcept;
};

/// uavcan.protocol.param.ExecuteOpcode (service 10) request: `uint8 opcode`, `int48 argument`.
struct ExecuteOpcodeRequest {
  static constexpr DataType kType{
      10, 0x3B131AC5EB69D2CDULL, 7, "uavcan.protocol.param.ExecuteOpcode", true, 7};
  static constexpr std::size_t kMaxEncodedSize = 7;
  static constexpr std::uint8_t kOpcodeSave = 0;
  static constexpr std::uint8_t kOpcodeErase = 1;
  static constexpr std::int64_t kArgumentMin = -(std::int64_t{1} << 47);
  static constexpr std::int64_t kArgumentMax = (std::int64_t{1} << 47) - 1;
  std::uint8_t opcode = kOpcodeSave;
  std::int64_t argument = 0;  ///< int48, saturated on encode.
  friend bool operator==(const ExecuteOpcodeRequest&,
                         const ExecuteOpcodeRequest&) noexcept = default;
};

/// ExecuteOpcode response: `int48 argument`, `bool ok` (7 bytes).
struct ExecuteOpcodeResponse {
  static constexpr DataType kType = ExecuteOpcodeRequest::kType;
  static constexpr std::size_t kMaxEncodedSize = 7;
  std::int64_t argument = 0;
  bool ok = false;
  friend bool operator==(const ExecuteOpcodeResponse&,
                         const ExecuteOpcodeResponse&) noexcept = default;
};

/// uavcan.protocol.RestartNode (service 5) request: `uint40 magic_number`; a node restarts only
/// when it equals kMagicNumber.
struct RestartNodeRequest {
  static constexpr DataType kType{5, 0x569E05394A3017F0ULL, 5, "uavcan.protocol.RestartNode", true,
                                  1};
  static constexpr std::size_t kMaxEncodedSize = 5;
  static constexpr std::uint64_t kMagicNumber = 0xACCE551B1EULL;
  std::uint64_t magic_number = kMagicNumber;  ///< uint40, saturated on encode.
  friend bool operator==(const RestartNodeRequest&, const RestartNodeRequest&) noexcept = default;
};

/// RestartNode response: `bool ok` (1 byte).
struct RestartNodeResponse {
  static constexpr DataType kType = RestartNodeRequest::kType;
  static constexpr std::size_t kMaxEncodedSize = 1;
  bool ok = false;
  friend bool operator==(const RestartNodeResponse&, const RestartNodeResponse&) noexcept = default;
};

/// uavcan.equipment.safety.ArmingStatus (message 1100): `uint8 status`. AM32 drives its output
/// only while this says kStatusFullyArmed.
struct ArmingStatus {
  static constexpr DataType kType{1100, 0x8700F375556A8003ULL, 1,
                                  "uavcan.equipment.safety.ArmingStatus"};
  static constexpr std::size_t kMaxEncodedSize = 1;
  static constexpr std::uint8_t kStatusDisarmed = 0;
  static constexpr std::uint8_t kStatusFullyArmed = 255;
  std::uint8_t status = kStatusDisarmed;
  friend bool operator==(const ArmingStatus&, const ArmingStatus&) noexcept = default;
};

/// ardupilot.indication.SafetyState (message 20000): `uint8 status`. AP_Periph ESC outputs stay
/// off until this says kStatusSafetyOff.
struct SafetyState {
  static constexpr DataType kType{20000, 0xE965701A95A1A6A1ULL, 1,
                                  "ardupilot.indication.SafetyState"};
  static constexpr std::size_t kMaxEncodedSize = 1;
  static constexpr std::uint8_t kStatusSafetyOn = 0;
  static constexpr std::uint8_t kStatusSafetyOff = 255;
  std::uint8_t status = kStatusSafetyOn;
  friend bool operator==(const SafetyState&, const SafetyState&) noexcept = default;
};

// Encoders: payload into `out`, its size, or nullopt when `out` is too small or a count exceeds
// its bound. A buffer of T::kMaxEncodedSize always suffices.
std::optional<std::size_t> encode(const Allocation& msg, std::span<std::uint8_t> out) noexcept;
std::optional<std::size_t> encode(const GetNodeInfoRequest& msg,
                                  std::span<std::uint8_t> out) noexcept;
std::optional<std::size_t> encode(const GetNodeInfoResponse& msg,
                                  std::span<std::uint8_t> out) noexcept;
std::optional<std::size_t> encode(const GetSetRequest& msg, std::span<std::uint8_t> out) noexcept;
std::optional<std::size_t> encode(const GetSetResponse& msg, std::span<std::uint8_t> out) noexcept;
std::optional<std::size_t> encode(const ExecuteOpcodeRequest& msg,
                                  std::span<std::uint8_t> out) noexcept;
std::optional<std::size_t> encode(const ExecuteOpcodeResponse& msg,
                                  std::span<std::uint8_t> out) noexcept;
std::optional<std::size_t> encode(const RestartNodeRequest& msg,
                                  std::span<std::uint8_t> out) noexcept;
std::optional<std::size_t> encode(const RestartNodeResponse& msg,
                                  std::span<std::uint8_t> out) noexcept;
std::optional<std::size_t> encode(const ArmingStatus& msg, std::span<std::uint8_t> out) noexcept;
std::optional<std::size_t> encode(const SafetyState& msg, std::span<std::uint8_t> out) noexcept;

// Decoders: `out` from a complete payload; unspecified unless kOk. kBadUnionTag for a tag with
// no field (param.Value 5..7, NumericValue 3).
DecodeStatus decode(std::span<const std::uint8_t> payload, Allocation& out) noexcept;
DecodeStatus decode(std::span<const std::uint8_t> payload, GetNodeInfoRequest& out) noexcept;
DecodeStatus decode(std::span<const std::uint8_t> payload, GetNodeInfoResponse& out) noexcept;
DecodeStatus decode(std::span<const std::uint8_t> payload, GetSetRequest& out) noexcept;
DecodeStatus decode(std::span<const std::uint8_t> payload, GetSetResponse& out) noexcept;
DecodeStatus decode(std::span<const std::uint8_t> payload, ExecuteOpcodeRequest& out) noexcept;
DecodeStatus decode(std::span<const std::uint8_t> payload, ExecuteOpcodeResponse& out) noexcept;
DecodeStatus decode(std::span<const std::uint8_t> payload, RestartNodeRequest& out) noexcept;
DecodeStatus decode(std::span<const std::uint8_t> payload, RestartNodeResponse& out) noexcept;
DecodeStatus decode(std::span<const std::uint8_t> payload, ArmingStatus& out) noexcept;
DecodeStatus decode(std::span<const std::uint8_t> payload, SafetyState& out) noexcept;

/// The protocol types at their default ids, for registration with the Reassembler beside
/// bench_data_types(): Allocation, ArmingStatus, SafetyState (messages), GetNodeInfo, GetSet,
/// ExecuteOpcode, RestartNode (services).
std::array<DataType, 7> protocol_data_types() noexcept;

}  // namespace axisbench::dronecan
