// NMEA sentences for the import tests.
#pragma once

#include <cstdio>
#include <string>

namespace mpr::test {

/// "$" + body + "*HH": the sentence with its checksum (XOR of the body's bytes).
inline std::string Checksummed(const std::string& body) {
  unsigned sum = 0;
  for (char c : body) sum ^= static_cast<unsigned char>(c);
  char buf[8];
  std::snprintf(buf, sizeof(buf), "*%02X", sum);
  return "$" + body + buf;
}

}  // namespace mpr::test
