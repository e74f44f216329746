// Tuning of the matcher's parameters on training traversals (Cheng et al. 2019, Section 4.2;
// algorithm.md section 5), and the evaluation of a parameter set on held-apart traversals.
//
// The expensive part of matching, the per-channel best match b_c(i) of every query, does not
// depend on the fusion weights, the window n_q, the velocity limits or the threshold. So the
// tuner computes it once per query traversal (ComputeQueryMatches, through the Matcher's own
// GNSS gate and exact search) and scores every candidate parameter set from these best
// matches alone:
//  1. Weights lambda in [0,1]^C: genetic search (genetic.h) with n_q = 1, as the paper. With
//     n_q = 1 the cone score of frame j is the summed weight of the channels whose best match is
//     j, so a batched scorer (ScoreWindowOne) evaluates a candidate in O(queries * C); it gives
//     bit-for-bit the decisions of ConeScorer (tested). The restarts are combined by their mean
//     (the paper) or the best run; each run's vector is first divided by its largest component
//     (fusion is scale-invariant, so this changes no run's fitness and makes the mean
//     meaningful).
//  2. v_min over a grid (default 0.10, 0.15, ..., 0.75) with v_max = 1/v_min, at n_q =
//     sweep_n_q (paper value 10), then n_q over n_q_min..n_q_max (3..79) at the chosen v_min.
//     Every candidate is scored through ConeScorer itself.
//  3. The threshold from the precision-recall curve of the final (lambda, n_q, v_min, v_max):
//     the largest F1, the largest recall with precision >= required_precision, or the largest
//     in-map recall with that precision (reports on not-in-map queries are false positives)
//     reporting at most max_false_alarm_rate of the not-in-map queries.
// The decision rule tuned (TuneOptions::decision) is the paper's (fused score > t) or the
// matcher's default calibrated one (confidence > threshold): then every candidate is scored
// with the recorded vote weights and the map's null sample as the matcher scores it, the curve
// sweeps the confidence and the threshold chosen is the confidence threshold.
// Until step 3 candidates are compared by `fitness` (default: the F1 at the best threshold for
// that candidate, so the earlier steps do not depend on a threshold chosen later).
//
// Evaluation semantics (algorithm.md section 4): a query is reported iff S(i, j*) > t (and some
// frame has votes). Reported and accepted by the ground truth (true index +- tolerance): TP;
// reported otherwise (wrong place, or the query is not in the map): FP; not reported with a
// non-empty ground truth: FN; not reported with an empty one: TN. Precision, recall and F1,
// their 0/0 rule and the threshold sweep of the curve are the evaluation's own
// (mpr/match/eval/metrics.h), so the tuner's figures for a walk equal those of Evaluate
// (evaluation.h) for the matcher's results on it (tested).
//
// Libraries do not print: progress goes through the optional callback. Every function here is
// thread-safe (no shared state); the tuner itself uses `threads` workers.
#pragma once

#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "mpr/map/core/route_map.h"
#include "mpr/map/core/status.h"
#include "mpr/map/core/traversal.h"
#include "mpr/map/import/ground_truth.h"
#include "mpr/match/matcher/cone.h"
#include "mpr/match/matcher/map_view.h"
#include "mpr/match/matcher/matcher.h"
#include "mpr/match/tune/genetic.h"

