// Map operations for surveyors: merge several route maps into one, trim a map down (by frame
// range, time, segment, geofence, spacing, channels). The tools `mapmerge` and `maptrim` are
// thin shells over MergeMapFiles / TrimMapFile.
//
// Both operations work on in-memory RouteMap values (MergeMaps, TrimMap) and never modify their
// inputs; the *File variants read the inputs, refuse an output path naming an input
// (SameFile), write the result atomically (TrimMapFile with WriteRouteMap, which validates it
// first; MergeMapFiles streams its inputs into a StreamedMapWriter, validating piece by
// piece), and report sizes. Given valid inputs the results pass ValidateRouteMap (the *File
// variants check it before writing: an invalid result is never written). Pure functions, no shared
// state: thread-safe (file I/O serialises on the HDF5 lock of the map reader and writer).
//
// Segment origins (how merge recognises shards and trims of one build).
// Cone votes never cross segments, so a merge may join the last segment of input i and the
// first segment of input i+1 into one segment only if they are one piece of a traversal cut in
// two: same `source`, same `name`, and the second starts at the frame right after the one the
// first ends with. Positions are counted in a "frame space": for a map made by `mapbuild`, the
// concatenated frames of its traversals (provenance.config["shard"] = {"first_frame",
// "end_frame", "total_frames", ...} and config["traversals"], map_builder.h); the space is
// named after the traversal list and the total, so only shards of the same build
// configuration are comparable. Without skipped frames map frame i of a build is position
// first_frame + i; with skipped frames only the shard's two ends are known (a build does not
// split segments at skipped frames, so joining there still equals one build).
// MergeMaps and TrimMap record the origins of the map they produce in their provenance entry:
//   config["segment_origins"] = [{"source": str, "name": str, "space": str,
//                                 "frame_count": int, "first_frame": int, "last_frame": int},
//                                ...]   (one per segment; positions inclusive, -1 = unknown)
// so merge(trim(A, first half), trim(A, second half)) gives A's segments back. A map's origins
// are found by searching its provenance from the newest entry backwards for a
// `segment_origins` that matches its segments (count, and per segment source, name and
// frame_count) or a mapbuild shard record that fits its frame count; without either they are
// unknown and nothing is joined.

#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "mpr/map/core/channel_storage.h"
#include "mpr/map/core/route_map.h"
#include "mpr/map/core/status.h"

namespace mpr::map {

// ------------------------------------------------------------------------------------------
// Merge

/// How MergeMaps combines its inputs.
struct MergeOptions {
  /// false: every input must have the same channel set, each channel identical in kind,
  /// modality, metric, element type, dimension and params (and BoW channels the same
  /// vocabulary fingerprint), else kMismatch naming the input, the channel and what differs.
  /// true: keep only the channels that every input has and that agree in all of these; the
  /// others are dropped (MergeSummary::dropped_channels says why). No channel left = error.
  bool common_channels = false;
  /// Display name of each input (its path) for messages and provenance; empty = "input #k"
  /// (1-based). If set, one entry per input.
  std::vector<std::string> input_names;
  /// Hex SHA-256 of each input file, recorded in the merge provenance entry; empty or one
  /// entry per input ("" = not hashed).
  std::vector<std::string> input_sha256;
  /// Prepended to the frame ids of each input (e.g. "north:"), so maps whose ids clash can be
  /// merged; empty = ids are kept and a clash is kMismatch naming both inputs and the id. If
  /// set, one entry per input.
  std::vector<std::string> id_prefixes;
  /// Join consecutive inputs' segments that continue each other (see "Segment origins" above).
  bool join_shards = true;
  /// Grid index cell edge of the output, metres. 0 = the inputs' common cell size (inputs that
  /// differ are kMismatch naming both sizes); > 0 = rebuild with this size.
  double grid_cell_size_m = 0.0;
  /// Provenance entry of the merge: tool name written as Provenance::tool.
  std::string tool = "mapmerge";
  /// MergeMapFiles: frames and rows of an input read, validated and written at a time, >= 0;
  /// 0 = about 8 MiB of frame records and descriptors (at least 1024 rows). The result does
  /// not depend on it.
  int64_t block_rows = 0;
  /// MergeMapFiles: id hashes sorted in memory at a time in the search for repeated ids, >= 0;
  /// 0 = 2^20 (8 MiB). Each run is one pass over the spilled hashes, so small values are for
  /// tests only. The result does not depend on it.
  int64_t id_hash_run = 0;

