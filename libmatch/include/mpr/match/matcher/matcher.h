// The on-device online matcher of OpenMPR (Cheng et al. 2019, Section 3; algorithm.md
// section 3): a query frame goes in, the place on the route (or "not in map") comes out at once.
//
// Per query i (counted from the last Reset):
//  1. GNSS gate: with a fix, the candidates are the map frames within gnss_radius_m of it (grid
//     index; frames without a fix are never candidates then). Without a fix the query is
//     ungated (every frame is a candidate). A fix whose gate is empty: every channel abstains
//     for this query; the result is kNoCandidates, and the abstention is kept in the window, so
//     later queries see "undefined" for it. A map with no positioned frame cannot gate: its
//     queries are ungated (MatchResult::gated says so).
//  2. Per enabled channel, the best candidate: the exact one among the gate's frames
//     (MapView / ChannelView::FindBest). An ungated query on a map whose dense channels carry
//     an ungated-search graph (hnsw_index.h) may instead search through the graph
//     (MatcherOptions::search; ChannelView::FindBestApprox: the graph's candidates re-ranked
//     exactly); the calibrated decision then seeks the rival among the same candidates.
//     MatchResult::search reports which path a query took.
//  3. Cone scores over the last n_q best matches, votes confined to the voting match's segment,
//     divided by w = min(n_q, queries that entered the window; under the calibrated decision
//     a stationary query does not) (cone.h: interval form, exactly the dense formula).
//  4. Fusion S = sum_c lambda_c S_c / sum_c lambda_c.
//  5. j* = argmax_j S (ties: lowest j). The decision (DecisionRule):
//     - kCalibrated (default): step 2 also measures each channel's distinctiveness against the
//       map's own null sample (calibration.h) and the cone counts each vote with that
//       confidence; the result's `consensus` is S(j*) with no channel counted above the one
//       that completes a strict majority (ConeScorer::ConsensusScore), its `confidence` the
//       share of the map's off-map pseudo walk windows (same window length) whose consensus
//       is below it, counted as a conformal rank (ScoreConfidence: below / (n + 1)), or 0
//       when no channel of positive weight has a match of vote weight >= 0.1
//       (kMinSupportVoteWeight) from the
//       query itself within the null sample's rival radius of j* in its segment, or on a
//       frame of another survey showing those places (ConeScorer::CurrentSupport,
//       SamePlaceFrames), or the query is stationary (it shows what
//       the last query that entered the window showed: MatcherOptions::stationary_fraction;
//       it does not enter the window), or the window lines up better against the map's
//       frame order than along it (against_direction: the route walked the other way,
//       ConeScorer::ReverseScoreRuns, AgainstDirection); an ungated query that goes on
//       from the previous query's place with most of its channels matching there, and whose
//       chain keeps up with the cone's slowest walk, keeps that query's confidence where it
//       is higher (continues_track, TrackConfidence); after two unsupported queries in a
//       row the walker is lost (lost: the track ends) and the next n_q - 1 queries' own
//       window confidence is at most the rank of the queries since the loss alone
//       (since_lost, SinceLost; a track begun after the loss carries such capped values);
//       reported iff confidence > confidence_threshold; the place told is j* - 1 where a
//       strict majority of the query's own channels (a stationary query: those of the query it
//       repeats) match within the rival radius of j* and their median lies behind it
//       (ConeScorer::ReportedPlace: the cone's winner leans ahead), else j*.
//     - kPaper: every vote counts 1; reported iff S(j*) > threshold (Cheng et al. 2019); the
//       place told is j*.
// Only past and present queries are used (causal).
//
// Errors are values: no function here throws (every entry point catches at the boundary and
// returns a Status / an error MatchResult). A Matcher is not thread-safe (it holds the walk);
// use one Matcher per walk/thread. Matchers share their MapView (std::shared_ptr<const MapView>).
#pragma once

#include <cstdint>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

