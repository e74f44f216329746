// The import and export paths under an embedding app's comma-decimal locale: every number
// read and written by libmap is the files' own ('.' decimal point, no digit grouping), whatever
// LC_NUMERIC and the C++ global locale are.
#include <clocale>
#include <cmath>
#include <cstdio>
#include <cstdlib>

#include "common/test_support.h"
#include "map/import/nmea_test_util.h"
#include "mpr/map/core/file_util.h"
#include "mpr/map/core/text_format.h"
#include "mpr/map/import/gnss_log.h"
#include "mpr/map/import/ground_truth.h"
#include "mpr/map/import/import.h"

using namespace mpr::map;
using namespace mpr::test;  // CommaDecimalLocale, TempDir, WriteText

namespace {

std::string ReadText(const std::string& path) {
  Result<std::string> s = ReadFileToString(path);
  REQUIRE(s.ok());
  return *s;
}

}  // namespace

TEST_CASE("numbers read and written by the importers ignore a comma-decimal locale", "[locale]") {
  TempDir dir;
  CommaDecimalLocale comma;
  if (!comma.active()) return;
  // The locale is in effect: the C library itself now reads "59.33" as 59 and writes commas.
  char* end = nullptr;
  CHECK(std::strtod("59.33", &end) == 59.0);
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.2f", 0.5);
  CHECK(std::string(buf) == "0,50");

  SECTION("StrtodC, Num and FixedNum") {
    const char* text = "59.33x";
    CHECK(StrtodC(text, &end) == 59.33);
    CHECK(end == text + 5);
    CHECK(StrtodC(" -1e-3", nullptr) == -1e-3);
    CHECK(Num(0.16) == "0.16");
    CHECK(FixedNum(1234.5, 2) == "1234.50");
  }

  SECTION("a traversal manifest round-trips") {
    Traversal t;
    t.name = "walk";
    TraversalFrame f;
    f.id = "f0";
    f.timestamp_s = 1600000000.25;
    f.color_path = dir.File("0.png");
    f.fix.lat_deg = -27.4772;
    f.fix.lon_deg = 153.0281;
    f.fix.alt_m = 12.5;
    f.fix.accuracy_m = 3.25;
    t.frames.push_back(f);
    WriteText(f.color_path, "");
    REQUIRE(WriteManifest(t, dir.File("walk.csv")).ok());
    const std::string text = ReadText(dir.File("walk.csv"));
    CHECK_THAT(text, Catch::Contains("f0,1600000000.25,0.png,") &&
                         Catch::Contains(",-27.4772,153.0281,12.5,3.25"));
    LoadOptions o;
    o.check_images = false;
    Result<Traversal> back = ReadManifest(dir.File("walk.csv"), o);
    REQUIRE(back.ok());
    REQUIRE(back->frames.size() == 1);
    CHECK(back->frames[0].timestamp_s == f.timestamp_s);
    CHECK(back->frames[0].fix.lat_deg == f.fix.lat_deg);
    CHECK(back->frames[0].fix.lon_deg == f.fix.lon_deg);
    CHECK(back->frames[0].fix.alt_m == f.fix.alt_m);
    CHECK(back->frames[0].fix.accuracy_m == f.fix.accuracy_m);
  }

  SECTION("GNSS logs: CSV, NMEA, GPX and ISO 8601 fractions") {
    WriteText(dir.File("track.csv"),
              "utc_unix_s,lat,lon,alt_m,speed_mps\n"
              "1600000000.5,48.1960243,11.6194530,500.25,1.5\n"
              "1600000001.5,48.1960343,11.6194630,500.75,1.5\n");
    Result<GnssLog> csv = ReadCsvLog(dir.File("track.csv"));
    REQUIRE(csv.ok());
    REQUIRE(csv->points.size() == 2);
    CHECK(csv->points[0].utc_unix_s == 1600000000.5);
    CHECK(csv->points[0].fix.lat_deg == 48.1960243);
    CHECK(csv->points[1].fix.alt_m == 500.75);

    std::string nmea;
    for (int s = 0; s < 2; ++s) {
      const std::string t = "12000" + std::to_string(s) + ".50";
      nmea +=
          Checksummed("GPRMC," + t + ",A,4811.7614623,N,01137.1671785,E,0.5,0.0,070220,,,A") +
          "\n" +
          Checksummed("GPGGA," + t + ",4811.7614623,N,01137.1671785,E,1,05,1.0,500.5,M,47.5,M,,") +
          "\n";
    }
    WriteText(dir.File("walk.nmea"), nmea);
    Result<GnssLog> gps = ReadNmeaLog(dir.File("walk.nmea"));
    REQUIRE(gps.ok());
    REQUIRE(gps->points.size() == 2);
    CHECK(FormatIso8601Utc(gps->points[0].utc_unix_s) == "2020-02-07T12:00:00.500Z");
    CHECK(std::fabs(gps->points[0].fix.lat_deg - (48 + 11.7614623 / 60)) < 1e-12);
    CHECK(gps->points[0].fix.alt_m == 548.0);  // 500.5 above the geoid + 47.5 separation

    WriteText(dir.File("walk.gpx"),
              "<?xml version=\"1.0\"?>\n<gpx version=\"1.1\" creator=\"t\" "
              "xmlns=\"http://www.topografix.com/GPX/1/1\"><trk><trkseg>\n"
              "<trkpt lat=\"-27.4772\" lon=\"153.0281\"><ele>12.5</ele>"
              "<time>2020-10-07T12:46:37.7Z</time></trkpt>\n"
              "<trkpt lat=\"-27.4773\" lon=\"153.0282\"><ele>13.5</ele>"
              "<time>2020-10-07T12:46:38.7Z</time></trkpt>\n"
              "</trkseg></trk></gpx>\n");
    Result<GnssLog> gpx = ReadGpxLog(dir.File("walk.gpx"));
    REQUIRE(gpx.ok());
    REQUIRE(gpx->points.size() == 2);
    CHECK(gpx->points[0].fix.lat_deg == -27.4772);
    CHECK(gpx->points[0].fix.alt_m == 12.5);
    CHECK(FormatIso8601Utc(gpx->points[0].utc_unix_s) == "2020-10-07T12:46:37.700Z");
  }

  SECTION("ground truth is written without digit grouping") {
    GroundTruth gt;
    gt.true_db.assign(1235, {});
    gt.true_db[1234] = {1234, 1235};
    REQUIRE(WriteGroundTruth(gt, dir.File("gt.csv")).ok());
    CHECK_THAT(ReadText(dir.File("gt.csv")), Catch::EndsWith("\n1234,1234 1235\n"));
    Result<GroundTruth> back = ReadGroundTruth(dir.File("gt.csv"));
    REQUIRE(back.ok());
    CHECK(back->true_db == gt.true_db);
  }
}
