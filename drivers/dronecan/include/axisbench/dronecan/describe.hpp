// Human- and machine-readable descriptions of received transfers, and a whole-log decoder:
// the engine of `axisbench decode FILE.log`, so the CLI only opens the file and prints.
//
// Text line (one per transfer; fields in DSDL order, floats shortest round-trip):
//   1700000000.123456 node 42 uavcan.equipment.esc.Status tid 3 error_count=0 voltage=16.2 ...
// Services say which half and where it went, anonymous messages say so:
//   5.000000 node 10 uavcan.protocol.param.GetSet request to 42 tid 0 index=0
//   value.integer_value=5 name="ESC_INDEX"
//   5.000000 node 0 uavcan.protocol.dynamic_node_id.Allocation anonymous tid 0 node_id=42 ...
// Nested fields are flattened with dots (status.uptime_sec); of a union only the active field
// is printed (value.real_value=0.5, or value="empty"); byte arrays are hex, names are quoted
// strings (JSON escapes; bytes >= 0x80 as \u00XX so every line is valid JSON).
// JSON line (one object per transfer, no newline; non-finite floats are written as null):
//   {"t":1700000000.123456,"t_us":1700000000123456,"node":42,"type":"uavcan.equipment.esc.Status","dtid":1034,
//    "tid":3,"prio":16,"fields":{"error_count":0,"voltage":16.2,...}}
//   (services and anonymous messages add "kind":"request"|"response"|"anonymous" after "type",
//   and services "dst":N; message lines are unchanged)
// A payload that does not decode is described with its error and its bytes in hex.
#pragma once

#include <bitset>
#include <cstddef>
#include <cstdint>
#include <iosfwd>
#include <string>
#include <string_view>
#include <vector>

#include "axisbench/can/candump.hpp"
#include "axisbench/dronecan/messages.hpp"
#include "axisbench/dronecan/reassembly.hpp"

namespace axisbench::dronecan {

/// A received transfer that owns its payload (RxTransfer only views the Reassembler's buffer).
struct DecodedTransfer {
  std::uint64_t timestamp_us = 0;  ///< First frame (the log's time base).
  std::uint64_t last_frame_us = 0;
  std::uint8_t source_node = 0;
  std::uint16_t data_type_id = 0;
  std::uint8_t priority = 0;
  std::uint8_t transfer_id = 0;
  TransferKind kind = TransferKind::kMessage;
  std::uint8_t destination_node = 0;  ///< Services only.
  std::size_t line = 0;               ///< Log line of the last frame (0 when not from a log).
  std::vector<std::uint8_t> payload;

  /// Copies `t` (allocates the payload).
  static DecodedTransfer from(const RxTransfer& t, std::size_t line = 0);
};

/// One line of text, no newline. The bench's four messages are recognized by the ids in `ids`,
/// the protocol types (protocol.hpp) by their default ids (the bench's ids win a clash); an
/// unknown id prints as "dtid N" with the payload in hex. Allocates the returned string only.
std::string describe_text(const DecodedTransfer& transfer, const MessageIds& ids = {});

/// One JSON object on one line, no newline (hand-formatted; keys as in the header comment).
std::string describe_json(const DecodedTransfer& transfer, const MessageIds& ids = {});

/// The counters as one JSON object: {"frames":N,"transfers":N,...} (RxCounters::named()).
std::string counters_json(const RxCounters& counters);

struct LogDecodeOptions {
  MessageIds ids{};
  ReassemblerConfig reassembly{};
  can::CandumpMode mode = can::CandumpMode::kLenient;
  std::bitset<128> accepted_sources = std::bitset<128>().set();
  /// Lenient mode: keep the messages of this many malformed lines (the rest are counted).
  std::size_t max_log_errors_kept = static_cast<std::size_t>(-1);
  /// Lenient mode: stop reading after this many malformed lines when no frame has parsed yet
  /// (not a candump log); 0: read everything.
  std::size_t give_up_after_malformed = 0;
};

struct LogDecodeResult {
  std::vector<DecodedTransfer> transfers;
  RxCounters counters;                        ///< Of the reassembly over the whole log.
  std::vector<can::CandumpError> log_errors;  ///< Malformed lines kept (lenient mode).
  std::size_t malformed_lines = 0;            ///< Every malformed line, kept or not.
  /// Reading stopped early: give_up_after_malformed malformed lines and no frame.
  bool gave_up = false;
  std::size_t lines = 0;
  std::size_t frames = 0;
  std::size_t decode_errors = 0;      ///< Transfers whose payload did not decode as its type.
  std::size_t incomplete_at_end = 0;  ///< Multi-frame transfers still open at end of log.
  /// Frames of a (source, data type) pair seen before that pair's first start-of-transfer
  /// frame: the log began in the middle of a transfer (a recording starts while the bus is
  /// busy). Not passed to the reassembler, so they are not counted as missed starts; the
  /// mirror of incomplete_at_end.
  std::size_t truncated_at_start = 0;
};

/// Reads a candump -L log from `in` (the caller opened it; `source_name` prefixes line errors),
/// runs every frame through a promiscuous Reassembler (services to any node) registered with the
/// four bench types and the protocol types (those whose message id clashes with a configured
/// bench id are left out), and collects
/// the transfers. Frame timestamps (the log's wall-clock microseconds) are the time base for
/// timeouts. Frames preceding the first start-of-transfer of their session are
/// counted in truncated_at_start instead of as rejections. Strict mode throws
/// can::CandumpParseError at the first malformed line. Memory grows with the number of transfers;
/// not for the real-time path.
LogDecodeResult decode_log(std::istream& in, std::string_view source_name,
                           const LogDecodeOptions& options = {});

/// A few lines summarizing a LogDecodeResult (counts and every non-zero rejection counter).
std::string summary_text(const LogDecodeResult& result);

}  // namespace axisbench::dronecan
