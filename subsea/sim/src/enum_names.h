// Private to fls_sim: name tables for the simulator's enums, and numbers in error messages.
#pragma once

#include <array>
#include <sstream>
#include <string>
#include <string_view>
#include <utility>

#include "fls/common/status.h"

namespace fls::sim::internal {

template <typename E, size_t N>
using NameTable = std::array<std::pair<E, std::string_view>, N>;

// The value called `name` in `table`; an error naming `what` and listing the valid names.
template <typename E, size_t N>
Result<E> ParseName(const NameTable<E, N>& table, std::string_view name, const char* what) {
  std::string valid;
  for (const auto& [value, value_name] : table) {
    if (name == value_name) return value;
    if (!valid.empty()) valid += ", ";
    valid += value_name;
  }
  return Status::InvalidArgument("unknown " + std::string(what) + " '" + std::string(name) +
                                 "'; valid: " + valid);
}

template <typename E, size_t N>
std::string_view NameOf(const NameTable<E, N>& table, E value) {
  for (const auto& [v, name] : table) {
    if (v == value) return name;
  }
  return "unknown";
}

// A number for a person: 6 significant digits.
inline std::string Num(double v) {
  std::ostringstream out;
  out.precision(6);
  out << v;
  return out.str();
}

}  // namespace fls::sim::internal