#include "mpr/map/core/status.h"
#include "mpr/map/core/traversal.h"
#include "mpr/match/descriptors/descriptor.h"
#include "mpr/match/matcher/calibration.h"
#include "mpr/match/matcher/cone.h"
#include "mpr/match/matcher/map_view.h"

namespace mpr::match {

/// How a query's outcome is decided (see the file comment, step 5).
enum class DecisionRule {
  kCalibrated,  ///< Distinctiveness-weighted votes, confidence against the map's null walks.
  kPaper,       ///< The paper's rule: unweighted votes, fused score > threshold.
};
/// "calibrated", "paper".
const char* DecisionRuleName(DecisionRule rule);
/// Parses DecisionRuleName's names; the error lists them.
Result<DecisionRule> ParseDecisionRule(const std::string& name);

/// The revision of the calibrated decision: the number of its last step in docs/decision.md
/// (16: the place told may lie one frame behind the window's winner, ConeScorer::ReportedPlace;
/// 15: a walker lost for two queries is found again only from what they saw since,
/// SinceLost; 14: the query's supporting vote must weigh at least kMinSupportVoteWeight; 13: a
/// placed walker's track keeps up with the cone's slowest walk; 12: the track, continues_track). A
/// threshold tuned under another revision may report other queries, or other places, under this
/// one (the track reports more at the same value; the place told changes which reports are
/// right, so the threshold a tuner chooses), so maptune records the revision it tuned under and
/// mapmatch says when a parameter file's is another.
inline constexpr int kCalibratedDecisionRevision = 16;

/// How ungated queries search the dense channels (gated queries are always exact).
enum class SearchMode {
  kAuto,   ///< Through a channel's graph when it has one and the map has >= ann_min_frames.
  kExact,  ///< Exhaustively, always.
  kAnn,    ///< Through the graphs; every searched dense channel must have one.
};
/// "auto", "exact", "ann".
const char* SearchModeName(SearchMode mode);
/// Parses SearchModeName's names; the error lists them.
Result<SearchMode> ParseSearchMode(const std::string& name);

/// The path one query's search took.
enum class SearchPath {
  kGated,  ///< Exact search among the GNSS gate's frames.
  kExact,  ///< Ungated, exhaustive over every frame.
  kAnn,    ///< Ungated, at least one dense channel through its graph (BoW: its inverted index).
};
/// "gated", "exact", "ann".
const char* SearchPathName(SearchPath path);

/// Default of MatcherOptions::ann_min_frames: below this an exhaustive search costs about a
/// millisecond per channel on one core (docs/benchmarks.md), so the graph is not worth its
/// small loss of agreement.
inline constexpr int64_t kDefaultAnnMinFrames = 20000;

/// Default confidence threshold of the calibrated decision: report when the consensus score
/// beats 97% of the map's own off-map pseudo walk windows. Chosen on Gardens Point alone (the
/// smallest threshold with at most 2% false alarms and in-map precision >= 0.98 on its half,
/// detour and last-part maps) and reported on the others (docs/decision.md).
inline constexpr double kDefaultConfidenceThreshold = 0.97;

/// Matcher parameters. Unset (std::nullopt / empty) fields take the value stored in the map
/// (map::MatcherParams, paper defaults when the map was built with defaults).
struct MatcherOptions {
  /// Enabled channels (aliases like "ldb/ir" accepted). Empty = every channel in the MapView.
  std::vector<std::string> channels;
  /// Weight lambda_c per channel, finite and >= 0, overriding the stored weight. Enabled
  /// channels without an entry take the map's stored weight, else their paper weight
  /// (Table 3), else 1. Every key must be an enabled channel. The enabled weights must sum
  /// to > 0. A channel with weight 0 cannot change S and is not searched.
  std::map<std::string, double> weights;
  /// Sequence window, queries, 1 .. map::kMaxWindowQueries (paper 10). Calibrated decision: a
  /// window longer than the map's stored null sample serves (MaxWindow, 15 for the default sample)
  /// is weighed against a wider sample drawn at creation (ChooseSample; a start-up cost of about 2
  /// x 1200 searches per channel).
  std::optional<int> n_q;
  /// Min velocity ratio, map frames/query, finite >= 0 (0.4; 0 admits a walker standing
  /// still; a map stores v_min > 0).
  std::optional<double> v_min;
  std::optional<double> v_max;      ///< Max velocity ratio, finite, >= v_min (2.5).
  std::optional<double> threshold;  ///< Fused score threshold t in [0, 1) (paper 0.16).
  DecisionRule decision = DecisionRule::kCalibrated;  ///< See the file comment, step 5.
  /// Calibrated decision: report iff confidence > this, in [0, 1). Unset: the map's stored
  /// value, else kDefaultConfidenceThreshold.
  std::optional<double> confidence_threshold;
  /// How the null sample is drawn when the map does not carry one (calibrated decision only).
  CalibrationOptions calibration;
  std::optional<double> gnss_radius_m;  ///< GNSS gate radius g, metres, finite > 0 (15).
  /// false: ignore query fixes (every query ungated).
  bool gnss_gating = true;
  /// If > 0 and a query fix has an accuracy_m, the gate radius becomes
  /// max(gnss_radius_m, gnss_accuracy_sigma * accuracy_m) (a poor fix widens its own gate).
  /// 0 = the paper's fixed radius. Finite, >= 0.
  double gnss_accuracy_sigma = 0.0;
  /// Calibrated decision: a query whose every dense (L2 or Hamming) channel of positive
  /// weight lies within this fraction of the map's typical step (the median distance between
  /// consecutive map frames of a segment, per channel) from the last query that entered the
  /// window is *stationary*: the walker has not moved, its picture is the one already counted:
  /// it does not enter the window again and is not reported (result `stationary`, confidence
  /// 0; window_winner is the unchanged window's winner within the query's own gate): the
  /// matcher does not re-assert a place from no new evidence (a camera that sees no change
  /// while the walker moves on, in the dark or facing a wall, would otherwise repeat a place
  /// left behind). An application may keep telling the last place only while it knows
  /// otherwise that the walker stands (no step counted, GNSS still); a walk that starts at
  /// rest is reported once it moves.
  /// Without this a chance match seen while standing was counted once per query until the
  /// window was full of it. Not stationary: the
  /// first query of a walk, and a query whose fix lies more than gnss_radius_m from the fix of
  /// that last query, widened by gnss_accuracy_sigma as the gate is (only with gnss_gating:
  /// the walker moved while the camera saw no change). BoW channels do not
  /// count (their keypoints change with sensor noise alone). 0 = every query enters the
  /// window. In [0, 1). Measured (docs/decision.md, "Standing still"): consecutive frames of
  /// walks lie at 0.4 or more of a step (Gardens Point, Corridor), a standing camera's (derived
  /// sensor noise and sway) at most 0.16. mapmatch / maptune --stationary-fraction, Python
  /// stationary_fraction; saved tuning matches record the value they were found with.
  double stationary_fraction = 0.25;
  /// Ungated search of the dense channels (see SearchMode). kAnn fails at creation, naming
  /// the channel, if a searched dense channel has no graph.
  SearchMode search = SearchMode::kAuto;
  /// kAuto uses the graphs only for maps with at least this many frames, >= 0.
  int64_t ann_min_frames = kDefaultAnnMinFrames;
  /// Candidates the graph search keeps and the exact re-rank scores, 1..4096. More: higher
  /// agreement with the exact search, slower (docs/benchmarks.md measures both).
  int ann_ef_search = 96;
  /// Candidate frames kept in MatchResult::top (for recall@K), 0 .. 100000.
  int top_k = 5;
  /// Radius of the winner's neighbourhood excluded when finding the runner-up, frames,
  /// 0 .. map::kMaxCalibrationFrames (default 5, the paper's ground-truth tolerance). See
  /// MatchResult::margin.
  int64_t margin_radius_frames = 5;
  /// false: no extractors are built (for maps whose extractor cannot be rebuilt here, e.g. a
  /// CNN model file absent); then only PushDescriptors works and Push returns an error.
  bool create_extractors = true;
  /// Hex SHA-256 hashes of network files embedded in the map that this device trusts, beyond
  /// the networks shipped in mpr::match_cnn. A CNN channel whose embedded network is not
  /// trusted is refused at creation (mpr/match/cnn/cnn.h explains why).
  std::vector<std::string> trusted_network_sha256;

