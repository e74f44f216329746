// A read-only view of a route map in the form the online matcher needs (algorithm.md section 3):
// per-channel descriptor rows (float rows or 8/4-bit quantised codes for L2, packed byte rows for
// Hamming, an inverted index for bag of words), frame positions in the map's UTM zone, segments
// and the GNSS grid index. Quantised rows stay quantised in memory: float queries are compared
// with the codes directly (asymmetric distance, distance.h).
//
// Ownership and thread-safety: a MapView owns all its data (it takes the RouteMap by move or
// reads it from a file) and is immutable once created; it is handed out as
// std::shared_ptr<const MapView>, so any number of Matchers, on any number of threads, can share
// one view concurrently. Every const method is thread-safe; only Revisits takes a lock (to look
// up or add its per-radius table, never while building one), the rest of the view is never
// written after creation.
// Nothing refers back to the file after loading.
// Errors: Open and FromRouteMap never throw. A map whose sizes ask for more memory than the
// process can hold (a corrupt or crafted extent) is an error value naming the map, as is any
// unexpected exception while the view is built.
#pragma once

#include <cmath>
#include <cstdint>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>

#include "mpr/map/core/route_map.h"
#include "mpr/map/core/status.h"
#include "mpr/map/core/traversal.h"
#include "mpr/map/sign/map_signature.h"
#include "mpr/match/ann/hnsw_index.h"
#include "mpr/match/descriptors/bow_index.h"
#include "mpr/match/descriptors/descriptor.h"

namespace mpr::match {

struct Calibration;  // calibration.h

/// What a MapView loads.
struct MapViewOptions {
  /// Channels to load ("gist/color", "ldb/ir", ...; "ir" is accepted for "infrared"). Empty =
  /// every channel of the map. Only these channels' arrays are read from a file; the others are
  /// dropped from the view. A name the map does not have is an error naming it.
  std::vector<std::string> channels;
  /// Verify the map file's HDF5 checksums while reading (Open only). false is faster.
  bool verify_checksums = true;
  /// Non-empty: Open refuses a map not signed by one of these keys, before HDF5 opens it
  /// (map::ReadOptions::trusted_keys). Empty: no signature check.
  map::TrustedKeys trusted_keys;

  /// OK, or an InvalidArgument naming the malformed channel name.
  Status Validate() const;
};

/// One database frame as the matching view holds it: what a match reports about the frame it
/// names, no more (the view does not keep timestamps, heights, accuracies or source names, so
/// that a million-frame view holds about 57 bytes per frame, not the ~240 of map::MapFrame; a
/// consumer that needs them reads the file with map::ReadRouteMap).
struct ViewFrame {
  std::string_view id;  ///< The frame's unique id; points into the view (valid while it lives).
  double lat_deg = map::kNaN;  ///< WGS84 latitude, degrees; NaN = no fix.
  double lon_deg = map::kNaN;  ///< WGS84 longitude, degrees; NaN = no fix.
  int32_t segment = 0;         ///< Index into MapView::segments().

  bool gnss_valid() const { return std::isfinite(lat_deg) && std::isfinite(lon_deg); }
};

/// The best database frame of one channel for one query.
struct BestMatch {
  int64_t frame = -1;  ///< Frame index, or -1 when the channel has no match (see FindBest).
  /// The channel's distance to `frame`: L2 distance (not squared), Hamming bit count, or for
  /// BoW the similarity in (0, 1] (higher is closer). NaN when frame == -1.
  double distance = map::kNaN;
};

/// One descriptor channel of a MapView: its facts and rows. Owned by the MapView; immutable.
class ChannelView {
 public:
  const std::string& name() const { return data_->name; }  ///< Canonical, e.g. "gist/color".
  const std::string& kind() const { return data_->kind; }
  Modality modality() const { return modality_; }
  Metric metric() const { return metric_; }
  bool higher_is_closer() const { return metric_ == Metric::kBowL1; }
  /// Elements per row: floats (L2, also when quantised), bytes (Hamming) or vocabulary words
  /// (BoW).
  int64_t dimension() const { return data_->dimension; }
  /// Storage of an L2 channel's rows: kNone (float32) or 8/4-bit codes
  /// (map/core/channel_storage.h).
  map::Quantization quantization() const { return data_->quantization; }
  /// Rows (= frames of the map).
  int64_t num_rows() const { return num_rows_; }
  /// Extractor parameters stored with the channel (rebuild the identical extractor).
  const nlohmann::json& params() const { return data_->params; }
  /// The stored channel (metadata and arrays).
  const map::Channel& channel() const { return *data_; }

