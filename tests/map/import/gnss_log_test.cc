// GNSS log readers (GPX, NMEA, our CSV, gpsbabel) against the real logs of
// datasets/gnss_tracks, whose track.csv / track_nmea_gga.csv were decoded independently; plus
// the incremental NMEA parser, time interpolation and bad input.
#include "mpr/map/import/gnss_log.h"

#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>

#include "common/test_support.h"
#include "map/import/nmea_test_util.h"

using namespace mpr::map;
using namespace mpr::test;  // DatasetPath, HaveDataset, TempDir, WriteText

namespace {

// A reference CSV read with plain stream parsing (independent of the library's CSV reader):
// header names -> column values per row; an empty field is NaN.
struct RefTable {
  std::vector<std::string> names;
  std::vector<std::vector<double>> rows;
  int Col(const std::string& n) const {
    for (size_t i = 0; i < names.size(); ++i) {
      if (names[i] == n) return static_cast<int>(i);
    }
    FAIL("no column " << n);
    return -1;
  }
};

RefTable ReadRef(const std::string& path) {
  std::ifstream in(path);
  REQUIRE(in.good());
  RefTable t;
  std::string line;
  std::getline(in, line);
  if (!line.empty() && line.back() == '\r') line.pop_back();
  std::stringstream hs(line);
  for (std::string f; std::getline(hs, f, ',');) t.names.push_back(f);
  while (std::getline(in, line)) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    std::vector<double> row;
    std::stringstream ls(line);
    for (std::string f; std::getline(ls, f, ',');) row.push_back(f.empty() ? kNaN : std::stod(f));
    while (row.size() < t.names.size()) row.push_back(kNaN);  // trailing empty fields
    t.rows.push_back(row);
  }
  return t;
}

// The documented rule: a point not later than the previous kept one is dropped.
RefTable DropNonIncreasing(const RefTable& t) {
  RefTable out;
  out.names = t.names;
  const int tc = t.Col("utc_unix_s");
  for (const auto& r : t.rows) {
    if (!out.rows.empty() && !(r[tc] > out.rows.back()[tc])) continue;
    out.rows.push_back(r);
  }
  return out;
}

// Compares a log with a reference track: same count, and per point time, lat/lon (to the
// reference's decimals) and, where the reference has one and alt_tol_m >= 0, altitude.
void CompareWithTrack(const GnssLog& log, const RefTable& ref, double latlon_tol_deg,
                      double alt_tol_m) {
  REQUIRE(log.points.size() == ref.rows.size());
  const int tc = ref.Col("utc_unix_s"), la = ref.Col("lat"), lo = ref.Col("lon");
  int ac = -1;
  for (size_t i = 0; i < ref.names.size(); ++i) {
    if (ref.names[i] == "alt_m" || ref.names[i] == "alt_msl_m") ac = static_cast<int>(i);
  }
  size_t alts = 0;
  for (size_t i = 0; i < ref.rows.size(); ++i) {
    const GnssLogPoint& p = log.points[i];
    INFO("point " << i << " of " << log.source);
    REQUIRE(std::abs(p.utc_unix_s - ref.rows[i][tc]) < 1e-3);
    REQUIRE(std::abs(p.fix.lat_deg - ref.rows[i][la]) <= latlon_tol_deg);
    REQUIRE(std::abs(p.fix.lon_deg - ref.rows[i][lo]) <= latlon_tol_deg);
    if (alt_tol_m >= 0 && ac >= 0 && std::isfinite(ref.rows[i][ac])) {
      REQUIRE(std::abs(p.fix.alt_m - ref.rows[i][ac]) <= alt_tol_m);
      ++alts;
    }
  }
  INFO(alts << " altitudes compared");
}

}  // namespace

TEST_CASE("GPX logs read with pugixml match their decoded tracks", "[gnss_log][dataset]") {
  for (const char* dir :
       {"gpx_cerknica_lake/cerknicko-jezero.gpx", "gpx_visnjan_car/around-visnjan-with-car.gpx"}) {
    const std::string rel = std::string("gnss_tracks/") + dir;
    if (!HaveDataset(rel)) return;
    const std::string folder = rel.substr(0, rel.rfind('/'));
    Result<GnssLog> log = ReadGnssLog(DatasetPath(rel));  // auto-detected
    REQUIRE(log.ok());
    CHECK(log->format == "gpx");
    CompareWithTrack(*log, DropNonIncreasing(ReadRef(DatasetPath(folder + "/track.csv"))), 1e-7,
                     0.0);
    // <ele> is read (track.csv leaves altitude empty for these two logs).
    CHECK(std::isfinite(log->points.front().fix.alt_m));
  }
}

TEST_CASE("FIT logs through gpsbabel match their decoded tracks", "[gnss_log][dataset]") {
  struct Case {
    const char* file;
    size_t dropped;  // samples with the same second as the one before (FIT sub-second)
  };
  for (const Case& c :
       {Case{"fit_garmin_edge500_ride_out_and_back/sample-activity.fit", 3},
        Case{"fit_garmin_edge810_bike_laps/Edge810-Vector-2013-08-16-15-35-10.fit", 0},
        Case{"fit_garmin_fenix2_run_lake_loops/activity-small-fenix2-run.fit", 0},
        Case{"fit_garmin_fr110_run/2013-02-06-12-11-14.fit", 7},
        Case{"fit_wahoo_elemnt_ride_shanghai/2019-02-17-062644-ELEMNT-297E-195-0.fit", 0}}) {
    const std::string rel = std::string("gnss_tracks/") + c.file;
    if (!HaveDataset(rel)) return;
    const std::string folder = rel.substr(0, rel.rfind('/'));
    Result<GnssLog> log = ReadGnssLog(DatasetPath(rel));  // .fit -> gpsbabel garmin_fit
    INFO(c.file);
    REQUIRE(log.ok());
    CHECK(log->format == "gpsbabel:garmin_fit");
    const RefTable ref = ReadRef(DatasetPath(folder + "/track.csv"));
    const RefTable kept = DropNonIncreasing(ref);
    CHECK(ref.rows.size() - kept.rows.size() == c.dropped);
    CHECK(log->skipped == static_cast<int64_t>(c.dropped));
    // track.csv has 7 decimals (half a unit: 5e-8 deg) and altitude to 0.1 m.
    CompareWithTrack(*log, kept, 5.1e-8, 0.051);
  }
}

