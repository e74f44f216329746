// Tuning: the batched n_q = 1 scorer against ConeScorer (bit for bit), ConeScorer-based scoring
// against the dense formula, the precision-recall curve against brute-force thresholds, the
// search on a constructed problem (a useless channel gets a near-zero weight), the sweeps'
// ranges, determinism across thread counts, parameter files and map write-back read by the
// matcher's option resolution.
#include "mpr/match/tune/tuning.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <functional>
#include <limits>
#include <map>
#include <random>
#include <sstream>

#include <catch2/catch.hpp>
#include <nlohmann/json.hpp>

#include "common/test_support.h"
#include "match/tune/tune_test_maps.h"
#include "mpr/map/core/file_util.h"
#include "mpr/map/core/geodesy.h"
#include "mpr/map/reader/map_reader.h"
#include "mpr/map/writer/map_writer.h"
#include "mpr/match/descriptors/preprocess.h"
#include "mpr/match/tune/params_file.h"

namespace mpr::match {
namespace {

// A random problem: `traversals` walks of `queries` queries over a map of the given segments;
// best matches follow the true frame with probability `p_good` per channel, else are random
// or (probability p_none) absent.
TuningProblem RandomProblem(std::mt19937_64& rng, int channels, std::vector<int64_t> segments,
                            int traversals, int queries, double p_good, double p_none) {
  TuningProblem p;
  for (int c = 0; c < channels; ++c) p.channels.push_back("gist/color" + std::to_string(c));
  p.segment_starts.clear();
  int64_t n = 0;
  for (int64_t s : segments) {
    p.segment_starts.push_back(n);
    n += s;
  }
  p.num_frames = n;
  std::uniform_real_distribution<double> u(0, 1);
  std::uniform_int_distribution<int64_t> frame(0, n - 1);
  for (int t = 0; t < traversals; ++t) {
    QueryMatches q;
    q.name = "walk" + std::to_string(t);
    for (int i = 0; i < queries; ++i) {
      const int64_t truth = std::min<int64_t>(n - 1, i * n / queries);
      const bool in_map = u(rng) < 0.85;
      q.ground_truth.true_db.push_back(in_map ? std::vector<int64_t>{truth}
                                              : std::vector<int64_t>{});
      std::vector<int64_t> b(channels);
      for (int c = 0; c < channels; ++c) {
        const double r = u(rng);
        b[c] = r < p_none ? kNoMatch : (r < p_none + p_good ? truth : frame(rng));
      }
      q.best.push_back(b);
    }
    p.queries.push_back(std::move(q));
  }
  return p;
}

// The dense formula of algorithm.md section 3, straight from the definition.
std::vector<TuneOutcome> DenseOutcomes(const TuningProblem& p, const ScoreParams& s, int tol) {
  std::vector<TuneOutcome> out;
  auto seg_of = [&](int64_t j) {
    int64_t s_ = 0;
    while (s_ + 1 < static_cast<int64_t>(p.segment_starts.size()) && p.segment_starts[s_ + 1] <= j)
      ++s_;
    return s_;
  };
  double wsum = 0;
  for (double w : s.weights) wsum += w;
  for (const auto& q : p.queries) {
    for (int64_t i = 0; i < static_cast<int64_t>(q.best.size()); ++i) {
      const int64_t k0 = std::max<int64_t>(0, i - s.n_q + 1);
      const double w = static_cast<double>(i - k0 + 1);
      int64_t best = kNoMatch;
      double best_score = 0;
      for (int64_t j = 0; j < p.num_frames; ++j) {
        double num = 0;
        for (size_t c = 0; c < p.channels.size(); ++c) {
          int64_t count = 0;
          for (int64_t k = k0; k <= i; ++k) {
            const int64_t b = q.best[k][c];
            if (b != kNoMatch && seg_of(b) == seg_of(j) &&
                ConeContains(j, b, i - k, s.v_min, s.v_max)) {
              ++count;
            }
          }
          num += s.weights[c] * (static_cast<double>(count) / w);
        }
        const double score = num / wsum;
        if (score > 0 && score > best_score) {
          best_score = score;
          best = j;
        }
      }
      TuneOutcome o;
      o.in_map = q.ground_truth.InMap(i);
      o.full_window = i - k0 + 1 >= s.n_q;
      if (best != kNoMatch) {
        o.has_votes = true;
        o.score = best_score;
        o.accepted = q.ground_truth.Accepts(i, best, tol);
        if (o.in_map) o.error_frames = q.ground_truth.Distance(i, best);
      }
      out.push_back(o);
    }
  }
  return out;
}

void CheckSame(const std::vector<TuneOutcome>& a, const std::vector<TuneOutcome>& b) {
  REQUIRE(a.size() == b.size());
  for (size_t i = 0; i < a.size(); ++i) {
    INFO("query " << i);
    CHECK(a[i].has_votes == b[i].has_votes);
    CHECK(a[i].score == b[i].score);  // Bit for bit.
    CHECK(a[i].accepted == b[i].accepted);
    CHECK(a[i].in_map == b[i].in_map);
    CHECK(a[i].error_frames == b[i].error_frames);
    CHECK(a[i].full_window == b[i].full_window);
  }
}

TEST_CASE("batched n_q = 1 scorer equals ConeScorer bit for bit on random problems",
          "[tuning][scorer]") {
  std::mt19937_64 rng(1);
  std::uniform_real_distribution<double> u(0, 1);
  for (int trial = 0; trial < 40; ++trial) {
    const int channels = 1 + trial % 5;
    TuningProblem p = RandomProblem(rng, channels, {13, 7, 20}, 2, 60, 0.4, 0.15);
    ScoreParams s;
    s.n_q = 1;
    for (int c = 0; c < channels; ++c) s.weights.push_back(u(rng) < 0.2 ? 0.0 : u(rng));
    if (trial % 7 == 0) s.weights.assign(channels, 0.5);  // Many exact ties.
    double sum = 0;
    for (double w : s.weights) sum += w;
    if (!(sum > 0)) s.weights[0] = 0.3;
    auto cone = ScoreWithCone(p, s, 2);
    REQUIRE(cone.ok());
    std::vector<TuneOutcome> fast;
    ScoreWindowOne(p, s.weights, 2, &fast);
    CheckSame(fast, *cone);
  }
  // All-zero weights: nothing has votes.
  std::mt19937_64 r2(2);
  TuningProblem p = RandomProblem(r2, 3, {30}, 1, 20, 0.5, 0.1);
  std::vector<TuneOutcome> none;
  ScoreWindowOne(p, {0, 0, 0}, 1, &none);
  for (const auto& o : none) CHECK_FALSE(o.has_votes);
}

TEST_CASE("ScoreWithCone equals the dense formula for any window and velocities",
          "[tuning][scorer]") {
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(0, 1);
  for (int trial = 0; trial < 12; ++trial) {
    TuningProblem p = RandomProblem(rng, 3, {25, 15}, 2, 40, 0.5, 0.1);
    ScoreParams s;
    s.n_q = 1 + trial * 3;
    s.v_min = 0.1 + 0.6 * u(rng);
    s.v_max = 1.0 / s.v_min;
    s.weights = {u(rng), u(rng), 0.1 + u(rng)};
    auto cone = ScoreWithCone(p, s, 3);
    REQUIRE(cone.ok());
    CheckSame(*cone, DenseOutcomes(p, s, 3));
  }
}

TEST_CASE("precision-recall curve: every point equals a brute-force threshold evaluation",
          "[tuning][metrics]") {
  std::mt19937_64 rng(4);
  TuningProblem p = RandomProblem(rng, 3, {80}, 2, 70, 0.5, 0.1);
  auto outcomes = ScoreWithCone(p, {{0.5, 0.3, 0.9}, 8, 0.4, 2.5}, 5);
  REQUIRE(outcomes.ok());
  const auto curve = PrecisionRecallCurve(*outcomes);
  REQUIRE(curve.size() >= 3);
  CHECK(curve.front().tp + curve.front().fp == 0);  // "Report nothing" first.
  for (size_t k = 0; k < curve.size(); ++k) {
    const ThresholdMetrics brute = EvaluateAtThreshold(*outcomes, curve[k].threshold);
    CHECK(brute.tp == curve[k].tp);
    CHECK(brute.fp == curve[k].fp);
    CHECK(brute.fn == curve[k].fn);
    CHECK(brute.tn == curve[k].tn);
    CHECK(brute.f1 == Approx(curve[k].f1));
    if (k > 0) {
      CHECK(curve[k].threshold < curve[k - 1].threshold);
      CHECK(curve[k].recall >= curve[k - 1].recall);
    }
    if (std::isfinite(brute.mean_localization_error_frames)) {
      CHECK(brute.mean_localization_error_frames ==
            Approx(curve[k].mean_localization_error_frames));
    }
  }
  // Max F1 over a dense grid of thresholds never beats the curve's best point.
  double best_curve = 0;
  for (const auto& m : curve) best_curve = std::max(best_curve, m.f1);
  for (int k = 0; k <= 1000; ++k) {
    CHECK(EvaluateAtThreshold(*outcomes, k / 1000.0).f1 <= best_curve + 1e-12);
  }
  // The fitness: F1 over every query at the threshold of the best F1 over the queries past
  // each walk's first n_q - 1 (SteadyStateOutcomes), among thresholds reporting one of them.
  const ThresholdMetrics* best_steady = nullptr;
  const auto steady_curve = PrecisionRecallCurve(SteadyStateOutcomes(*outcomes));
  for (const auto& m : steady_curve) {
    if (m.tp + m.fp > 0 && (best_steady == nullptr || m.f1 > best_steady->f1)) best_steady = &m;
  }
  REQUIRE(best_steady != nullptr);
  CHECK(Fitness(*outcomes, FitnessMetric::kF1, 0.9, 0.16) ==
        EvaluateAtThreshold(*outcomes, best_steady->threshold).f1);
  const double ap = AveragePrecision(curve);
  CHECK(ap > 0);
  CHECK(ap <= 1);
  // Hand-made case for the definitions: TP, FP (wrong place), FP (not in map), FN, TN.
  std::vector<TuneOutcome> hand(5);
  hand[0] = {0.9, true, true, true, 1};
  hand[1] = {0.8, true, false, true, 20};
  hand[2] = {0.7, true, false, false, -1};
  hand[3] = {0.1, true, true, true, 0};
  hand[4] = {0.0, false, false, false, -1};
  const ThresholdMetrics m = EvaluateAtThreshold(hand, 0.5);
  CHECK(m.tp == 1);
  CHECK(m.fp == 2);
  CHECK(m.fn == 1);
  CHECK(m.tn == 1);
  CHECK(m.precision == Approx(1.0 / 3));
  CHECK(m.recall == Approx(0.5));
  CHECK(m.mean_localization_error_frames == Approx(10.5));
}

TEST_CASE("the in-map objective keeps false alarms within its limit", "[tuning][metrics]") {
  // 28 in-map queries, all with the right winner: 20 at 0.9, 5 at 0.6, 3 at 0.5; 50 off-route
  // queries: one at 0.65, one at 0.55, 48 without votes.
  std::vector<TuneOutcome> o;
  auto add = [&](int n, double score, bool in_map) {
    for (int k = 0; k < n; ++k) o.push_back({score, score > 0, in_map, in_map, in_map ? 0 : -1});
  };
  add(20, 0.9, true);
  add(1, 0.65, false);
  add(5, 0.6, true);
  add(1, 0.55, false);
  add(3, 0.5, true);
  add(48, 0.0, false);
  const auto fit = [&](double max_fa) {
    return Fitness(o, FitnessMetric::kInmapRecallAtPrecision, 0.9, 0.16, max_fa);
  };
  // Precision alone (28 / 30 >= 0.9) would report both off-route queries (rate 0.04).
  CHECK(fit(1.0) == Approx(1.0));
  CHECK(fit(0.02) == Approx(25.0 / 28));  // One false alarm of 50: the goal's limit.
  CHECK(fit(0.0) == Approx(20.0 / 28));
  // The threshold objective follows the same limit (the default is the goal, 0.02).
  TuneOptions to;
  CHECK(to.max_false_alarm_rate == 0.02);
  to.max_false_alarm_rate = 1.5;
  CHECK_THAT(to.Validate().message(), Catch::Contains("max_false_alarm_rate"));
}

TEST_CASE("the tuner chooses by the queries past each walk's first n_q - 1", "[tuning][metrics]") {
  // Two queries at a walk's start (shorter windows, higher scores), then full windows: one
  // off-route query at 0.9 and in-map ones at 0.8.
  std::vector<TuneOutcome> o;
  auto add = [&](int n, double score, bool in_map, bool full) {
    for (int k = 0; k < n; ++k) {
      TuneOutcome t{score, true, in_map, in_map, in_map ? 0 : -1};
      t.full_window = full;
      o.push_back(t);
    }
  };
  add(2, 0.99, true, false);
  add(1, 0.9, false, true);
  add(10, 0.8, true, true);
  add(40, 0.0, false, true);
  CHECK(SteadyStateOutcomes(o).size() == 51);
  // Over every query a threshold in (0.9, 0.99) would report the walk start alone (precision
  // 1, no false alarm); over the steady state it reports nothing, and every lower threshold
  // reports the off-route query (rate 1 / 41).
  CHECK(Fitness(o, FitnessMetric::kInmapRecallAtPrecision, 0.9, 0.16, 0.0) == 0.0);
  // Chosen on the steady state (below 0.8), counted over every query (12 of 12 in the map).
  CHECK(Fitness(o, FitnessMetric::kInmapRecallAtPrecision, 0.9, 0.16, 0.05) == Approx(12.0 / 12));
  CHECK(Fitness(o, FitnessMetric::kRecallAtPrecision, 1.0, 0.16, 1.0) == 0.0);
  // A fixed threshold chooses nothing: every query counts (the walk start: recall 2 / 12).
  CHECK(Fitness(o, FitnessMetric::kF1AtThreshold, 0.9, 0.95, 1.0) == Approx(2.0 / 7));
  // Walks shorter than the window: every query counts.
  for (auto& t : o) t.full_window = false;
  CHECK(SteadyStateOutcomes(o).size() == o.size());
  CHECK(Fitness(o, FitnessMetric::kInmapRecallAtPrecision, 0.9, 0.16, 0.0) == Approx(2.0 / 12));

  // Through Tune, against a brute-force choice: walks in the map for 25 queries, then off it
  // with random votes (the first windows off the map still carry the walk's consistent votes).
  TuningProblem p;
  p.channels = {"gist/color"};
  p.num_frames = 100;
  std::mt19937_64 rng(5);
  std::uniform_int_distribution<int64_t> frame(0, 99);
  for (int walk = 0; walk < 3; ++walk) {
    QueryMatches q;
    q.name = "walk " + std::to_string(walk);
    for (int64_t i = 0; i < 40; ++i) {
      const bool in_map = i < 25;
      q.ground_truth.true_db.push_back(in_map ? std::vector<int64_t>{i + 10 * walk}
                                              : std::vector<int64_t>{});
      q.best.push_back({in_map && i % 7 != 3 ? i + 10 * walk : frame(rng)});
    }
    p.queries.push_back(q);
  }
  TuneOptions t;
  t.search_weights = false;
  t.v_min_values.clear();
  t.n_q_min = 0;
  t.initial = {{1.0}, 10, 0.4, 2.5};
  t.threshold_objective = ThresholdObjective::kInmapRecallAtPrecision;
  t.required_precision = 0.9;
  t.max_false_alarm_rate = 0.1;
  t.tolerance_frames = 1;
  t.threads = 1;
  auto r = Tune(p, t);
  REQUIRE(r.ok());
  auto all = ScoreWithCone(p, r->params, t.tolerance_frames);
  REQUIRE(all.ok());
  const std::vector<TuneOutcome> steady = SteadyStateOutcomes(*all);
  CHECK(steady.size() == 3 * 31);
  // Brute force: every threshold between distinct steady scores; the best in-map recall
  // meeting both limits on the steady state, ties to the higher threshold.
  std::vector<double> scores;
  for (const auto& x : steady) scores.push_back(x.score);
  std::sort(scores.begin(), scores.end());
  scores.erase(std::unique(scores.begin(), scores.end()), scores.end());
  double best_recall = -1, best_t = 0;
  for (size_t k = scores.size(); k-- > 0;) {
    const double th = k > 0 ? 0.5 * (scores[k] + scores[k - 1]) : 0.5 * scores[0];
    const ThresholdMetrics m = EvaluateAtThreshold(steady, th);
    if (m.precision >= 0.9 && std::isfinite(m.inmap_recall) &&
        (!std::isfinite(m.false_alarm_rate) || m.false_alarm_rate <= 0.1) &&
        m.inmap_recall > best_recall) {
      best_recall = m.inmap_recall;
      best_t = th;
    }
  }
  REQUIRE(best_recall > 0);
  CHECK(EvaluateAtThreshold(steady, r->threshold).inmap_recall == best_recall);
  CHECK(EvaluateAtThreshold(steady, r->threshold).tp == EvaluateAtThreshold(steady, best_t).tp);
  // The chosen point's figures count every query, as the matcher's evaluation would.
  const ThresholdMetrics every = EvaluateAtThreshold(*all, r->threshold);
  CHECK(r->chosen.tp == every.tp);
  CHECK(r->chosen.fp == every.fp);
  CHECK(r->chosen.false_alarms == every.false_alarms);

  // A walk that leaves at query 5 has no in-map query past its first 9: nothing to choose by.
  TuningProblem leaves;
  leaves.channels = {"gist/color"};
  leaves.num_frames = 100;
  QueryMatches q;
  q.name = "leaves at 5";
  for (int64_t i = 0; i < 40; ++i) {
    q.ground_truth.true_db.push_back(i < 5 ? std::vector<int64_t>{i} : std::vector<int64_t>{});
    q.best.push_back({i < 5 ? i : frame(rng)});
  }
  leaves.queries.push_back(q);
  auto refused = Tune(leaves, t);
  REQUIRE_FALSE(refused.ok());
  CHECK_THAT(refused.status().message(),
             Catch::Contains("with a recall > 0 on the training queries past each walk's first"));
}

// 3 channels over 200 queries x 200 frames: channel 0 good, channel 1 fair, channel 2 random.
TuningProblem Constructed(uint64_t seed) {
  std::mt19937_64 rng(seed);
  TuningProblem p;
  p.channels = {"gist/color", "ldb/color", "bow/color"};
  p.num_frames = 200;
  std::uniform_real_distribution<double> u(0, 1);
  std::uniform_int_distribution<int64_t> frame(0, 199), jitter(-2, 2);
  QueryMatches q;
  q.name = "constructed";
  for (int64_t i = 0; i < 200; ++i) {
    q.ground_truth.true_db.push_back({i});
    const auto near = [&](double p_good) {
      return u(rng) < p_good ? std::clamp<int64_t>(i + jitter(rng), 0, 199) : frame(rng);
    };
    q.best.push_back({near(0.7), near(0.45), frame(rng)});
  }
  p.queries.push_back(q);
  return p;
}

// A small genetic search (population 60, 4 restarts) of `generations` generations.
TuneOptions SmallTune(int threads, int generations = 25) {
  TuneOptions o;
  o.genetic.population = 60;
  o.genetic.generations = generations;
  o.genetic.restarts = 4;
  o.genetic.elite_count = 3;
  o.genetic.seed = 9;
  o.threads = threads;
  return o;
}

TEST_CASE("paper search (n_q = 1): a useless channel never decides a query alone",
          "[tuning][search]") {
  // With n_q = 1 a frame's score is the summed weight of the channels voting for it, so F1
  // depends only on how sums of weights compare: a random channel does harm only by
  // outweighing the channels it disagrees with, and below that every weight scores the same
  // (up to chance coincidences of its random votes). So the paper's search can only be asked to
  // keep it below the useful channels; the next test shows the near-zero weight a sequence
  // window makes identifiable (docs/tuning.md).
  const TuningProblem p = Constructed(5);
  auto r = Tune(p, SmallTune(2));
  INFO(r.status().ToString());
  REQUIRE(r.ok());
  const auto& w = r->params.weights;
  REQUIRE(w.size() == 3);
  INFO("weights " << w[0] << " " << w[1] << " " << w[2]);
  CHECK(w[0] == 1.0);  // The best channel is the largest in every (max-normalised) run.
  for (const auto& rw : r->run_weights) CHECK(rw[2] < rw[0]);
  // Every run's weights are max-normalised, the combined ones are their mean.
  REQUIRE(r->run_weights.size() == 4);
  for (size_t c = 0; c < 3; ++c) {
    double mean = 0;
    for (const auto& rw : r->run_weights) mean += rw[c] / 4;
    CHECK(w[c] == Approx(mean));
  }
  // The tuned result beats equal weights at the same n_q / v / t on train.
  auto tuned_eval = EvaluateParams(p, r->params, r->threshold, 5, "tuned");
  ScoreParams equal = r->params;
  equal.weights = {1, 1, 1};
  auto eq = EvaluateParams(p, equal, r->threshold, 5, "equal");
  REQUIRE((tuned_eval.ok() && eq.ok()));
  CHECK(tuned_eval->max_f1 >= eq->max_f1);
  CHECK(r->chosen.f1 == Approx(tuned_eval->at_threshold.f1));
}

TEST_CASE("search with a sequence window gives a useless channel a near-zero weight",
          "[tuning][search]") {
  const TuningProblem p = Constructed(5);
  TuneOptions o = SmallTune(2);
  o.weight_search_n_q = 10;
  o.v_min_values.clear();
  o.n_q_min = 0;
  auto r = Tune(p, o);
  INFO(r.status().ToString());
  REQUIRE(r.ok());
  const auto& w = r->params.weights;
  INFO("weights " << w[0] << " " << w[1] << " " << w[2]);
  CHECK(w[2] < 0.1 * std::max(w[0], w[1]));
  CHECK(w[0] > 0.3);
  CHECK(w[1] > 0.3);
}

TEST_CASE("sweeps cover their ranges and the threshold follows the objective", "[tuning][sweeps]") {
  const TuningProblem p = Constructed(6);
  TuneOptions o = SmallTune(2, 5);
  auto r = Tune(p, o);
  REQUIRE(r.ok());
  REQUIRE(r->v_sweep.size() == 14);
  CHECK(r->v_sweep.front().v_min == Approx(0.10));
  CHECK(r->v_sweep.back().v_min == Approx(0.75));
  for (const auto& s : r->v_sweep) {
    CHECK(s.v_max == Approx(1.0 / s.v_min));
    CHECK(s.n_q == 10);
  }
  REQUIRE(r->n_q_sweep.size() == 77);
  for (size_t k = 0; k < r->n_q_sweep.size(); ++k) {
    CHECK(r->n_q_sweep[k].n_q == 3 + static_cast<int>(k));
    CHECK(r->n_q_sweep[k].v_min == r->params.v_min);
  }
  double best_nq = 0;
  for (const auto& s : r->n_q_sweep) best_nq = std::max(best_nq, s.fitness);
  // Default fitness = max F1 = threshold objective: chosen on the steady state, counted over
  // every query, as the chosen point is.
  CHECK(r->chosen.f1 == Approx(best_nq));
  CHECK(r->chosen_steady_state.threshold == r->threshold);
  CHECK(r->threshold >= 0);
  CHECK(r->threshold < 1);
  // A sequence window helps on this problem (isolated errors are outvoted).
  CHECK(r->n_q_sweep.back().max_f1 >= 0);
  CHECK(best_nq > r->weights_fitness);

  // Recall at a required precision.
  o.threshold_objective = ThresholdObjective::kRecallAtPrecision;
  o.required_precision = 0.99;
  auto q = Tune(p, o);
  REQUIRE(q.ok());
  CHECK(q->chosen.precision >= 0.99);
  for (const auto& m : q->pr_curve) {
    if (m.precision >= 0.99) CHECK(m.recall <= q->chosen.recall);
  }
  // Skipped steps keep the initial values.
  TuneOptions skip = o;
  skip.search_weights = false;
  skip.v_min_values.clear();
  skip.n_q_min = 0;
  skip.choose_threshold = false;
  skip.initial = {{0.2, 0.3, 0.4}, 7, 0.5, 2.0};
  skip.initial_threshold = 0.3;
  auto s = Tune(p, skip);
  REQUIRE(s.ok());
  CHECK(s->params.weights == std::vector<double>{0.2, 0.3, 0.4});
  CHECK(s->params.n_q == 7);
  CHECK(s->params.v_min == 0.5);
  CHECK(s->threshold == 0.3);
  CHECK(s->v_sweep.empty());
  CHECK(s->n_q_sweep.empty());
  // Without the n_q sweep but with the v sweep the window is kept too, and the velocities are
  // swept at it (they were swept at sweep_n_q, and that window was kept instead).
  TuneOptions keep_window = skip;
  keep_window.v_min_values = {0.3, 0.4, 0.5};
  auto k = Tune(p, keep_window);
  REQUIRE(k.ok());
  CHECK(k->params.n_q == 7);
  REQUIRE(k->v_sweep.size() == 3);
  for (const auto& v : k->v_sweep) CHECK(v.n_q == 7);
}

TEST_CASE("sweeps report progress per point and can be cancelled", "[tuning][sweeps]") {
  const TuningProblem p = Constructed(6);
  TuneOptions o = SmallTune(2, 5);
  o.search_weights = false;
  o.threads = 1;  // The calling thread finishes every point: one report each.
  std::map<std::string, std::vector<std::pair<int64_t, int64_t>>> reports;
  auto r = Tune(p, o, [&](const std::string& stage, int64_t done, int64_t total) {
    reports[stage].emplace_back(done, total);
    return true;
  });
  REQUIRE(r.ok());
  for (const auto& [stage, points] :
       {std::pair<std::string, size_t>{"v_min sweep", r->v_sweep.size()},
        {"n_q sweep", r->n_q_sweep.size()}}) {
    INFO(stage);
    const auto& v = reports[stage];
    REQUIRE(v.size() >= 2);  // Not one report of "1 of 1" for the whole sweep.
    for (size_t k = 0; k < v.size(); ++k) {
      CHECK(v[k].second == static_cast<int64_t>(points));
      if (k > 0) CHECK(v[k].first >= v[k - 1].first);
    }
    CHECK(v.back().first == static_cast<int64_t>(points));
  }
  // A false answer during the v_min sweep cancels the tuning.
  auto c =
      Tune(p, o, [](const std::string& stage, int64_t, int64_t) { return stage != "v_min sweep"; });
  REQUIRE_FALSE(c.ok());
  CHECK(c.status().code() == map::StatusCode::kCancelled);
}

TEST_CASE("tuning is deterministic whatever the thread count", "[tuning][determinism]") {
  const TuningProblem p = Constructed(7);
  TuneOptions o = SmallTune(1, 8);
  auto a = Tune(p, o);
  o.threads = 2;
  auto b = Tune(p, o);
  o.threads = 4;
  auto c = Tune(p, o);
  REQUIRE((a.ok() && b.ok() && c.ok()));
  for (const auto* r : {&b, &c}) {
    CHECK((*r)->params.weights == a->params.weights);
    CHECK((*r)->params.n_q == a->params.n_q);
    CHECK((*r)->params.v_min == a->params.v_min);
    CHECK((*r)->threshold == a->threshold);
    CHECK(TuneResultToJson(**r)["v_min_sweep"] == TuneResultToJson(*a)["v_min_sweep"]);
  }
}

TEST_CASE("tuning options and problems are validated, naming the field", "[tuning][options]") {
  TuneOptions o;
  CHECK(o.Validate().ok());
  o.v_min_values = {0.2, -1};
  CHECK_THAT(o.Validate().message(), Catch::Contains("v_min_values[1]"));
  o = {};
  o.n_q_min = 10;
  o.n_q_max = 5;
  CHECK_THAT(o.Validate().message(), Catch::Contains("n_q_min"));
  o = {};
  o.required_precision = 0;
  CHECK_THAT(o.Validate().message(), Catch::Contains("required_precision"));
  o = {};
  o.genetic.population = 1;
  CHECK_THAT(o.Validate().message(), Catch::Contains("population"));
  TuningProblem p = Constructed(1);
  p.queries[0].best[17][1] = 500;
  CHECK_THAT(p.Validate().message(), Catch::Contains("query 17"));
  p = Constructed(1);
  p.queries[0].ground_truth.true_db.pop_back();
  CHECK_THAT(p.Validate().message(), Catch::Contains("ground truth"));
  CHECK(ParseFitnessMetric("ap").ok());
  CHECK_FALSE(ParseFitnessMetric("accuracy").ok());
  CHECK(ParseThresholdObjective("recall-at-precision").ok());
  CHECK(ParseWeightCombine("best").ok());
}

TEST_CASE("tuning problems round-trip through their JSON file", "[tuning][io]") {
  test::TempDir dir;
  TuningProblem p = Constructed(2);
  p.calibration_id = "stored walk_length=40 exclusion_radius_frames=20";
  p.calibration_n_q_min = 1;
  p.calibration_n_q_max = 15;
  p.queries[0].stationary[1] = std::vector<uint8_t>(p.queries[0].best.size(), 0);
  p.queries[0].stationary[1].back() = 1;
  p.stationary_fraction = 0.125;
  REQUIRE(WriteTuningProblem(p, dir.File("m.json")).ok());
  auto back = ReadTuningProblem(dir.File("m.json"));
  REQUIRE(back.ok());
  CHECK(back->stationary_fraction == 0.125);  // What the stationary flags were recorded with.
  CHECK(back->channels == p.channels);
  CHECK(back->calibration_id == p.calibration_id);  // The null sample the weights belong to.
  CHECK(back->calibration_n_q_min == 1);
  CHECK(back->calibration_n_q_max == 15);
  CHECK(back->queries[0].best == p.queries[0].best);
  CHECK(back->queries[0].stationary == p.queries[0].stationary);
  CHECK(back->queries[0].ground_truth.true_db == p.queries[0].ground_truth.true_db);
  REQUIRE(map::WriteFileAtomically(dir.File("bad.json"), "{\"format\": \"x\"}").ok());
  CHECK_THAT(ReadTuningProblem(dir.File("bad.json")).status().message(),
             Catch::Contains("bad.json"));
  // Older versions recorded other vote weights (version 3: small gates against the whole map;
  // 4: no null sample named) or no gates: refused, not scored differently from the matcher.
  std::string text;
  {
    auto t = map::ReadFileToString(dir.File("m.json"));
    REQUIRE(t.ok());
    text = *t;
  }
  // Matches saved before the fraction was recorded were all recorded with the only value
  // there was then, 0.25.
  {
    const std::string key = "\"stationary_fraction\":0.125,";
    std::string unrecorded = text;
    const size_t k = unrecorded.find(key);
    REQUIRE(k != std::string::npos);
    unrecorded.erase(k, key.size());
    REQUIRE(map::WriteFileAtomically(dir.File("unrecorded.json"), unrecorded).ok());
    auto u = ReadTuningProblem(dir.File("unrecorded.json"));
    REQUIRE(u.ok());
    CHECK(u->stationary_fraction == 0.25);
  }
  // Integers are read as written and every index is checked: a fractional best match, a flag
  // of 300, a ground-truth frame beyond the map are errors naming the field, not truncated,
  // wrapped or taken.
  {
    const nlohmann::json good = nlohmann::json::parse(text);
    auto refused = [&](const std::function<void(nlohmann::json&)>& edit) {
      nlohmann::json j = good;
      edit(j);
      REQUIRE(map::WriteFileAtomically(dir.File("edited.json"), j.dump()).ok());
      auto r = ReadTuningProblem(dir.File("edited.json"));
      REQUIRE_FALSE(r.ok());
      return r.status().message();
    };
    CHECK_THAT(
        refused([](nlohmann::json& j) { j["queries"][0]["best"][0][0] = 1.5; }),
        Catch::Contains("edited.json") && Catch::Contains(".best[0][0]: 1.5 is not an integer"));
    CHECK_THAT(refused([](nlohmann::json& j) {
                 j["queries"][0]["empty_gate"] = nlohmann::json::array();
                 for (size_t i = 0; i < j["queries"][0]["best"].size(); ++i) {
                   j["queries"][0]["empty_gate"].push_back(i == 0 ? 300 : 0);
                 }
               }),
               Catch::Contains(".empty_gate[0]: 300 is not an integer in [0, 1]"));
    CHECK_THAT(refused([&](nlohmann::json& j) {
                 j["queries"][0]["ground_truth"][0] = {p.num_frames + 3};
               }),
               Catch::Contains("ground-truth frame " + std::to_string(p.num_frames + 3)));
    CHECK_THAT(refused([&](nlohmann::json& j) { j["queries"][0]["best"][0][0] = p.num_frames; }),
               Catch::Contains("best match " + std::to_string(p.num_frames)));
    CHECK_THAT(refused([](nlohmann::json& j) {
                 j["queries"][0]["stationary"] = {{"x1", {0}}};
               }),
               Catch::Contains("key 'x1' is not a channel mask"));
  }
  p.stationary_fraction = 1.0;
  CHECK_THAT(p.Validate().message(), Catch::Contains("stationary_fraction = 1"));
  const size_t at = text.find("\"version\":6");
  REQUIRE(at != std::string::npos);
  for (const char* old_version : {"1", "2", "3", "4", "5"}) {
    std::string older = text;
    older.replace(at, 11, std::string("\"version\":") + old_version);
    REQUIRE(map::WriteFileAtomically(dir.File("old.json"), older).ok());
    const Status st = ReadTuningProblem(dir.File("old.json")).status();
    CHECK(st.code() == map::StatusCode::kUnsupportedVersion);
    CHECK_THAT(st.message(), Catch::Contains("version " + std::string(old_version)) &&
                                 Catch::Contains("version 6"));
  }
}

// A small valid map with two dense channels (no BoW, so no vocabulary is needed).
map::RouteMap SmallMap() {
  std::mt19937_64 rng(8);
  map::RouteMap m;
  for (int j = 0; j < 30; ++j) {
    map::MapFrame f;
    f.id = "f" + std::to_string(j);
    m.frames.push_back(f);
  }
  m.segments.push_back({"walk", 0, 30, "synthetic"});
  testing::AddRandomDenseChannels(&rng, &m);
  return m;
}

map::MatcherParams Tuned() {
  map::MatcherParams p;
  p.weights = {{"gist/color", 0.8125}, {"ldb/color", 0.0625}};
  p.n_q = 17;
  p.v_min = 0.35;
  p.v_max = 1.0 / 0.35;
  p.threshold = 0.2375;
  p.gnss_radius_m = 20.0;
  p.confidence_threshold = 0.8125;
  return p;
}

TEST_CASE("parameter files round-trip and are read back by the matcher's option resolution",
          "[tuning][params]") {
  test::TempDir dir;
  const std::string path = dir.File("params.json");
  REQUIRE(
      WriteMatcherParamsFile(ParamsFileFromMatcherParams(Tuned(), {{"tool", "test"}}), path).ok());
  auto file = ReadMatcherParamsFile(path);
  INFO(file.status().ToString());
  REQUIRE(file.ok());
  CHECK(file->weights == Tuned().weights);
  CHECK(*file->n_q == 17);
  CHECK(*file->v_max == 1.0 / 0.35);  // Exact: JSON numbers round-trip.
  CHECK(file->provenance["tool"] == "test");
  // The decision revision a file's provenance records: a whole number >= 1, or none.
  CHECK_FALSE(ProvenanceDecisionRevision(*file));
  MatcherParamsFile rev = *file;
  for (const auto& [value, want] :
       std::vector<std::pair<nlohmann::json, std::optional<int32_t>>>{{15, 15},
                                                                      {15.0, 15},
                                                                      {1, 1},
                                                                      {15.5, std::nullopt},
                                                                      {0, std::nullopt},
                                                                      {-3, std::nullopt},
                                                                      {"15", std::nullopt},
                                                                      {1e12, std::nullopt},
                                                                      {nullptr, std::nullopt}}) {
    INFO(value.dump());
    rev.provenance["decision_revision"] = value;
    CHECK(ProvenanceDecisionRevision(rev) == want);
  }
  rev.provenance = nlohmann::json::array();  // Free-form: not an object at all.
  CHECK_FALSE(ProvenanceDecisionRevision(rev));

  auto view = MapView::FromRouteMap(SmallMap(), {}, "small");
  INFO(view.status().ToString());
  REQUIRE(view.ok());
  MatcherOptions cli;
  cli.threshold = 0.5;  // Given explicitly: wins over the file.
  cli.weights["ldb/color"] = 0.25;
  ApplyMatcherParamsFile(*file, &cli);
  auto resolved = cli.Resolve(**view);
  INFO(resolved.status().ToString());
  REQUIRE(resolved.ok());
  CHECK(resolved->weights.at("gist/color") == 0.8125);
  CHECK(resolved->weights.at("ldb/color") == 0.25);
  CHECK(*resolved->n_q == 17);
  CHECK(*resolved->v_min == 0.35);
  CHECK(*resolved->threshold == 0.5);
  CHECK(*resolved->gnss_radius_m == 20.0);
  CHECK(*resolved->confidence_threshold == 0.8125);
  // A channel subset ignores the file's other weights.
  MatcherOptions subset;
  subset.channels = {"gist/color"};
  ApplyMatcherParamsFile(*file, &subset);
  CHECK(subset.weights.count("ldb/color") == 0);
  CHECK(subset.Resolve(**view).ok());

  // Bad files name the file and the field.
  auto bad = [&](const std::string& text) {
    REQUIRE(map::WriteFileAtomically(dir.File("bad.json"), text).ok());
    return ReadMatcherParamsFile(dir.File("bad.json")).status().message();
  };
  CHECK_THAT(bad("not json"), Catch::Contains("bad.json"));
  CHECK_THAT(bad(R"({"format":"mpr-matcher-params","version":1,"n_q":0})"), Catch::Contains("n_q"));
  CHECK_THAT(bad(R"({"format":"mpr-matcher-params","version":1,"nq":3})"),
             Catch::Contains("\"nq\""));
  CHECK_THAT(bad(R"({"format":"mpr-matcher-params","version":9})"), Catch::Contains("version 9"));
  CHECK_THAT(bad(R"({"format":"mpr-matcher-params","version":0})"),
             Catch::Contains("\"version\" 0 must be >= 1"));
  CHECK_THAT(bad(R"({"format":"mpr-matcher-params","version":-7})"),
             Catch::Contains("\"version\" -7 must be >= 1"));
  // Integers beyond int are range-checked, not wrapped (2^32 + 7 is not 7, 2^32 + 1 not 1).
  CHECK_THAT(bad(R"({"format":"mpr-matcher-params","version":1,"n_q":4294967303})"),
             Catch::Contains("n_q = 4294967303 must be in [1, 1000]"));
  CHECK_THAT(bad(R"({"format":"mpr-matcher-params","version":1,"n_q":-4294967293})"),
             Catch::Contains("n_q = -4294967293"));
  CHECK_THAT(bad(R"({"format":"mpr-matcher-params","version":4294967297})"),
             Catch::Contains("version 4294967297 is newer"));
  CHECK_THAT(bad(R"({"format":"mpr-matcher-params","version":1,"weights":{"gist/color":-1}})"),
             Catch::Contains("weights['gist/color']"));
  CHECK_THAT(bad(R"({"format":"mpr-matcher-params","version":1,"v_min":0.5,"v_max":0.2})"),
             Catch::Contains("v_max"));
  CHECK_THAT(bad(R"({"format":"other","version":1})"), Catch::Contains("format"));
  CHECK_THAT(bad(R"({"format":"mpr-matcher-params","version":1,"confidence_threshold":1})"),
             Catch::Contains("confidence_threshold"));
  CHECK_THAT(bad(R"({"format":"mpr-matcher-params","version":1,"weights":{"sift/color":1}})"),
             Catch::Contains("weights"));
}

TEST_CASE("tuned parameters written into a map are the matcher's defaults on reopening",
          "[tuning][params]") {
  test::TempDir dir;
  const std::string path = dir.File("map.h5");
  REQUIRE(map::WriteRouteMap(SmallMap(), path).ok());
  REQUIRE(WriteMatcherParamsIntoMap(path, Tuned()).ok());
  auto view = MapView::Open(path);
  INFO(view.status().ToString());
  REQUIRE(view.ok());
  auto resolved = MatcherOptions{}.Resolve(**view);
  REQUIRE(resolved.ok());
  CHECK(resolved->weights.at("gist/color") == 0.8125);
  CHECK(resolved->weights.at("ldb/color") == 0.0625);
  CHECK(*resolved->n_q == 17);
  CHECK(*resolved->v_max == 1.0 / 0.35);
  CHECK(*resolved->threshold == 0.2375);
  CHECK(*resolved->gnss_radius_m == 20.0);
  CHECK(*resolved->confidence_threshold == 0.8125);
  // A map that stores none resolves to the default.
  {
    const std::string plain = dir.File("plain.h5");
    REQUIRE(map::WriteRouteMap(SmallMap(), plain).ok());
    auto plain_view = MapView::Open(plain);
    REQUIRE(plain_view.ok());
    REQUIRE_FALSE((*plain_view)->stored_params().confidence_threshold.has_value());
    auto r = MatcherOptions{}.Resolve(**plain_view);
    REQUIRE(r.ok());
    CHECK(*r->confidence_threshold == kDefaultConfidenceThreshold);
  }
  // The descriptors are untouched.
  auto m = map::ReadRouteMap(path);
  REQUIRE(m.ok());
  CHECK(m->channels[0].f32 == SmallMap().channels[0].f32);
  // A weight for a channel the map lacks is refused and leaves the file as it was.
  map::MatcherParams wrong = Tuned();
  wrong.weights["bow/color"] = 1.0;
  const auto before = map::Sha256File(path);
  const Status st = WriteMatcherParamsIntoMap(path, wrong);
  CHECK_FALSE(st.ok());
  CHECK_THAT(st.message(), Catch::Contains("bow/color"));
  CHECK(map::Sha256File(path).value() == before.value());
}

TEST_CASE("the tuner's cone scoring decides every query as the matcher does, gated walks too",
          "[tuning][consistency]") {
  // SmallMap's frames laid 11 m apart along a meridian; a walk whose fixes leave the route
  // for a while (empty GNSS gates) and come back. The matcher's per-query results give the
  // problem's inputs exactly as ComputeQueryMatches records them (per-channel best frame,
  // empty gate); ScoreWithCone with the same parameters must then reach the same decision.
  map::RouteMap m = SmallMap();
  testing::PlaceAlongMeridian(&m);
  m.matcher.gnss_radius_m = 15.0;
  auto view = MapView::FromRouteMap(m);
  INFO(view.status().ToString());
  REQUIRE(view.ok());
  MatcherOptions mo;
  mo.decision = DecisionRule::kPaper;
  mo.create_extractors = false;
  mo.n_q = 4;
  mo.threshold = 0.3;
  mo.weights = {{"gist/color", 0.75}, {"ldb/color", 0.25}};
  auto matcher = Matcher::Create(*view, mo);
  REQUIRE(matcher.ok());
  std::mt19937_64 rng(5);
  std::normal_distribution<float> g(0, 0.3f);
  QueryMatches q;
  q.name = "gated walk";
  std::vector<MatchResult> results;
  for (int i = 0; i < 28; ++i) {
    const int truth = i;
    std::map<std::string, Descriptor> d;
    Descriptor a, b;
    for (int k = 0; k < 8; ++k) a.f32.push_back(m.channels[0].f32[truth * 8 + k] + g(rng));
    for (int k = 0; k < 4; ++k) b.u8.push_back(m.channels[1].u8[truth * 4 + k]);
    d["gist/color"] = a;
    d["ldb/color"] = b;
    map::GnssFix fix = m.frames[truth].fix;
    const bool away = i >= 10 && i < 16;  // 500 m east of the route: empty gate.
    if (away) fix.lon_deg += 0.009;
    MatchResult r = matcher->PushDescriptors(d, fix);
    REQUIRE(r.status != MatchStatus::kError);
    CHECK((r.status == MatchStatus::kNoCandidates) == away);
    std::vector<int64_t> best;
    for (const ChannelMatch& c : r.channels) best.push_back(c.frame);
    q.best.push_back(best);
    q.empty_gate.push_back(r.status == MatchStatus::kNoCandidates ? 1 : 0);
    q.ground_truth.true_db.push_back(away ? std::vector<int64_t>{} : std::vector<int64_t>{truth});
    results.push_back(r);
  }
  TuningProblem p;
  p.channels = matcher->channels();
  p.segment_starts = {0};
  p.num_frames = 30;
  p.queries = {q};
  REQUIRE(p.Validate().ok());
  ScoreParams sp;
  sp.weights = {0.75, 0.25};
  sp.n_q = 4;
  sp.v_min = *matcher->options().v_min;
  sp.v_max = *matcher->options().v_max;
  auto outcomes = ScoreWithCone(p, sp, 0);
  REQUIRE(outcomes.ok());
  REQUIRE(outcomes->size() == results.size());
  for (size_t i = 0; i < results.size(); ++i) {
    INFO("query " << i);
    const TuneOutcome& o = (*outcomes)[i];
    const bool tuner_reports = o.has_votes && o.score > 0.3;
    CHECK(tuner_reports == results[i].matched());
    if (results[i].status != MatchStatus::kNoCandidates) CHECK(o.score == results[i].score);
  }
  // The window still holds the queries before the gap: without the empty-gate flags the
  // cone would report some of the gated queries (the matcher's "no candidates").
  QueryMatches unflagged = q;
  unflagged.empty_gate.clear();
  p.queries = {unflagged};
  auto naive = ScoreWithCone(p, sp, 0);
  REQUIRE(naive.ok());
  int reported_in_gap = 0;
  for (int i = 10; i < 16; ++i) reported_in_gap += (*naive)[i].has_votes && (*naive)[i].score > 0.3;
  CHECK(reported_in_gap > 0);
}

TEST_CASE("a channel whose stored weight is 0 still gets best matches for re-tuning",
          "[tuning][zero-weight]") {
  // A map of 12 real frames (examples/nordland, 64x32) with gist/color and ldb/color; the
  // map stores weight 0 for ldb/color (as a genetic search may write). Its best matches must
  // still be computed, or no re-tune could ever give the channel a weight again.
  const std::string list = test::SourcePath("examples/nordland/summer.txt");
  auto text = map::ReadFileToString(list);
  REQUIRE(text.ok());
  std::vector<std::string> paths;
  {
    std::istringstream in(*text);
    std::string line;
    while (std::getline(in, line) && paths.size() < 12) {
      if (!line.empty() && line[0] != '#')
        paths.push_back(test::SourcePath("examples/nordland/" + line));
    }
  }
  REQUIRE(paths.size() == 12);
  map::RouteMap m;
  m.image_width = 64;
  m.image_height = 32;
  m.segments.push_back({"summer", 0, 12, list});
  map::Traversal walk;
  walk.name = "summer";
  walk.source = list;
  for (size_t j = 0; j < paths.size(); ++j) {
    map::MapFrame f;
    f.id = "f" + std::to_string(j);
    m.frames.push_back(f);
    map::TraversalFrame t;
    t.id = f.id;
    t.color_path = paths[j];
    walk.frames.push_back(t);
  }
  ExtractorContext ctx;
  ctx.image_width = 64;
  ctx.image_height = 32;
  for (const std::string name : {"gist/color", "ldb/color"}) {
    auto ex = CreateExtractor(name, nlohmann::json::object(), ctx);
    REQUIRE(ex.ok());
    map::Channel c;
    c.name = name;
    c.kind = (*ex)->facts().kind;
    c.modality = "color";
    c.metric = name == "gist/color" ? "l2" : "hamming";
    c.element_type = (*ex)->facts().element_type;
    c.dimension = (*ex)->dimension();
    c.params = (*ex)->params();
    for (const std::string& p : paths) {
      auto img = LoadImage(p, Modality::kColor);
      REQUIRE(img.ok());
      auto pre = Preprocess(*img, Modality::kColor, 64, 32);
      REQUIRE(pre.ok());
      Descriptor d;
      REQUIRE((*ex)->Extract(*pre, &d).ok());
      c.f32.insert(c.f32.end(), d.f32.begin(), d.f32.end());
      c.u8.insert(c.u8.end(), d.u8.begin(), d.u8.end());
    }
    m.channels.push_back(c);
  }
  m.matcher.weights = {{"gist/color", 1.0}, {"ldb/color", 0.0}};
  auto view = MapView::FromRouteMap(m);
  INFO(view.status().ToString());
  REQUIRE(view.ok());
  auto matches = ComputeQueryMatches(*view, walk, MatcherOptions{}, 1, nullptr);
  INFO(matches.status().ToString());
  REQUIRE(matches.ok());
  REQUIRE(matches->best.size() == 12);
  int ldb_found = 0;
  for (size_t i = 0; i < 12; ++i) ldb_found += matches->best[i][1] == static_cast<int64_t>(i);
  CHECK(ldb_found >= 10);  // The map's own frames: each finds itself.
}

TEST_CASE("the report pictures are written", "[tuning][plots]") {
  const TuningProblem p = Constructed(3);
  TuneOptions o = SmallTune(2, 3);
  auto r = Tune(p, o);
  REQUIRE(r.ok());
  test::TempDir dir;
  auto names = WriteTunePlots(*r, dir.File("report"));
  REQUIRE(names.ok());
  CHECK(*names ==
        std::vector<std::string>{"f1_vs_vmin.png", "f1_vs_nq.png", "pr_curve.png", "weights.png"});
  for (const char* f : {"f1_vs_vmin.png", "f1_vs_nq.png", "pr_curve.png", "weights.png"}) {
    CHECK(std::filesystem::file_size(dir.File(std::string("report/") + f)) > 1000);
  }
  // Only what was written is named, and nothing else is left in the folder (no temporary).
  TuneResult no_sweeps = *r;
  no_sweeps.v_sweep.clear();
  no_sweeps.n_q_sweep.clear();
  auto fewer = WriteTunePlots(no_sweeps, dir.File("fewer"));
  REQUIRE(fewer.ok());
  CHECK(*fewer == std::vector<std::string>{"pr_curve.png", "weights.png"});
  size_t files = 0;
  for (const auto& e : std::filesystem::directory_iterator(dir.File("fewer"))) {
    ++files;
    CHECK(e.path().filename().string().rfind(".", 0) != 0);
  }
  CHECK(files == 2);
  const nlohmann::json j = TuneResultToJson(*r);
  CHECK(j["params"]["weights"].size() == 3);
  CHECK(j["n_q_sweep"].size() == 77);
}

}  // namespace
}  // namespace mpr::match
