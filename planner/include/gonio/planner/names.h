#pragma once
// Enums by the names a person types (scan files, the tool's options, the journal): each enum
// lists its names once, in a specialisation of EnumNames beside it, and parse_enum and enum_name
// read that list. Strings stay at the edges; the code passes the enums.

#include <stdexcept>
#include <string>
#include <string_view>
#include <utility>

namespace gonio::planner {

// Specialised per enum: static constexpr std::pair<E, std::string_view> all[] = {{E::a, "a"}, ...};
template <class E>
struct EnumNames;

// The value named `name`; std::invalid_argument "must be a, b or c, not 'x'" otherwise.
template <class E>
E parse_enum(std::string_view name) {
  const auto& all = EnumNames<E>::all;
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
  for (const auto& [v, n] : EnumNames<E>::all)
    if (v == value) return n;
  return "?";
}

}  // namespace gonio::planner
