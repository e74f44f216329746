// End to end: maps trimmed and merged by map_ops.h still match queries correctly through the
// online matcher (matcher.h). The database is a map over the real Nordland GPS track with
// random descriptors; query i is database frame i's descriptors plus noise, with frame i's fix
// moved 30 m (GNSS error), so the right answer for query i is the frame with frame i's id.
#include <algorithm>
#include <cmath>
#include <map>
#include <optional>
#include <random>

#include "common/test_support.h"
#include "map/ops/ops_test_maps.h"
#include "mpr/map/core/geodesy.h"
#include "mpr/map/ops/map_ops.h"
#include "mpr/map/reader/map_reader.h"
#include "mpr/match/matcher/map_view.h"
#include "mpr/match/matcher/matcher.h"

namespace mpr::match {
namespace {

using map::RouteMap;

struct Query {
  std::map<std::string, Descriptor> descriptors;
  map::GnssFix fix;
};

std::vector<Query> MakeQueries(const RouteMap& db, uint32_t seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<float> noise(0.0f, 0.05f);
  std::vector<Query> out;
  for (size_t i = 0; i < db.frames.size(); ++i) {
    Query q;
    for (const map::Channel& c : db.channels) {
      Descriptor d;
      if (c.sparse()) {
        for (int64_t k = c.bow_indptr[i]; k < c.bow_indptr[i + 1]; ++k) {
          d.bow.emplace_back(c.bow_word[k], c.bow_weight[k]);
        }
      } else if (c.element_type == map::ElementType::kFloat32) {
        for (int64_t k = 0; k < c.dimension; ++k)
          d.f32.push_back(c.f32[i * c.dimension + k] + noise(rng));
      } else {
        d.u8.assign(c.u8.begin() + i * c.dimension, c.u8.begin() + (i + 1) * c.dimension);
        for (int flip = 0; flip < 60; ++flip) d.u8[rng() % d.u8.size()] ^= 1u << (rng() % 8);
      }
      q.descriptors[c.name] = std::move(d);
    }
    if (db.frames[i].gnss_valid()) q.fix = map::OffsetByMetres(db.frames[i].fix, 18.0, -24.0);
    out.push_back(std::move(q));
  }
  return out;
}

// The reported frame's id per query ("" = not matched), matching every query in order.
std::vector<std::string> RunQueries(const RouteMap& map, const std::vector<Query>& queries,
                                    const std::vector<std::string>& channels,
                                    std::optional<double> v_min = std::nullopt) {
  auto view = MapView::FromRouteMap(map);
  INFO(view.status().ToString());
  REQUIRE(view.ok());
  MatcherOptions options;
  options.decision = DecisionRule::kPaper;
  options.create_extractors = false;
  options.v_min = v_min;
  auto matcher = Matcher::Create(*view, options);
  INFO(matcher.status().ToString());
  REQUIRE(matcher.ok());
  std::vector<std::string> ids;
  for (const Query& q : queries) {
    std::map<std::string, Descriptor> d;
    for (const std::string& c : channels) d[c] = q.descriptors.at(c);
    MatchResult r = matcher->PushDescriptors(d, q.fix);
    INFO(r.error.ToString());
    REQUIRE(r.status != MatchStatus::kError);
    ids.push_back(r.matched() ? map.frames[r.frame_index].id : "");
  }
  return ids;
}

int64_t IndexOf(const std::string& id) { return std::stoll(id.substr(6)); }  // "frame-000123"

// Original indices of the first frames of `map`'s segments. The cone restarts at a segment
// start (votes never cross segments), so for n_q queries after one the matcher may still
// report the previous segment's last frame: such queries are held to the paper's tolerance
// (5 frames), all others must be exact.
std::vector<int64_t> SegmentStarts(const RouteMap& map) {
  std::vector<int64_t> out;
  for (const map::Segment& s : map.segments) out.push_back(IndexOf(map.frames[s.first_frame].id));
  return out;
}
bool Settled(const std::vector<int64_t>& starts, int64_t i) {
  for (int64_t s : starts) {
    if (i >= s && i < s + 10) return false;
  }
  return true;
}
bool WithinTolerance(const std::string& id, int64_t i) {
  return !id.empty() && std::llabs(IndexOf(id) - i) <= 5;
}

}  // namespace

TEST_CASE("trimmed and merged maps still match queries correctly (matcher end to end)",
          "[map_ops][matcher]") {
  if (!test::HaveDataset("nordland_64x32/gps_summer.csv")) return;
  auto track = test::ReadGpsCsv(test::DatasetPath("nordland_64x32/gps_summer.csv"));
  REQUIRE(track.ok());
  test::TestMapSpec spec;
  spec.frames = 200;
  spec.segment_frames = {90, 110};
  spec.track = *track;
  const RouteMap db = test::MakeTestMap(spec);
  REQUIRE(map::ValidateRouteMap(db).ok());
  const std::vector<std::string> all = {"gist/color", "ldb/color", "bow/color"};
  const std::vector<Query> queries = MakeQueries(db, 5);

  // The untrimmed map: every query finds its own frame.
  const std::vector<std::string> full = RunQueries(db, queries, all);
  const std::vector<int64_t> db_starts = SegmentStarts(db);
  for (size_t i = 0; i < full.size(); ++i) {
    INFO("query " << i << " -> '" << full[i] << "'");
    CHECK(WithinTolerance(full[i], i));
    if (Settled(db_starts, i)) CHECK(full[i] == db.frames[i].id);
  }

  SECTION("frame range: queries in the kept range are matched exactly as on the full map") {
    map::TrimOptions o;
    o.frames = map::FrameRange{60, 150};
    auto t = map::TrimMap(db, o);
    REQUIRE(t.ok());
    const std::vector<std::string> ids = RunQueries(*t, queries, all);
    int matched_outside = 0;
    for (size_t i = 0; i < ids.size(); ++i) {
      INFO("query " << i << " -> '" << ids[i] << "'");
      if (i >= 60 && i < 150) {
        CHECK(WithinTolerance(ids[i], i));
        if (i >= 70) CHECK(ids[i] == full[i]);  // the window no longer holds pre-cut queries
      } else if (!ids[i].empty()) {
        // A query near the cut may see a kept frame within the GNSS gate, but never a far one.
        CHECK(std::llabs(IndexOf(ids[i]) - static_cast<int64_t>(i)) <= 12);
        ++matched_outside;
      }
    }
    CHECK(matched_outside < 30);
  }

  SECTION("geofence: a band across the middle of the route") {
    double lat_lo = db.frames[70].fix.lat_deg, lat_hi = db.frames[130].fix.lat_deg;
    map::TrimOptions o;
    o.bbox = map::GeoBox{std::min(lat_lo, lat_hi), -180, std::max(lat_lo, lat_hi), 180};
    map::TrimSummary s;
    auto t = map::TrimMap(db, o, &s);
    REQUIRE(t.ok());
    CHECK(s.removed_by_filters > 100);
    const std::vector<std::string> ids = RunQueries(*t, queries, all);
    const std::vector<int64_t> starts = SegmentStarts(*t);
    // The route wiggles in and out of the band: pieces shorter than n_q cannot gather a
    // sequence score above the threshold, by design; every run of >= n_q frames must match.
    std::map<std::string, int64_t> piece_length;
    for (const map::Segment& seg : t->segments) {
      for (int64_t k = 0; k < seg.frame_count; ++k) {
        piece_length[t->frames[seg.first_frame + k].id] = seg.frame_count;
      }
    }
    int checked = 0;
    for (size_t i = 0; i < ids.size(); ++i) {
      auto it = piece_length.find(db.frames[i].id);
      if (it == piece_length.end() || it->second < 10) continue;
      INFO("query " << i << " -> '" << ids[i] << "'");
      // Right after the route re-enters the band the window holds queries that had no
      // candidate, so the score may still be below the threshold: no answer, or a near one.
      CHECK((ids[i].empty() || WithinTolerance(ids[i], i)));
      if (Settled(starts, i)) CHECK(ids[i] == db.frames[i].id);
      ++checked;
    }
    CHECK(checked > 40);
  }

  SECTION("spacing: a query stream at the thinned spacing matches every kept place") {
    // Queries at the map's new spacing (the random descriptors of removed places have no
    // similar neighbour, unlike real imagery, so only kept places are queried).
    map::TrimOptions o;
    o.min_spacing_m = 450;  // fixes are about 250 m apart: roughly every second frame
    map::TrimSummary s;
    auto t = map::TrimMap(db, o, &s);
    REQUIRE(t.ok());
    CHECK(s.removed_by_spacing > 60);
    CHECK(s.output_segments == 2);
    std::vector<Query> thinned;
    std::vector<int64_t> original;
    for (const map::MapFrame& f : t->frames) {
      original.push_back(IndexOf(f.id));
      thinned.push_back(queries[original.back()]);
    }
    const std::vector<std::string> ids = RunQueries(*t, thinned, all);
    const std::vector<int64_t> starts = SegmentStarts(*t);
    for (size_t q = 0; q < ids.size(); ++q) {
      INFO("query of frame " << original[q] << " -> '" << ids[q] << "'");
      REQUIRE(!ids[q].empty());
      // Tolerance in frames of the thinned map.
      const int64_t pos = std::find_if(t->frames.begin(), t->frames.end(),
                                       [&](const map::MapFrame& f) { return f.id == ids[q]; }) -
                          t->frames.begin();
      CHECK(std::llabs(pos - static_cast<int64_t>(q)) <= 5);
      // Settled after n_q queries of the thinned stream (about 2 n_q original frames).
      bool settled = true;
      for (int64_t st : starts) {
        const auto first = std::find(original.begin(), original.end(), st) - original.begin();
        if (static_cast<int64_t>(q) >= first && static_cast<int64_t>(q) < first + 10) {
          settled = false;
        }
      }
      if (settled) CHECK(ids[q] == t->frames[q].id);
    }
  }

  SECTION("dropped channel: the remaining channels still find every frame") {
    map::TrimOptions o;
    o.drop_channels = {"bow/color"};
    auto t = map::TrimMap(db, o);
    REQUIRE(t.ok());
    CHECK(RunQueries(*t, queries, {"gist/color", "ldb/color"}) == full);
  }

  SECTION("merge of trims and of shards answers exactly as the original map") {
    auto a = map::TrimMap(db, [] {
      map::TrimOptions o;
      o.frames = map::FrameRange{std::nullopt, 120};
      return o;
    }());
    auto b = map::TrimMap(db, [] {
      map::TrimOptions o;
      o.frames = map::FrameRange{120, std::nullopt};
      return o;
    }());
    REQUIRE(a.ok());
    REQUIRE(b.ok());
    auto merged = map::MergeMaps({&*a, &*b}, {});
    REQUIRE(merged.ok());
    CHECK(RunQueries(*merged, queries, all) == full);
    std::vector<RouteMap> shards;
    for (int k = 0; k < 4; ++k) shards.push_back(test::MakeShard(db, k, 4));
    auto m4 = map::MergeMaps({&shards[0], &shards[1], &shards[2], &shards[3]}, {});
    REQUIRE(m4.ok());
    CHECK(RunQueries(*m4, queries, all) == full);
  }
}

}  // namespace mpr::match