TEST_CASE("our CSV reader reads track.csv exactly", "[gnss_log][dataset]") {
  const std::string rel = "gnss_tracks/fit_garmin_fenix2_run_lake_loops/track.csv";
  if (!HaveDataset(rel)) return;
  Result<GnssLog> log = ReadGnssLog(DatasetPath(rel));
  REQUIRE(log.ok());
  CHECK(log->format == "csv");
  CompareWithTrack(*log, ReadRef(DatasetPath(rel)), 0.0, 0.0);
  CHECK(std::isnan(log->points[0].fix.accuracy_m));  // no HDOP, no accuracy: none invented
}

TEST_CASE("a u-blox receiver's CSV log (comma2k19) reads with its millisecond UTC column",
          "[gnss_log][dataset]") {
  // t_boot_s (seconds since the receiver booted) is no time of day and is ignored; utc_ms is
  // UTC in milliseconds. The reference is the file itself, decoded here independently.
  const std::string rel = "gnss_tracks/comma2k19_example_1min_highway/live_gnss_ublox.csv";
  if (!HaveDataset(rel)) return;
  Result<GnssLog> log = ReadGnssLog(DatasetPath(rel));  // auto-detected
  INFO(log.status().ToString());
  REQUIRE(log.ok());
  CHECK(log->format == "csv");
  RefTable ref = ReadRef(DatasetPath(rel));
  const int ms = ref.Col("utc_ms");
  ref.names[static_cast<size_t>(ms)] = "utc_unix_s";
  for (auto& row : ref.rows) row[static_cast<size_t>(ms)] /= 1000.0;
  REQUIRE(ref.rows.size() == 579);
  CompareWithTrack(*log, DropNonIncreasing(ref), 0.0, 0.0);
  CHECK(log->points.front().utc_unix_s == Approx(1533226488.299).margin(1e-6));
  CHECK(log->end_s() - log->start_s() == Approx(59.7).margin(1e-6));  // 10 Hz for a minute
}

TEST_CASE("NMEA log (Septentrio, 4Seasons) matches its GGA decoding", "[gnss_log][dataset]") {
  const std::string rel = "gnss_tracks/4seasons_2020-10-07_14-47-51/septentrio.nmea";
  if (!HaveDataset(rel)) return;
  Result<GnssLog> log = ReadGnssLog(DatasetPath(rel));
  REQUIRE(log.ok());
  CHECK(log->format == "nmea");
  const RefTable ref =
      ReadRef(DatasetPath("gnss_tracks/4seasons_2020-10-07_14-47-51/track_nmea_gga.csv"));
  // The file's first line is a cut-off sentence (malformed) and its first GGA comes before any
  // RMC date (skipped); every other epoch is one fix.
  CompareWithTrack(*log, ref, 1e-9, -1);  // altitude checked below (ellipsoidal here)
  const int alt = ref.Col("alt_msl_m"), sep = ref.Col("geoid_sep_m"), hdop = ref.Col("hdop"),
            q = ref.Col("fix_quality");
  for (size_t i = 0; i < ref.rows.size(); ++i) {
    const GnssLogPoint& p = log->points[i];
    REQUIRE(std::abs(p.fix.alt_m - (ref.rows[i][alt] + ref.rows[i][sep])) < 1e-9);
    REQUIRE(p.hdop == ref.rows[i][hdop]);
    REQUIRE(p.fix_quality == static_cast<int>(ref.rows[i][q]));
    // Septentrio writes GST: accuracy from the lat/lon sigmas (sub-metre here), not HDOP * 5.
    REQUIRE(p.fix.accuracy_m > 0);
    REQUIRE(p.fix.accuracy_m < p.hdop * 5.0);
  }
  CHECK(log->details.find("1 malformed") != std::string::npos);
  CHECK(log->details.find("1 epoch(s) before any date") != std::string::npos);
}

