// Several matchers sharing one MapView in parallel threads give exactly the results of serial
// runs (the view is read-only after Open/FromRouteMap; each Matcher owns its walk). Run under
// ThreadSanitizer by .ci/sanitize.sh (results in docs/reliability.md).
//
// The map is synthetic (random float rows for an L2 channel, random bit rows for a Hamming
// channel, random sparse BoW rows; positioned frames every 5 m so the GNSS gate and the grid
// index are exercised); the query walks are map frames with noise, some with fixes.
#include <algorithm>
#include <cmath>
#include <random>
#include <thread>
#include <vector>

#include <catch2/catch.hpp>

#include "mpr/map/core/geodesy.h"
#include "mpr/match/matcher/map_view.h"
#include "mpr/match/matcher/matcher.h"

namespace mpr::match {
namespace {

constexpr int kDim = 32;
constexpr int kBytes = 32;
constexpr int kWords = 500;

map::RouteMap RandomMap(uint64_t seed, int64_t frames_per_segment, int segments) {
  std::mt19937_64 rng(seed);
  map::RouteMap m;
  const map::GnssFix origin{-27.4773, 153.0283, map::kNaN, map::kNaN};
  m.utm_zone = map::UtmZoneFor(origin.lat_deg, origin.lon_deg);
  m.utm_north = false;
  int64_t n = 0;
  for (int s = 0; s < segments; ++s) {
    map::Segment seg;
    seg.name = "walk" + std::to_string(s);
    seg.first_frame = n;
    seg.frame_count = frames_per_segment;
    m.segments.push_back(seg);
    for (int64_t k = 0; k < frames_per_segment; ++k, ++n) {
      map::MapFrame f;
      f.id = "f" + std::to_string(n);
      f.segment = s;
      // Segments run side by side, 3 m apart, northwards.
      f.fix = map::OffsetByMetres(origin, 3.0 * s, 5.0 * k);
      auto p = map::ToUtm(f.fix.lat_deg, f.fix.lon_deg, m.utm_zone, m.utm_north);
      REQUIRE(p.ok());
      f.easting_m = p->easting_m;
      f.northing_m = p->northing_m;
      m.frames.push_back(f);
    }
  }
  std::normal_distribution<float> g(0.0f, 1.0f);
  std::uniform_int_distribution<int> byte(0, 255), word(0, kWords - 1), len(1, 20);
  map::Channel l2;
  l2.name = "gist/color";
  l2.kind = "gist";
  l2.modality = "color";
  l2.metric = "l2";
  l2.element_type = map::ElementType::kFloat32;
  l2.dimension = kDim;
  for (int64_t i = 0; i < n * kDim; ++i) l2.f32.push_back(g(rng));
  map::Channel ham;
  ham.name = "ldb/color";
  ham.kind = "ldb";
  ham.modality = "color";
  ham.metric = "hamming";
  ham.element_type = map::ElementType::kUint8;
  ham.dimension = kBytes;
  for (int64_t i = 0; i < n * kBytes; ++i) ham.u8.push_back(static_cast<uint8_t>(byte(rng)));
  map::Channel bow;
  bow.name = "bow/color";
  bow.kind = "bow";
  bow.modality = "color";
  bow.metric = "bow_l1";
  bow.element_type = map::ElementType::kFloat32;
  bow.dimension = kWords;
  bow.bow_indptr.push_back(0);
  for (int64_t j = 0; j < n; ++j) {
    std::vector<uint32_t> words;
    for (int e = len(rng); e > 0; --e) words.push_back(static_cast<uint32_t>(word(rng)));
    std::sort(words.begin(), words.end());
    words.erase(std::unique(words.begin(), words.end()), words.end());
    std::vector<float> w(words.size());
    float sum = 0;
    for (float& x : w) sum += (x = 0.1f + std::abs(g(rng)));
    for (size_t e = 0; e < words.size(); ++e) {
      bow.bow_word.push_back(words[e]);
      bow.bow_weight.push_back(w[e] / sum);
    }
    bow.bow_indptr.push_back(static_cast<int64_t>(bow.bow_word.size()));
  }
  m.channels = {l2, ham, bow};
  m.matcher.weights = {{"gist/color", 1.0}, {"ldb/color", 0.5}, {"bow/color", 0.8}};
  return m;
}

struct Query {
  std::map<std::string, Descriptor> descriptors;
  map::GnssFix fix;
};

// A walk along the map: frame j(i) = start + round(i * speed), noisy L2 rows, a few flipped
// bits, the BoW row as is; every third query has a fix 2 m off, the rest none.
std::vector<Query> Walk(const map::RouteMap& m, uint64_t seed, int64_t start, double speed,
                        int count) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<float> noise(0.0f, 0.3f);
  std::uniform_int_distribution<int> bit(0, kBytes * 8 - 1);
  std::vector<Query> walk;
  const int64_t n = static_cast<int64_t>(m.frames.size());
  for (int i = 0; i < count; ++i) {
    const int64_t j = std::min<int64_t>(n - 1, start + std::llround(i * speed));
    Query q;
    for (const map::Channel& c : m.channels) {
      Descriptor d;
      if (c.metric == "l2") {
        d.f32.assign(c.f32.begin() + j * c.dimension, c.f32.begin() + (j + 1) * c.dimension);
        for (float& x : d.f32) x += noise(rng);
      } else if (c.metric == "hamming") {
        d.u8.assign(c.u8.begin() + j * c.dimension, c.u8.begin() + (j + 1) * c.dimension);
        for (int k = 0; k < 6; ++k) {
          const int b = bit(rng);
          d.u8[b / 8] ^= static_cast<uint8_t>(1u << (b % 8));
        }
      } else {
        for (int64_t e = c.bow_indptr[j]; e < c.bow_indptr[j + 1]; ++e) {
          d.bow.emplace_back(c.bow_word[e], c.bow_weight[e]);
        }
      }
      q.descriptors[c.name] = d;
    }
    if (i % 3 == 0) q.fix = map::OffsetByMetres(m.frames[j].fix, 2.0, 0.0);
    walk.push_back(q);
  }
  return walk;
}

// The fields of a result that must be identical between runs (timings excluded).
struct Summary {
  MatchStatus status;
  int64_t frame_index, best_frame;
  double score, runner_up;
  std::vector<int64_t> channel_frames;
  std::vector<int64_t> top;
  bool gated;
  int64_t candidates;
  bool operator==(const Summary& o) const {
    return status == o.status && frame_index == o.frame_index && best_frame == o.best_frame &&
           score == o.score && runner_up == o.runner_up && channel_frames == o.channel_frames &&
           top == o.top && gated == o.gated && candidates == o.candidates;
  }
};

Summary Summarise(const MatchResult& r) {
  Summary s{r.status, r.frame_index, r.best_frame,    r.score, r.runner_up_score, {},
            {},       r.gated,       r.num_candidates};
  for (const ChannelMatch& c : r.channels) s.channel_frames.push_back(c.frame);
  for (const ScoredFrame& t : r.top) s.top.push_back(t.frame);
  return s;
}

std::vector<Summary> RunWalk(const std::shared_ptr<const MapView>& view,
                             const MatcherOptions& options, const std::vector<Query>& walk) {
  auto matcher = Matcher::Create(view, options);
  REQUIRE(matcher.ok());
  std::vector<Summary> out;
  for (const Query& q : walk)
    out.push_back(Summarise(matcher->PushDescriptors(q.descriptors, q.fix)));
  return out;
}

}  // namespace

