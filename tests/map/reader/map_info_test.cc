// Map summaries and GeoJSON (map_info.h), and the vocabulary fingerprint shared with libmatch.
#include "mpr/map/ops/map_info.h"

#include <catch2/catch.hpp>
#include <cmath>
#include <map>
#include <opencv2/core.hpp>

#include "common/test_support.h"
#include "map/reader/map_test_util.h"
#include "mpr/map/core/file_util.h"
#include "mpr/map/core/geodesy.h"
#include "mpr/map/reader/map_reader.h"
#include "mpr/map/writer/map_writer.h"
#include "mpr/match/descriptors/vocabulary.h"

using namespace mpr::map;
using mpr::test::TempDir;

TEST_CASE("summary figures agree with brute-force recomputation", "[map_info]") {
  for (uint32_t seed = 1; seed <= 6; ++seed) {
    mpr::test::RandomMapOptions o;
    o.start = static_cast<int>(seed % 4);
    o.fix_fraction = 0.75;
    const RouteMap map = mpr::test::MakeRandomMap(seed, o);
    const MapSummary s = SummarizeMap(map);
    REQUIRE(s.frames == static_cast<int64_t>(map.frames.size()));
    // Route length: geodesic distances between consecutive fixes of a segment (independent of
    // the UTM plane; the two agree to well below 0.5% for metre steps near the central
    // meridian, within 1% at a zone edge).
    double geodesic = 0;
    int64_t fixes = 0;
    double min_lat = 90, max_lat = -90;
    for (const Segment& seg : map.segments) {
      const MapFrame* prev = nullptr;
      for (int64_t i = seg.first_frame; i < seg.first_frame + seg.frame_count; ++i) {
        const MapFrame& f = map.frames[i];
        if (!f.gnss_valid()) continue;
        ++fixes;
        min_lat = std::min(min_lat, f.fix.lat_deg);
        max_lat = std::max(max_lat, f.fix.lat_deg);
        if (prev) {
          geodesic +=
              GeodesicDistanceM(prev->fix.lat_deg, prev->fix.lon_deg, f.fix.lat_deg, f.fix.lon_deg);
        }
        prev = &f;
      }
    }
    REQUIRE(s.frames_with_fix == fixes);
    REQUIRE(s.route_length_m == Approx(geodesic).epsilon(0.01));
    REQUIRE(s.min_lat_deg == min_lat);
    REQUIRE(s.max_lat_deg == max_lat);
    REQUIRE(s.channels.size() == map.channels.size());
    REQUIRE(s.channels[0].bytes ==
            static_cast<int64_t>(map.channels[0].f32.size() * sizeof(float)));
    REQUIRE(s.vocabulary_words == map.vocabulary.num_words());
    const nlohmann::json j = s.ToJson();
    REQUIRE(j["frames"] == s.frames);
    REQUIRE(j["channels"].size() == map.channels.size());
    REQUIRE(j["vocabulary"]["fingerprint"] == map.vocabulary.fingerprint);
    const std::string text = s.ToText();
    REQUIRE(text.find("frames:") != std::string::npos);
    REQUIRE(text.find(map.vocabulary.fingerprint) != std::string::npos);
  }
}

TEST_CASE("summary of a map without fixes or channels", "[map_info]") {
  mpr::test::RandomMapOptions o;
  o.fix_fraction = 0;
  o.bow = o.dense_f32 = o.dense_u8 = false;
  const RouteMap map = mpr::test::MakeRandomMap(11, o);
  const MapSummary s = SummarizeMap(map);
  REQUIRE(s.route_length_m == 0);
  REQUIRE_FALSE(s.has_bbox);
  const nlohmann::json j = s.ToJson();
  REQUIRE(j["bbox"].is_null());
  REQUIRE(j["vocabulary"].is_null());
  REQUIRE(j.dump().find("NaN") == std::string::npos);
  REQUIRE(RouteGeoJson(map)["features"].empty());
}