namespace mpr::match {

// ---------------------------------------------------------------------------------------------
// Training data: per-channel best matches.

/// The per-channel best matches of one query traversal against a map, and its ground truth.
struct QueryMatches {
  std::string name;  ///< Where it came from (traversal source), for messages and reports.
  /// best[i][c]: b_c(i), the best frame of channel c (TuningProblem::channels order) for query
  /// i, or kNoMatch (the channel abstained: empty GNSS gate, or no BoW word in common).
  std::vector<std::vector<int64_t>> best;
  /// empty_gate[i] = 1: query i's GNSS gate held no frame, so the matcher answers
  /// "no candidates" whatever the window holds (DecideOutcome); the scorers do the same. Empty
  /// = no query had an empty gate.
  std::vector<uint8_t> empty_gate;
  /// gate[i]: the candidate frames of query i's GNSS gate, sorted (MatchResult::gate_frames);
  /// empty for an ungated query (and an empty gate, see empty_gate). The scorers restrict a
  /// gated query's winner to its gate, as the matcher does. Empty = no query was gated.
  std::vector<std::vector<int64_t>> gate;
  /// vote_weight[i][c]: the calibrated decision's vote weight q_c(i) in [0, 1] of b_c(i)
  /// (calibration.h; MatchResult::channels[c].vote_weight as the matcher computed it). It does
  /// not depend on the fusion parameters. Empty = not recorded: the walk can then be scored
  /// under the paper's rule only.
  std::vector<std::vector<double>> vote_weight;
  /// stationary[mask][i] = 1: query i showed what the last query before it that entered the
  /// window showed (MatchResult::stationary, Matcher::StationaryFlags) in the dense channels
  /// of `mask` (bit c = channels[c]); under the calibrated decision it then does not enter the
  /// window and is not reported, as the matcher does. Which channels count depends on which
  /// have positive weight, so one entry per non-empty subset of the dense channels; a scorer
  /// uses the entry of the dense channels its weights keep. Empty = none (the paper's
  /// decision never uses them).
  std::map<uint32_t, std::vector<uint8_t>> stationary;
  map::GroundTruth ground_truth;  ///< One entry per query (true_db indices are map frames).

  bool EmptyGate(size_t i) const { return i < empty_gate.size() && empty_gate[i] != 0; }
  /// The flags of the channels of `positive` (bit c: channels[c] has positive weight): the
  /// entry of those of them that are dense (the union of the masks); nullptr if none count.
  const std::vector<uint8_t>* StationaryFor(uint32_t positive) const {
    uint32_t dense = 0;
    for (const auto& kv : stationary) dense |= kv.first;
    const auto it = stationary.find(positive & dense);
    return it == stationary.end() ? nullptr : &it->second;
  }
  /// Query i's gate, or nullptr when it was not gated.
  const std::vector<int64_t>* Gate(size_t i) const {
    return i < gate.size() && !gate[i].empty() ? &gate[i] : nullptr;
  }
};

/// Everything the tuner scores candidates from. Plain data.
struct TuningProblem {
  std::vector<std::string> channels;          ///< Canonical names, the order of best[i].
  std::vector<int64_t> segment_starts = {0};  ///< Of the map (cone votes stay in a segment).
  int64_t num_frames = 0;                     ///< Map frames, >= 1.
  double gnss_radius_m = 15.0;                ///< Gate radius the best matches were found with.
  std::vector<QueryMatches> queries;          ///< Each walk is scored from its own start.
  /// The map's null sample (every channel of `channels`), needed to score under the calibrated
  /// decision: each candidate's null fused scores come from it exactly as the matcher's
  /// (NullScores). Not saved with the problem (WriteTuningProblem): it belongs to the map.
  std::shared_ptr<const Calibration> calibration;
  /// The same-place rows of every recorded vote frame (AttachSamePlace), for the
  /// current-support test as the matcher makes it on a map that shows some place twice
  /// (calibration->places_shown_twice); derived from the map, not saved. The calibrated
  /// scorers refuse a problem on such a map whose rows miss a vote (attach after recording or
  /// loading the walks).
  std::shared_ptr<const SamePlaceTable> same_place;
  /// The windows n_q the matcher weighs against this very sample (SampleChoice: a window
  /// outside them gets another sample, with other vote weights than the recorded ones, so
  /// the calibrated decision refuses to score it), and the sample's id (SampleChoice::Id),
  /// saved with the matches so that matches recorded against another sample are refused.
  int64_t calibration_n_q_min = 0;
  int64_t calibration_n_q_max = 0;
  std::string calibration_id;
  /// SHA-256 (hex) of the map's frames (id, position, segment; then the segment names): which
  /// map the best matches index into, saved with them (two maps of as many frames and
  /// segments, e.g. the two halves of a route, are told apart; rewriting a map's parameters,
  /// sample or index keeps it). "" = unknown (matches saved before 2026-12-24).
  std::string map_fingerprint;
  /// The MatcherOptions::stationary_fraction the walks' stationary flags were recorded with
  /// (saved with them; matches saved before it was recorded were all recorded with 0.25).
  /// Saved matches are refused by a run with another fraction (tune_job.h).
  double stationary_fraction = 0.25;

