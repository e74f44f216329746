// A calibrated "not in map" decision: each channel's best match is weighed by how distinctive it
// is, measured against the map's own null distribution, so that a fused score means the same on
// every route, in every condition and for every channel set (docs/decision.md).
//
// Distinctiveness ratio of one channel for one query (lower = more distinctive):
//   r = d(best) / d(rival)   (distances: L2, Hamming bits)
//   r = s(rival) / s(best)   (similarities: BoW)
// where the rival is the closest candidate outside the best match's neighbourhood (another
// segment, or more than rival_radius_frames from it). r is in [0, 1]; r = 1 when there is no
// rival or d(rival) = 0. A place that is in the map gives a best match
// much closer than any other place (small r); a place that is not in the map gives a best match
// that is merely the least bad of many similar ones (r near 1), whatever the condition.
//
// The null distribution comes from the map itself: pseudo-queries are map frames whose own
// neighbourhood (the frame +- exclusion_radius_frames, within its segment, and the frames of
// other segments that show those places by their GNSS positions: SamePlaceFrames) is removed
// from its candidates, i.e. places that are "not in the map" but were seen by the same camera
// on the same route. A best match's neighbourhood, where no rival is sought, reaches into the
// other segments alike: a map of two surveys of one route must not find a place's twin as its
// rival. Their ratios give, per channel, F_c(r) = P_null(ratio > r); a query's
// confidence in channel c is q_c = F_c(r_c): the fraction of off-map places that would look
// less distinctive. For off-map queries q_c is uniform on [0, 1]; for in-map ones it is near 1.
// Confidences are quantised to multiples of 1/1024 so that the cone's sums of soft votes are
// exact in double arithmetic (scores are reproducible bit for bit).
//
// The pseudo-queries are grouped in walks (walk_length consecutive frames of one segment), so
// the matcher can run its own cone over them, every window sliding along every walk, and obtain
// the null distribution of the sequence evidence for its exact options (weights, n_q,
// velocities): NullScores. The evidence of a window is the consensus score of its cone winner
// (ConeScorer::ConsensusScore: the fused score with no channel counted above the support that
// completes a strict majority of the channels, the second most supportive of two or three), so
// that a look-alike that a minority of descriptors keeps matching while the others disagree
// does not count as a place. The calibrated decision reports a place iff the conformal
// rank of the query's consensus score among the null scores (its `confidence`, ScoreConfidence)
// exceeds a threshold
// (kDefaultConfidenceThreshold, matcher.h; chosen on one dataset and reported on the others in
// docs/decision.md). Exclusion around each pseudo-query (not around its whole walk) needs
// exclusion_radius_frames >= n_q + rival_radius_frames for the votes of a window to stay away
// from the places of all its frames; the defaults (20 >= 10 + 5) keep it.
//
// A GNSS gate changes the question. A gated query's candidates are the few frames near its fix,
// so "is the best match far better than every other place in the map" is the wrong test (under
// appearance change the right frame is rarely the nearest in the whole map), and a gate too
// small to hold a rival leaves nothing to compare with. For a gate of at most max_gate_frames
// frames the best match is instead compared with its *band* (BandContrast: how far it stands
// out from the band's distances, not from the closest band frame): the 2 x gate_band_frames
// frames of its segment nearest to it outside its neighbourhood (more than rival_radius_frames
// away), i.e. the places just around the matched one ("is the walker at this place rather than
// near it"); the band has that many frames wherever the segment holds them, so that the null's
// bands (which also leave out the pseudo-query's own place) compare like with like. The
// null of that band contrast comes from pseudo-queries whose pseudo-gate is k consecutive frames
// just outside their exclusion (places near the route that are not the pseudo-query's own):
// the best pseudo-gate frame and its band give the null value, per channel and per gate size k
// in {1, 2, 4, .., max_gate_frames} (a gate of g frames uses the smallest k >= g: the best of
// more frames looks better by chance, so the null is never more lenient than the gate; a
// pseudo-query whose segment holds no full pseudo-gate or whose best frame's band is cut short
// by its exclusion abstains, and a size no segment can hold is not built, so such gates keep
// the whole-map null, as do gates with a frame whose band would be short: GateNullFor). The
// windows of such pseudo-queries, their winner kept in the last pseudo-gate as the matcher
// keeps a gated winner in its gate, give the consensus-score null of gated queries. Every
// other gated query (larger gates, or no gate null) keeps the whole-map null with its rival
// sought in the whole map, as an ungated query's (Matcher: a rival among a gate's few frames
// outside the neighbourhood would make that null lenient). These gate nulls need only the
// map's descriptors near each pseudo-query (no search of the whole map), so they are derived
// when a matcher or tuner starts, not stored (AddGateNulls).
//
// Pure functions over a MapView; thread-safe; no state.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "mpr/map/core/status.h"
#include "mpr/match/descriptors/descriptor.h"
#include "mpr/match/matcher/cone.h"
#include "mpr/match/matcher/map_view.h"