  Status Validate() const;  ///< Checks field values alone (not against the inputs).
};

/// A channel that MergeMaps (common_channels) or TrimMap dropped, and why.
struct DroppedChannel {
  std::string name;
  std::string reason;  ///< e.g. "missing in input #2", "params differ in b.h5: ...".
};

/// What MergeMaps did.
struct MergeSummary {
  std::vector<int64_t> input_frames;  ///< Frames of each input.
  int64_t output_frames = 0;
  int64_t output_segments = 0;
  int64_t joined_segments = 0;  ///< Segment pairs joined because they continue each other.
  /// Inputs that hold parts of one traversal out of order (shard 3 before shard 1): their
  /// parts stay separate segments.
  std::vector<std::string> warnings;
  std::vector<std::string> channels;             ///< Channels of the output, in output order.
  std::vector<DroppedChannel> dropped_channels;  ///< Only with common_channels.
  int32_t utm_zone = 0;                          ///< Output zone, 0 = no fixes.
  bool utm_north = true;
  int64_t reprojected_frames = 0;  ///< Frames re-projected because their input's zone differed.
  /// Derived parts of the inputs that the merged map does not carry (they describe the inputs'
  /// frames, not the union's): the kept channels whose ungated-search graph some input had, in
  /// the output's channel order (mapindex builds them again), and whether some input had a null
  /// sample (mapcalibrate draws it again; without one the matcher draws it at start-up).
  std::vector<std::string> ann_dropped;
  bool calibration_dropped = false;
};

/// Merges `inputs` (non-null, at least one; borrowed, not modified) into a new map, in order:
/// - frames: input 0's frames, then input 1's, ...; re-indexed; ids kept (or prefixed). Ids must
///   be unique across inputs (kMismatch naming both inputs and the id).
/// - segments: each input keeps its segments in order (first_frame shifted), except that
///   consecutive inputs' boundary segments that continue each other are joined (join_shards).
/// - UTM: the zone and hemisphere are those ChooseMapZone (geodesy.h) picks for the fixes of
///   all inputs together, i.e. what one build of the union would use; frames of an input in
///   another zone/hemisphere are re-projected from their lat/lon (ToUtm with the forced zone).
/// - grid index: rebuilt over the merged positions (cell size: see grid_cell_size_m).
/// - channels: in input 0's order; rows concatenated. See MergeOptions::common_channels.
/// - vocabulary: input 0's if a BoW channel is kept (all inputs then share its fingerprint),
///   else none.
/// - image size: must be equal in every input (kMismatch), the descriptors depend on it.
/// - matcher params: input 0's (weights of dropped channels removed).
/// - provenance: every input's entries in order, then one merge entry (tool, version, time,
///   config {common_channels, join_shards, id_prefixes, grid_cell_size_m, dropped_channels,
///   segment_origins}, inputs {role "map", path, sha256} per input).
/// Errors name the input (MergeOptions::input_names, else "input #k") and the object at fault.
/// `summary` (optional, out) receives what was done.
Result<RouteMap> MergeMaps(const std::vector<const RouteMap*>& inputs, const MergeOptions& options,
                           MergeSummary* summary = nullptr);

// ------------------------------------------------------------------------------------------
// Geofences

/// A lat/lon box, boundaries inclusive. Does not cross the antimeridian (min_lon <= max_lon);
/// use a MultiPolygon split at +-180 for that.
struct GeoBox {
  double min_lat_deg = 0;  ///< Degrees, [-90, 90], <= max_lat_deg.
  double min_lon_deg = 0;  ///< Degrees, [-180, 180], <= max_lon_deg.
  double max_lat_deg = 0;
  double max_lon_deg = 0;

  Status Validate() const;
  bool Contains(double lat_deg, double lon_deg) const;  ///< False for non-finite input.
};

/// One polygon: rings[0] the outer boundary, rings[1..] holes (GeoJSON, RFC 7946 3.1.6).
/// A ring is a list of (lon_deg, lat_deg) vertices, closed implicitly (the closing vertex of
/// the GeoJSON ring is not stored), >= 3 vertices.
struct GeoPolygon {
  std::vector<std::vector<std::pair<double, double>>> rings;
};

/// A union of polygons (a GeoJSON Polygon is a one-element MultiPolygon). Point-in-polygon is
/// planar in (lon, lat) degrees by ray casting (even-odd rule per ring): a point is inside a
/// polygon if inside its outer ring and in none of its holes, and inside the fence if inside
/// any polygon. Points exactly on an edge may fall either side (no tolerance is applied).
/// Edges are straight in lon/lat, not geodesics; a polygon must not cross the antimeridian
/// (RFC 7946 3.1.9: split it; ParseGeoJsonFence refuses an edge over 180 degrees of longitude).
/// Plain data; Contains is const and thread-safe.
struct GeoFence {
  std::vector<GeoPolygon> polygons;
  std::string source;  ///< Where it was read from (file path), for messages and provenance.

