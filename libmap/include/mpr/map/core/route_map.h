// The in-memory route map: everything a map file (schemas/route_map_v1.md) holds.
//
// A RouteMap is plain data; reader/map_reader.h reads it, writer/map_writer.h writes it,
// ops/map_ops.h merges and trims it, and libmatch builds a read-only matching view from it.
// Frame indices are 0-based positions in `frames`; every per-frame array has frames.size()
// rows.
#pragma once

#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "mpr/map/core/grid_index.h"
#include "mpr/map/core/revisits.h"
#include "mpr/map/core/traversal.h"

namespace mpr::map {

/// Schema version this library writes. Readers refuse a newer major and upgrade older ones.
inline constexpr int kSchemaVersionMajor = 1;
/// 1.1 adds the optional /calibration and /networks; 1.2 quantised l2 channels and the
/// optional /ann (ungated search indices); 1.3-1.5 the calibration's sampling marks
/// (CalibrationData); 1.6 the row digests that bind a graph to its channel's rows
/// (core/rows_digest.h).
inline constexpr int kSchemaVersionMinor = 6;

/// The longest sequence window (n_q, queries) a map may store or a matcher accept: far beyond
/// the paper's sweep (3-79), small enough that every per-window table stays a few megabytes.
inline constexpr int kMaxWindowQueries = 1000;
/// The largest frame count a null sample's walk length, exclusion or rival radius may have (a
/// bound, so that index arithmetic on them cannot overflow).
inline constexpr int64_t kMaxCalibrationFrames = 1000000;

/// One database frame.
struct MapFrame {
  std::string id;             ///< Unique within the map.
  double timestamp_s = kNaN;  ///< Seconds, NaN = unknown.
  std::string color_source;   ///< Source image names (as imported), for provenance/inspection.
  std::string depth_source;
  std::string infrared_source;
  GnssFix fix;               ///< WGS84 fix (lat/lon/alt/accuracy), NaN where unknown.
  double easting_m = kNaN;   ///< UTM easting in the map's zone (RouteMap::utm_zone), metres.
  double northing_m = kNaN;  ///< UTM northing in the map's zone, metres (false northing applied
                             ///< for the southern hemisphere).
  int32_t segment = 0;       ///< Index into RouteMap::segments.

  bool gnss_valid() const { return fix.valid(); }
};

/// A contiguous run of frames from one traversal. Segments are ordered and cover all frames:
/// segments[s].first_frame == sum of earlier frame_counts. Cone votes never cross segments.
struct Segment {
  std::string name;         ///< e.g. the traversal name.
  int64_t first_frame = 0;  ///< Index of the first frame.
  int64_t frame_count = 0;  ///< Number of frames, >= 1.
  std::string source;       ///< Traversal source path.
};

/// Element storage of a descriptor channel.
enum class ElementType { kFloat32, kUint8 };

/// Compact storage of an "l2" channel (core/channel_storage.h): none = float32 rows; kQ8 / kQ4 =
/// per-dimension affine codes of 8 / 4 bits held in `u8` (schema >= 1.2).
enum class Quantization { kNone, kQ8, kQ4 };

/// One descriptor channel (descriptor kind on one modality), e.g. "gist/color".
/// Dense channels store a frames x dimension row-major matrix in `f32` (kFloat32) or `u8`
/// (kUint8, packed bits for Hamming). A quantised l2 channel (quantization != kNone) has
/// element type kUint8 and holds frames x CodeBytes(dimension) codes in `u8` plus one offset
/// and one scale per dimension (row value = offset + scale * code; channel_storage.h).
/// Sparse BoW channels (kind "bow") store a CSR matrix:
/// row r has entries [bow_indptr[r], bow_indptr[r+1]) of (bow_word, bow_weight), words strictly
/// increasing within a row, weights > 0, each row L1-normalised.
struct Channel {
  std::string name;      ///< "<kind>/<modality>".
  std::string kind;      ///< "gist", "ldb", "bow", "cnn" (see libmatch descriptor table).
  std::string modality;  ///< "color", "depth", "infrared".
  std::string metric;    ///< "l2", "hamming", "bow_l1".
  ElementType element_type = ElementType::kFloat32;
  int64_t dimension = 0;  ///< Elements per row (bytes for binary; vocabulary words for BoW;
                          ///< floats of the reconstructed row for quantised channels).
  nlohmann::json params;  ///< Extractor parameters, enough to rebuild the identical extractor.
  Quantization quantization = Quantization::kNone;  ///< l2 channels only.
  std::vector<float> quant_offset;                  ///< Per dimension (quantised channels), finite.
  std::vector<float> quant_scale;  ///< Per dimension (quantised channels), finite, >= 0.

