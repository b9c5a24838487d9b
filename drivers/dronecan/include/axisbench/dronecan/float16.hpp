// IEEE 754 binary16 conversion, bit-exact with libcanard's canardConvertNativeFloatToFloat16 /
// canardConvertFloat16ToNativeFloat (themselves from libuavcan, also used by pydronecan).
#pragma once

#include <bit>
#include <cstdint>

namespace axisbench::dronecan {

/// Largest finite float16.
inline constexpr float kFloat16Max = 65504.0F;

/// float -> float16 as libcanard does it: rounds to nearest with ties away from zero (the
/// 0x1000 added after masking), flushes what is below the smallest subnormal to a signed zero,
/// turns overflow (|v| >= 65520) into a signed infinity, keeps infinities, and maps every NaN to
/// 0x7FFF (sign kept). Pure, constexpr, a handful of instructions. Relies on binary32
/// subnormals being honoured (no flush-to-zero mode), which holds unless built with fast-math.
constexpr std::uint16_t float16_from_float(float value) noexcept {
  constexpr std::uint32_t kF32Inf = 255U << 23U;
  constexpr std::uint32_t kF16Inf = 31U << 23U;
  constexpr float kMagic = std::bit_cast<float>(std::uint32_t{15U << 23U});  // 2^-112
  constexpr std::uint32_t kRoundMask = 0xFFFFF000U;
  std::uint32_t u = std::bit_cast<std::uint32_t>(value);
  const std::uint32_t sign = u & 0x80000000U;
  u ^= sign;
  std::uint16_t out = 0;
  if (u >= kF32Inf) {
    out = u > kF32Inf ? std::uint16_t{0x7FFF} : std::uint16_t{0x7C00};
  } else {
    u &= kRoundMask;
    u = std::bit_cast<std::uint32_t>(std::bit_cast<float>(u) * kMagic);
    u -= kRoundMask;  // i.e. += 0x1000: half an output ulp, so the shift below rounds
    if (u > kF16Inf) u = kF16Inf;
    out = static_cast<std::uint16_t>(u >> 13U);
  }
  return static_cast<std::uint16_t>(out | (sign >> 16U));
}

/// float16 -> float, exact for every input (binary32 holds every binary16 value); infinities and
/// NaNs survive (NaN payload bits shifted into the binary32 mantissa).
constexpr float float_from_float16(std::uint16_t value) noexcept {
  constexpr float kMagic = std::bit_cast<float>(std::uint32_t{(254U - 15U) << 23U});  // 2^112
  constexpr float kWasInfNan = std::bit_cast<float>(std::uint32_t{(127U + 16U) << 23U});
  float f = std::bit_cast<float>(static_cast<std::uint32_t>(value & 0x7FFFU) << 13U) * kMagic;
  std::uint32_t u = std::bit_cast<std::uint32_t>(f);
  if (f >= kWasInfNan) u |= 255U << 23U;
  u |= static_cast<std::uint32_t>(value & 0x8000U) << 16U;
  return std::bit_cast<float>(u);
}

/// DSDL "saturated" cast mode (the default for float16 fields), as libuavcan's FloatSpec
/// saturate(): finite values beyond +-65504 become +-65504; infinities and NaN pass through.
/// Then float16_from_float.
constexpr std::uint16_t float16_from_float_saturated(float value) noexcept {
  if (value > kFloat16Max && value <= std::bit_cast<float>(0x7F7FFFFFU)) value = kFloat16Max;
  if (value < -kFloat16Max && value >= -std::bit_cast<float>(0x7F7FFFFFU)) value = -kFloat16Max;
  return float16_from_float(value);
}

}  // namespace axisbench::dronecan