  /// Checks every field against `view`; the message names the field ("v_max = 0.3 is below
  /// v_min = 0.4", "channels: unknown channel 'gist/ir'", "weights['ldb/color'] = -1 ...").
  Status Validate(const MapView& view) const;
  /// This options object with every unset field filled from `view` (channels canonical, in
  /// map order; weights for exactly the enabled channels). Fails like Validate.
  Result<MatcherOptions> Resolve(const MapView& view) const;
};

/// Outcome class of one query.
enum class MatchStatus {
  kMatched,       ///< The decision accepted j*: frame_index is the place.
  kNotInMap,      ///< Candidates existed but the decision refused j* (or no channel matched).
  kNoCandidates,  ///< The query's GNSS gate was empty: every channel abstained.
  kError,         ///< Bad input (missing image, wrong descriptor size...): see `error`.
};

/// The one rule that turns a scored query into its outcome, shared by the matcher, the tuner
/// and the evaluation baselines: kNoCandidates for an empty gate (whatever the scores),
/// kNotInMap without a best frame or when `decision_value` <= `threshold`, else kMatched.
/// `decision_value` is the fused score S(j*) (paper rule) or the confidence (calibrated).
MatchStatus DecideOutcome(bool empty_gate, int64_t best_frame, double decision_value,
                          double threshold);
/// "matched", "not_in_map", "no_candidates", "error".
const char* MatchStatusName(MatchStatus status);

/// One channel's part of a result.
struct ChannelMatch {
  std::string channel;          ///< Canonical name.
  double weight = 0.0;          ///< lambda_c used.
  int64_t frame = -1;           ///< Best candidate b_c(i), -1 = abstained / no match.
  double distance = map::kNaN;  ///< Its distance (L2, Hamming bits) or BoW similarity; NaN if none.
  /// Calibrated decision: distinctiveness ratio of the match (calibration.h; for a query
  /// weighed against a gate null, its band contrast, BandContrast) and the vote weight it
  /// gave; NaN / 1 under the paper's rule.
  double ratio = map::kNaN;
  double vote_weight = 1.0;
};

/// The answer to one query. Frame facts (id, segment, position) describe best_frame.
struct MatchResult {
  MatchStatus status = MatchStatus::kError;
  Status error;              ///< Set when status == kError (state was not changed then).
  int64_t query_index = -1;  ///< i, counted from the last Reset (-1 for errors).
  std::string query_id;      ///< Echo of QueryFrame::id ("" for PushDescriptors).

