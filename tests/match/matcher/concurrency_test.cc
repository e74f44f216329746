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
#include "synthetic_map.h"

namespace mpr::match {
namespace {

constexpr int kBytes = 32;

// Three segments of `frames_per_segment` frames side by side, 3 m apart, frames 5 m apart
// northwards.
map::RouteMap RandomMap(uint64_t seed, int64_t frames_per_segment, int segments) {
  std::mt19937_64 rng(seed);
  testing::SyntheticMapOptions o;
  o.segment_sizes.assign(static_cast<size_t>(segments), frames_per_segment);
  o.segment_prefix = "walk";
  o.l2_dimension = 32;
  o.hamming_bytes = kBytes;
  o.words = 500;
  o.min_words = 1;
  o.max_words = 20;
  o.offset_m = [](int s, int64_t k, int64_t) { return std::pair{3.0 * s, 5.0 * k}; };
  o.weights = {{"gist/color", 1.0}, {"ldb/color", 0.5}, {"bow/color", 0.8}};
  return testing::SyntheticMap(rng, o);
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
    q.descriptors = testing::DescriptorsOf(m, j);
    for (const map::Channel& c : m.channels) {
      Descriptor& d = q.descriptors[c.name];
      if (c.metric == "l2") {
        for (float& x : d.f32) x += noise(rng);
      } else if (c.metric == "hamming") {
        for (int k = 0; k < 6; ++k) {
          const int b = bit(rng);
          d.u8[b / 8] ^= static_cast<uint8_t>(1u << (b % 8));
        }
      }
    }
    if (i % 3 == 0) q.fix = map::OffsetByMetres(m.frames[j].fix, 2.0, 0.0);
    walk.push_back(q);
  }
  return walk;
}

// The fields of a result that must be identical between runs (timings excluded).
struct Summary {
  MatchStatus status;
  int64_t frame_index, best_frame, window_winner;
  double score, runner_up;
  std::vector<int64_t> channel_frames;
  std::vector<int64_t> top;
  bool gated;
  int64_t candidates;
  bool operator==(const Summary& o) const {
    return status == o.status && frame_index == o.frame_index && best_frame == o.best_frame &&
           window_winner == o.window_winner && score == o.score && runner_up == o.runner_up &&
           channel_frames == o.channel_frames && top == o.top && gated == o.gated &&
           candidates == o.candidates;
  }
};

Summary Summarise(const MatchResult& r) {
  Summary s{r.status, r.frame_index,     r.best_frame, r.window_winner,
            r.score,  r.runner_up_score, {},           {},
            r.gated,  r.num_candidates};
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