  bool Contains(double lat_deg, double lon_deg) const;  ///< False for non-finite input.
};

/// Parses GeoJSON text holding polygons: a Polygon or MultiPolygon geometry, a Feature with
/// such a geometry, or a FeatureCollection whose features all have one (their union). Rings
/// must have >= 4 positions, first == last, finite lon in [-180, 180] and lat in [-90, 90],
/// and no edge spanning more than 180 degrees of longitude (a ring across the antimeridian:
/// split it at +-180 into a MultiPolygon).
/// Holes are respected. Errors (kParseError) start with `source_name` and name the offending
/// feature / polygon / ring / position ("fence.geojson: features[2].geometry: type 'Point' is
/// not a Polygon or MultiPolygon").
Result<GeoFence> ParseGeoJsonFence(const std::string& text, const std::string& source_name);
/// Reads and parses a GeoJSON file (kNotFound / kIoError naming the path if unreadable).
Result<GeoFence> ReadGeoJsonFenceFile(const std::string& path);

// ------------------------------------------------------------------------------------------
// Trim

/// Half-open range [begin, end) of frame indices; a missing side is unbounded.
struct FrameRange {
  std::optional<int64_t> begin;  ///< First frame kept, >= 0.
  std::optional<int64_t> end;    ///< One past the last frame kept, >= begin.
};

/// Half-open range [begin_s, end_s) of MapFrame::timestamp_s; a missing side is unbounded.
struct TimeRange {
  std::optional<double> begin_s;  ///< Seconds, finite.
  std::optional<double> end_s;    ///< Seconds, finite, >= begin_s.
};

/// What TrimMap keeps. Every filter that is set must accept a frame for it to be kept (the
/// filters intersect); the spacing filter is applied last, on the frames the others kept.
struct TrimOptions {
  /// Keep frames with index in the range (indices of the input map). A bound beyond the map's
  /// frame count is kInvalidArgument (not clamped), so a typo is not silently accepted.
  std::optional<FrameRange> frames;
  /// Keep frames whose timestamp is in the range. Frames without a timestamp (NaN) are outside
  /// every time range.
  std::optional<TimeRange> time;
  /// Keep only the frames of this segment (index into the input's segments, >= 0).
  std::optional<int32_t> segment;
  /// Keep frames whose fix is inside the box. Frames without a fix are outside any geofence.
  std::optional<GeoBox> bbox;
  /// Keep frames whose fix is inside the polygons. Frames without a fix are outside.
  std::optional<GeoFence> polygon;
  /// Spacing, metres (UTM, Euclidean), >= 0; 0 = off. Walking each segment in order, a frame
  /// with a fix is kept only if it is >= min_spacing_m from the last kept frame with a fix of
  /// that segment (the first frame with a fix of each segment is kept). Frames without a fix
  /// cannot be measured and are kept (they do not move the reference point): dropping them
  /// would silently delete the GNSS-less stretches of a route. Matching: thinning a route to
  /// every f-th frame makes a query at the original rate advance 1/f map frames per frame, so
  /// the matcher's v_min must stay <= 1/f (the stored matcher params are not changed; thinning
  /// to every 2nd frame with the paper's v_min = 0.4 leaves little margin).
  double min_spacing_m = 0.0;
  /// Channels to keep (names); empty = all. Unknown name = kNotFound naming it and listing the
  /// map's channels. Exclusive with drop_channels.
  std::vector<std::string> keep_channels;
  /// Channels to remove; same rules. Removing every channel is an error.
  std::vector<std::string> drop_channels;
  /// Split a segment where the frame/time/segment/geofence filters removed at least this many
  /// frames between two kept frames, so that cone votes (which treat consecutive map frames as
  /// route neighbours) never cross a gap; >= 0, 0 = never split. Unset (default): the smallest
  /// gap the sequence search cannot bridge with the map's stored velocity limits: across a gap
  /// of g frames the map advances one frame while a query at the original rate advances g+1,
  /// a velocity ratio 1/(g+1), allowed while >= matcher.v_min; so the default is
  /// floor(1/v_min - 1) + 1 (2 for the paper's v_min = 0.4: single dropped frames, e.g. a lone
  /// frame without a fix inside a geofence, do not split). Frames removed by the spacing filter
  /// never count: thinning keeps route neighbours as neighbours, just further apart. The pieces
  /// keep the segment's name and source; their origins (see above) say where each lies.
  std::optional<int64_t> split_min_gap_frames;
  /// Ship without the survey machine's paths: after trimming, StripSourcePaths (below) is
  /// applied to the result (its own trim entry included). Hashes are kept.
  bool drop_sources = false;
  /// Storage of the kept l2 channels (core/channel_storage.h): convert float32 channels to
  /// q8/q4 codes trained on the kept rows, or back; empty = keep each channel's storage. Names
  /// must be kept l2 channels (kInvalidArgument otherwise). Applied after the frame filters.
  StorageSpec storage;
  /// Display name of the input (its path), for provenance; may be empty.
  std::string input_name;
  /// Hex SHA-256 of the input file, for provenance; may be empty.
  std::string input_sha256;
  /// Provenance entry of the trim: tool name written as Provenance::tool.
  std::string tool = "maptrim";

