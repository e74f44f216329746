// Tests of map_ops.h: MergeMaps, TrimMap, geofences, the CLI value parsers and the file
// operations. Maps are built in memory (ops_test_maps.h) with random descriptors and the real
// Nordland GPS track.
#include "mpr/map/ops/map_ops.h"

#include <cmath>
#include <filesystem>
#include <random>
#include <set>

#include "common/test_support.h"
#include "map/ops/ops_test_maps.h"
#include "mpr/map/core/channel_storage.h"
#include "mpr/map/core/file_util.h"
#include "mpr/map/core/geodesy.h"
#include "mpr/map/reader/map_reader.h"
#include "mpr/map/writer/map_writer.h"

namespace mpr::map {
namespace {

using test::ContentDifference;
using test::MakeShard;
using test::MakeTestMap;
using test::TestMapSpec;

const char* kGps = "nordland_64x32/gps_summer.csv";

std::vector<GnssFix> NordlandTrack() {
  auto track = test::ReadGpsCsv(test::DatasetPath(kGps));
  REQUIRE(track.ok());
  return *track;
}

TestMapSpec NordlandSpec(int64_t frames) {
  TestMapSpec spec;
  spec.frames = frames;
  spec.track = NordlandTrack();
  return spec;
}

// The map an operation returned, which must have succeeded and be valid.
RouteMap RequireValidMap(Result<RouteMap> r) {
  INFO(r.status().ToString());
  REQUIRE(r.ok());
  Status v = ValidateRouteMap(*r);
  INFO(v.ToString());
  REQUIRE(v.ok());
  return std::move(r).value();
}

RouteMap Trim(const RouteMap& m, const TrimOptions& o, TrimSummary* s = nullptr) {
  return RequireValidMap(TrimMap(m, o, s));
}

RouteMap Merge(const std::vector<const RouteMap*>& in, const MergeOptions& o = {},
               MergeSummary* s = nullptr) {
  return RequireValidMap(MergeMaps(in, o, s));
}

TrimOptions FrameRangeOptions(std::optional<int64_t> a, std::optional<int64_t> b) {
  TrimOptions o;
  o.frames = FrameRange{a, b};
  return o;
}

std::vector<std::string> Ids(const RouteMap& m) {
  std::vector<std::string> ids;
  for (const MapFrame& f : m.frames) ids.push_back(f.id);
  return ids;
}

// --- Reference point-in-polygon: winding number by summing the angles the edges subtend.
// Independent of ray casting; exact away from the boundary.
bool WindingInside(const std::vector<std::pair<double, double>>& ring, double x, double y) {
  double total = 0;
  for (size_t i = 0; i < ring.size(); ++i) {
    const auto& a = ring[i];
    const auto& b = ring[(i + 1) % ring.size()];
    const double ax = a.first - x, ay = a.second - y, bx = b.first - x, by = b.second - y;
    total += std::atan2(ax * by - ay * bx, ax * bx + ay * by);
  }
  return std::abs(total) > M_PI;  // +-2 pi inside, 0 outside
}

bool ReferenceContains(const GeoFence& fence, double lat, double lon) {
  for (const GeoPolygon& p : fence.polygons) {
    if (!WindingInside(p.rings[0], lon, lat)) continue;
    bool hole = false;
    for (size_t h = 1; h < p.rings.size(); ++h) hole = hole || WindingInside(p.rings[h], lon, lat);
    if (!hole) return true;
  }
  return false;
}

// A random star-shaped (hence simple) ring around (cx, cy) with radii in [rmin, rmax].
std::vector<std::pair<double, double>> StarRing(std::mt19937& rng, double cx, double cy,
                                                double rmin, double rmax, int n) {
  std::uniform_real_distribution<double> u(0, 2 * M_PI), r(rmin, rmax);
  std::vector<double> angles(n);
  for (double& a : angles) a = u(rng);
  std::sort(angles.begin(), angles.end());
  std::vector<std::pair<double, double>> ring;
  for (double a : angles) {
    const double rad = r(rng);
    ring.emplace_back(cx + rad * std::cos(a), cy + rad * std::sin(a));
  }
  return ring;
}

nlohmann::json RingJson(const std::vector<std::pair<double, double>>& ring) {
  nlohmann::json a = nlohmann::json::array();
  for (const auto& [lon, lat] : ring) a.push_back({lon, lat});
  a.push_back({ring.front().first, ring.front().second});
  return a;
}

}  // namespace

// ------------------------------------------------------------------------------------------
// Parsers

TEST_CASE("ParseFrameRange accepts A:B, A:, :B, : and refuses the rest", "[map_ops][parse]") {
  auto r = ParseFrameRange("10:20");
  REQUIRE(r.ok());
  CHECK(*r->begin == 10);
  CHECK(*r->end == 20);
  r = ParseFrameRange("5:");
  REQUIRE(r.ok());
  CHECK(*r->begin == 5);
  CHECK(!r->end);
  r = ParseFrameRange(":7");
  REQUIRE(r.ok());
  CHECK(!r->begin);
  CHECK(*r->end == 7);
  r = ParseFrameRange(":");
  REQUIRE(r.ok());
  CHECK(!r->begin);
  CHECK(!r->end);
  for (const char* bad : {"", "10", "1-5", "a:b", "5:3", "-1:4", "1:2:3", "1.5:4", "3: x"}) {
    INFO(bad);
    auto b = ParseFrameRange(bad);
    REQUIRE(!b.ok());
    CHECK(b.status().code() == StatusCode::kInvalidArgument);
    CHECK(b.status().message().find("frame range '" + std::string(bad) + "'") != std::string::npos);
  }
}

TEST_CASE("ParseTimeRange, ParseGeoBox, ParseNameList", "[map_ops][parse]") {
  auto t = ParseTimeRange("1700000000.5:1700000100");
  REQUIRE(t.ok());
  CHECK(*t->begin_s == 1700000000.5);
  CHECK(*t->end_s == 1700000100.0);
  CHECK(!ParseTimeRange("5:1").ok());
  CHECK(!ParseTimeRange("nan:1").ok());
  CHECK(!ParseTimeRange("inf:").ok());
  CHECK(!ParseTimeRange("12").ok());

  auto box = ParseGeoBox("64.5, 13.0, 63.9,11.5");  // corners in any order
  REQUIRE(box.ok());
  CHECK(box->min_lat_deg == 63.9);
  CHECK(box->max_lat_deg == 64.5);
  CHECK(box->min_lon_deg == 11.5);
  CHECK(box->max_lon_deg == 13.0);
  CHECK(box->Contains(64.0, 12.0));
  CHECK(box->Contains(63.9, 11.5));  // inclusive
  CHECK(!box->Contains(64.6, 12.0));
  CHECK(!box->Contains(kNaN, 12.0));
  CHECK(!ParseGeoBox("1,2,3").ok());
  CHECK(!ParseGeoBox("1,2,3,x").ok());
  auto far = ParseGeoBox("95,0,10,10");
  REQUIRE(!far.ok());
  CHECK(far.status().message().find("[-90, 90]") != std::string::npos);

  auto names = ParseNameList("gist/color, ldb/color");
  REQUIRE(names.ok());
  CHECK(*names == std::vector<std::string>{"gist/color", "ldb/color"});
  CHECK(!ParseNameList("").ok());
  CHECK(!ParseNameList("a,,b").ok());
  CHECK(!ParseNameList("a,a").ok());
}

// ------------------------------------------------------------------------------------------
// Geofences

TEST_CASE("GeoFence ray casting equals a winding-number reference on random polygons",
          "[map_ops][geofence]") {
  std::mt19937 rng(12345);
  std::uniform_real_distribution<double> u01(0, 1);
  int inside_count = 0, checked = 0;
  for (int trial = 0; trial < 200; ++trial) {
    GeoFence fence;
    const int polys = 1 + trial % 3;
    for (int p = 0; p < polys; ++p) {
      const double cx = 10 + 2 * u01(rng), cy = 60 + 2 * u01(rng);
      const double rmax = 0.2 + u01(rng);
      GeoPolygon poly;
      poly.rings.push_back(StarRing(rng, cx, cy, 0.5 * rmax, rmax, 3 + trial % 25));
      // Holes: star rings whose farthest point stays within the outer ring's inner radius.
      const int holes = trial % 4;
      for (int h = 0; h < holes; ++h) {
        const double hr = 0.12 * rmax;
        const double a = 2 * M_PI * h / std::max(holes, 1);
        const double hx = cx + 0.3 * rmax * std::cos(a), hy = cy + 0.3 * rmax * std::sin(a);
        poly.rings.push_back(StarRing(rng, hx, hy, 0.3 * hr, hr, 3 + (trial + h) % 9));
      }
      fence.polygons.push_back(std::move(poly));
    }
    for (int k = 0; k < 300; ++k) {
      const double lon = 9 + 4.5 * u01(rng), lat = 59 + 4.5 * u01(rng);
      const bool expected = ReferenceContains(fence, lat, lon);
      INFO("trial " << trial << " point " << lat << "," << lon);
      REQUIRE(fence.Contains(lat, lon) == expected);
      inside_count += expected;
      ++checked;
    }
  }
  // The test is meaningful only if both outcomes occur often.
  CHECK(inside_count > checked / 20);
  CHECK(inside_count < checked - checked / 20);
}

TEST_CASE("GeoFence handles rays through vertices (lattice polygons)", "[map_ops][geofence]") {
  // Integer vertices; points with integer y make the ray pass through vertices and along
  // horizontal edges. Points on an edge are skipped (either answer is allowed there).
  std::mt19937 rng(7);
  for (int trial = 0; trial < 100; ++trial) {
    std::vector<std::pair<double, double>> ring;
    const int n = 4 + trial % 8;
    std::vector<double> angles;
    for (int i = 0; i < n; ++i) angles.push_back(2 * M_PI * (i + 0.5 * (rng() % 100) / 100.0) / n);
    for (double a : angles) {
      const double r = 3 + rng() % 6;
      ring.emplace_back(std::round(r * std::cos(a)), std::round(r * std::sin(a)));
    }
    ring.erase(std::unique(ring.begin(), ring.end()), ring.end());
    if (ring.size() > 1 && ring.front() == ring.back()) ring.pop_back();
    if (ring.size() < 3) continue;
    // Rounding may make the ring self-touching; the reference is only valid for simple rings,
    // so check simplicity cheaply by requiring strictly increasing polar angle.
    bool simple = true;
    double last = -10;
    for (const auto& [x, y] : ring) {
      double a = std::atan2(y, x);
      if (a < 0) a += 2 * M_PI;
      if (a <= last) simple = false;
      last = a;
    }
    if (!simple) continue;
    GeoFence fence;
    fence.polygons.push_back(GeoPolygon{{ring}});
    for (int yi = -10; yi <= 10; ++yi) {
      for (int xi = -21; xi <= 21; ++xi) {
        const double x = xi / 2.0, y = yi;
        bool on_edge = false;
        for (size_t i = 0; i < ring.size(); ++i) {
          const auto& a = ring[i];
          const auto& b = ring[(i + 1) % ring.size()];
          const double cross =
              (b.first - a.first) * (y - a.second) - (b.second - a.second) * (x - a.first);
          if (cross == 0 && x >= std::min(a.first, b.first) && x <= std::max(a.first, b.first) &&
              y >= std::min(a.second, b.second) && y <= std::max(a.second, b.second)) {
            on_edge = true;
          }
        }
        if (on_edge) continue;
        INFO("trial " << trial << " point (" << x << ", " << y << ")");
        REQUIRE(fence.Contains(y, x) == ReferenceContains(fence, y, x));
      }
    }
  }
}

TEST_CASE("ParseGeoJsonFence reads Polygon, MultiPolygon, Feature, FeatureCollection",
          "[map_ops][geofence]") {
  const std::string square =
      R"({"type":"Polygon","coordinates":[[[10,60],[12,60],[12,62],[10,62],[10,60]],)"
      R"([[10.5,60.5],[11.5,60.5],[11.5,61.5],[10.5,61.5],[10.5,60.5]]]})";
  auto f = ParseGeoJsonFence(square, "sq.geojson");
  REQUIRE(f.ok());
  REQUIRE(f->polygons.size() == 1);
  CHECK(f->polygons[0].rings.size() == 2);
  CHECK(f->polygons[0].rings[0].size() == 4);  // closing vertex dropped
  CHECK(f->Contains(60.2, 10.2));
  CHECK(!f->Contains(61.0, 11.0));  // in the hole
  CHECK(!f->Contains(63.0, 11.0));
  CHECK(!f->Contains(kNaN, kNaN));

  const std::string fc =
      R"({"type":"FeatureCollection","features":[)"
      R"({"type":"Feature","properties":{},"geometry":)" +
      square +
      R"(},)"
      R"({"type":"Feature","properties":null,"geometry":{"type":"MultiPolygon","coordinates":)"
      R"([[[[20,60],[21,60],[21,61],[20,60]]],[[[30,-10],[31,-10],[31,-9],[30,-10]]]]}}]})";
  auto g = ParseGeoJsonFence(fc, "fc.geojson");
  REQUIRE(g.ok());
  CHECK(g->polygons.size() == 3);
  CHECK(g->Contains(60.2, 20.8));
  CHECK(g->Contains(-9.8, 30.8));
  CHECK(g->source == "fc.geojson");

  auto feature = ParseGeoJsonFence(R"({"type":"Feature","geometry":)" + square + "}", "f");
  REQUIRE(feature.ok());
  CHECK(feature->polygons.size() == 1);
}

TEST_CASE("ParseGeoJsonFence errors name the file and the place", "[map_ops][geofence]") {
  auto err = [](const std::string& text) {
    auto r = ParseGeoJsonFence(text, "fence.geojson");
    REQUIRE(!r.ok());
    CHECK(r.status().code() == StatusCode::kParseError);
    CHECK(r.status().message().rfind("fence.geojson", 0) == 0);
    return r.status().message();
  };
  CHECK(err("{not json").find("not valid JSON") != std::string::npos);
  CHECK(err(R"({"type":"Point","coordinates":[1,2]})").find("not a Polygon") != std::string::npos);
  CHECK(err(R"({"type":"Polygon","coordinates":[[[0,0],[1,0],[1,1],[0,1]]]})").find("not closed") !=
        std::string::npos);
  CHECK(err(R"({"type":"Polygon","coordinates":[[[0,0],[1,0],[0,0]]]})").find("at least 4") !=
        std::string::npos);
  CHECK(err(R"({"type":"Polygon","coordinates":[[[0,0],[1,0],[1,95],[0,0]]]})")
            .find("coordinates[0][2]: latitude") != std::string::npos);
  CHECK(err(R"({"type":"FeatureCollection","features":[{"type":"Feature","geometry":)"
            R"({"type":"LineString","coordinates":[[0,0],[1,1]]}}]})")
            .find("features[0].geometry: type 'LineString'") != std::string::npos);
  CHECK(err(R"({"type":"FeatureCollection","features":[]})").find("no Polygon") !=
        std::string::npos);
  // A number beyond double's range is a JSON error, not an escaping exception.
  CHECK(err(R"({"type":"Polygon","coordinates":[[[1e400,0],[1,0],[1,1],[1e400,0]]]})")
            .find("not valid JSON") != std::string::npos);
  // A ring across the antimeridian (179 -> -179) would be a band 358 degrees wide: refused.
  CHECK(err(R"({"type":"Polygon","coordinates":[[[179,0],[-179,0],[-179,1],[179,1],[179,0]]]})")
            .find("coordinates[0][1]: the edge from longitude 179 to -179 spans more than 180") !=
        std::string::npos);
  // Split at the antimeridian it is accepted, and fences both sides.
  auto split = ParseGeoJsonFence(
      R"({"type":"MultiPolygon","coordinates":[[[[179,0],[180,0],[180,1],[179,1],[179,0]]],)"
      R"([[[-180,0],[-179,0],[-179,1],[-180,1],[-180,0]]]]})",
      "split.geojson");
  REQUIRE(split.ok());
  CHECK(split->Contains(0.5, 179.5));
  CHECK(split->Contains(0.5, -179.5));
  CHECK_FALSE(split->Contains(0.5, 0.0));
  // The whole world (edges from -180 to 180 along the poles) is no antimeridian crossing.
  auto world = ParseGeoJsonFence(
      R"({"type":"Polygon","coordinates":[[[-180,-90],[180,-90],[180,90],[-180,90],[-180,-90]]]})",
      "world.geojson");
  REQUIRE(world.ok());
  CHECK(world->Contains(10.0, 20.0));
  auto missing = ReadGeoJsonFenceFile("/nonexistent/fence.geojson");
  REQUIRE(!missing.ok());
  CHECK(missing.status().message().find("/nonexistent/fence.geojson") != std::string::npos);
}

// ------------------------------------------------------------------------------------------
// Merge and trim round trips

TEST_CASE("merge(trim(A, first part), trim(A, rest)) equals A in content", "[map_ops][merge]") {
  if (!test::HaveDataset(kGps)) return;
  TestMapSpec spec = NordlandSpec(150);
  spec.segment_frames = {70, 80};
  spec.channels = {"gist/color", "ldb/color", "bow/color", "gist/depth"};
  const RouteMap a = MakeTestMap(spec);
  REQUIRE(ValidateRouteMap(a).ok());

  for (int64_t cut : {1, 35, 69, 70, 71, 100, 149}) {
    INFO("cut at " << cut);
    TrimSummary s1, s2;
    const RouteMap first = Trim(a, FrameRangeOptions(std::nullopt, cut), &s1);
    const RouteMap second = Trim(a, FrameRangeOptions(cut, std::nullopt), &s2);
    CHECK(s1.output_frames == cut);
    CHECK(s2.output_frames == 150 - cut);
    CHECK(s1.split_segments == 0);
    MergeSummary ms;
    const RouteMap merged = Merge({&first, &second}, {}, &ms);
    CHECK(ContentDifference(merged, a) == "");
    CHECK(ms.joined_segments == (cut == 70 ? 0 : 1));
    CHECK(ms.output_segments == 2);
    // Provenance: A's entry twice (via each half), both trims, then the merge.
    REQUIRE(merged.provenance.size() == 5);
    CHECK(merged.provenance[1].tool == "maptrim");
    CHECK(merged.provenance[4].tool == "mapmerge");
    CHECK(merged.provenance[4].inputs.size() == 2);
  }
  // Three pieces, and then a trim of a merge: origins survive both operations.
  const RouteMap p1 = Trim(a, FrameRangeOptions(0, 40));
  const RouteMap p2 = Trim(a, FrameRangeOptions(40, 90));
  const RouteMap p3 = Trim(a, FrameRangeOptions(90, 150));
  const RouteMap m12 = Merge({&p1, &p2});
  CHECK(ContentDifference(Merge({&m12, &p3}), a) == "");
  const RouteMap t = Trim(m12, FrameRangeOptions(10, 90));
  const RouteMap head = Trim(a, FrameRangeOptions(0, 10));
  CHECK(ContentDifference(Merge({&head, &t, &p3}), a) == "");
}

TEST_CASE("pieces that do not continue each other are not joined", "[map_ops][merge]") {
  if (!test::HaveDataset(kGps)) return;
  const RouteMap a = MakeTestMap(NordlandSpec(100));
  const RouteMap p1 = Trim(a, FrameRangeOptions(0, 30));
  const RouteMap p3 = Trim(a, FrameRangeOptions(60, 100));
  MergeSummary s;
  const RouteMap m = Merge({&p1, &p3}, {}, &s);
  CHECK(s.joined_segments == 0);
  CHECK_FALSE(s.calibration_dropped);
  CHECK(s.ann_dropped.empty());
  // An input's null sample and graphs describe its own frames: dropped, and said.
  RouteMap derived = p3;
  derived.calibration.frame = {0};
  AnnIndexData graph;
  graph.channel = derived.channels[0].name;
  derived.ann.push_back(graph);
  const RouteMap md = Merge({&p1, &derived}, {}, &s);
  CHECK(md.calibration.empty());
  CHECK(md.ann.empty());
  CHECK(s.calibration_dropped);
  CHECK(s.ann_dropped == std::vector<std::string>{derived.channels[0].name});
  REQUIRE(m.segments.size() == 2);
  CHECK(m.segments[1].first_frame == 30);
  // Wrong order: p3 then p1 (60..99 is not continued by 0..29).
  const RouteMap r = Merge({&p3, &p1}, {}, &s);
  CHECK(s.joined_segments == 0);
  CHECK(r.segments.size() == 2);
  // Same frames from two different builds (other traversal list) are not joined either.
  TestMapSpec other = NordlandSpec(100);
  other.source = "/surveys/other.csv";
  other.id_prefix = "other-";
  const RouteMap b = MakeTestMap(other);
  const RouteMap q = Trim(b, FrameRangeOptions(30, 60));
  CHECK(Merge({&p1, &q}, {}, &s).segments.size() == 2);
  CHECK(s.joined_segments == 0);
  // join_shards = false keeps the pieces apart.
  const RouteMap p2 = Trim(a, FrameRangeOptions(30, 60));
  MergeOptions no_join;
  no_join.join_shards = false;
  CHECK(Merge({&p1, &p2}, no_join).segments.size() == 2);
  CHECK(Merge({&p1, &p2}).segments.size() == 1);
}

TEST_CASE("merging the shards of one build (different UTM zones) equals the one build",
          "[map_ops][merge]") {
  if (!test::HaveDataset(kGps)) return;
  // 600 frames over the first 1200 fixes of the track: from Trondheim (zone 32) past 12 E
  // north of 64 N (zone 33). Two traversals, so shards straddle a segment boundary.
  TestMapSpec spec = NordlandSpec(600);
  spec.track_stride = 2;
  spec.segment_frames = {250, 350};
  const RouteMap full = MakeTestMap(spec);
  REQUIRE(ValidateRouteMap(full).ok());
  for (int n : {2, 3, 5}) {
    INFO(n << " shards");
    std::vector<RouteMap> shards;
    std::set<int> zones;
    for (int k = 0; k < n; ++k) {
      shards.push_back(MakeShard(full, k, n));
      REQUIRE(ValidateRouteMap(shards.back()).ok());
      zones.insert(shards.back().utm_zone);
    }
    CHECK(zones.size() == 2);  // the shards really disagree on the zone
    std::vector<const RouteMap*> ptrs;
    for (const RouteMap& s : shards) ptrs.push_back(&s);
    MergeSummary sum;
    const RouteMap merged = Merge(ptrs, {}, &sum);
    CHECK(ContentDifference(merged, full) == "");
    CHECK(sum.reprojected_frames > 0);
    CHECK(sum.utm_zone == full.utm_zone);
    CHECK(sum.output_segments == 2);
  }
}

TEST_CASE("merge keeps every input's segments, re-indexes frames and rebuilds the grid",
          "[map_ops][merge]") {
  if (!test::HaveDataset(kGps)) return;
  TestMapSpec sa = NordlandSpec(80);
  sa.segment_frames = {30, 50};
  TestMapSpec sb = NordlandSpec(60);
  sb.track_offset = 900;  // another stretch of the line, zone 33
  sb.source = "/surveys/north.csv";
  sb.name = "north";
  sb.id_prefix = "north-";
  sb.seed = 99;
  const RouteMap a = MakeTestMap(sa), b = MakeTestMap(sb);
  CHECK(a.utm_zone != b.utm_zone);
  MergeOptions o;
  o.input_names = {"a.h5", "b.h5"};
  o.input_sha256 = {std::string(64, 'a'), std::string(64, 'b')};
  MergeSummary s;
  const RouteMap m = Merge({&a, &b}, o, &s);
  REQUIRE(m.frames.size() == 140);
  REQUIRE(m.segments.size() == 3);
  CHECK(m.segments[2].name == "north");
  CHECK(m.segments[2].first_frame == 80);
  CHECK(m.frames[80].id == "north-000000");
  CHECK(m.frames[80].segment == 2);
  CHECK(s.input_frames == std::vector<int64_t>{80, 60});
  // Rows follow frames.
  const Channel& g = *m.FindChannel("gist/color");
  CHECK(std::equal(g.f32.begin() + 80 * 1152, g.f32.begin() + 81 * 1152,
                   b.FindChannel("gist/color")->f32.begin()));
  const Channel& bow = *m.FindChannel("bow/color");
  const Channel& bow_b = *b.FindChannel("bow/color");
  CHECK(bow.bow_indptr[81] - bow.bow_indptr[80] == bow_b.bow_indptr[1] - bow_b.bow_indptr[0]);
  CHECK(bow.bow_word[bow.bow_indptr[80]] == bow_b.bow_word[0]);
  // Positions in one zone, UTM consistent with lat/lon (ValidateRouteMap checked it), grid
  // index equals a fresh build.
  std::vector<double> e, n;
  for (const MapFrame& f : m.frames) {
    e.push_back(f.easting_m);
    n.push_back(f.northing_m);
  }
  auto grid = GridIndex::Build(e, n, a.grid.cell_size_m);
  REQUIRE(grid.ok());
  CHECK(grid->frame_index == m.grid.frame_index);
  CHECK(grid->cell_x == m.grid.cell_x);
  // Provenance: both inputs' entries, then the merge with paths and hashes.
  REQUIRE(m.provenance.size() == 3);
  const Provenance& p = m.provenance.back();
  CHECK(p.tool == "mapmerge");
  REQUIRE(p.inputs.size() == 2);
  CHECK(p.inputs[1].path == "b.h5");
  CHECK(p.inputs[1].sha256 == std::string(64, 'b'));
  CHECK(p.inputs[0].role == "map");
  CHECK(p.config["segment_origins"].size() == 3);
}

TEST_CASE("merge refuses mismatched channels with an error naming map, channel and field",
          "[map_ops][merge]") {
  if (!test::HaveDataset(kGps)) return;
  TestMapSpec sa = NordlandSpec(40);
  TestMapSpec sb = NordlandSpec(40);
  sb.track_offset = 100;
  sb.id_prefix = "b-";
  const RouteMap a = MakeTestMap(sa);
  MergeOptions o;
  o.input_names = {"/maps/a.h5", "/maps/b.h5"};
  auto expect_mismatch = [&](const RouteMap& b, const std::vector<std::string>& parts) {
    Result<RouteMap> r = MergeMaps({&a, &b}, o);
    REQUIRE(!r.ok());
    CHECK(r.status().code() == StatusCode::kMismatch);
    for (const std::string& p : parts) {
      INFO(r.status().message() << " should contain " << p);
      CHECK(r.status().message().find(p) != std::string::npos);
    }
  };
  {
    TestMapSpec s = sb;
    s.gist_params["scales"] = 4;
    expect_mismatch(MakeTestMap(s), {"/maps/b.h5", "gist/color", "params.scales", "3 vs 4"});
  }
  {
    TestMapSpec s = sb;
    s.vocabulary_seed = 8;
    expect_mismatch(MakeTestMap(s), {"/maps/b.h5", "bow/color", "vocabulary fingerprint"});
  }
  {
    TestMapSpec s = sb;
    s.channels = {"gist/color", "ldb/color"};
    expect_mismatch(MakeTestMap(s), {"/maps/b.h5", "has no channel 'bow/color'"});
  }
  {
    TestMapSpec s = sb;
    s.channels = {"gist/color", "ldb/color", "bow/color", "gist/depth"};
    expect_mismatch(MakeTestMap(s), {"/maps/b.h5", "has channel 'gist/depth'"});
  }
  {
    RouteMap b = MakeTestMap(sb);
    b.FindChannel("ldb/color")->metric = "l2";
    expect_mismatch(b, {"ldb/color", "metric 'hamming' vs 'l2'"});
  }
  {
    RouteMap b = MakeTestMap(sb);
    b.image_width = 640;
    expect_mismatch(b, {"/maps/b.h5", "working image size", "640x240"});
  }
  {
    TestMapSpec s = sb;
    s.cell_size_m = 50;
    expect_mismatch(MakeTestMap(s), {"grid cell size", "/maps/b.h5"});
    MergeOptions cell = o;
    cell.grid_cell_size_m = 75;
    const RouteMap b = MakeTestMap(s);
    const RouteMap m = Merge({&a, &b}, cell);
    CHECK(m.grid.cell_size_m == 75);
  }
  {
    // Same ids: a clash names both maps and the id; prefixes resolve it.
    TestMapSpec s = sb;
    s.id_prefix = sa.id_prefix;
    const RouteMap b = MakeTestMap(s);
    expect_mismatch(b, {"frame id 'frame-000000'", "/maps/a.h5", "/maps/b.h5"});
    MergeOptions pre = o;
    pre.id_prefixes = {"a:", "b:"};
    const RouteMap m = Merge({&a, &b}, pre);
    CHECK(m.frames[0].id == "a:frame-000000");
    CHECK(m.frames[40].id == "b:frame-000000");
  }
}

TEST_CASE("common_channels keeps only the channels every input shares and agrees on",
          "[map_ops][merge]") {
  if (!test::HaveDataset(kGps)) return;
  TestMapSpec sa = NordlandSpec(40);
  sa.channels = {"gist/color", "ldb/color", "bow/color", "gist/depth"};
  TestMapSpec sb = NordlandSpec(40);
  sb.track_offset = 50;
  sb.id_prefix = "b-";
  sb.channels = {"ldb/infrared", "gist/color", "bow/color", "ldb/color"};
  sb.vocabulary_seed = 8;  // different vocabulary: bow/color disagrees
  const RouteMap a = MakeTestMap(sa), b = MakeTestMap(sb);
  MergeOptions o;
  o.common_channels = true;
  o.input_names = {"a.h5", "b.h5"};
  MergeSummary s;
  const RouteMap m = Merge({&a, &b}, o, &s);
  CHECK(s.channels == std::vector<std::string>{"gist/color", "ldb/color"});
  std::map<std::string, std::string> reasons;
  for (const DroppedChannel& d : s.dropped_channels) reasons[d.name] = d.reason;
  REQUIRE(reasons.size() == 3);
  CHECK(reasons["bow/color"].find("vocabulary fingerprint") != std::string::npos);
  CHECK(reasons["gist/depth"].find("missing in b.h5") != std::string::npos);
  CHECK(reasons["ldb/infrared"].find("missing in a.h5") != std::string::npos);
  CHECK(m.vocabulary.empty());  // no BoW channel left
  CHECK(m.matcher.weights.count("bow/color") == 0);
  CHECK(m.matcher.weights.count("gist/color") == 1);
  CHECK(m.FindChannel("ldb/color")->u8.size() == 80 * 174);
  CHECK(s.ann_dropped.empty());
  // Ungated-search graphs of the inputs are dropped and said, but only for channels the output
  // keeps: a dropped channel's graph goes with it (dropped_channels says why).
  RouteMap with_graphs = a;
  for (const char* c : {"gist/depth", "ldb/color", "bow/color"}) {
    AnnIndexData graph;
    graph.channel = c;
    with_graphs.ann.push_back(graph);
  }
  MergeSummary sg;
  const RouteMap mg = Merge({&with_graphs, &b}, o, &sg);
  CHECK(mg.ann.empty());
  CHECK(sg.ann_dropped == std::vector<std::string>{"ldb/color"});

  // Nothing in common: an error listing why.
  TestMapSpec sc = sb;
  sc.channels = {"ldb/infrared"};
  const RouteMap c = MakeTestMap(sc);
  Result<RouteMap> none = MergeMaps({&a, &c}, o);
  REQUIRE(!none.ok());
  CHECK(none.status().code() == StatusCode::kMismatch);
  CHECK(none.status().message().find("share no agreeing channel") != std::string::npos);
}

// ------------------------------------------------------------------------------------------
// Trim filters

TEST_CASE("trim by time range and segment", "[map_ops][trim]") {
  if (!test::HaveDataset(kGps)) return;
  TestMapSpec spec = NordlandSpec(100);
  spec.segment_frames = {40, 60};
  RouteMap a = MakeTestMap(spec);
  a.frames[55].timestamp_s = kNaN;  // without a timestamp: outside every time range
  TrimOptions o;
  o.time = TimeRange{spec.t0_s + 10 * 20, spec.t0_s + 10 * 70};  // frames [20, 70)
  TrimSummary s;
  RouteMap t = Trim(a, o, &s);
  CHECK(t.frames.size() == 49);
  CHECK(t.frames.front().id == "frame-000020");
  CHECK(t.frames.back().id == "frame-000069");
  // Segment 0 keeps 20..39. By default (v_min 0.4: gaps of >= 2 frames split) the single
  // removed frame 55 does not split segment 1; with split_min_gap_frames = 1 it does.
  CHECK(s.output_segments == 2);
  CHECK(s.split_segments == 0);
  o.split_min_gap_frames = 1;
  TrimSummary s1;
  CHECK(Trim(a, o, &s1).segments.size() == 3);
  CHECK(s1.split_segments == 1);
  a.matcher.v_min = 0.9;  // the default follows the map's velocity limit: now 1 frame splits
  o.split_min_gap_frames.reset();
  CHECK(Trim(a, o).segments.size() == 3);

  TrimOptions seg;
  seg.segment = 1;
  t = Trim(a, seg);
  CHECK(t.frames.size() == 60);
  CHECK(t.segments.size() == 1);
  CHECK(t.segments[0].name == "route-1");
  CHECK(t.frames[0].segment == 0);
  seg.segment = 2;
  auto bad = TrimMap(a, seg);
  REQUIRE(!bad.ok());
  CHECK(bad.status().message().find("the map has 2 segments") != std::string::npos);
  // Filters intersect.
  seg.segment = 0;
  seg.frames = FrameRange{30, std::nullopt};
  t = Trim(a, seg);
  CHECK(t.frames.size() == 10);
}

TEST_CASE("trim by bounding box and polygon equals brute force, no fix = outside",
          "[map_ops][trim][geofence]") {
  if (!test::HaveDataset(kGps)) return;
  TestMapSpec spec = NordlandSpec(400);
  spec.track_stride = 3;
  const RouteMap a = MakeTestMap(spec);
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u01(0, 1);
  double min_lat = 90, max_lat = -90, min_lon = 180, max_lon = -180;
  for (const MapFrame& f : a.frames) {
    if (!f.gnss_valid()) continue;
    min_lat = std::min(min_lat, f.fix.lat_deg);
    max_lat = std::max(max_lat, f.fix.lat_deg);
    min_lon = std::min(min_lon, f.fix.lon_deg);
    max_lon = std::max(max_lon, f.fix.lon_deg);
  }
  for (int trial = 0; trial < 30; ++trial) {
    INFO("trial " << trial);
    // Random box.
    GeoBox box;
    const double la = min_lat + (max_lat - min_lat) * u01(rng);
    const double lb = min_lat + (max_lat - min_lat) * u01(rng);
    const double oa = min_lon + (max_lon - min_lon) * u01(rng);
    const double ob = min_lon + (max_lon - min_lon) * u01(rng);
    box.min_lat_deg = std::min(la, lb);
    box.max_lat_deg = std::max(la, lb);
    box.min_lon_deg = std::min(oa, ob);
    box.max_lon_deg = std::max(oa, ob);
    std::vector<std::string> expected;
    for (const MapFrame& f : a.frames) {
      if (f.gnss_valid() && f.fix.lat_deg >= box.min_lat_deg && f.fix.lat_deg <= box.max_lat_deg &&
          f.fix.lon_deg >= box.min_lon_deg && f.fix.lon_deg <= box.max_lon_deg) {
        expected.push_back(f.id);
      }
    }
    TrimOptions o;
    o.bbox = box;
    Result<RouteMap> t = TrimMap(a, o);
    if (expected.empty()) {
      REQUIRE(!t.ok());
      CHECK(t.status().message().find("no frame passes the filters") != std::string::npos);
    } else {
      REQUIRE(t.ok());
      CHECK(ValidateRouteMap(*t).ok());
      CHECK(Ids(*t) == expected);
    }
    // Random polygon with a hole, over the route.
    GeoFence fence;
    const double cx = (min_lon + max_lon) / 2 + (u01(rng) - 0.5) * (max_lon - min_lon) * 0.5;
    const double cy = (min_lat + max_lat) / 2 + (u01(rng) - 0.5) * (max_lat - min_lat) * 0.5;
    const double r = 0.3 + 1.5 * u01(rng);
    GeoPolygon poly;
    poly.rings.push_back(StarRing(rng, cx, cy, 0.5 * r, r, 5 + trial));
    poly.rings.push_back(StarRing(rng, cx, cy, 0.05 * r, 0.2 * r, 6));
    fence.polygons.push_back(poly);
    // Through GeoJSON, as the tool reads it.
    nlohmann::json gj = {{"type", "Polygon"},
                         {"coordinates", {RingJson(poly.rings[0]), RingJson(poly.rings[1])}}};
    auto parsed = ParseGeoJsonFence(gj.dump(), "random.geojson");
    REQUIRE(parsed.ok());
    expected.clear();
    for (const MapFrame& f : a.frames) {
      if (f.gnss_valid() && ReferenceContains(fence, f.fix.lat_deg, f.fix.lon_deg)) {
        expected.push_back(f.id);
      }
    }
    TrimOptions p;
    p.polygon = *parsed;
    t = TrimMap(a, p);
    if (expected.empty()) {
      REQUIRE(!t.ok());
    } else {
      REQUIRE(t.ok());
      CHECK(ValidateRouteMap(*t).ok());
      CHECK(Ids(*t) == expected);
    }
  }
}

TEST_CASE("geofence trims split segments at GNSS outages and where the route leaves",
          "[map_ops][trim][geofence]") {
  if (!test::HaveDataset(kGps)) return;
  TestMapSpec spec = NordlandSpec(60);
  spec.every_nth_without_fix = 0;
  RouteMap a = MakeTestMap(spec);
  // Frames 20..22 lose their fix (a tunnel).
  for (int i = 20; i < 23; ++i) {
    a.frames[i].fix = GnssFix();
    a.frames[i].easting_m = a.frames[i].northing_m = kNaN;
  }
  auto grid_a = GridIndex::Build(
      [&] {
        std::vector<double> e;
        for (auto& f : a.frames) e.push_back(f.easting_m);
        return e;
      }(),
      [&] {
        std::vector<double> n;
        for (auto& f : a.frames) n.push_back(f.northing_m);
        return n;
      }(),
      a.grid.cell_size_m);
  REQUIRE(grid_a.ok());
  a.grid = *grid_a;
  REQUIRE(ValidateRouteMap(a).ok());
  GeoBox everything{-90, -180, 90, 180};
  TrimOptions o;
  o.bbox = everything;
  TrimSummary s;
  RouteMap t = Trim(a, o, &s);
  CHECK(t.frames.size() == 57);
  REQUIRE(t.segments.size() == 2);
  CHECK(t.segments[0].frame_count == 20);
  CHECK(t.segments[1].first_frame == 20);
  CHECK(s.split_segments == 1);
  o.split_min_gap_frames = 4;  // outage shorter than 4 frames: no split
  CHECK(Trim(a, o).segments.size() == 1);
  o.split_min_gap_frames = 0;
  CHECK(Trim(a, o).segments.size() == 1);
  // The origins of the two pieces: merging them back joins nothing (frames 20..22 missing).
  o.split_min_gap_frames = 1;
  TrimOptions first, second;
  first.frames = FrameRange{0, 20};
  second.frames = FrameRange{23, 60};
  const RouteMap p1 = Trim(a, first), p2 = Trim(a, second);
  MergeSummary ms;
  Merge({&p1, &p2}, {}, &ms);
  CHECK(ms.joined_segments == 0);
}

TEST_CASE("spacing keeps a frame only >= X m from the last kept one (constructed route)",
          "[map_ops][trim]") {
  // A straight route east from a real Nordland fix, at these distances (metres) along it;
  // NaN = a frame without a fix. Two segments: the reference resets at each.
  const std::vector<double> along = {0,  3,  7,  9,  12, 20,   21, kNaN, 30, 30.5, 41,  // seg 0
                                     50, 52, 61, 62, 75, kNaN, 76, 80,   86};           // seg 1
  // Expected with X = 10: seg 0 keeps 0, 12, (no fix), 30, 41; seg 1 keeps 50, 61, 75,
  // (no fix), 86 (75 -> 86 = 11).
  const std::vector<int> expected = {0, 4, 7, 8, 10, 11, 13, 15, 16, 19};
  GnssFix origin;
  origin.lat_deg = 63.43698;
  origin.lon_deg = 10.40567;
  TestMapSpec spec;
  spec.frames = static_cast<int64_t>(along.size());
  spec.segment_frames = {11, 9};
  spec.every_nth_without_fix = 0;
  for (double d : along) {
    spec.track.push_back(std::isnan(d) ? GnssFix() : OffsetByMetres(origin, d, 0.0));
  }
  const RouteMap a = MakeTestMap(spec);
  REQUIRE(ValidateRouteMap(a).ok());
  // The constructed distances hold in UTM to well within the margins used above.
  CHECK(std::abs(a.frames[4].easting_m - a.frames[0].easting_m - 12.0) < 0.05);
  TrimOptions o;
  o.min_spacing_m = 10;
  TrimSummary s;
  const RouteMap t = Trim(a, o, &s);
  std::vector<int> kept;
  for (const MapFrame& f : t.frames) kept.push_back(std::stoi(f.id.substr(6)));
  CHECK(kept == expected);
  CHECK(s.removed_by_spacing == 10);
  CHECK(s.removed_by_filters == 0);
  // Spacing alone does not split segments.
  CHECK(t.segments.size() == 2);
  CHECK(s.split_segments == 0);
  // Brute force over random spacings: every kept pair of consecutive fixed frames in a
  // segment is >= X apart, and every removed fixed frame is < X from the kept one before it.
  for (double x : {0.5, 2.5, 4.0, 9.0, 10.0, 25.0, 100.0}) {
    o.min_spacing_m = x;
    const RouteMap tx = Trim(a, o);
    std::set<std::string> kept_ids;
    for (const MapFrame& f : tx.frames) kept_ids.insert(f.id);
    for (const Segment& seg : a.segments) {
      const MapFrame* ref = nullptr;
      for (int64_t i = seg.first_frame; i < seg.first_frame + seg.frame_count; ++i) {
        const MapFrame& f = a.frames[i];
        const bool k = kept_ids.count(f.id) > 0;
        if (!f.gnss_valid()) {
          CHECK(k);
          continue;
        }
        const double d =
            ref ? std::hypot(f.easting_m - ref->easting_m, f.northing_m - ref->northing_m) : 1e300;
        CHECK(k == (d >= x));
        if (k) ref = &f;
      }
    }
  }
}

TEST_CASE("trim drops channels, BoW rows follow kept frames, vocabulary follows BoW",
          "[map_ops][trim]") {
  if (!test::HaveDataset(kGps)) return;
  const RouteMap a = MakeTestMap(NordlandSpec(50));
  TrimOptions o;
  o.frames = FrameRange{10, 30};
  o.min_spacing_m = 500;
  TrimSummary s;
  RouteMap t = Trim(a, o, &s);
  // BoW rows of the kept frames, in order.
  const Channel& bow = *t.FindChannel("bow/color");
  const Channel& bow_a = *a.FindChannel("bow/color");
  for (size_t r = 0; r < t.frames.size(); ++r) {
    const int64_t i = std::stoi(t.frames[r].id.substr(6));
    std::vector<uint32_t> wt(bow.bow_word.begin() + bow.bow_indptr[r],
                             bow.bow_word.begin() + bow.bow_indptr[r + 1]);
    std::vector<uint32_t> wa(bow_a.bow_word.begin() + bow_a.bow_indptr[i],
                             bow_a.bow_word.begin() + bow_a.bow_indptr[i + 1]);
    CHECK(wt == wa);
    const Channel& ldb = *t.FindChannel("ldb/color");
    CHECK(std::equal(ldb.u8.begin() + r * 174, ldb.u8.begin() + (r + 1) * 174,
                     a.FindChannel("ldb/color")->u8.begin() + i * 174));
  }
  CHECK(t.vocabulary.fingerprint == a.vocabulary.fingerprint);

  o = TrimOptions();
  o.drop_channels = {"bow/color"};
  t = Trim(a, o, &s);
  CHECK(t.channels.size() == 2);
  CHECK(t.vocabulary.empty());
  CHECK(s.vocabulary_dropped);
  CHECK(t.matcher.weights.count("bow/color") == 0);
  REQUIRE(s.dropped_channels.size() == 1);
  CHECK(s.dropped_channels[0].name == "bow/color");

  o = TrimOptions();
  o.keep_channels = {"bow/color", "gist/color"};
  t = Trim(a, o);
  REQUIRE(t.channels.size() == 2);
  CHECK(t.channels[0].name == "gist/color");  // map order kept
  CHECK(!t.vocabulary.empty());

  o.keep_channels = {"gist/ir"};
  auto unknown = TrimMap(a, o);
  REQUIRE(!unknown.ok());
  CHECK(unknown.status().code() == StatusCode::kNotFound);
  CHECK(unknown.status().message().find("'gist/ir'") != std::string::npos);
  CHECK(unknown.status().message().find("gist/color, ldb/color, bow/color") != std::string::npos);

  o = TrimOptions();
  o.drop_channels = {"bow/color", "gist/color", "ldb/color"};
  auto none = TrimMap(a, o);
  REQUIRE(!none.ok());
  CHECK(none.status().message().find("no channel left") != std::string::npos);

  o = TrimOptions();
  o.keep_channels = {"gist/color"};
  o.drop_channels = {"ldb/color"};
  CHECK(!TrimMap(a, o).ok());
}

// A valid graph over `frames` frames with no links (every frame on layer 0 only): enough for
// what a trim does with it, which is to keep or drop it whole.
AnnIndexData LinklessGraph(const std::string& channel, int64_t frames) {
  AnnIndexData g;
  g.channel = channel;
  g.m = 2;
  g.ef_construction = 8;
  g.levels.assign(static_cast<size_t>(frames), 1);
  for (int64_t i = 0; i <= frames; ++i) g.offsets.push_back(4 * i);
  g.neighbors.assign(static_cast<size_t>(4 * frames), -1);
  return g;
}

TEST_CASE("a trim keeps the null sample and the graphs while frames and rows stay as they were",
          "[map_ops][trim]") {
  if (!test::HaveDataset(kGps)) return;
  RouteMap a = MakeTestMap(NordlandSpec(50));
  const int64_t n = static_cast<int64_t>(a.frames.size());
  CalibrationData& cal = a.calibration;
  cal.same_place_radius_m = 20.0;
  cal.walk_length = 3;
  cal.exclusion_radius_frames = 20;
  cal.rival_radius_frames = 5;
  cal.max_pseudo_queries = 1200;
  cal.frame = {0, 1, 2, 30, 31, 32};
  cal.walk_start = {1, 0, 0, 1, 0, 0};
  for (const Channel& c : a.channels) {
    CalibrationChannelData cc;
    cc.channel = c.name;
    cc.best = {40, 41, 42, 3, 4, -1};
    cc.ratio = {0.5f, 0.6f, 0.7f, 0.8f, 0.9f, 1.0f};
    cal.channels.push_back(cc);
  }
  a.ann = {LinklessGraph("gist/color", n), LinklessGraph("ldb/color", n)};
  REQUIRE(ValidateRouteMap(a).ok());
  auto same_calibration = [](const CalibrationData& x, const CalibrationData& y) {
    return x.frame == y.frame && x.walk_start == y.walk_start && x.walk_length == y.walk_length &&
           x.exclusion == y.exclusion && x.same_place_radius_m == y.same_place_radius_m &&
           x.exclusion_radius_frames == y.exclusion_radius_frames &&
           x.rival_radius_frames == y.rival_radius_frames;
  };
  auto graphs = [](const RouteMap& m) {
    std::vector<std::string> names;
    for (const AnnIndexData& g : m.ann) names.push_back(g.channel);
    return names;
  };

  // Source paths dropped, every frame and row kept: both stay, bit for bit.
  TrimOptions o;
  o.drop_sources = true;
  TrimSummary s;
  RouteMap t = Trim(a, o, &s);
  CHECK(same_calibration(t.calibration, a.calibration));
  REQUIRE(t.calibration.channels.size() == 3);
  CHECK(t.calibration.channels[2].best == a.calibration.channels[2].best);
  CHECK(t.calibration.channels[2].ratio == a.calibration.channels[2].ratio);
  REQUIRE(t.ann.size() == 2);
  CHECK(t.ann[1].neighbors == a.ann[1].neighbors);
  CHECK(t.ann[1].offsets == a.ann[1].offsets);
  CHECK(s.calibration_kept);
  CHECK_FALSE(s.calibration_dropped);
  CHECK(s.ann_kept == std::vector<std::string>{"gist/color", "ldb/color"});
  CHECK(s.ann_dropped.empty());

  // A channel dropped: its graph and its part of the sample go with it, the rest stays.
  o = TrimOptions();
  o.drop_channels = {"ldb/color"};
  t = Trim(a, o, &s);
  CHECK(same_calibration(t.calibration, a.calibration));
  REQUIRE(t.calibration.channels.size() == 2);
  CHECK(t.calibration.channels[0].channel == "gist/color");
  CHECK(t.calibration.channels[1].channel == "bow/color");
  CHECK(graphs(t) == std::vector<std::string>{"gist/color"});
  CHECK(s.calibration_kept);
  CHECK(s.ann_kept == std::vector<std::string>{"gist/color"});
  CHECK(s.ann_dropped.empty());

  // Other storage for one channel: its rows change, so its graph and the sample (drawn from
  // them) are dropped; the other channel's graph stays.
  o = TrimOptions();
  auto q8 = ParseStorageSpec({"gist/color=q8"});
  REQUIRE(q8.ok());
  o.storage = *q8;
  t = Trim(a, o, &s);
  CHECK(t.calibration.empty());
  CHECK(graphs(t) == std::vector<std::string>{"ldb/color"});
  CHECK(s.calibration_dropped);
  CHECK_FALSE(s.calibration_kept);
  CHECK(s.ann_kept == std::vector<std::string>{"ldb/color"});
  CHECK(s.ann_dropped == std::vector<std::string>{"gist/color"});

  // The same storage again is no change.
  auto f32 = ParseStorageSpec({"float32"});
  REQUIRE(f32.ok());
  o.storage = *f32;
  t = Trim(a, o, &s);
  CHECK(s.calibration_kept);
  CHECK(graphs(t).size() == 2);

  // One frame fewer: the frames change, both are dropped.
  for (const auto& range : {FrameRangeOptions(0, n - 1), FrameRangeOptions(1, std::nullopt)}) {
    t = Trim(a, range, &s);
    CHECK(t.calibration.empty());
    CHECK(t.ann.empty());
    CHECK(s.calibration_dropped);
    CHECK(s.ann_kept.empty());
    CHECK(s.ann_dropped == std::vector<std::string>{"gist/color", "ldb/color"});
  }
  // Every frame passes a filter that is set: nothing changes.
  t = Trim(a, FrameRangeOptions(0, n), &s);
  CHECK(s.calibration_kept);
  CHECK(graphs(t).size() == 2);
}

TEST_CASE("trim refuses bad options and empty results with clear messages", "[map_ops][trim]") {
  if (!test::HaveDataset(kGps)) return;
  const RouteMap a = MakeTestMap(NordlandSpec(30));
  auto fails = [&](const TrimOptions& o, const std::string& part) {
    auto r = TrimMap(a, o);
    REQUIRE(!r.ok());
    INFO(r.status().message());
    CHECK(r.status().message().find(part) != std::string::npos);
  };
  fails(FrameRangeOptions(0, 31), "beyond the map's 30 frames");
  fails(FrameRangeOptions(30, 30), "no frame passes the filters");
  TrimOptions o;
  o.min_spacing_m = -1;
  fails(o, "min_spacing_m");
  o = TrimOptions();
  o.bbox = GeoBox{0, 0, 1, 1};  // Gulf of Guinea: nothing there
  fails(o, "the bounding box keeps 0");
  o.frames = FrameRange{0, 10};
  fails(o, "the frame range keeps 10");
  // No-op trim: everything kept, content unchanged.
  const RouteMap same = Trim(a, TrimOptions());
  CHECK(ContentDifference(same, a) == "");
}

// ------------------------------------------------------------------------------------------
// Files

TEST_CASE("file operations: atomic outputs, inputs untouched, output == input refused",
          "[map_ops][files]") {
  if (!test::HaveDataset(kGps)) return;
  test::TempDir dir;
  TestMapSpec spec = NordlandSpec(90);
  spec.segment_frames = {40, 50};
  const RouteMap a = MakeTestMap(spec);
  const std::string pa = dir.File("a.h5");
  REQUIRE(WriteRouteMap(a, pa).ok());
  auto sha_before = Sha256File(pa);
  REQUIRE(sha_before.ok());

  TrimOptions first = FrameRangeOptions(std::nullopt, 45);
  TrimOptions second = FrameRangeOptions(45, std::nullopt);
  TrimSummary ts;
  auto r1 = TrimMapFile(pa, dir.File("first.h5"), first, &ts);
  REQUIRE(r1.ok());
  CHECK(ts.output_frames == 45);
  CHECK(r1->input_file_bytes[0] > r1->output_file_bytes);
  auto r2 = TrimMapFile(pa, dir.File("second.h5"), second);
  REQUIRE(r2.ok());
  CHECK(ValidateMapFile(dir.File("first.h5")).ok());
  MergeSummary ms;
  auto m =
      MergeMapFiles({dir.File("first.h5"), dir.File("second.h5")}, dir.File("merged.h5"), {}, &ms);
  INFO(m.status().ToString());
  REQUIRE(m.ok());
  CHECK(ms.joined_segments == 1);
  CHECK(ValidateMapFile(dir.File("merged.h5")).ok());
  auto back = ReadRouteMap(dir.File("merged.h5"));
  REQUIRE(back.ok());
  CHECK(ContentDifference(*back, a) == "");
  const Provenance& p = back->provenance.back();
  REQUIRE(p.inputs.size() == 2);
  CHECK(p.inputs[0].path == dir.File("first.h5"));
  auto sha_first = Sha256File(dir.File("first.h5"));
  CHECK(p.inputs[0].sha256 == *sha_first);
  // Trim provenance names the input and its hash.
  auto first_map = ReadRouteMap(dir.File("first.h5"));
  REQUIRE(first_map.ok());
  CHECK(first_map->provenance.back().inputs[0].sha256 == *sha_before);

  // Output == input, also through another spelling of the path.
  auto same = TrimMapFile(pa, dir.path() + "/./a.h5", first);
  REQUIRE(!same.ok());
  CHECK(same.status().message().find("same file as input") != std::string::npos);
  auto same_merge = MergeMapFiles({dir.File("first.h5"), pa}, pa, {});
  REQUIRE(!same_merge.ok());
  CHECK(same_merge.status().message().find("refusing to overwrite") != std::string::npos);
  // A failing trim leaves no output and no temporary file.
  auto empty = TrimMapFile(pa, dir.File("empty.h5"), FrameRangeOptions(10, 10));
  REQUIRE(!empty.ok());
  CHECK(!std::filesystem::exists(dir.File("empty.h5")));
  // Only the channels asked for are read and written.
  TrimOptions keep;
  keep.keep_channels = {"ldb/color"};
  TrimSummary ks;
  auto k = TrimMapFile(pa, dir.File("ldb.h5"), keep, &ks);
  REQUIRE(k.ok());
  CHECK(ks.dropped_channels.size() == 2);
  CHECK(ks.vocabulary_dropped);
  auto ldb = ReadRouteMap(dir.File("ldb.h5"));
  REQUIRE(ldb.ok());
  CHECK(ldb->channels.size() == 1);
  CHECK(ldb->vocabulary.empty());
  CHECK(ldb->provenance.back().config["keep_channels"] == nlohmann::json::array({"ldb/color"}));
  keep.keep_channels = {"nope/color"};
  auto unknown = TrimMapFile(pa, dir.File("x.h5"), keep);
  REQUIRE(!unknown.ok());
  CHECK(unknown.status().message().find("nope/color") != std::string::npos);
  CHECK(unknown.status().message().find(pa) != std::string::npos);
  // Inputs were never modified.
  CHECK(*Sha256File(pa) == *sha_before);
  for (const auto& entry : std::filesystem::directory_iterator(dir.path())) {
    CHECK(entry.path().filename().string().find(".tmp-") == std::string::npos);
  }
}

// The streaming MergeMapFiles (inputs read one at a time, output written row block by row
// block) against the in-memory MergeMaps written by WriteRouteMap: same content, same
// provenance (but the merge's time), same summary, same errors.
TEST_CASE("streamed file merge equals the in-memory merge", "[map_ops][merge][stream]") {
  if (!test::HaveDataset(kGps)) return;
  test::TempDir dir;
  TestMapSpec spec = NordlandSpec(300);
  spec.track_stride = 4;  // crosses from UTM zone 32 into 33
  spec.segment_frames = {110, 190};
  // Every element type: float32 (gist), uint8 (ldb), sparse (bow).
  spec.channels = {"gist/color", "gist/depth", "ldb/color", "ldb/infrared", "bow/color"};
  RouteMap full = MakeTestMap(spec);
  // A network referenced by a channel's params travels with the merge (deduplicated).
  EmbeddedNetwork net;
  net.file_name = "model.onnx";
  net.bytes = {1, 2, 3, 4, 5, 6, 7, 8, 9};
  net.sha256 = Sha256Hex(net.bytes.data(), net.bytes.size());
  for (Channel& c : full.channels) {
    if (c.name == "gist/color") c.params["model_sha256"] = net.sha256;
  }
  REQUIRE(ValidateRouteMap(full).ok());
  for (const bool prefixed : {false, true}) {
    for (int n : {1, 2, 4}) {
      INFO(n << " inputs, prefixed ids " << prefixed);
      // Blocks of 7 rows straddle the shards' segment boundaries; 0 = one block per input.
      const int64_t block_rows = prefixed ? 7 : 0;
      std::vector<RouteMap> shards;
      std::vector<std::string> paths;
      for (int k = 0; k < n; ++k) {
        shards.push_back(MakeShard(full, k, n));
        shards.back().networks = {net};
        paths.push_back(dir.File("s" + std::to_string(n) + "_" + std::to_string(k) + ".h5"));
        REQUIRE(WriteRouteMap(shards.back(), paths.back()).ok());
      }
      MergeOptions o;
      o.block_rows = block_rows;
      if (prefixed) {
        for (int k = 0; k < n; ++k) o.id_prefixes.push_back("p" + std::to_string(k) + ":");
      }
      // In memory, as the file merge used to do it: inputs read back whole.
      std::vector<RouteMap> back;
      for (const std::string& p : paths) back.push_back(*ReadRouteMap(p));
      std::vector<const RouteMap*> ptrs;
      for (const RouteMap& m : back) ptrs.push_back(&m);
      MergeOptions mem_o = o;
      mem_o.input_names = paths;
      for (const std::string& p : paths) mem_o.input_sha256.push_back(*Sha256File(p));
      MergeSummary mem_sum;
      const RouteMap mem = Merge(ptrs, mem_o, &mem_sum);
      REQUIRE(WriteRouteMap(mem, dir.File("mem.h5")).ok());

      MergeSummary sum;
      auto r = MergeMapFiles(paths, dir.File("stream.h5"), o, &sum);
      INFO(r.status().ToString());
      REQUIRE(r.ok());
      REQUIRE(ValidateMapFile(dir.File("stream.h5")).ok());
      auto a = ReadRouteMap(dir.File("mem.h5"));
      auto b = ReadRouteMap(dir.File("stream.h5"));
      REQUIRE(a.ok());
      REQUIRE(b.ok());
      CHECK(ContentDifference(*a, *b) == "");
      // The streamed writer's row digests (fed block by block) are the whole-map writer's.
      REQUIRE(a->channels.size() == b->channels.size());
      for (size_t c = 0; c < a->channels.size(); ++c) {
        CHECK(b->channels[c].rows_sha256.size() == 64);
        CHECK(b->channels[c].rows_sha256 == a->channels[c].rows_sha256);
      }
      CHECK(b->calibration.empty());
      REQUIRE(b->networks.size() == 1);
      CHECK(b->networks[0].bytes == net.bytes);
      CHECK(b->vocabulary.fingerprint == full.vocabulary.fingerprint);
      REQUIRE(a->provenance.size() == b->provenance.size());
      for (size_t i = 0; i < a->provenance.size(); ++i) {
        const Provenance &pa = a->provenance[i], &pb = b->provenance[i];
        CHECK(pa.tool == pb.tool);
        CHECK(pa.config == pb.config);
        CHECK(pa.skipped_frames == pb.skipped_frames);
        REQUIRE(pa.inputs.size() == pb.inputs.size());
        for (size_t k = 0; k < pa.inputs.size(); ++k) {
          CHECK(pa.inputs[k].path == pb.inputs[k].path);
          CHECK(pa.inputs[k].sha256 == pb.inputs[k].sha256);
        }
        if (i + 1 < a->provenance.size()) CHECK(pa.created_utc == pb.created_utc);
      }
      CHECK(sum.input_frames == mem_sum.input_frames);
      CHECK(sum.output_frames == mem_sum.output_frames);
      CHECK(sum.output_segments == mem_sum.output_segments);
      CHECK(sum.joined_segments == mem_sum.joined_segments);
      CHECK(sum.channels == mem_sum.channels);
      CHECK(sum.utm_zone == mem_sum.utm_zone);
      CHECK(sum.reprojected_frames == mem_sum.reprojected_frames);
      if (!prefixed) CHECK(ContentDifference(*b, full) == "");
    }
  }
  // Common channels: the dropped ones are reported alike and absent from the output.
  {
    std::vector<RouteMap> two = {MakeShard(full, 0, 2), MakeShard(full, 1, 2)};
    two[1].channels.erase(two[1].channels.begin() + 1);  // no gist/depth
    two[1].matcher.weights.erase("gist/depth");
    REQUIRE(WriteRouteMap(two[0], dir.File("c0.h5")).ok());
    REQUIRE(WriteRouteMap(two[1], dir.File("c1.h5")).ok());
    MergeOptions o;
    o.common_channels = true;
    MergeSummary mem_sum, sum;
    MergeOptions mem_o = o;
    mem_o.input_names = {dir.File("c0.h5"), dir.File("c1.h5")};
    const RouteMap mem = Merge({&two[0], &two[1]}, mem_o, &mem_sum);
    auto r = MergeMapFiles({dir.File("c0.h5"), dir.File("c1.h5")}, dir.File("c.h5"), o, &sum);
    REQUIRE(r.ok());
    auto b = ReadRouteMap(dir.File("c.h5"));
    REQUIRE(b.ok());
    CHECK(ContentDifference(mem, *b) == "");
    REQUIRE(sum.dropped_channels.size() == 1);
    CHECK(sum.dropped_channels[0].name == mem_sum.dropped_channels[0].name);
    CHECK(sum.dropped_channels[0].reason == mem_sum.dropped_channels[0].reason);
  }
  // An id clash: the same message, no output, no temporary file.
  {
    const std::vector<std::string> twice = {dir.File("s2_0.h5"), dir.File("s4_0.h5")};
    std::vector<RouteMap> back;
    for (const std::string& p : twice) back.push_back(*ReadRouteMap(p));
    MergeOptions named;
    named.input_names = twice;
    Result<RouteMap> mem = MergeMaps({&back[0], &back[1]}, named);
    REQUIRE(!mem.ok());
    // Small blocks: the id hashes are searched in many runs (hash mod runs), same answer.
    for (int64_t run : {int64_t{0}, int64_t{3}}) {
      MergeOptions o;
      o.id_hash_run = run;
      auto r = MergeMapFiles(twice, dir.File("clash.h5"), o);
      REQUIRE(!r.ok());
      CHECK(r.status().ToString() == mem.status().ToString());
      CHECK(r.status().message().find("occurs in both") != std::string::npos);
      CHECK(!std::filesystem::exists(dir.File("clash.h5")));
    }
  }
  // One clash among otherwise distinct ids (the other shard of the build, one id renamed):
  // every run must be searched to find it.
  {
    const RouteMap a = MakeShard(full, 0, 2);
    RouteMap b = MakeShard(full, 1, 2);
    const std::string clashing = a.frames[1].id;
    b.frames[b.frames.size() / 2].id = clashing;
    const std::vector<std::string> one = {dir.File("one0.h5"), dir.File("one1.h5")};
    REQUIRE(WriteRouteMap(a, one[0]).ok());
    REQUIRE(WriteRouteMap(b, one[1]).ok());
    MergeOptions named;
    named.input_names = one;
    Result<RouteMap> mem = MergeMaps({&a, &b}, named);
    REQUIRE(!mem.ok());
    for (int64_t run : {int64_t{0}, int64_t{1}, int64_t{3}}) {
      INFO("run " << run);
      MergeOptions o;
      o.id_hash_run = run;
      auto r = MergeMapFiles(one, dir.File("one.h5"), o);
      REQUIRE(!r.ok());
      CHECK(r.status().ToString() == mem.status().ToString());
      CHECK(r.status().message().find(clashing) != std::string::npos);
      CHECK(!std::filesystem::exists(dir.File("one.h5")));
    }
  }
  // An input whose rows are invalid (a NaN descriptor) is refused, naming it; nothing is
  // written. WriteRouteMap refuses such a map, the streamed writer (which leaves row checks to
  // its caller) writes it.
  {
    RouteMap bad = MakeShard(full, 1, 2);
    bad.channels[0].f32[5] = std::nanf("");
    StreamedMapLayout layout;
    layout.frames = static_cast<int64_t>(bad.frames.size());
    for (const Channel& c : bad.channels) {
      layout.channels.push_back(c);
      layout.bow_entries.push_back(c.sparse() ? static_cast<int64_t>(c.bow_word.size()) : 0);
    }
    for (const MapFrame& f : bad.frames) {
      layout.id_width = std::max(layout.id_width, f.id.size());
      layout.color_source_width = std::max(layout.color_source_width, f.color_source.size());
    }
    auto w = StreamedMapWriter::Create(dir.File("bad.h5"), layout);
    REQUIRE(w.ok());
    REQUIRE((*w)->AppendFrames(bad.frames).ok());
    for (size_t c = 0; c < bad.channels.size(); ++c) {
      REQUIRE((*w)->AppendChannelRows(c, bad.channels[c]).ok());
    }
    RouteMap header = bad;
    header.frames.clear();
    {  // The writer builds the grid itself: a header carrying one is refused.
      RouteMap with_grid = header;
      auto w2 = StreamedMapWriter::Create(dir.File("bad2.h5"), layout);
      REQUIRE(w2.ok());
      REQUIRE((*w2)->AppendFrames(bad.frames).ok());
      for (size_t c = 0; c < bad.channels.size(); ++c) {
        REQUIRE((*w2)->AppendChannelRows(c, bad.channels[c]).ok());
      }
      REQUIRE(with_grid.grid.num_cells() > 0);
      const Status refused = (*w2)->Finish(std::move(with_grid));
      CHECK(refused.code() == StatusCode::kInvalidArgument);
      CHECK(refused.message().find("grid") != std::string::npos);
    }
    CHECK(!std::filesystem::exists(dir.File("bad2.h5")));
    {  // It writes no ungated-search graph: a header carrying one is refused, not dropped.
      RouteMap with_ann = header;
      with_ann.grid = GridIndex();
      with_ann.grid.cell_size_m = bad.grid.cell_size_m;
      with_ann.ann.emplace_back();
      auto w3 = StreamedMapWriter::Create(dir.File("bad3.h5"), layout);
      REQUIRE(w3.ok());
      REQUIRE((*w3)->AppendFrames(bad.frames).ok());
      for (size_t c = 0; c < bad.channels.size(); ++c) {
        REQUIRE((*w3)->AppendChannelRows(c, bad.channels[c]).ok());
      }
      const Status refused = (*w3)->Finish(std::move(with_ann));
      CHECK(refused.code() == StatusCode::kInvalidArgument);
      CHECK(refused.message().find("ungated-search graph") != std::string::npos);
    }
    CHECK(!std::filesystem::exists(dir.File("bad3.h5")));
    header.grid = GridIndex();
    header.grid.cell_size_m = bad.grid.cell_size_m;
    const Status finished = (*w)->Finish(std::move(header));
    INFO(finished.ToString());
    REQUIRE(finished.ok());
    CHECK(!ValidateMapFile(dir.File("bad.h5")).ok());
    {  // ... from the positions it wrote: the grid Build makes.
      auto written = ReadRouteMap(dir.File("bad.h5"));
      REQUIRE(written.ok());
      CHECK(written->grid.cell_size_m == bad.grid.cell_size_m);
      CHECK(written->grid.cell_x == bad.grid.cell_x);
      CHECK(written->grid.cell_y == bad.grid.cell_y);
      CHECK(written->grid.cell_offset == bad.grid.cell_offset);
      CHECK(written->grid.frame_index == bad.grid.frame_index);
    }
    auto r = MergeMapFiles({dir.File("s2_0.h5"), dir.File("bad.h5")}, dir.File("nan.h5"), {});
    REQUIRE(!r.ok());
    CHECK(r.status().message().find(dir.File("bad.h5")) != std::string::npos);
    CHECK(!std::filesystem::exists(dir.File("nan.h5")));
  }
  for (const auto& entry : std::filesystem::directory_iterator(dir.path())) {
    CHECK(entry.path().filename().string().find(".tmp-") == std::string::npos);
  }
}

}  // namespace mpr::map