namespace mpr::match {

/// How the null distribution is sampled.
struct CalibrationOptions {
  /// Consecutive frames per pseudo walk, 1 .. map::kMaxCalibrationFrames (4 x the paper's n_q: each
  /// walk gives walk_length - n_q + 1 full windows).
  int walk_length = 40;
  /// Frames on each side of a pseudo-query removed from its candidates, 0 .. kMaxCalibrationFrames
  /// (2 x the paper's n_q): the frames that still show the pseudo-query's place are not
  /// "elsewhere".
  int64_t exclusion_radius_frames = 20;
  /// Neighbourhood of a best match inside which no rival is sought, frames, 0 ..
  /// kMaxCalibrationFrames (the paper's ground-truth tolerance, 5).
  int64_t rival_radius_frames = 5;
  /// At most this many pseudo-queries (whole, non-overlapping walks, evenly spread over the
  /// map), 1 .. 10 x kMaxCalibrationFrames. The cost is about
  /// 2 x max_pseudo_queries full searches per channel.
  int max_pseudo_queries = 1200;
  /// Width of a gated best match's band, frames on each side beyond rival_radius_frames,
  /// 1 .. kMaxCalibrationFrames (2 x rival_radius_frames: as many places to each side as the
  /// neighbourhood spans). Not stored in the map (the gate nulls are derived on load).
  int64_t gate_band_frames = 10;
  /// Gates of at most this many frames use the band contrast and the gate nulls, 1 .. 4096; larger
  /// gates hold rivals of their own. Not stored in the map.
  int64_t max_gate_frames = 64;
  /// Two frames of different segments show the same place when their GNSS positions lie
  /// within this many metres of each other, widened by half the larger step of the first
  /// frame's own segment there, and so do two frames of one segment that do so after the walk
  /// left the place between them (a loop: map/core/revisits.h) (SamePlaceFrames), >= 0;
  /// 0 = never (frames alone). Then the
  /// pseudo-query's exclusion and the best match's neighbourhood (no rival there) reach into
  /// every segment that shows their places: a map of two surveys of one route, a loop or
  /// overlapping merged maps would otherwise find each place's twin as its rival (ratio near
  /// 1: a map of a day and a dusk survey of one route certified nothing) and as its
  /// pseudo-query's best match (a null of places that are in the map). 20 m is twice the worst
  /// median cross-pass distance of the bundled real receivers (2.5-9.7 m,
  /// datasets/gnss_tracks/summary.json).
  double same_place_radius_m = map::kSamePlaceRadiusM;