  int64_t frame_index = -1;  ///< The reported map frame: best_frame when kMatched, else -1.
  /// The place the decision puts the walker at, whether or not it is reported: under the paper's
  /// rule window_winner; under the calibrated decision window_winner or the frame before it
  /// (ConeScorer::ReportedPlace: where most of the channels of the query, or of the query a
  /// stationary one repeats, place it behind the window's winner), in window_winner's segment
  /// and, for a gated query, in its gate. -1 if S == 0 everywhere.
  int64_t best_frame = -1;
  /// j* = argmax_j S(i, j) (ties: lowest j), the window's winner whether or not reported: the
  /// frame score, consensus, confidence, current support and the track are about (step 5
  /// above); -1 if S == 0 everywhere.
  int64_t window_winner = -1;
  std::string frame_id;  ///< Id of best_frame ("" if none).
  int32_t segment = -1;  ///< Segment of best_frame (and of window_winner).
  std::string segment_name;
  double score = 0.0;  ///< S(i, j*) in [0, 1], j* = window_winner (0 if no frame has votes).
  /// Highest S(i, j) over frames outside the winner's neighbourhood (another segment, or more
  /// than margin_radius_frames from every frame of the plateau of equal scores that starts at
  /// j*: cone.h, DecideFromRuns); 0 if none. A second frame of that plateau is not a rival,
  /// which is why this is not simply the second-highest frame.
  double runner_up_score = 0.0;
  double margin = 0.0;  ///< score - runner_up_score, >= 0.
  /// Calibrated decision: the consensus score of j* (ConeScorer::ConsensusScore), in
  /// [0, score]. NaN under the paper's rule.
  double consensus = map::kNaN;
  /// Calibrated decision: the conformal rank of `consensus` among the map's off-map pseudo
  /// walk windows of the same length (ScoreConfidence: windows below it / (windows + 1)), in
  /// [0, 1); 0 when the query itself does not see j* (current_support false), is stationary
  /// or goes against the map's direction (against_direction); at most the rank of the queries
  /// since a loss alone while since_lost > 0; the previous query's confidence where that is
  /// higher and the query continues its track (continues_track; a walker's track ends when
  /// they are lost, so what it carries then was capped alike). The decision compares it with
  /// confidence_threshold. NaN under the paper's rule.
  double confidence = map::kNaN;
  /// Calibrated decision: the confidence of this query's window alone (the conformal rank, 0
  /// when refused as above, capped while since_lost > 0), before any track it continues raised
  /// it; NaN under the paper's rule. confidence == window_confidence unless continues_track.
  double window_confidence = map::kNaN;
  /// Calibrated decision: whether some channel of positive weight has a match of vote weight
  /// >= kMinSupportVoteWeight (0.1) from the latest query that entered the window (this one, unless
  /// it is stationary) within the rival radius of j* in j*'s segment, or on a frame of another
  /// survey (or another pass of the walk) that shows one of those places (SamePlaceFrames with
  /// the sample's same-place radius; ConeScorer::CurrentSupport): a
  /// place that nothing the walker sees now points at is not reported, however well the window's
  /// older matches line up with it. False under the paper's rule and for an empty gate (JSON null:
  /// not evaluated).
  bool current_support = false;
  /// Calibrated decision: the greatest vote weight among the votes of the latest query that
  /// entered the window (for a stationary query, the one it repeats) that support j* as
  /// current_support counts them (ConeScorer::SupportWeight), in [0, 1]; current_support iff
  /// >= kMinSupportVoteWeight. 0 when none does and under the paper's rule; JSON null and an
  /// empty CSV field for an empty gate (not evaluated).
  double support_weight = 0.0;
  /// Calibrated decision: the window's matches line up better against the map's frame order
  /// than along it: the best reverse score near j* (ConeScorer::ReverseBestNear: j*'s segment,
  /// within the gate if gated) exceeds kReverseMargin (1.05) x the forward winner's
  /// (AgainstDirection): the walker may be going the route's way back, where the forward
  /// winner lies behind them; not reported (confidence 0). False under the paper's rule and
  /// for an empty gate (JSON null: not evaluated).
  bool against_direction = false;
  /// Calibrated decision, ungated queries: the query goes on from the previous query's
  /// place (TrackConfidence, cone.h: the previous query was ungated and not stationary, or
  /// the last such one before stationary queries; this query's own confidence is > 0; its
  /// winner lies in that query's segment 0 .. v_max frames ahead of that query's winner; and
  /// the chain of such queries keeps up with v_min frames per query from the query whose own
  /// window gave its confidence, within kTrackProgressSlackFrames; and a strict majority, at
  /// least two, of its channels of positive weight have their best match within the rival
  /// radius of its winner), so its confidence is at least the previous query's: a walker
  /// placed with confidence stays placed while what they see keeps agreeing with the place
  /// ahead, though one query's window alone would not certify it (the map's end, scenery that
  /// changes slowly). False for gated queries (a gate puts every match near the fix), under
  /// the paper's rule and for an empty gate (JSON null: not evaluated).
  bool continues_track = false;
  /// Calibrated decision: this query is the kLostAfterUnsupported-th (2nd) in a row that entered
  /// the window with a winner its own votes do not support (current_support false): the walker
  /// counts as lost (SinceLost, cone.h), their track ends, and the next n_q - 1 queries are
  /// judged also on the window of the queries since (since_lost). Stationary queries and
  /// empty gates neither count nor break the run. False under the paper's rule and for an
  /// empty gate (JSON null: not evaluated).
  bool lost = false;
  /// Calibrated decision: queries since the walker was last lost (lost) that entered the
  /// window while it still holds votes from before, 1 .. n_q - 1, and then window_confidence
  /// is at most the rank of the consensus score at window_winner of those queries alone among the
  /// null windows of their number (the same null as the window's: the gate null for a gated
  /// query), so the walker must be found again from what they saw since; 0 otherwise and
  /// under the paper's rule; JSON null for an empty gate. (A lost query itself was judged as
  /// the one before it left it: its since_lost counts from the loss before.)
  int64_t since_lost = 0;
  /// Calibrated decision: the query showed what the last query that entered the window showed
  /// (MatcherOptions::stationary_fraction): it did not enter the window and is not reported
  /// (confidence 0); window_winner is the unchanged window's winner within its own gate, and
  /// best_frame the place told for it from the votes of the query it repeats.
  bool stationary = false;
  /// Calibrated decision: the pseudo-gate size k of the gate null the query was weighed
  /// against (a small gate: its band contrast, calibration.h), or 0 for the whole-map null (ungated
  /// queries, larger gates, maps too short for a gate null; always 0 under the paper's rule).
  int64_t null_gate_frames = 0;
  DecisionRule decision = DecisionRule::kCalibrated;  ///< The rule that decided.
  /// Up to top_k frames by (score desc, frame asc), score > 0: the window's ranking (top[0] is
  /// window_winner, which best_frame may lie one frame behind).
  std::vector<ScoredFrame> top;