  /// Checks `query` has the member this channel uses with the right size (f32 of `dimension`
  /// floats, u8 of `dimension` bytes, or a BoW vector with sorted words, weights finite > 0).
  /// The message names the channel and the sizes.
  Status CheckDescriptor(const Descriptor& query) const;

  /// Exact best match of `query` among `candidates` (sorted unique frame indices in
  /// [0, num_frames); nullptr = every frame): the smallest L2 distance (float kernel, squared
  /// distances compared), the smallest Hamming distance (popcount), or the largest BoW
  /// similarity (through the inverted index, restricted to the candidates). Ties go to the lowest
  /// frame index. No match (frame -1) when there are no candidates, when every L2 distance is
  /// NaN, or for BoW when the best similarity is 0 (the query shares no word with any
  /// candidate: a zero similarity is no evidence, so the channel abstains rather than vote for
  /// an arbitrary frame). Cost: O(|candidates| * dimension) for dense channels.
  /// Fails only on a descriptor CheckDescriptor refuses.
  /// For a quantised L2 channel the distance is the asymmetric one: from the float query to the
  /// reconstructed row offset + scale * code, computed on the codes (query - offset once per
  /// call); the float kernel for float32 rows.
  Result<BestMatch> FindBest(const Descriptor& query, const std::vector<int64_t>* candidates) const;

  /// The channel's distance of `query` to each of `rows` (any frame indices in [0, num_rows()),
  /// any order, repeats allowed), in the units of BestMatch::distance: L2 (not squared; for a
  /// quantised channel the same asymmetric distance FindBest minimises), Hamming bits, or the BoW
  /// similarity (BowSimilarity, bit-identical to the inverted index's). Per-query work (query -
  /// offset) is done once per call. Fails on a descriptor CheckDescriptor refuses or a row out of
  /// range (the message names it). For re-ranking candidates of an approximate index.
  Result<std::vector<double>> Distances(const Descriptor& query,
                                        const std::vector<int64_t>& rows) const;

  /// Row `j` (0 <= j < num_rows()) as a descriptor of this channel: the floats of an L2 row
  /// (decoded for a quantised channel: offset + scale * code), the bytes of a Hamming row, the
  /// entries of a BoW row. Returns an empty descriptor for j out of range.
  Descriptor Row(int64_t j) const;
  /// The channel's ungated-search graph (hnsw_index.h), nullptr if the map has none for it
  /// (BoW channels never have one: their inverted index is already sublinear).
  const HnswIndex* ann() const { return ann_.get(); }
  /// Approximate best match over every frame, through ann() (an InvalidArgument if there is
  /// none): the graph's `ef` (1..4096) closest frames, re-ranked exactly by FindBest over them,
  /// so the distance and the tie rule are FindBest's for the frame returned, and the frame is
  /// the exhaustive search's whenever that frame is among the candidates. `candidates` receives
  /// the candidate frames (sorted), for the rival search of the calibrated decision. `scratch`
  /// must be sized for num_frames (one per thread). Cost: O(ef * log(frames) * dimension).
  Result<BestMatch> FindBestApprox(const Descriptor& query, int ef, HnswScratch* scratch,
                                   std::vector<int64_t>* candidates) const;

 private:
  friend class MapView;
  ChannelView() = default;

  const map::Channel* data_ = nullptr;  // Points into the owning MapView's RouteMap.
  Modality modality_ = Modality::kColor;
  Metric metric_ = Metric::kL2;
  std::optional<BowInvertedIndex> bow_;   // kBowL1 only.
  std::shared_ptr<const HnswIndex> ann_;  // Dense channels with a stored graph only.
  int64_t num_rows_ = 0;

