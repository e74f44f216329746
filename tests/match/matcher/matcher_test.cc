// MapView and Matcher: best-candidate search against a linear scan, GNSS gating, abstention,
// segments, Reset, option validation, errors as values, sharing a view across threads, and an
// end-to-end run with real descriptors of Gardens Point images.
#include "mpr/match/matcher/matcher.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <random>
#include <thread>

#include <catch2/catch.hpp>
#include <opencv2/imgcodecs.hpp>

#include "common/test_support.h"
#include "mpr/map/core/geodesy.h"
#include "mpr/map/reader/map_reader.h"
#include "mpr/map/writer/map_writer.h"
#include "mpr/match/descriptors/preprocess.h"
#include "mpr/match/matcher/map_view.h"
#include "synthetic_map.h"

namespace mpr::match {
namespace {

constexpr int kL2Dim = 24;
constexpr int kWords = 200;

// The shared synthetic map (synthetic_map.h) with frames optionally positioned every
// `spacing_m` metres northwards.
map::RouteMap SyntheticMap(std::mt19937_64& rng, const std::vector<int64_t>& segment_sizes,
                           double spacing_m) {
  testing::SyntheticMapOptions o;
  o.segment_sizes = segment_sizes;
  o.l2_dimension = kL2Dim;
  o.hamming_bytes = 16;
  o.words = kWords;
  if (spacing_m > 0) {
    o.offset_m = [spacing_m](int, int64_t, int64_t j) { return std::pair{0.0, spacing_m * j}; };
  }
  return testing::SyntheticMap(rng, o);
}

// The descriptors of map frame j (optionally with L2 noise), as a query.
std::map<std::string, Descriptor> DescriptorsOf(const map::RouteMap& m, int64_t j,
                                                std::mt19937_64* rng = nullptr,
                                                float noise = 0.0f) {
  std::map<std::string, Descriptor> out = testing::DescriptorsOf(m, j);
  if (rng == nullptr) return out;
  for (const map::Channel& c : m.channels) {
    if (c.metric != "l2") continue;
    std::normal_distribution<float> g(0.0f, noise);
    for (float& x : out[c.name].f32) x += g(*rng);
  }
  return out;
}

std::shared_ptr<const MapView> View(map::RouteMap m, const MapViewOptions& o = {}) {
  auto v = MapView::FromRouteMap(std::move(m), o, "synthetic");
  INFO(v.status().ToString());
  REQUIRE(v.ok());
  return *v;
}

MatcherOptions DescriptorOnly() {
  MatcherOptions o;
  o.decision = DecisionRule::kPaper;
  o.create_extractors = false;
  return o;
}

}  // namespace

TEST_CASE("best-candidate search equals a linear scan", "[matcher][best]") {
  std::mt19937_64 rng(7);
  const map::RouteMap m = SyntheticMap(rng, {90, 70}, 0.0);
  auto view = View(m);
  std::uniform_real_distribution<double> u01(0, 1);
  int compared = 0;
  for (int trial = 0; trial < 300; ++trial) {
    // A random query: a map frame perturbed, or fully random.
    const int64_t src = std::uniform_int_distribution<int64_t>(0, view->num_frames() - 1)(rng);
    auto q = DescriptorsOf(m, src, &rng, trial % 2 ? 0.3f : 3.0f);
    if (trial % 3 == 0) {
      for (uint8_t& b : q["ldb/color"].u8) b ^= static_cast<uint8_t>(rng());
      q["bow/color"].bow = {{static_cast<uint32_t>(rng() % (kWords - 1)), 0.5f},
                            {static_cast<uint32_t>(kWords - 1), 0.5f}};
      std::sort(q["bow/color"].bow.begin(), q["bow/color"].bow.end());
    }
    // Random candidate subset (sometimes empty, sometimes all).
    std::vector<int64_t> cand;
    const double keep = trial % 10 == 0 ? 0.0 : u01(rng);
    for (int64_t j = 0; j < view->num_frames(); ++j) {
      if (u01(rng) < keep) cand.push_back(j);
    }
    for (const std::vector<int64_t>* cp : {static_cast<const std::vector<int64_t>*>(&cand),
                                           static_cast<const std::vector<int64_t>*>(nullptr)}) {
      std::vector<int64_t> all;
      if (!cp) {
        for (int64_t j = 0; j < view->num_frames(); ++j) all.push_back(j);
      }
      const std::vector<int64_t>& scan = cp ? *cp : all;
      for (const ChannelView& ch : view->channels()) {
        const Descriptor& d = q.at(ch.name());
        auto got = ch.FindBest(d, cp);
        REQUIRE(got.ok());
        // Reference: naive double-precision scan, lowest index on ties.
        int64_t want = -1;
        double want_d = 0;
        const map::Channel& c = ch.channel();
        for (int64_t j : scan) {
          double dist = 0;
          if (c.metric == "l2") {
            for (int e = 0; e < c.dimension; ++e) {
              const double diff = d.f32[e] - c.f32[j * c.dimension + e];
              dist += diff * diff;
            }
            dist = std::sqrt(dist);
          } else if (c.metric == "hamming") {
            for (int e = 0; e < c.dimension; ++e) {
              dist += __builtin_popcount(d.u8[e] ^ c.u8[j * c.dimension + e]);
            }
          } else {
            double sim = 0;  // sum of min over shared words
            for (int64_t e = c.bow_indptr[j]; e < c.bow_indptr[j + 1]; ++e) {
              for (const auto& [w, v] : d.bow) {
                if (w == c.bow_word[e]) sim += std::min<double>(v, c.bow_weight[e]);
              }
            }
            dist = -sim;  // Minimise the negated similarity.
          }
          if (want < 0 || dist < want_d) {
            want = j;
            want_d = dist;
          }
        }
        INFO("channel " << ch.name() << " trial " << trial);
        if (c.metric == "bow_l1" && want >= 0 && !(want_d < 0)) want = -1;  // No shared word.
        if (c.metric == "hamming") {
          REQUIRE(got->frame == want);
          if (want >= 0) REQUIRE(got->distance == want_d);
        } else if (want < 0) {
          REQUIRE(got->frame == -1);
        } else {
          REQUIRE(got->frame >= 0);
          // Float kernels: the found frame is optimal up to rounding, and it is the reference's
          // frame unless a rival is within rounding distance.
          const double got_d = c.metric == "l2" ? got->distance : -got->distance;
          REQUIRE(std::abs(got_d - want_d) <= 1e-5 * (1 + std::abs(want_d)));
          if (got->frame != want) WARN("near tie at trial " << trial);
        }
        if (cp) REQUIRE((got->frame < 0 || std::binary_search(cp->begin(), cp->end(), got->frame)));
        ++compared;
      }
    }
  }
  CHECK(compared == 300 * 2 * 3);
}

TEST_CASE("matcher follows a walk and reports per-channel best matches", "[matcher]") {
  std::mt19937_64 rng(11);
  const map::RouteMap m = SyntheticMap(rng, {120}, 0.0);
  auto view = View(m);
  auto matcher = Matcher::Create(view, DescriptorOnly());
  REQUIRE(matcher.ok());
  // Stored params: paper defaults, the map's weights.
  CHECK(*matcher->options().n_q == 10);
  CHECK(*matcher->options().threshold == Approx(0.16));
  CHECK(matcher->options().weights.at("bow/color") == 1.0);
  int correct = 0;
  for (int64_t q = 0; q < 40; ++q) {
    const int64_t truth = 20 + q;
    auto d = DescriptorsOf(m, truth, &rng, 0.2f);
    MatchResult r = matcher->PushDescriptors(d);
    REQUIRE(r.status != MatchStatus::kError);
    CHECK(r.query_index == q);
    CHECK_FALSE(r.gated);
    CHECK(r.num_candidates == 120);
    REQUIRE(r.channels.size() == 3);
    for (const ChannelMatch& c : r.channels) {
      auto best = view->FindChannel(c.channel)->FindBest(d.at(c.channel), nullptr);
      REQUIRE(best.ok());
      CHECK(c.frame == best->frame);
    }
    if (r.matched() && r.frame_index == truth) ++correct;
    CHECK(r.margin == Approx(r.score - r.runner_up_score));
    CHECK(r.top.size() <= 5);
    if (!r.top.empty()) CHECK(r.top[0].frame == r.window_winner);
    CHECK((r.best_frame == r.window_winner || r.best_frame == r.window_winner - 1));
  }
  CHECK(correct >= 38);
  matcher->Reset();
  CHECK(matcher->queries_since_reset() == 0);
  MatchResult r = matcher->PushDescriptors(DescriptorsOf(m, 5));
  CHECK(r.query_index == 0);
  CHECK(r.frame_index == 5);
  CHECK(r.score == Approx(1.0));  // w = 1 after Reset: all three channels agree on 5.
}

TEST_CASE("GNSS gating removes a far-away false match, and no fix is matched ungated",
          "[matcher]") {
  std::mt19937_64 rng(3);
  // 200 frames, 5 m apart along a 1 km line.
  map::RouteMap m = SyntheticMap(rng, {200}, 5.0);
  const map::RouteMap copy = m;
  auto view = View(std::move(m));
  REQUIRE(view->num_positioned_frames() == 200);
  MatcherOptions o = DescriptorOnly();
  o.n_q = 1;
  o.threshold = 0.0;
  auto matcher = Matcher::Create(view, o);
  REQUIRE(matcher.ok());
  // The query looks exactly like frame 150 (750 m away) but its fix is at frame 20.
  const auto d = DescriptorsOf(copy, 150);
  map::GnssFix fix = copy.frames[20].fix;
  fix = map::OffsetByMetres(fix, 3.0, 0.0);
  MatchResult gated = matcher->PushDescriptors(d, fix);
  REQUIRE(gated.status == MatchStatus::kMatched);
  CHECK(gated.gated);
  // 15 m gate around frame 20 (3 m east): frames 18..22 lie within sqrt(3^2 + 10^2) < 15.
  CHECK(gated.num_candidates == 5);
  CHECK(gated.frame_index >= 18);
  CHECK(gated.frame_index <= 22);
  for (const ChannelMatch& c : gated.channels) {
    if (c.frame >= 0) CHECK(std::abs(c.frame - 20) <= 2);
  }
  CHECK(gated.utm_zone == view->utm_zone());
  CHECK(gated.lat_deg == copy.frames[gated.frame_index].fix.lat_deg);
  // Same query without a fix: ungated, it finds frame 150.
  MatchResult ungated = matcher->PushDescriptors(d);
  CHECK_FALSE(ungated.has_fix);
  CHECK_FALSE(ungated.gated);
  CHECK(ungated.num_candidates == 200);
  CHECK(ungated.frame_index == 150);
  CHECK(ungated.frame_id == "f150");
  // Gating switched off: the fix is ignored.
  MatcherOptions off = o;
  off.gnss_gating = false;
  auto m2 = Matcher::Create(view, off);
  REQUIRE(m2.ok());
  MatchResult r2 = m2->PushDescriptors(d, fix);
  CHECK(r2.has_fix);
  CHECK_FALSE(r2.gated);
  CHECK(r2.frame_index == 150);
  // A poor fix widens its own gate when asked to.
  MatcherOptions wide = o;
  wide.gnss_accuracy_sigma = 2.0;
  auto m3 = Matcher::Create(view, wide);
  REQUIRE(m3.ok());
  map::GnssFix poor = fix;
  poor.accuracy_m = 500.0;  // 1000 m gate reaches frame 150.
  CHECK(m3->PushDescriptors(d, poor).frame_index == 150);
}

TEST_CASE("a gated query's answer lies in its gate, whatever earlier votes say", "[matcher]") {
  std::mt19937_64 rng(5);
  map::RouteMap m = SyntheticMap(rng, {200}, 5.0);  // 5 m apart along a line.
  const map::RouteMap copy = m;
  auto view = View(std::move(m));
  MatcherOptions o = DescriptorOnly();
  o.threshold = 0.0;
  auto matcher = Matcher::Create(view, o);
  REQUIRE(matcher.ok());
  // Eight ungated queries that look like frames 120..127 fill the window with votes there; the
  // ninth has a fix at frame 20 and looks like frame 20: the window's strongest cone still
  // points near 128, but the fix rules it out.
  for (int64_t k = 0; k < 8; ++k) {
    const MatchResult r = matcher->PushDescriptors(DescriptorsOf(copy, 120 + k));
    REQUIRE(r.status == MatchStatus::kMatched);
    CHECK(r.gate_frames.empty());
  }
  const map::GnssFix fix = copy.frames[20].fix;
  const MatchResult r = matcher->PushDescriptors(DescriptorsOf(copy, 20), fix);
  REQUIRE(r.gated);
  REQUIRE(r.gate_frames.size() == static_cast<size_t>(r.num_candidates));
  REQUIRE(std::is_sorted(r.gate_frames.begin(), r.gate_frames.end()));
  REQUIRE(r.status == MatchStatus::kMatched);
  CHECK(r.frame_index == 20);
  CHECK(std::binary_search(r.gate_frames.begin(), r.gate_frames.end(), r.best_frame));
  for (const ScoredFrame& f : r.top) {
    CHECK(std::binary_search(r.gate_frames.begin(), r.gate_frames.end(), f.frame));
  }
  // Without the fix the same window answers near 128.
  auto ungated = Matcher::Create(view, o);
  REQUIRE(ungated.ok());
  for (int64_t k = 0; k < 8; ++k) ungated->PushDescriptors(DescriptorsOf(copy, 120 + k));
  CHECK(ungated->PushDescriptors(DescriptorsOf(copy, 20)).best_frame > 100);
}

TEST_CASE("a fix the map's zone cannot hold, or an absurd accuracy, is a gate, not an error",
          "[matcher]") {
  std::mt19937_64 rng(6);
  const map::RouteMap m = SyntheticMap(rng, {60}, 5.0);
  auto view = View(m);
  MatcherOptions o = DescriptorOnly();
  auto matcher = Matcher::Create(view, o);
  REQUIRE(matcher.ok());
  // A receiver glitch at 0, 0 and a fix on the far side of the Earth: no frame near them.
  for (const auto& [lat, lon] :
       {std::pair{0.0, 0.0}, std::pair{-m.frames[0].fix.lat_deg, m.frames[0].fix.lon_deg + 180}}) {
    map::GnssFix far;
    far.lat_deg = lat;
    far.lon_deg = lon > 180 ? lon - 360 : lon;
    REQUIRE(far.valid());
    const MatchResult r = matcher->PushDescriptors(DescriptorsOf(m, 5), far);
    INFO(r.error.ToString());
    CHECK(r.status == MatchStatus::kNoCandidates);
    CHECK(r.num_candidates == 0);
  }
  // An accuracy so large that sigma x accuracy overflows: the whole map is the gate.
  o.gnss_accuracy_sigma = 2.0;
  auto widening = Matcher::Create(view, o);
  REQUIRE(widening.ok());
  map::GnssFix huge = m.frames[5].fix;
  huge.accuracy_m = 1e308;
  const MatchResult r = widening->PushDescriptors(DescriptorsOf(m, 5), huge);
  INFO(r.error.ToString());
  CHECK(r.status != MatchStatus::kError);
  CHECK(r.num_candidates == 60);
}

TEST_CASE("an empty gate abstains, is recorded in the window, never votes for frame 0",
          "[matcher]") {
  std::mt19937_64 rng(5);
  const map::RouteMap m = SyntheticMap(rng, {100}, 5.0);
  auto view = View(m);
  MatcherOptions o = DescriptorOnly();
  o.n_q = 2;
  o.v_min = 1.0;
  o.v_max = 1.0;
  o.threshold = 0.0;
  auto matcher = Matcher::Create(view, o);
  REQUIRE(matcher.ok());
  const map::GnssFix far = map::OffsetByMetres(m.frames[0].fix, 10000.0, 0.0);  // 10 km east.
  MatchResult r = matcher->PushDescriptors(DescriptorsOf(m, 0), far);
  CHECK(r.status == MatchStatus::kNoCandidates);
  CHECK(r.gated);
  CHECK(r.num_candidates == 0);
  CHECK(r.frame_index == -1);
  CHECK(r.best_frame == -1);
  CHECK(r.top.empty());
  for (const ChannelMatch& c : r.channels) CHECK(c.frame == -1);
  // Next query matches frame 40 exactly in all channels; the abstention still fills the window:
  // w = 2, so S(40) = 1/2 rather than 1.
  MatchResult next = matcher->PushDescriptors(DescriptorsOf(m, 40), m.frames[40].fix);
  CHECK(next.query_index == 1);
  CHECK(next.frame_index == 40);
  CHECK(next.score == Approx(0.5));
  // And frame 0 never received a vote.
  for (const ScoredFrame& f : next.top) CHECK(f.frame != 0);
}

TEST_CASE("matcher votes stay inside the voting frame's segment", "[matcher]") {
  std::mt19937_64 rng(9);
  const map::RouteMap m = SyntheticMap(rng, {30, 30}, 0.0);
  auto view = View(m);
  REQUIRE(view->segment_starts() == std::vector<int64_t>{0, 30});
  MatcherOptions o = DescriptorOnly();
  o.n_q = 3;
  o.v_min = 1.0;
  o.v_max = 1.0;
  auto matcher = Matcher::Create(view, o);
  REQUIRE(matcher.ok());
  matcher->PushDescriptors(DescriptorsOf(m, 28));
  matcher->PushDescriptors(DescriptorsOf(m, 29));
  // Query 2 looks exactly like frame 5. Without the segment rule, the votes of 28 (d = 2) and
  // 29 (d = 1) would give frame 30 (the first frame of segment 1) a score of 2/3.
  MatchResult r = matcher->PushDescriptors(DescriptorsOf(m, 5));
  REQUIRE(r.top.size() == 1);
  CHECK(r.top[0].frame == 5);
  CHECK(r.score == Approx(1.0 / 3.0));
  CHECK(r.best_frame == 5);
  CHECK(r.segment_name == "seg0");
  // An empty BoW vector shares no word with any frame: that channel abstains.
  auto d = DescriptorsOf(m, 6);
  d["bow/color"].bow.clear();
  r = matcher->PushDescriptors(d);
  CHECK(r.channels[2].channel == "bow/color");
  CHECK(r.channels[2].frame == -1);
  CHECK(r.channels[0].frame == 6);
}

TEST_CASE("matcher options are validated, naming the field", "[matcher][options]") {
  std::mt19937_64 rng(1);
  auto view = View(SyntheticMap(rng, {20}, 0.0));
  auto msg = [&](MatcherOptions o) {
    o.create_extractors = false;
    auto m = Matcher::Create(view, o);
    REQUIRE_FALSE(m.ok());
    CHECK(o.Validate(*view).message() == m.status().message());
    return m.status().message();
  };
  MatcherOptions o;
  o.decision = DecisionRule::kPaper;
  o.channels = {"gist/depth"};
  CHECK_THAT(msg(o), Catch::Contains("channels: unknown channel 'gist/depth'") &&
                         Catch::Contains("gist/color"));
  o = {};
  o.channels = {"gist/sonar"};
  CHECK_THAT(msg(o), Catch::Contains("channels[0]"));
  o = {};
  o.weights = {{"ldb/color", -1.0}};
  CHECK_THAT(msg(o), Catch::Contains("weights['ldb/color'] = -1"));
  o = {};
  o.channels = {"gist/color"};
  o.weights = {{"ldb/color", 1.0}};
  CHECK_THAT(msg(o), Catch::Contains("weights['ldb/color']") && Catch::Contains("not enabled"));
  o = {};
  o.weights = {{"gist/color", 0.0}, {"ldb/color", 0.0}, {"bow/color", 0.0}};
  CHECK_THAT(msg(o), Catch::Contains("sum to 0"));
  o = {};
  o.v_min = 0.5;
  o.v_max = 0.3;
  CHECK_THAT(msg(o), Catch::Contains("v_max = 0.3") && Catch::Contains("v_min = 0.5"));
  o = {};
  o.n_q = 0;
  CHECK_THAT(msg(o), Catch::Contains("n_q = 0"));
  o = {};
  o.threshold = 1.0;
  CHECK_THAT(msg(o), Catch::Contains("threshold = 1"));
  o = {};
  o.gnss_radius_m = 0.0;
  CHECK_THAT(msg(o), Catch::Contains("gnss_radius_m"));
  o = {};
  o.v_min = -1;
  CHECK_THAT(msg(o), Catch::Contains("v_min = -1"));
  o = {};
  o.top_k = -1;
  CHECK_THAT(msg(o), Catch::Contains("top_k"));
  // Bad stored parameters are named as such.
  map::RouteMap bad = SyntheticMap(rng, {20}, 0.0);
  bad.matcher.n_q = 0;
  auto bad_view = View(std::move(bad));
  auto m = Matcher::Create(bad_view, DescriptorOnly());
  REQUIRE_FALSE(m.ok());
  CHECK_THAT(m.status().message(), Catch::Contains("n_q = 0 (stored in the map)"));
  // Aliases and channel subsets resolve.
  o = DescriptorOnly();
  o.channels = {"ldb/color", "gist/color"};
  o.weights = {{"ldb/color", 0.5}};
  auto ok = o.Resolve(*view);
  REQUIRE(ok.ok());
  CHECK(ok->channels == std::vector<std::string>{"gist/color", "ldb/color"});  // Map order.
  CHECK(ok->weights.at("ldb/color") == 0.5);
  CHECK(ok->weights.at("gist/color") == 1.0);  // Stored weight.
  CHECK(ok->weights.size() == 2);
}

TEST_CASE("a descriptor of the wrong kind for a BoW channel is an error, not an abstention",
          "[matcher]") {
  std::mt19937_64 rng(3);
  const map::RouteMap m = SyntheticMap(rng, {30}, 5.0);
  auto view = View(m);
  auto matcher = Matcher::Create(view, DescriptorOnly());
  REQUIRE(matcher.ok());
  auto d = DescriptorsOf(m, 3);
  d["bow/color"].f32 = {0.1f, 0.2f};  // Floats beside (or instead of) the words.
  MatchResult r = matcher->PushDescriptors(d);
  CHECK(r.status == MatchStatus::kError);
  CHECK_THAT(r.error.message(), Catch::Contains("a bag of words is expected, got floats"));
  d = DescriptorsOf(m, 3);
  d["bow/color"].bow = {{static_cast<uint32_t>(kWords + 3), 1.0f}};  // Another vocabulary's.
  r = matcher->PushDescriptors(d);
  CHECK(r.status == MatchStatus::kError);
  CHECK_THAT(r.error.message(), Catch::Contains("is not a word of the map's vocabulary"));
  CHECK(matcher->queries_since_reset() == 0);
}

TEST_CASE("bad inputs are error results and leave the walk unchanged", "[matcher]") {
  std::mt19937_64 rng(2);
  const map::RouteMap m = SyntheticMap(rng, {20}, 5.0);
  auto view = View(m);
  auto matcher = Matcher::Create(view, DescriptorOnly());
  REQUIRE(matcher.ok());
  auto d = DescriptorsOf(m, 3);
  d.erase("ldb/color");
  MatchResult r = matcher->PushDescriptors(d);
  CHECK(r.status == MatchStatus::kError);
  CHECK_THAT(r.error.message(), Catch::Contains("ldb/color"));
  d = DescriptorsOf(m, 3);
  d["gist/color"].f32.pop_back();
  r = matcher->PushDescriptors(d);
  CHECK(r.status == MatchStatus::kError);
  CHECK_THAT(r.error.message(), Catch::Contains("expected 24 floats, got 23"));
  map::GnssFix crazy;
  crazy.lat_deg = 123.0;
  crazy.lon_deg = 10.0;
  r = matcher->PushDescriptors(DescriptorsOf(m, 3), crazy);
  CHECK(r.status == MatchStatus::kError);
  QueryFrame frame;
  frame.id = "q0";
  r = matcher->Push(frame);
  CHECK(r.status == MatchStatus::kError);
  CHECK(r.query_id == "q0");
  CHECK_THAT(r.error.message(), Catch::Contains("create_extractors"));
  CHECK(matcher->queries_since_reset() == 0);
  // Aliased keys are accepted.
  auto alias = DescriptorsOf(m, 3);
  CHECK(matcher->PushDescriptors(alias).status == MatchStatus::kMatched);
  CHECK(matcher->queries_since_reset() == 1);
  // JSON of an error and of a match.
  CHECK(MatchResultToJson(r)["status"] == "error");
  const auto j = MatchResultToJson(matcher->PushDescriptors(alias));
  CHECK(j["status"] == "matched");
  CHECK(j["frame_index"] == 3);
  CHECK(j["lat_deg"] == m.frames[3].fix.lat_deg);  // Ungated, but frame 3 has a position.
  CHECK(j["channels"].size() == 3);
}

TEST_CASE("map view: channel selection, consistency checks, sharing across threads",
          "[matcher][view]") {
  std::mt19937_64 rng(4);
  const map::RouteMap m = SyntheticMap(rng, {50, 50}, 5.0);
  MapViewOptions sel;
  sel.channels = {"ldb/color"};
  auto only_ldb = View(m, sel);
  CHECK(only_ldb->ChannelNames() == std::vector<std::string>{"ldb/color"});
  CHECK(only_ldb->route_map().channels.size() == 1);
  sel.channels = {"gist/ir"};
  auto missing = MapView::FromRouteMap(m, sel, "x.h5");
  REQUIRE_FALSE(missing.ok());
  CHECK_THAT(missing.status().message(),
             Catch::Contains("x.h5") && Catch::Contains("gist/infrared"));
  map::RouteMap broken = m;
  broken.channels[0].f32.resize(broken.channels[0].f32.size() - kL2Dim);
  auto b = MapView::FromRouteMap(std::move(broken), {}, "broken.h5");
  REQUIRE_FALSE(b.ok());
  CHECK_THAT(b.status().message(), Catch::Contains("broken.h5") && Catch::Contains("gist/color"));
  map::RouteMap seg = m;
  seg.frames[60].segment = 0;
  auto s = MapView::FromRouteMap(std::move(seg), {}, "seg.h5");
  REQUIRE_FALSE(s.ok());
  CHECK_THAT(s.status().message(), Catch::Contains("frames[60].segment"));

  // Gate equals a linear scan over the positions.
  auto view = View(m);
  for (int j = 0; j < 100; j += 7) {
    const map::GnssFix fix = map::OffsetByMetres(m.frames[j].fix, 4.0, 1.0);
    auto gate = view->FramesNear(fix, 12.0);
    REQUIRE(gate.ok());
    auto p = map::ToUtm(fix.lat_deg, fix.lon_deg, view->utm_zone(), view->utm_north());
    std::vector<int64_t> want;
    for (int k = 0; k < 100; ++k) {
      if (std::hypot(view->easting_m()[k] - p->easting_m, view->northing_m()[k] - p->northing_m) <=
          12.0) {
        want.push_back(k);
      }
    }
    CHECK(*gate == want);
  }

  // Two matchers on two threads share one view and agree with a single-threaded run.
  std::vector<std::map<std::string, Descriptor>> queries;
  for (int q = 0; q < 60; ++q) queries.push_back(DescriptorsOf(m, (q * 3) % 100, &rng, 0.5f));
  auto run = [&](std::vector<int64_t>* out) {
    auto mt = Matcher::Create(view, DescriptorOnly());
    if (!mt.ok()) return;
    for (const auto& q : queries) out->push_back(mt->PushDescriptors(q).best_frame);
  };
  std::vector<int64_t> a, b2, ref;
  run(&ref);
  std::thread t1(run, &a), t2(run, &b2);
  t1.join();
  t2.join();
  CHECK(a == ref);
  CHECK(b2 == ref);
  CHECK(ref.size() == queries.size());
}

TEST_CASE("map view: the compact frame table holds each frame's id, fix and segment",
          "[matcher][view]") {
  mpr::test::TempDir tmp;
  std::mt19937_64 rng(12);
  // Over one reader block (the view takes a file's frames block by block), two segments.
  for (double spacing : {1.0, 0.0}) {
    INFO("spacing " << spacing);
    const std::vector<int64_t> sizes =
        spacing > 0 ? std::vector<int64_t>{40000, 30000} : std::vector<int64_t>{30, 20};
    map::RouteMap m = SyntheticMap(rng, sizes, spacing);
    // Without the BoW channel: a file needs a vocabulary for it, which the synthetic map lacks.
    m.channels.erase(std::remove_if(m.channels.begin(), m.channels.end(),
                                    [](const map::Channel& c) { return c.sparse(); }),
                     m.channels.end());
    m.matcher.weights.erase("bow/color");
    if (spacing > 0) {  // a file carries its grid index
      std::vector<double> e, no;
      for (const map::MapFrame& f : m.frames) {
        e.push_back(f.easting_m);
        no.push_back(f.northing_m);
      }
      auto grid = map::GridIndex::Build(e, no, 15.0);
      REQUIRE(grid.ok());
      m.grid = std::move(grid).value();
    }
    const std::string path = tmp.File("frames.h5");
    const Status written = map::WriteRouteMap(m, path);
    INFO(written.ToString());
    REQUIRE(written.ok());
    auto opened = MapView::Open(path);
    INFO(opened.status().ToString());
    REQUIRE(opened.ok());
    for (const std::shared_ptr<const MapView>& v : {*opened, View(m)}) {
      const int64_t n = static_cast<int64_t>(m.frames.size());
      REQUIRE(v->num_frames() == n);
      CHECK(v->route_map().frames.empty());
      int64_t positioned = 0, id_bytes = 0;
      for (int64_t j = 0; j < n; ++j) {
        const map::MapFrame& want = m.frames[static_cast<size_t>(j)];
        const ViewFrame got = v->frame(j);
        REQUIRE(got.id == want.id);
        REQUIRE(got.segment == want.segment);
        REQUIRE(v->SegmentOf(j) == want.segment);
        REQUIRE(got.gnss_valid() == want.gnss_valid());
        if (want.gnss_valid()) {
          REQUIRE(got.lat_deg == want.fix.lat_deg);
          REQUIRE(got.lon_deg == want.fix.lon_deg);
          REQUIRE(v->easting_m()[static_cast<size_t>(j)] == want.easting_m);
          REQUIRE(v->northing_m()[static_cast<size_t>(j)] == want.northing_m);
          ++positioned;
        } else {
          REQUIRE(std::isnan(v->easting_m()[static_cast<size_t>(j)]));
        }
        id_bytes += static_cast<int64_t>(want.id.size());
      }
      CHECK(v->num_positioned_frames() == positioned);
      // Ids + 8 bytes of id offset, 2 x 8 of lat/lon, 4 of segment, 2 x 8 of UTM per frame.
      CHECK(v->frame_table_bytes() == id_bytes + n * (8 + 16 + 4 + 16));
      // A match reports its frame from the table.
      auto mt = Matcher::Create(v, DescriptorOnly());
      REQUIRE(mt.ok());
      MatchResult r;
      for (int64_t j = 11; j < 22; ++j) r = mt->PushDescriptors(DescriptorsOf(m, j));
      REQUIRE(r.best_frame == 21);
      CHECK(r.frame_id == m.frames[21].id);
      CHECK(r.segment == m.frames[21].segment);
      if (spacing > 0) {
        CHECK(r.lat_deg == m.frames[21].fix.lat_deg);
        CHECK(r.lon_deg == m.frames[21].fix.lon_deg);
      }
    }
  }
}

TEST_CASE("real descriptors: Push(images) equals PushDescriptors of the map's own rows",
          "[matcher][real]") {
  if (!mpr::test::HaveDataset("gardens_point/day_left.txt")) return;
  mpr::test::TempDir tmp;
  // A map of the first 14 frames of day_left with real GIST and LDB rows, written by the map
  // writer (the extractors and preprocessing the matcher will rebuild from the stored params).
  constexpr int kW = 160, kH = 120, kFrames = 14;
  map::RouteMap rm;
  rm.image_width = kW;
  rm.image_height = kH;
  ExtractorContext ctx;
  ctx.image_width = kW;
  ctx.image_height = kH;
  std::vector<std::unique_ptr<Extractor>> extractors;
  for (const char* name : {"gist/color", "ldb/color"}) {
    auto e = CreateExtractor(name, nlohmann::json::object(), ctx);
    INFO(e.status().ToString());
    REQUIRE(e.ok());
    rm.channels.push_back(MakeChannelHeader(**e));
    extractors.push_back(std::move(e).value());
  }
  map::Segment seg;
  seg.name = "day_left";
  seg.frame_count = kFrames;
  rm.segments = {seg};
  for (int i = 0; i < kFrames; ++i) {
    char name[64];
    std::snprintf(name, sizeof name, "gardens_point/day_left/Image%03d.jpg", i);
    auto img = LoadImage(mpr::test::DatasetPath(name), Modality::kColor);
    REQUIRE(img.ok());
    auto pre = Preprocess(*img, Modality::kColor, kW, kH);
    REQUIRE(pre.ok());
    for (size_t c = 0; c < extractors.size(); ++c) {
      Descriptor d;
      REQUIRE(extractors[c]->Extract(*pre, &d).ok());
      rm.channels[c].f32.insert(rm.channels[c].f32.end(), d.f32.begin(), d.f32.end());
      rm.channels[c].u8.insert(rm.channels[c].u8.end(), d.u8.begin(), d.u8.end());
    }
    map::MapFrame f;
    f.id = name;
    f.color_source = name;
    rm.frames.push_back(f);
  }
  rm.matcher.weights = {{"gist/color", 1.579}, {"ldb/color", 0.526}};
  const std::string path = tmp.File("route.h5");
  Status written = map::WriteRouteMap(rm, path);
  INFO(written.ToString());
  REQUIRE(written.ok());
  MapViewOptions vo;
  vo.channels = {"ldb/color"};  // Load one of the two channels.
  auto only = MapView::Open(path, vo);
  INFO(only.status().ToString());
  REQUIRE(only.ok());
  CHECK((*only)->ChannelNames() == std::vector<std::string>{"ldb/color"});
  CHECK((*only)->route_map().channels.size() == 1);
  auto view = MapView::Open(path);
  REQUIRE(view.ok());
  CHECK((*view)->ChannelNames() == std::vector<std::string>{"gist/color", "ldb/color"});
  auto nope = MapView::Open(tmp.File("missing.h5"));
  REQUIRE_FALSE(nope.ok());
  CHECK_THAT(nope.status().message(), Catch::Contains("missing.h5"));
  // The paper's decision: 14 frames are too few for a null sample (every frame lies within
  // the exclusion of every other), so the calibrated decision would certify nothing here.
  MatcherOptions paper;
  paper.decision = DecisionRule::kPaper;
  auto matcher = Matcher::Create(*view, paper);
  INFO(matcher.status().ToString());
  REQUIRE(matcher.ok());
  for (int i = 0; i < 14; ++i) {
    QueryFrame f;
    f.id = "Image" + std::to_string(i);
    char name[64];
    std::snprintf(name, sizeof name, "gardens_point/day_left/Image%03d.jpg", i);
    auto img = LoadImage(mpr::test::DatasetPath(name), Modality::kColor);
    REQUIRE(img.ok());
    f.color = *img;  // Raw 960x540: the matcher preprocesses.
    std::map<std::string, Descriptor> d;
    REQUIRE(matcher->ComputeDescriptors(f, &d).ok());
    CHECK(d.size() == 2);
    // Identical to the stored rows: same extractor, same preprocessing.
    const ChannelView* g = (*view)->FindChannel("gist/color");
    const std::vector<float> row(g->channel().f32.begin() + i * g->dimension(),
                                 g->channel().f32.begin() + (i + 1) * g->dimension());
    CHECK(d.at("gist/color").f32 == row);
    MatchResult r = matcher->Push(f);
    INFO(r.error.message());
    REQUIRE(r.status == MatchStatus::kMatched);
    CHECK(r.frame_index == i);
    CHECK(r.channels[0].distance == Approx(0.0).margin(1e-6));
    CHECK(r.channels[1].distance == 0.0);
    CHECK(r.extraction_us > 0);
    CHECK(r.query_id == f.id);
  }
}

}  // namespace mpr::match