  std::vector<float> f32;           ///< Dense float rows (kFloat32).
  std::vector<uint8_t> u8;          ///< Dense byte rows (kUint8).
  std::vector<int64_t> bow_indptr;  ///< Sparse rows: size frames+1 (kind "bow").
  std::vector<uint32_t> bow_word;
  std::vector<float> bow_weight;
  /// The digest of the rows (ChannelRowsSha256, core/rows_digest.h) as the file stored it
  /// (schema >= 1.6); "" when unknown (an older file, a channel made in memory). Writers
  /// compute the digest they write from the rows; the graph check of ValidateRouteMap compares
  /// with this field, so whatever changes a channel's rows in place clears it
  /// (ConvertChannelStorage does); HeaderOnly leaves it "".
  std::string rows_sha256;

  bool sparse() const { return kind == "bow"; }
  bool quantized() const { return quantization != Quantization::kNone; }
  int64_t num_rows() const;  ///< Rows held (dense: bytes / row bytes; sparse: indptr.size()-1).
  /// An empty channel with this one's header: name, kind, modality, metric, element type,
  /// dimension, params and quantisation; a sparse channel gets bow_indptr = {0}.
  Channel HeaderOnly() const;
};

/// A hierarchical binary vocabulary (DBoW-style), as stored in a map or vocabulary file.
/// Nodes are in breadth-first order; node 0 is the root (no descriptor). Leaves are words.
struct VocabularyData {
  int32_t branching = 0;                 ///< k, children per node (<= k).
  int32_t depth = 0;                     ///< Levels below the root.
  int32_t descriptor_bytes = 32;         ///< Bytes per binary descriptor (ORB: 32).
  std::vector<int32_t> node_parent;      ///< Per node; -1 for the root.
  std::vector<uint8_t> node_descriptor;  ///< nodes x descriptor_bytes (root row is zeros).
  std::vector<int32_t> node_word;        ///< Word id of a leaf node, -1 for inner nodes.
  std::vector<float> word_idf;           ///< Per word, IDF weight >= 0.
  nlohmann::json params;                 ///< Training parameters (seed, images, ORB params...).
  std::string fingerprint;               ///< Hex SHA-256 of the content above (not params).