TEST_CASE("NmeaParser: incremental, checksums, talkers, void fixes, dates", "[gnss_log]") {
  NmeaParser parser;
  std::vector<GnssLogPoint> out;
  // GGA before any RMC: no date yet.
  parser.FeedLine(
      Checksummed("GPGGA,235958.00,4811.7614623,N,01137.1671785,E,1,05,2.0,500.0,M,47.5,M,,"), &out,
      1);
  CHECK(out.empty());
  parser.FeedLine(
      Checksummed("GNRMC,235959.00,A,4811.7613024,N,01137.1665137,E,1.0,90.0,311220,,,A"), &out, 2);
  CHECK(out.empty());  // the 23:59:58 epoch completed, but had no date
  CHECK(parser.counts().no_date == 1);
  // A bad checksum and a missing one are skipped and counted.
  std::string bad = Checksummed("GPGGA,235959.50,4811.7,N,01137.1,E,1,05,2.0,500.0,M,47.5,M,,");
  bad[bad.size() - 1] = bad[bad.size() - 1] == '0' ? '1' : '0';
  parser.FeedLine(bad, &out, 3);
  parser.FeedLine("$GPGGA,235959.60,4811.7,N,01137.1,E,1,05,2.0,500.0,M,47.5,M,,", &out, 4);
  CHECK(parser.counts().bad_checksum == 1);
  CHECK(parser.counts().no_checksum == 1);
  REQUIRE(out.empty());
  // Next epoch (after midnight, no RMC): the 23:59:59 RMC epoch is emitted; date rolls over.
  parser.FeedLine(
      Checksummed("GLGGA,000000.00,4811.7613024,S,01137.1665137,W,2,05,1.5,500.0,M,47.5,M,,") +
          "\r\n",
      &out, 5);
  REQUIRE(out.size() == 1);
  CHECK(FormatIso8601Utc(out[0].utc_unix_s) == "2020-12-31T23:59:59.000Z");
  CHECK(out[0].fix.lat_deg == Approx(48 + 11.7613024 / 60).epsilon(1e-12));
  CHECK(std::isnan(out[0].fix.accuracy_m));  // RMC has no HDOP
  // A talker we do not take, a void RMC epoch, and an other sentence.
  parser.FeedLine(Checksummed("INGGA,000001.00,4811.7,N,01137.1,E,1,05,2.0,500.0,M,47.5,M,,"), &out,
                  6);
  parser.FeedLine(Checksummed("GPRMC,000002.00,V,,,,,,,010121,,,N"), &out, 7);
  parser.FeedLine(Checksummed("GPGSV,3,1,11,03,03,111,00,04,15,270,00,06,01,010,00,13,06,292,00"),
                  &out, 8);
  parser.FeedLine(
      Checksummed("GAGGA,000003.00,4811.7613024,N,01137.1665137,E,1,05,2.0,500.0,M,47.5,M,,"), &out,
      9);
  parser.Flush(&out);
  REQUIRE(out.size() == 3);
  CHECK(FormatIso8601Utc(out[1].utc_unix_s) == "2021-01-01T00:00:00.000Z");
  CHECK(out[1].fix.lat_deg < 0);
  CHECK(out[1].fix.lon_deg < 0);
  CHECK(out[1].fix.alt_m == Approx(547.5));
  CHECK(out[1].fix.accuracy_m == Approx(1.5 * 5.0));  // HDOP * uere_m
  CHECK(out[1].fix_quality == 2);
  CHECK(FormatIso8601Utc(out[2].utc_unix_s) == "2021-01-01T00:00:03.000Z");
  const NmeaCounts& c = parser.counts();
  CHECK(c.other_talker == 1);
  CHECK(c.void_fix == 1);
  CHECK(c.other_sentence == 1);
  CHECK(c.fixes == 3);
  // Positions the receiver did not measure: GGA quality 6 (dead reckoning), 7 (manual), 8
  // (simulator), RMC mode E/M/S/N; GGA 5 (RTK float) and RMC mode D (differential) are fixes.
  NmeaParser more(NmeaParserOptions{});
  std::vector<GnssLogPoint> got;
  int line = 0;
  for (const std::string& body :
       {std::string("GPRMC,120000.00,A,4811.7613024,N,01137.1665137,E,1.0,90.0,010121,,,A"),
        std::string("GPGGA,120001.00,4811.7613024,N,01137.1665137,E,6,05,2.0,500.0,M,47.5,M,,"),
        std::string("GPGGA,120002.00,4811.7613024,N,01137.1665137,E,7,05,2.0,500.0,M,47.5,M,,"),
        std::string("GPGGA,120003.00,4811.7613024,N,01137.1665137,E,8,05,2.0,500.0,M,47.5,M,,"),
        std::string("GPRMC,120004.00,A,4811.7613024,N,01137.1665137,E,1.0,90.0,010121,,,E"),
        std::string("GPRMC,120005.00,A,4811.7613024,N,01137.1665137,E,1.0,90.0,010121,,,S"),
        std::string("GPRMC,120006.00,A,4811.7613024,N,01137.1665137,E,1.0,90.0,010121,,,D"),
        std::string("GPGGA,120007.00,4811.7613024,N,01137.1665137,E,5,05,2.0,500.0,M,47.5,M,,"),
        std::string("GPGGA,120008.00,4811.7613024,N,01137.1665137,E,9,05,2.0,500.0,M,47.5,M,,")}) {
    more.FeedLine(Checksummed(body), &got, ++line);
  }
  more.Flush(&got);
  CHECK(more.counts().void_fix == 5);
  REQUIRE(got.size() == 4);  // Quality 9 (SBAS on some receivers) is a measured fix.
  CHECK(got[3].fix_quality == 9);
  CHECK(FormatIso8601Utc(got[0].utc_unix_s) == "2021-01-01T12:00:00.000Z");
  CHECK(FormatIso8601Utc(got[1].utc_unix_s) == "2021-01-01T12:00:06.000Z");
  CHECK(FormatIso8601Utc(got[2].utc_unix_s) == "2021-01-01T12:00:07.000Z");
  CHECK(got[2].fix_quality == 5);
  // Skipped lines are kept as warnings (epochs skipped for no date / void are only counted).
  REQUIRE(parser.warnings().size() == 3);
  CHECK(parser.warnings()[0].rfind("line 3: bad checksum", 0) == 0);
  CHECK(parser.warnings()[1] == "line 4: no checksum ('*hh')");
  CHECK(parser.warnings()[2] == "line 6: talker IN is not GP/GN/GL/GA/GB/BD/GQ");
}