  Status Validate() const;  ///< Checks field values alone (not against a map).
};

/// What TrimMap did.
struct TrimSummary {
  int64_t input_frames = 0;
  int64_t output_frames = 0;
  int64_t removed_by_filters = 0;  ///< Frames removed by frame/time/segment/geofence filters.
  int64_t removed_by_spacing = 0;  ///< Frames the spacing filter removed after those.
  int64_t input_segments = 0;
  int64_t output_segments = 0;
  int64_t split_segments = 0;                    ///< Extra segments created by splitting at gaps.
  std::vector<std::string> channels;             ///< Channels of the output.
  std::vector<DroppedChannel> dropped_channels;  ///< Removed by keep/drop.
  bool vocabulary_dropped = false;               ///< The input's vocabulary was removed
                                                 ///< because no BoW channel remains.
  /// The input's ungated-search graphs and null sample describe its frames and rows: a trim
  /// that keeps every frame keeps the graph of each channel whose rows it leaves as they were
  /// (no --storage conversion) and the sample if it leaves every kept channel's rows so (the
  /// sample of a dropped channel goes with it); any other trim drops them (mapindex and
  /// mapcalibrate build them again). Kept and dropped graphs name the output's channels.
  std::vector<std::string> ann_kept;
  std::vector<std::string> ann_dropped;
  bool calibration_kept = false;
  bool calibration_dropped = false;
};

/// Returns a new map holding the frames `options` keeps (in order, re-indexed) with their rows
/// in every kept channel (BoW rows follow their frames), segments recomputed (split at gaps,
/// see split_min_gap_frames; segments left empty disappear), the grid index rebuilt with the
/// input's cell size, the UTM zone kept (0 if no kept frame has a fix), the vocabulary kept while a
/// BoW channel remains, matcher weights of dropped channels removed, the null sample and the
/// ungated-search graphs kept only where they still hold (TrimSummary::ann_kept), and the
/// input's provenance plus a trim entry (config: the filters and segment_origins; inputs: the
/// map). Errors:
/// invalid options (kInvalidArgument), a segment/frame bound outside the map
/// (kInvalidArgument), unknown channel (kNotFound), nothing left (kInvalidArgument "no frame
/// passes the filters" / "no channel left"). `summary` (optional, out) says what was done.
Result<RouteMap> TrimMap(const RouteMap& input, const TrimOptions& options,
                         TrimSummary* summary = nullptr);

/// What StripSourcePaths changed.
struct StripSummary {
  int64_t frame_sources = 0;     ///< Frame image names shortened (color, depth, infrared).
  int64_t segment_sources = 0;   ///< Segment sources shortened.
  int64_t provenance_paths = 0;  ///< Provenance input paths and config/skipped-frame strings.
  int64_t frame_ids = 0;         ///< Frame ids that held a path of the survey machine.
  /// Such ids left as they were: made relative they would coincide with another id (only
  /// when a segment's name cannot tell them apart); mapinfo still counts them.
  int64_t frame_ids_kept = 0;
};

/// Removes where the surveyor's files lay from a map, so it can ship: every frame image name
/// becomes relative to the deepest folder holding all of that modality's images of its segment
/// (so "/home/s/walk1/img/0001.png" -> "0001.png", or "left/0001.png" when a segment mixes
/// folders); segment sources, provenance input paths and, in provenance configs and skipped
/// frame notes, every absolute path and every string equal to a segment source or input path
/// become their file name. A frame id that holds such a path (an image list of absolute paths
/// gives ids like "/home/s/walk1/img/0001.png", or "walk1//home/..." behind a segment prefix,
/// "walk1:/home/..." behind a merge prefix;
/// FrameIdPathStart) keeps its prefix and loses the folder its segment's such ids share, as the
/// image names do; where that makes an id without a prefix coincide with another id, all such
/// ids of its segment are prefixed with the segment's name ("walk2/0001.png"); an id that still
/// coincides (segments of one name) takes its frame index ("walk/0001.png#17"), and one that
/// would coincide even then is kept (StripSummary::frame_ids_kept). Ids are unique within a map,
/// not across maps: two stripped maps of one folder layout merge with `mapmerge --prefix-ids`.
/// SHA-256 digests and everything else stay, so merges still recognise shards (a segment's source
/// and its recorded origin change alike). Idempotent.
StripSummary StripSourcePaths(RouteMap* map);

/// Where a path of the survey machine starts in frame id `id`: 0 if the id is one
/// (IsAbsoluteSourcePath), p + 1 if it follows a prefix ending in '/' or ':' at p
/// ("seg//home/s/x.png" -> 4, mapmerge --prefix-ids' "walk1:/home/s/x.png" -> 6; after a ':',
/// "b:" is one more merge prefix, not a drive), npos if it holds none.
size_t FrameIdPathStart(const std::string& id);

/// True if `path` looks like a path of the machine that made the map (starts with '/' or '~',
/// or a drive letter "C:\" / "C:/").
bool IsAbsoluteSourcePath(const std::string& path);

// ------------------------------------------------------------------------------------------
// Command-line value parsers (shared by the tools and tests). Errors are kInvalidArgument
// quoting the text and saying what is expected.

/// "A:B", "A:", ":B" or ":" with non-negative integers A <= B.
Result<FrameRange> ParseFrameRange(const std::string& text);
/// "A:B", "A:", ":B" with finite decimal seconds A <= B.
Result<TimeRange> ParseTimeRange(const std::string& text);
/// "LAT0,LON0,LAT1,LON1": two opposite corners in any order, degrees.
Result<GeoBox> ParseGeoBox(const std::string& text);
/// "a,b,c": comma-separated non-empty names, no duplicates.
Result<std::vector<std::string>> ParseNameList(const std::string& text);

// ------------------------------------------------------------------------------------------
// File operations (what the tools call)

/// Sizes reported by the file operations.
struct FileOpReport {
  std::vector<std::string> input_paths;
  std::vector<int64_t> input_file_bytes;  ///< Size of each input file, bytes.
  std::string output_path;
  int64_t output_file_bytes = 0;  ///< Size of the written output, bytes.
};

/// Merges map files into `output_path`; the result is the map MergeMaps gives for the inputs
/// read whole (options' input_names / input_sha256 are filled from the paths when empty), but
/// the inputs are streamed so that memory does not grow with their number or size: a first
/// pass reads each input's header (no frames, grid or rows: ReadOptions::load_frames false)
/// and its frames block by block (ReadFrameRows) only to collect the fixes and id hashes
/// (into temporary files beside the output, unlinked once open) and the string widths, chooses the
/// channels, the zone (ChooseMapZoneStreamed over the spilled fixes) and segments and checks id
/// uniqueness (spilled hashes searched in runs; equal hashes resolved on the ids); a second pass
/// reads each input's frames and kept channels' rows block by block (ReadFrameRows,
/// ReadChannelRows, checksums verified; MergeOptions::block_rows), validates each block's frames
/// and rows as merged (ValidateRouteMap on that piece of the output) and appends them to the output
/// (StreamedMapWriter, map_writer.h). Peak memory: one block (about 8 MiB), one run of 2^20 id
/// hashes (8 MiB), the output grid's cells (24 bytes per non-empty cell, twice that while they
/// are counted; the writer builds the grid from the positions it wrote, GridIndex::
/// BuildStreamed), every input's header (segments, provenance, channel headers) and one copy of
/// each embedded network; nothing else per output frame (docs/benchmarks.md, "Map merge").
/// Temporary disk beside the output: 24 bytes per output frame. The output is atomic (temporary
/// name, renamed when complete; on error nothing is left). Refuses (kInvalidArgument) an empty
/// input list, an input given twice and an output path that names an input (SameFile). One input is
/// accepted (a copy with a merge entry). Inputs are never opened for writing; an input whose frame
/// or segment count changes between the passes is kIoError.
Result<FileOpReport> MergeMapFiles(const std::vector<std::string>& input_paths,
                                   const std::string& output_path, const MergeOptions& options,
                                   MergeSummary* summary = nullptr);

/// Reads the input (only the channels that will be kept, checksums verified), trims it and
/// writes `output_path` atomically (validated first). Refuses (kInvalidArgument) an output path
/// that names the input. options.input_name / input_sha256 are filled from the path when empty.
Result<FileOpReport> TrimMapFile(const std::string& input_path, const std::string& output_path,
                                 const TrimOptions& options, TrimSummary* summary = nullptr);

}  // namespace mpr::map
