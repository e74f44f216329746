// Precision, recall and F1 from counts, and the threshold sweep behind every precision-recall
// curve: the one implementation that the evaluation (evaluation.h) and the tuner (tuning.h)
// share, so that both report the same figures for the same walk.
//
// Counting (algorithm.md section 4): a reported frame accepted by the ground truth is a TP; a
// reported frame outside the set, or any report on a not-in-map query, is an FP; no report on
// an in-map query is an FN; no report on a not-in-map query is a TN.
//
// The 0/0 rule (the only one): precision = TP / (TP + FP) is 1 when nothing is reported (no
// false report was made); recall = TP / (TP + FN) (the paper's: an in-map query with a wrong
// report is in neither term) is, when TP + FN = 0, 1 if no query is in the map (nothing to
// find) and 0 otherwise (every in-map query got a wrong report); F1 = 2 P R / (P + R) is 0
// when P + R = 0. Ratios of the off-route figures (false_alarm_rate, inmap_precision,
// inmap_recall) are NaN when their denominator is 0 (evaluation.h).
//
// Pure functions; thread-safe.
#pragma once

#include <cstdint>
#include <vector>

namespace mpr::match {

/// TP / (TP + FP); 1 when TP + FP = 0.
double PrecisionOf(int64_t tp, int64_t fp);
/// TP / (TP + FN); when TP + FN = 0: 1 if num_in_map = 0, else 0.
double RecallOf(int64_t tp, int64_t fn, int64_t num_in_map);
/// 2 P R / (P + R); 0 when P + R = 0.
double F1Of(double precision, double recall);
/// num / den, NaN when den = 0.
double RatioOrNaN(int64_t num, int64_t den);

/// One query as the threshold sweep sees it.
struct SweepQuery {
  /// The value the decision thresholds (fused score or confidence). The query is a candidate
  /// of the sweep iff `has_best` and score > 0 (a decision "value > t" with t >= 0 can report
  /// nothing else).
  double score = 0.0;
  /// A place is told (some frame has votes): the matcher's best_frame (j*, or under the
  /// calibrated decision possibly the frame before it, ConeScorer::ReportedPlace).
  bool has_best = false;
  bool accepted = false;     ///< The place told is accepted by the ground truth.
  bool in_map = false;       ///< The ground truth is non-empty.
  int64_t error_frames = 0;  ///< |place told - nearest true index| (in-map candidates).
};

/// The counts after reporting every candidate with score >= min_score.
struct SweepStep {
  double min_score = 0.0;   ///< s, a distinct candidate score.
  double next_score = 0.0;  ///< The next lower distinct candidate score, 0 below the lowest.
  int64_t tp = 0;
  int64_t fp = 0;               ///< Wrong in-map reports and false alarms.
  int64_t false_alarms = 0;     ///< Reports on not-in-map queries.
  int64_t reported_in_map = 0;  ///< Reports on in-map queries (TP + wrong in-map reports).
  int64_t error_sum = 0;        ///< Sum of error_frames over the in-map reports.
};

/// The sweep over the threshold: one step per distinct candidate score, in decreasing score
/// (so TP, FP and every count are non-decreasing along it). `order` is scratch space (reused
/// to keep repeated calls free of allocations); `steps` is overwritten.
void SweepThreshold(const std::vector<SweepQuery>& queries, std::vector<uint32_t>* order,
                    std::vector<SweepStep>* steps);

/// A threshold t that reports exactly the step's candidates under the rule score > t: halfway
/// between min_score and next_score, so a t printed with a few digits still separates the two
/// (adjacent doubles: next_score itself).
double SeparatingThreshold(const SweepStep& step);

/// Step-wise area under a precision-recall curve (average precision without interpolation):
/// sum over points, in curve order, of (R_k - R_{k-1}) * P_k, starting from R_0 = `start_recall`.
class AveragePrecisionSum {
 public:
  explicit AveragePrecisionSum(double start_recall = 0.0) : prev_recall_(start_recall) {}
  void Add(double recall, double precision) {
    sum_ += (recall - prev_recall_) * precision;
    prev_recall_ = recall;
  }
  double value() const { return sum_; }

 private:
  double prev_recall_;
  double sum_ = 0.0;
};

}  // namespace mpr::match