TEST_CASE("NmeaParser: a log skips a fix whose time steps back, a live stream keeps it",
          "[gnss_log]") {
  const std::string gga[] = {
      Checksummed("GPGGA,120000.00,4811.7614623,N,01137.1671785,E,1,05,2.0,500.0,M,47.5,M,,"),
      Checksummed("GPGGA,120001.00,4811.7615000,N,01137.1672000,E,1,05,2.0,500.0,M,47.5,M,,"),
      Checksummed("GPGGA,115900.00,4811.7616000,N,01137.1673000,E,1,05,2.0,500.0,M,47.5,M,,"),
      Checksummed("GPGGA,115901.00,4811.7617000,N,01137.1674000,E,1,05,2.0,500.0,M,47.5,M,,")};
  for (const bool live : {false, true}) {
    INFO("live " << live);
    NmeaParserOptions o;
    o.date = "2024-06-01";  // GGA alone carries no date (a live source uses the clock's)
    o.live = live;
    NmeaParser parser(o);
    std::vector<GnssLogPoint> out;
    int64_t line = 0;
    for (const std::string& s : gga) parser.FeedLine(s, &out, ++line);
    parser.Flush(&out);
    // The same epoch again after a Flush (a live caller's quiet line): skipped either way.
    parser.FeedLine(gga[3], &out, ++line);
    parser.Flush(&out);
    if (!live) {
      // A log: 11:59:00 and 11:59:01 are not after 12:00:01.
      CHECK(out.size() == 2);
      CHECK(parser.counts().backwards == 3);
    } else {
      // A live receiver that restarted: the new times are kept (in order from there on).
      REQUIRE(out.size() == 4);
      CHECK(parser.counts().stepped_back == 1);
      CHECK(parser.counts().backwards == 1);
      CHECK(out[3].utc_unix_s - out[2].utc_unix_s == Approx(1.0));
      REQUIRE_FALSE(parser.warnings().empty());
      CHECK_THAT(parser.warnings().back(), Catch::Contains("UTC time stepped back from "
                                                           "2024-06-01T12:00:01"));
      CHECK_THAT(parser.counts().ToString(), Catch::Contains("1 epoch(s) kept after the UTC time "
                                                             "stepped back"));
    }
  }
}

TEST_CASE("NMEA: GGA-only logs need a date, nothing usable is an error", "[gnss_log]") {
  TempDir dir;
  std::string gga;
  for (int s = 0; s < 3; ++s) {
    gga += Checksummed("GPGGA,12000" + std::to_string(s) +
                       ".0,4811.76,N,01137.16,E,1,05,1.0,500.0,M,47.5,M,,") +
           "\n";
  }
  WriteText(dir.File("gga.nmea"), gga);
  Result<GnssLog> none = ReadNmeaLog(dir.File("gga.nmea"));
  REQUIRE_FALSE(none.ok());
  CHECK(none.status().message().find("no RMC date") != std::string::npos);
  GnssLogOptions o;
  o.nmea_date = "2024-02-29";
  Result<GnssLog> dated = ReadNmeaLog(dir.File("gga.nmea"), o);
  REQUIRE(dated.ok());
  REQUIRE(dated->points.size() == 3);
  CHECK(FormatIso8601Utc(dated->points[0].utc_unix_s) == "2024-02-29T12:00:00.000Z");
  // Every checksum wrong: the error names the file and the counts.
  std::string all_bad = gga;
  for (size_t p = all_bad.find('*'); p != std::string::npos; p = all_bad.find('*', p + 1)) {
    all_bad[p + 1] = all_bad[p + 1] == 'F' ? '0' : 'F';
  }
  WriteText(dir.File("bad.nmea"), all_bad);
  Result<GnssLog> bad = ReadNmeaLog(dir.File("bad.nmea"), o);
  REQUIRE_FALSE(bad.ok());
  CHECK(bad.status().message().find(
            "bad.nmea: no usable fix (0 fixes from 3 lines; skipped: 3 bad checksum)") !=
        std::string::npos);
  o.nmea_date = "2023-02-29";
  CHECK_FALSE(o.Validate().ok());
}

