#pragma once
// The fuzz targets' entry points, one per parser, shared by the libFuzzer executables
// (fuzz_main.cpp, built with -DAXISBENCH_FUZZ=ON under clang) and by the replay test
// (test_fuzz_replay.cpp, part of the normal suite), which runs every file of the seed corpus
// and of tests/fuzz/crashes/ through them. Each returns 0; a broken invariant aborts.

#include <cstddef>
#include <cstdint>

namespace axisbench::fuzz {

/// DroneCAN: the input is a sequence of frames (see fuzz_targets.cpp) pushed through a
/// Reassembler registered with the four bench types and the protocol types (services, anonymous
/// Allocation); every transfer goes through every decoder (the raw input too), Allocation
/// transfers through an allocation server and client, responses through a service call table.
int dronecan_frames(const std::uint8_t* data, std::size_t size);
/// candump -L text through parse_candump_line, CandumpReader (lenient and strict) and decode_log.
int candump_log(const std::uint8_t* data, std::size_t size);
/// TOML text, then `%%` lines of key=value overrides (applied as one apply_overrides list),
/// then validate().
int config_text(const std::uint8_t* data, std::size_t size);
/// One line: a profile spec for Profile::parse, and the same text for emulator::parse_fault.
int spec_parsers(const std::uint8_t* data, std::size_t size);
/// A tune plan (TOML) through parse_tune_plan; each candidate's overrides applied and validated.
int tune_plan(const std::uint8_t* data, std::size_t size);

}  // namespace axisbench::fuzz
