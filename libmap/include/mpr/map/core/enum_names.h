// Names of enumerators as one table per enum: the name a value prints as, and the value a name
// parses to, both read from the same table so that they can never disagree.
//
//   constexpr EnumName<Metric> kMetricNames[] = {{Metric::kL2, "l2"}, {Metric::kHamming, ...}};
//   NameOf(kMetricNames, m, "unknown");                  // "l2"
//   ParseName(kMetricNames, "l2", "metric");             // Result<Metric>
//
// Header-only; no allocation except in error messages. Thread-safe (tables are constant).
#pragma once

#include <cstddef>
#include <string>

#include "mpr/map/core/status.h"

namespace mpr::map {

/// One enumerator and its printed name.
template <typename E>
struct EnumName {
  E value;
  const char* name;
};

/// The name of `value` in `table`, or `unknown` when the table has no entry for it (a value cast
/// from an out-of-range integer).
template <typename E, size_t N>
const char* NameOf(const EnumName<E> (&table)[N], E value, const char* unknown) {
  for (const EnumName<E>& entry : table) {
    if (entry.value == value) return entry.name;
  }
  return unknown;
}

/// "a, b or c": the table's names, for messages.
template <typename E, size_t N>
std::string NameList(const EnumName<E> (&table)[N]) {
  std::string out;
  for (size_t i = 0; i < N; ++i) {
    if (i > 0) out += i + 1 == N ? " or " : ", ";
    out += table[i].name;
  }
  return out;
}

/// The value named `name` (exact, case-sensitive), or InvalidArgument
/// `unknown <what> "<name>" (expected a, b or c)`.
template <typename E, size_t N>
Result<E> ParseName(const EnumName<E> (&table)[N], const std::string& name, const char* what) {
  for (const EnumName<E>& entry : table) {
    if (name == entry.name) return entry.value;
  }
  return Status::InvalidArgument(std::string("unknown ") + what + " \"" + name + "\" (expected " +
                                 NameList(table) + ")");
}

}  // namespace mpr::map