  /// Checks sizes and ranges; the message names the traversal and query at fault.
  Status Validate() const;
  int64_t num_queries() const;  ///< Sum over the traversals.
};

/// Called from the calling thread with (done, total) work units; return false to cancel.
using TuneProgress = std::function<bool(const std::string& stage, int64_t done, int64_t total)>;

/// Computes b_c(i) for every frame of `traversal` with the Matcher's gate and exact search
/// (and, when options.decision is kCalibrated, each match's vote weight q_c(i))
/// (images loaded with LoadImage, descriptors extracted as Matcher::Push would, on `threads`
/// workers, each with its own Matcher over the shared view). `options` selects the channels and
/// the GNSS settings (channels, gnss_radius_m, gnss_gating and gnss_accuracy_sigma; under the
/// calibrated decision also n_q and options.calibration, which choose the null sample the vote
/// weights are weighed against: ChooseSample; the weights and velocities are irrelevant). A
/// frame that fails (unreadable image) is an error naming it. The ground truth is left empty.
Result<QueryMatches> ComputeQueryMatches(std::shared_ptr<const MapView> view,
                                         const map::Traversal& traversal,
                                         const MatcherOptions& options, int threads,
                                         const TuneProgress& progress = {});

/// An empty problem for `view` with the channels `options` enables (resolved, map order). With
/// options.decision kCalibrated it carries the null sample the matcher takes for the resolved
/// n_q (ResolveCalibration: the map's stored one if it covers every channel and that window,
/// else drawn with options.calibration), and the windows that same sample serves
/// (calibration_n_q_min..max).
Result<TuningProblem> MakeTuningProblem(const MapView& view, const MatcherOptions& options);

/// Fills problem->same_place with the rows (SamePlaceTable, the sample's same-place radius) of
/// every frame its walks vote for, when it is a calibrated problem on a map that shows some
/// place twice; else leaves it null. `view` is the map the problem was made for. Call it once
/// the walks are recorded or loaded (the tuning job does).
void AttachSamePlace(const MapView& view, TuningProblem* problem);

/// Reads (JSON) / writes (atomically) a problem, so that tuning can be repeated without
/// extracting descriptors again (maptune --save-matches / --load-matches).
Status WriteTuningProblem(const TuningProblem& problem, const std::string& path);
Result<TuningProblem> ReadTuningProblem(const std::string& path);

// ---------------------------------------------------------------------------------------------
// Scoring and metrics.

/// One query's decision before thresholding.
struct TuneOutcome {
  /// The value the decision thresholds: S(i, j*) in [0, 1] under the paper's rule, the
  /// confidence of S(i, j*) under the calibrated one; 0 when no frame has votes.
  double score = 0.0;
  bool has_votes = false;  ///< Some frame has S > 0 (a match can be reported).
  /// The place told (the matcher's best_frame: j*, or the frame before it under the calibrated
  /// decision, ConeScorer::ReportedPlace) is accepted by the ground truth (within the tolerance).
  bool accepted = false;
  bool in_map = false;        ///< The ground truth is non-empty.
  int64_t error_frames = -1;  ///< |place told - nearest true index| (-1: no votes, not in map).
  double fused_score = 0.0;   ///< S(i, j*) (= score under the paper's rule).
  /// The query's cone window held n_q queries (false until n_q queries of the walk entered
  /// it; a stationary query does not enter).
  bool full_window = true;
};

/// The outcomes the tuner chooses by: those of the queries with a full window, or all of them
/// when no query has one (walks shorter than n_q). A walk's first n_q - 1 queries have shorter
/// windows, weighed against nulls that allow higher confidences (or, under the paper's rule,
/// normalised by fewer votes); chosen on them, a threshold could report walk starts and
/// nothing after (a trial: n_q 15 at a confidence threshold of 0.9885 where no full window
/// reaches 0.988). Every fitness and the threshold choice choose their operating point on
/// these (among thresholds that report one of them), and a fitness is then the metric over
/// every query at that threshold, so all points of an n_q sweep are judged on the same
/// queries; the sweeps' max_f1, the reported curve and its AUC: over these / every query.
/// The n_q sweep stops at the longest training walk (a longer window has no steady state).
std::vector<TuneOutcome> SteadyStateOutcomes(const std::vector<TuneOutcome>& outcomes);

/// Counts and rates at one threshold (see the file comment for the definitions).
struct ThresholdMetrics {
  double threshold = 0.0;
  int64_t tp = 0, fp = 0, fn = 0, tn = 0;
  double precision = 1.0, recall = 1.0, f1 = 0.0;
  /// Mean |reported - true| over reported in-map queries, frames; NaN if there is none.
  double mean_localization_error_frames = map::kNaN;
  /// Off-route figures (evaluation.h): reports on not-in-map queries; their rate among the
  /// not-in-map queries; correct reports / reports on in-map queries; correct reports / in-map
  /// queries (NaN when a denominator is 0).
  int64_t false_alarms = 0;
  double false_alarm_rate = map::kNaN;
  double inmap_precision = map::kNaN;
  double inmap_recall = map::kNaN;
};

/// Metrics of outcomes at threshold t (reported iff has_votes and score > t).
ThresholdMetrics EvaluateAtThreshold(const std::vector<TuneOutcome>& outcomes, double threshold);

/// The precision-recall curve over t: one point per distinct score s of a query with votes,
/// at t just below s (the midpoint to the next lower distinct score, or to 0 below the lowest), in
/// order of decreasing t (increasing recall), preceded by the "report nothing" point at the
/// highest score (or 0 if no query has votes). Every point's t reproduces its counts through
/// EvaluateAtThreshold.
std::vector<ThresholdMetrics> PrecisionRecallCurve(const std::vector<TuneOutcome>& outcomes);

/// Area under the precision-recall curve (step interpolation: sum over points of
/// (recall_k - recall_{k-1}) * precision_k), in [0, 1].
double AveragePrecision(const std::vector<ThresholdMetrics>& curve);

/// Parameters of the fused cone score (n_q, velocities, weights in problem channel order) and
/// the decision rule whose value the outcomes carry.
struct ScoreParams {
  std::vector<double> weights;
  int n_q = 10;
  double v_min = 0.4;
  double v_max = 2.5;
  DecisionRule decision = DecisionRule::kPaper;
};

/// The outcomes of every query of `problem` under `params`, through ConeScorer (one Reset per
/// traversal), ground truth tolerance `tolerance_frames` >= 0. Under the calibrated decision
/// the votes are weighed by the recorded vote weights and the score is the confidence of the
/// fused score against NullScores of the problem's calibration for these exact cone options:
/// the matcher's arithmetic step for step (tested against it). Fails on invalid params, or,
/// for the calibrated decision, a problem without calibration or vote weights, or a window
/// params.n_q the problem's null sample does not serve (CheckCalibratedWindow).
Result<std::vector<TuneOutcome>> ScoreWithCone(const TuningProblem& problem,
                                               const ScoreParams& params, int tolerance_frames);

/// OK iff the matcher weighs a window of n_q against the problem's own null sample
/// (problem.calibration_n_q_min <= n_q <= calibration_n_q_max); else an InvalidArgument that
/// says which windows it serves and how to get another.
Status CheckCalibratedWindow(const TuningProblem& problem, int n_q);

/// The batched scorer for n_q = 1 under the paper's rule (any v_min, v_max: a window of one
/// query makes them irrelevant): the same outcomes as ScoreWithCone with n_q = 1, bit for bit.
/// Everything that does not depend on the weights (each query's distinct voted frames, which
/// channels vote for each, whether the ground truth accepts it) is computed once at construction,
/// so scoring a weight vector costs O(sum over queries of the channels that have a match).
/// Immutable after construction: Score is thread-safe. Holds no reference to the problem.
class WindowOneScorer {
 public:
  /// Precondition: problem.Validate() is OK; tolerance_frames >= 0.
  WindowOneScorer(const TuningProblem& problem, int tolerance_frames);
  /// Outcomes of every query for `weights` (problem channel order, each >= 0; a zero sum gives
  /// every query "no votes"). `out` is resized.
  void Score(const std::vector<double>& weights, std::vector<TuneOutcome>* out) const;