  // Squared L2 distance of a prepared query (query - offset for quantised rows, else the
  // query) to row j.
  float SquaredL2ToRow(const float* prepared, int64_t j) const;
  // query - offset for a quantised channel; empty for float rows (they take the query as is).
  std::vector<float> PrepareL2(const Descriptor& query) const;
};

/// The read-only matching view of a route map. See the file comment for ownership and threads.
class MapView {
 public:
  /// Reads `path` loading only options.channels (ReadOptions::channels), checks that the data
  /// the matcher indexes into is consistent, builds the BoW inverted indices and takes the
  /// stored ungated-search graphs of the loaded channels (no graph is built here). Errors name
  /// the file and the object at fault.
  static Result<std::shared_ptr<const MapView>> Open(const std::string& path,
                                                     const MapViewOptions& options = {});
  /// Takes ownership of an in-memory map (channels not in options.channels are dropped). A grid
  /// index is built (cell = the stored gnss_radius_m) if the map has positioned frames but no
  /// grid. The same consistency checks as Open; `source` names the map in messages.
  static Result<std::shared_ptr<const MapView>> FromRouteMap(map::RouteMap map,
                                                             const MapViewOptions& options = {},
                                                             const std::string& source = "");

  MapView(const MapView&) = delete;
  MapView& operator=(const MapView&) = delete;

  /// Where the view came from (the file path, or the `source` given to FromRouteMap).
  const std::string& source() const { return source_; }
  int64_t num_frames() const { return static_cast<int64_t>(segment_.size()); }
  /// Frame j (precondition: 0 <= j < num_frames()), from the view's compact frame table.
  ViewFrame frame(int64_t j) const {
    const size_t k = static_cast<size_t>(j);
    const uint64_t begin = k == 0 ? 0 : id_end_[k - 1];
    return ViewFrame{std::string_view(ids_).substr(begin, id_end_[k] - begin), lat_deg_[k],
                     lon_deg_[k], segment_[k]};
  }
  /// Bytes the compact frame table holds (ids, their offsets, lat/lon, segments, positions).
  int64_t frame_table_bytes() const;
  const std::vector<map::Segment>& segments() const { return map_.segments; }
  /// segments()[s].first_frame for every s (increasing, starting at 0).
  const std::vector<int64_t>& segment_starts() const { return segment_starts_; }
  /// Segment of frame j (precondition: 0 <= j < num_frames()).
  int32_t SegmentOf(int64_t j) const { return segment_[static_cast<size_t>(j)]; }
  /// Segment of every frame, one entry per frame (frames are stored segment by segment).
  const std::vector<int32_t>& frame_segments() const { return segment_; }
  /// The matcher parameters stored in the map (defaults of MatcherOptions).
  const map::MatcherParams& stored_params() const { return map_.matcher; }
  int image_width() const { return map_.image_width; }
  int image_height() const { return map_.image_height; }
  const map::VocabularyData& vocabulary() const { return map_.vocabulary; }
  /// The whole loaded map (only the selected channels are in it), except its frames and its
  /// `ann` graphs: the frames are in the view's compact table (frame(), easting_m(), ...) and the
  /// graphs in its channels' indices (ChannelView::ann()), so route_map().frames and
  /// route_map().ann are empty.
  const map::RouteMap& route_map() const { return map_; }

  const std::vector<ChannelView>& channels() const { return channels_; }
  /// The channel named `name` (aliases as in MapViewOptions), nullptr if not in the view.
  const ChannelView* FindChannel(const std::string& name) const;
  /// Canonical names of the channels in the view, in map order.
  std::vector<std::string> ChannelNames() const;