  std::vector<ChannelMatch> channels;  ///< One per enabled channel, in options order.
  bool has_fix = false;                ///< The query came with a valid fix.
  bool gated = false;                  ///< The GNSS gate was applied.
  /// The gate's candidate frames, sorted (gated queries only; empty otherwise). For a gated
  /// query the score function is restricted to them (ConeScorer::RestrictRuns): best_frame,
  /// runner_up_score and top are taken among the gate's frames, so no place the query's own
  /// fix rules out is reported.
  std::vector<int64_t> gate_frames;
  SearchPath search = SearchPath::kExact;  ///< The search path taken (kGated iff gated).
  int64_t num_candidates = 0;              ///< Frames in the gate (all frames when ungated).

  /// Position of best_frame (NaN if none or the frame has no fix); UTM in the map's zone.
  /// It is the walker's place only when matched(): for any other status best_frame (with
  /// frame_id, segment and this position) is the place the decision refused to tell, kept for
  /// evaluation; never tell a walker a place from it.
  double lat_deg = map::kNaN;
  double lon_deg = map::kNaN;
  double easting_m = map::kNaN;
  double northing_m = map::kNaN;
  int utm_zone = 0;
  bool utm_north = true;

  double extraction_us = 0.0;  ///< Preprocessing + descriptor extraction, microseconds.
  double matching_us = 0.0;    ///< Gate + best-candidate search + cone + fusion, microseconds.