 private:
  struct Group {  // One distinct frame voted for by some channels of a query.
    int64_t frame;
    uint32_t first_channel;  // Index into channels_ of its first voting channel.
    uint32_t num_channels;
    bool accepted;
    int64_t error_frames;
  };
  std::vector<uint32_t> channels_;  // Voting channels of each group, ascending.
  std::vector<Group> groups_;
  std::vector<uint32_t> query_groups_;  // Query q's groups: [query_groups_[q], [q+1]).
  std::vector<bool> in_map_;
};

/// ScoreWindowOne(problem, w, tol, out) = WindowOneScorer(problem, tol).Score(w, out).
void ScoreWindowOne(const TuningProblem& problem, const std::vector<double>& weights,
                    int tolerance_frames, std::vector<TuneOutcome>* out);

/// How candidates are compared before the threshold is chosen.
enum class FitnessMetric {
  kF1,                 ///< Largest F1 over thresholds (the paper's F score at its best t).
  kF1AtThreshold,      ///< F1 at the fixed threshold `fitness_threshold`.
  kRecallAtPrecision,  ///< Largest recall with precision >= `fitness_target`.
  kPrecisionAtRecall,  ///< Largest precision with recall >= `fitness_target`.
  kAveragePrecision,   ///< Area under the precision-recall curve.
  /// Largest in-map recall (correct reports / in-map queries) over the thresholds whose
  /// precision (reports on not-in-map queries count as false positives) is >= `fitness_target`
  /// and whose false-alarm rate is <= `max_false_alarm_rate`.
  kInmapRecallAtPrecision,
};
/// "f1", "f1-at-threshold", "recall-at-precision", "precision-at-recall", "ap",
/// "inmap-recall-at-precision".
const char* FitnessMetricName(FitnessMetric metric);
Result<FitnessMetric> ParseFitnessMetric(const std::string& name);

/// How the threshold is picked from the precision-recall curve.
enum class ThresholdObjective {
  kMaxF1,              ///< The point with the largest F1 (ties: the higher threshold).
  kRecallAtPrecision,  ///< The largest recall with precision >= required_precision (ties: the
                       ///< higher precision); if no point qualifies, an error.
  /// The largest in-map recall with precision >= required_precision, counting reports on
  /// not-in-map queries as false positives, and false-alarm rate <= max_false_alarm_rate
  /// (ties: the higher precision, then the higher threshold); if no point with in-map recall
  /// > 0 qualifies, an error.
  kInmapRecallAtPrecision,
};
/// "max-f1", "recall-at-precision", "inmap-recall-at-precision".
const char* ThresholdObjectiveName(ThresholdObjective objective);
Result<ThresholdObjective> ParseThresholdObjective(const std::string& name);

/// How the restarts' weight vectors become one.
enum class WeightCombine {
  kMean,  ///< Mean of the (max-normalised) runs: the paper.
  kBest,  ///< The (max-normalised) run with the highest fitness.
};
const char* WeightCombineName(WeightCombine combine);  ///< "mean", "best".
Result<WeightCombine> ParseWeightCombine(const std::string& name);

/// The fitness of outcomes by `metric` (target/threshold/false-alarm limit as in TuneOptions).
double Fitness(const std::vector<TuneOutcome>& outcomes, FitnessMetric metric, double target,
               double fixed_threshold, double max_false_alarm_rate = 0.02);

// ---------------------------------------------------------------------------------------------
// The tuner.

struct TuneOptions {
  /// The decision rule tuned: kPaper (fused-score threshold) or kCalibrated (confidence
  /// threshold; the problem needs its calibration and vote weights). Every candidate is scored
  /// under it, and the chosen threshold is that rule's.
  DecisionRule decision = DecisionRule::kPaper;
  GeneticOptions genetic;  ///< Weight search (genetic.threads is overridden by `threads`).
  WeightCombine combine = WeightCombine::kMean;  ///< How restarts combine (paper: mean).
  FitnessMetric fitness = FitnessMetric::kF1;    ///< Comparison of candidates in steps 1-2.
  double fitness_target = 0.9;      ///< Precision or recall target of the *-at-* metrics, (0, 1].
  double fitness_threshold = 0.16;  ///< t of kF1AtThreshold, [0, 1).
  int tolerance_frames = 5;         ///< Ground-truth tolerance, frames, >= 0 (paper 5).