  /// UTM zone (1..60) of the map's positions, 0 when no frame has a fix.
  int utm_zone() const { return map_.utm_zone; }
  bool utm_north() const { return map_.utm_north; }
  /// Number of frames with a GNSS position (they are the only frames a gated query can match).
  int64_t num_positioned_frames() const { return num_positioned_; }
  /// Number of segments holding at least one frame with a GNSS position. With two or more, the
  /// map may show one place in several segments (two surveys of a route, a loop, merged maps
  /// that overlap), which only the positions can tell (calibration.h, SamePlaceFrames).
  int64_t num_positioned_segments() const { return num_positioned_segments_; }
  /// Half the longest step between consecutive positioned frames of one segment, metres (0
  /// without such a pair): how far a frame's place may reach (SamePlaceFrames).
  double max_half_step_m() const { return max_half_step_m_; }
  /// The places the map's segments show twice within themselves (loops, out-and-back walks) at
  /// same-place radius `radius_m` (map::FindSegmentRevisits over the positions; an empty
  /// table for a radius that is not finite and > 0). Made on first use per radius and kept
  /// (thread-safe; the stored sample's radius's at creation when the sample predates the
  /// revisit rule, to tell whether it is current). Cost: about 1.2 s per million frames of a
  /// route that never comes back (docs/benchmarks.md, bench_revisits).
  std::shared_ptr<const map::SegmentRevisits> Revisits(double radius_m) const;
  /// Per-frame UTM easting/northing in the map's zone, metres (NaN = no fix).
  const std::vector<double>& easting_m() const { return easting_m_; }
  const std::vector<double>& northing_m() const { return northing_m_; }

  /// The GNSS gate: frames (increasing) whose UTM position (map zone, forced) lies within
  /// `radius_m` (> 0) metres of `fix`, found through the grid index; the same set a linear scan
  /// over the positions gives. Distances are planar UTM distances (within 0.1% of the geodesic
  /// ones for a radius of metres to kilometres). A valid fix that cannot be projected into the
  /// map's zone (thousands of kilometres away) has an empty gate. Errors: the fix is not
  /// valid() or outside latitude [-90, 90] / longitude [-180, 180] degrees, the map has no
  /// positions, or the radius is not finite and > 0.
  Result<std::vector<int64_t>> FramesNear(const map::GnssFix& fix, double radius_m) const;
  /// The frames (increasing) within `radius_m` metres of the planar point (easting_m,
  /// northing_m) of the map's zone, through the grid index; empty when the map has no
  /// positions, the point is not finite or the radius is not > 0.
  std::vector<int64_t> FramesWithin(double easting_m, double northing_m, double radius_m) const;

  /// The null sample the map carries for the calibrated decision (calibration.h), nullptr if
  /// the map has none (then the matcher draws it from the map's descriptors when created).
  std::shared_ptr<const Calibration> calibration() const { return calibration_; }

 private:
  MapView() = default;
  // Open and FromRouteMap without their exception boundary.
  static Result<std::shared_ptr<const MapView>> OpenUnguarded(const std::string& path,
                                                              const MapViewOptions& options);
  static Result<std::shared_ptr<const MapView>> FromRouteMapUnguarded(map::RouteMap map,
                                                                      const MapViewOptions& options,
                                                                      const std::string& source);
  static Result<std::shared_ptr<const MapView>> Finish(std::unique_ptr<MapView> view,
                                                       const MapViewOptions& options);

  // Appends the frames of one block (Open reads them block by block, FromRouteMap passes all)
  // to the compact table, sized for `total` frames. `first` must equal num_frames().
  Status AddFrames(int64_t first, int64_t total, const std::vector<map::MapFrame>& block);

  std::string source_;
  map::RouteMap map_;  // frames and ann moved out (see route_map()).
  // The compact frame table: ids concatenated, id_end_[j] = end of frame j's id in ids_.
  std::string ids_;
  std::vector<uint64_t> id_end_;
  std::vector<double> lat_deg_;
  std::vector<double> lon_deg_;
  std::vector<int32_t> segment_;
  std::vector<ChannelView> channels_;
  std::vector<int64_t> segment_starts_;
  std::vector<double> easting_m_;
  std::vector<double> northing_m_;
  std::shared_ptr<const Calibration> calibration_;
  int64_t num_positioned_ = 0;
  int64_t num_positioned_segments_ = 0;  // Finish, from the frame table.
  double max_half_step_m_ = 0.0;         // Finish, from the frame table.
  // Revisits per radius (Finish fills the default's and the stored sample's).
  mutable std::mutex revisits_mutex_;
  mutable std::vector<std::pair<double, std::shared_ptr<const map::SegmentRevisits>>> revisits_;
};

/// Canonical form of a user-written channel name ("ldb/ir" -> "ldb/infrared"); error names it.
Result<std::string> CanonicalChannelName(const std::string& name);

}  // namespace mpr::match
