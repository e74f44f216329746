// Summaries of route maps (`mapinfo`) and GeoJSON export of the route.
//
// Pure functions over a RouteMap or a map file; they never print. Thread-safe (no shared
// state beyond the HDF5 lock taken by the reader).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "mpr/map/core/route_map.h"
#include "mpr/map/core/status.h"

namespace mpr::map {

/// Per-channel facts for the summary.
struct ChannelSummary {
  std::string name;  ///< "<kind>/<modality>".
  std::string kind;
  std::string modality;
  std::string metric;
  std::string element_type;    ///< "float32" or "uint8".
  std::string storage;         ///< "float32", "q8", "q4" (l2), "binary" (Hamming), "sparse" (BoW).
  int64_t dimension = 0;       ///< Elements per row (BoW: vocabulary words).
  int64_t rows = 0;            ///< Rows held (== frames in a complete map).
  int64_t nonzeros = 0;        ///< BoW: stored (word, weight) entries; dense: rows * dimension.
  int64_t bytes = 0;           ///< Uncompressed in-memory size of the channel's arrays, bytes.
  double bytes_per_frame = 0;  ///< bytes / rows (0 without rows).
  nlohmann::json params;       ///< Extractor parameters.
};

/// Everything `mapinfo` prints about a map.
struct MapSummary {
  std::string path;              ///< File summarised ("" when built from memory).
  int64_t file_size_bytes = -1;  ///< Size of the file, bytes; -1 when built from memory.
  int32_t schema_major = 0;      ///< Version the file was written with (before any upgrade).
  int32_t schema_minor = 0;
  int32_t image_width = 0;  ///< Working image size, px.
  int32_t image_height = 0;
  int64_t frames = 0;           ///< Frames in the map.
  int64_t frames_with_fix = 0;  ///< Frames with a valid GNSS fix.
  /// Route length, metres: sum over segments of the UTM distances between consecutive frames
  /// *with a fix* within the segment (frames without a fix are skipped, not bridged across
  /// segments). 0 without fixes.
  double route_length_m = 0.0;
  bool has_bbox = false;      ///< False when no frame has a fix (bbox fields then NaN).
  double min_lat_deg = kNaN;  ///< Bounding box of the fixes, degrees.
  double max_lat_deg = kNaN;
  double min_lon_deg = kNaN;
  double max_lon_deg = kNaN;
  int32_t utm_zone = 0;  ///< 1..60, 0 = no fixes.
  bool utm_north = true;
  std::vector<Segment> segments;
  std::vector<ChannelSummary> channels;
  std::string vocabulary_fingerprint;  ///< "" without a vocabulary.
  int64_t vocabulary_words = 0;
  int64_t vocabulary_nodes = 0;
  int32_t vocabulary_branching = 0;
  int32_t vocabulary_depth = 0;
  /// The calibrated decision's stored null sample: pseudo-queries (0 = none: the matcher draws
  /// it at start-up; mapcalibrate stores it), channels sampled, walk length in frames.
  int64_t calibration_pseudo_queries = 0;
  int64_t calibration_channels = 0;
  int32_t calibration_walk_length = 0;
  /// "frame" or "walk" (CalibrationData::exclusion).
  std::string calibration_exclusion;
  /// The sample's same-place radius, metres; NaN when it was drawn by frames alone.
  double calibration_same_place_radius_m = kNaN;
  /// Segments holding frames with a GNSS fix (two or more: a place may be shown twice).
  int64_t positioned_segments = 0;
  /// Frames whose place their own segment shows again (a loop, an out-and-back walk:
  /// FindSegmentRevisits), at the stored sample's same-place radius (SampleRevisitRadiusM), or
  /// at the default radius when the map carries no sample.
  int64_t revisited_frames = 0;
  /// The sample joined those revisits (schema >= 1.5: CalibrationData::same_place_loops).
  bool calibration_same_place_loops = false;
  /// Whether the matcher takes the sample as it is (CalibrationIsCurrent); if not, it draws its
  /// own at start-up and mapcalibrate redraws it.
  bool calibration_current = false;
  /// Pseudo-queries with a best match in some channel (the others had no candidate outside
  /// their exclusion, e.g. on a segment of at most 2 x exclusion + 1 frames: no sample).
  int64_t calibration_with_candidates = 0;
  /// Whether the sample serves the map's stored n_q (n_q <= exclusion - rival radius and <=
  /// walk length, libmatch's MaxWindow); if not, the matcher draws a wider one at start-up
  /// and the two figures below are 0.
  bool calibration_serves_n_q = false;
  /// Null windows of the map's stored n_q: runs of n_q pseudo-queries of one walk, each with
  /// a candidate in a channel of nonzero stored weight. The calibrated confidence of an
  /// ungated full-window query is at most full / (full + 1) (the conformal rank), so a map
  /// with few of them cannot certify a place at a high threshold (33 are needed to exceed
  /// 0.97); gated queries are ranked against their own, smaller gate nulls.
  int64_t calibration_full_windows = 0;
  double calibration_max_confidence = 0.0;  ///< full / (full + 1).
  /// One ungated-search graph (RouteMap::ann).
  struct Ann {
    std::string channel;
    std::string method;  ///< "hnsw".
    int32_t m = 0;
    int32_t ef_construction = 0;
    int32_t layers = 0;  ///< max_level + 1.
    int64_t bytes = 0;   ///< In-memory size of its arrays, bytes.
    /// Bound to its channel's rows by their digest (schema >= 1.6; the reader checked they
    /// agree); false for a graph written before (accepted as it is).
    bool bound = false;
  };
  std::vector<Ann> ann;  ///< Empty: ungated queries are searched exhaustively.
  /// One embedded network file (RouteMap::networks), without its bytes.
  struct Network {
    std::string sha256;
    std::string file_name;
    int64_t bytes = 0;
  };
  std::vector<Network> networks;
  MatcherParams matcher;
  double grid_cell_size_m = 0.0;  ///< Grid index cell edge, metres.
  int64_t grid_cells = 0;         ///< Non-empty grid cells.
  std::vector<Provenance> provenance;
  /// What the map tells about the machine it was made on (StripSourcePaths, map_ops.h):
  int64_t frames_with_source_names = 0;  ///< Frames naming at least one source image.
  /// Frame image names, frame ids holding such a path (FrameIdPathStart), segment sources
  /// and provenance input paths that are absolute (IsAbsoluteSourcePath): 0 after
  /// `maptrim --drop-sources`.
  int64_t absolute_source_paths = 0;
  /// The detached signature "<map>.sig" (map_signature.h); files only.
  bool signature_present = false;
  std::string signature_key_id;  ///< Key that signed, "" if unsigned.
  /// The file's bytes are the signed ones and the signature verifies with the key it names
  /// (whether that key is trusted is for the reader's trusted key set to decide).
  bool signature_valid = false;
  std::string signature_error;  ///< Why not valid ("" if valid or unsigned).

