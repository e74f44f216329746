#include "mpr/match/descriptors/distance.h"

#include <cmath>
#include <cstring>

namespace mpr::match {

namespace {

// Two builds of the popcount loop; the loader picks the popcnt one on CPUs that have it
// (GCC function multi-versioning), without a global -mpopcnt flag. Not in sanitizer builds: the
// ifunc resolver runs during relocation, before the sanitizer runtime is initialised, and its
// instrumented code crashes there (measured: SIGSEGV at start-up under ThreadSanitizer).
#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__) && \
    !defined(__SANITIZE_THREAD__) && !defined(__SANITIZE_ADDRESS__)
__attribute__((target_clones("popcnt", "default")))
#endif
int HammingImpl(const uint8_t* a, const uint8_t* b, size_t bytes) {
  int bits = 0;
  size_t i = 0;
  for (; i + 8 <= bytes; i += 8) {
    uint64_t x, y;
    std::memcpy(&x, a + i, 8);  // Unaligned-safe loads.
    std::memcpy(&y, b + i, 8);
    bits += __builtin_popcountll(x ^ y);
  }
  for (; i < bytes; ++i) bits += __builtin_popcount(static_cast<unsigned>(a[i] ^ b[i]));
  return bits;
}

}  // namespace

int HammingDistance(const uint8_t* a, const uint8_t* b, size_t bytes) {
  return HammingImpl(a, b, bytes);
}

float SquaredL2Distance(const float* a, const float* b, size_t n) {
  // Eight independent partial sums: no loop-carried dependency, so the compiler vectorises
  // the loop without -ffast-math (the summation order is fixed, results are reproducible).
  float acc[8] = {0, 0, 0, 0, 0, 0, 0, 0};
  size_t i = 0;
  for (; i + 8 <= n; i += 8) {
    for (int k = 0; k < 8; ++k) {
      const float d = a[i + k] - b[i + k];
      acc[k] += d * d;
    }
  }
  float tail = 0.0f;
  for (; i < n; ++i) {
    const float d = a[i] - b[i];
    tail += d * d;
  }
  return ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7])) + tail;
}

// The quantised kernels use sixteen partial sums: with the byte -> float conversion in the
// loop, GCC vectorises sixteen lanes with 16-byte vectors but eight lanes only with 8-byte ones
// (measured: 2x slower). Summation order is fixed, results are reproducible.
float SquaredL2DistanceQ8(const float* r, const float* scale, const uint8_t* codes, size_t n) {
  float acc[16] = {};
  size_t i = 0;
  for (; i + 16 <= n; i += 16) {
    for (int k = 0; k < 16; ++k) {
      const float d = r[i + k] - scale[i + k] * static_cast<float>(codes[i + k]);
      acc[k] += d * d;
    }
  }
  float tail = 0.0f;
  for (; i < n; ++i) {
    const float d = r[i] - scale[i] * static_cast<float>(codes[i]);
    tail += d * d;
  }
  float sum = 0.0f;
  for (int k = 0; k < 8; ++k) sum += acc[k] + acc[k + 8];
  return sum + tail;
}

float SquaredL2DistanceQ4(const float* r, const float* scale, const uint8_t* codes, size_t n) {
  // Sixteen dimensions = eight code bytes per step, unpacked to bytes first (low nibble =
  // even dimension) so that the arithmetic loop is the q8 one.
  float acc[16] = {};
  size_t i = 0;
  for (; i + 16 <= n; i += 16) {
    uint8_t c[16];
    for (int k = 0; k < 8; ++k) {
      c[2 * k] = codes[i / 2 + k] & 0x0F;
      c[2 * k + 1] = codes[i / 2 + k] >> 4;
    }
    for (int k = 0; k < 16; ++k) {
      const float d = r[i + k] - scale[i + k] * static_cast<float>(c[k]);
      acc[k] += d * d;
    }
  }
  float tail = 0.0f;
  for (; i < n; ++i) {
    const int code = (i & 1) ? (codes[i >> 1] >> 4) : (codes[i >> 1] & 0x0F);
    const float d = r[i] - scale[i] * static_cast<float>(code);
    tail += d * d;
  }
  float sum = 0.0f;
  for (int k = 0; k < 8; ++k) sum += acc[k] + acc[k + 8];
  return sum + tail;
}

float L2Distance(const float* a, const float* b, size_t n) {
  return std::sqrt(SquaredL2Distance(a, b, n));
}

}  // namespace mpr::match