  bool matched() const { return status == MatchStatus::kMatched; }
};

/// JSON object of a result (keys as the field names; status as MatchStatusName; NaN -> null).
/// An error row (kError) has "decision" and "search" null, empty in CSV: no rule decided it and
/// no search was made.
nlohmann::json MatchResultToJson(const MatchResult& result);
/// CSV header and row of the scalar fields (top frames joined by ';').
std::string MatchResultCsvHeader();
std::string MatchResultToCsvRow(const MatchResult& result);

/// A query frame. Images may be at any size (Preprocess resizes them to the map's working
/// size) and must have LoadImage's types (color CV_8UC3, infrared CV_8UC1, depth CV_16UC1 or
/// CV_8UC1). Only the modalities of enabled channels are needed; a needed one missing is an
/// error result (no silent fallback).
struct QueryFrame {
  std::string id;  ///< Echoed in the result.
  cv::Mat color;
  cv::Mat depth;
  cv::Mat infrared;
  map::GnssFix fix;  ///< Optional: an invalid fix (NaN lat/lon) = no fix.
};

/// The online matcher. Create with Matcher::Create; movable, not copyable.
class Matcher {
 public:
  /// Validates `options` against the view, resolves defaults from the map and (unless
  /// create_extractors is false) builds each enabled channel's extractor from its stored params
  /// (CreateExtractor), so Push computes the descriptors the map holds.
  static Result<Matcher> Create(std::shared_ptr<const MapView> view,
                                const MatcherOptions& options = {});