TEST_CASE("GPX: errors name the element, no track points is an error", "[gnss_log]") {
  TempDir dir;
  const std::string head =
      "<?xml version=\"1.0\"?>\n<gpx version=\"1.1\" "
      "xmlns=\"http://www.topografix.com/GPX/1/1\">\n";
  WriteText(dir.File("wpt.gpx"), head + "<wpt lat=\"1\" lon=\"2\"/>\n</gpx>\n");
  Result<GnssLog> r = ReadGpxLog(dir.File("wpt.gpx"));
  REQUIRE_FALSE(r.ok());
  CHECK(r.status().message().find("wpt.gpx: GPX has no track points") != std::string::npos);
  CHECK(r.status().message().find("1 waypoint(s)") != std::string::npos);
  WriteText(
      dir.File("lat.gpx"),
      head +
          "<trk><trkseg>\n<trkpt lat=\"1\" lon=\"2\"><time>2020-01-01T00:00:00Z</time></trkpt>\n"
          "<trkpt lat=\"north\" lon=\"2\"/>\n</trkseg></trk></gpx>\n");
  r = ReadGpxLog(dir.File("lat.gpx"));
  REQUIRE_FALSE(r.ok());
  INFO(r.status().message());
  CHECK(r.status().message().find(
            "lat.gpx:5: trk[1]/trkseg[1]/trkpt[2]: lat 'north' is not a number") !=
        std::string::npos);
  // A child's value is named at the child's own line, not its track point's.
  WriteText(dir.File("time.gpx"), head +
                                      "<trk><trkseg>\n<trkpt lat=\"1\" lon=\"2\">\n<ele>3</ele>\n"
                                      "<time>yesterday</time></trkpt>\n</trkseg></trk></gpx>\n");
  r = ReadGpxLog(dir.File("time.gpx"));
  REQUIRE_FALSE(r.ok());
  INFO(r.status().message());
  CHECK(r.status().message().find(
            "time.gpx:6: trk[1]/trkseg[1]/trkpt[1]/time: 'yesterday' is not an ISO 8601 time") !=
        std::string::npos);
  WriteText(dir.File("broken.gpx"),
            head + "<trk><trkseg>\n<trkpt lat=\"1\" lon=\"2\">\n</trk></gpx>\n");
  r = ReadGnssLog(dir.File("broken.gpx"));
  REQUIRE_FALSE(r.ok());
  CHECK(r.status().message().find("broken.gpx:5: not well-formed XML") != std::string::npos);
  // hdop -> accuracy; fix none skipped; a point without time skipped; 1.0 namespace; offsets.
  WriteText(
      dir.File("ok.gpx"),
      "<gpx version=\"1.0\" xmlns=\"http://www.topografix.com/GPX/1/0\"><trk><trkseg>"
      "<trkpt lat=\"45.5\" lon=\"13.5\"><ele>100</ele><geoidheight>47</geoidheight>"
      "<time>2020-12-18T07:15:50+01:00</time><hdop>1.2</hdop><fix>3d</fix></trkpt>"
      "<trkpt lat=\"45.6\" lon=\"13.6\"><time>2020-12-18T06:15:51Z</time><fix>none</fix></trkpt>"
      "<trkpt lat=\"45.6\" lon=\"13.6\"></trkpt>"
      "<trkpt lat=\"45.7\" lon=\"13.7\"><time>2020-12-18T06:15:52.5Z</time></trkpt>"
      "</trkseg></trk></gpx>");
  r = ReadGnssLog(dir.File("ok.gpx"));
  REQUIRE(r.ok());
  REQUIRE(r->points.size() == 2);
  CHECK(FormatIso8601Utc(r->points[0].utc_unix_s) == "2020-12-18T06:15:50.000Z");
  CHECK(r->points[0].fix.alt_m == 147);
  CHECK(r->points[0].fix.accuracy_m == Approx(6.0));
  CHECK(r->points[0].fix_quality == 1);
  CHECK(r->points[1].utc_unix_s - r->points[0].utc_unix_s == Approx(2.5));
  CHECK(std::isnan(r->points[1].fix.accuracy_m));
  CHECK(r->skipped == 2);
}

namespace {

// A GPX track point at `t` seconds after 2020-01-01T00:00:00Z, `east_m` east of 59.9 N 10.7 E.
std::string Trkpt(int t, double east_m) {
  char when[32];
  std::snprintf(when, sizeof(when), "2020-01-01T%02d:%02d:%02dZ", t / 3600, t / 60 % 60, t % 60);
  char line[160];
  std::snprintf(line, sizeof(line), "<trkpt lat=\"59.9\" lon=\"%.8f\"><time>%s</time></trkpt>\n",
                10.7 + east_m / 55800.0, when);  // about 55.8 km per degree of longitude there
  return line;
}

std::string Gpx(const std::vector<std::vector<std::string>>& tracks) {
  std::string s =
      "<?xml version=\"1.0\"?>\n<gpx version=\"1.1\" creator=\"t\" "
      "xmlns=\"http://www.topografix.com/GPX/1/1\">\n";
  for (const auto& points : tracks) {
    s += "<trk><trkseg>\n";
    for (const std::string& p : points) s += p;
    s += "</trkseg></trk>\n";
  }
  return s + "</gpx>\n";
}

bool AnyWarning(const GnssLog& log, const std::string& text) {
  for (const std::string& w : log.warnings) {
    if (w.find(text) != std::string::npos) return true;
  }
  return false;
}

}  // namespace

TEST_CASE("GPX: tracks listed newest first are read in time order", "[gnss_log]") {
  TempDir dir;
  std::vector<std::string> first, second;
  for (int t = 0; t < 20; ++t) first.push_back(Trkpt(t, 1.4 * t));
  for (int t = 30; t < 50; ++t) second.push_back(Trkpt(t, 1.4 * t));
  WriteText(dir.File("old_first.gpx"), Gpx({first, second}));
  WriteText(dir.File("new_first.gpx"), Gpx({second, first}));
  Result<GnssLog> a = ReadGnssLog(dir.File("old_first.gpx"));
  Result<GnssLog> b = ReadGnssLog(dir.File("new_first.gpx"));
  REQUIRE(a.ok());
  REQUIRE(b.ok());
  REQUIRE(a->points.size() == 40);
  REQUIRE(b->points.size() == 40);  // before: the older track's 20 points were dropped
  for (size_t i = 0; i < 40; ++i) CHECK(a->points[i].utc_unix_s == b->points[i].utc_unix_s);
  CHECK(b->skipped == 0);
  CHECK(AnyWarning(*b, "not listed in time order"));
  CHECK_FALSE(AnyWarning(*a, "not listed in time order"));

  // Points that go back in time within a segment, for most of the log: not a log in time order.
  std::vector<std::string> backwards;
  for (int t = 20; t > 0; --t) backwards.push_back(Trkpt(t, 1.4 * t));
  WriteText(dir.File("backwards.gpx"), Gpx({backwards}));
  Result<GnssLog> c = ReadGnssLog(dir.File("backwards.gpx"));
  REQUIRE_FALSE(c.ok());
  CHECK_THAT(c.status().message(),
             Catch::Contains("backwards.gpx: 19 of 20 points are earlier than the point "
                             "before them, so the log is not in time order (the first: point at "
                             "2020-01-01T00:00:19.000Z is earlier than the one before it "
                             "(2020-01-01T00:00:20.000Z))"));

  // One point whose clock jumped hours ahead, in the middle of a log in order: that point
  // alone is skipped (compared with it, every later point would look earlier).
  std::vector<std::string> jumped;
  for (int t = 0; t < 20; ++t) jumped.push_back(Trkpt(t == 7 ? 20000 : t, 1.4 * t));
  WriteText(dir.File("jumped.gpx"), Gpx({jumped}));
  Result<GnssLog> j = ReadGnssLog(dir.File("jumped.gpx"));
  INFO(j.status().ToString());
  REQUIRE(j.ok());
  CHECK(j->points.size() == 19);
  CHECK(AnyWarning(*j, "a time glitch, skipped"));
  CHECK(j->skipped == 1);
  CHECK_THAT(j->details, Catch::Contains("1 time glitch point(s) skipped"));
  for (size_t i = 1; i < j->points.size(); ++i) {
    CHECK(j->points[i].utc_unix_s > j->points[i - 1].utc_unix_s);
  }
  // The same at the log's first point.
  jumped[7] = Trkpt(7, 1.4 * 7);
  jumped[0] = Trkpt(20000, 0.0);
  WriteText(dir.File("jumped0.gpx"), Gpx({jumped}));
  Result<GnssLog> j0 = ReadGnssLog(dir.File("jumped0.gpx"));
  REQUIRE(j0.ok());
  CHECK(j0->points.size() == 19);

  // A 5 Hz logger writing whole seconds repeats each time 5 times: in time order, its repeats
  // are dropped (not refused as out of order).
  std::string csv = "utc_unix_s,lat,lon\n";
  for (int k = 0; k < 30; ++k) {
    csv += std::to_string(1577836800 + k / 5) + ",59.9," + std::to_string(10.7 + 1e-6 * k) + "\n";
  }
  WriteText(dir.File("repeats.csv"), csv);
  Result<GnssLog> r = ReadGnssLog(dir.File("repeats.csv"));
  REQUIRE(r.ok());
  CHECK(r->points.size() == 6);
  CHECK(AnyWarning(*r, "repeats the time of the one before it"));
}

