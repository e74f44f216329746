// Geotagged photos: EXIF GPS + capture time (libexiv2), photos ordered by capture time, and
// photos matched to a GNSS log by time. DERIVED test data: real Gardens Point frames tagged
// here with positions and times of a real track (gnss_tracks, fenix 2 run).
#include "mpr/map/import/exif.h"

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <tuple>

#include <exiv2/exiv2.hpp>

#include "common/test_support.h"
#include "mpr/map/import/gnss_log.h"
#include "mpr/map/import/import.h"
#include "mpr/map/import/import_job.h"

namespace fs = std::filesystem;
using namespace mpr::map;
using namespace mpr::test;  // DatasetPath, HaveDataset, TempDir, WriteText

namespace {

// "58/1 57/1 1234567/100000" for |deg| (degrees, minutes, seconds with 5 decimals).
std::string DmsRational(double deg) {
  deg = std::abs(deg);
  const int d = static_cast<int>(deg);
  const int m = static_cast<int>((deg - d) * 60);
  const double s = (deg - d - m / 60.0) * 3600;
  char buf[96];
  std::snprintf(buf, sizeof(buf), "%d/1 %d/1 %lld/100000", d, m, std::llround(s * 100000));
  return buf;
}

struct Tag {
  bool gps = true;
  double lat = 0, lon = 0, alt = 0;
  std::string gps_date, gps_time;  // "2015:08:15", "14/1 55/1 85/10"
  std::string original, offset;    // "2015:08:15 16:55:10", "+02:00"
  std::string status;              // GPSStatus: "A" (fix), "V" (void), "" (none)
};

void WriteTag(const std::string& path, const Tag& t) {
  Exiv2::Image::AutoPtr img = Exiv2::ImageFactory::open(path);
  REQUIRE(img.get() != nullptr);
  img->readMetadata();
  Exiv2::ExifData& d = img->exifData();
  if (t.gps) {
    d["Exif.GPSInfo.GPSLatitudeRef"] = t.lat < 0 ? "S" : "N";
    d["Exif.GPSInfo.GPSLatitude"] = DmsRational(t.lat);
    d["Exif.GPSInfo.GPSLongitudeRef"] = t.lon < 0 ? "W" : "E";
    d["Exif.GPSInfo.GPSLongitude"] = DmsRational(t.lon);
    d["Exif.GPSInfo.GPSAltitudeRef"] = "0";
    d["Exif.GPSInfo.GPSAltitude"] = std::to_string(std::llround(t.alt * 10)) + "/10";
    if (!t.status.empty()) d["Exif.GPSInfo.GPSStatus"] = t.status;
  }
  if (!t.gps_date.empty()) {
    d["Exif.GPSInfo.GPSDateStamp"] = t.gps_date;
    d["Exif.GPSInfo.GPSTimeStamp"] = t.gps_time;
  }
  if (!t.original.empty()) d["Exif.Photo.DateTimeOriginal"] = t.original;
  if (!t.offset.empty()) d["Exif.Photo.OffsetTimeOriginal"] = t.offset;
  img->setExifData(d);
  img->writeMetadata();
}

}  // namespace

TEST_CASE("EXIF geotags: position, altitude, capture time in three forms", "[exif]") {
  if (!HaveDataset("gardens_point/day_left.txt")) return;
  TempDir dir;
  const std::string src = DatasetPath("gardens_point/day_left/Image000.jpg");
  REQUIRE(fs::exists(src));
  for (const char* n : {"a.jpg", "b.jpg", "c.jpg", "d.jpg"}) fs::copy_file(src, dir.File(n));
  Tag a;
  a.lat = 58.9591828;
  a.lon = -5.7288390;
  a.alt = 55.3;
  a.gps_date = "2015:08:15";
  a.gps_time = "14/1 45/1 85/10";
  a.original = "2015:08:15 16:45:08";  // GPS time wins
  WriteTag(dir.File("a.jpg"), a);
  Tag b;
  b.gps = false;
  b.original = "2015:08:15 16:45:09";
  b.offset = "+02:00";
  WriteTag(dir.File("b.jpg"), b);
  Tag c;
  c.gps = false;
  c.original = "2015:08:15 14:45:10";
  WriteTag(dir.File("c.jpg"), c);

  Result<PhotoGeotag> g = ReadPhotoGeotag(dir.File("a.jpg"));
  REQUIRE(g.ok());
  CHECK(g->fix.lat_deg == Approx(58.9591828).margin(1e-8));
  CHECK(g->fix.lon_deg == Approx(-5.7288390).margin(1e-8));
  CHECK(g->fix.alt_m == Approx(55.3));
  CHECK(std::isnan(g->fix.accuracy_m));
  CHECK(g->time_source == "gps");
  CHECK(FormatIso8601Utc(g->capture_utc_s) == "2015-08-15T14:45:08.500Z");
  g = ReadPhotoGeotag(dir.File("b.jpg"));
  REQUIRE(g.ok());
  CHECK_FALSE(g->fix.valid());
  CHECK(g->time_source == "original+offset");
  CHECK(FormatIso8601Utc(g->capture_utc_s) == "2015-08-15T14:45:09.000Z");
  g = ReadPhotoGeotag(dir.File("c.jpg"));
  REQUIRE(g.ok());
  CHECK(g->time_source == "original (camera clock taken as UTC)");
  CHECK(FormatIso8601Utc(g->capture_utc_s) == "2015-08-15T14:45:10.000Z");
  g = ReadPhotoGeotag(dir.File("d.jpg"));  // the dataset frame: no EXIF geotag
  REQUIRE(g.ok());
  CHECK_FALSE(g->fix.valid());
  CHECK(std::isnan(g->capture_utc_s));
  std::ofstream(dir.File("text.jpg")) << "not a JPEG";
  CHECK_FALSE(ReadPhotoGeotag(dir.File("text.jpg")).ok());
  // A receiver without a fix: GPSStatus "V" (void) whatever the position says, or the (0, 0)
  // placeholder; "A" (active) keeps the position.
  Tag v = a;
  v.status = "V";
  Tag zero = a;
  zero.lat = zero.lon = 0;
  Tag active = a;
  active.status = "A";
  for (const auto& [name, tag, valid] :
       {std::tuple{"v.jpg", v, false}, std::tuple{"zero.jpg", zero, false},
        std::tuple{"active.jpg", active, true}}) {
    INFO(name);
    fs::copy_file(src, dir.File(name));
    WriteTag(dir.File(name), tag);
    g = ReadPhotoGeotag(dir.File(name));
    REQUIRE(g.ok());
    CHECK(g->fix.valid() == valid);
    CHECK(g->time_source == "gps");  // The time stays.
  }
}

