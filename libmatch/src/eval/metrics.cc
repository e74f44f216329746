#include "mpr/match/eval/metrics.h"

#include <algorithm>
#include <limits>

namespace mpr::match {

double PrecisionOf(int64_t tp, int64_t fp) {
  return tp + fp > 0 ? static_cast<double>(tp) / static_cast<double>(tp + fp) : 1.0;
}

double RecallOf(int64_t tp, int64_t fn, int64_t num_in_map) {
  if (tp + fn > 0) return static_cast<double>(tp) / static_cast<double>(tp + fn);
  return num_in_map == 0 ? 1.0 : 0.0;
}

double F1Of(double precision, double recall) {
  const double s = precision + recall;
  return s > 0 ? 2.0 * precision * recall / s : 0.0;
}

double RatioOrNaN(int64_t num, int64_t den) {
  return den > 0 ? static_cast<double>(num) / static_cast<double>(den)
                 : std::numeric_limits<double>::quiet_NaN();
}

double SeparatingThreshold(const SweepStep& step) {
  const double t = step.next_score + (step.min_score - step.next_score) / 2;
  return t < step.min_score ? t : step.next_score;
}

void SweepThreshold(const std::vector<SweepQuery>& queries, std::vector<uint32_t>* order,
                    std::vector<SweepStep>* steps) {
  order->clear();
  for (size_t q = 0; q < queries.size(); ++q) {
    if (queries[q].has_best && queries[q].score > 0) order->push_back(static_cast<uint32_t>(q));
  }
  std::sort(order->begin(), order->end(), [&](uint32_t a, uint32_t b) {
    return queries[a].score != queries[b].score ? queries[a].score > queries[b].score : a < b;
  });
  steps->clear();
  SweepStep m;
  for (size_t i = 0; i < order->size();) {
    const double s = queries[(*order)[i]].score;
    for (; i < order->size() && queries[(*order)[i]].score == s; ++i) {
      const SweepQuery& q = queries[(*order)[i]];
      if (q.accepted) {
        ++m.tp;
      } else {
        ++m.fp;
      }
      if (q.in_map) {
        ++m.reported_in_map;
        m.error_sum += q.error_frames;
      } else {
        ++m.false_alarms;
      }
    }
    m.min_score = s;
    m.next_score = i < order->size() ? queries[(*order)[i]].score : 0.0;
    steps->push_back(m);
  }
}

}  // namespace mpr::match