  bool search_weights = true;  ///< false: keep initial.weights (step 1 skipped).
  /// Window during the weight search, 1 .. map::kMaxWindowQueries (as every window below). 1 = the
  /// paper (and the fast batched scorer); a larger window scores each candidate through ConeScorer
  /// at initial.v_min/v_max (slower).
  int weight_search_n_q = 1;
  /// v_min grid, each finite > 0 (v_max = 1/v_min); empty = skip (keep initial v_min/v_max).
  std::vector<double> v_min_values = {0.10, 0.15, 0.20, 0.25, 0.30, 0.35, 0.40,
                                      0.45, 0.50, 0.55, 0.60, 0.65, 0.70, 0.75};
  int sweep_n_q = 10;  ///< n_q during the v_min sweep, >= 1 (paper default 10); without an
                       ///< n_q sweep (n_q_min = 0) the sweep runs at initial.n_q instead.
  /// n_q sweep range, 1 <= n_q_min <= n_q_max <= map::kMaxWindowQueries (paper 3..79); n_q_min = 0
  /// skips the n_q sweep (keep initial.n_q). Under kCalibrated the sweep covers only the
  /// windows the problem's null sample serves (TuningProblem::calibration_n_q_min..max; up to
  /// 15 with the default sample): TuneResult::n_q_sweep_capped.
  int n_q_min = 3;
  int n_q_max = 79;
  int n_q_step = 1;  ///< >= 1.
  ThresholdObjective threshold_objective = ThresholdObjective::kMaxF1;
  double required_precision = 0.95;  ///< For kRecallAtPrecision, (0, 1].
  /// The in-map objectives (fitness and threshold kInmapRecallAtPrecision) consider only
  /// thresholds reporting at most this fraction of the not-in-map queries, [0, 1] (the
  /// off-route goal, docs/decision.md; 1 = no limit; walks without such queries: no limit).
  double max_false_alarm_rate = 0.02;
  bool choose_threshold = true;  ///< false: keep initial.threshold.