TEST_CASE("GNSS logs: a single glitch point is dropped, a jump that stays is kept", "[gnss_log]") {
  TempDir dir;
  // A walk at 1.4 m/s, one point per second; brute force: which points need more than
  // max_speed_mps (+ slack) from both neighbours while the neighbours agree.
  auto walk = [](int n) {
    std::vector<std::string> pts;
    for (int t = 0; t < n; ++t) pts.push_back(Trkpt(t, 1.4 * t));
    return pts;
  };
  std::vector<std::string> spike = walk(30);
  spike[10] = Trkpt(10, 5000);  // 5 km off for one epoch
  spike[0] = Trkpt(0, -3000);   // the first point off
  spike[29] = Trkpt(29, 9000);  // the last point off
  WriteText(dir.File("spike.gpx"), Gpx({spike}));
  Result<GnssLog> log = ReadGnssLog(dir.File("spike.gpx"));
  REQUIRE(log.ok());
  REQUIRE(log->points.size() == 27);
  for (const GnssLogPoint& p : log->points) {
    CHECK(p.utc_unix_s != log->points.front().utc_unix_s - 1);
    const double t = p.utc_unix_s - log->points.front().utc_unix_s + 1;  // first kept: t = 1
    CHECK(t != 10);
    CHECK(std::abs((p.fix.lon_deg - 10.7) * 55800.0 - 1.4 * t) < 1e-3);
  }
  CHECK(log->skipped == 3);
  CHECK_THAT(log->details, Catch::Contains("3 glitch point(s) skipped"));
  CHECK(AnyWarning(
      *log, "point at 2020-01-01T00:00:10.000Z (59.9000000, 10.7896057) would need 5002 m/s"));
  CHECK(AnyWarning(*log, "a glitch, skipped"));

  // Bursts of a far-off position (50 km west, the same place each time, so the burst's points
  // agree with each other): two in a row in the middle, two before the receiver locks, one at
  // t = 0 and t = 2 around a good point, three at the end, four in the middle: every burst
  // point dropped, every walk point kept.
  auto far = [](int t) { return Trkpt(t, -50000); };
  for (const std::vector<int>& bad :
       std::vector<std::vector<int>>{{3, 4}, {0, 1}, {0, 2}, {27, 28, 29}, {10, 11, 12, 13}}) {
    std::vector<std::string> burst = walk(30);
    for (int t : bad) burst[t] = far(t);
    WriteText(dir.File("burst.gpx"), Gpx({burst}));
    Result<GnssLog> b = ReadGnssLog(dir.File("burst.gpx"));
    REQUIRE(b.ok());
    INFO("burst at " << bad.front() << " .. " << bad.back());
    CHECK(b->points.size() == 30 - bad.size());
    for (const GnssLogPoint& p : b->points) CHECK(p.fix.lon_deg > 10.69);
    CHECK(b->skipped == static_cast<int64_t>(bad.size()));
  }
  // Fixes at exactly 0, 0 (a receiver's no-position placeholder) are dropped however long the
  // run: five before the lock, fifteen in the middle.
  auto zero = [](int t) {
    char when[32];
    std::snprintf(when, sizeof(when), "2020-01-01T00:00:%02dZ", t);
    return std::string("<trkpt lat=\"0\" lon=\"0\"><time>") + when + "</time></trkpt>\n";
  };
  std::vector<std::string> zeros = walk(50);
  for (int t = 0; t < 5; ++t) zeros[t] = zero(t);
  for (int t = 20; t < 35; ++t) zeros[t] = zero(t);
  WriteText(dir.File("zeros.gpx"), Gpx({zeros}));
  Result<GnssLog> z = ReadGnssLog(dir.File("zeros.gpx"));
  REQUIRE(z.ok());
  CHECK(z->points.size() == 30);
  CHECK_THAT(z->details, Catch::Contains("20 point(s) at 0, 0 skipped"));
  CHECK(AnyWarning(*z, "a receiver's no-position placeholder"));
  // A real jump held for the whole window, then one glitch just past it: the jump and the
  // points held at the new place are kept, only the glitch is dropped.
  std::vector<std::string> held = walk(60);
  for (int t = 31; t < 60; ++t) held[t] = Trkpt(t, 2200 + 1.4 * t);
  held[42] = Trkpt(42, -40000);
  WriteText(dir.File("held.gpx"), Gpx({held}));
  Result<GnssLog> h = ReadGnssLog(dir.File("held.gpx"));
  REQUIRE(h.ok());
  CHECK(h->points.size() == 59);
  CHECK_THAT(h->details, Catch::Contains("1 glitch point(s) skipped") &&
                             Catch::Contains("1 jump(s) faster than max_speed_mps kept"));
  // A placeholder at a real fix's whole second (a 5 Hz logger before its lock): the real fix
  // is kept, not taken for a repeat of the placeholder's time.
  std::string csv = "utc_unix_s,lat,lon\n1577836800,0,0\n";
  for (int k = 0; k < 10; ++k) {
    csv += std::to_string(1577836800 + k) + ",59.9," + std::to_string(10.7 + 2e-5 * k) + "\n";
  }
  WriteText(dir.File("lock.csv"), csv);
  Result<GnssLog> lk = ReadGnssLog(dir.File("lock.csv"));
  REQUIRE(lk.ok());
  CHECK(lk->points.size() == 10);
  CHECK(lk->points.front().utc_unix_s == 1577836800);
  // A sparse log (a train at 30 m/s, a fix every 12 s, longer than the 10 s window): one point
  // 5 km off in the middle and the first point 5 km off are glitches, not jumps.
  auto sparse = [](int k, double off_m) {
    const int t = 12 * k;
    char when[32];
    std::snprintf(when, sizeof(when), "2020-01-01T%02d:%02d:%02dZ", t / 3600, t / 60 % 60, t % 60);
    char line[160];
    std::snprintf(line, sizeof(line), "<trkpt lat=\"59.9\" lon=\"%.8f\"><time>%s</time></trkpt>\n",
                  10.7 + (360.0 * k + off_m) / 55800.0, when);
    return std::string(line);
  };
  std::vector<std::string> train;
  for (int k = 0; k < 20; ++k) train.push_back(sparse(k, k == 0 || k == 10 ? 5000 : 0));
  WriteText(dir.File("train.gpx"), Gpx({train}));
  Result<GnssLog> tr = ReadGnssLog(dir.File("train.gpx"));
  REQUIRE(tr.ok());
  CHECK(tr->points.size() == 18);
  CHECK_THAT(tr->details, Catch::Contains("2 glitch point(s) skipped"));
  CHECK_THAT(tr->details, !Catch::Contains("jump"));

  // A jump of 2 km that the walk stays at (a relocked receiver): kept, with a warning.
  std::vector<std::string> jump = walk(30);
  for (int t = 15; t < 30; ++t) jump[t] = Trkpt(t, 2000 + 1.4 * t);
  WriteText(dir.File("jump.gpx"), Gpx({jump}));
  Result<GnssLog> j = ReadGnssLog(dir.File("jump.gpx"));
  REQUIRE(j.ok());
  CHECK(j->points.size() == 30);
  CHECK(AnyWarning(*j, "the position jumps at 2020-01-01T00:00:15.000Z (2007 m/s"));
  CHECK_THAT(j->details, Catch::Contains("1 jump(s) faster than max_speed_mps kept"));

  // The limit is an option: a 3 m/s limit makes the 1.4 m/s walk clean still (the slack), and
  // a spike of 150 m in 1 s is kept under the default limit, dropped under 10 m/s.
  std::vector<std::string> small = walk(30);
  small[12] = Trkpt(12, 1.4 * 12 + 150);
  WriteText(dir.File("small.gpx"), Gpx({small}));
  GnssLogOptions o;
  CHECK(ReadGnssLog(dir.File("small.gpx"), o)->points.size() == 30);
  o.max_speed_mps = 10;
  CHECK(ReadGnssLog(dir.File("small.gpx"), o)->points.size() == 29);
  o.max_speed_mps = 0;
  CHECK_THAT(ReadGnssLog(dir.File("small.gpx"), o).status().message(),
             Catch::Contains("max_speed_mps: 0 is outside (0, 10000] m/s"));
}