  Matcher(Matcher&&) noexcept;
  Matcher& operator=(Matcher&&) noexcept;
  ~Matcher();

  /// Extracts the enabled channels' descriptors and matches (see file comment). Never throws.
  MatchResult Push(const QueryFrame& frame);
  /// Matches precomputed descriptors (replay, tuning): one per enabled channel, keyed by its
  /// name (aliases such as "ldb/ir" accepted; descriptors of other channels are ignored; a key
  /// that names no channel, e.g. misspelt, and a float element that is NaN or infinite give an
  /// error result). `fix` invalid = no fix. Never throws.
  MatchResult PushDescriptors(const std::map<std::string, Descriptor>& descriptors,
                              const map::GnssFix& fix = {});
  /// The descriptors Push would match, without matching (state unchanged). Keys are the enabled
  /// channels' canonical names.
  Status ComputeDescriptors(const QueryFrame& frame,
                            std::map<std::string, Descriptor>* descriptors) const;
  /// For a walk's descriptors and fixes in order (as PushDescriptors takes them, from a fresh
  /// walk), which queries would be stationary (MatcherOptions::stationary_fraction): 1 each.
  /// `counted` (one per channel; null = stationary_channels()) restricts the channels that
  /// count to a subset of stationary_channels(): the flags a matcher whose other channels had
  /// weight 0 would find (the tuner records them for every subset, since its weights vary).
  /// State unchanged. Errors: sizes that differ, a descriptor PushDescriptors refuses (naming
  /// the query).
  Result<std::vector<uint8_t>> StationaryFlags(
      const std::vector<std::map<std::string, Descriptor>>& walk,
      const std::vector<map::GnssFix>& fixes, const std::vector<bool>* counted = nullptr) const;
  /// Per enabled channel, whether it counts for stationarity: dense (L2, Hamming), positive
  /// weight, and the map has consecutive frames to measure its step. All false under the
  /// paper's decision or with stationary_fraction 0. A fix moved farther than the gate radius
  /// (widened by gnss_accuracy_sigma as the gate is, and only with gnss_gating) ends it.
  std::vector<bool> stationary_channels() const;
  /// Starts a new walk (the window is emptied; the next query is i = 0).
  void Reset();

  /// The resolved options (every field set).
  const MatcherOptions& options() const;
  /// Enabled channel names, canonical, in map order.
  const std::vector<std::string>& channels() const;
  const MapView& view() const;
  int64_t queries_since_reset() const;
  /// Calibrated decision: the highest confidence an ungated query with a full window can get
  /// on this map, n / (n + 1) for the n null windows of length n_q (ScoreConfidence). If it
  /// is not above the confidence threshold, no ungated query is ever reported once n_q
  /// queries of a walk have entered the window (a map too short for its null sample; mapinfo shows
  /// the same figure). NaN under the paper's rule.
  double max_full_window_confidence() const;
  /// Calibrated decision: the null sample an ungated query whose window holds w queries is
  /// ranked against (ScoreConfidence): the consensus scores of the null windows of length w,
  /// ascending. Empty under the paper's rule and for w outside 1..n_q. Valid as long as the
  /// matcher lives.
  const std::vector<double>& ungated_null_scores(int64_t w) const;

 private:
  struct Impl;
  explicit Matcher(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace mpr::match