TEST_CASE("geotagged photos: ordered by capture time, from EXIF or matched to a log",
          "[exif][dataset]") {
  const std::string track_rel = "gnss_tracks/fit_garmin_fenix2_run_lake_loops/track.csv";
  if (!HaveDataset("gardens_point/day_left.txt") || !HaveDataset(track_rel)) return;
  Result<GnssLog> track = ReadGnssLog(DatasetPath(track_rel));
  REQUIRE(track.ok());
  TempDir dir;
  // Six photos listed in an order that is not their capture order; photo 4 has a time but no
  // GPS, photo 5 has neither.
  const int order[6] = {3, 0, 2, 1, 4, 5};  // list position -> capture rank
  std::ofstream list(dir.File("photos.txt"));
  for (int k = 0; k < 6; ++k) {
    char name[32];
    std::snprintf(name, sizeof(name), "p%d.jpg", k);
    fs::copy_file(DatasetPath("gardens_point/day_left/Image00" + std::to_string(k) + ".jpg"),
                  dir.File(name));
    list << name << "\n";
    const int rank = order[k];
    const GnssLogPoint& p = track->points[100 + 3 * rank];
    Tag t;
    t.gps = rank < 4;
    t.lat = p.fix.lat_deg;
    t.lon = p.fix.lon_deg;
    t.alt = 10;
    if (rank < 5) {
      // Captured at the track sample, written as the camera's local time (UTC+2) + offset.
      const std::string iso = FormatIso8601Utc(p.utc_unix_s + 7200);  // ....T16:..:..Z
      t.original = iso.substr(0, 4) + ":" + iso.substr(5, 2) + ":" + iso.substr(8, 2) + " " +
                   iso.substr(11, 8);
      t.offset = "+02:00";
    }
    WriteTag(dir.File(name), t);
  }
  list.close();

  ImageImportOptions o;
  o.images = dir.File("photos.txt");
  o.gnss_from_exif = true;
  Result<Traversal> t = ImportImages(o);
  REQUIRE(t.ok());
  REQUIRE(t->frames.size() == 6);
  for (int rank = 0; rank < 6; ++rank) {
    const TraversalFrame& f = t->frames[rank];
    INFO("rank " << rank << " frame " << f.id);
    int k = 0;
    while (order[k] != rank) ++k;
    CHECK(f.id == "p" + std::to_string(k) + ".jpg");
    const GnssLogPoint& p = track->points[100 + 3 * rank];
    if (rank < 5) {
      CHECK(f.timestamp_s == Approx(std::floor(p.utc_unix_s)).margin(1e-6));
    } else {
      CHECK(std::isnan(f.timestamp_s));
    }
    if (rank < 4) {
      REQUIRE(f.fix.valid());
      CHECK(f.fix.lat_deg == Approx(p.fix.lat_deg).margin(1e-8));
      CHECK(f.fix.lon_deg == Approx(p.fix.lon_deg).margin(1e-8));
    } else {
      CHECK_FALSE(f.fix.valid());
    }
  }
  REQUIRE(t->warnings.size() == 1);
  CHECK(t->warnings[0].find("photos.txt:6: photo has no EXIF capture time") != std::string::npos);

  // The same photos matched to the track by capture time (+0.5 s offset: halfway to the next
  // 1 Hz sample). Photo 4 (time, no GPS tag) now gets a fix from the log.
  o.gnss_from_exif = false;
  o.gnss_log = DatasetPath(track_rel);
  o.time_offset_s = 0.5;
  t = ImportImages(o);
  REQUIRE(t.ok());
  for (int rank = 0; rank < 5; ++rank) {
    const TraversalFrame& f = t->frames[rank];
    const GnssLogPoint& a = track->points[100 + 3 * rank];
    const GnssLogPoint& b = track->points[101 + 3 * rank];
    REQUIRE(f.fix.valid());
    const double u = (f.timestamp_s - a.utc_unix_s) / (b.utc_unix_s - a.utc_unix_s);
    CHECK(f.fix.lat_deg ==
          Approx(a.fix.lat_deg + u * (b.fix.lat_deg - a.fix.lat_deg)).margin(1e-12));
  }
  CHECK_FALSE(t->frames[5].fix.valid());

  // Through the import job: the summary counts the photos without a fix.
  ImportJobOptions job;
  job.images.images = dir.File("photos.txt");
  job.images.gnss_from_exif = true;
  job.output = dir.File("photos.csv");
  ImportSummary summary;
  REQUIRE(RunImportJob(job, &summary).ok());
  CHECK(summary.fixes == 4);
  CHECK(summary.ToString().find("2 photo(s) without a fix (no EXIF GPS position)") !=
        std::string::npos);

  // Photos whose times the log does not cover: an error naming the log's range.
  o.time_offset_s = 1e6;
  Result<Traversal> none = ImportImages(o);
  REQUIRE_FALSE(none.ok());
  CHECK(none.status().message().find("got a fix from the GNSS log") != std::string::npos);
  o.gnss_csv = "x.csv";
  CHECK_FALSE(o.Validate().ok());
}

