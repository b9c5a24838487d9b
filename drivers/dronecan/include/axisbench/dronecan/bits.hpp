// DSDL bit-level packing, bit-exact with libcanard's canardEncodeScalar / canardDecodeScalar and
// pydronecan: a value of N bits is laid out least significant byte first; within the stream,
// bits fill each byte from its most significant bit down; when N is not a multiple of 8 the last
// (most significant) byte contributes only its N % 8 low bits. Fields follow each other with no
// alignment, and a serialized message is padded with zero bits to a whole byte.
//
// Example: uint2 health = 1 then uint3 mode = 2 at bit 32 give byte 4 = 0b01'010'xxx.
#pragma once

#include <bit>
#include <cstddef>
#include <cstdint>
#include <span>

namespace axisbench::dronecan {

/// Writes DSDL fields into a caller-owned buffer. No heap; every call is O(bit length).
///
/// Bytes are zeroed as the writer first touches them, so padding bits are always zero and the
/// buffer need not be cleared. A write that would not fit sets `overflow()` and writes nothing;
/// later writes are ignored, so a caller may check once at the end.
class BitWriter {
 public:
  explicit BitWriter(std::span<std::uint8_t> buffer) noexcept : buf_(buffer) {}

  /// Writes the low `bits` bits (1..64) of `value`. Higher bits of `value` are ignored.
  void write_unsigned(std::uint64_t value, unsigned bits) noexcept {
    if (overflow_ || bits == 0 || bits > 64 || pos_ + bits > buf_.size() * 8U) {
      overflow_ = true;
      return;
    }
    while (bits >= 8) {
      put(static_cast<unsigned>(value & 0xFFU), 8);
      value >>= 8;
      bits -= 8;
    }
    if (bits != 0) put(static_cast<unsigned>(value & ((1U << bits) - 1U)), bits);
  }

  /// Writes `value` as a `bits`-bit two's complement integer (the caller saturates or truncates
  /// to the range first; out-of-range values are truncated).
  void write_signed(std::int64_t value, unsigned bits) noexcept {
    write_unsigned(static_cast<std::uint64_t>(value), bits);
  }

  void write_bool(bool value) noexcept { write_unsigned(value ? 1U : 0U, 1); }

  /// IEEE 754 binary32, bit pattern as is (NaN payloads preserved).
  void write_float32(float value) noexcept {
    write_unsigned(std::bit_cast<std::uint32_t>(value), 32);
  }

  /// Bits written so far.
  std::size_t bit_length() const noexcept { return pos_; }
  /// Bytes used so far, including the zero padding of a partial last byte.
  std::size_t byte_length() const noexcept { return (pos_ + 7U) / 8U; }
  bool overflow() const noexcept { return overflow_; }

 private:
  // Writes the `n` (1..8) low bits of `b`, most significant first.
  void put(unsigned b, unsigned n) noexcept {
    const std::size_t idx = pos_ >> 3U;
    const unsigned off = static_cast<unsigned>(pos_ & 7U);
    const unsigned avail = 8U - off;
    if (off == 0) buf_[idx] = 0;
    if (n <= avail) {
      buf_[idx] = static_cast<std::uint8_t>(buf_[idx] | (b << (avail - n)));
    } else {
      const unsigned spill = n - avail;
      buf_[idx] = static_cast<std::uint8_t>(buf_[idx] | (b >> spill));
      buf_[idx + 1] = static_cast<std::uint8_t>(b << (8U - spill));
    }
    pos_ += n;
  }

  std::span<std::uint8_t> buf_;
  std::size_t pos_ = 0;
  bool overflow_ = false;
};

/// Reads DSDL fields from a byte view (the caller keeps the bytes alive). No heap.
///
/// A read past the end returns 0, reads nothing and sets `underflow()`; decoders check lengths
/// up front, so this is a guard, not a protocol feature.
class BitReader {
 public:
  explicit BitReader(std::span<const std::uint8_t> payload) noexcept : buf_(payload) {}

  /// Reads a `bits`-bit (1..64) unsigned value.
  std::uint64_t read_unsigned(unsigned bits) noexcept {
    if (underflow_ || bits == 0 || bits > 64 || pos_ + bits > buf_.size() * 8U) {
      underflow_ = true;
      return 0;
    }
    std::uint64_t v = 0;
    unsigned shift = 0;
    while (bits >= 8) {
      v |= static_cast<std::uint64_t>(get(8)) << shift;
      shift += 8;
      bits -= 8;
    }
    if (bits != 0) v |= static_cast<std::uint64_t>(get(bits)) << shift;
    return v;
  }

