// The calibrated decision's null samples against brute-force recomputations: the whole-map
// pseudo-queries, the band of a gated best match, the gate nulls (pseudo-gates, their best
// frames and band contrasts), the gate-size buckets, the matcher's use of them for a small gate,
// and the calibration of the gated confidence on off-route walks near the route.
#include "mpr/match/matcher/calibration.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>
#include <numeric>
#include <random>

#include <catch2/catch.hpp>

#include "mpr/map/core/geodesy.h"
#include "mpr/map/ops/map_ops.h"
#include "mpr/match/matcher/map_view.h"
#include "mpr/match/matcher/matcher.h"
#include "synthetic_map.h"

namespace mpr::match {
namespace {

const std::vector<std::string> kChannels = {"gist/color", "ldb/color", "bow/color"};

map::RouteMap Map(std::mt19937_64& rng, const std::vector<int64_t>& segments, double spacing_m) {
  testing::SyntheticMapOptions o = testing::SmallMapOptions(segments);
  if (spacing_m > 0) {
    o.offset_m = [spacing_m](int, int64_t, int64_t j) { return std::pair{0.0, spacing_m * j}; };
  }
  return testing::SyntheticMap(rng, o);
}

std::shared_ptr<const MapView> View(map::RouteMap m) {
  auto v = MapView::FromRouteMap(std::move(m), {}, "synthetic");
  INFO(v.status().ToString());
  REQUIRE(v.ok());
  return *v;
}

// Distance in "lower is closer" form of `query` to frame j (BoW: 1 - similarity).
double Dis(const ChannelView& c, const Descriptor& query, int64_t j) {
  auto d = c.Distances(query, {j});
  REQUIRE(d.ok());
  return c.higher_is_closer() ? 1.0 - (*d)[0] : (*d)[0];
}

// The ratio of docs/decision.md, step 1, by brute force: best frame `b` against the closest of
// `rivals` (1 without a rival, or when the best match is no match).
double BruteRatio(const ChannelView& c, const Descriptor& q, int64_t b,
                  const std::vector<int64_t>& rivals) {
  if (b < 0 || rivals.empty()) return 1.0;
  double best_rival = INFINITY;
  for (int64_t j : rivals) best_rival = std::min(best_rival, Dis(c, q, j));
  if (c.higher_is_closer()) {
    const double s1 = 1.0 - Dis(c, q, b), s2 = std::max(0.0, 1.0 - best_rival);
    return s1 > 0 ? std::clamp(s2 / s1, 0.0, 1.0) : 1.0;
  }
  const double d1 = Dis(c, q, b);
  return best_rival > 0 ? std::clamp(d1 / best_rival, 0.0, 1.0) : 1.0;
}

// The band contrast of docs/decision.md, step 8, by brute force: how many standard deviations
// of the band's distances the best match lies below their mean, as 1 / (1 + max(z, 0)).
double BruteContrast(const ChannelView& c, const Descriptor& q, int64_t b,
                     const std::vector<int64_t>& band) {
  if (b < 0 || band.empty()) return 1.0;
  std::vector<double> d;
  for (int64_t j : band) d.push_back(Dis(c, q, j));
  const double mean = std::accumulate(d.begin(), d.end(), 0.0) / static_cast<double>(d.size());
  double var = 0;
  for (double x : d) var += (x - mean) * (x - mean) / static_cast<double>(d.size());
  // Closer than the mean by more than rounding (1e-9 of the values), in standard deviations;
  // a band without spread: infinitely many (0), unless the best is no closer (1).
  const double closer = mean - Dis(c, q, b);
  const double tol = 1e-9 * std::max({std::fabs(mean), std::fabs(Dis(c, q, b)), 1e-300});
  if (!(closer > tol)) return 1.0;
  if (!(std::sqrt(var) > tol)) return 0.0;
  return 1.0 / (1.0 + closer / std::sqrt(var));
}

// The 2 x band frames of best's segment nearest to it beyond r (earlier first at equal
// offsets), minus the exclusion, by brute force: sort and cut.
std::vector<int64_t> BruteBand(const MapView& v, int64_t best, int64_t r, int64_t band,
                               int64_t ex = -1, int64_t ex_r = 0) {
  std::vector<int64_t> all;
  for (int64_t j = 0; j < v.num_frames(); ++j) {
    if (v.SegmentOf(j) != v.SegmentOf(best) || std::abs(j - best) <= r) continue;
    if (ex >= 0 && v.SegmentOf(j) == v.SegmentOf(ex) && std::abs(j - ex) <= ex_r) continue;
    all.push_back(j);
  }
  std::sort(all.begin(), all.end(), [&](int64_t a, int64_t b) {
    return std::pair{std::abs(a - best), a} < std::pair{std::abs(b - best), b};
  });
  all.resize(std::min(all.size(), static_cast<size_t>(2 * band)));
  std::sort(all.begin(), all.end());
  return all;
}

double BruteConfidence(const std::vector<float>& null_ratios, double r) {
  const double above = static_cast<double>(std::count_if(
      null_ratios.begin(), null_ratios.end(), [&](float x) { return x > static_cast<float>(r); }));
  return std::floor(above / static_cast<double>(null_ratios.size()) * 1024.0) / 1024.0;
}

// Matcher options for descriptor queries (no extractors), every channel at weight 1; n_q 0 =
// the map's.
MatcherOptions DescriptorOptions(int n_q = 0) {
  MatcherOptions mo;
  mo.create_extractors = false;
  if (n_q > 0) mo.n_q = n_q;
  mo.weights = {{"gist/color", 1.0}, {"ldb/color", 1.0}, {"bow/color", 1.0}};
  return mo;
}

}  // namespace

TEST_CASE("the band of a gated best match stays in its segment, outside its neighbourhood",
          "[calibration]") {
  std::mt19937_64 rng(1);
  auto view = View(Map(rng, {30, 12}, 0.0));  // Frames 0..29, 30..41.
  auto range = [](int64_t a, int64_t b) {
    std::vector<int64_t> v;
    for (int64_t j = a; j <= b; ++j) v.push_back(j);
    return v;
  };
  // Both sides in the middle of a segment.
  std::vector<int64_t> want = range(6, 10);
  for (int64_t j : range(20, 24)) want.push_back(j);
  CHECK(BandFrames(*view, 15, 4, 5) == want);
  // Near its end the band reaches farther on the other side, to keep its size.
  CHECK(BandFrames(*view, 28, 5, 5) == range(13, 22));
  // Left out: the pseudo-query's own place (frames 0..20 here), and the frames beyond it stand in.
  CHECK(BandFrames(*view, 28, 5, 5, 0, 20) == range(21, 22));
  CHECK(BandFrames(*view, 35, 5, 10) == std::vector<int64_t>{41});  // Segment 30..41.
  CHECK(BandFrames(*view, 35, 6, 10).empty());
  CHECK(BandFrames(*view, -1, 5, 10).empty());
  for (int64_t b = 0; b < view->num_frames(); ++b) {
    for (int64_t ex : {-1, 3, 33}) {
      CHECK(BandFrames(*view, b, 2, 4, ex, 6) == BruteBand(*view, b, 2, 4, ex, 6));
    }
  }
}

TEST_CASE("the band contrast of equal and spread-less bands", "[calibration]") {
  // Frames 0..29 of one segment; the gist rows of 10..29 (a band around frame 0-5) made equal.
  std::mt19937_64 rng(11);
  map::RouteMap m = Map(rng, {30}, 0);
  map::Channel* gist = nullptr;
  for (map::Channel& c : m.channels) {
    if (c.name == "gist/color") gist = &c;
  }
  REQUIRE(gist != nullptr);
  const auto dim = static_cast<size_t>(gist->dimension);
  for (size_t j = 10; j < 30; ++j) {
    std::copy(gist->f32.begin() + 10 * dim, gist->f32.begin() + 11 * dim,
              gist->f32.begin() + j * dim);
  }
  auto view = View(m);
  const ChannelView& cv = *view->FindChannel("gist/color");
  std::vector<int64_t> band;
  for (int64_t j = 10; j < 30; ++j) band.push_back(j);
  auto best_of = [&](const Descriptor& q, int64_t f) {
    BestMatch b;
    b.frame = f;
    b.distance = cv.Distances(q, {f}).value()[0];
    return b;
  };
  // A query equal to the band rows, matched to one of them: no better than the band (the mean
  // of equal values is a few ulps off; that is no evidence).
  const Descriptor row = cv.Row(10);
  auto r = BandContrast(cv, row, best_of(row, 12), band);
  REQUIRE(r.ok());
  CHECK(*r == 1.0);
  // A query equal to frame 3 (the band all equally far from it): closer than a band without
  // spread, the strongest evidence.
  const Descriptor q3 = cv.Row(3);
  r = BandContrast(cv, q3, best_of(q3, 3), band);
  REQUIRE(r.ok());
  CHECK(*r == 0.0);
  // No band, or no best match: 1.
  CHECK(*BandContrast(cv, q3, best_of(q3, 3), {}) == 1.0);
  CHECK(*BandContrast(cv, q3, BestMatch{}, band) == 1.0);
}

TEST_CASE("gate nulls equal a brute-force recomputation, and gate sizes map to buckets",
          "[calibration]") {
  std::mt19937_64 rng(2);
  // Segments long enough for pseudo-gates ahead, behind and none at all; the 15-frame one
  // holds none of 8 frames or more.
  auto view = View(Map(rng, {90, 40, 25, 15}, 0.0));
  CalibrationOptions o;
  o.walk_length = 7;
  o.exclusion_radius_frames = 8;
  o.rival_radius_frames = 2;
  o.gate_band_frames = 3;
  o.max_gate_frames = 24;
  auto cal = ComputeCalibration(*view, kChannels, o);
  REQUIRE(cal.ok());
  REQUIRE(cal->gate_nulls.empty());
  REQUIRE(AddGateNulls(*view, kChannels, &*cal).ok());
  {
    Calibration copy = *cal;
    CHECK_FALSE(AddGateNulls(*view, {"cnn/color"}, &copy).ok());  // Not in the map.
  }
  std::vector<int64_t> sizes;
  for (const GateNull& g : cal->gate_nulls) sizes.push_back(g.gate_frames);
  CHECK(sizes == std::vector<int64_t>{1, 2, 4, 8, 16, 24});
  CHECK(cal->GateNullIndex(0) == -1);
  CHECK(cal->GateNullIndex(1) == 0);
  CHECK(cal->GateNullIndex(3) == 2);
  CHECK(cal->GateNullIndex(17) == 5);
  CHECK(cal->GateNullIndex(24) == 5);
  CHECK(cal->GateNullIndex(25) == -1);
  int ahead = 0, behind = 0, none = 0, short_bands = 0;
  for (const GateNull& g : cal->gate_nulls) {
    REQUIRE(g.gate.size() == cal->frame.size());
    for (size_t i = 0; i < cal->frame.size(); ++i) {
      const int64_t p = cal->frame[i], k = g.gate_frames;
      const map::Segment& s = view->segments()[static_cast<size_t>(view->SegmentOf(p))];
      // k frames just outside the exclusion, ahead if they fit, else behind, else none.
      std::vector<int64_t> want;
      if (p + 8 + k < s.first_frame + s.frame_count) {
        for (int64_t j = p + 9; j < p + 9 + k; ++j) want.push_back(j);
      } else if (p - 8 - k >= s.first_frame) {
        for (int64_t j = p - 8 - k; j < p - 8; ++j) want.push_back(j);
      }
      INFO("k " << k << ", pseudo-query " << p);
      // Each channel's best pseudo-gate frame (lowest on ties; none for BoW without a common
      // word); a band cut short by the exclusion makes the pseudo-query abstain.
      std::vector<int64_t> brute_best(kChannels.size(), kNoMatch);
      bool short_band = false;
      for (size_t c = 0; c < kChannels.size() && !want.empty(); ++c) {
        const ChannelView& cv = *view->FindChannel(kChannels[c]);
        const Descriptor q = cv.Row(p);
        double best_d = INFINITY;
        for (int64_t j : want) {
          const double d = Dis(cv, q, j);
          if (d < best_d && !(cv.higher_is_closer() && d >= 1.0)) {
            best_d = d;
            brute_best[c] = j;
          }
        }
        if (brute_best[c] >= 0 && BruteBand(*view, brute_best[c], 2, 3, p, 8).size() < 6)
          short_band = true;
      }
      if (short_band) {
        want.clear();
        ++short_bands;
      }
      CHECK(g.gate[i] == want);
      ++(want.empty() ? none : want[0] > p ? ahead : behind);
      for (size_t c = 0; c < kChannels.size(); ++c) {
        const ChannelView& cv = *view->FindChannel(kChannels[c]);
        const ChannelCalibration& cc = *g.Find(kChannels[c]);
        const int64_t b = cc.best[i];
        if (want.empty()) {
          CHECK(b == kNoMatch);
          CHECK(cc.ratio[i] == 1.0f);
          continue;
        }
        CHECK(b == brute_best[c]);
        if (b == kNoMatch) continue;
        const Descriptor q = cv.Row(p);
        const double r = BruteContrast(cv, q, b, BruteBand(*view, b, 2, 3, p, 8));
        CHECK(cc.ratio[i] == Approx(r).margin(1e-6));
      }
    }
    // The null ratios are those of the pseudo-queries that do not abstain and have a best
    // pseudo-gate frame (BoW may share no word with any: no sample, as in the whole-map null).
    for (const ChannelCalibration& cc : g.channels) {
      std::vector<float> want;
      for (size_t i = 0; i < cal->frame.size(); ++i) {
        if (!g.gate[i].empty() && cc.best[i] != kNoMatch) want.push_back(cc.ratio[i]);
      }
      std::sort(want.begin(), want.end());
      CHECK(cc.sorted == want);
    }
  }
  CHECK(ahead > 0);
  CHECK(behind > 0);
  CHECK(none > 0);
  CHECK(short_bands > 0);
  // The null score tables against the dense cone formula: every window of every walk whose
  // members all have a pseudo-gate; votes weighted by the gate null, the winner the best
  // fused score in the last member's pseudo-gate (lowest frame on ties), its consensus score.
  ConeOptions cone;
  cone.n_q = 3;
  cone.weights = {1.0, 0.5, 2.0};
  cone.segment_starts = view->segment_starts();
  cone.num_frames = view->num_frames();
  auto tables = ComputeNullTables(*cal, kChannels, cone);
  REQUIRE(tables.ok());
  REQUIRE(tables->gated.size() == cal->gate_nulls.size());
  const double lambda_sum = 3.5;
  for (size_t g = 0; g < cal->gate_nulls.size(); ++g) {
    const GateNull& gn = cal->gate_nulls[g];
    std::vector<std::vector<double>> want(3);
    size_t walk_begin = 0;
    for (size_t p = 0; p < cal->frame.size(); ++p) {
      if (cal->walk_start[p]) walk_begin = p;
      for (size_t w = 1; w <= 3 && p + 1 >= walk_begin + w; ++w) {
        bool all = true;
        for (size_t k = p + 1 - w; k <= p; ++k) all = all && !gn.gate[k].empty();
        if (!all) continue;
        double best_fused = -1, consensus = 0;
        for (int64_t j : gn.gate[p]) {
          std::vector<double> support(3, 0.0);
          for (size_t c = 0; c < 3; ++c) {
            for (size_t k = p + 1 - w; k <= p; ++k) {
              const int64_t b = gn.channels[c].best[k];
              if (b < 0 || view->SegmentOf(b) != view->SegmentOf(j)) continue;
              const double d = static_cast<double>(p - k);
              if (j - d * cone.v_max <= b && b <= j - d * cone.v_min) {
                support[c] += BruteConfidence(gn.channels[c].sorted, gn.channels[c].ratio[k]);
              }
            }
            support[c] /= static_cast<double>(w);
          }
          double fused = 0;
          for (size_t c = 0; c < 3; ++c) fused += cone.weights[c] * support[c];
          fused /= lambda_sum;
          if (fused > best_fused + 1e-12) {
            best_fused = fused;
            std::vector<double> sorted = support;
            std::sort(sorted.rbegin(), sorted.rend());
            consensus = 0;
            // The cap completes a strict majority of the channels (cone.h).
            const double cap = sorted[sorted.size() / 2];
            for (size_t c = 0; c < 3; ++c) consensus += cone.weights[c] * std::min(support[c], cap);
            consensus /= lambda_sum;
          }
        }
        want[w - 1].push_back(consensus);
      }
    }
    for (size_t w = 0; w < 3; ++w) {
      INFO("gate null " << g << ", window length " << w + 1);
      std::sort(want[w].begin(), want[w].end());
      const std::vector<double>& got =
          tables->For(static_cast<int>(g), static_cast<int64_t>(w) + 1);
      REQUIRE(got.size() == want[w].size());
      CHECK(!got.empty());
      for (size_t i = 0; i < got.size(); ++i) CHECK(got[i] == Approx(want[w][i]).margin(1e-9));
    }
  }
  CHECK(&tables->For(-1, 1) == &tables->ungated[0]);
  CHECK(tables->For(-1, 4).empty());  // Beyond n_q: no table, confidence 0.
  // Only the gate nulls asked for (the tuner's walks' gate sizes).
  const std::vector<bool> needed = {false, true};
  auto some = ComputeNullTables(*cal, kChannels, cone, &needed);
  REQUIRE(some.ok());
  CHECK(some->gated[1] == tables->gated[1]);
  CHECK(some->gated[0].empty());
  CHECK(some->gated[2].empty());
  CHECK(some->For(0, 1).empty());
  // A channel of weight 0 the sample lacks abstains; one of positive weight is an error.
  ConeOptions four = cone;
  four.weights = {1.0, 0.5, 2.0, 0.0};
  std::vector<std::string> with_cnn = kChannels;
  with_cnn.push_back("cnn/color");
  auto abstains = ComputeNullTables(*cal, with_cnn, four);
  REQUIRE(abstains.ok());
  CHECK(abstains->gated[3] == tables->gated[3]);
  four.weights[3] = 1.0;
  CHECK_FALSE(ComputeNullTables(*cal, with_cnn, four).ok());
  // Bad gate options are refused.
  CalibrationOptions bad = o;
  bad.gate_band_frames = 0;
  CHECK_FALSE(bad.Validate().ok());
  bad = o;
  bad.max_gate_frames = 0;
  CHECK_FALSE(bad.Validate().ok());
}

TEST_CASE("a small gate's votes are weighed against its band and the gate null",
          "[calibration][matcher]") {
  std::mt19937_64 rng(3);
  const map::RouteMap m = Map(rng, {200}, 5.0);  // 5 m apart along a line.
  auto view = View(m);
  const MatcherOptions mo = DescriptorOptions(4);
  auto matcher = Matcher::Create(view, mo);
  REQUIRE(matcher.ok());
  auto cal = ResolveCalibration(*view, kChannels, {}, 4);
  REQUIRE(cal.ok());
  ConeOptions cone;
  cone.n_q = 4;
  cone.weights = {1.0, 1.0, 1.0};
  cone.segment_starts = view->segment_starts();
  cone.num_frames = view->num_frames();
  auto tables = ComputeNullTables(**cal, kChannels, cone);
  REQUIRE(tables.ok());
  std::normal_distribution<float> noise(0.0f, 0.3f);
  for (int64_t i = 0; i < 12; ++i) {
    const int64_t at = 60 + i;
    auto d = testing::DescriptorsOf(m, at);
    for (float& x : d["gist/color"].f32) x += noise(rng);
    // 15 m gate around the frame: 7 frames (at-3 .. at+3), no rival of its own.
    const MatchResult r = matcher->PushDescriptors(d, m.frames[static_cast<size_t>(at)].fix);
    REQUIRE(r.gated);
    REQUIRE(r.gate_frames.size() == 7);
    const int g = (*cal)->GateNullIndex(7);
    REQUIRE(g == 3);  // The null of 8-frame pseudo-gates.
    for (size_t c = 0; c < kChannels.size(); ++c) {
      const ChannelMatch& cm = r.channels[c];
      INFO("query " << i << ", " << cm.channel);
      REQUIRE(cm.channel == kChannels[c]);
      if (cm.frame < 0) continue;
      const ChannelView& cv = *view->FindChannel(cm.channel);
      const double want =
          BruteContrast(cv, d[cm.channel], cm.frame, BruteBand(*view, cm.frame, 5, 10));
      CHECK(cm.ratio == Approx(want).margin(1e-12));
      CHECK(cm.vote_weight ==
            BruteConfidence((*cal)->gate_nulls[3].Find(cm.channel)->ratio, cm.ratio));
    }
    CHECK(r.null_gate_frames == 8);
    CHECK(MatchResultToJson(r).at("null_gate_frames") == 8);
    const int64_t w = std::min<int64_t>(4, i + 1);
    CHECK(r.confidence ==
          ScoreConfidence(tables->gated[3][static_cast<size_t>(w - 1)], r.consensus));
  }
  // A gate of more than max_gate_frames frames keeps the whole-map null, its rival sought in
  // the whole map (as for an ungated query: never more lenient than that null).
  MatcherOptions wide = mo;
  wide.gnss_radius_m = 400.0;  // 161 frames.
  auto m2 = Matcher::Create(view, wide);
  REQUIRE(m2.ok());
  const MatchResult r = m2->PushDescriptors(testing::DescriptorsOf(m, 100), m.frames[100].fix);
  REQUIRE(r.gate_frames.size() > 64);
  for (const ChannelMatch& cm : r.channels) {
    if (cm.frame < 0) continue;
    std::vector<int64_t> rivals;
    for (int64_t j = 0; j < view->num_frames(); ++j) {
      if (std::abs(j - cm.frame) > 5) rivals.push_back(j);
    }
    const ChannelView& cv = *view->FindChannel(cm.channel);
    CHECK(cm.ratio ==
          Approx(BruteRatio(cv, testing::DescriptorsOf(m, 100).at(cm.channel), cm.frame, rivals))
              .margin(1e-12));
    CHECK(cm.vote_weight == BruteConfidence((*cal)->Find(cm.channel)->ratio, cm.ratio));
  }
  CHECK(r.confidence == ScoreConfidence(tables->ungated[0], r.consensus));
  CHECK(r.null_gate_frames == 0);
}

// Off-route walkers whose fixes follow the route (their gates hold map frames) but who see
// other places (fresh random descriptors): their gated confidence is the fraction of gate null
// windows below them, so it is about uniform (or lower) and exceeds 0.97 about 3% of the time
// at most. The same walk on the route (the frames' own descriptors with noise) is reported.
// Without a gate null (`gate_null` false: segments too short for one) the whole-map rule
// applies and must be at least as safe.
void CheckGatedCalibration(const std::vector<int64_t>& segments, uint64_t seed, bool gate_null) {
  std::mt19937_64 rng(seed);
  const map::RouteMap m = Map(rng, segments, 5.0);  // 5 m apart along one line.
  auto view = View(m);
  const MatcherOptions mo = DescriptorOptions();
  auto matcher = Matcher::Create(view, mo);
  REQUIRE(matcher.ok());
  auto cal = ResolveCalibration(*view, kChannels, {}, 10);
  REQUIRE(cal.ok());
  const int64_t n = view->num_frames();
  const map::RouteMap other = Map(rng, {n}, 0.0);  // Places the map does not hold.
  std::normal_distribution<float> noise(0.0f, 0.3f);
  int off_reported = 0, off_total = 0, on_reported = 0, on_total = 0, with_gate_null = 0;
  double off_confidence = 0;
  for (int pass = 0; pass < 2; ++pass) {
    const bool on_route = pass == 1;
    matcher->Reset();
    for (int64_t j = 20; j < n - 20; ++j) {
      auto d = testing::DescriptorsOf(on_route ? m : other, j);
      for (float& x : d["gist/color"].f32) x += noise(rng);
      const MatchResult r = matcher->PushDescriptors(d, m.frames[static_cast<size_t>(j)].fix);
      REQUIRE(r.gated);
      REQUIRE(r.gate_frames.size() <= 64);
      if (j < 30) continue;  // Full windows only.
      with_gate_null += (*cal)->GateNullFor(r.gate_frames, view->segment_starts(), n) >= 0 ? 1 : 0;
      if (on_route) {
        ++on_total;
        on_reported += r.matched() && std::abs(r.frame_index - j) <= 2;
      } else {
        ++off_total;
        off_reported += r.matched();
        off_confidence += r.confidence;
      }
    }
  }
  INFO("off-route: " << off_reported << " of " << off_total << " reported, mean confidence "
                     << off_confidence / off_total << "; on route: " << on_reported << " of "
                     << on_total << "; " << with_gate_null << " queries against a gate null");
  // Conservative at worst: a statistic of 1 (no rival, or a best match no closer than the band
  // average) weighs 0.
  CHECK(off_reported <= off_total * 6 / 100);
  CHECK(off_confidence / off_total <= 0.6);
  CHECK(on_reported >= on_total * 8 / 10);
  if (gate_null) {
    CHECK(with_gate_null == off_total + on_total);
    CHECK(off_confidence / off_total >= 0.1);  // Not mute either: the gate null is no wall.
  } else {
    CHECK(with_gate_null == 0);
  }
}

TEST_CASE("gated confidence is calibrated: walks near the route but off it are rarely reported",
          "[calibration][matcher]") {
  SECTION("one long segment") { CheckGatedCalibration({400}, 4, true); }
  // Segments of 40 frames (a merged or clipped survey): with exclusion 20 no pseudo-query has
  // a full pseudo-gate and band, so there is no gate null; gates straddle segment boundaries.
  // The whole-map rule must not report these walkers either (a rival sought only among the
  // gate's few frames of the next segment would, against the whole-map null).
  SECTION("short segments") { CheckGatedCalibration(std::vector<int64_t>(10, 40), 5, false); }
}

TEST_CASE(
    "segments too short for pseudo-gates: no gate null is built, gates keep the whole-map "
    "null",
    "[calibration][matcher]") {
  std::mt19937_64 rng(6);
  {
    // 60-frame segments hold some full pseudo-gates and bands of the small sizes, none of 64.
    auto view = View(Map(rng, std::vector<int64_t>(6, 60), 5.0));
    auto cal = ResolveCalibration(*view, kChannels, {}, 10);
    REQUIRE(cal.ok());
    std::vector<int64_t> sizes;
    for (const GateNull& g : (*cal)->gate_nulls) sizes.push_back(g.gate_frames);
    REQUIRE(!sizes.empty());
    for (size_t i = 0; i < sizes.size(); ++i) CHECK(sizes[i] == (int64_t{1} << i));
    CHECK(sizes.back() < 64);
    CHECK((*cal)->GateNullIndex(sizes.back()) == static_cast<int>(sizes.size()) - 1);
    CHECK((*cal)->GateNullIndex(sizes.back() + 1) == -1);
  }
  // 15-frame segments (at most 2 x 20 + 1 frames: every frame is within the exclusion of
  // every other): no gate null at all; a small gate is then weighed as an ungated query,
  // its rival sought in the whole map.
  const map::RouteMap m = Map(rng, std::vector<int64_t>(20, 15), 5.0);
  auto view = View(m);
  auto cal = ResolveCalibration(*view, kChannels, {}, 1);
  REQUIRE(cal.ok());
  CHECK((*cal)->gate_nulls.empty());
  CHECK((*cal)->GateNullIndex(7) == -1);
  const MatcherOptions mo = DescriptorOptions(1);
  auto matcher = Matcher::Create(view, mo);
  REQUIRE(matcher.ok());
  const auto d = testing::DescriptorsOf(m, 100);
  const MatchResult r = matcher->PushDescriptors(d, m.frames[100].fix);
  REQUIRE(r.gated);
  REQUIRE(r.gate_frames.size() == 7);
  for (const ChannelMatch& cm : r.channels) {
    if (cm.frame < 0) continue;
    std::vector<int64_t> rivals;
    for (int64_t j = 0; j < view->num_frames(); ++j) {
      if (view->SegmentOf(j) != view->SegmentOf(cm.frame) || std::abs(j - cm.frame) > 5)
        rivals.push_back(j);
    }
    const ChannelView& cv = *view->FindChannel(cm.channel);
    CHECK(cm.ratio == Approx(BruteRatio(cv, d.at(cm.channel), cm.frame, rivals)).margin(1e-12));
    CHECK(cm.vote_weight == BruteConfidence((*cal)->Find(cm.channel)->ratio, cm.ratio));
  }
}

namespace {

// A route map and, apart from it, a second synthetic route whose frames are places the first
// does not hold (off-route queries).
struct OnAndOff {
  map::RouteMap map;
  map::RouteMap elsewhere;
  std::shared_ptr<const MapView> view;
};
OnAndOff OnAndOffMaps(uint64_t seed, double spacing_m) {
  std::mt19937_64 rng(seed), other_rng(seed + 1);
  OnAndOff o{Map(rng, {200}, spacing_m), Map(other_rng, {40}, 0.0), nullptr};
  o.view = View(o.map);
  return o;
}

// The cap on query k's confidence after the walker was lost (SinceLost, cone.h): the rank of
// the consensus score at its winner of the votes of the queries since the loss alone, among the
// ungated null windows of their number, recomputed from the results' own fields (channel frames
// and vote weights; no query of these walks is stationary); 1 when k is not so judged.
double SinceLostCap(const Matcher& matcher, const std::vector<MatchResult>& results, size_t k) {
  const MatchResult& r = results[k];
  if (r.since_lost <= 0) return 1.0;
  REQUIRE(static_cast<int64_t>(k) + 1 >= r.since_lost);
  ConeOptions cone;
  cone.n_q = *matcher.options().n_q;
  cone.v_min = *matcher.options().v_min;
  cone.v_max = *matcher.options().v_max;
  for (const std::string& c : matcher.channels())
    cone.weights.push_back(matcher.options().weights.at(c));
  cone.segment_starts = matcher.view().segment_starts();
  cone.num_frames = matcher.view().num_frames();
  auto since = ConeScorer::Create(cone);
  REQUIRE(since.ok());
  for (size_t i = k + 1 - static_cast<size_t>(r.since_lost); i <= k; ++i) {
    std::vector<int64_t> best;
    std::vector<double> weight;
    for (const ChannelMatch& c : results[i].channels) {
      best.push_back(c.frame);
      weight.push_back(c.frame == kNoMatch ? 0.0 : c.vote_weight);
    }
    REQUIRE(since->Push(best, &weight).ok());
  }
  return ScoreConfidence(matcher.ungated_null_scores(r.since_lost),
                         since->ConsensusScore(r.window_winner));
}

}  // namespace

TEST_CASE("a walker who leaves the route mid-segment is not placed where the window points",
          "[calibration][matcher]") {
  // The walk follows map frames 60..79 exactly, then leaves the route while the map goes on:
  // its next queries are places the map does not hold (frames of another synthetic route).
  // The window's last in-map votes still line up ahead of the walker for a few queries, and
  // the consensus there beats the null; only where some match of the query itself happens to
  // fall near the line's end (a random off-map match does, with 3 channels, about once in six
  // queries here) may it still be reported.
  const OnAndOff maps = OnAndOffMaps(17, 0.0);
  const map::RouteMap& m = maps.map;
  const map::RouteMap& elsewhere = maps.elsewhere;
  auto matcher = Matcher::Create(maps.view, DescriptorOptions());
  REQUIRE(matcher.ok());
  int reported_on = 0;
  for (int64_t j = 60; j < 80; ++j) {
    const MatchResult r = matcher->PushDescriptors(testing::DescriptorsOf(m, j));
    reported_on += r.matched();
    CHECK(r.current_support);  // Every channel matched the query's own frame.
  }
  CHECK(reported_on >= 15);
  const double threshold = *matcher->options().confidence_threshold;
  int window_alone = 0, reported = 0, refused_by_current_support = 0, refused_since_lost = 0;
  int64_t unsupported_run = 0, lost_at = -1;
  std::vector<MatchResult> off;
  for (int64_t k = 0; k < 10; ++k) {
    off.push_back(matcher->PushDescriptors(testing::DescriptorsOf(elsewhere, k)));
    const MatchResult& r = off.back();
    INFO("off-route query " << k << ": frame " << r.best_frame << " consensus " << r.consensus);
    const nlohmann::json j = MatchResultToJson(r);
    CHECK(j.at("current_support") == r.current_support);
    CHECK(j.at("support_weight") == r.support_weight);
    CHECK(r.current_support == (r.support_weight >= kMinSupportVoteWeight));
    CHECK(j.at("lost") == r.lost);
    CHECK(j.at("since_lost") == r.since_lost);
    const bool beats_null =
        ScoreConfidence(matcher->ungated_null_scores(10), r.consensus) > threshold;
    window_alone += beats_null;
    reported += r.matched();
    // Two unsupported queries in a row make the walker lost (kLostAfterUnsupported); the next
    // n_q - 1 queries are judged on the queries since as well.
    // (since_lost counts from the loss before this query: a query that is itself lost was
    // judged as the one before it left it.)
    const int64_t n_q = *matcher->options().n_q;
    CHECK(r.since_lost == (lost_at >= 0 && k - lost_at < n_q ? k - lost_at : 0));
    unsupported_run = r.current_support ? 0 : unsupported_run + 1;
    CHECK(r.lost == (unsupported_run == kLostAfterUnsupported));
    if (r.lost) {
      unsupported_run = 0;
      lost_at = k;  // The latest loss.
    }
    if (!r.current_support) {
      CHECK_FALSE(r.matched());
      CHECK(r.confidence == 0.0);
      refused_by_current_support += beats_null;
    } else {
      const double cap = SinceLostCap(*matcher, off, static_cast<size_t>(k));
      CHECK(r.matched() == (beats_null && cap > threshold));
      refused_since_lost += beats_null && !(cap > threshold);
    }
  }
  // The first queries off the route: the window alone would have placed them.
  CHECK(window_alone >= 4);
  CHECK(refused_by_current_support >= 3);
  CHECK(lost_at >= 0);
  // The chance matches that fall near the line's end after the loss are refused too: what
  // the walker saw since does not place them there.
  CHECK(refused_since_lost >= 1);
  CHECK(reported == window_alone - refused_by_current_support - refused_since_lost);
}

// Map frame j's descriptors seen badly, half like another map frame's: gist blended with
// frame `other`'s (a weight `mix` of it), each ldb bit taken from `other` with probability
// `mix`, BoW replaced by `other`'s words. For mix a little below 0.5 the best match of gist and
// ldb usually stays j, but barely closer than `other` (a ratio near the null's).
std::map<std::string, Descriptor> SeenBadly(const map::RouteMap& m, int64_t j, int64_t other,
                                            double mix, std::mt19937_64& rng) {
  std::map<std::string, Descriptor> d = testing::DescriptorsOf(m, j);
  const std::map<std::string, Descriptor> o = testing::DescriptorsOf(m, other);
  std::vector<float>& g = d.at("gist/color").f32;
  const std::vector<float>& og = o.at("gist/color").f32;
  for (size_t k = 0; k < g.size(); ++k) g[k] = static_cast<float>((1.0 - mix) * g[k] + mix * og[k]);
  std::bernoulli_distribution theirs(mix);
  std::vector<uint8_t>& l = d.at("ldb/color").u8;
  const std::vector<uint8_t>& ol = o.at("ldb/color").u8;
  for (size_t k = 0; k < l.size(); ++k) {
    for (int bit = 0; bit < 8; ++bit) {
      const uint8_t mask = static_cast<uint8_t>(1u << bit);
      if (theirs(rng)) l[k] = static_cast<uint8_t>((l[k] & ~mask) | (ol[k] & mask));
    }
  }
  d.at("bow/color") = o.at("bow/color");
  return d;
}

TEST_CASE("a placed walker stays placed while most of the channels keep matching the place ahead",
          "[calibration][matcher]") {
  // On the route: map frames 60..89 exactly, then 90..119 seen badly (SeenBadly: BoW lost,
  // gist and ldb barely distinctive), then places the map does not hold. A query continues the
  // previous one's track (continues_track) iff its own confidence is > 0, its winner lies in
  // the previous winner's segment 0 .. v_max frames ahead of it (the rival radius is 5),
  // and two of its three channels match within the rival radius of it; its confidence is
  // then the higher of its own and the previous query's. Recomputed here from each result's own
  // fields. The threshold is set between the first queries' confidence (windows shorter than n_q,
  // against their own null) and every later window's own, so that after the first queries only the
  // track reports.
  const OnAndOff maps = OnAndOffMaps(17, 0.0);
  const map::RouteMap& m = maps.map;
  auto walk = [&](Matcher& matcher, std::vector<MatchResult>* out) {
    std::mt19937_64 rng(91);
    matcher.Reset();
    out->clear();
    for (int64_t k = 0; k < 70; ++k) {
      const int64_t truth = 60 + k;
      out->push_back(
          k < 30   ? matcher.PushDescriptors(testing::DescriptorsOf(m, truth))
          : k < 60 ? matcher.PushDescriptors(SeenBadly(m, truth, (truth + 100) % 200, 0.4, rng))
                   : matcher.PushDescriptors(testing::DescriptorsOf(maps.elsewhere, k - 60)));
      REQUIRE(out->back().status != MatchStatus::kError);
      REQUIRE_FALSE(out->back().stationary);
    }
  };
  auto probe = Matcher::Create(maps.view, DescriptorOptions());
  REQUIRE(probe.ok());
  const double v_max = *probe->options().v_max;
  std::vector<MatchResult> results;
  walk(*probe, &results);
  // Each query's own confidence, from its consensus and the null of its window length.
  std::vector<double> own;
  for (size_t k = 0; k < results.size(); ++k) {
    const MatchResult& r = results[k];
    const int64_t w = std::min<int64_t>(static_cast<int64_t>(k) + 1, 10);
    own.push_back(r.current_support && !r.against_direction
                      ? std::min(ScoreConfidence(probe->ungated_null_scores(w), r.consensus),
                                 SinceLostCap(*probe, results, k))
                      : 0.0);
  }
  const double full_max = *std::max_element(own.begin() + 10, own.end());
  REQUIRE(own[0] > full_max);
  MatcherOptions o = DescriptorOptions();
  o.confidence_threshold = (own[0] + full_max) / 2;
  auto matcher = Matcher::Create(maps.view, o);
  REQUIRE(matcher.ok());
  walk(*matcher, &results);
  int carried = 0;
  int64_t first_break = -1;
  for (size_t k = 0; k < results.size(); ++k) {
    const MatchResult& r = results[k];
    INFO("query " << k << ": frame " << r.window_winner << " confidence " << r.confidence);
    int near = 0;
    for (const ChannelMatch& c : r.channels)
      near += c.frame != kNoMatch && std::abs(c.frame - r.window_winner) <= 5;
    const int64_t previous = k == 0 ? kNoMatch : results[k - 1].window_winner;
    // A walker lost at the previous query has no track (SinceLost).
    const bool continues = own[k] > 0 && previous != kNoMatch && !results[k - 1].lost &&
                           r.window_winner != kNoMatch && r.window_winner >= previous &&
                           static_cast<double>(r.window_winner - previous) <= v_max && near >= 2;
    CHECK(r.window_confidence == own[k]);
    CHECK(r.continues_track == continues);
    CHECK(MatchResultToJson(r).at("continues_track") == continues);
    const double expected = continues ? std::max(own[k], results[k - 1].confidence) : own[k];
    CHECK(r.confidence == expected);
    CHECK(r.matched() == (r.confidence > *o.confidence_threshold));
    if (r.matched()) CHECK(std::abs(r.best_frame - (60 + static_cast<int64_t>(k))) <= 5);
    if (k >= 10) {
      CHECK_FALSE(own[k] > *o.confidence_threshold);  // Only the track can report it.
      carried += r.matched();
      if (!r.matched() && first_break < 0) first_break = static_cast<int64_t>(k);
    }
    if (first_break >= 0) CHECK_FALSE(r.matched());  // A broken track does not resume.
    if (k >= 60) CHECK_FALSE(r.continues_track);     // The walker off the route.
  }
  // The exact stretch stays placed through its track; it ends in the badly seen stretch, where
  // one query's channels no longer agree.
  CHECK(carried >= 20);
  CHECK(first_break >= 30);
  CHECK(first_break < 60);
}

TEST_CASE("a query that sees the place in another survey supports it where the window runs",
          "[calibration][matcher]") {
  // Two surveys of one route (segments at the same places, 3 m apart, descriptors seen on two
  // days: unrelated). The walk follows the second survey, then its latest query matches the
  // first survey's frame of the next place in every channel. The window's line still runs in
  // the second survey and wins there; the query itself sees that very place, in the other
  // survey, so the winner has current support. By frames alone (no same-place rule) it has
  // none: the query's votes lie in another segment.
  std::mt19937_64 rng(31);
  testing::SyntheticMapOptions so;
  so.segment_sizes = {120, 120};
  so.l2_dimension = 16;
  so.hamming_bytes = 8;
  so.words = 60;
  so.min_words = 3;
  so.offset_m = [](int s, int64_t k, int64_t) { return std::pair{3.0 * s, 3.0 * k}; };
  const map::RouteMap m = testing::SyntheticMap(rng, so);
  const int64_t n = 120;
  auto view = View(m);
  REQUIRE(view->num_positioned_segments() == 2);
  for (const double radius : {20.0, 0.0}) {
    INFO("same-place radius " << radius);
    MatcherOptions o = DescriptorOptions();
    o.calibration.same_place_radius_m = radius;
    auto matcher = Matcher::Create(view, o);
    REQUIRE(matcher.ok());
    for (int64_t k = 60; k < 70; ++k) {
      const MatchResult r = matcher->PushDescriptors(testing::DescriptorsOf(m, n + k));
      REQUIRE(r.window_winner >= n);  // Along the second survey.
    }
    const MatchResult r = matcher->PushDescriptors(testing::DescriptorsOf(m, 70));
    INFO("winner " << r.window_winner << " confidence " << r.confidence);
    for (const ChannelMatch& c : r.channels) CHECK(c.frame == 70);  // The first survey's.
    REQUIRE(r.window_winner >= n + 65);  // The window's line, in the second survey.
    REQUIRE(r.window_winner <= n + 75);
    CHECK(r.current_support == (radius > 0));
    CHECK(r.matched() == (radius > 0));
    if (radius == 0.0) CHECK(r.confidence == 0.0);
  }
}

TEST_CASE("a walker going the route's way back is not told the place behind them",
          "[calibration][matcher]") {
  // The map's frames in reverse order: the forward cone's winner lies behind the walker (at a
  // higher frame, where the older votes point), and before the direction test it was reported
  // whenever some channel of the query matched within the rival radius of it. Now the window
  // is recognised as a walk against the map's direction and nothing is reported; walked the
  // map's way, the same frames are reported as before. One channel (bow/color) of every query
  // matches the place 11 frames behind the walker, as a channel that lags does.
  const OnAndOff maps = OnAndOffMaps(19, 0.0);
  const map::RouteMap& m = maps.map;
  for (const bool backwards : {false, true}) {
    INFO((backwards ? "backwards" : "forwards"));
    auto matcher = Matcher::Create(maps.view, DescriptorOptions());
    REQUIRE(matcher.ok());
    const double threshold = *matcher->options().confidence_threshold;
    int against = 0, reported = 0, full = 0, window_alone = 0;
    for (int64_t k = 0; k < 30; ++k) {
      const int64_t j = backwards ? 129 - k : 100 + k;
      std::map<std::string, Descriptor> q = testing::DescriptorsOf(m, j);
      q["bow/color"] = testing::DescriptorsOf(m, backwards ? j + 11 : j - 11).at("bow/color");
      const MatchResult r = matcher->PushDescriptors(q);
      REQUIRE(r.status != MatchStatus::kError);
      CHECK(MatchResultToJson(r).at("against_direction") == r.against_direction);
      if (r.against_direction) {
        CHECK_FALSE(r.matched());
        CHECK(r.confidence == 0.0);
      }
      if (r.matched()) CHECK(std::abs(r.frame_index - j) <= 5);  // Never a wrong place.
      if (k >= 9) {
        ++full;
        against += r.against_direction;
        reported += r.matched();
        // What the forward winner alone would have been told (before the direction test).
        window_alone += r.current_support &&
                        ScoreConfidence(matcher->ungated_null_scores(10), r.consensus) > threshold;
      }
    }
    if (backwards) {
      CHECK(against == full);  // Every full window goes the other way.
      CHECK(reported == 0);
      CHECK(window_alone >=
            5);  // Not vacuous: those would have been wrong places, behind the walker.
    } else {
      CHECK(against == 0);
      CHECK(reported >= full - 2);
    }
  }
  // Under the paper's rule the test is not made: JSON null (and an empty CSV field).
  MatcherOptions paper = DescriptorOptions();
  paper.decision = DecisionRule::kPaper;
  auto pm = Matcher::Create(maps.view, paper);
  REQUIRE(pm.ok());
  const MatchResult pr = pm->PushDescriptors(testing::DescriptorsOf(m, 120));
  CHECK_FALSE(pr.against_direction);
  for (const char* key : {"against_direction", "support_weight", "lost", "since_lost"}) {
    INFO(key);
    CHECK(MatchResultToJson(pr).at(key).is_null());
  }
  // The CSV's last columns (support_weight, lost, since_lost; window_winner for either rule):
  // empty for the paper's rule, the values under the calibrated one.
  const std::string header = MatchResultCsvHeader();
  const std::string last_columns = ",error,support_weight,lost,since_lost,window_winner";
  REQUIRE(header.size() > last_columns.size());
  CHECK(header.substr(header.size() - last_columns.size()) == last_columns);
  const std::string paper_row = MatchResultToCsvRow(pr);
  REQUIRE(pr.window_winner >= 0);
  const std::string paper_tail = ",,,," + std::to_string(pr.window_winner);
  CHECK(paper_row.substr(paper_row.size() - paper_tail.size()) == paper_tail);
  auto cm = Matcher::Create(maps.view, DescriptorOptions());
  REQUIRE(cm.ok());
  const MatchResult cr = cm->PushDescriptors(testing::DescriptorsOf(m, 120));
  REQUIRE(cr.current_support);
  const std::string row = MatchResultToCsvRow(cr);
  // Support weight 1 (every channel matched the frame), not lost, no loss, the winner.
  const std::string tail = ",1,0,0," + std::to_string(cr.window_winner);
  CHECK(row.substr(row.size() - tail.size()) == tail);
}

TEST_CASE("the place told lies a frame behind a window winner that leans ahead of the query",
          "[calibration][matcher]") {
  // A walk of one frame per query along frames 100..109, every channel matching exactly; query
  // 10 (true place 110) has gist a frame ahead (111) and ldb, bow a frame behind (109). The
  // frame one ahead of the line collects every older vote the line does, so gist's vote puts
  // the window's winner at 111; the query's own channels (median 109) place the walker behind
  // it, and the frame told is 110. The paper's rule tells its winner.
  const OnAndOff maps = OnAndOffMaps(23, 10.0);
  const map::RouteMap& m = maps.map;
  for (const DecisionRule rule : {DecisionRule::kCalibrated, DecisionRule::kPaper}) {
    INFO(DecisionRuleName(rule));
    MatcherOptions mo = DescriptorOptions();
    mo.decision = rule;
    if (rule == DecisionRule::kPaper) mo.threshold = 0.0;
    auto matcher = Matcher::Create(maps.view, mo);
    REQUIRE(matcher.ok());
    for (int64_t k = 0; k < 10; ++k) {
      const MatchResult r = matcher->PushDescriptors(testing::DescriptorsOf(m, 100 + k));
      REQUIRE(r.status != MatchStatus::kError);
      CHECK(r.best_frame == r.window_winner);  // Every channel at the winner: no step.
    }
    std::map<std::string, Descriptor> q = testing::DescriptorsOf(m, 109);
    q["gist/color"] = testing::DescriptorsOf(m, 111).at("gist/color");
    const MatchResult r = matcher->PushDescriptors(q);
    REQUIRE(r.status != MatchStatus::kError);
    REQUIRE(r.window_winner == 111);
    REQUIRE_FALSE(r.top.empty());
    CHECK(r.top[0].frame == 111);      // The window's ranking is the cone's.
    CHECK(r.score == r.top[0].score);  // The score is the winner's.
    const nlohmann::json j = MatchResultToJson(r);
    CHECK(j.at("window_winner") == 111);
    // CSV: best_frame is the fifth column, window_winner the last.
    const std::string row = MatchResultToCsvRow(r);
    std::vector<std::string> cells;
    for (size_t at = 0, comma; at <= row.size(); at = comma + 1) {
      comma = row.find(',', at);
      if (comma == std::string::npos) comma = row.size();
      cells.push_back(row.substr(at, comma - at));
    }
    REQUIRE(cells.size() > 5);
    CHECK(cells.back() == "111");
    if (rule == DecisionRule::kCalibrated) {
      CHECK(r.best_frame == 110);
      REQUIRE(r.matched());  // Every channel supports it: certified.
      CHECK(r.frame_index == 110);
      CHECK(r.frame_id == m.frames[110].id);
      CHECK(r.lat_deg == m.frames[110].fix.lat_deg);
      CHECK(r.easting_m == m.frames[110].easting_m);
      CHECK(j.at("best_frame") == 110);
      CHECK(cells[4] == "110");
    } else {
      CHECK(r.best_frame == 111);
      CHECK(r.frame_index == 111);
      CHECK(cells[4] == "111");
    }
  }
  // The same walk, the last query with a fix at frame 111 (frames 10 m apart): a gate of 5 m
  // holds 111 alone, where every channel matches and the place told is 111; one of 25 m holds
  // 109 .. 113, where ldb and bow find 109 again and the place told is 110, inside the gate.
  // (A gate that leaves the frame before out is ConeScorer::ReportedPlace's test.)
  for (const double radius_m : {5.0, 25.0}) {
    INFO("gate radius " << radius_m);
    MatcherOptions mo = DescriptorOptions();
    mo.gnss_radius_m = radius_m;
    auto matcher = Matcher::Create(maps.view, mo);
    REQUIRE(matcher.ok());
    for (int64_t k = 0; k < 10; ++k) {
      REQUIRE(matcher->PushDescriptors(testing::DescriptorsOf(m, 100 + k)).status !=
              MatchStatus::kError);
    }
    std::map<std::string, Descriptor> q = testing::DescriptorsOf(m, 109);
    q["gist/color"] = testing::DescriptorsOf(m, 111).at("gist/color");
    const MatchResult r = matcher->PushDescriptors(q, m.frames[111].fix);
    REQUIRE(r.status != MatchStatus::kError);
    REQUIRE(r.gated);
    CHECK(std::binary_search(r.gate_frames.begin(), r.gate_frames.end(), int64_t{110}) ==
          (radius_m > 10));
    REQUIRE(r.window_winner == 111);
    for (const ChannelMatch& c : r.channels) UNSCOPED_INFO(c.channel << " " << c.frame);
    CHECK(r.best_frame == (radius_m > 10 ? 110 : 111));
    CHECK(std::binary_search(r.gate_frames.begin(), r.gate_frames.end(), r.best_frame));
  }
}

TEST_CASE("a walker standing still is counted once: stationary queries do not enter the window",
          "[calibration][matcher]") {
  const OnAndOff maps = OnAndOffMaps(23, 5.0);
  const map::RouteMap& m = maps.map;
  const map::RouteMap& elsewhere = maps.elsewhere;
  const std::shared_ptr<const MapView>& view = maps.view;
  for (const double fraction : {0.25, 0.0}) {
    INFO("stationary_fraction " << fraction);
    MatcherOptions mo = DescriptorOptions();
    mo.stationary_fraction = fraction;
    auto matcher = Matcher::Create(view, mo);
    REQUIRE(matcher.ok());
    std::vector<std::map<std::string, Descriptor>> walk;
    std::vector<map::GnssFix> fixes;
    std::vector<uint8_t> flags;
    auto push = [&](const std::map<std::string, Descriptor>& d, const map::GnssFix& fix) {
      walk.push_back(d);
      fixes.push_back(fix);
      const MatchResult r = matcher->PushDescriptors(d, fix);
      REQUIRE(r.status != MatchStatus::kError);
      CHECK(r.query_index == static_cast<int64_t>(walk.size()) - 1);
      CHECK(MatchResultToJson(r).at("stationary") == r.stationary);
      flags.push_back(r.stationary ? 1 : 0);
      return r;
    };
    // Along the route (frames 5 m apart, no fix: ungated), then standing off it: the same
    // off-map picture 12 times.
    for (int64_t j = 60; j < 75; ++j)
      CHECK_FALSE(push(testing::DescriptorsOf(m, j), {}).stationary);
    const auto off = testing::DescriptorsOf(elsewhere, 3);
    const MatchResult first = push(off, {});
    CHECK_FALSE(first.stationary);
    for (int k = 0; k < 12; ++k) {
      const MatchResult r = push(off, {});
      CHECK(r.stationary == (fraction > 0));
      if (fraction > 0) {
        // No new evidence: not reported; the unchanged window's winner is the first's, and so
        // is the place told for it (from the votes of the query it repeats).
        CHECK(r.window_winner == first.window_winner);
        CHECK(r.best_frame == first.best_frame);
        CHECK(r.confidence == 0.0);
        CHECK_FALSE(r.matched());
      }
    }
    // Another picture with a fix, then the same picture with a fix far from it: the walker
    // moved while the camera saw no change; then again at that fix: standing.
    const auto off2 = testing::DescriptorsOf(elsewhere, 9);
    map::GnssFix here = m.frames[70].fix;
    map::GnssFix far = here;
    far.lat_deg += 0.001;  // About 111 m north, beyond the 15 m gate radius.
    CHECK_FALSE(push(off2, here).stationary);
    CHECK_FALSE(push(off2, far).stationary);
    CHECK(push(off2, far).stationary == (fraction > 0));
    auto recomputed = matcher->StationaryFlags(walk, fixes);
    REQUIRE(recomputed.ok());
    CHECK(*recomputed == flags);
    // The paper's decision counts every query.
    MatcherOptions paper = mo;
    paper.decision = DecisionRule::kPaper;
    auto pm = Matcher::Create(view, paper);
    REQUIRE(pm.ok());
    auto none = pm->StationaryFlags(walk, fixes);
    REQUIRE(none.ok());
    CHECK(std::count(none->begin(), none->end(), 1) == 0);
    CHECK_FALSE(matcher->StationaryFlags(walk, {}).ok());
  }
  {
    // The boundary: a picture that moved by 0.1 of the map's typical step in every dense
    // channel is stationary, one that moved by 0.5 of it in one of them is not (the step is
    // the median distance between consecutive map frames; BoW does not count).
    auto matcher = Matcher::Create(view, DescriptorOptions());
    REQUIRE(matcher.ok());
    const ChannelView& gist = *view->FindChannel("gist/color");
    std::vector<double> steps;
    for (int64_t j = 0; j + 1 < view->num_frames(); ++j) {
      steps.push_back(*gist.Distances(gist.Row(j), {j + 1}).value().begin());
    }
    std::nth_element(steps.begin(), steps.begin() + steps.size() / 2, steps.end());
    const double step = steps[steps.size() / 2];
    const auto base = testing::DescriptorsOf(m, 100);
    auto moved = [&](double fraction) {
      auto d = base;
      // Along one axis by fraction x step (L2); the bits and words unchanged.
      d.at("gist/color").f32[0] += static_cast<float>(fraction * step);
      return d;
    };
    CHECK_FALSE(matcher->PushDescriptors(base).stationary);
    CHECK(matcher->PushDescriptors(moved(0.1)).stationary);
    CHECK(matcher->PushDescriptors(moved(0.2)).stationary);
    CHECK_FALSE(matcher->PushDescriptors(moved(0.5)).stationary);
    // Compared with the last query that entered (moved 0.5), not with the first.
    CHECK(matcher->PushDescriptors(moved(0.6)).stationary);
  }
  MatcherOptions bad = DescriptorOptions();
  bad.stationary_fraction = 1.0;
  CHECK_THAT(Matcher::Create(view, bad).status().message(), Catch::Contains("stationary_fraction"));
}

TEST_CASE("a window longer than the stored sample keeps honest gets a null sample of its own",
          "[calibration][matcher]") {
  CalibrationOptions o;
  CHECK(MaxWindow(o) == 15);  // Exclusion 20 - rival radius 5 (walks of 40).
  o.walk_length = 7;
  CHECK(MaxWindow(o) == 7);
  o.exclusion_radius_frames = 3;
  CHECK(MaxWindow(o) == 0);
  CHECK(ForWindow({}, 10).exclusion_radius_frames == 20);
  CHECK(ForWindow({}, 10).walk_length == 40);
  CHECK(ForWindow({}, 20).exclusion_radius_frames == 25);
  CHECK(ForWindow({}, 15).walk_length == 40);  // Honest already: unchanged.
  CHECK(ForWindow({}, 20).walk_length == 80);
  CHECK(ForWindow({}, 50).exclusion_radius_frames == 55);
  CHECK(ForWindow({}, 50).walk_length == 200);
  CHECK(MaxWindow(ForWindow(o, 33)) == 33);

  std::mt19937_64 rng(9);
  map::RouteMap m = Map(rng, {300}, 0.0);
  CalibrationOptions other;  // Not the defaults, so a stored sample is told from a drawn one.
  other.walk_length = 30;
  other.exclusion_radius_frames = 18;
  auto stored = CalibrateRouteMap(m, other);  // Windows up to 13.
  REQUIRE(stored.ok());
  m.calibration = *stored;
  auto view = View(m);
  auto same = ResolveCalibration(*view, kChannels, {}, 13);
  REQUIRE(same.ok());
  CHECK((*same)->options.walk_length == 30);
  CHECK((*same)->frame == view->calibration()->frame);
  CHECK((*same)->Find("ldb/color")->ratio == view->calibration()->Find("ldb/color")->ratio);
  SampleChoice c = ChooseSample(*view, kChannels, {}, 13);
  CHECK(c.stored);
  CHECK(c.n_q_min == 1);
  CHECK(c.n_q_max == 13);
  // 14 and 15: drawn with the given (default) options, which serve 14..15.
  c = ChooseSample(*view, kChannels, {}, 14);
  CHECK_FALSE(c.stored);
  CHECK(c.options.walk_length == 40);
  CHECK(c.n_q_min == 14);
  CHECK(c.n_q_max == 15);
  auto drawn14 = ResolveCalibration(*view, kChannels, {}, 14);
  REQUIRE(drawn14.ok());
  CHECK((*drawn14)->options.walk_length == 40);
  // A channel the stored sample lacks: drawn, serving 1..15.
  c = ChooseSample(*view, {"gist/color", "cnn/color"}, {}, 10);
  CHECK_FALSE(c.stored);
  CHECK(c.n_q_min == 1);
  CHECK(c.n_q_max == 15);
  CHECK(c.Id() != ChooseSample(*view, kChannels, {}, 10).Id());
  for (const int n_q : {16, 50}) {
    INFO("n_q " << n_q);
    c = ChooseSample(*view, kChannels, {}, n_q);
    CHECK(c.n_q_min == n_q);  // Raised for this window alone.
    CHECK(c.n_q_max == n_q);
    auto own = ResolveCalibration(*view, kChannels, {}, n_q);
    REQUIRE(own.ok());
    CHECK(MaxWindow((*own)->options) >= n_q);
    auto drawn = ComputeCalibration(*view, kChannels, ForWindow({}, n_q));
    REQUIRE(drawn.ok());
    CHECK((*own)->frame == drawn->frame);
    for (const std::string& c : kChannels) CHECK((*own)->Find(c)->ratio == drawn->Find(c)->ratio);
  }
  // A matcher with a 50-query window weighs its full windows against full null windows: an
  // exact walk along the route is reported beyond query 40 (a sample of 40-frame walks has no
  // full window of 50, and every query would get confidence 0).
  MatcherOptions mo = DescriptorOptions(50);
  mo.gnss_gating = false;
  auto matcher = Matcher::Create(view, mo);
  REQUIRE(matcher.ok());
  MatchResult last;
  for (int64_t j = 100; j < 160; ++j) last = matcher->PushDescriptors(testing::DescriptorsOf(m, j));
  CHECK(last.query_index == 59);
  // 300 frames in walks of 200: 151 + 51 full windows of 50.
  CHECK(matcher->max_full_window_confidence() == 202.0 / 203.0);
  MatcherOptions paper = mo;
  paper.decision = DecisionRule::kPaper;
  auto pm = Matcher::Create(view, paper);
  REQUIRE(pm.ok());
  CHECK(std::isnan(pm->max_full_window_confidence()));
  CHECK(last.confidence > 0.97);
  CHECK(last.status == MatchStatus::kMatched);
  CHECK(last.frame_index == 159);
}

TEST_CASE("a pseudo-query left without candidates is no null sample: a tiny map certifies nothing",
          "[calibration][matcher]") {
  std::mt19937_64 rng(10);
  // One segment of 21 frames: every frame lies within the exclusion (20) of every other.
  const map::RouteMap tiny = Map(rng, {21}, 0.0);
  auto view = View(tiny);
  auto cal = ComputeCalibration(*view, kChannels);
  REQUIRE(cal.ok());
  for (const ChannelCalibration& c : cal->channels) {
    for (int64_t b : c.best) CHECK(b == kNoMatch);
    CHECK(c.sorted.empty());  // No ratio sample: every vote weighs 0.
    CHECK(ChannelConfidence(c, 0.0) == 0.0);
  }
  ConeOptions cone;
  cone.weights = {1.0, 1.0, 1.0};
  cone.num_frames = view->num_frames();
  auto null = NullScores(*cal, kChannels, cone);
  REQUIRE(null.ok());
  for (const auto& w : *null) CHECK(w.empty());  // No window of empty votes counts.
  // An exact walk along the map is never reported (before: every window of the null had
  // consensus 0, so any vote at all beat it).
  MatcherOptions mo = DescriptorOptions();
  mo.gnss_gating = false;
  auto matcher = Matcher::Create(view, mo);
  REQUIRE(matcher.ok());
  CHECK(matcher->max_full_window_confidence() == 0.0);  // No null window: nothing certified.
  for (int64_t j = 0; j < 21; ++j) {
    const MatchResult r = matcher->PushDescriptors(testing::DescriptorsOf(tiny, j));
    CHECK(r.status == MatchStatus::kNotInMap);
    CHECK(r.confidence == 0.0);
  }
  // Pseudo-queries with candidates keep their place in the sample; the others are left out of
  // the sorted ratios and of every window that holds them: on a 30-frame segment frames 9..20
  // have every other frame within 20 of them.
  const map::RouteMap two = Map(rng, {30}, 0.0);
  auto v2 = View(two);
  CalibrationOptions o;
  o.walk_length = 30;
  auto c2 = ComputeCalibration(*v2, kChannels, o);
  REQUIRE(c2.ok());
  for (const ChannelCalibration& c : c2->channels) {
    std::vector<float> want;
    for (size_t k = 0; k < c.best.size(); ++k) {
      const int64_t f = c2->frame[k];
      if (f >= 9 && f <= 20) {
        CHECK(c.best[k] == kNoMatch);
      } else if (c.channel != "bow/color") {  // BoW may share no word with any candidate.
        CHECK(c.best[k] != kNoMatch);
      }
      if (c.best[k] != kNoMatch) want.push_back(c.ratio[k]);
    }
    std::sort(want.begin(), want.end());
    CHECK(c.sorted == want);
  }
  cone.num_frames = v2->num_frames();
  cone.n_q = 3;
  auto n2 = NullScores(*c2, kChannels, cone);
  REQUIRE(n2.ok());
  // Windows of 3 inside frames 0..8 (7) and 21..29 (7); none holds an abstainer.
  CHECK((*n2)[2].size() == 14);
  CHECK((*n2)[0].size() == 18);
}

TEST_CASE("the confidence is a conformal rank: P(confidence > t) <= 1 - t for any null size",
          "[calibration]") {
  CHECK(ScoreConfidence({}, 1.0) == 0.0);
  CHECK(ScoreConfidence({0.1, 0.2, 0.3}, 0.35) == 0.75);
  CHECK(ScoreConfidence({0.1, 0.2, 0.3}, 0.2) == 0.25);  // Strictly below; ties do not count.
  CHECK(ScoreConfidence({0.1, 0.2, 0.3}, 0.05) == 0.0);
  for (const int n : {1, 5, 20, 32, 33, 73, 930}) {
    std::vector<double> null;
    for (int k = 1; k <= n; ++k) null.push_back(k);
    // An off-map window exchangeable with the n null ones ranks 0..n below with equal
    // probability: score k + 0.5 for rank k.
    for (const double t : {0.5, 0.9, 0.97, 0.99}) {
      INFO("n " << n << ", t " << t);
      int passes = 0;
      for (int k = 0; k <= n; ++k) passes += ScoreConfidence(null, k + 0.5) > t;
      CHECK(static_cast<double>(passes) / (n + 1) <= 1.0 - t + 1e-12);
    }
    // The largest confidence a null of n windows allows: n / (n + 1).
    CHECK(ScoreConfidence(null, n + 1.0) == static_cast<double>(n) / (n + 1));
    CHECK((ScoreConfidence(null, n + 1.0) > 0.97) == (n >= 33));
  }
}

namespace {

// Reports of a calibrated matcher (same-place radius `radius`, no GNSS) over a walk of frames
// 0..59 of `walk` (their stored descriptors); every report must be within 5 places of the
// query, a frame's place being place_of(frame).
int CountReports(const std::shared_ptr<const MapView>& v, double radius, const map::RouteMap& walk,
                 const std::function<int64_t(int64_t)>& place_of) {
  MatcherOptions o = DescriptorOptions();
  o.gnss_gating = false;
  o.calibration.same_place_radius_m = radius;
  auto matcher = Matcher::Create(v, o);
  REQUIRE(matcher.ok());
  int reported = 0;
  for (int64_t j = 0; j < 60; ++j) {
    const MatchResult r = matcher->PushDescriptors(testing::DescriptorsOf(walk, j));
    if (r.status == MatchStatus::kMatched) {
      ++reported;
      CHECK(std::abs(place_of(r.frame_index) - j) <= 5);
    }
  }
  return reported;
}

// A route surveyed twice: `once` (one positioned segment) merged with a copy of itself whose
// frames sit `shift_m` metres east of the first survey's (same descriptors, ids prefixed).
map::RouteMap Twice(const map::RouteMap& once, double shift_m) {
  map::MergeOptions mo;
  mo.id_prefixes = {"a/", "b/"};
  mo.join_shards = false;
  auto merged = map::MergeMaps({&once, &once}, mo);
  REQUIRE(merged.ok());
  map::RouteMap m = std::move(merged).value();
  for (map::MapFrame& f : m.frames) {
    if (f.segment == 1) f.easting_m += shift_m;
  }
  m.grid = {};  // Rebuilt over the moved positions by FromRouteMap.
  m.calibration = {};
  return m;
}

// The relation is symmetric (the current-support test relies on it: "vote b shows a place of
// j*'s neighbourhood" is asked of b's own same-place frames), and the tuner's table of some
// frames answers as SamePlaceFrames does.
void CheckSamePlaceTable(const MapView& view, double radius) {
  const int64_t n = view.num_frames();
  std::vector<std::vector<int64_t>> twins(static_cast<size_t>(n));
  for (int64_t j = 0; j < n; ++j) {
    twins[static_cast<size_t>(j)] = SamePlaceFrames(view, view.SegmentOf(j), j, j, radius);
  }
  int64_t pairs = 0;
  for (int64_t a = 0; a < n; ++a) {
    for (const int64_t b : twins[static_cast<size_t>(a)]) {
      if (b == a) continue;
      INFO("radius " << radius << ": " << a << " shows the place of " << b);
      const auto& back = twins[static_cast<size_t>(b)];
      CHECK(std::binary_search(back.begin(), back.end(), a));
      ++pairs;
    }
  }
  CHECK(pairs > 0);
  // Every other frame, some twice, one outside the map: rows for the frames kept only.
  std::vector<int64_t> some;
  for (int64_t j = 0; j < n; j += 2) some.push_back(j);
  some.push_back(0);
  some.push_back(n);
  const SamePlaceTable table = SamePlaceTable::Build(view, radius, some);
  CHECK(table.size() == static_cast<size_t>((n + 1) / 2));
  CHECK_FALSE(table.Covers(n));
  for (int64_t j = 0; j < n; ++j) {
    CHECK(table.Covers(j) == (j % 2 == 0));
    for (int64_t lo = 0; lo < n; lo += 3) {
      for (const int64_t w : {0, 4}) {
        INFO("radius " << radius << " frame " << j << " [" << lo << ", " << lo + w << "]");
        CHECK(table.ShowsPlaceIn(j, lo, lo + w) ==
              (j % 2 == 0 && AnyIn(twins[static_cast<size_t>(j)], lo, lo + w)));
      }
    }
  }
}

// SamePlaceFrames by brute force: frames g of other segments within radius + max(h(f), h(g))
// of some positioned frame f of [lo, hi] in `seg`, h = half the longer own-segment step.
std::vector<int64_t> BruteSamePlace(const MapView& v, int32_t seg, int64_t lo, int64_t hi,
                                    double radius) {
  const auto& e = v.easting_m();
  const auto& n = v.northing_m();
  auto dist = [&](int64_t a, int64_t b) {
    return std::hypot(e[static_cast<size_t>(a)] - e[static_cast<size_t>(b)],
                      n[static_cast<size_t>(a)] - n[static_cast<size_t>(b)]);
  };
  auto half_step = [&](int64_t f) {
    double step = 0;
    for (int64_t k : {f - 1, f + 1}) {
      if (k >= 0 && k < v.num_frames() && v.SegmentOf(k) == v.SegmentOf(f) &&
          std::isfinite(dist(f, k)))
        step = std::max(step, dist(f, k));
    }
    return std::min(0.5 * step, 10.0 * radius);
  };
  std::vector<int64_t> out;
  for (int64_t f = std::max<int64_t>(lo, 0); f <= std::min(hi, v.num_frames() - 1); ++f) {
    if (v.SegmentOf(f) != seg || !std::isfinite(e[static_cast<size_t>(f)])) continue;
    for (int64_t g = 0; g < v.num_frames(); ++g) {
      // Symmetric: either frame's half step widens the radius.
      if (v.SegmentOf(g) != seg && dist(f, g) <= radius + std::max(half_step(f), half_step(g)))
        out.push_back(g);
    }
  }
  std::sort(out.begin(), out.end());
  out.erase(std::unique(out.begin(), out.end()), out.end());
  return out;
}

}  // namespace

TEST_CASE("frames of other segments that show the same places equal a brute-force search",
          "[calibration]") {
  std::mt19937_64 rng(21);
  // Three segments: 0 and 1 along one line (1 shifted 4 m east, frames 3 m apart), 2 along
  // it with frames 40 m apart (a sparse survey: half its step widens its reach), plus one
  // segment far away.
  testing::SyntheticMapOptions o;
  o.segment_sizes = {30, 30, 5, 10};
  o.l2_dimension = 8;
  o.hamming_bytes = 4;
  o.words = 30;
  o.offset_m = [](int s, int64_t k, int64_t) {
    if (s == 0) return std::pair{0.0, 3.0 * k};
    if (s == 1) return std::pair{4.0, 3.0 * k};
    if (s == 2) return std::pair{-2.0, 40.0 * k + 7.0};
    return std::pair{5000.0, 3.0 * k};
  };
  map::RouteMap m = testing::SyntheticMap(rng, o);
  // Some frames without a fix (they show no known place, and their neighbours' steps skip
  // them), one of them in the sparse survey.
  for (int64_t j : {5, 6, 40, 62}) {
    m.frames[static_cast<size_t>(j)].fix = {};
    m.frames[static_cast<size_t>(j)].easting_m = map::kNaN;
    m.frames[static_cast<size_t>(j)].northing_m = map::kNaN;
  }
  m.grid = {};
  auto view = View(std::move(m));
  CHECK(view->num_positioned_segments() == 4);
  CHECK(view->max_half_step_m() == Approx(20.0).epsilon(0.002));  // The sparse survey's 40 m steps.
  for (double radius : {0.5, 2.0, 5.0, 20.0}) {
    for (int32_t seg = 0; seg < 4; ++seg) {
      const int64_t first = view->segment_starts()[static_cast<size_t>(seg)];
      for (int64_t c : {first, first + 3, first + 12}) {
        for (int64_t half : {0, 2, 20}) {
          INFO("radius " << radius << " segment " << seg << " centre " << c << " half " << half);
          CHECK(SamePlaceFrames(*view, seg, c - half, c + half, radius) ==
                BruteSamePlace(*view, seg, c - half, c + half, radius));
        }
      }
    }
    CheckSamePlaceTable(*view, radius);
  }
  CHECK(SamePlaceFrames(*view, 0, 0, 29, 0.0).empty());  // 0 = by frames alone.
  // Symmetric: dense frame 10 (y = 30 m) reaches the sparse survey's frame at y = 47 m (17 m
  // away, beyond 5 m + its own half step of 1.5 m, within 5 m + the sparse frame's 20 m), as
  // that frame reaches it.
  const int64_t sparse = view->segment_starts()[2] + 1;  // y = 47 m
  const std::vector<int64_t> from_dense = SamePlaceFrames(*view, 0, 10, 10, 5.0);
  CHECK(std::count(from_dense.begin(), from_dense.end(), sparse) == 1);
  const std::vector<int64_t> from_sparse = SamePlaceFrames(*view, 2, sparse, sparse, 5.0);
  CHECK(std::count(from_sparse.begin(), from_sparse.end(), int64_t{10}) == 1);
  // The far segment shows no place of the others, and one survey alone has no twins.
  CHECK(SamePlaceFrames(*view, 3, 70, 79, 20.0).empty());
  std::mt19937_64 rng2(22);
  auto single = View(Map(rng2, {40}, 3.0));
  CHECK(single->num_positioned_segments() == 1);
  CHECK(SamePlaceFrames(*single, 0, 0, 39, 20.0).empty());
}

TEST_CASE("a place surveyed twice is neither its own rival nor a null sample of an off-map place",
          "[calibration][matcher]") {
  std::mt19937_64 rng(23);
  const map::RouteMap once = Map(rng, {120}, 3.0);
  const map::RouteMap twice_map = Twice(once, 2.0);
  auto view1 = View(once);
  auto view2 = View(twice_map);
  REQUIRE(view2->num_positioned_segments() == 2);
  const int64_t n = 120;
  CalibrationOptions with;  // same_place_radius_m 20 (default)
  CalibrationOptions without = with;
  without.same_place_radius_m = 0.0;
  auto cal_with = ComputeCalibration(*view2, kChannels, with);
  auto cal_without = ComputeCalibration(*view2, kChannels, without);
  REQUIRE(cal_with.ok());
  REQUIRE(cal_without.ok());
  // Place of a frame = its index within its survey. By frames alone nearly every pseudo-query
  // finds its own place in the other survey; with the rule none comes within the exclusion.
  for (size_t c = 0; c < kChannels.size(); ++c) {
    size_t own_without = 0, own_with = 0, counted = 0;
    for (size_t k = 0; k < cal_with->frame.size(); ++k) {
      const int64_t p = cal_with->frame[k] % n;
      const int64_t b1 = cal_with->channels[c].best[k], b0 = cal_without->channels[c].best[k];
      if (b0 == kNoMatch) continue;
      ++counted;
      own_without += std::abs(b0 % n - p) <= with.exclusion_radius_frames ? 1 : 0;
      if (b1 != kNoMatch) own_with += std::abs(b1 % n - p) <= with.exclusion_radius_frames;
    }
    INFO(kChannels[c]);
    CHECK(counted > 100);
    CHECK(own_without >= counted * 9 / 10);
    CHECK(own_with == 0);
  }
  // A query at a mapped place: the other survey's copy of it is no rival. Its ratio on the
  // doubled map equals the one on the single survey (the copies are identical); by frames
  // alone the copy is the rival, at distance 0: ratio 1, no evidence at all.
  for (const std::string& name : kChannels) {
    const ChannelView* c2 = view2->FindChannel(name);
    const ChannelView* c1 = view1->FindChannel(name);
    for (int64_t j : {10, 55, 100}) {
      const Descriptor q = c1->Row(j);
      auto b2 = c2->FindBest(q, nullptr);
      auto b1 = c1->FindBest(q, nullptr);
      REQUIRE(b2.ok());
      REQUIRE(b1.ok());
      auto r_with = DistinctivenessRatio(*view2, *c2, q, *b2, nullptr, 5, true, 20.0);
      auto r_without = DistinctivenessRatio(*view2, *c2, q, *b2, nullptr, 5, true, 0.0);
      auto r_single = DistinctivenessRatio(*view1, *c1, q, *b1, nullptr, 5, true, 20.0);
      REQUIRE(r_with.ok());
      REQUIRE(r_without.ok());
      REQUIRE(r_single.ok());
      INFO(name << " frame " << j);
      CHECK(*r_with == Approx(*r_single));
      CHECK(*r_with < 1.0);
      CHECK(*r_without == 1.0);
    }
  }
  // End to end: a walk along the first survey is reported on the doubled map with the rule,
  // as on the single survey, and never by frames alone.
  auto count_reports = [&](const std::shared_ptr<const MapView>& v, double radius) {
    return CountReports(v, radius, once, [&](int64_t f) { return f % n; });
  };
  const int single_reports = count_reports(view1, 20.0);
  CHECK(single_reports >= 40);
  CHECK(count_reports(view2, 20.0) >= single_reports - 5);
  CHECK(count_reports(view2, 0.0) == 0);
}

TEST_CASE("a sample drawn by frames alone is used only where no place can be shown twice",
          "[calibration]") {
  std::mt19937_64 rng(24);
  const map::RouteMap once = Map(rng, {60}, 3.0);
  map::RouteMap twice_map = Twice(once, 0.0);
  map::RouteMap single = once;
  for (map::RouteMap* m : {&single, &twice_map}) {
    auto v = View(*m);
    auto cal = ComputeCalibration(*v, kChannels);
    REQUIRE(cal.ok());
    m->calibration = ToCalibrationData(*cal);
    CHECK(m->calibration.exclusion == "frame");
    CHECK(m->calibration.same_place_radius_m == 20.0);
    CHECK(View(*m)->calibration() != nullptr);  // Current: taken as stored.
    CHECK(m->calibration.same_place_loops);
    m->calibration.same_place_radius_m.reset();  // As schema 1.3 wrote it.
    m->calibration.same_place_loops = false;
  }
  auto v1 = View(single);
  REQUIRE(v1->calibration() != nullptr);  // One positioned segment: both rules agree.
  CHECK(v1->calibration()->options.same_place_radius_m == 0.0);
  CHECK(View(twice_map)->calibration() == nullptr);  // Drawn again by the matcher.
  CHECK(map::CalibrationIsCurrent(single.calibration, 1, false));
  CHECK_FALSE(map::CalibrationIsCurrent(single.calibration, 1, true));  // A loop in it.
  CHECK_FALSE(map::CalibrationIsCurrent(twice_map.calibration, 2, false));
}

namespace {

// A circuit walked as one segment: frames 0..59 north along a street 3 m apart, 60..119 south
// along a parallel street 30 m east (other places), 120..179 north along the first street
// again, 1 m east of the first pass, with the first pass's descriptors (the same places
// seen again).
map::RouteMap Circuit(std::mt19937_64& rng) {
  testing::SyntheticMapOptions o = testing::SmallMapOptions({120});
  o.offset_m = [](int, int64_t k, int64_t) {
    return k < 60 ? std::pair{0.0, 3.0 * k} : std::pair{30.0, 177.0 - 3.0 * (k - 60)};
  };
  const map::RouteMap two_streets = testing::SyntheticMap(rng, o);
  map::TrimOptions t;
  t.frames = map::FrameRange{0, 60};
  auto first = map::TrimMap(two_streets, t);
  REQUIRE(first.ok());
  map::MergeOptions mo;
  mo.id_prefixes = {"lap/", "again/"};
  mo.join_shards = false;
  auto merged = map::MergeMaps({&two_streets, &*first}, mo);
  REQUIRE(merged.ok());
  map::RouteMap m = std::move(merged).value();
  for (map::MapFrame& f : m.frames) {
    if (f.segment == 1) f.easting_m += 1.0;
    f.segment = 0;
  }
  m.segments.resize(1);
  m.segments[0].frame_count = static_cast<int64_t>(m.frames.size());
  m.grid = {};
  m.calibration = {};
  return m;
}

}  // namespace

TEST_CASE("a place a walk shows twice within one segment is one place", "[calibration]") {
  std::mt19937_64 rng(31);
  const map::RouteMap circuit = Circuit(rng);
  REQUIRE(circuit.frames.size() == 180);
  auto view = View(circuit);
  REQUIRE(view->segments().size() == 1);
  // The second pass is the first pass's revisit, frame for frame; besides, the other street's
  // last frame (30 m from the start, but a 29 m step from the next frame, which widens its
  // place by half of it) shows the start's place.
  const auto revisits = view->Revisits(20.0);
  CHECK(revisits->num_revisited_frames() == 122);
  for (int64_t j : {0, 30, 59}) {
    const std::vector<int64_t> same = SamePlaceFrames(*view, 0, j, j, 20.0);
    CHECK(std::find(same.begin(), same.end(), j + 120) != same.end());
    for (int64_t g : same) CHECK((g >= 120 || (j == 0 && g == 119)));
    CHECK(SamePlaceFrames(*view, 0, j, j, 0.0).empty());  // Frames alone.
  }
  CheckSamePlaceTable(*view, 20.0);  // Revisits within the segment: symmetric, tabled alike.
  // The null: with the rule no pseudo-query of one pass finds its own place in the other;
  // by frames alone (nearly) all of them do.
  CalibrationOptions with, without;
  without.same_place_radius_m = 0.0;
  auto cal_with = ComputeCalibration(*view, kChannels, with);
  auto cal_without = ComputeCalibration(*view, kChannels, without);
  REQUIRE(cal_with.ok());
  REQUIRE(cal_without.ok());
  auto place = [](int64_t j) { return j >= 120 ? j - 120 : j; };  // -1 for the other street.
  for (size_t c = 0; c < kChannels.size(); ++c) {
    size_t own_with = 0, own_without = 0, counted = 0;
    for (size_t k = 0; k < cal_with->frame.size(); ++k) {
      const int64_t p = cal_with->frame[k];
      if (p >= 60 && p < 120) continue;  // The other street is shown once.
      const int64_t b1 = cal_with->channels[c].best[k], b0 = cal_without->channels[c].best[k];
      if (b0 == kNoMatch || b1 == kNoMatch) continue;
      ++counted;
      const bool second_street0 = b0 >= 60 && b0 < 120, second_street1 = b1 >= 60 && b1 < 120;
      own_without += !second_street0 && std::abs(place(b0) - place(p)) <= 20 ? 1 : 0;
      own_with += !second_street1 && std::abs(place(b1) - place(p)) <= 20 ? 1 : 0;
    }
    INFO(kChannels[c]);
    CHECK(counted > 60);
    CHECK(own_without >= counted * 9 / 10);
    CHECK(own_with == 0);
  }
  // End to end: a walk along the first pass is reported on the circuit as on a map of the
  // first pass alone, and by frames alone (each place its own rival) not at all.
  map::TrimOptions t;
  t.frames = map::FrameRange{0, 120};
  auto once = map::TrimMap(circuit, t);
  REQUIRE(once.ok());
  once->calibration = {};
  auto count_reports = [&](const std::shared_ptr<const MapView>& v, double radius) {
    return CountReports(v, radius, circuit, place);
  };
  const int once_reports = count_reports(View(*once), 20.0);
  CHECK(once_reports >= 40);
  CHECK(count_reports(view, 20.0) >= once_reports - 5);
  CHECK(count_reports(view, 0.0) == 0);
  // A stored sample that did not join the revisits (schema 1.4) is not used on this map; one
  // that did is.
  map::RouteMap stored = circuit;
  stored.calibration = ToCalibrationData(*cal_with);
  CHECK(stored.calibration.same_place_loops);
  CHECK(View(stored)->calibration() != nullptr);
  stored.calibration.same_place_loops = false;
  CHECK(View(stored)->calibration() == nullptr);
  // Matches saved against a sample name it; one drawn by today's rule says it joins revisits,
  // so matches recorded before it are refused on such a map rather than weighed otherwise.
  CHECK_THAT(ChooseSample(*view, kChannels, CalibrationOptions{}, 10).Id(),
             Catch::Contains("same_place_radius_m=20 same_place_loops=1"));
  CHECK_FALSE(map::CalibrationIsCurrent(stored.calibration, 1, true));
}

TEST_CASE("the bar of a threshold decides exactly as the conformal rank does", "[calibration]") {
  std::mt19937_64 rng(25);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  CHECK_FALSE(PassingBar({}, 0.5).has_value());
  for (int n : {1, 2, 5, 32, 33, 89, 97, 200}) {
    std::vector<double> null(static_cast<size_t>(n));
    for (double& x : null) x = std::floor(u(rng) * 20.0) / 20.0;  // Ties on purpose.
    std::sort(null.begin(), null.end());
    // 0.7 with n + 1 = 90 puts t (n + 1) a hair below 63 in double arithmetic.
    for (double t : {0.0, 0.3, 0.5, 0.7, 0.9, 0.95, 0.97, 0.99}) {
      const std::optional<double> bar = PassingBar(null, t);
      std::vector<double> scores = null;
      for (double x : null) {
        scores.push_back(std::nextafter(x, 2.0));
        scores.push_back(std::nextafter(x, -1.0));
      }
      scores.push_back(2.0);
      for (double s : scores) {
        INFO("n " << n << " t " << t << " score " << s);
        CHECK((ScoreConfidence(null, s) > t) == (bar.has_value() && s > *bar));
      }
    }
  }
}

TEST_CASE("out-of-range sample options and an inconsistent in-memory sample are refused",
          "[calibration]") {
  CalibrationOptions o;
  CHECK(o.Validate().ok());
  o.max_gate_frames = int64_t{1} << 62;  // The gate-size loop would run away.
  CHECK_THAT(o.Validate().message(), Catch::Contains("max_gate_frames"));
  o = {};
  o.rival_radius_frames = std::numeric_limits<int64_t>::max() - 3;  // b + R would overflow.
  CHECK_THAT(o.Validate().message(), Catch::Contains("rival_radius_frames"));
  o = {};
  o.gate_band_frames = int64_t{1} << 62;
  CHECK_FALSE(o.Validate().ok());
  // A sample built in memory is checked like one read from a file, before any index into it.
  std::mt19937_64 rng(41);
  map::RouteMap m = Map(rng, {100}, 3.0);
  auto v = View(m);
  auto cal = ComputeCalibration(*v, kChannels);
  REQUIRE(cal.ok());
  m.calibration = ToCalibrationData(*cal);
  CHECK(MapView::FromRouteMap(m, {}, "ok").ok());
  for (int defect = 0; defect < 4; ++defect) {
    map::RouteMap bad = m;
    if (defect == 0) bad.calibration.frame[3] = 5000;  // Beyond the map.
    if (defect == 1) bad.calibration.channels[0].best.pop_back();
    if (defect == 2) bad.calibration.channels[0].ratio[7] = std::nanf("");
    if (defect == 3) bad.calibration.exclusion_radius_frames = map::kMaxCalibrationFrames + 1;
    INFO("defect " << defect);
    auto view = MapView::FromRouteMap(bad, {}, "in memory");
    REQUIRE_FALSE(view.ok());
    CHECK_THAT(view.status().message(), Catch::Contains("calibration"));
  }
  // A window longer than any map may store.
  MatcherOptions mo = DescriptorOptions();
  mo.n_q = map::kMaxWindowQueries + 1;
  auto matcher = Matcher::Create(v, mo);
  REQUIRE_FALSE(matcher.ok());
  CHECK_THAT(matcher.status().message(), Catch::Contains("n_q = 1001"));
}

}  // namespace mpr::match