TEST_CASE("calibration summary: pseudo-queries with candidates, full null windows", "[map_info]") {
  RouteMap map = mpr::test::MakeRandomMap(12, {});
  map.matcher.n_q = 3;
  map.matcher.weights.clear();
  CalibrationData& c = map.calibration;
  c.walk_length = 5;
  c.exclusion_radius_frames = 8;
  c.rival_radius_frames = 5;  // Windows up to 3 served.
  c.exclusion = "frame";
  // Two walks of 5; channel a lacks a match at 1 and 7, channel b at 1, 2 and 7: pseudo-query
  // 1 and 7 have none, 2 has one (a).
  c.frame = {0, 1, 2, 3, 4, 10, 11, 12, 13, 14};
  c.walk_start = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0};
  c.channels = {{"gist/color", {5, -1, 6, 7, 8, 1, 2, -1, 3, 4}, std::vector<float>(10, 0.5f)},
                {"ldb/color", {5, -1, -1, 7, 8, 1, 2, -1, 3, 4}, std::vector<float>(10, 0.5f)}};
  const MapSummary s = SummarizeMap(map);
  CHECK(s.calibration_pseudo_queries == 10);
  CHECK(s.calibration_with_candidates == 8);
  // Runs of 3 with candidates inside one walk: 2-4 only (walk 2 is broken at 7 into 5-6 and
  // 8-9; no run crosses the walk boundary).
  CHECK(s.calibration_full_windows == 1);
  CHECK(s.calibration_max_confidence == 0.5);
  const nlohmann::json j = s.ToJson();
  CHECK(j["calibration"]["with_candidates"] == 8);
  CHECK(j["calibration"]["full_windows"] == 1);
  CHECK(s.calibration_serves_n_q);
  CHECK(j["calibration"]["serves_stored_n_q"] == true);
  CHECK(
      s.ToText().find("1 full windows of n_q = 3: highest confidence of an ungated query 0.500") !=
      std::string::npos);
  // A channel stored at weight 0 casts no vote: pseudo-query 2's only match is gist's.
  map.matcher.weights = {{"gist/color", 0.0}, {"ldb/color", 1.0}};
  CHECK(SummarizeMap(map).calibration_with_candidates == 7);
  map.matcher.weights.clear();
  // A stored n_q longer than the sample serves: the matcher draws its own.
  map.matcher.n_q = 4;
  const MapSummary narrow = SummarizeMap(map);
  CHECK_FALSE(narrow.calibration_serves_n_q);
  CHECK(narrow.calibration_full_windows == 0);
  CHECK(narrow.ToText().find("too narrow for n_q = 4") != std::string::npos);
  map.matcher.n_q = 3;
  for (auto& ch : c.channels) std::fill(ch.best.begin(), ch.best.end(), -1);
  const MapSummary none = SummarizeMap(map);
  CHECK(none.calibration_with_candidates == 0);
  CHECK(none.calibration_full_windows == 0);
  CHECK(none.ToText().find("too short to certify a place") != std::string::npos);
}