TEST_CASE("matchers on one shared view in parallel threads equal serial runs",
          "[matcher][concurrency]") {
  const map::RouteMap m = RandomMap(11, 400, 3);
  auto view = MapView::FromRouteMap(m, {}, "synthetic-concurrency");
  INFO(view.status().ToString());
  REQUIRE(view.ok());

  // Eight walks with different starts, speeds and options (some ungated, some with other
  // windows or channels), so the threads take different paths through the shared view.
  constexpr int kThreads = 8;
  std::vector<std::vector<Query>> walks;
  std::vector<MatcherOptions> options(kThreads);
  for (int t = 0; t < kThreads; ++t) {
    walks.push_back(Walk(m, 100 + t, (t * 150) % 1100, 0.6 + 0.25 * t, 150));
    options[t].create_extractors = false;
    if (t % 2 == 1) options[t].gnss_gating = false;
    if (t % 4 == 2) options[t].n_q = 5;
    if (t == 3) options[t].channels = {"gist/color", "bow/color"};
    options[t].top_k = 3;
  }

  std::vector<std::vector<Summary>> serial(kThreads);
  for (int t = 0; t < kThreads; ++t) serial[t] = RunWalk(*view, options[t], walks[t]);

  // Sanity: the walks do find their places (so the comparison is not between empty results).
  int64_t matched = 0;
  for (const auto& s : serial) {
    for (const Summary& r : s) matched += r.status == MatchStatus::kMatched;
  }
  CHECK(matched > kThreads * 150 / 2);

  for (int round = 0; round < 3; ++round) {
    std::vector<std::vector<Summary>> parallel(kThreads);
    std::vector<std::thread> threads;
    std::vector<int> failed(kThreads, 0);
    for (int t = 0; t < kThreads; ++t) {
      threads.emplace_back([&, t] {
        auto matcher = Matcher::Create(*view, options[t]);
        if (!matcher.ok()) {
          failed[t] = 1;
          return;
        }
        for (const Query& q : walks[t]) {
          parallel[t].push_back(Summarise(matcher->PushDescriptors(q.descriptors, q.fix)));
        }
      });
    }
    for (std::thread& th : threads) th.join();
    for (int t = 0; t < kThreads; ++t) {
      INFO("round " << round << ", thread " << t);
      REQUIRE(failed[t] == 0);
      REQUIRE(parallel[t].size() == serial[t].size());
      for (size_t i = 0; i < serial[t].size(); ++i) {
        INFO("query " << i);
        CHECK(parallel[t][i] == serial[t][i]);
      }
    }
  }
}

TEST_CASE("views opened in parallel from one in-memory map are identical",
          "[matcher][concurrency]") {
  const map::RouteMap m = RandomMap(5, 200, 2);
  const std::vector<Query> walk = Walk(m, 9, 20, 1.0, 100);
  MatcherOptions o;
  o.decision = DecisionRule::kPaper;
  o.create_extractors = false;
  auto reference = MapView::FromRouteMap(m, {}, "ref");
  REQUIRE(reference.ok());
  const std::vector<Summary> expected = RunWalk(*reference, o, walk);
  std::vector<std::vector<Summary>> got(4);
  std::vector<std::thread> threads;
  for (int t = 0; t < 4; ++t) {
    threads.emplace_back([&, t] {
      auto v = MapView::FromRouteMap(m, {}, "copy");
      if (!v.ok()) return;
      auto matcher = Matcher::Create(*v, o);
      if (!matcher.ok()) return;
      for (const Query& q : walk)
        got[t].push_back(Summarise(matcher->PushDescriptors(q.descriptors, q.fix)));
    });
  }
  for (std::thread& th : threads) th.join();
  for (int t = 0; t < 4; ++t) {
    INFO("thread " << t);
    CHECK(got[t] == expected);
  }
}

}  // namespace mpr::match
