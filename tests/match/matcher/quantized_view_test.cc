// MapView over quantised (q8 / q4) l2 channels: FindBest and Distances against a scan over the
// decoded rows, Row(), rows kept as codes, the matcher end to end, and on real Gardens Point
// GIST rows the same best frame as the float32 view for nearly every query.
#include "mpr/match/matcher/map_view.h"

#include <algorithm>
#include <cmath>
#include <random>

#include <catch2/catch.hpp>

#include "common/test_support.h"
#include "mpr/map/core/channel_storage.h"
#include "mpr/match/descriptors/preprocess.h"
#include "mpr/match/matcher/matcher.h"
#include "synthetic_map.h"

namespace mpr::match {
namespace {

std::shared_ptr<const MapView> View(map::RouteMap m) {
  auto v = MapView::FromRouteMap(std::move(m), {}, "synthetic");
  INFO(v.status().ToString());
  REQUIRE(v.ok());
  return *v;
}

map::RouteMap Quantized(map::RouteMap m, map::Quantization q) {
  map::StorageSpec spec;
  spec.all = q;
  REQUIRE(map::ApplyStorage(spec, &m).ok());
  return m;
}

}  // namespace

TEST_CASE("quantised view: FindBest and Distances equal a scan over the decoded rows",
          "[matcher][quantized]") {
  for (map::Quantization q : {map::Quantization::kQ8, map::Quantization::kQ4}) {
    INFO(map::QuantizationName(q));
    std::mt19937_64 rng(21);
    testing::SyntheticMapOptions o;
    o.segment_sizes = {80, 45};
    o.l2_dimension = 37;  // Odd: the q4 rows end in a half-used byte.
    const map::RouteMap float_map = testing::SyntheticMap(rng, o);
    auto view = View(Quantized(float_map, q));
    const ChannelView* ch = view->FindChannel("gist/color");
    REQUIRE(ch != nullptr);
    REQUIRE(ch->quantization() == q);
    // The rows stay codes: no float rows in the view.
    REQUIRE(ch->channel().f32.empty());
    REQUIRE(static_cast<int64_t>(ch->channel().u8.size()) ==
            ch->num_rows() * map::CodeBytes(37, q));
    std::normal_distribution<float> noise(0.0f, 0.4f);
    std::uniform_real_distribution<double> u01(0, 1);
    int near_ties = 0;
    for (int trial = 0; trial < 120; ++trial) {
      const int64_t src = static_cast<int64_t>(rng() % float_map.frames.size());
      Descriptor d = testing::DescriptorsOf(float_map, src).at("gist/color");
      for (float& x : d.f32) x += noise(rng);
      std::vector<int64_t> cand;
      for (int64_t j = 0; j < view->num_frames(); ++j) {
        if (trial % 4 == 0 || u01(rng) < 0.3) cand.push_back(j);
      }
      auto got = ch->FindBest(d, &cand);
      REQUIRE(got.ok());
      // Reference: double-precision L2 to the decoded rows, lowest index on ties.
      int64_t want = -1;
      double want_d = 0;
      std::vector<double> ref;
      for (int64_t j : cand) {
        const Descriptor row = ch->Row(j);
        std::vector<float> decoded(37);
        map::DecodeRow(ch->channel(), j, decoded.data());
        REQUIRE(row.f32 == decoded);
        double s = 0;
        for (int e = 0; e < 37; ++e)
          s += (double(d.f32[e]) - decoded[e]) * (double(d.f32[e]) - decoded[e]);
        ref.push_back(std::sqrt(s));
        if (want < 0 || ref.back() < want_d) {
          want = j;
          want_d = ref.back();
        }
      }
      if (cand.empty()) {
        REQUIRE(got->frame == -1);
        continue;
      }
      REQUIRE(got->frame >= 0);
      REQUIRE(got->distance == Approx(want_d).epsilon(1e-5));
      if (got->frame != want) ++near_ties;  // Only a rival within rounding may win instead.
      auto all = ch->Distances(d, cand);
      REQUIRE(all.ok());
      for (size_t i = 0; i < cand.size(); ++i) REQUIRE((*all)[i] == Approx(ref[i]).epsilon(1e-5));
      const auto at = std::find(cand.begin(), cand.end(), got->frame) - cand.begin();
      REQUIRE((*all)[at] == Approx(got->distance).epsilon(1e-6));
    }
    CHECK(near_ties <= 1);
    // Distances refuses rows outside the map, naming the index.
    auto bad = ch->Distances(testing::DescriptorsOf(float_map, 0).at("gist/color"), {0, 999});
    REQUIRE_FALSE(bad.ok());
    CHECK_THAT(bad.status().message(), Catch::Contains("rows[1] = 999"));
  }
}

TEST_CASE("Distances of binary and BoW channels equal FindBest's", "[matcher][quantized]") {
  std::mt19937_64 rng(5);
  testing::SyntheticMapOptions o;
  o.segment_sizes = {60};
  o.min_words = 1;
  const map::RouteMap m = testing::SyntheticMap(rng, o);
  auto view = View(m);
  for (const char* name : {"ldb/color", "bow/color"}) {
    const ChannelView* ch = view->FindChannel(name);
    const Descriptor q = testing::DescriptorsOf(m, 17).at(name);
    std::vector<int64_t> rows(60);
    for (int64_t j = 0; j < 60; ++j) rows[j] = j;
    auto best = ch->FindBest(q, nullptr);
    auto all = ch->Distances(q, rows);
    REQUIRE(best.ok());
    REQUIRE(all.ok());
    REQUIRE((*all)[best->frame] == best->distance);
    REQUIRE(ch->Row(17).u8 == q.u8);
    REQUIRE(ch->Row(17).bow == q.bow);
  }
}

TEST_CASE("a matcher over a q8 map follows a walk like the float32 map", "[matcher][quantized]") {
  std::mt19937_64 rng(3);
  testing::SyntheticMapOptions o;
  o.segment_sizes = {120};
  o.l2_dimension = 64;
  const map::RouteMap float_map = testing::SyntheticMap(rng, o);
  MatcherOptions mo;
  mo.decision = DecisionRule::kPaper;
  mo.create_extractors = false;
  auto fm = Matcher::Create(View(float_map), mo);
  auto qm = Matcher::Create(View(Quantized(float_map, map::Quantization::kQ8)), mo);
  REQUIRE(fm.ok());
  REQUIRE(qm.ok());
  std::normal_distribution<float> noise(0.0f, 0.2f);
  int same = 0, total = 0;
  for (int64_t j = 10; j < 110; ++j) {
    auto d = testing::DescriptorsOf(float_map, j);
    for (float& x : d["gist/color"].f32) x += noise(rng);
    const MatchResult a = fm->PushDescriptors(d);
    const MatchResult b = qm->PushDescriptors(d);
    REQUIRE(a.status != MatchStatus::kError);
    REQUIRE(b.status != MatchStatus::kError);
    same += a.best_frame == b.best_frame;
    ++total;
  }
  CHECK(same >= total - 2);
}

TEST_CASE("real GIST rows: the q8 view picks the float32 view's frame for nearly all queries",
          "[matcher][quantized][real]") {
  if (!mpr::test::HaveDataset("gardens_point/day_left.txt")) return;
  // Gardens Point day_left (database) and day_right (queries), first 60 frames, gist/color at
  // 160x120.
  constexpr int kW = 160, kH = 120, kFrames = 60;
  ExtractorContext ctx;
  ctx.image_width = kW;
  ctx.image_height = kH;
  auto gist = CreateExtractor("gist/color", nlohmann::json::object(), ctx);
  REQUIRE(gist.ok());
  auto rows = [&](const char* side) {
    std::vector<Descriptor> out;
    for (int i = 0; i < kFrames; ++i) {
      char name[64];
      std::snprintf(name, sizeof name, "gardens_point/%s/Image%03d.jpg", side, i);
      auto img = LoadImage(mpr::test::DatasetPath(name), Modality::kColor);
      REQUIRE(img.ok());
      auto pre = Preprocess(*img, Modality::kColor, kW, kH);
      REQUIRE(pre.ok());
      Descriptor d;
      REQUIRE((*gist)->Extract(*pre, &d).ok());
      out.push_back(std::move(d));
    }
    return out;
  };
  const std::vector<Descriptor> db = rows("day_left");
  const std::vector<Descriptor> queries = rows("day_right");
  map::RouteMap rm;
  rm.image_width = kW;
  rm.image_height = kH;
  rm.channels.push_back(MakeChannelHeader(**gist));
  for (int i = 0; i < kFrames; ++i) {
    rm.channels[0].f32.insert(rm.channels[0].f32.end(), db[i].f32.begin(), db[i].f32.end());
    map::MapFrame f;
    f.id = std::to_string(i);
    rm.frames.push_back(f);
  }
  map::Segment seg;
  seg.name = "day_left";
  seg.frame_count = kFrames;
  rm.segments = {seg};
  auto float_view = View(rm);
  for (map::Quantization q : {map::Quantization::kQ8, map::Quantization::kQ4}) {
    auto qview = View(Quantized(rm, q));
    int same = 0;
    for (const Descriptor& d : queries) {
      auto a = float_view->channels()[0].FindBest(d, nullptr);
      auto b = qview->channels()[0].FindBest(d, nullptr);
      REQUIRE(a.ok());
      REQUIRE(b.ok());
      same += a->frame == b->frame;
    }
    WARN(map::QuantizationName(q) << ": " << same << " of " << kFrames
                                  << " queries: the same best frame as float32");
    if (q == map::Quantization::kQ8) {
      CHECK(same >= kFrames - 1);
    } else {
      CHECK(same >= kFrames * 9 / 10);
    }
  }
}

}  // namespace mpr::match