  /// Starting / fixed values for the steps that are skipped (weights in problem channel order;
  /// empty = all 1). n_q, v_max, threshold as the matcher's, but v_min > 0 (as a map stores
  /// it: the result is written there); initial.decision is
  /// ignored (`decision` rules). initial_threshold is the threshold of `decision` (fused score
  /// or confidence).
  ScoreParams initial;
  double initial_threshold = 0.16;

  int threads = 0;  ///< Workers, >= 0 (0 = all cores). Results do not depend on it.

  /// OK, or an InvalidArgument naming the bad field.
  Status Validate() const;
};

/// One point of a sweep.
struct SweepPoint {
  double v_min = 0.0, v_max = 0.0;
  int n_q = 0;
  double fitness = 0.0;  ///< By TuneOptions::fitness.
  double max_f1 = 0.0;   ///< Largest F1 over thresholds.
};

struct TuneResult {
  std::vector<std::string> channels;  ///< Problem channel order.
  std::string fitness_metric = "f1";  ///< FitnessMetricName of the fitness used.
  int weight_search_n_q = 1;          ///< Window used during the weight search.
  ScoreParams params;                 ///< Tuned weights, n_q, v_min, v_max.
  double threshold = 0.16;  ///< Tuned threshold of params.decision (fused t or confidence).
  GeneticSummary genetic;   ///< Empty runs if the weight search was skipped.
  std::vector<std::vector<double>> run_weights;  ///< Each run's max-normalised best vector.
  double weights_fitness = 0.0;       ///< Fitness of the combined weights at weight_search_n_q.
  std::vector<SweepPoint> v_sweep;    ///< In grid order.
  std::vector<SweepPoint> n_q_sweep;  ///< In increasing n_q.
  /// Calibrated decision: the last n_q swept, when the sweep stopped below
  /// TuneOptions::n_q_max because the matcher weighs longer windows against another null
  /// sample than the problem's (CheckCalibratedWindow: the default sample keeps windows up to
  /// 15 honest); 0 = not capped. The sweep also starts no lower than the problem's
  /// calibration_n_q_min.
  int n_q_sweep_capped = 0;
  std::vector<ThresholdMetrics> pr_curve;  ///< Of the final parameters on the training data.
  /// The point picked, over every training query (the figures mapmatch gives at it).
  ThresholdMetrics chosen;
  /// The same threshold over the steady state (SteadyStateOutcomes), where the threshold
  /// objective's limits (precision, false alarms) hold; chosen may miss them by a walk start.
  ThresholdMetrics chosen_steady_state;
  /// Of pr_curve, under the paper's recall (a wrong report is no miss): mapmatch's auc_pr, not
  /// the literature's AP (evaluation.h).
  double average_precision = 0.0;
  double seconds_weights = 0.0, seconds_sweeps = 0.0;  ///< Wall-clock time of the steps.