  Status Validate() const;
};

/// The longest cone window n_q a sample drawn with `options` keeps honest: the votes of a
/// window of n_q consecutive pseudo-queries must stay more than rival_radius_frames away from
/// the places of all of them (n_q <= exclusion_radius_frames - rival_radius_frames), and a
/// full window must fit in a walk (n_q <= walk_length). A longer window would be weighed
/// against null windows that vote near their own places (a lenient null) or against no full
/// window at all. 0 if none.
int64_t MaxWindow(const CalibrationOptions& options);
/// `options` itself if MaxWindow(options) >= n_q, else with exclusion_radius_frames raised to
/// at least n_q + rival_radius_frames and walk_length to at least 4 x n_q (as the defaults'
/// 40 for the paper's 10: 3 n_q + 1 full windows per walk).
CalibrationOptions ForWindow(CalibrationOptions options, int n_q);

/// One channel's null sample, parallel to Calibration::frame.
struct ChannelCalibration {
  std::string channel;        ///< Canonical name.
  std::vector<int64_t> best;  ///< Best match of each pseudo-query (kNoMatch = none).
  std::vector<float> ratio;   ///< Its distinctiveness ratio, in [0, 1] (1 for none).
  /// The ratios of the pseudo-queries with a best match (SortedRatios), ascending (for
  /// ChannelConfidence). A pseudo-query left without candidates by its exclusion is no
  /// sample: its ratio of 1 would count as "less distinctive than any match" and inflate
  /// every real vote weight.
  std::vector<float> sorted;
};

/// `channel.ratio` of the entries whose best match is not kNoMatch, sorted ascending.
std::vector<float> SortedRatios(const ChannelCalibration& channel);

/// The null sample of gated queries for one pseudo-gate size (see top), parallel to
/// Calibration::frame.
struct GateNull {
  int64_t gate_frames = 0;  ///< k: frames per pseudo-gate.
  /// Each pseudo-query's pseudo-gate, sorted frame indices: gate_frames consecutive frames,
  /// or empty when its segment holds no such run outside its exclusion, or when a channel's
  /// best pseudo-gate frame has fewer than 2 x gate_band_frames band frames left by the
  /// exclusion (the pseudo-query abstains: it is in no null ratio and no null window; a band
  /// of fewer frames would make the null more lenient than a query's full band).
  std::vector<std::vector<int64_t>> gate;
  /// Per channel: `best` = best match in the pseudo-gate, `ratio` = its band contrast (1 for
  /// an abstaining pseudo-query), `sorted` = the values of the pseudo-queries with a
  /// pseudo-gate.
  std::vector<ChannelCalibration> channels;

  const ChannelCalibration* Find(const std::string& channel) const;  ///< nullptr if absent.
};

/// The map's null sample.
struct Calibration {
  CalibrationOptions options;
  std::vector<int64_t> frame;       ///< The pseudo-queries' map frames, walk after walk.
  std::vector<uint8_t> walk_start;  ///< 1 where a new walk begins (the cone is reset).
  std::vector<ChannelCalibration> channels;
  /// Gate nulls by increasing gate_frames (1, 2, 4, .., options.max_gate_frames, as far as
  /// some segment holds such a pseudo-gate); empty until AddGateNulls. Derived from the map,
  /// never stored.
  std::vector<GateNull> gate_nulls;
  /// Whether the map shows some place twice (two positioned segments, or a segment that comes
  /// back to a place, by options.same_place_radius_m): then a query's vote in one survey may
  /// support a winner in another (ConeScorer::CurrentSupport), and the tuner needs its votes'
  /// same-place rows (SamePlaceTable). Set by ResolveCalibration; derived, never stored.
  bool places_shown_twice = false;

