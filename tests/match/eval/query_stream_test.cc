// Manifest rows from a stream (mapmatch --stdin): CSV splitting, columns, checks with line numbers.
#include "mpr/match/eval/query_stream.h"

#include <catch2/catch.hpp>

#include "common/test_support.h"
#include "mpr/match/matcher/matcher.h"

namespace mpr::match {

TEST_CASE("CSV lines split with RFC 4180 quoting", "[stream]") {
  auto f = SplitCsvLine("a, b ,\"c,d\",\"e\"\"f\",,\r");
  REQUIRE(f.ok());
  CHECK(*f == std::vector<std::string>{"a", "b", "c,d", "e\"f", "", ""});
  CHECK_THAT(SplitCsvLine("a,\"b").status().message(), Catch::Contains("unterminated"));
  CHECK_THAT(SplitCsvLine("a,\"b\"x").status().message(), Catch::Contains("closing quote"));
}

TEST_CASE("manifest rows parse into frames, errors name stdin:line", "[stream]") {
  auto p = ManifestRowParser::Create("frame_id,color,lat_deg,lon_deg,accuracy_m", 1, "/data");
  REQUIRE(p.ok());
  auto r = p->ParseRow("f0,img/0.png,64.5,13.25,4", 2);
  REQUIRE(r.ok());
  REQUIRE(r->has_value());
  const map::TraversalFrame& f = **r;
  CHECK(f.id == "f0");
  CHECK(f.color_path == "/data/img/0.png");
  CHECK(f.fix.lat_deg == 64.5);
  CHECK(f.fix.lon_deg == 13.25);
  CHECK(f.fix.accuracy_m == 4.0);
  r = p->ParseRow("f1,/abs/1.png,,,", 3);
  REQUIRE(r.ok());
  CHECK((*r)->color_path == "/abs/1.png");
  CHECK_FALSE((*r)->fix.valid());
  r = p->ParseRow("# a comment", 4);
  REQUIRE(r.ok());
  CHECK_FALSE(r->has_value());
  CHECK_THAT(p->ParseRow("f0,x.png,,,", 5).status().message(),
             Catch::Contains("stdin:5") && Catch::Contains("duplicate frame_id"));
  CHECK_THAT(p->ParseRow("f2,x.png,95,0,", 6).status().message(), Catch::Contains("stdin:6"));
  CHECK_THAT(p->ParseRow("f3,x.png,1,,", 7).status().message(), Catch::Contains("both"));
  CHECK_THAT(p->ParseRow("f4,x.png,,,3", 8).status().message(), Catch::Contains("without"));
  CHECK_THAT(p->ParseRow("f5,x.png,abc,1,", 9).status().message(),
             Catch::Contains("stdin:9: lat_deg"));
  CHECK_THAT(p->ParseRow("f6,x.png", 10).status().message(), Catch::Contains("2 fields"));
  CHECK_THAT(p->ParseRow(",x.png,,,", 11).status().message(), Catch::Contains("frame_id is empty"));
  CHECK_THAT(ManifestRowParser::Create("frame_id,colour", 1, ".").status().message(),
             Catch::Contains("unknown column 'colour'"));
  CHECK_THAT(ManifestRowParser::Create("frame_id,lat_deg", 3, ".").status().message(),
             Catch::Contains("stdin:3") && Catch::Contains("color"));
  CHECK_THAT(ManifestRowParser::Create("frame_id,color,lat_deg", 1, ".").status().message(),
             Catch::Contains("lon_deg"));
}

TEST_CASE("loading a query frame needs the modalities' images", "[stream]") {
  map::TraversalFrame f;
  f.id = "q";
  f.color_path = "/nonexistent/q.png";
  auto q = LoadQueryFrame(f, {Modality::kColor});
  REQUIRE_FALSE(q.ok());
  CHECK_THAT(q.status().message(), Catch::Contains("/nonexistent/q.png"));
  q = LoadQueryFrame(f, {Modality::kDepth});
  REQUIRE_FALSE(q.ok());
  CHECK_THAT(q.status().message(), Catch::Contains("no depth image"));
  q = LoadQueryFrame(f, {});
  REQUIRE(q.ok());
  CHECK(q->color.empty());
}

TEST_CASE("stream rows and result rows ignore a comma-decimal locale", "[stream][locale]") {
  test::CommaDecimalLocale comma;
  if (!comma.active()) return;
  auto p = ManifestRowParser::Create("frame_id,color,timestamp_s,lat_deg,lon_deg", 1, "/data");
  REQUIRE(p.ok());
  auto r = p->ParseRow("f0,0.png,1600000000.25,64.5,13.25", 2);
  REQUIRE(r.ok());
  REQUIRE(r->has_value());
  CHECK((*r)->timestamp_s == 1600000000.25);
  CHECK((*r)->fix.lat_deg == 64.5);
  CHECK((*r)->fix.lon_deg == 13.25);
  MatchResult m;
  m.query_index = 12345;
  m.status = MatchStatus::kMatched;
  m.frame_index = 1234;
  m.best_frame = 1234;
  m.score = 0.5;
  m.confidence = 0.975;
  const std::string row = MatchResultToCsvRow(m);
  CHECK_THAT(row, Catch::StartsWith("12345,,matched,1234,1234,"));
  CHECK_THAT(row, Catch::Contains(",0.5,") && Catch::Contains(",0.975,"));
}

}  // namespace mpr::match
