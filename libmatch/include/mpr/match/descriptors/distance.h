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

/// Asymmetric squared L2 distance between a float query and a row of 8-bit codes
/// (map/core/channel_storage.h): sum over i < n of (r[i] - scale[i] * codes[i])^2, where
/// r = query - offset is computed once per query by the caller. Equals the squared L2 distance
/// of the query to the reconstructed row offset + scale * code up to float rounding (sixteen
/// independent partial sums, vectorisable).
float SquaredL2DistanceQ8(const float* r, const float* scale, const uint8_t* codes, size_t n);

/// The same for 4-bit codes packed two per byte (dimension 2k in the low nibble of codes[k],
/// 2k+1 in the high nibble); `n` is the number of dimensions (ceil(n / 2) code bytes).
float SquaredL2DistanceQ4(const float* r, const float* scale, const uint8_t* codes, size_t n);

}  // namespace mpr::match