  const ChannelCalibration* Find(const std::string& channel) const;  ///< nullptr if absent.
  /// Index into gate_nulls for a gate of `gate_size` frames (the smallest k >= gate_size), or
  /// -1: no gate (gate_size <= 0), a gate larger than options.max_gate_frames or than every
  /// gate null (the map's segments are too short for one), or no gate nulls.
  int GateNullIndex(int64_t gate_size) const;
  /// The gate null a gated query with candidates `gate` (sorted frame indices) is weighed
  /// against: GateNullIndex(gate.size()) if every gate frame's band would be full (BandIsFull:
  /// the null's bands are full, so a query's must be too), else -1 (the whole-map rule).
  /// `segment_starts` / `num_frames` describe the map (MapView::segment_starts()).
  int GateNullFor(const std::vector<int64_t>& gate, const std::vector<int64_t>& segment_starts,
                  int64_t num_frames) const;
};

/// Whether frame `best` of the segment [first, end) has a full band (BandFrames): at least
/// 2 x band frames of the segment lie more than rival_radius from it.
bool BandIsFull(int64_t first, int64_t end, int64_t best, int64_t rival_radius, int64_t band);

/// The band of a gated best match (see top): the 2 x `band` frames of `best`'s segment nearest
/// to it with |j - best| > rival_radius (the earlier first at equal offsets), leaving out the
/// frames within `exclude_radius` of `exclude_center` (exclude_center < 0: none); fewer when
/// the segment holds fewer. Ascending.
std::vector<int64_t> BandFrames(const MapView& view, int64_t best, int64_t rival_radius,
                                int64_t band, int64_t exclude_center = -1,
                                int64_t exclude_radius = 0);

/// Fills calibration->gate_nulls (replacing any) from the map's descriptors for `channels`
/// (canonical names; the stored sample may hold more, e.g. for a view opened with fewer
/// channels). Fails if the view lacks one of them.
Status AddGateNulls(const MapView& view, const std::vector<std::string>& channels,
                    Calibration* calibration);

/// Which null sample ResolveCalibration takes for `channels` and cone window `n_q`: the
/// view's stored one if it covers every channel and its MaxWindow >= n_q, else one drawn
/// with `options` if their MaxWindow >= n_q, else one drawn with ForWindow(options, n_q).
struct SampleChoice {
  bool stored = false;         ///< The view's stored sample (else drawn with `options`).
  CalibrationOptions options;  ///< How the chosen sample was (or is to be) drawn.
  /// ResolveCalibration makes this very choice for every window in [n_q_min, n_q_max] (the
  /// tuner scores only those windows against one problem's sample).
  int64_t n_q_min = 1;
  int64_t n_q_max = 1;
  /// "stored|drawn walk_length=.. exclusion_radius_frames=.. rival_radius_frames=..
  /// max_pseudo_queries=..": equal ids, equal samples (for the same map and channels).
  std::string Id() const;
};
SampleChoice ChooseSample(const MapView& view, const std::vector<std::string>& channels,
                          const CalibrationOptions& options, int n_q);

/// The matcher's and the tuner's one choice of null sample (ChooseSample), with its gate
/// nulls added; the choice itself in *chosen if given.
Result<std::shared_ptr<const Calibration>> ResolveCalibration(
    const MapView& view, const std::vector<std::string>& channels,
    const CalibrationOptions& options, int n_q, SampleChoice* chosen = nullptr);

/// The frames of segments other than `segment` that show a place of its frames [lo, hi]
/// (clamped to the segment), sorted and unique: the frames g within radius_m + max(h(f), h(g))
/// metres of such a frame f, h = half the longer of a frame's steps to its positioned segment
/// neighbours (capped at 10 x radius_m; 0 without any), so that of two surveys whose frames
/// lie far apart each finds the other's frame nearest each of its own (the relation is
/// symmetric). Also the frames of `segment` itself that show one of those places again after
/// the walk left it (a loop, an out-and-back walk: MapView::Revisits, map/core/revisits.h);
/// those may include frames of [lo, hi] itself on a short loop (callers drop [lo, hi]). Frames
/// without a position show no known place. Empty when radius_m <= 0 or the map has fewer than two
/// positioned frames.
std::vector<int64_t> SamePlaceFrames(const MapView& view, int32_t segment, int64_t lo, int64_t hi,
                                     double radius_m);

/// Whether the sorted frames `twins` hold one of [lo, hi].
bool AnyIn(const std::vector<int64_t>& twins, int64_t lo, int64_t hi);

/// SamePlaceFrames(view, segment of b, b, b, radius_m) of some map frames b (a tuning
/// problem's recorded votes), kept for deciding many queries without the view (the tuner's
/// current-support test, ConeScorer::CurrentSupport). The relation is symmetric (a frame shows
/// b's place iff b shows its place), so "vote b shows a place of [lo, hi]" is AnyIn(twins of
/// b, lo, hi), which is the matcher's test. Immutable after Build, so safe to share between
/// threads.
class SamePlaceTable {
 public:
  SamePlaceTable() = default;
  /// Rows for `frames` (any order; duplicates and frames outside the map are left out).
  static SamePlaceTable Build(const MapView& view, double radius_m, std::vector<int64_t> frames);

