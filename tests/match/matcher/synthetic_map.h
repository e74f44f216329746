// Synthetic route maps for the matcher tests: random L2 rows (gist/color), random bit rows
// (ldb/color) and random sparse BoW rows (bow/color) in the given segments, optionally
// positioned near a real place (Brisbane, Gardens Point). Made-up data, seeded by the caller's
// generator: the same generator state gives the same map.
#pragma once

#include <cstdint>
#include <functional>
#include <map>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include "mpr/map/core/route_map.h"
#include "mpr/match/descriptors/descriptor.h"

namespace mpr::match::testing {

struct SyntheticMapOptions {
  std::vector<int64_t> segment_sizes;  ///< Frames per segment, each >= 1.
  std::string segment_prefix = "seg";  ///< Segment s is named prefix + s.
  int l2_dimension = 24;               ///< gist/color floats per row, >= 1.
  int hamming_bytes = 16;              ///< ldb/color bytes per row, >= 1.
  int words = 200;                     ///< BoW vocabulary size, >= 1.
  int min_words = 0, max_words = 12;   ///< Words drawn per BoW row (duplicates merged).
  /// Metres (east, north) of frame k of segment s (global index j) from the origin; empty =
  /// frames have no fix and the map no UTM positions.
  std::function<std::pair<double, double>(int s, int64_t k, int64_t j)> offset_m;
  /// The map's stored fusion weights.
  std::map<std::string, double> weights = {
      {"gist/color", 1.0}, {"ldb/color", 1.0}, {"bow/color", 1.0}};
};

/// The small maps of the calibration and tuning tests: 16 gist floats, 8 ldb bytes, 3-12 of
/// 60 BoW words per row, in `segments`, without fixes.
SyntheticMapOptions SmallMapOptions(std::vector<int64_t> segments);

/// The map (see the file comment); draws from `rng` in a fixed order (L2, bits, BoW rows).
map::RouteMap SyntheticMap(std::mt19937_64& rng, const SyntheticMapOptions& options);

/// The stored descriptors of map frame j, one per channel, as a query would carry them.
std::map<std::string, Descriptor> DescriptorsOf(const map::RouteMap& m, int64_t j);

}  // namespace mpr::match::testing