  /// The result as matcher parameters (weights keyed by channel; gnss radius of the problem):
  /// `threshold` goes to MatcherParams::threshold (paper rule) or confidence_threshold
  /// (calibrated, with decision_revision = kCalibratedDecisionRevision); the other rule's
  /// threshold (and the revision with a confidence threshold) is taken from `other`.
  map::MatcherParams ToMatcherParams(double gnss_radius_m,
                                     const map::MatcherParams& other = {}) const;
};

/// Runs steps 1-3 on `problem`. Deterministic for options.genetic.seed whatever the thread
/// count. Fails on invalid options/problem, a problem without ground truth, or cancellation.
Result<TuneResult> Tune(const TuningProblem& problem, const TuneOptions& options,
                        const TuneProgress& progress = {});

// ---------------------------------------------------------------------------------------------
// Evaluation of a parameter set (honest train/test comparison).

struct EvaluationSummary {
  std::string label;  ///< e.g. "paper defaults", "tuned".
  ScoreParams params;
  std::vector<std::string> channels;  ///< The problem's channels, the order of params.weights.
  double threshold = 0.16;
  ThresholdMetrics at_threshold;  ///< At `threshold`.
  double max_f1 = 0.0;            ///< Best F1 over thresholds (optimistic: t chosen on test).
  double average_precision = 0.0;
  double recall_at_full_precision = 0.0;  ///< Largest recall with precision 1 (0 if none).
  int64_t num_queries = 0;
};

/// Scores `problem` with params/threshold through ConeScorer (ScoreWithCone: under
/// params.decision, `threshold` being that rule's) and summarises.
Result<EvaluationSummary> EvaluateParams(const TuningProblem& problem, const ScoreParams& params,
                                         double threshold, int tolerance_frames,
                                         const std::string& label);

/// Score parameters from matcher parameters, in `channels` order (a channel without a weight
/// gets PaperWeight, else 1), decision kPaper. The paper defaults: PaperDefaults(channels).
ScoreParams ScoreParamsFromMatcher(const map::MatcherParams& params,
                                   const std::vector<std::string>& channels);
map::MatcherParams PaperDefaults(const std::vector<std::string>& channels);

// ---------------------------------------------------------------------------------------------
// Output: JSON, pictures.

nlohmann::json TuneResultToJson(const TuneResult& result);
nlohmann::json EvaluationToJson(const EvaluationSummary& summary);
nlohmann::json ThresholdMetricsToJson(const ThresholdMetrics& m);

/// Writes the pictures of a tuning run into directory `dir` (created if missing): f1_vs_vmin.png,
/// f1_vs_nq.png, pr_curve.png (the chosen point marked), weights.png (bar chart; paper weights
/// beside, scaled to the same maximum, for channels the paper has). Sweeps that were skipped
/// give no picture. Returns the names written, in that order. All the pictures appear together
/// or none does (map::AtomicOutputBatch: a failure leaves the folder's earlier pictures as they
/// were). Errors name the file.
Result<std::vector<std::string>> WriteTunePlots(const TuneResult& result, const std::string& dir);

}  // namespace mpr::match
