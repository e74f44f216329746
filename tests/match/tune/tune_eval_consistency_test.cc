// The tuner and the evaluation reach the same figures for the same walk: a walk through a small
// positioned map that leaves the route (off-route queries whose GNSS gate still holds frames,
// then fixes far away: empty gates) and comes back is matched by the real Matcher and evaluated
// by Evaluate (evaluation.h); the same per-query inputs, as ComputeQueryMatches records them,
// are scored by the tuner (EvaluateParams, the PR curve) with the same parameters.
#include <cmath>
#include <random>

#include <catch2/catch.hpp>

#include "common/test_support.h"
#include "match/matcher/synthetic_map.h"
#include "match/tune/tune_test_maps.h"
#include "mpr/map/core/geodesy.h"
#include "mpr/match/eval/evaluation.h"
#include "mpr/match/tune/tuning.h"

namespace mpr::match {
namespace {

constexpr int kFrames = 40;

// kFrames frames 11 m apart along a meridian (UTM zone 32), GIST-like float and LDB-like
// binary descriptors, one segment.
map::RouteMap PositionedMap() {
  std::mt19937_64 rng(8);
  map::RouteMap m;
  for (int j = 0; j < kFrames; ++j) {
    map::MapFrame f;
    f.id = "f" + std::to_string(j);
    m.frames.push_back(f);
  }
  testing::PlaceAlongMeridian(&m);
  m.segments.push_back({"walk", 0, kFrames, "synthetic"});
  testing::AddRandomDenseChannels(&rng, &m);
  m.matcher.gnss_radius_m = 40.0;
  return m;
}

// Appends the frames of a second survey of `m`'s kFrames places (segment 1, 3 m east); their
// descriptors are the caller's.
void AddSecondSurveyFrames(map::RouteMap* m) {
  for (int j = 0; j < kFrames; ++j) {
    map::MapFrame f = m->frames[static_cast<size_t>(j)];
    f.id = "second/" + f.id;
    f.segment = 1;
    f.easting_m += 3.0;
    m->frames.push_back(f);
  }
  m->segments.push_back({"second walk", kFrames, kFrames, "synthetic"});
}

// PositionedMap surveyed twice: frames kFrames.. 2 kFrames - 1 are a second segment at the
// same places, 3 m east, whose descriptors are noisy copies of the first survey's (as a walk
// on another day sees them), so a query's channels find their best matches in either survey.
map::RouteMap DoubledMap() {
  map::RouteMap m = PositionedMap();
  std::mt19937_64 rng(9);
  std::normal_distribution<float> g(0, 1);
  std::uniform_real_distribution<double> u(0, 1);
  AddSecondSurveyFrames(&m);
  map::Channel& a = m.channels[0];
  map::Channel& b = m.channels[1];
  for (int j = 0; j < kFrames; ++j) {
    for (int k = 0; k < 8; ++k)
      a.f32.push_back(a.f32[static_cast<size_t>(j * 8 + k)] + 0.4f * g(rng));
    for (int k = 0; k < 4; ++k) {
      uint8_t byte = b.u8[static_cast<size_t>(j * 4 + k)];
      for (int bit = 0; bit < 8; ++bit) {
        if (u(rng) < 0.1) byte ^= static_cast<uint8_t>(1u << bit);
      }
      b.u8.push_back(byte);
    }
  }
  m.grid = {};
  return m;
}

// PositionedMap (or DoubledMap) carrying its null sample, as mapbuild stores it.
map::RouteMap CalibratedMap(const CalibrationOptions& options = {}, bool doubled = false) {
  map::RouteMap m = doubled ? DoubledMap() : PositionedMap();
  auto cal = CalibrateRouteMap(m, options);
  REQUIRE(cal.ok());
  m.calibration = *cal;
  return m;
}

// The tuner's parameters for the cone and decision rule `matcher` runs with; `weights` in the
// matcher's channel order.
ScoreParams ScoreParamsOf(const Matcher& matcher, std::vector<double> weights) {
  ScoreParams sp;
  sp.weights = std::move(weights);
  sp.n_q = *matcher.options().n_q;
  sp.v_min = *matcher.options().v_min;
  sp.v_max = *matcher.options().v_max;
  sp.decision = matcher.options().decision;
  return sp;
}

// A matcher over the three channels, each of weight 1, fed descriptors (no extractors); the
// calibrated decision by default.
MatcherOptions ThreeChannelOptions() {
  MatcherOptions mo;
  mo.create_extractors = false;
  mo.weights = {{"gist/color", 1.0}, {"ldb/color", 1.0}, {"bow/color", 1.0}};
  return mo;
}

// A matcher on `view` with `mo`, and the tuning problem of `walks` (empty) walks to record.
struct MatcherAndProblem {
  Matcher matcher;
  TuningProblem problem;
};
MatcherAndProblem MakeMatcherAndProblem(const std::shared_ptr<const MapView>& view,
                                        const MatcherOptions& mo, size_t walks) {
  auto matcher = Matcher::Create(view, mo);
  REQUIRE(matcher.ok());
  auto problem = MakeTuningProblem(*view, mo);
  REQUIRE(problem.ok());
  problem->queries.resize(walks);
  return {std::move(matcher).value(), std::move(problem).value()};
}

// Records a walk's stationary flags as ComputeQueryMatches does: one entry per subset of the
// dense channels, each the matcher's own flags for it (a tuned weight of 0 leaves a channel
// out). The walks here have gist and ldb first and, with three channels, BoW third, which
// never counts.
void RecordStationaryFlags(const Matcher& matcher,
                           const std::vector<std::map<std::string, Descriptor>>& walk,
                           const std::vector<map::GnssFix>& fixes, QueryMatches* q) {
  for (const uint32_t mask : {0b01u, 0b10u, 0b11u}) {
    std::vector<bool> counted(matcher.channels().size(), false);
    counted[0] = (mask & 1u) != 0;
    counted[1] = (mask & 2u) != 0;
    auto flags = matcher.StationaryFlags(walk, fixes, &counted);
    REQUIRE(flags.ok());
    q->stationary[mask] = *flags;
  }
}

// The walk: queries 0-13 on frames 0-13 (noisy descriptors), 14-21 off the route with fixes
// beside it (the gate holds frames; descriptors of no map place), 22-25 far away (empty gate),
// 26-39 back on frames 26-39. Returns the matcher's results; fills the problem's walk.
// Appends a matcher result to a recorded walk as ComputeQueryMatches records it: each
// channel's best frame and vote weight, whether the gate was empty, and the gate.
void RecordResult(const MatchResult& r, QueryMatches* q) {
  std::vector<int64_t> best;
  std::vector<double> vote;
  for (const ChannelMatch& c : r.channels) {
    best.push_back(c.frame);
    vote.push_back(c.vote_weight);
  }
  q->best.push_back(best);
  q->vote_weight.push_back(vote);
  q->empty_gate.push_back(r.status == MatchStatus::kNoCandidates ? 1 : 0);
  q->gate.push_back(r.gate_frames);
}

// Which queries of RunWalk carry a fix: every one, none, or some (queries 0-6, the far-away
// queries 22-25 with their empty gates and 30-33: gated and ungated queries in turn).
enum class Fixes { kAll, kNone, kSome };

std::vector<MatchResult> RunWalk(const map::RouteMap& m, Matcher* matcher, QueryMatches* q,
                                 Fixes fixes_of = Fixes::kAll) {
  std::mt19937_64 rng(21);
  std::normal_distribution<float> g(0, 1);
  std::uniform_real_distribution<double> u(0, 1);
  std::vector<MatchResult> results;
  matcher->Reset();
  q->name = "off-route walk";
  Descriptor a, b;
  std::vector<uint8_t> stationary;  // Both channels (dense, positive weight) count.
  std::vector<std::map<std::string, Descriptor>> walk;
  std::vector<map::GnssFix> fixes;
  map::GnssFix last_fix;
  int last_place = 0;  // Where a standing walker stands.
  for (int i = 0; i < kFrames; ++i) {
    const bool off = i >= 14 && i < 22;
    const bool away = i >= 22 && i < 26;
    const bool with_fix = fixes_of == Fixes::kAll ||
                          (fixes_of == Fixes::kSome && (i < 7 || away || (i >= 30 && i < 34)));
    // The walker stands still for a while on the route and off it: the picture of the query
    // before, again (stationary under the calibrated decision).
    const bool standing = (i >= 7 && i < 10) || (i >= 17 && i < 20);
    if (!standing) {
      a = Descriptor{};
      b = Descriptor{};
      last_place = i;
      for (int k = 0; k < 8; ++k) {
        a.f32.push_back(off ? g(rng) : m.channels[0].f32[i * 8 + k] + 0.6f * g(rng));
      }
      for (int k = 0; k < 4; ++k) {
        uint8_t byte = off ? static_cast<uint8_t>(rng()) : m.channels[1].u8[i * 4 + k];
        for (int bit = 0; bit < 8; ++bit) {
          if (u(rng) < 0.2) byte ^= static_cast<uint8_t>(1u << bit);
        }
        b.u8.push_back(byte);
      }
      last_fix = m.frames[i].fix;
      if (away) last_fix.lon_deg += 0.009;  // 500 m east.
    }
    if (!with_fix) last_fix = map::GnssFix{};
    walk.push_back({{"gist/color", a}, {"ldb/color", b}});
    fixes.push_back(last_fix);
    MatchResult r = matcher->PushDescriptors(walk.back(), last_fix);
    REQUIRE(r.status != MatchStatus::kError);
    REQUIRE((r.status == MatchStatus::kNoCandidates) == (away && with_fix));
    CHECK(r.stationary == (standing && matcher->options().decision == DecisionRule::kCalibrated));
    RecordResult(r, q);
    stationary.push_back(r.stationary ? 1 : 0);
    // The place (where a standing walker stands) is in the map in every survey that shows it.
    std::vector<int64_t> truth;
    if (!off && !away) {
      truth.push_back(last_place);
      if (static_cast<int>(m.frames.size()) >= 2 * kFrames) truth.push_back(last_place + kFrames);
    }
    q->ground_truth.true_db.push_back(truth);
    results.push_back(r);
  }
  if (matcher->options().decision == DecisionRule::kCalibrated) {
    CHECK(std::count(stationary.begin(), stationary.end(), 1) == 6);  // Not vacuous.
    RecordStationaryFlags(*matcher, walk, fixes, q);
    CHECK(q->stationary[0b11] == stationary);
  }
  return results;
}

// A problem holding one walk (RunWalk) recorded as ComputeQueryMatches records it: every
// channel searched at weight 1, under the calibrated decision, with `n_q` (0 = the map's).
struct Recorded {
  map::RouteMap map;
  std::shared_ptr<const MapView> view;
  MatcherOptions record;
  TuningProblem problem;
  std::vector<MatchResult> results;
};
Recorded RecordWalk(const map::RouteMap& m, int n_q = 0) {
  Recorded r;
  r.map = m;
  auto v = MapView::FromRouteMap(m);
  REQUIRE(v.ok());
  r.view = *v;
  const std::shared_ptr<const MapView>& view = r.view;
  r.record.create_extractors = false;
  r.record.weights = {{"gist/color", 1.0}, {"ldb/color", 1.0}};
  if (n_q > 0) r.record.n_q = n_q;
  auto recorder = Matcher::Create(view, r.record);
  REQUIRE(recorder.ok());
  auto problem = MakeTuningProblem(*view, r.record);
  REQUIRE(problem.ok());
  r.problem = std::move(problem).value();
  r.problem.queries.resize(1);
  r.results = RunWalk(m, &*recorder, &r.problem.queries[0]);
  AttachSamePlace(*view, &r.problem);
  return r;
}

void CheckSameFigures(const Evaluation& e, const EvaluationSummary& s,
                      const std::vector<ThresholdMetrics>& curve) {
  const ThresholdMetrics& t = s.at_threshold;
  CHECK(t.tp == e.tp);
  CHECK(t.fp == e.fp);
  CHECK(t.fn == e.fn);
  CHECK(t.tn == e.tn);
  CHECK(t.precision == e.precision);
  CHECK(t.recall == e.recall);
  CHECK(t.f1 == e.f1);
  CHECK(t.false_alarms == e.false_alarms);
  CHECK(((std::isnan(t.false_alarm_rate) && std::isnan(e.false_alarm_rate)) ||
         t.false_alarm_rate == e.false_alarm_rate));
  CHECK(((std::isnan(t.inmap_precision) && std::isnan(e.inmap_precision)) ||
         t.inmap_precision == e.inmap_precision));
  CHECK(t.inmap_recall == e.inmap_recall);
  CHECK(((std::isnan(t.mean_localization_error_frames) && std::isnan(e.mean_error)) ||
         t.mean_localization_error_frames == Approx(e.mean_error)));
  CHECK(s.average_precision == Approx(e.auc_pr).margin(1e-12));
  CHECK(s.recall_at_full_precision == e.recall_at_100p);
  // The tuner's curve is the evaluation's, preceded by the "report nothing" point.
  REQUIRE(curve.size() == e.pr_curve.size() + 1);
  for (size_t k = 0; k < e.pr_curve.size(); ++k) {
    INFO("curve point " << k);
    CHECK(curve[k + 1].tp == e.pr_curve[k].tp);
    CHECK(curve[k + 1].fp == e.pr_curve[k].fp);
    CHECK(curve[k + 1].precision == e.pr_curve[k].precision);
    CHECK(curve[k + 1].recall == e.pr_curve[k].recall);
    CHECK(curve[k + 1].false_alarms == e.pr_curve[k].false_alarms);
  }
}

TEST_CASE("the tuner's figures equal the evaluation's for the same walk (paper decision)",
          "[tuning][evaluation][consistency]") {
  const map::RouteMap m = PositionedMap();
  auto view = MapView::FromRouteMap(m);
  REQUIRE(view.ok());
  for (const double threshold : {0.2, 0.45, 0.7}) {
    INFO("threshold " << threshold);
    MatcherOptions mo;
    mo.decision = DecisionRule::kPaper;
    mo.create_extractors = false;
    mo.n_q = 4;
    mo.threshold = threshold;
    mo.weights = {{"gist/color", 0.7}, {"ldb/color", 0.3}};
    auto matcher = Matcher::Create(*view, mo);
    REQUIRE(matcher.ok());
    TuningProblem p;
    p.channels = matcher->channels();
    p.num_frames = kFrames;
    p.queries.resize(1);
    const std::vector<MatchResult> results = RunWalk(m, &*matcher, &p.queries[0]);
    p.queries[0].vote_weight.clear();  // The paper's rule: every vote weighs 1.
    REQUIRE(p.Validate().ok());
    for (const int tol : {0, 2}) {
      INFO("tolerance " << tol);
      EvaluationOptions eo;
      eo.tolerance = tol;
      auto e = Evaluate(results, p.queries[0].ground_truth, eo);
      REQUIRE(e.ok());
      REQUIRE(e->false_alarms > 0);  // The walk exercises every class.
      const ScoreParams sp = ScoreParamsOf(*matcher, {0.7, 0.3});
      auto s = EvaluateParams(p, sp, threshold, tol, "given");
      REQUIRE(s.ok());
      auto outcomes = ScoreWithCone(p, sp, tol);
      REQUIRE(outcomes.ok());
      CheckSameFigures(*e, *s, PrecisionRecallCurve(*outcomes));
    }
  }
}

TEST_CASE("the tuner decides and scores as the matcher under the calibrated decision",
          "[tuning][evaluation][consistency][calibrated]") {
  // The map carries its null sample (as mapbuild stores it); the matcher and the tuner both
  // use it. Vote weights are recorded from the matcher's results (as ComputeQueryMatches does).
  // With the default sample the 40-frame map is too short for gate nulls (gated queries take
  // the whole-map rule); with a small exclusion its gates of 7-8 frames use them.
  // On the doubled map (two surveys of the route) the same-place rule (calibration.h) shapes
  // the sample and the rivals: the tuner must still decide as the matcher.
  const bool small_exclusion = GENERATE(false, true);
  const bool doubled = GENERATE(false, true);
  // Without a fix (ungated) a query may continue the previous query's track (TrackConfidence);
  // a gated query, an empty gate and a stationary one hand it on differently.
  const Fixes fixes_of = GENERATE(Fixes::kAll, Fixes::kNone, Fixes::kSome);
  CalibrationOptions co;
  if (small_exclusion) {
    co.walk_length = 10;
    co.exclusion_radius_frames = 6;
    co.rival_radius_frames = 2;
  }
  const map::RouteMap m = CalibratedMap(co, doubled);
  auto view = MapView::FromRouteMap(m);
  REQUIRE(view.ok());
  INFO("exclusion " << co.exclusion_radius_frames << (doubled ? ", doubled map" : "") << ", fixes "
                    << static_cast<int>(fixes_of));
  int stepped = 0;  // Queries told the frame before their window's winner.
  for (const int n_q : {1, 4, 12}) {
    for (const double threshold : {0.5, 0.8, 0.95}) {
      INFO("n_q " << n_q << ", confidence threshold " << threshold);
      MatcherOptions mo;
      mo.create_extractors = false;
      mo.n_q = n_q;
      mo.confidence_threshold = threshold;
      mo.weights = {{"gist/color", 0.6}, {"ldb/color", 0.4}};
      auto matcher = Matcher::Create(*view, mo);
      REQUIRE(matcher.ok());
      REQUIRE(matcher->options().decision == DecisionRule::kCalibrated);
      auto problem = MakeTuningProblem(**view, mo);
      REQUIRE(problem.ok());
      REQUIRE(problem->calibration != nullptr);
      TuningProblem& p = *problem;
      p.queries.resize(1);
      const std::vector<MatchResult> results = RunWalk(m, &*matcher, &p.queries[0], fixes_of);
      REQUIRE(p.Validate().ok());
      CHECK(p.calibration->places_shown_twice == doubled);
      AttachSamePlace(**view, &p);
      CHECK((p.same_place != nullptr) == doubled);
      if (doubled) {  // Not vacuous: the channels' best matches lie in both surveys.
        int in_second = 0, in_first = 0;
        for (const auto& row : p.queries[0].best) {
          for (const int64_t b : row) {
            in_second += b >= kFrames;
            in_first += b >= 0 && b < kFrames;
          }
        }
        CHECK(in_second >= 5);
        CHECK(in_first >= 5);
      }
      int with_gate_null = 0;
      for (const MatchResult& r : results) {
        with_gate_null += r.gated && problem->calibration->GateNullFor(
                                         r.gate_frames, p.segment_starts, p.num_frames) >= 0;
      }
      // A window longer than the small sample keeps honest (MaxWindow 4) gets a sample of its
      // own, with the exclusion widened to n_q + rival radius: too wide for gate nulls here.
      CHECK(MaxWindow(problem->calibration->options) >= n_q);
      CHECK((with_gate_null > 0) ==
            (fixes_of != Fixes::kNone && small_exclusion && n_q <= MaxWindow(co)));
      // Tracks are continued by ungated queries only (raised values: the test of the track
      // below; on these noisy 40-frame walks every window that continues one already ranks
      // at the top).
      for (const MatchResult& r : results) {
        if (r.gated) CHECK_FALSE(r.continues_track);
        if (!r.continues_track && r.status != MatchStatus::kNoCandidates)
          CHECK(r.confidence == r.window_confidence);
      }
      // Walkers are lost here (SinceLost: two unsupported queries in a row) and judged on what
      // they saw since, gated ones against the gate's null too: the comparison below covers
      // that state with the rest. Not vacuous with the longest window (with n_q = 1 the window
      // renews at once).
      int lost = 0, since = 0, gated_since = 0;
      for (const MatchResult& r : results) {
        lost += r.lost;
        since += r.since_lost > 0 && r.window_confidence > 0;
        gated_since += r.since_lost > 0 && r.gated;
        if (n_q == 1) CHECK(r.since_lost == 0);
      }
      if (n_q == 12) {
        CHECK(lost > 0);
        CHECK(since > 0);
        if (fixes_of == Fixes::kAll) CHECK(gated_since > 0);
      }
      const ScoreParams sp = ScoreParamsOf(*matcher, {0.6, 0.4});
      auto outcomes = ScoreWithCone(p, sp, 0);
      REQUIRE(outcomes.ok());
      REQUIRE(outcomes->size() == results.size());
      int reported = 0;
      for (size_t i = 0; i < results.size(); ++i) {
        INFO("query " << i);
        const TuneOutcome& o = (*outcomes)[i];
        const bool tuner_reports = DecideOutcome(false, o.has_votes ? 0 : kNoMatch, o.score,
                                                 threshold) == MatchStatus::kMatched;
        CHECK(tuner_reports == results[i].matched());
        reported += tuner_reports;
        if (results[i].status != MatchStatus::kNoCandidates) {
          CHECK(o.fused_score == results[i].score);
          CHECK(o.score == results[i].confidence);
          // The tuner judges the place the matcher tells (ConeScorer::ReportedPlace).
          const map::GroundTruth& gt = p.queries[0].ground_truth;
          const int64_t told = results[i].best_frame;
          CHECK(o.accepted == (told != kNoMatch && gt.Accepts(i, told, 0)));
          if (told != kNoMatch && gt.InMap(i)) CHECK(o.error_frames == gt.Distance(i, told));
          stepped += told != results[i].window_winner;
        }
      }
      if (n_q <= 4) CHECK(reported > 0);  // Not a vacuous comparison.
      EvaluationOptions eo;
      eo.tolerance = 0;
      auto e = Evaluate(results, p.queries[0].ground_truth, eo);
      REQUIRE(e.ok());
      auto s = EvaluateParams(p, sp, threshold, 0, "given");
      REQUIRE(s.ok());
      CheckSameFigures(*e, *s, PrecisionRecallCurve(*outcomes));
      // Without vote weights the calibrated decision cannot be scored: an error, not a guess.
      TuningProblem bare = p;
      bare.queries[0].vote_weight.clear();
      CHECK_FALSE(ScoreWithCone(bare, sp, 0).ok());
    }
  }
  // The comparison covers the place told behind the winner (3-18 queries per walk set; none
  // on the doubled map without fixes, whose channels seldom agree within the winner's survey).
  if (!(doubled && fixes_of == Fixes::kNone)) CHECK(stepped > 0);
}

TEST_CASE("the tuner continues a placed walker's track as the matcher does",
          "[tuning][evaluation][consistency][calibrated]") {
  // A 200-frame map of three channels with fixes 10 m apart; each walk follows frames 60..
  // exactly. Its first windows, shorter than n_q, rank higher against their own nulls than the
  // full ones, so the track raises the later queries' confidence to the first one's until
  // something clears it. Walk 0: a standing walker (keeps the track), then a far-away fix
  // (an empty gate: clears it), then places the map does not hold; walk 1: a gated stretch
  // (clears it), then ungated again; walk 2: gated first (its first windows rank highest, as
  // gated queries against the gate null), then ungated, which must not inherit those ranks.
  // The tuner's values equal the matcher's confidences, query for query.
  std::mt19937_64 rng(17), other_rng(18);
  testing::SyntheticMapOptions so = testing::SmallMapOptions({200});
  so.offset_m = [](int, int64_t, int64_t j) { return std::pair{0.0, 10.0 * j}; };
  const map::RouteMap m = testing::SyntheticMap(rng, so);
  so.segment_sizes = {40};
  so.offset_m = {};
  const map::RouteMap elsewhere = testing::SyntheticMap(other_rng, so);
  auto view = MapView::FromRouteMap(m);
  REQUIRE(view.ok());
  MatcherAndProblem mp = MakeMatcherAndProblem(*view, ThreeChannelOptions(), 3);
  Matcher& matcher = mp.matcher;
  TuningProblem& p = mp.problem;
  std::vector<std::vector<MatchResult>> results(3);
  for (int w = 0; w < 3; ++w) {
    QueryMatches& q = p.queries[static_cast<size_t>(w)];
    q.name = "track walk " + std::to_string(w);
    matcher.Reset();
    std::vector<std::map<std::string, Descriptor>> walk;
    std::vector<map::GnssFix> fixes;
    int64_t place = 60;
    for (int k = 0; k < 40; ++k) {
      const bool standing = w == 0 && (k == 8 || k == 9);  // The picture of query 7 again.
      const bool far = w == 0 && k == 15;                  // An empty gate.
      const bool off = w == 0 && k >= 25 && k < 29;        // Places not in the map.
      const bool gated = (w == 1 && k >= 12 && k < 16) || (w == 2 && k < 4);
      if (!standing && !off) ++place;
      walk.push_back(off        ? testing::DescriptorsOf(elsewhere, k)
                     : standing ? walk.back()
                                : testing::DescriptorsOf(m, place));
      map::GnssFix fix;
      if (gated || far) fix = m.frames[static_cast<size_t>(place)].fix;
      if (far) fix.lon_deg += 0.05;
      fixes.push_back(fix);
      const MatchResult r = matcher.PushDescriptors(walk.back(), fix);
      REQUIRE(r.status != MatchStatus::kError);
      REQUIRE((r.status == MatchStatus::kNoCandidates) == far);
      REQUIRE(r.gated == (gated || far));
      REQUIRE(r.stationary == standing);
      RecordResult(r, &q);
      q.ground_truth.true_db.push_back(off ? std::vector<int64_t>{} : std::vector<int64_t>{place});
      results[static_cast<size_t>(w)].push_back(r);
    }
    RecordStationaryFlags(matcher, walk, fixes, &q);
  }
  REQUIRE(p.Validate().ok());
  // Whether the track raised query k of walk w above its own window's confidence.
  auto raised = [&](int w, int k) {
    const MatchResult& r = results[static_cast<size_t>(w)][static_cast<size_t>(k)];
    return r.continues_track && r.confidence > r.window_confidence;
  };
  int raised_before = 0;
  for (int k = 1; k < 8; ++k) raised_before += raised(0, k);
  CHECK(raised_before >= 5);  // Not vacuous.
  CHECK(raised(0, 10));       // Across the standing walker: the track is kept.
  CHECK(raised(0, 14));
  for (int k = 16; k < 40; ++k) CHECK_FALSE(raised(0, k));  // The empty gate cleared it.
  CHECK(raised(1, 11));
  for (int k = 12; k < 40; ++k) CHECK_FALSE(raised(1, k));  // The gated stretch cleared it.
  // The ungated queries after the gated start carry only their own ranks: none exceeds the
  // highest window rank among them so far. Not vacuous: the gated start ranks above all of
  // them, so a gated query passing its confidence on would raise them.
  CHECK_FALSE(results[2][4].continues_track);
  double highest = 0.0;
  for (int k = 4; k < 40; ++k) {
    const MatchResult& r = results[2][static_cast<size_t>(k)];
    highest = std::max(highest, r.window_confidence);
    CHECK(r.confidence <= highest);
  }
  CHECK(results[2][3].confidence > highest);
  auto outcomes = ScoreWithCone(p, ScoreParamsOf(matcher, {1.0, 1.0, 1.0}), 0);
  REQUIRE(outcomes.ok());
  size_t o = 0;
  for (int w = 0; w < 3; ++w) {
    for (const MatchResult& r : results[static_cast<size_t>(w)]) {
      INFO("walk " << w << " query " << r.query_index << " continues " << r.continues_track);
      REQUIRE(o < outcomes->size());
      if (r.status != MatchStatus::kNoCandidates) CHECK((*outcomes)[o].score == r.confidence);
      ++o;
    }
  }
  CHECK(o == outcomes->size());
}

TEST_CASE("the tuner ends a creeping walker's track as the matcher does",
          "[tuning][evaluation][consistency][calibrated]") {
  // The walk of the test above, without fixes, on a matcher that does not look for standing
  // walkers: 4 queries along frames 61..64, then the walker creeps on at one frame per four
  // queries (the same picture four times, counted as new votes), slower than the cone's
  // v_min. The track carries the first queries' confidence only while the chain keeps up with
  // v_min from its source (TrackConfidence); the tuner must end it at the same queries.
  std::mt19937_64 rng(17);
  testing::SyntheticMapOptions so = testing::SmallMapOptions({200});
  const map::RouteMap m = testing::SyntheticMap(rng, so);
  auto view = MapView::FromRouteMap(m);
  REQUIRE(view.ok());
  MatcherOptions mo = ThreeChannelOptions();
  mo.stationary_fraction = 0.0;
  MatcherAndProblem mp = MakeMatcherAndProblem(*view, mo, 1);
  Matcher& matcher = mp.matcher;
  TuningProblem& p = mp.problem;
  QueryMatches& q = p.queries[0];
  q.name = "creeping walk";
  std::vector<std::map<std::string, Descriptor>> walk;
  std::vector<map::GnssFix> fixes;
  std::vector<MatchResult> results;
  for (int k = 0; k < 40; ++k) {
    const int64_t place = k < 4 ? 61 + k : 65 + (k - 4) / 4;
    walk.push_back(testing::DescriptorsOf(m, place));
    fixes.emplace_back();
    const MatchResult r = matcher.PushDescriptors(walk.back(), fixes.back());
    REQUIRE(r.status != MatchStatus::kError);
    REQUIRE_FALSE(r.stationary);
    RecordResult(r, &q);
    q.ground_truth.true_db.push_back({place});
    results.push_back(r);
  }
  RecordStationaryFlags(matcher, walk, fixes, &q);
  REQUIRE(p.Validate().ok());
  // Queries whose every other condition of the track holds (TrackConfidence: own confidence,
  // a step of 0 .. v_max from the previous winner, most channels near) but which do not
  // continue it: the progress the chain lacks ended it there. Not vacuous: there is one, the
  // previous query's confidence was higher than its own (so the end changed its value), and
  // the track raised queries before it.
  const int64_t radius = p.calibration->options.rival_radius_frames;
  const double v_max = *matcher.options().v_max;
  int ended = 0, raised = 0;
  for (size_t k = 1; k < results.size(); ++k) {
    const MatchResult& r = results[k];
    const MatchResult& prev = results[k - 1];
    raised += r.continues_track && r.confidence > r.window_confidence;
    int near = 0;
    for (const ChannelMatch& c : r.channels) near += std::abs(c.frame - r.window_winner) <= radius;
    const int64_t step = r.window_winner - prev.window_winner;
    const bool others_hold = r.window_confidence > 0 && prev.window_winner != kNoMatch &&
                             r.window_winner != kNoMatch && step >= 0 &&
                             static_cast<double>(step) <= v_max && near >= 2;
    if (others_hold && !r.continues_track && prev.confidence > r.window_confidence) ++ended;
  }
  CHECK(raised >= 3);
  CHECK(ended >= 1);
  auto outcomes = ScoreWithCone(p, ScoreParamsOf(matcher, {1.0, 1.0, 1.0}), 0);
  REQUIRE(outcomes.ok());
  REQUIRE(outcomes->size() == results.size());
  for (size_t k = 0; k < results.size(); ++k) {
    INFO("query " << k << " continues " << results[k].continues_track);
    CHECK((*outcomes)[k].score == results[k].confidence);
  }
}

TEST_CASE("the tuner judges a lost walker on what they saw since, as the matcher does",
          "[tuning][evaluation][consistency][calibrated]") {
  // Walks of a 200-frame map of three channels without fixes: frames 60..79 exactly, then
  // `away` places the map does not hold, then the route again from frame 80 + away (the walker
  // rejoins it further on). Two unsupported queries in a row make the walker lost
  // (SinceLost): their track ends and the next n_q - 1 queries are capped by the rank of what
  // they saw since. The tuner's values equal the matcher's confidences, query for query.
  std::mt19937_64 rng(17), other_rng(18);
  testing::SyntheticMapOptions so = testing::SmallMapOptions({200});
  const map::RouteMap m = testing::SyntheticMap(rng, so);
  so.segment_sizes = {40};
  const map::RouteMap elsewhere = testing::SyntheticMap(other_rng, so);
  auto view = MapView::FromRouteMap(m);
  REQUIRE(view.ok());
  const std::vector<int> aways = {2, 4, 8};
  MatcherAndProblem mp = MakeMatcherAndProblem(*view, ThreeChannelOptions(), aways.size());
  Matcher& matcher = mp.matcher;
  TuningProblem& p = mp.problem;
  const int64_t n_q = *matcher.options().n_q;
  std::vector<std::vector<MatchResult>> results(aways.size());
  int lost = 0, capped = 0, reported_since = 0;
  for (size_t w = 0; w < aways.size(); ++w) {
    QueryMatches& q = p.queries[w];
    q.name = "walk away " + std::to_string(aways[w]);
    matcher.Reset();
    std::vector<std::map<std::string, Descriptor>> walk;
    std::vector<map::GnssFix> fixes;
    for (int k = 0; k < 50; ++k) {
      const bool off = k >= 20 && k < 20 + aways[w];
      const int64_t place = 60 + k;
      walk.push_back(off ? testing::DescriptorsOf(elsewhere, k) : testing::DescriptorsOf(m, place));
      fixes.emplace_back();
      const MatchResult r = matcher.PushDescriptors(walk.back(), fixes.back());
      REQUIRE(r.status != MatchStatus::kError);
      REQUIRE_FALSE(r.stationary);
      RecordResult(r, &q);
      q.ground_truth.true_db.push_back(off ? std::vector<int64_t>{} : std::vector<int64_t>{place});
      results[w].push_back(r);
      INFO("walk " << w << " query " << k);
      CHECK(r.since_lost < n_q);
      if (r.lost) CHECK_FALSE(r.current_support);
      lost += r.lost;
      // The window's own rank, before the cap: capped where what the walker saw since the
      // loss ranks lower.
      const int64_t length = std::min<int64_t>(k + 1, n_q);
      const double window_rank =
          r.current_support && !r.against_direction
              ? ScoreConfidence(matcher.ungated_null_scores(length), r.consensus)
              : 0.0;
      if (r.since_lost == 0) CHECK(r.window_confidence == window_rank);
      if (r.since_lost > 0) {
        CHECK(r.window_confidence <= window_rank);
        capped += r.window_confidence < window_rank;
        reported_since += r.matched();
      }
    }
    RecordStationaryFlags(matcher, walk, fixes, &q);
  }
  REQUIRE(p.Validate().ok());
  CHECK(lost >= 2);            // Not vacuous: walkers were lost...
  CHECK(capped >= 1);          // ...the cap lowered a confidence...
  CHECK(reported_since >= 1);  // ...and the walker was found again before the window renewed.
  auto outcomes = ScoreWithCone(p, ScoreParamsOf(matcher, {1.0, 1.0, 1.0}), 0);
  REQUIRE(outcomes.ok());
  size_t o = 0;
  for (size_t w = 0; w < aways.size(); ++w) {
    for (const MatchResult& r : results[w]) {
      INFO("walk " << w << " query " << r.query_index << " since lost " << r.since_lost);
      REQUIRE(o < outcomes->size());
      CHECK((*outcomes)[o].score == r.confidence);
      ++o;
    }
  }
  CHECK(o == outcomes->size());
}

TEST_CASE("the tuner finds current support in another survey of the place as the matcher does",
          "[tuning][consistency][calibrated]") {
  // Two surveys of the route at the same places (3 m apart) whose descriptors are unrelated
  // (two days). The walk follows the second survey, then its queries are the first survey's
  // next places: for a few queries the window's line still wins in the second survey, carried
  // there by older votes, while the latest query sees that place only in the first survey.
  map::RouteMap m = PositionedMap();
  AddSecondSurveyFrames(&m);
  std::mt19937_64 rng(10);
  testing::AddRandomDenseChannels(&rng, &m);
  m.grid = {};
  auto cal = CalibrateRouteMap(m, {});
  REQUIRE(cal.ok());
  m.calibration = *cal;
  auto view = MapView::FromRouteMap(m);
  REQUIRE(view.ok());
  MatcherOptions mo;
  mo.create_extractors = false;
  mo.weights = {{"gist/color", 0.6}, {"ldb/color", 0.4}};
  mo.n_q = 8;
  auto matcher = Matcher::Create(*view, mo);
  REQUIRE(matcher.ok());
  auto problem = MakeTuningProblem(**view, mo);
  REQUIRE(problem.ok());
  REQUIRE(problem->calibration->places_shown_twice);
  problem->queries.resize(1);
  QueryMatches& q = problem->queries[0];
  q.name = "two surveys";
  std::vector<std::map<std::string, Descriptor>> walk;
  std::vector<MatchResult> results;
  auto row = [&](int64_t j) {
    Descriptor a, b;
    for (int k = 0; k < 8; ++k) a.f32.push_back(m.channels[0].f32[static_cast<size_t>(j * 8 + k)]);
    for (int k = 0; k < 4; ++k) b.u8.push_back(m.channels[1].u8[static_cast<size_t>(j * 4 + k)]);
    return std::map<std::string, Descriptor>{{"gist/color", a}, {"ldb/color", b}};
  };
  int by_twin = 0;
  for (int i = 0; i < 20; ++i) {
    const int64_t place = 5 + i;
    const int64_t frame = i < 12 ? kFrames + place : place;  // Second survey, then the first.
    walk.push_back(row(frame));
    const MatchResult r = matcher->PushDescriptors(walk.back());
    REQUIRE(r.status != MatchStatus::kError);
    std::vector<int64_t> best;
    std::vector<double> vote;
    bool near_in_segment = false;
    for (const ChannelMatch& c : r.channels) {
      best.push_back(c.frame);
      vote.push_back(c.vote_weight);
      near_in_segment = near_in_segment || (c.vote_weight > 0 && r.window_winner != kNoMatch &&
                                            (c.frame >= kFrames) == (r.window_winner >= kFrames) &&
                                            std::abs(c.frame - r.window_winner) <= 5);
    }
    by_twin += r.current_support && !near_in_segment;
    q.best.push_back(best);
    q.vote_weight.push_back(vote);
    q.empty_gate.push_back(0);
    q.gate.emplace_back();
    q.ground_truth.true_db.push_back({place, kFrames + place});
    results.push_back(r);
  }
  RecordStationaryFlags(*matcher, walk, std::vector<map::GnssFix>(walk.size()), &q);
  REQUIRE(problem->Validate().ok());
  // Without the votes' same-place rows the tuner cannot decide as the matcher: refused.
  auto unattached = ScoreWithCone(*problem, ScoreParamsOf(*matcher, {0.6, 0.4}), 0);
  REQUIRE_FALSE(unattached.ok());
  CHECK_THAT(unattached.status().message(), Catch::Contains("AttachSamePlace"));
  AttachSamePlace(**view, &*problem);
  REQUIRE(problem->same_place != nullptr);
  CHECK(by_twin >= 1);  // Not vacuous: some winner is supported from the other survey only.
  const ScoreParams sp = ScoreParamsOf(*matcher, {0.6, 0.4});
  auto outcomes = ScoreWithCone(*problem, sp, 0);
  REQUIRE(outcomes.ok());
  REQUIRE(outcomes->size() == results.size());
  for (size_t i = 0; i < results.size(); ++i) {
    INFO("query " << i << " winner " << results[i].window_winner);
    CHECK((*outcomes)[i].score == results[i].confidence);
  }
  // Saved and loaded, the matches are scored alike once their rows are attached again.
  test::TempDir dir;
  REQUIRE(WriteTuningProblem(*problem, dir.File("m.json")).ok());
  auto loaded = ReadTuningProblem(dir.File("m.json"));
  REQUIRE(loaded.ok());
  loaded->calibration = problem->calibration;
  CHECK(loaded->same_place == nullptr);
  AttachSamePlace(**view, &*loaded);
  auto again = ScoreWithCone(*loaded, sp, 0);
  REQUIRE(again.ok());
  for (size_t i = 0; i < results.size(); ++i) CHECK((*again)[i].score == (*outcomes)[i].score);
}

TEST_CASE("the tuner refuses a walk against the map's direction as the matcher does",
          "[tuning][consistency][calibrated]") {
  // The route walked back (frames 39 .. 0, noisy descriptors), with fixes (small gates: the
  // reverse cone restricted to the gate) and without (ungated).
  const bool with_fixes = GENERATE(false, true);
  INFO((with_fixes ? "gated" : "ungated"));
  const map::RouteMap m = CalibratedMap();
  auto view = MapView::FromRouteMap(m);
  REQUIRE(view.ok());
  MatcherOptions mo;
  mo.create_extractors = false;
  mo.n_q = 6;
  mo.weights = {{"gist/color", 0.6}, {"ldb/color", 0.4}};
  auto matcher = Matcher::Create(*view, mo);
  REQUIRE(matcher.ok());
  auto problem = MakeTuningProblem(**view, mo);
  REQUIRE(problem.ok());
  problem->queries.resize(1);
  QueryMatches& q = problem->queries[0];
  q.name = "way back";
  std::mt19937_64 rng(12);
  std::normal_distribution<float> g(0, 1);
  std::vector<std::map<std::string, Descriptor>> walk;
  std::vector<map::GnssFix> fixes;
  std::vector<MatchResult> results;
  int against = 0;
  for (int i = 0; i < kFrames; ++i) {
    const int j = kFrames - 1 - i;
    Descriptor a, b;
    for (int k = 0; k < 8; ++k) a.f32.push_back(m.channels[0].f32[j * 8 + k] + 0.5f * g(rng));
    for (int k = 0; k < 4; ++k) b.u8.push_back(m.channels[1].u8[j * 4 + k]);
    walk.push_back({{"gist/color", a}, {"ldb/color", b}});
    fixes.push_back(with_fixes ? m.frames[static_cast<size_t>(j)].fix : map::GnssFix{});
    const MatchResult r = matcher->PushDescriptors(walk.back(), fixes.back());
    REQUIRE(r.status != MatchStatus::kError);
    REQUIRE(r.gated == with_fixes);
    against += r.against_direction;
    RecordResult(r, &q);
    q.ground_truth.true_db.push_back({j});
    results.push_back(r);
  }
  RecordStationaryFlags(*matcher, walk, fixes, &q);
  AttachSamePlace(**view, &*problem);
  REQUIRE(problem->Validate().ok());
  CHECK(against >= kFrames / 2);  // Not vacuous.
  auto outcomes = ScoreWithCone(*problem, ScoreParamsOf(*matcher, {0.6, 0.4}), 0);
  REQUIRE(outcomes.ok());
  REQUIRE(outcomes->size() == results.size());
  for (size_t i = 0; i < results.size(); ++i) {
    INFO("query " << i << " against " << results[i].against_direction);
    CHECK((*outcomes)[i].score == results[i].confidence);
    if (results[i].against_direction) CHECK((*outcomes)[i].score == 0.0);
  }
}

TEST_CASE("a calibrated tuning run: the chosen point is the matcher's figures at the result",
          "[tuning][calibrated][objective]") {
  Recorded rec = RecordWalk(CalibratedMap());
  const map::RouteMap& m = rec.map;
  TuningProblem* problem = &rec.problem;
  for (const bool inmap_objective : {false, true}) {
    INFO("objective " << (inmap_objective ? "inmap-recall-at-precision" : "f1"));
    TuneOptions to;
    to.decision = DecisionRule::kCalibrated;
    to.genetic.population = 16;
    to.genetic.generations = 4;
    to.genetic.restarts = 1;
    to.genetic.elite_count = 2;
    to.v_min_values = {0.4, 0.8};
    to.n_q_min = 1;
    to.n_q_max = 6;
    to.tolerance_frames = 0;
    to.threads = 1;
    if (inmap_objective) {
      to.fitness = FitnessMetric::kInmapRecallAtPrecision;
      to.fitness_target = 0.9;
      to.threshold_objective = ThresholdObjective::kInmapRecallAtPrecision;
      to.required_precision = 0.9;
    }
    auto r = Tune(*problem, to);
    INFO(r.status().ToString());
    REQUIRE(r.ok());
    CHECK(r->params.decision == DecisionRule::kCalibrated);
    if (inmap_objective) CHECK(r->chosen.precision >= 0.9);
    const map::MatcherParams mp = r->ToMatcherParams(40.0, m.matcher);
    REQUIRE(mp.confidence_threshold.has_value());
    CHECK(*mp.confidence_threshold == r->threshold);
    CHECK(mp.threshold == m.matcher.threshold);  // The paper's threshold is kept.
    // The matcher with the tuned parameters (from the map's stored ones, as after --write).
    map::RouteMap tuned = m;
    tuned.matcher = mp;
    auto tuned_view = MapView::FromRouteMap(tuned);
    REQUIRE(tuned_view.ok());
    MatcherOptions mo;
    mo.create_extractors = false;
    auto matcher = Matcher::Create(*tuned_view, mo);
    REQUIRE(matcher.ok());
    CHECK(*matcher->options().confidence_threshold == r->threshold);
    QueryMatches walk;
    const std::vector<MatchResult> results = RunWalk(m, &*matcher, &walk);
    EvaluationOptions eo;
    eo.tolerance = 0;
    auto e = Evaluate(results, walk.ground_truth, eo);
    REQUIRE(e.ok());
    CHECK(r->chosen.tp == e->tp);
    CHECK(r->chosen.fp == e->fp);
    CHECK(r->chosen.fn == e->fn);
    CHECK(r->chosen.tn == e->tn);
    CHECK(r->chosen.false_alarms == e->false_alarms);
    CHECK(r->chosen.precision == e->precision);
    CHECK(r->chosen.inmap_recall == e->inmap_recall);
  }
}

TEST_CASE("the calibrated n_q sweep stops at the longest window the null sample keeps honest",
          "[tuning][calibrated]") {
  Recorded rec = RecordWalk(CalibratedMap());
  const map::RouteMap& m = rec.map;
  TuningProblem* problem = &rec.problem;
  const int64_t longest = MaxWindow(problem->calibration->options);
  REQUIRE(longest == 15);  // Exclusion 20 - rival radius 5.
  TuneOptions to;
  to.decision = DecisionRule::kCalibrated;
  to.search_weights = false;
  to.v_min_values = {};
  to.n_q_min = 10;
  to.n_q_max = 30;
  to.tolerance_frames = 0;
  to.threads = 1;
  auto r = Tune(*problem, to);
  INFO(r.status().ToString());
  REQUIRE(r.ok());
  CHECK(r->n_q_sweep_capped == 15);
  REQUIRE(r->n_q_sweep.size() == 6);
  CHECK(r->n_q_sweep.back().n_q == 15);
  CHECK(r->params.n_q <= 15);
  CHECK(TuneResultToJson(*r)["n_q_sweep_capped"] == 15);
  // Within the limit nothing is capped.
  to.n_q_max = 12;
  auto within = Tune(*problem, to);
  REQUIRE(within.ok());
  CHECK(within->n_q_sweep_capped == 0);
  CHECK_FALSE(TuneResultToJson(*within).contains("n_q_sweep_capped"));
  // A sweep wholly beyond it, or scoring a longer window, is refused, naming the limit.
  to.n_q_min = 16;
  to.n_q_max = 20;
  auto beyond = Tune(*problem, to);
  REQUIRE_FALSE(beyond.ok());
  CHECK_THAT(beyond.status().message(), Catch::Contains("serves n_q 1..15 only"));
  ScoreParams sp;
  sp.decision = DecisionRule::kCalibrated;
  sp.weights = {1.0, 1.0};
  sp.n_q = 16;
  auto scored = ScoreWithCone(*problem, sp, 0);
  REQUIRE_FALSE(scored.ok());
  CHECK_THAT(scored.status().message(), Catch::Contains("which serves n_q 1..15"));
  sp.n_q = 15;
  CHECK(ScoreWithCone(*problem, sp, 0).ok());
  CHECK(problem->calibration_n_q_min == 1);
  CHECK(problem->calibration_n_q_max == 15);
  CHECK_THAT(problem->calibration_id, Catch::StartsWith("stored walk_length=40"));

  // Recorded for a window of 20, the matches were weighed against a sample drawn for that
  // window alone (exclusion 25, walks of 80): the matcher takes the stored one for 1..15 and
  // another drawn sample for every other window, so only n_q = 20 is scored.
  Recorded long_rec = RecordWalk(m, 20);
  TuningProblem* long_problem = &long_rec.problem;
  const std::vector<MatchResult>& long_results = long_rec.results;
  CHECK(long_problem->calibration_n_q_min == 20);
  CHECK(long_problem->calibration_n_q_max == 20);
  CHECK(long_problem->calibration->options.exclusion_radius_frames == 25);
  CHECK_THAT(long_problem->calibration_id, Catch::StartsWith("drawn walk_length=80"));
  for (const int n_q : {10, 15, 19, 21}) {
    sp.n_q = n_q;
    INFO("n_q " << n_q);
    CHECK_FALSE(ScoreWithCone(*long_problem, sp, 0).ok());
  }
  sp.n_q = 20;
  sp.weights = {1.0, 1.0};
  auto at20 = ScoreWithCone(*long_problem, sp, 0);
  REQUIRE(at20.ok());
  for (size_t i = 0; i < long_results.size(); ++i) {  // And it is the matcher's decision.
    if (long_results[i].status == MatchStatus::kNoCandidates) continue;
    CHECK((*at20)[i].score == long_results[i].confidence);
  }
  // The weight search at n_q 1 is refused before it starts; the sweep covers 20 alone.
  TuneOptions lt = to;
  lt.search_weights = true;
  lt.genetic.population = 4;
  lt.genetic.generations = 1;
  lt.genetic.restarts = 1;
  lt.genetic.elite_count = 1;
  auto refused = Tune(*long_problem, lt);
  REQUIRE_FALSE(refused.ok());
  CHECK_THAT(refused.status().message(), Catch::Contains("weight search"));
  lt.search_weights = false;
  lt.n_q_min = 3;
  lt.n_q_max = 30;
  lt.initial.weights = {1.0, 1.0};
  lt.choose_threshold = false;
  auto swept = Tune(*long_problem, lt);
  INFO(swept.status().ToString());
  REQUIRE(swept.ok());
  REQUIRE(swept->n_q_sweep.size() == 1);
  CHECK(swept->n_q_sweep[0].n_q == 20);
  CHECK(swept->params.n_q == 20);
  // Every full window of 20 of this walk has confidence 0 (it beats no null window), so a
  // threshold could report only the walk's first 19 queries: the tuner says so instead of
  // choosing one.
  auto at20_outcomes = ScoreWithCone(*long_problem, swept->params, 0);
  REQUIRE(at20_outcomes.ok());
  CHECK_FALSE(std::any_of(at20_outcomes->begin(), at20_outcomes->end(), [](const TuneOutcome& o) {
    return o.full_window && o.has_votes && o.score > 0.0;
  }));
  CHECK(swept->n_q_sweep[0].fitness == 0.0);
  lt.choose_threshold = true;
  auto refused_threshold = Tune(*long_problem, lt);
  REQUIRE_FALSE(refused_threshold.ok());
  CHECK_THAT(refused_threshold.status().message(),
             Catch::Contains("no full window of the training walks is reported at any "
                             "threshold"));
}

}  // namespace
}  // namespace mpr::match
