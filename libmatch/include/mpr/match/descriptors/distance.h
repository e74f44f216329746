// Distance kernels for descriptor rows, shared by the matcher and the evaluation.
// Pure functions, thread-safe. Pointers are borrowed; they may be unaligned.
#pragma once

#include <cstddef>
#include <cstdint>

namespace mpr::match {

/// Number of differing bits between two packed bit strings of `bytes` bytes (64-bit popcount;
/// the popcnt instruction is used when the CPU has it).
int HammingDistance(const uint8_t* a, const uint8_t* b, size_t bytes);

/// Sum over i < n of (a[i] - b[i])^2 (eight independent partial sums, vectorisable).
float SquaredL2Distance(const float* a, const float* b, size_t n);

/// sqrt(SquaredL2Distance(a, b, n)).
float L2Distance(const float* a, const float* b, size_t n);

}  // namespace mpr::match