  bool empty() const { return node_parent.empty(); }
  int64_t num_nodes() const { return static_cast<int64_t>(node_parent.size()); }
  int64_t num_words() const { return static_cast<int64_t>(word_idf.size()); }
};

/// A network file carried inside the map (a "cnn" channel's model or Caffe config), so that a
/// device needs only the map. Stored as /networks/<sha256> (schemas/route_map_v1.md). Whether
/// it may be loaded is decided by the CNN module (an allow-list of hashes), not here.
struct EmbeddedNetwork {
  std::string sha256;          ///< Lowercase hex SHA-256 of `bytes` (64 digits); the key.
  std::string file_name;       ///< Base name of the file it came from, for people.
  std::vector<uint8_t> bytes;  ///< The file's contents, >= 1 byte.
};

/// Default matcher parameters stored in the map (paper defaults, algorithm.md section 3).
struct MatcherParams {
  std::map<std::string, double> weights;  ///< Per channel name, >= 0.
  int32_t n_q = 10;                       ///< Sequence window length, 1 .. kMaxWindowQueries.
  double v_min = 0.4;                     ///< Min velocity ratio, > 0.
  double v_max = 2.5;                     ///< Max velocity ratio, >= v_min.
  double threshold = 0.16;                ///< Fused score threshold in [0, 1).
  double gnss_radius_m = 15.0;            ///< GNSS gate radius, metres, > 0.
  /// Confidence threshold of the calibrated decision, [0, 1) (maptune chooses it); unset =
  /// the matcher's default (kDefaultConfidenceThreshold). Optional attribute: maps written
  /// before it existed read as unset.
  std::optional<double> confidence_threshold;
  /// The revision of the calibrated decision that `confidence_threshold` was chosen under
  /// (maptune --write records the matcher's kCalibratedDecisionRevision): the decision may
  /// report other queries at the same threshold under another revision. >= 1, set only with
  /// confidence_threshold; unset = unknown (thresholds written before it was recorded).
  /// Optional attribute.
  std::optional<int32_t> decision_revision;
};

/// One input of a map build.
struct ProvenanceInput {
  std::string role;  ///< "traversal", "image", "vocabulary", "model", "map".
  std::string path;
  std::string sha256;  ///< Hex digest of the file's contents ("" if not hashed).
};

/// How a map (or one merged part of it) was made.
struct Provenance {
  std::string tool;          ///< e.g. "mapbuild".
  std::string tool_version;  ///< Project version.
  std::string created_utc;   ///< ISO 8601.
  nlohmann::json config;     ///< The effective options.
  std::vector<ProvenanceInput> inputs;
  std::vector<std::string> skipped_frames;  ///< "<source>: <reason>" of skipped bad frames.
};

/// One channel's part of the null sample (parallel to CalibrationData::frame).
struct CalibrationChannelData {
  std::string channel;        ///< Channel name, as in `channels`.
  std::vector<int64_t> best;  ///< Best match of each pseudo-query, frame index or -1.
  std::vector<float> ratio;   ///< Its distinctiveness ratio, in [0, 1].
};

/// The map's own null sample for the calibrated "not in map" decision (libmatch
/// calibration.h describes how it is drawn and used). Empty in maps written before schema 1.1
/// and after operations that renumber frames or change rows (a merge; a trim that removes
/// frames or converts a channel's storage): the matcher then draws it itself.
struct CalibrationData {
  /// What the exclusion radius is measured from: "frame" (each pseudo-query's own frame,
  /// schema >= 1.3) or "walk" (the pseudo-query's whole walk: samples of schema 1.1 and 1.2,
  /// which the matcher no longer uses). mapcalibrate redraws outdated samples.
  std::string exclusion = "frame";
  /// Schema >= 1.4, with "frame": metres (>= 0) within which frames of two segments show one
  /// place (the same-place rule: those frames are excluded with the pseudo-query's own and are
  /// no rival of a best match). Absent in samples drawn by frames alone (schema 1.3), which
  /// the matcher uses only on a map with fewer than two positioned segments and no revisit within a
  /// segment, where both rules give the same sample. An attribute of its own, so that a 1.3 reader
  /// still loads the map.
  std::optional<double> same_place_radius_m;
  /// Schema >= 1.5, with same_place_radius_m: the rule also joined the places a walk shows
  /// twice within one segment (a loop, an out-and-back route: FindSegmentRevisits in
  /// core/revisits.h). A sample without it is current only on a map without such revisits,
  /// where both rules give the same sample.
  bool same_place_loops = false;
  int32_t walk_length = 0;              ///< Frames per pseudo walk, >= 1.
  int64_t exclusion_radius_frames = 0;  ///< Frames removed beside each pseudo-query, >= 0.
  int64_t rival_radius_frames = 0;      ///< No rival within this many frames of a best match.
  int32_t max_pseudo_queries = 0;       ///< The sampling budget it was drawn with, >= 1.
  std::vector<int64_t> frame;           ///< Pseudo-query frames, walk after walk.
  std::vector<uint8_t> walk_start;      ///< 1 where a walk begins, else 0.
  std::vector<CalibrationChannelData> channels;