  /// Reads a `bits`-bit two's complement value and sign-extends it.
  std::int64_t read_signed(unsigned bits) noexcept {
    const std::uint64_t u = read_unsigned(bits);
    if (bits == 0 || bits >= 64) return static_cast<std::int64_t>(u);
    const std::uint64_t sign = std::uint64_t{1} << (bits - 1U);
    return static_cast<std::int64_t>((u ^ sign) - sign);
  }

  bool read_bool() noexcept { return read_unsigned(1) != 0; }
  float read_float32() noexcept {
    return std::bit_cast<float>(static_cast<std::uint32_t>(read_unsigned(32)));
  }

  std::size_t bit_position() const noexcept { return pos_; }
  std::size_t bits_remaining() const noexcept { return buf_.size() * 8U - pos_; }
  bool underflow() const noexcept { return underflow_; }

 private:
  // Reads `n` (1..8) bits, most significant first.
  unsigned get(unsigned n) noexcept {
    const std::size_t idx = pos_ >> 3U;
    const unsigned off = static_cast<unsigned>(pos_ & 7U);
    unsigned v;
    if (off + n <= 8U) {
      v = (static_cast<unsigned>(buf_[idx]) >> (8U - off - n)) & ((1U << n) - 1U);
    } else {
      const unsigned spill = off + n - 8U;
      v = ((static_cast<unsigned>(buf_[idx]) & ((1U << (8U - off)) - 1U)) << spill) |
          (static_cast<unsigned>(buf_[idx + 1]) >> (8U - spill));
    }
    pos_ += n;
    return v;
  }

  std::span<const std::uint8_t> buf_;
  std::size_t pos_ = 0;
  bool underflow_ = false;
};

/// libcanard-style single-field write: `bit_length` (1..64) low bits of `value` at `bit_offset`.
/// Bits of `destination` outside the field are preserved. Precondition: the field fits.
inline void encode_scalar(std::span<std::uint8_t> destination, std::size_t bit_offset,
                          unsigned bit_length, std::uint64_t value) noexcept {
  for (unsigned done = 0; done < bit_length;) {
    // Serialized order: byte k of the value holds its bits [8k, 8k+8); each byte goes out MSB
    // first, and a final partial byte only contributes its low bits.
    const unsigned n = (bit_length - done) >= 8U ? 8U : bit_length - done;
    const unsigned byte = static_cast<unsigned>((value >> done) & ((1U << n) - 1U));
    for (unsigned i = 0; i < n; ++i) {
      const std::size_t bit = bit_offset + done + i;
      const auto mask = static_cast<std::uint8_t>(0x80U >> (bit & 7U));
      if ((byte >> (n - 1U - i)) & 1U) {
        destination[bit >> 3U] = static_cast<std::uint8_t>(destination[bit >> 3U] | mask);
      } else {
        destination[bit >> 3U] = static_cast<std::uint8_t>(destination[bit >> 3U] & ~mask);
      }
    }
    done += n;
  }
}

/// libcanard-style single-field read; sign-extends when `is_signed`. Bits past the end of
/// `source` read as zero (as libcanard's descatter does).
inline std::uint64_t decode_scalar(std::span<const std::uint8_t> source, std::size_t bit_offset,
                                   unsigned bit_length, bool is_signed) noexcept {
  std::uint64_t v = 0;
  for (unsigned done = 0; done < bit_length;) {
    const unsigned n = (bit_length - done) >= 8U ? 8U : bit_length - done;
    unsigned byte = 0;
    for (unsigned i = 0; i < n; ++i) {
      const std::size_t bit = bit_offset + done + i;
      const unsigned b =
          (bit >> 3U) < source.size() ? (source[bit >> 3U] >> (7U - (bit & 7U))) & 1U : 0U;
      byte = (byte << 1U) | b;
    }
    v |= static_cast<std::uint64_t>(byte) << done;
    done += n;
  }
  if (is_signed && bit_length > 0 && bit_length < 64) {
    const std::uint64_t sign = std::uint64_t{1} << (bit_length - 1U);
    v = (v ^ sign) - sign;
  }
  return v;
}

}  // namespace axisbench::dronecan