TEST_CASE("gpsbabel: a missing program and a failing conversion are clear errors", "[gnss_log]") {
  TempDir dir;
  WriteText(dir.File("x.fit"), "not a fit file");
  GnssLogOptions o;
  o.gpsbabel_program = dir.File("no-gpsbabel");
  Result<GnssLog> r = ReadGnssLog(dir.File("x.fit"), o);
  REQUIRE_FALSE(r.ok());
  CHECK(r.status().message().find("needs the gpsbabel program, which was not found") !=
        std::string::npos);
  CHECK(r.status().message().find("install the Debian package gpsbabel") != std::string::npos);
  o = GnssLogOptions();
  if (!std::ifstream("/usr/bin/gpsbabel").good()) {
    WARN("gpsbabel not installed; conversion failure not checked");
    return;
  }
  r = ReadGnssLog(dir.File("x.fit"), o);
  REQUIRE_FALSE(r.ok());
  CHECK(r.status().message().find("x.fit: gpsbabel -i garmin_fit failed") != std::string::npos);
  GnssLogFormat f;
  std::string fmt;
  REQUIRE(ParseGnssLogFormat("gpsbabel:kml", &f, &fmt).ok());
  CHECK(f == GnssLogFormat::kGpsbabel);
  CHECK(fmt == "kml");
  CHECK_FALSE(ParseGnssLogFormat("fit", &f, &fmt).ok());
  o.format = GnssLogFormat::kGpsbabel;
  o.gpsbabel_format = "kml; rm -rf /";
  CHECK_FALSE(o.Validate().ok());
}