  bool empty() const { return frame.empty(); }
};

/// Whether today's calibrated decision takes a stored sample as it is. It must be drawn per
/// frame ("frame"); then, with the same-place rule (same_place_radius_m present), it is
/// current if it also joined revisits within a segment (same_place_loops) or the map has none
/// at its radius; without the rule (schema 1.3), if the map has fewer than two segments
/// holding positioned frames and no revisit at the default radius: there the rule excludes
/// nothing. `revisits` says whether the map has a revisit at SampleRevisitRadiusM(c)
/// (FindSegmentRevisits). Others are outdated (the matcher draws its own; mapcalibrate
/// redraws and stores one).
inline bool CalibrationIsCurrent(const CalibrationData& c, int64_t positioned_segments,
                                 bool revisits) {
  if (c.exclusion != "frame") return false;
  if (!c.same_place_radius_m.has_value()) return positioned_segments < 2 && !revisits;
  return c.same_place_loops || !revisits;
}

/// The same-place radius at which CalibrationIsCurrent asks about revisits: the sample's own,
/// or the default for a sample drawn by frames alone.
inline double SampleRevisitRadiusM(const CalibrationData& c) {
  return c.same_place_radius_m.value_or(kSamePlaceRadiusM);
}

/// A navigable small-world graph (HNSW: Malkov and Yashunin, "Efficient and robust approximate
/// nearest neighbor search using Hierarchical Navigable Small World graphs", 2018) over the rows
/// of one dense channel (metric l2 or hamming), for searches without a GNSS gate. Only the
/// links are stored; the rows are the channel's own. Layout (the one FAISS and hnswlib use):
/// frame i is on layers 0 .. levels[i]-1; its link slots are
/// neighbors[offsets[i], offsets[i+1]): 2*m slots for layer 0, then m slots for each layer
/// above, so offsets[i+1] - offsets[i] = 2*m + (levels[i]-1)*m. A slot holds a frame index, or
/// -1 when unused (a layer's list ends at its first -1). The reader checks all of this
/// (ValidateAnnIndex in reader/map_reader.h). Absent in maps before schema 1.2, and dropped by
/// operations that change the frame set or the channel's rows (a merge; a trim that removes
/// frames or converts the storage): mapindex adds it again.
struct AnnIndexData {
  std::string channel;             ///< Channel name, as in `channels`.
  std::string method = "hnsw";     ///< The only method: "hnsw".
  int32_t m = 0;                   ///< Links per frame on layers >= 1 (2*m on layer 0), 2..256.
  int32_t ef_construction = 0;     ///< Beam width the graph was built with, >= 1 (provenance).
  int32_t max_level = 0;           ///< Top layer, 0-based: max(levels) - 1.
  int32_t entry_point = 0;         ///< Frame where every search starts; on the top layer.
  std::vector<int32_t> levels;     ///< Per frame, the number of layers it is on, 1..64.
  std::vector<int64_t> offsets;    ///< frames + 1 entries, offsets[0] = 0 (see above).
  std::vector<int32_t> neighbors;  ///< offsets[frames] slots: frame index or -1.
  /// The digest of the rows the graph was built over (ChannelRowsSha256 of its channel when it
  /// was built; schema >= 1.6): it must equal the channel's. "" = unbound (a graph written
  /// before 1.6, accepted as it is; mapindex rebuilds it bound).
  std::string rows_sha256;

  int64_t num_frames() const { return static_cast<int64_t>(levels.size()); }
};

/// A whole route map.
struct RouteMap {
  int32_t schema_major = kSchemaVersionMajor;
  int32_t schema_minor = kSchemaVersionMinor;
  int32_t image_width = 320;  ///< Working image size the descriptors were computed at, px.
  int32_t image_height = 240;
  int32_t utm_zone = 0;   ///< 1..60, the one zone used for every frame; 0 = no fixes.
  bool utm_north = true;  ///< Hemisphere of the UTM projection.
  std::vector<MapFrame> frames;
  std::vector<Segment> segments;
  std::vector<Channel> channels;
  VocabularyData vocabulary;  ///< Empty if no BoW channel.
  /// Network files of CNN channels, sorted by sha256, no duplicates; empty = none (maps
  /// without the optional /networks group, and maps using only shipped networks).
  std::vector<EmbeddedNetwork> networks;
  MatcherParams matcher;
  GridIndex grid;                      ///< Over (easting_m, northing_m) of frames with a fix.
  std::vector<Provenance> provenance;  ///< One entry per build; merges append the inputs'.
  CalibrationData calibration;         ///< Optional (schema >= 1.1).
  /// Optional (schema >= 1.2): at most one index per dense channel.
  std::vector<AnnIndexData> ann;

  const Channel* FindChannel(const std::string& name) const;  ///< nullptr if absent.
  Channel* FindChannel(const std::string& name);
  const AnnIndexData* FindAnn(const std::string& channel) const;  ///< nullptr if absent.
};

}  // namespace mpr::map
