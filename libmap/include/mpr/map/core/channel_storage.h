// Compact storage of "l2" (float) descriptor channels: per-dimension affine scalar
// quantisation to 8 or 4 bits, chosen when a map is built (mapbuild --storage) or converted
// (maptrim --storage). schemas/route_map_v1.md ("Quantised channels") defines the layout.
//
// A quantised channel keeps, per dimension d, an offset o_d and a scale s_d (float32) and per
// row one code c_d in [0, 2^bits - 1]; the row it stands for is x_d = o_d + s_d * c_d. The
// parameters are trained from the channel's own rows: o_d = min over rows, s_d = (max - min) /
// (2^bits - 1). Min/max rather than robust percentiles: no database value is clipped, so every
// reconstructed value is within s_d / 2 of the original (the largest error is bounded and known);
// a percentile range would refine the step for most rows at the price of unbounded errors on the
// outliers, which are exactly the distinctive frames. A constant dimension gets s_d = 0.
//
// Codes are packed row-major in Channel::u8: q8 one byte per dimension; q4 two dimensions per
// byte, dimension 2k in the low nibble and 2k+1 in the high nibble of byte k (an odd dimension
// leaves the last high nibble 0). The matcher compares float queries with the codes directly
// (libmatch distance.h, asymmetric distance); nothing is dequantised on load.
//
// Pure functions on plain data; thread-safe on distinct objects.
#pragma once

#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "mpr/map/core/route_map.h"
#include "mpr/map/core/status.h"

namespace mpr::map {

/// "none" (float32 rows, the on-disk absence of the attribute), "q8", "q4".
const char* QuantizationName(Quantization q);
/// Bits per code: 8 (kQ8), 4 (kQ4), 32 for kNone (float32 rows).
int QuantizationBits(Quantization q);

/// Storage the user names: "float32", "q8", "q4". Error quotes the text.
Result<Quantization> ParseStorage(const std::string& text);
/// "float32", "q8", "q4" for l2 channels; "binary" (Hamming bytes), "sparse" (BoW CSR).
std::string StorageName(const Channel& c);

/// Bytes of one stored row of a dense channel: dimension * 4 (float32), dimension (q8 and
/// binary), ceil(dimension / 2) (q4). 0 for BoW channels (variable).
int64_t RowBytes(const Channel& c);
/// Bytes of codes per row for `dimension` elements quantised with `q` (q != kNone).
int64_t CodeBytes(int64_t dimension, Quantization q);

/// Which storage each l2 channel gets (a build or conversion request).
struct StorageSpec {
  /// Storage of every l2 channel not named in per_channel; unset = leave as it is.
  std::optional<Quantization> all;
  /// Channel name ("gist/color") -> storage; names must be l2 channels of the map.
  std::map<std::string, Quantization> per_channel;

  bool empty() const { return !all && per_channel.empty(); }
  /// What `c` should be stored as: per_channel, else all, else its current storage.
  Quantization For(const Channel& c) const;
  /// {"all": "q8", "per_channel": {"gist/color": "q4"}} (keys only when set), for provenance.
  nlohmann::json ToJson() const;
};

/// Parses storage items: "q8" (all l2 channels), "gist/color=q4" (one channel), "float32".
/// Errors (kInvalidArgument) quote the item; a default or a channel given twice is an error.
Result<StorageSpec> ParseStorageSpec(const std::vector<std::string>& items);

/// Converts channel `c` (metric "l2") to storage `q`: float32 -> quantised trains the
/// parameters on its rows (see file comment); quantised -> float32 dequantises (the rows are
/// then the reconstructions, not the lost originals); quantised -> another quantisation
/// dequantises and retrains. Same storage: no change. kInvalidArgument naming the channel for a
/// non-l2 channel or non-finite float rows.
Status ConvertChannelStorage(Channel* c, Quantization q);

/// Applies `spec` to every l2 channel of `map`. A per_channel name that is not a channel of the
/// map, or not an l2 channel, is kInvalidArgument naming it (and the map's l2 channels).
Status ApplyStorage(const StorageSpec& spec, RouteMap* map);

/// Row `j` of an l2 channel (any storage) as `dimension` floats written to `out`: the stored
/// floats, or the reconstruction offset + scale * code. Preconditions: metric "l2", the
/// channel's arrays consistent (validated), 0 <= j < rows.
void DecodeRow(const Channel& c, int64_t j, float* out);

/// The code of dimension `d` in a packed row (q8: byte d; q4: the nibble of byte d / 2).
inline int CodeAt(const uint8_t* row, int64_t d, Quantization q) {
  if (q == Quantization::kQ8) return row[d];
  const uint8_t b = row[d >> 1];
  return (d & 1) ? (b >> 4) : (b & 0x0F);
}

}  // namespace mpr::map
