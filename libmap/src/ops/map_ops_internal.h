// Private helpers shared by map_merge.cc and map_trim.cc (not installed).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "mpr/map/core/route_map.h"
#include "mpr/map/core/status.h"

namespace mpr::map::internal {

/// Where one segment's frames lie (see "Segment origins" in map_ops.h): positions
/// first_frame..last_frame (inclusive, -1 = unknown) in the frame numbering `space` (e.g. the
/// concatenated frames of one mapbuild's traversals); positions in different spaces are not
/// comparable.
struct SegmentOrigin {
  std::string source;
  std::string name;
  std::string space;
  int64_t frame_count = 0;
  int64_t first_frame = -1;
  int64_t last_frame = -1;

  /// The segment holds every position from first to last (no frame missing).
  bool dense() const {
    return first_frame >= 0 && last_frame >= first_frame &&
           last_frame - first_frame + 1 == frame_count;
  }
  /// Position of the segment's local frame k (0-based), -1 if unknown: known for every k of a
  /// dense segment, else only for the first and last frame.
  int64_t SourceIndex(int64_t k) const;
  /// `next` starts right after this segment ends: same source, name and space, known
  /// positions, next.first_frame == last_frame + 1.
  bool ContinuedBy(const SegmentOrigin& next) const;
};

/// The origins of map.segments (one per segment), found as map_ops.h documents. map.frames
/// may be empty (a header read with ReadOptions::load_frames false): frame counts are taken
/// from the segments.
std::vector<SegmentOrigin> FindSegmentOrigins(const RouteMap& map);

/// JSON array for Provenance::config["segment_origins"].
nlohmann::json OriginsToJson(const std::vector<SegmentOrigin>& origins);

/// A provenance entry stamped with this library's version and the current UTC time.
Provenance MakeProvenance(const std::string& tool, nlohmann::json config,
                          std::vector<ProvenanceInput> inputs);

/// Rebuilds map->grid from the frames' UTM positions with the given cell size.
Status RebuildGrid(double cell_size_m, RouteMap* map);

/// "float32" / "uint8".
const char* ElementTypeName(ElementType type);

/// Where two JSON values first differ, e.g. "params.levels: 3 vs 4" (with `prefix` "params");
/// "" when equal.
std::string DescribeJsonDifference(const nlohmann::json& a, const nlohmann::json& b,
                                   const std::string& prefix);

/// An empty channel with the header (name, kind, modality, metric, element type, dimension,
/// params) of `src`; a sparse channel gets bow_indptr = {0}.
Channel CopyChannelHeader(const Channel& src);

/// Appends rows [begin, end) of `src` to `dst` (same header). Precondition: the rows exist.
void AppendChannelRows(const Channel& src, int64_t begin, int64_t end, Channel* dst);

/// Whether two channels hold the same rows bit for bit: the same metric, element type, dimension
/// and quantisation (offsets and scales included) and equal row arrays. What a channel's
/// ungated-search graph and null sample were computed from, so either stays valid while it holds.
bool SameRows(const Channel& a, const Channel& b);

/// Removes the weights of channels the map no longer has.
void PruneMatcherWeights(RouteMap* map);

/// Sets out->networks to the networks of `sources` (deduplicated by hash, sorted) that some
/// channel of `out` refers to: a network is referred to when its sha256 appears as a string
/// value anywhere in a channel's params (the CNN kind records model_sha256/config_sha256).
void KeepReferencedNetworks(const std::vector<const RouteMap*>& sources, RouteMap* out);

}  // namespace mpr::map::internal
