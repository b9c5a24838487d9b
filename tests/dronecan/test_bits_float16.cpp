// Bit packing and float16 conversion.
//
// Reference for the golden values: libcanard (github.com/dronecan/libcanard, canard.c at commit
// 601ed35), compiled with gcc next to a small C driver in a scratch folder outside the repo
// (`gcc -std=c99 check.c canard.c -lm`):
//  - kLibcanardBits: canardEncodeScalar() of 60 fields whose lengths (1..64) and values come
//    from the 64-bit LCG below, packed back to back from bit 0;
//  - kFloat16Cases: canardConvertNativeFloatToFloat16() and canardConvertFloat16ToNativeFloat()
//    of each input; pydronecan's f16_from_f32 (dronecan/transport.py) gave the same halves.
#include <array>
#include <bit>
#include <cmath>
#include <cstdint>
#include <limits>
#include <random>
#include <vector>

#include <gtest/gtest.h>

#include "axisbench/dronecan/bits.hpp"
#include "axisbench/dronecan/float16.hpp"
#include "test_util.hpp"

namespace axisbench::dronecan {
namespace {

using testing::hex;

// libcanard canardEncodeScalar over the LCG sequence: total bits, then the bytes.
constexpr std::size_t kLibcanardBitsLength = 2045;
constexpr const char* kLibcanardBits =
    "97456f01439cc1259c9074bb4a6837c449f0b2e81b1f5aca81f16a0cb4b37b0e5e0d6aa74b14ecfe9b06bb9319f8"
    "1b24ca34e5b6d3d94538374bd626d197c71095f331368b974fb33e7a2dfb6a4af5f05cd0660460db3455bd1ea845"
    "62161d5335847f4d137d80f344a7c608d549f8d96d5159cd8f7b596e3eb828a62c8c432d2b15c9c491006fbce9f4"
    "4e729c6628f989754c8e446de429ae9784a3083fbaec05cf52a7476fc6a523601e264b86576ed400374e956d73eb"
    "ab5dae6141c5216c4008f7f23fae35187a35b31bc6398bd9be933efb2e1ef6eef7ed776c695a0636714945ffb998"
    "fca2a6e3254711c83581da379152591d65c2bb40aaee39cccb58";

struct Field {
  unsigned length;
  std::uint64_t value;
};

std::vector<Field> lcg_fields() {
  std::vector<Field> fields;
  std::uint64_t state = 0x2545F4914F6CDD1DULL;
  for (int i = 0; i < 60; ++i) {
    state = state * 6364136223846793005ULL + 1442695040888963407ULL;
    const auto len = static_cast<unsigned>(1 + (state >> 58));
    state = state * 6364136223846793005ULL + 1442695040888963407ULL;
    std::uint64_t v = state;
    if (len < 64) v &= (std::uint64_t{1} << len) - 1U;
    fields.push_back({len, v});
  }
  return fields;
}

TEST(Bits, WriterMatchesLibcanardEncodeScalar) {
  std::array<std::uint8_t, 256> buf{};
  buf.fill(0xA5);  // the writer must not depend on a cleared buffer
  BitWriter w(buf);
  for (const Field& f : lcg_fields()) w.write_unsigned(f.value, f.length);
  ASSERT_FALSE(w.overflow());
  EXPECT_EQ(w.bit_length(), kLibcanardBitsLength);
  EXPECT_EQ(hex(std::span<const std::uint8_t>(buf.data(), w.byte_length())), kLibcanardBits);
}

TEST(Bits, EncodeScalarMatchesLibcanard) {
  std::array<std::uint8_t, 256> buf{};
  std::size_t off = 0;
  for (const Field& f : lcg_fields()) {
    encode_scalar(buf, off, f.length, f.value);
    off += f.length;
  }
  EXPECT_EQ(hex(std::span<const std::uint8_t>(buf.data(), (off + 7) / 8)), kLibcanardBits);
}

TEST(Bits, ReaderAndDecodeScalarInvertLibcanardStream) {
  const auto bytes = testing::unhex(kLibcanardBits);
  BitReader r(bytes);
  std::size_t off = 0;
  for (const Field& f : lcg_fields()) {
    EXPECT_EQ(r.read_unsigned(f.length), f.value);
    EXPECT_EQ(decode_scalar(bytes, off, f.length, false), f.value);
    off += f.length;
  }
  EXPECT_FALSE(r.underflow());
  EXPECT_EQ(r.bits_remaining(), bytes.size() * 8 - kLibcanardBitsLength);
}

TEST(Bits, KnownLayouts) {
  // NodeStatus-like: uint32 then uint2=1, uint3=2, uint3=5 -> byte 0b01'010'101.
  std::array<std::uint8_t, 5> buf{};
  BitWriter w(buf);
  w.write_unsigned(0x12345678, 32);
  w.write_unsigned(1, 2);
  w.write_unsigned(2, 3);
  w.write_unsigned(5, 3);
  EXPECT_EQ(hex(buf), "7856341255");
  // int14 -1 and 8191: 14 bits each, low byte first, then the 6 high bits at the top.
  std::array<std::uint8_t, 4> b2{};
  BitWriter w2(b2);
  w2.write_signed(-1, 14);
  w2.write_signed(8191, 14);
  EXPECT_EQ(w2.byte_length(), 4U);
  // -1: 14 ones; 8191: low byte 0xFF in bits 14..21, then its 6 high bits 011111.
  EXPECT_EQ(hex(b2), "fffffdf0");
  BitReader r(b2);
  EXPECT_EQ(r.read_signed(14), -1);
  EXPECT_EQ(r.read_signed(14), 8191);
}

TEST(Bits, SignedRoundTripRandom) {
  std::mt19937_64 rng(7);
  std::array<std::uint8_t, 4096> buf{};
  std::vector<std::pair<unsigned, std::int64_t>> fields;
  BitWriter w(buf);
  for (int i = 0; i < 500; ++i) {
    const auto len = static_cast<unsigned>(2 + rng() % 63);  // 2..64
    const std::int64_t lo =
        len == 64 ? std::numeric_limits<std::int64_t>::min() : -(std::int64_t{1} << (len - 1));
    const std::int64_t hi =
        len == 64 ? std::numeric_limits<std::int64_t>::max() : (std::int64_t{1} << (len - 1)) - 1;
    const std::int64_t v = std::uniform_int_distribution<std::int64_t>(lo, hi)(rng);
    w.write_signed(v, len);
    fields.emplace_back(len, v);
  }
  ASSERT_FALSE(w.overflow());
  BitReader r(std::span<const std::uint8_t>(buf.data(), w.byte_length()));
  std::size_t off = 0;
  for (auto [len, v] : fields) {
    EXPECT_EQ(decode_scalar(buf, off, len, true), static_cast<std::uint64_t>(v));
    ASSERT_EQ(r.read_signed(len), v) << "len " << len;
    off += len;
  }
}

TEST(Bits, OverflowAndUnderflowAreFlaggedNotWritten) {
  std::array<std::uint8_t, 2> buf{0, 0};
  BitWriter w(buf);
  w.write_unsigned(0x3FF, 10);
  w.write_unsigned(0xFF, 7);  // 17 bits > 16
  EXPECT_TRUE(w.overflow());
  EXPECT_EQ(w.bit_length(), 10U);
  w.write_unsigned(1, 1);  // ignored after overflow
  EXPECT_EQ(w.bit_length(), 10U);

  BitReader r(buf);
  EXPECT_EQ(r.read_unsigned(10), 0x3FFU);
  EXPECT_EQ(r.read_unsigned(7), 0U);
  EXPECT_TRUE(r.underflow());
}

TEST(Bits, PaddingBitsAreZero) {
  std::array<std::uint8_t, 2> buf{0xFF, 0xFF};
  BitWriter w(buf);
  w.write_unsigned(1, 1);
  EXPECT_EQ(w.byte_length(), 1U);
  EXPECT_EQ(buf[0], 0x80);
  EXPECT_EQ(buf[1], 0xFF);  // untouched
}

struct F16Case {
  float in;
  std::uint16_t half;
  std::uint32_t back_bits;  // canardConvertFloat16ToNativeFloat(half)
};

// From libcanard, see the file header.
const F16Case kFloat16Cases[] = {
    {0.0F, 0x0000, 0x00000000},
    {-0.0F, 0x8000, 0x80000000},
    {1.0F, 0x3c00, 0x3f800000},
    {-2.0F, 0xc000, 0xc0000000},
    {65504.0F, 0x7bff, 0x477fe000},  // max finite
    {65519.0F, 0x7bff, 0x477fe000},  // rounds down to max
    {65520.0F, 0x7c00, 0x7f800000},  // rounds up to inf
    {1e6F, 0x7c00, 0x7f800000},      // overflow -> inf
    {-1e6F, 0xfc00, 0xff800000},     // overflow -> -inf
    {INFINITY, 0x7c00, 0x7f800000},
    {-INFINITY, 0xfc00, 0xff800000},
    {5.960464477539063e-08F, 0x0001, 0x33800000},   // smallest subnormal 2^-24
    {2.9802322387695312e-08F, 0x0001, 0x33800000},  // 2^-25: tie, rounds away from zero
    {2.98023259e-08F, 0x0001, 0x33800000},
    {1.4901161193847656e-08F, 0x0000, 0x00000000},  // 2^-26: flushes to zero
    {8.940696716308594e-08F, 0x0002, 0x34000000},   // 1.5 * 2^-24: tie -> 2
    {-5.960464477539063e-08F, 0x8001, 0xb3800000},
    {6.097555160522461e-05F, 0x03ff, 0x387fc000},  // largest subnormal
    {6.103515625e-05F, 0x0400, 0x38800000},        // smallest normal
    {3.0e-05F, 0x01f7, 0x37fb8000},
    {1.0009765625F, 0x3c01, 0x3f802000},   // 1 + 2^-10 exact
    {1.00048828125F, 0x3c01, 0x3f802000},  // 1 + 2^-11: tie, away from zero
    {1.000732421875F, 0x3c01, 0x3f802000},
    {0.1F, 0x2e66, 0x3dccc000},
    {3.14159F, 0x4248, 0x40490000},
    {-310.15F, 0xdcd9, 0xc39b2000},
    {1e-10F, 0x0000, 0x00000000},
    {65505.0F, 0x7bff, 0x477fe000},
};

TEST(Float16, MatchesLibcanard) {
  for (const F16Case& c : kFloat16Cases) {
    EXPECT_EQ(float16_from_float(c.in), c.half) << c.in;
    EXPECT_EQ(std::bit_cast<std::uint32_t>(float_from_float16(c.half)), c.back_bits) << c.in;
  }
}

TEST(Float16, NanStaysNanWithSign) {
  EXPECT_EQ(float16_from_float(std::numeric_limits<float>::quiet_NaN()), 0x7fff);
  EXPECT_EQ(float16_from_float(-std::numeric_limits<float>::quiet_NaN()), 0xffff);
  EXPECT_TRUE(std::isnan(float_from_float16(0x7e00)));
  EXPECT_TRUE(std::isnan(float_from_float16(0x7fff)));
  EXPECT_EQ(std::bit_cast<std::uint32_t>(float_from_float16(0x7fff)), 0x7fffe000U);  // libcanard
}

TEST(Float16, DecodeSpecialsMatchLibcanard) {
  // canardConvertFloat16ToNativeFloat of these halves.
  const std::pair<std::uint16_t, std::uint32_t> cases[] = {
      {0x0001, 0x33800000}, {0x03ff, 0x387fc000}, {0x0400, 0x38800000},
      {0x7bff, 0x477fe000}, {0x7c00, 0x7f800000}, {0xfc00, 0xff800000},
      {0x7e00, 0x7fc00000}, {0x8001, 0xb3800000}, {0x3555, 0x3eaaa000}};
  for (auto [h, bits] : cases) {
    EXPECT_EQ(std::bit_cast<std::uint32_t>(float_from_float16(h)), bits) << std::hex << h;
  }
}

TEST(Float16, EveryHalfRoundTrips) {
  for (std::uint32_t h = 0; h <= 0xFFFF; ++h) {
    const auto half = static_cast<std::uint16_t>(h);
    const bool nan = (half & 0x7C00) == 0x7C00 && (half & 0x03FF) != 0;
    const std::uint16_t again = float16_from_float(float_from_float16(half));
    if (nan) {
      EXPECT_EQ(again & 0x7FFF, 0x7FFF) << std::hex << h;
    } else {
      ASSERT_EQ(again, half) << std::hex << h;
    }
  }
}

TEST(Float16, RoundingIsNearestWithinHalfUlp) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> dist(-60000.0F, 60000.0F);
  for (int i = 0; i < 20000; ++i) {
    const float v = dist(rng);
    const float q = float_from_float16(float16_from_float(v));
    // Half an ulp of binary16 at |v|: 2^(exponent - 11).
    const float half_ulp = std::ldexp(1.0F, std::ilogb(q == 0 ? v : q) - 11);
    ASSERT_LE(std::fabs(q - v), half_ulp) << v;
  }
}

TEST(Float16, SaturatedCastClampsFiniteOnly) {
  EXPECT_EQ(float16_from_float_saturated(1e6F), 0x7bff);
  EXPECT_EQ(float16_from_float_saturated(-1e6F), 0xfbff);
  EXPECT_EQ(float16_from_float_saturated(65520.0F), 0x7bff);
  EXPECT_EQ(float16_from_float_saturated(std::numeric_limits<float>::max()), 0x7bff);
  EXPECT_EQ(float16_from_float_saturated(INFINITY), 0x7c00);
  EXPECT_EQ(float16_from_float_saturated(-INFINITY), 0xfc00);
  EXPECT_EQ(float16_from_float_saturated(NAN), 0x7fff);
  EXPECT_EQ(float16_from_float_saturated(1.5F), 0x3e00);
}

static_assert(float16_from_float(1.0F) == 0x3c00, "usable in constant expressions");

}  // namespace
}  // namespace axisbench::dronecan
