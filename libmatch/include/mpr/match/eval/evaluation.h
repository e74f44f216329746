// Evaluation of a query traversal's results against ground truth (algorithm.md section 4;
// Cheng et al. 2019, Section 4.1).
//
// Definitions (every count is over queries 0..n-1; P = number of in-map queries, i.e. with a
// non-empty ground-truth set):
//  - A reported frame accepted by the ground truth (true index +- tolerance) is a TP; a
//    reported frame outside the set, or for an empty set, is an FP; no report for a non-empty
//    set is an FN; no report for an empty set is a TN.
//  - precision = TP / (TP + FP), defined as 1 when nothing was reported (no false report was
//    made); recall = TP / (TP + FN) as the paper defines it (an in-map query with a wrong report
//    is an FP, not an FN, so it is in neither term), defined when TP + FN = 0 as 1 if P = 0
//    (nothing to find) and 0 otherwise (every in-map query got a wrong report);
//    F1 = 2 P R / (P + R), 0 when P + R = 0. These rates, their 0/0 rule and the threshold
//    sweep of the PR curve are metrics.h, which the tuner (mpr/match/tune/tuning.h) uses too.
//  - mean_error = mean of |reported - nearest listed true index| (GroundTruth::Distance) over
//    reported queries with a non-empty set (TPs and the FPs of in-map queries); NaN if none.
//  - recall@K: the fraction of in-map queries whose first K answers contain an accepted frame,
//    whatever the threshold: the place told (MatchResult::best_frame), then the frames by fused
//    score (MatchResult::top, (score desc, frame asc), only frames with score > 0) without it,
//    so recall@1 is whether the place told is right (under the paper's rule the place told is
//    top[0]). NaN when P = 0. Requires MatcherOptions::top_k >= K.
//  - PR curve over the threshold: every query with a place told (best_frame, score > 0) is a
//    candidate, correct iff that place is accepted. For each distinct candidate score s, in
//    decreasing order, the operating point "report every query with score >= s" (the
//    matcher's rule score > t for any t in [s_next, s), s_next = the next lower distinct score
//    or 0; PrPoint::threshold is that t = s_next), with precision and recall as above (FN =
//    in-map queries not reported
//    at that point). Queries without candidates are never reported. Lowering the threshold
//    only adds reports, so TP grows and FN shrinks: recall is non-decreasing along the curve.
//  - auc_pr: step-wise area, sum_k (R_k - R_{k-1}) * P_k over the points in curve order with
//    R_0 = 0 (average precision; no interpolation, recall beyond the last point adds nothing).
//    NaN when P = 0.
//  - recall_at_100p: the largest R_k over points with FP_k = 0; 0 if there is none; NaN when
//    P = 0.
//  - Off-route safety: false_alarm_rate = reports on not-in-map queries / not-in-map queries
//    (NaN without such queries); inmap_precision = correct reports / reports on in-map
//    queries; inmap_recall = correct reports / in-map queries (NaN when the denominators are 0).
//    frames_to_not_in_map / frames_to_relocalise: per transition of the ground truth (leaving /
//    rejoining the map: a query whose in-map flag differs from the query before it, so a walk's
//    first run is none), the queries of the new run before its first unreported / first
//    correct one (0 = at once); a run that ends first counts its whole length, flagged as
//    censored (printed "N+"). With a ground truth widened by a tolerance, rejoining begins at
//    the first query the widened set accepts, up to the tolerance before the first mapped place.
//  - Hindsight: hindsight_inmap_recall is the largest in-map recall of any operating point of
//    the curve (any threshold) whose false-alarm rate is <= goal_max_false_alarm_rate and whose
//    in-map precision (TP / reports on in-map queries) is >= goal_min_inmap_precision; 0 when no
//    point meets both (reporting nothing is always safe), NaN when P = 0. hindsight_threshold
//    is a matcher threshold giving it, halfway between that point's lowest reported score and
//    the next lower candidate score (0 below the lowest; NaN when the recall is 0). The
//    threshold is chosen with this walk's own ground truth, so no decision can promise more on
//    this walk from these scores: it separates what the score ranks from what the decision's
//    fixed threshold keeps (a walk without not-in-map queries has no false-alarm limit).
//  - The literature's counting (VPR-Bench, Lowry et al. 2016) beside the paper's: a wrong report
//    on an in-map query is an FP *and* a miss, so lit_recall = TP / P (= inmap_recall),
//    lit_f1 from lit_precision (= precision) and lit_recall, lit_average_precision and
//    lit_recall_at_100p over the same curve with recall = TP / P.
//  - QueryOutcome::score is the value the matcher's decision thresholds: the fused score
//    under the paper's rule, the confidence under the calibrated one; the curve sweeps it.
// Pure functions; thread-safe.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "mpr/map/core/status.h"
#include "mpr/map/import/ground_truth.h"
#include "mpr/match/matcher/matcher.h"