TEST_CASE("GeoJSON: one LineString per segment, one Point per frame with a fix", "[map_info]") {
  TempDir dir;
  const RouteMap map = mpr::test::MakeRandomMap(21);
  REQUIRE(WriteRouteGeoJson(map, dir.File("r.geojson")).ok());
  Result<std::string> text = ReadFileToString(dir.File("r.geojson"));
  REQUIRE(text.ok());
  const nlohmann::json g = nlohmann::json::parse(*text);
  REQUIRE(g["type"] == "FeatureCollection");
  size_t points = 0;
  std::map<std::string, size_t> finite;
  std::vector<size_t> line_points(map.segments.size(), 0);
  for (const nlohmann::json& f : g["features"]) {
    const nlohmann::json& p = f["properties"];
    if (f["geometry"]["type"] == "Point") {
      const MapFrame& fr = map.frames.at(p["index"].get<size_t>());
      REQUIRE(p["id"] == fr.id);
      REQUIRE(p["segment"] == fr.segment);
      REQUIRE(f["geometry"]["coordinates"][0] == fr.fix.lon_deg);
      REQUIRE(f["geometry"]["coordinates"][1] == fr.fix.lat_deg);
      // Numbers, not strings; null when unknown.
      for (const auto& [key, v] : {std::pair<const char*, double>{"alt_m", fr.fix.alt_m},
                                   {"accuracy_m", fr.fix.accuracy_m},
                                   {"timestamp_s", fr.timestamp_s}}) {
        INFO(key << " of frame " << fr.id << ": " << p[key].dump());
        if (std::isfinite(v)) {
          REQUIRE(p[key].is_number());
          REQUIRE(p[key].get<double>() == v);
          ++finite[key];
        } else {
          REQUIRE(p[key].is_null());
        }
      }
      ++points;
    } else {
      REQUIRE(f["geometry"]["type"] == "LineString");
      line_points.at(p["segment"].get<size_t>()) = f["geometry"]["coordinates"].size();
    }
  }
  size_t fixes = 0;
  for (size_t s = 0; s < map.segments.size(); ++s) {
    size_t n = 0;
    for (int64_t i = map.segments[s].first_frame;
         i < map.segments[s].first_frame + map.segments[s].frame_count; ++i) {
      n += map.frames[i].gnss_valid();
    }
    fixes += n;
    REQUIRE(line_points[s] == (n >= 2 ? n : 0));
  }
  REQUIRE(points == fixes);
  REQUIRE(finite["alt_m"] > 0);  // the map has known and unknown values of both
  REQUIRE(finite["accuracy_m"] > 0);
  REQUIRE(finite["alt_m"] < points);
  REQUIRE(finite["accuracy_m"] < points);
}

TEST_CASE("RunMapInfo reads once, validates, writes GeoJSON only if valid", "[map_info]") {
  TempDir dir;
  const RouteMap map = mpr::test::MakeRandomMap(31);
  REQUIRE(WriteRouteMap(map, dir.File("m.h5")).ok());
  MapInfoOptions o;
  REQUIRE(o.Validate().code() == StatusCode::kInvalidArgument);
  o.map_path = dir.File("m.h5");
  o.validate = true;
  o.geojson_path = dir.File("m.h5");
  REQUIRE(RunMapInfo(o).status().code() == StatusCode::kInvalidArgument);
  o.geojson_path = dir.File("r.geojson");
  Result<MapInfoResult> r = RunMapInfo(o);
  REQUIRE(r.ok());
  REQUIRE(r->validated);
  REQUIRE(r->validation.ok());
  REQUIRE(r->geojson_written);
  REQUIRE(r->summary.file_size_bytes > 0);
  REQUIRE(r->summary.path == o.map_path);
}

TEST_CASE("libmap's fingerprint equals libmatch's VocabularyFingerprint", "[map_info]") {
  std::mt19937 rng(3);
  for (int i = 0; i < 5; ++i) {
    const VocabularyData v = mpr::test::MakeRandomVocabulary(&rng, 3 + i, 2 + i % 2, 32);
    REQUIRE(ComputeVocabularyFingerprint(v) == mpr::match::VocabularyFingerprint(v));
  }
  // A trained vocabulary validates with libmap's checks.
  std::vector<cv::Mat> images;
  for (int k = 0; k < 4; ++k) {
    cv::Mat d(200, 32, CV_8U);
    cv::randu(d, 0, 256);
    images.push_back(d);
  }
  mpr::match::VocabularyOptions options;
  options.branching = 4;
  options.depth = 3;
  Result<VocabularyData> trained = mpr::match::TrainVocabulary(images, options);
  INFO(trained.status().ToString());
  REQUIRE(trained.ok());
  const Status valid = ValidateVocabulary(*trained);
  INFO(valid.ToString());
  REQUIRE(valid.ok());
}