TEST_CASE("the time offset corrects the camera clock, never a GPS time stamp", "[exif][dataset]") {
  if (!HaveDataset("gardens_point/day_left.txt")) return;
  TempDir dir;
  // True capture times 12:00:00, 12:00:01, 12:00:02 UTC (2020-06-01). a: GPS time stamp (and a
  // camera clock two hours ahead); b: camera clock on UTC+2 without a zone tag; c: camera
  // clock tagged +02:00 but running 30 s late. Offset -7200: a stays, b is put right, c ends
  // 7200 s early (the offset is the caller's statement about this camera's clock).
  const char* names[3] = {"a.jpg", "b.jpg", "c.jpg"};
  for (int k = 0; k < 3; ++k) {
    fs::copy_file(DatasetPath("gardens_point/day_left/Image00" + std::to_string(k) + ".jpg"),
                  dir.File(names[k]));
  }
  Tag a;
  a.lat = -27.47;
  a.lon = 153.03;
  a.gps_date = "2020:06:01";
  a.gps_time = "12/1 0/1 0/1";
  a.original = "2020:06:01 14:00:00";
  WriteTag(dir.File("a.jpg"), a);
  Tag b;
  b.gps = false;
  b.original = "2020:06:01 14:00:01";
  WriteTag(dir.File("b.jpg"), b);
  Tag c;
  c.gps = false;
  c.original = "2020:06:01 13:59:32";
  c.offset = "+02:00";
  WriteTag(dir.File("c.jpg"), c);
  WriteText(dir.File("list.txt"), "a.jpg\nb.jpg\nc.jpg\n");

  ImageImportOptions o;
  o.images = dir.File("list.txt");
  o.gnss_from_exif = true;
  o.time_offset_s = -7200;
  Result<Traversal> t = ImportImages(o);
  REQUIRE(t.ok());
  REQUIRE(t->frames.size() == 3);
  const double noon = 1590969600.0 + 12 * 3600;  // 2020-06-01T12:00:00Z
  CHECK(t->frames[0].id == "c.jpg");
  CHECK(t->frames[0].timestamp_s == Approx(noon - 28 - 7200).margin(1e-6));
  CHECK(t->frames[1].id == "a.jpg");
  CHECK(t->frames[1].timestamp_s == Approx(noon).margin(1e-6));
  CHECK(t->frames[2].id == "b.jpg");
  CHECK(t->frames[2].timestamp_s == Approx(noon + 1).margin(1e-6));
  std::string warnings;
  for (const std::string& w : t->warnings) warnings += w + "\n";
  INFO(warnings);
  CHECK(warnings.find("1 photo(s) timed by the camera clock without a time zone") !=
        std::string::npos);
  CHECK(warnings.find("mixed capture times: 1 photo(s) by their GPS time stamp") !=
        std::string::npos);
  CHECK(warnings.find("2 by the camera clock") != std::string::npos);

  // Every photo tagged by GPS time: the offset changes nothing, and says so.
  WriteText(dir.File("list_a.txt"), "a.jpg\n");
  o.images = dir.File("list_a.txt");
  t = ImportImages(o);
  REQUIRE(t.ok());
  CHECK(t->frames[0].timestamp_s == Approx(noon).margin(1e-6));
  REQUIRE(t->warnings.size() == 1);
  CHECK(t->warnings[0].find("the time offset (-7200 s) was not applied") != std::string::npos);
  o.time_offset_s = 0;
  t = ImportImages(o);
  REQUIRE(t.ok());
  CHECK(t->warnings.empty());
}