namespace mpr::match {

/// One query's outcome, as evaluated.
struct QueryOutcome {
  bool reported = false;  ///< The matcher reported a frame (status kMatched).
  /// The place told (MatchResult::best_frame; the reported frame when reported); -1 = no
  /// candidate.
  int64_t best_frame = -1;
  double score = 0.0;  ///< The value the decision thresholds; 0 when best_frame == -1.
  /// The first answers: best_frame, then the top frames by fused score without it (as many as
  /// MatchResult::top holds).
  std::vector<int64_t> top;
};

/// The outcome of a MatchResult (errors and kNoCandidates: not reported, no candidate).
QueryOutcome OutcomeOf(const MatchResult& result);

enum class QueryClass { kTruePositive, kFalsePositive, kFalseNegative, kTrueNegative };
/// "tp", "fp", "fn", "tn".
const char* QueryClassName(QueryClass c);

/// A query's outcome in the off-route counting, from its ground truth (in map or not) and its
/// class at the matcher's threshold: "correct" (reported at an accepted frame), "wrong_place"
/// (an in-map query reported elsewhere), "missed" (an in-map query not reported),
/// "false_alarm" (a not-in-map query reported), "correct_rejection" (a not-in-map query not
/// reported). A not-in-map query has no true positive; such a pair gives "?".
const char* OffRouteOutcomeName(bool in_map, QueryClass c);

struct EvaluationOptions {
  int tolerance = 5;  ///< Accepted frames: true index +- tolerance, frames, >= 0 (paper 5).
  /// K values of recall@K, each >= 1 (1 and 5 are always reported as recall_at_1/_5).
  std::vector<int> recall_at = {1, 5};
  /// Goals of the hindsight figure: false-alarm rate at most this, in [0, 1].
  double goal_max_false_alarm_rate = 0.02;
  /// ... and in-map precision at least this, in [0, 1].
  double goal_min_inmap_precision = 0.98;

  Status Validate() const;
};

/// One point of the precision-recall curve.
struct PrPoint {
  double min_score = 0.0;  ///< s: queries with score >= s are reported.
  double threshold = 0.0;  ///< A matcher threshold t giving this point (t = s_next, see top).
  int64_t tp = 0;
  int64_t fp = 0;
  double precision = 1.0;
  double recall = 0.0;
  double lit_recall = 0.0;   ///< TP / P (literature counting).
  int64_t false_alarms = 0;  ///< Reports on not-in-map queries at this point.
};

/// Frames from a ground-truth transition until the matcher's answer changed accordingly.
struct TransitionDelay {
  int64_t frames = 0;
  bool censored = false;  ///< The run ended first (frames = its length).
};

/// The evaluation summary.
struct Evaluation {
  int tolerance = 5;
  int64_t num_queries = 0;
  int64_t num_in_map = 0;  ///< P.
  int64_t tp = 0, fp = 0, fn = 0, tn = 0;
  double precision = 1.0;
  double recall = 1.0;
  double f1 = 0.0;
  double mean_error = 0.0;        ///< Frames; NaN when no reported in-map query.
  int64_t num_error_samples = 0;  ///< Queries averaged into mean_error.
  double recall_at_1 = 0.0;
  double recall_at_5 = 0.0;
  std::vector<std::pair<int, double>> recall_at_k;  ///< (K, recall@K) per EvaluationOptions.
  std::vector<PrPoint> pr_curve;  ///< In decreasing min_score (increasing recall) order.
  double auc_pr = 0.0;
  double recall_at_100p = 0.0;
  std::vector<QueryClass> classes;  ///< Per query, at the matcher's own threshold.

  int64_t num_not_in_map = 0;
  int64_t false_alarms = 0;
  double false_alarm_rate = map::kNaN;
  double inmap_precision = map::kNaN;
  double inmap_recall = map::kNaN;
  double lit_precision = 1.0;
  double lit_recall = map::kNaN;
  double lit_f1 = map::kNaN;
  double lit_average_precision = map::kNaN;
  double lit_recall_at_100p = map::kNaN;
  std::vector<TransitionDelay> frames_to_not_in_map;
  std::vector<TransitionDelay> frames_to_relocalise;
  double goal_max_false_alarm_rate = 0.02;  ///< The options' goals, echoed.
  double goal_min_inmap_precision = 0.98;
  double hindsight_inmap_recall = map::kNaN;  ///< See the definitions at the top.
  double hindsight_threshold = map::kNaN;
};

/// Evaluates `outcomes` (one per query, in query order) against `gt`. Errors: the counts
/// differ (naming both), invalid options.
Result<Evaluation> Evaluate(const std::vector<QueryOutcome>& outcomes, const map::GroundTruth& gt,
                            const EvaluationOptions& options = {});
/// Convenience: Evaluate(OutcomeOf(r) for r in results).
Result<Evaluation> Evaluate(const std::vector<MatchResult>& results, const map::GroundTruth& gt,
                            const EvaluationOptions& options = {});

/// JSON object with precision, recall, f1, mean_error (null if NaN), tp, fp, fn, tn,
/// recall_at_1, recall_at_5, recall_at (object "K" -> value), auc_pr, recall_at_100p,
/// num_queries, num_in_map, the off-route figures, "literature", "hindsight" (object:
/// inmap_recall, threshold, max_false_alarm_rate, min_inmap_precision), tolerance, and the
/// pr_curve if `with_curve`.
nlohmann::json EvaluationToJson(const Evaluation& e, bool with_curve = false);

}  // namespace mpr::match
