#include "mpr/match/eval/evaluation.h"

#include <algorithm>
#include <cmath>
#include <numeric>

#include "mpr/map/core/enum_names.h"
#include "mpr/map/core/text_format.h"
#include "mpr/match/eval/metrics.h"

namespace mpr::match {
namespace {

using map::NumOrNull;

bool AnyAccepted(const map::GroundTruth& gt, size_t q, const std::vector<int64_t>& top, int k,
                 int tolerance) {
  const size_t n = std::min<size_t>(top.size(), static_cast<size_t>(k));
  for (size_t r = 0; r < n; ++r) {
    if (gt.Accepts(q, top[r], tolerance)) return true;
  }
  return false;
}

}  // namespace

QueryOutcome OutcomeOf(const MatchResult& r) {
  QueryOutcome o;
  if (r.status == MatchStatus::kError || r.status == MatchStatus::kNoCandidates) return o;
  o.reported = r.status == MatchStatus::kMatched;
  o.best_frame = r.best_frame;
  // The value the decision thresholds: the confidence (calibrated) or the fused score (paper).
  const double value = r.decision == DecisionRule::kCalibrated ? r.confidence : r.score;
  o.score = r.best_frame >= 0 && std::isfinite(value) ? value : 0.0;
  // The place told first (the window's winner, top[0], unless the place lies a frame behind
  // it), then the window's ranking.
  o.top.reserve(r.top.size());
  if (r.best_frame >= 0 && !r.top.empty()) o.top.push_back(r.best_frame);
  for (const ScoredFrame& f : r.top) {
    if (o.top.size() == r.top.size()) break;
    if (f.frame != r.best_frame) o.top.push_back(f.frame);
  }
  return o;
}

const char* QueryClassName(QueryClass c) {
  static constexpr map::EnumName<QueryClass> kNames[] = {{QueryClass::kTruePositive, "tp"},
                                                         {QueryClass::kFalsePositive, "fp"},
                                                         {QueryClass::kFalseNegative, "fn"},
                                                         {QueryClass::kTrueNegative, "tn"}};
  return map::NameOf(kNames, c, "?");
}

const char* OffRouteOutcomeName(bool in_map, QueryClass c) {
  switch (c) {
    case QueryClass::kTruePositive:
      return in_map ? "correct" : "?";
    case QueryClass::kFalsePositive:
      return in_map ? "wrong_place" : "false_alarm";
    case QueryClass::kFalseNegative:
      return in_map ? "missed" : "?";
    case QueryClass::kTrueNegative:
      return in_map ? "?" : "correct_rejection";
  }
  return "?";
}

Status EvaluationOptions::Validate() const {
  if (tolerance < 0) {
    return Status::InvalidArgument("tolerance = " + std::to_string(tolerance) + " must be >= 0");
  }
  for (size_t i = 0; i < recall_at.size(); ++i) {
    if (recall_at[i] < 1) {
      return Status::InvalidArgument("recall_at[" + std::to_string(i) +
                                     "] = " + std::to_string(recall_at[i]) + " must be >= 1");
    }
  }
  for (const auto& [name, v] :
       {std::pair<const char*, double>{"goal_max_false_alarm_rate", goal_max_false_alarm_rate},
        {"goal_min_inmap_precision", goal_min_inmap_precision}}) {
    if (!(v >= 0.0 && v <= 1.0)) {
      return Status::InvalidArgument(std::string(name) + " = " + map::Num(v) +
                                     " must be in [0, 1]");
    }
  }
  return Status::Ok();
}

Result<Evaluation> Evaluate(const std::vector<QueryOutcome>& outcomes, const map::GroundTruth& gt,
                            const EvaluationOptions& options) {
  MPR_RETURN_IF_ERROR(options.Validate());
  if (outcomes.size() != gt.num_queries()) {
    return Status::Mismatch("evaluation: " + std::to_string(outcomes.size()) +
                            " query results but the ground truth has " +
                            std::to_string(gt.num_queries()) + " queries");
  }
  const int tol = options.tolerance;
  Evaluation e;
  e.tolerance = tol;
  e.num_queries = static_cast<int64_t>(outcomes.size());
  double error_sum = 0;
  for (size_t q = 0; q < outcomes.size(); ++q) {
    const QueryOutcome& o = outcomes[q];
    const bool in_map = gt.InMap(q);
    e.num_in_map += in_map ? 1 : 0;
    const bool reported = o.reported && o.best_frame >= 0;
    QueryClass c;
    if (reported) {
      c = gt.Accepts(q, o.best_frame, tol) ? QueryClass::kTruePositive : QueryClass::kFalsePositive;
      if (in_map) {
        error_sum += static_cast<double>(gt.Distance(q, o.best_frame));
        ++e.num_error_samples;
      }
    } else {
      c = in_map ? QueryClass::kFalseNegative : QueryClass::kTrueNegative;
    }
    e.classes.push_back(c);
    e.tp += c == QueryClass::kTruePositive;
    e.fp += c == QueryClass::kFalsePositive;
    e.fn += c == QueryClass::kFalseNegative;
    e.tn += c == QueryClass::kTrueNegative;
  }
  e.precision = PrecisionOf(e.tp, e.fp);
  e.recall = RecallOf(e.tp, e.fn, e.num_in_map);
  e.f1 = F1Of(e.precision, e.recall);
  e.mean_error = e.num_error_samples > 0 ? error_sum / e.num_error_samples : map::kNaN;

  // Off-route safety and the literature's counting (a wrong report on an in-map query is an FP
  // and a miss).
  int64_t reported_in_map = 0, false_alarms = 0;
  for (size_t q = 0; q < outcomes.size(); ++q) {
    const bool reported = outcomes[q].reported && outcomes[q].best_frame >= 0;
    if (!reported) continue;
    if (gt.InMap(q)) {
      ++reported_in_map;
    } else {
      ++false_alarms;
    }
  }
  e.num_not_in_map = e.num_queries - e.num_in_map;
  e.false_alarms = false_alarms;
  e.false_alarm_rate = RatioOrNaN(false_alarms, e.num_not_in_map);
  e.inmap_precision = RatioOrNaN(e.tp, reported_in_map);
  e.inmap_recall = RatioOrNaN(e.tp, e.num_in_map);
  e.lit_precision = PrecisionOf(e.tp, e.fp);
  e.lit_recall = RatioOrNaN(e.tp, e.num_in_map);
  // F1 = 0 when P + R = 0 (metrics.h), as the paper's F1; NaN only without in-map queries.
  e.lit_f1 = std::isfinite(e.lit_recall) ? F1Of(e.lit_precision, e.lit_recall) : map::kNaN;
  // Frames from leaving the map (first query of a run of not-in-map queries) until the first
  // query that is not reported, and from rejoining it until the first correct report: the
  // queries of the run before the answering one (0 = answered at once). A run that ends before
  // the answer comes counts its whole length (censored) and is flagged. A walk's first run is
  // no transition (a walk that starts off the map never left it).
  for (size_t q = 1; q < outcomes.size(); ++q) {
    const bool in_map = gt.InMap(q);
    if (in_map == gt.InMap(q - 1)) continue;
    int64_t frames = 0;
    bool answered = false;
    for (size_t k = q; k < outcomes.size() && gt.InMap(k) == in_map; ++k, ++frames) {
      const bool reported = outcomes[k].reported && outcomes[k].best_frame >= 0;
      if (in_map ? (reported && gt.Accepts(k, outcomes[k].best_frame, tol)) : !reported) {
        answered = true;
        break;
      }
    }
    (in_map ? e.frames_to_relocalise : e.frames_to_not_in_map).push_back({frames, !answered});
  }

  // recall@K.
  std::vector<int> ks = options.recall_at;
  for (int k : {1, 5}) {
    if (std::find(ks.begin(), ks.end(), k) == ks.end()) ks.push_back(k);
  }
  std::sort(ks.begin(), ks.end());
  for (int k : ks) {
    double value = map::kNaN;
    if (e.num_in_map > 0) {
      int64_t hit = 0;
      for (size_t q = 0; q < outcomes.size(); ++q) {
        if (gt.InMap(q) && AnyAccepted(gt, q, outcomes[q].top, k, tol)) ++hit;
      }
      value = static_cast<double>(hit) / e.num_in_map;
    }
    if (k == 1) e.recall_at_1 = value;
    if (k == 5) e.recall_at_5 = value;
    if (std::find(options.recall_at.begin(), options.recall_at.end(), k) !=
        options.recall_at.end()) {
      e.recall_at_k.emplace_back(k, value);
    }
  }

  // PR curve over the threshold (metrics.h: the sweep the tuner uses too).
  std::vector<SweepQuery> sweep(outcomes.size());
  for (size_t q = 0; q < outcomes.size(); ++q) {
    SweepQuery& s = sweep[q];
    s.score = outcomes[q].score;
    s.has_best = outcomes[q].best_frame >= 0;
    s.in_map = gt.InMap(q);
    s.accepted = s.has_best && gt.Accepts(q, outcomes[q].best_frame, tol);
  }
  std::vector<uint32_t> order;
  std::vector<SweepStep> steps;
  SweepThreshold(sweep, &order, &steps);
  for (const SweepStep& st : steps) {
    PrPoint p;
    p.min_score = st.min_score;
    p.threshold = st.next_score;
    p.tp = st.tp;
    p.fp = st.fp;
    p.precision = PrecisionOf(st.tp, st.fp);
    p.recall = RecallOf(st.tp, e.num_in_map - st.reported_in_map, e.num_in_map);
    p.lit_recall = RatioOrNaN(st.tp, e.num_in_map);
    p.false_alarms = st.false_alarms;
    e.pr_curve.push_back(p);
  }
  if (e.num_in_map == 0) {
    e.auc_pr = map::kNaN;
    e.recall_at_100p = map::kNaN;
    e.lit_average_precision = map::kNaN;
    e.lit_recall_at_100p = map::kNaN;
  } else {
    AveragePrecisionSum ap, lit_ap;
    e.recall_at_100p = 0;
    e.lit_recall_at_100p = 0;
    for (const PrPoint& p : e.pr_curve) {
      ap.Add(p.recall, p.precision);
      lit_ap.Add(p.lit_recall, p.precision);
      if (p.fp == 0) {
        e.recall_at_100p = std::max(e.recall_at_100p, p.recall);
        e.lit_recall_at_100p = std::max(e.lit_recall_at_100p, p.lit_recall);
      }
    }
    e.auc_pr = ap.value();
    e.lit_average_precision = lit_ap.value();
  }
  // The best threshold with hindsight under the goals. Counts, not rates, are compared (a
  // rate of exactly the goal passes; FA <= rate * off-route queries, TP >= p * reports).
  e.goal_max_false_alarm_rate = options.goal_max_false_alarm_rate;
  e.goal_min_inmap_precision = options.goal_min_inmap_precision;
  if (e.num_in_map > 0) {
    e.hindsight_inmap_recall = 0.0;
    for (const SweepStep& st : steps) {
      const bool safe = e.num_not_in_map == 0 || static_cast<double>(st.false_alarms) <=
                                                     options.goal_max_false_alarm_rate *
                                                         static_cast<double>(e.num_not_in_map);
      const bool precise =
          static_cast<double>(st.tp) >=
          options.goal_min_inmap_precision * static_cast<double>(st.reported_in_map);
      const double recall = static_cast<double>(st.tp) / static_cast<double>(e.num_in_map);
      if (safe && precise && st.tp > 0 && recall > e.hindsight_inmap_recall) {
        e.hindsight_inmap_recall = recall;
        // Not next_score itself: printed rounded down, it would let its query back in.
        e.hindsight_threshold = SeparatingThreshold(st);
      }
    }
  }
  return e;
}

Result<Evaluation> Evaluate(const std::vector<MatchResult>& results, const map::GroundTruth& gt,
                            const EvaluationOptions& options) {
  std::vector<QueryOutcome> outcomes;
  outcomes.reserve(results.size());
  for (const MatchResult& r : results) outcomes.push_back(OutcomeOf(r));
  return Evaluate(outcomes, gt, options);
}

nlohmann::json EvaluationToJson(const Evaluation& e, bool with_curve) {
  nlohmann::json j;
  j["precision"] = e.precision;
  j["recall"] = e.recall;
  j["f1"] = e.f1;
  j["mean_error"] = NumOrNull(e.mean_error);
  j["num_error_samples"] = e.num_error_samples;
  j["tp"] = e.tp;
  j["fp"] = e.fp;
  j["fn"] = e.fn;
  j["tn"] = e.tn;
  j["recall_at_1"] = NumOrNull(e.recall_at_1);
  j["recall_at_5"] = NumOrNull(e.recall_at_5);
  nlohmann::json rk = nlohmann::json::object();
  for (const auto& [k, v] : e.recall_at_k) rk[std::to_string(k)] = NumOrNull(v);
  j["recall_at"] = rk;
  j["auc_pr"] = NumOrNull(e.auc_pr);
  j["recall_at_100p"] = NumOrNull(e.recall_at_100p);
  j["num_queries"] = e.num_queries;
  j["num_in_map"] = e.num_in_map;
  j["num_not_in_map"] = e.num_not_in_map;
  j["false_alarms"] = e.false_alarms;
  j["false_alarm_rate"] = NumOrNull(e.false_alarm_rate);
  j["inmap_precision"] = NumOrNull(e.inmap_precision);
  j["inmap_recall"] = NumOrNull(e.inmap_recall);
  nlohmann::json lit;
  lit["precision"] = e.lit_precision;
  lit["recall"] = NumOrNull(e.lit_recall);
  lit["f1"] = NumOrNull(e.lit_f1);
  lit["average_precision"] = NumOrNull(e.lit_average_precision);
  lit["recall_at_100p"] = NumOrNull(e.lit_recall_at_100p);
  lit["recall_at"] = rk;
  j["literature"] = lit;
  j["hindsight"] = {{"inmap_recall", NumOrNull(e.hindsight_inmap_recall)},
                    {"threshold", NumOrNull(e.hindsight_threshold)},
                    {"max_false_alarm_rate", e.goal_max_false_alarm_rate},
                    {"min_inmap_precision", e.goal_min_inmap_precision}};
  auto delays = [](const std::vector<TransitionDelay>& v) {
    nlohmann::json a = nlohmann::json::array();
    for (const TransitionDelay& d : v)
      a.push_back({{"frames", d.frames}, {"censored", d.censored}});
    return a;
  };
  j["frames_to_not_in_map"] = delays(e.frames_to_not_in_map);
  j["frames_to_relocalise"] = delays(e.frames_to_relocalise);
  j["tolerance"] = e.tolerance;
  if (with_curve) {
    nlohmann::json c = nlohmann::json::array();
    for (const PrPoint& p : e.pr_curve) {
      c.push_back({{"min_score", p.min_score},
                   {"threshold", p.threshold},
                   {"tp", p.tp},
                   {"fp", p.fp},
                   {"precision", p.precision},
                   {"recall", p.recall}});
    }
    j["pr_curve"] = c;
  }
  return j;
}

}  // namespace mpr::match