TEST_CASE("InterpolateFix: linear in time, none in long gaps or outside the log", "[gnss_log]") {
  GnssLog log;
  auto add = [&](double t, double lat, double lon, double acc) {
    GnssLogPoint p;
    p.utc_unix_s = t;
    p.fix.lat_deg = lat;
    p.fix.lon_deg = lon;
    p.fix.alt_m = t;
    p.fix.accuracy_m = acc;
    log.points.push_back(p);
  };
  add(100, 10.0, 20.0, 3);
  add(102, 10.002, 20.004, 5);
  add(130, 10.1, 20.1, 5);  // a 28 s gap (tunnel)
  add(131, 10.2, 179.9999, kNaN);
  add(132, 10.3, -179.9999, kNaN);
  FixInterpolationOptions o;
  GnssFix f = InterpolateFix(log, 101.5, o);
  REQUIRE(f.valid());
  CHECK(f.lat_deg == Approx(10.0015));
  CHECK(f.lon_deg == Approx(20.003));
  CHECK(f.alt_m == Approx(101.5));
  CHECK(f.accuracy_m == 5);
  CHECK(InterpolateFix(log, 100, o).lat_deg == 10.0);
  CHECK(InterpolateFix(log, 132, o).lat_deg == 10.3);
  CHECK_FALSE(InterpolateFix(log, 99.999, o).valid());
  CHECK_FALSE(InterpolateFix(log, 132.001, o).valid());
  CHECK_FALSE(InterpolateFix(log, 110, o).valid());  // inside the 28 s gap
  o.max_gap_s = 30;
  CHECK(InterpolateFix(log, 110, o).valid());
  // Across the antimeridian the short way.
  f = InterpolateFix(log, 131.5, o);
  CHECK(std::abs(std::abs(f.lon_deg) - 180) < 1e-3);
  CHECK(std::isnan(f.accuracy_m));
  o.max_gap_s = 0;
  CHECK_FALSE(o.Validate().ok());
}

TEST_CASE("ISO 8601 times", "[gnss_log]") {
  double t = 0;
  REQUIRE(ParseIso8601Utc("1970-01-01T00:00:00Z", &t));
  CHECK(t == 0);
  REQUIRE(ParseIso8601Utc("2020-10-07T12:46:37.7Z", &t));
  CHECK(t == Approx(1602074797.7).margin(1e-6));
  REQUIRE(ParseIso8601Utc("2020-10-07 14:46:37.7+02:00", &t));
  CHECK(t == Approx(1602074797.7).margin(1e-6));
  CHECK(FormatIso8601Utc(1602074797.7) == "2020-10-07T12:46:37.700Z");
  CHECK_FALSE(ParseIso8601Utc("2020-13-07T12:46:37Z", &t));
  CHECK_FALSE(ParseIso8601Utc("2020-10-07T12:46", &t));
  CHECK_FALSE(ParseIso8601Utc("2020-10-07T12:46:37Zjunk", &t));
}

TEST_CASE(
    "NmeaParser: sentences before the first lock are void epochs, and the log's start is "
    "its first dated epoch",
    "[gnss_log]") {
  NmeaParser parser;
  std::vector<GnssLogPoint> out;
  // A u-blox receiver before lock: no time at all, then time and date but no fix, then fixes.
  parser.FeedLine(Checksummed("GPRMC,,V,,,,,,,,,,N"), &out, 1);
  parser.FeedLine(Checksummed("GPGGA,,,,,,0,00,99.99,,,,,,"), &out, 2);
  CHECK(std::isnan(parser.run_start_utc_s()));
  parser.FeedLine(Checksummed("GPRMC,120000.00,V,,,,,,,010121,,,N"), &out, 3);
  parser.FeedLine(
      Checksummed("GPRMC,120005.00,A,4811.7614623,N,01137.1671785,E,0.0,0.0,010121,,,A"), &out, 4);
  parser.Flush(&out);
  REQUIRE(out.size() == 1);
  CHECK(FormatIso8601Utc(out[0].utc_unix_s) == "2021-01-01T12:00:05.000Z");
  CHECK(FormatIso8601Utc(parser.run_start_utc_s()) == "2021-01-01T12:00:00.000Z");
  CHECK(parser.counts().void_fix == 3);
  CHECK(parser.counts().malformed == 0);
  CHECK(parser.warnings().empty());
  // Void epochs with a placeholder date before lock start a run of their own: the first
  // correctly dated epoch begins the run the log is replayed from.
  NmeaParser lock;
  std::vector<GnssLogPoint> pts;
  lock.FeedLine(Checksummed("GPRMC,000700.800,V,,,,,0.00,0.00,060180,,,N"), &pts, 1);
  lock.FeedLine(Checksummed("GPRMC,000701.800,V,,,,,0.00,0.00,060180,,,N"), &pts, 2);
  lock.FeedLine(Checksummed("GPRMC,115950.00,V,,,,,,,010121,,,N"), &pts, 3);
  lock.FeedLine(Checksummed("GPRMC,120000.00,A,4811.7614623,N,01137.1671785,E,0.0,0.0,010121,,,A"),
                &pts, 4);
  lock.Flush(&pts);
  REQUIRE(pts.size() == 1);
  CHECK(FormatIso8601Utc(lock.run_start_utc_s()) == "2021-01-01T11:59:50.000Z");
  // A sentence with a fix but no time is malformed, as before.
  parser.FeedLine(Checksummed("GPRMC,,A,4811.7614623,N,01137.1671785,E,0.0,0.0,010121,,,A"), &out,
                  5);
  CHECK(parser.counts().malformed == 1);
}