  /// One JSON object with every field above (NaN bbox fields become null). Keys: path,
  /// file_size_bytes, schema_version {major, minor}, image_size {width, height}, frames,
  /// frames_with_fix, route_length_m, bbox {min_lat_deg, max_lat_deg, min_lon_deg,
  /// max_lon_deg} or null, utm {zone, north}, segments [...], channels [...], vocabulary
  /// {fingerprint, words, nodes, branching, depth} or null, networks [{sha256, file_name,
  /// bytes}], calibration {pseudo_queries, channels, walk_length, exclusion, current,
  /// same_place_radius_m (null: drawn by frames alone), with_candidates, serves_stored_n_q,
  /// full_windows, max_confidence} or null, matcher
  /// {...}, grid {cell_size_m, cells}, provenance [...], sources {frames_with_names,
  /// absolute_paths}, signature {key_id, valid, error} or null.
  nlohmann::json ToJson() const;
  /// Human-readable multi-line summary (ends with a newline).
  std::string ToText() const;
};

/// Summary of an in-memory map (path empty, file size -1).
MapSummary SummarizeMap(const RouteMap& map);

/// Reads the map (with descriptors, to count BoW entries; checksums verified) and summarises
/// it, including the file size and the version the file was written with.
Result<MapSummary> SummarizeMapFile(const std::string& path);

/// The route as a GeoJSON FeatureCollection (RFC 7946, lon/lat order, WGS84): one LineString
/// Feature per segment over its frames with a fix (properties: type "segment", segment index,
/// name, source, frames, frames_with_fix; segments with fewer than two fixes get no
/// LineString), then one Point Feature per frame with a fix (properties: type "frame", id,
/// index, segment, timestamp_s or null, alt_m / accuracy_m or null).
nlohmann::json RouteGeoJson(const RouteMap& map);

/// Writes RouteGeoJson(map) atomically to `path` (pretty-printed, trailing newline).
Status WriteRouteGeoJson(const RouteMap& map, const std::string& path);

/// What `mapinfo` does, as one library call.
struct MapInfoOptions {
  std::string map_path;  ///< Map file to summarise. Required.
  /// Also run ValidateRouteMap on the map read (checksums verified), recompute every channel's
  /// stored row digest from its rows (CheckRowDigests) and, when a signature
  /// "<map>.sig" lies beside it, check that it verifies with the key it names (a map whose
  /// bytes changed after signing fails: every reader with a trusted key set would refuse it).
  bool validate = false;
  std::string geojson_path;  ///< If non-empty, write the route GeoJSON here (atomically), unless
                             ///< validation was requested and failed.

  /// Error (kInvalidArgument) naming the bad field.
  Status Validate() const;
};

/// Outcome of RunMapInfo.
struct MapInfoResult {
  MapSummary summary;
  bool validated = false;  ///< Validation was requested.
  Status validation;       ///< Its outcome (OK when passed or not requested).
  bool geojson_written = false;
};

/// Reads the map once (every dataset, checksums verified), summarises it, optionally validates
/// it and writes its GeoJSON. A map that cannot be read is an error; a map that reads but
/// fails validation is a result with a non-OK `validation` (the summary is still filled).
Result<MapInfoResult> RunMapInfo(const MapInfoOptions& options);

}  // namespace mpr::map
