#include "mpr/map/core/text_format.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace mpr::map {

std::string Num(double v, int significant_digits) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*g", std::clamp(significant_digits, 1, 17), v);
  return buf;
}

std::string FixedNum(double v, int decimals) {
  char buf[512];
  std::snprintf(buf, sizeof buf, "%.*f", std::clamp(decimals, 0, 17), v);
  return buf;
}

std::string Quote(const std::string& s) { return "'" + s + "'"; }

nlohmann::json NumOrNull(double v) { return std::isfinite(v) ? nlohmann::json(v) : nullptr; }

std::string CsvField(const std::string& s) {
  if (s.find_first_of(",\"\n\r") == std::string::npos) return s;
  std::string out = "\"";
  for (char c : s) {
    if (c == '"') out += '"';
    out += c;
  }
  return out + "\"";
}

std::string CsvNum(double v) { return std::isfinite(v) ? Num(v) : ""; }

}  // namespace mpr::map
