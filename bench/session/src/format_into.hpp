#pragma once
// Formatting into a fixed buffer: the session's reasons and messages, built in the loop without
// allocating. Private to the session layer (bench/session/src).

#include <array>
#include <cstddef>
#include <utility>

#include <fmt/format.h>

namespace axisbench::bench {

/// Formats into `buffer`, truncated to N - 1 characters and always NUL-terminated.
template <std::size_t N, typename... Args>
void format_into(std::array<char, N>& buffer, fmt::format_string<Args...> format, Args&&... args) {
  const auto r = fmt::format_to_n(buffer.data(), N - 1, format, std::forward<Args>(args)...);
  *r.out = '\0';
}

}  // namespace axisbench::bench