  bool Covers(int64_t frame) const;
  /// Whether frame's row holds one of [lo, hi]; false for a frame not covered.
  bool ShowsPlaceIn(int64_t frame, int64_t lo, int64_t hi) const;
  size_t size() const { return frames_.size(); }  ///< Frames covered.

 private:
  std::vector<int64_t> frames_;   // Covered frames, ascending.
  std::vector<int64_t> offsets_;  // Row k: twins_[offsets_[k] .. offsets_[k + 1]), ascending.
  std::vector<int64_t> twins_;
};

/// Distinctiveness ratio (see top) of `best` for `query` in `channel`: the rival is sought
/// among `candidates` (sorted frame indices; nullptr = all frames) outside the best match's
/// neighbourhood (its segment's frames within rival_radius_frames, and their
/// SamePlaceFrames with `same_place_radius_m` in other segments); if none is left there and
/// `widen` is true, among all frames outside it (a small GNSS gate must not leave the ratio
/// undefined). 1 when best.frame < 0 or no rival exists. Fails only on a descriptor the
/// channel refuses.
Result<double> DistinctivenessRatio(const MapView& view, const ChannelView& channel,
                                    const Descriptor& query, const BestMatch& best,
                                    const std::vector<int64_t>* candidates,
                                    int64_t rival_radius_frames, bool widen,
                                    double same_place_radius_m = 0.0);

/// Band contrast of `best` for `query` in `channel` (step 8 of docs/decision.md, a small
/// gate): how far the best match stands out from its band (BandFrames), in standard
/// deviations of the query's distances to the band frames, z = (mean - d(best)) / sd (for
/// similarities (s(best) - mean) / sd), mapped to 1 / (1 + max(z, 0)) in (0, 1] so that, like
/// a ratio, small is distinctive and 1 is no better than the band's average (differences
/// within 1e-9 of the values count as none). 1 when best.frame < 0, the band is empty or a
/// band distance is not finite; 0 when the best match is closer than a band without spread
/// (every band frame equally far). Unlike the ratio to
/// the single best band frame, one band frame that happens to look alike (a neighbouring
/// place of the same scenery, common under seasonal change) does not cancel the evidence.
/// Fails only on a descriptor the channel refuses.
Result<double> BandContrast(const ChannelView& channel, const Descriptor& query,
                            const BestMatch& best, const std::vector<int64_t>& band);

/// Confidence q = P_null(ratio > r) of one channel, quantised down to a multiple of 1/1024.
/// An empty null sample gives 0 (no evidence that anything is distinctive).
double ChannelConfidence(const ChannelCalibration& null, double ratio);

/// Samples the null distribution of every channel in `channels` (canonical names in `view`).
Result<Calibration> ComputeCalibration(const MapView& view,
                                       const std::vector<std::string>& channels,
                                       const CalibrationOptions& options = {});

/// Runs the cone with `cone` options (weights parallel to `channels`) over the pseudo walks
/// and returns the consensus score (ConeScorer::ConsensusScore) of the cone winner of every
/// window, sorted ascending, per window
/// length: result[w-1] for w = 1..n_q (a query's window length is min(n_q, i+1)). Channels of
/// `channels` missing from `calibration` fail.
/// With `gate` (one of calibration.gate_nulls): the null of gated queries, each pseudo-query
/// voting for its pseudo-gate's best frame with its band-ratio weight and the winner kept in
/// the last pseudo-query's pseudo-gate (windows holding a pseudo-query without a pseudo-gate
/// are left out). Without: windows holding a pseudo-query with no best match in any channel
/// (its exclusion left it no candidate) are left out. A channel of cone weight 0 that the
/// sample lacks abstains.
Result<std::vector<std::vector<double>>> NullScores(const Calibration& calibration,
                                                    const std::vector<std::string>& channels,
                                                    const ConeOptions& cone,
                                                    const GateNull* gate = nullptr);

/// Every null of the consensus score the calibrated decision compares with, for one set of
/// cone options: ungated[w-1] and gated[g][w-1] (g parallel to Calibration::gate_nulls).
struct NullTables {
  std::vector<std::vector<double>> ungated;
  std::vector<std::vector<std::vector<double>>> gated;
  /// The sorted null of window length w for a query whose gate index is `gate_index`
  /// (Calibration::GateNullIndex; -1 = the whole-map null); an empty one (confidence 0) for a
  /// table not computed or a w outside 1..n_q.
  const std::vector<double>& For(int gate_index, int64_t w) const;
};
/// All tables (the matcher), or with `needed` only the gate nulls g with (*needed)[g] (the
/// tuner: the gate sizes its walks use; it scores many cone options).
Result<NullTables> ComputeNullTables(const Calibration& calibration,
                                     const std::vector<std::string>& channels,
                                     const ConeOptions& cone,
                                     const std::vector<bool>* needed = nullptr);

/// Draws the null sample of every channel of an in-memory map, in its stored form (for map
/// writers: mapbuild, mapcalibrate). Fails like ComputeCalibration, or if `map` is not
/// matchable (MapView::FromRouteMap). Copies the map once.
Result<map::CalibrationData> CalibrateRouteMap(const map::RouteMap& map,
                                               const CalibrationOptions& options = {});

/// The stored form of a calibration (RouteMap::calibration) and back (sorted ratios rebuilt).
map::CalibrationData ToCalibrationData(const Calibration& calibration);
Calibration FromCalibrationData(const map::CalibrationData& data);

/// The "confidence" of a consensus score: the number of `sorted_null` entries strictly below
/// `score` over (size + 1), the conformal rank. If the query's window and the n null windows
/// are exchangeable (the query is off the map, like the null's pseudo-queries),
/// P(confidence > t) <= 1 - t for every t and every n: a small null can never certify more
/// than it holds (with n null windows the largest value is n / (n + 1), so t = 0.97 needs at
/// least 33 windows), where the plain fraction below (/ n) would let an off-map window that
/// beats all n of them through with probability 1 / (n + 1). 0 for an empty sample.
double ScoreConfidence(const std::vector<double>& sorted_null, double score);

/// A window confidence judged also on what a lost walker saw since (SinceLost, cone.h): while
/// since_lost.queries() > 0, the lesser of `confidence` and the rank (ScoreConfidence) of the
/// consensus score at `frame` of the queries since the loss among `nulls`' windows of their
/// number for `gate_index` (the query's own null); `confidence` otherwise and where it is 0.
/// The matcher and the tuner both decide through it.
double CapSinceLost(const SinceLost& since_lost, const NullTables& nulls, int gate_index,
                    int64_t frame, double confidence);

/// The bar of a threshold: ScoreConfidence(sorted_null, s) > threshold iff s > the returned
/// null value (the b-th smallest, b the least count of windows below with b / (n + 1) >
/// threshold, evaluated exactly as ScoreConfidence does); nullopt when no score can pass (b >
/// n, e.g. an empty null).
std::optional<double> PassingBar(const std::vector<double>& sorted_null, double threshold);

}  // namespace mpr::match
