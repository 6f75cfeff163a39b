#pragma once
// Enums by the names a person types (scan files, the tool's options, the journal): each enum
// lists its names once, beside it, as an array of {value, name} that a function found by
// argument-dependent lookup returns:
//   inline constexpr std::pair<UpAxis, std::string_view> kUpAxisNames[] = {{UpAxis::z, "z"}, ...};
//   constexpr const auto& enum_names(UpAxis) { return kUpAxisNames; }
// parse_enum and enum_name read that list. Strings stay at the edges; the code passes the enums.

#include <stdexcept>
#include <string>
#include <string_view>
#include <utility>

namespace gonio::base {

// The value named `name`; std::invalid_argument "must be a, b or c, not 'x'" otherwise.
template <class E>
E parse_enum(std::string_view name) {
  const auto& all = enum_names(E{});
  for (const auto& [value, n] : all)
    if (n == name) return value;
  std::string choices;
  const std::size_t count = std::size(all);
  for (std::size_t i = 0; i < count; ++i)
    choices += std::string(i == 0 ? "" : i + 1 == count ? " or " : ", ") + std::string(all[i].second);
  throw std::invalid_argument("must be " + choices + ", not '" + std::string(name) + "'");
}

// The name of `value`.
template <class E>
std::string_view enum_name(E value) {
  for (const auto& [v, n] : enum_names(E{}))
    if (v == value) return n;
  return "?";
}

}  // namespace gonio::base
