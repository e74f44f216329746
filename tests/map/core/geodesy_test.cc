#include "mpr/map/core/geodesy.h"

#include <cmath>
#include <random>

#include "common/test_support.h"

using namespace mpr::map;

TEST_CASE("NmeaToDegrees follows algorithm.md section 1", "[geodesy]") {
  // 30 deg 16.1234 min.
  CHECK(NmeaToDegrees(3016.1234) == Approx(30.0 + 16.1234 / 60.0).epsilon(1e-15));
  // 3 digits of degrees (longitude) and minutes < 10.
  CHECK(NmeaToDegrees(12005.5) == Approx(120.0 + 5.5 / 60.0).epsilon(1e-15));
  CHECK(NmeaToDegrees(0.0) == 0.0);
  CHECK(NmeaToDegrees(59.999) == Approx(59.999 / 60.0));
  // The published code's bug (subtracting deg instead of 100*deg) would give 30 + 3016.1234-30.
  CHECK(NmeaToDegrees(3016.1234) < 31.0);
  // Negative = south / west, symmetric.
  CHECK(NmeaToDegrees(-3016.1234) == -NmeaToDegrees(3016.1234));
  CHECK(NmeaToDegrees(-12005.5) == Approx(-(120.0 + 5.5 / 60.0)));
  CHECK(std::isnan(NmeaToDegrees(std::nan(""))));
  CHECK(std::isnan(DegreesToNmea(INFINITY)));
}

TEST_CASE("DegreesToNmea inverts NmeaToDegrees", "[geodesy]") {
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(-180.0, 180.0);
  for (int i = 0; i < 10000; ++i) {
    const double deg = u(rng);
    const double nmea = DegreesToNmea(deg);
    CHECK(NmeaToDegrees(nmea) == Approx(deg).margin(1e-12));
    const double minutes = std::abs(nmea) - 100 * std::floor(std::abs(nmea) / 100);
    CHECK(minutes < 60.0);
  }
  CHECK(DegreesToNmea(30.5) == Approx(3030.0));
  CHECK(DegreesToNmea(-0.25) == Approx(-15.0));
}

TEST_CASE("ParseNmeaCoordinate refuses malformed values", "[geodesy]") {
  Result<double> ok = ParseNmeaCoordinate(3016.1234, 90, "x:1: latitude");
  REQUIRE(ok.ok());
  CHECK(*ok == Approx(30.268723333));
  Result<double> minutes = ParseNmeaCoordinate(3061.0, 90, "of.txt:3: latitude");
  REQUIRE_FALSE(minutes.ok());
  CHECK_THAT(minutes.status().message(), Catch::Contains("of.txt:3: latitude"));
  CHECK_THAT(minutes.status().message(), Catch::Contains(">= 60"));
  Result<double> range = ParseNmeaCoordinate(9130.0, 90, "lat");
  REQUIRE_FALSE(range.ok());
  CHECK_THAT(range.status().message(), Catch::Contains("outside"));
  CHECK_FALSE(ParseNmeaCoordinate(std::nan(""), 90, "lat").ok());
  CHECK(ParseNmeaCoordinate(-17959.99, 180, "lon").ok());
  CHECK_FALSE(ParseNmeaCoordinate(18030.0, 180, "lon").ok());
}

TEST_CASE("UtmZoneFor gives standard zones with the Norway and Svalbard exceptions", "[geodesy]") {
  CHECK(UtmZoneFor(0, 3) == 31);
  CHECK(UtmZoneFor(0, -177) == 1);
  CHECK(UtmZoneFor(0, 179.9) == 60);
  CHECK(UtmZoneFor(0, -180) == 1);
  CHECK(UtmZoneFor(0, 180) == 1);               // 180 == -180
  CHECK(UtmZoneFor(-27.47, 153.03) == 56);      // Brisbane (Gardens Point)
  CHECK(UtmZoneFor(63.43698, 10.40567) == 32);  // Nordland / Trondheim
  // Norway: 32V spans 3..12 E between 56 and 64 N.
  CHECK(UtmZoneFor(60, 5) == 32);
  CHECK(UtmZoneFor(60, 2.9) == 31);
  CHECK(UtmZoneFor(55.9, 5) == 31);
  // Svalbard: 31X 0..9, 33X 9..21, 35X 21..33, 37X 33..42 between 72 and 84 N.
  CHECK(UtmZoneFor(78, 8) == 31);
  CHECK(UtmZoneFor(78, 10) == 33);
  CHECK(UtmZoneFor(78, 22) == 35);
  CHECK(UtmZoneFor(78, 40) == 37);
  // Polar latitudes still get the zone of their longitude.
  CHECK(UtmZoneFor(86, 3) == 31);
  CHECK(UtmZoneFor(-85, -177) == 1);
  // Invalid positions.
  CHECK(UtmZoneFor(91, 0) == 0);
  CHECK(UtmZoneFor(0, 181) == 0);
  CHECK(UtmZoneFor(std::nan(""), 0) == 0);
}

TEST_CASE("ToUtm matches independent WGS84 values", "[geodesy]") {
  // On the central meridian: easting is the false easting, northing k0 * meridian arc.
  Result<UtmPoint> eq = ToUtm(0, 9, 32, true);
  REQUIRE(eq.ok());
  CHECK(eq->easting_m == Approx(500000).margin(1e-6));
  CHECK(eq->northing_m == Approx(0).margin(1e-6));
  // WGS84 meridian arc from the equator to 45 deg: 4984944.378 m; k0 = 0.9996.
  Result<UtmPoint> p45 = ToUtm(45, 9, 32, true);
  REQUIRE(p45.ok());
  CHECK(p45->easting_m == Approx(500000).margin(1e-6));
  CHECK(p45->northing_m == Approx(0.9996 * 4984944.378).margin(0.01));
  // Southern hemisphere: false northing 10000 km.
  Result<UtmPoint> s45 = ToUtm(-45, 9, 32, false);
  REQUIRE(s45.ok());
  CHECK(s45->northing_m == Approx(10000000 - 0.9996 * 4984944.378).margin(0.01));
  // Own zone overload.
  Result<UtmPoint> own = ToUtm(-27.47, 153.03);
  REQUIRE(own.ok());
  CHECK(own->zone == 56);
  CHECK_FALSE(own->north);
  // Errors.
  CHECK_FALSE(ToUtm(0, 9, 0, true).ok());
  CHECK_FALSE(ToUtm(0, 9, 61, true).ok());
  CHECK_FALSE(ToUtm(95, 9, 32, true).ok());
  CHECK_FALSE(ToUtm(std::nan(""), 9, 32, true).ok());
  Result<UtmPoint> far = ToUtm(0, 60, 32, true);  // 51 degrees from the central meridian.
  REQUIRE_FALSE(far.ok());
  CHECK_THAT(far.status().message(), Catch::Contains("zone 32"));
}

TEST_CASE("ToUtm and FromUtm round-trip, also in forced zones and hemispheres", "[geodesy]") {
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> lat_u(-79, 83),
      off_u(-3.5, 3.5);  // within 1000 km eastings
  std::uniform_int_distribution<int> zone_u(1, 60);
  for (int i = 0; i < 3000; ++i) {
    const int zone = zone_u(rng);
    const double cm = -183.0 + 6.0 * zone;
    double lon = cm + off_u(rng);
    if (lon >= 180) lon -= 360;
    if (lon < -180) lon += 360;
    const double lat = lat_u(rng);
    const bool north = (i % 3 == 0) ? !(lat >= 0) : (lat >= 0);  // a third forced hemisphere
    if (std::abs(lat) > 8 && north != (lat >= 0)) continue;      // Beyond GeographicLib's slop.
    Result<UtmPoint> p = ToUtm(lat, lon, zone, north);
    INFO(p.status().message());
    REQUIRE(p.ok());
    Result<GnssFix> back = FromUtm(p->easting_m, p->northing_m, zone, north);
    REQUIRE(back.ok());
    CHECK(back->lat_deg == Approx(lat).margin(1e-9));
    CHECK(GeodesicDistanceM(lat, lon, back->lat_deg, back->lon_deg) < 1e-6);
  }
  CHECK_FALSE(FromUtm(std::nan(""), 0, 32, true).ok());
  CHECK_FALSE(FromUtm(500000, 0, 0, true).ok());
  CHECK_FALSE(FromUtm(5e7, 0, 32, true).ok());
}

TEST_CASE("A forced zone keeps a route crossing a zone boundary continuous", "[geodesy]") {
  // Walk east along 50 N across 12 E (zone 32 | 33) in 10 m steps.
  const double lat = 50.0;
  std::vector<GnssFix> fixes;
  GnssFix f;
  f.lat_deg = lat;
  f.lon_deg = 11.99;
  for (int k = 0; k < 200; ++k) {
    fixes.push_back(f);
    f = OffsetByMetres(f, 10.0, 0.0);
  }
  REQUIRE(fixes.front().lon_deg < 12.0);
  REQUIRE(fixes.back().lon_deg > 12.0);
  std::vector<double> e, n;
  REQUIRE(ProjectFixes(fixes, 32, true, &e, &n).ok());
  for (size_t k = 1; k < fixes.size(); ++k) {
    const double planar = std::hypot(e[k] - e[k - 1], n[k] - n[k - 1]);
    const double geodesic = GeodesicDistanceM(fixes[k - 1].lat_deg, fixes[k - 1].lon_deg,
                                              fixes[k].lat_deg, fixes[k].lon_deg);
    // UTM scale near the zone edge is within 0.1% of 1.
    CHECK(planar == Approx(geodesic).epsilon(1e-3));
  }
  // In standard zones the same route jumps by hundreds of kilometres.
  Result<UtmPoint> a = ToUtm(fixes[0].lat_deg, fixes[0].lon_deg);
  Result<UtmPoint> b = ToUtm(fixes.back().lat_deg, fixes.back().lon_deg);
  REQUIRE(a.ok());
  REQUIRE(b.ok());
  CHECK(a->zone == 32);
  CHECK(b->zone == 33);
  CHECK(std::abs(a->easting_m - b->easting_m) > 100000);
}

TEST_CASE("ChooseMapZone takes the zone of the median position", "[geodesy]") {
  std::vector<GnssFix> fixes;
  auto add = [&](double lat, double lon) {
    GnssFix f;
    f.lat_deg = lat;
    f.lon_deg = lon;
    fixes.push_back(f);
  };
  CHECK(ChooseMapZone(fixes).status().code() == StatusCode::kNotFound);
  fixes.push_back(GnssFix{});  // No fix: ignored.
  CHECK_FALSE(ChooseMapZone(fixes).ok());
  for (int i = 0; i < 10; ++i) add(50.0, 11.5 + 0.01 * i);  // zone 32
  for (int i = 0; i < 3; ++i) add(50.0, 12.5 + 0.01 * i);   // zone 33
  Result<std::pair<int, bool>> z = ChooseMapZone(fixes);
  REQUIRE(z.ok());
  CHECK(z->first == 32);
  CHECK(z->second);
  // Southern hemisphere.
  fixes.clear();
  add(-27.47, 153.03);
  add(-27.48, 153.02);
  z = ChooseMapZone(fixes);
  REQUIRE(z.ok());
  CHECK(z->first == 56);
  CHECK_FALSE(z->second);
  // Norway exception applies to the median point.
  fixes.clear();
  add(60.0, 5.0);
  z = ChooseMapZone(fixes);
  REQUIRE(z.ok());
  CHECK(z->first == 32);
  // A route across the antimeridian: the median of unwrapped longitudes is near 180, and every
  // fix projects continuously in the chosen zone.
  fixes.clear();
  for (int i = 0; i < 20; ++i)
    add(-16.0, 179.95 + 0.005 * i > 180 ? 179.95 + 0.005 * i - 360 : 179.95 + 0.005 * i);
  z = ChooseMapZone(fixes);
  REQUIRE(z.ok());
  CHECK((z->first == 60 || z->first == 1));
  std::vector<double> e, n;
  REQUIRE(ProjectFixes(fixes, z->first, z->second, &e, &n).ok());
  for (size_t k = 1; k < fixes.size(); ++k) {
    CHECK(std::hypot(e[k] - e[k - 1], n[k] - n[k - 1]) < 600.0);  // 0.005 deg ~ 535 m
  }
}

TEST_CASE("ChooseMapZoneStreamed makes ChooseMapZoneFromCoordinates' choice exactly", "[geodesy]") {
  std::mt19937_64 rng(5);
  // Coordinates straddling a zone boundary (6 E: zones 31/32) and the equator, so that the
  // choice turns on the exact medians; duplicates, -0, out-of-range entries, the antimeridian.
  for (int trial = 0; trial < 400; ++trial) {
    const size_t n = 1 + rng() % 300;
    std::vector<double> lat(n), lon(n);
    const int kind = trial % 4;
    std::uniform_real_distribution<double> tiny(-1e-9, 1e-9), wide(-1.0, 1.0);
    for (size_t i = 0; i < n; ++i) {
      switch (kind) {
        case 0:  // a hair either side of 6 E and of the equator
          lat[i] = tiny(rng);
          lon[i] = 6.0 + tiny(rng);
          break;
        case 1:  // few distinct values: many ties
          lat[i] = (rng() % 3 == 0) ? -0.0 : (rng() % 2 ? 0.0 : 1e-12);
          lon[i] = 6.0 + static_cast<double>(rng() % 3) * 1e-12 - 1e-12;
          break;
        case 2:  // across the antimeridian
          lat[i] = -16.0 + wide(rng);
          lon[i] = 180.0 + 0.1 * wide(rng);
          if (lon[i] >= 180.0) lon[i] -= 360.0;
          break;
        default:  // anywhere, some entries out of range (ignored)
          lat[i] = 90.0 * wide(rng);
          lon[i] = 180.0 * wide(rng);
          if (rng() % 10 == 0) lat[i] = 91.0;
          if (rng() % 10 == 0) lon[i] = std::nan("");
          break;
      }
    }
    INFO("trial " << trial << ", " << n << " coordinates");
    const auto want = ChooseMapZoneFromCoordinates(lat, lon);
    for (int64_t block : {int64_t{1}, int64_t{7}, int64_t{1000}}) {
      auto read = [&](int64_t first, int64_t count, std::vector<double>* la,
                      std::vector<double>* lo) {
        la->assign(lat.begin() + first, lat.begin() + first + count);
        lo->assign(lon.begin() + first, lon.begin() + first + count);
        return Status::Ok();
      };
      const auto got = ChooseMapZoneStreamed(static_cast<int64_t>(n), block, read);
      REQUIRE(got.ok() == want.ok());
      if (want.ok()) {
        REQUIRE(got->first == want->first);
        REQUIRE(got->second == want->second);
      } else {
        REQUIRE(got.status().code() == want.status().code());
      }
    }
  }
  // A reader's error is returned; bad arguments are refused.
  auto failing = [](int64_t, int64_t, std::vector<double>*, std::vector<double>*) {
    return Status::IoError("disk gone");
  };
  CHECK(ChooseMapZoneStreamed(3, 2, failing).status().code() == StatusCode::kIoError);
  CHECK(ChooseMapZoneStreamed(3, 0, failing).status().code() == StatusCode::kInvalidArgument);
  CHECK(ChooseMapZoneStreamed(0, 2, failing).status().code() == StatusCode::kNotFound);
}

TEST_CASE("ProjectFixes leaves frames without a fix NaN and names the bad index", "[geodesy]") {
  std::vector<GnssFix> fixes(3);
  fixes[1].lat_deg = 63.4;
  fixes[1].lon_deg = 10.4;
  std::vector<double> e, n;
  REQUIRE(ProjectFixes(fixes, 32, true, &e, &n).ok());
  CHECK(std::isnan(e[0]));
  CHECK(std::isnan(n[2]));
  CHECK(std::isfinite(e[1]));
  fixes[2].lat_deg = 0;
  fixes[2].lon_deg = 100;  // far outside zone 32
  Status s = ProjectFixes(fixes, 32, true, &e, &n);
  REQUIRE_FALSE(s.ok());
  CHECK_THAT(s.message(), Catch::Contains("frame 2"));
}

TEST_CASE("GeodesicDistanceM and helpers", "[geodesy]") {
  // WGS84: one degree of latitude from the equator 110574.389 m; of longitude on the equator
  // a * pi / 180 = 111319.491 m.
  CHECK(GeodesicDistanceM(0, 0, 1, 0) == Approx(110574.389).margin(0.01));
  CHECK(GeodesicDistanceM(0, 0, 0, 1) == Approx(111319.491).margin(0.01));
  CHECK(GeodesicDistanceM(10, 20, 10, 20) == 0.0);
  CHECK(std::isnan(GeodesicDistanceM(std::nan(""), 0, 0, 0)));
  CHECK(HaversineOrGeodesicDistanceM(0, 0, 1, 0) == GeodesicDistanceM(0, 0, 1, 0));
  GnssFix a, b;
  a.lat_deg = 58.95;
  a.lon_deg = 5.70;
  a.alt_m = 10;
  b.lat_deg = 58.96;
  b.lon_deg = 5.72;
  b.alt_m = 30;
  GnssFix mid = GeodesicInterpolate(a, b, 0.5);
  const double dab = GeodesicDistanceM(a.lat_deg, a.lon_deg, b.lat_deg, b.lon_deg);
  CHECK(GeodesicDistanceM(a.lat_deg, a.lon_deg, mid.lat_deg, mid.lon_deg) ==
        Approx(dab / 2).margin(1e-6));
  CHECK(mid.alt_m == Approx(20));
  CHECK_FALSE(GeodesicInterpolate(a, GnssFix{}, 0.5).valid());
  GnssFix moved = OffsetByMetres(a, 30.0, 40.0);
  CHECK(GeodesicDistanceM(a.lat_deg, a.lon_deg, moved.lat_deg, moved.lon_deg) ==
        Approx(50.0).margin(1e-6));
  CHECK(moved.lat_deg > a.lat_deg);
  CHECK(moved.lon_deg > a.lon_deg);
  CHECK(moved.alt_m == 10);
}

TEST_CASE("CheckFix validates a fix and names its origin", "[geodesy]") {
  GnssFix f;
  CHECK(CheckFix(f, "x").ok());  // No fix is fine.
  f.lat_deg = 10;
  CHECK_THAT(CheckFix(f, "m.csv:4").message(), Catch::Contains("m.csv:4"));
  f.lon_deg = 200;
  CHECK_THAT(CheckFix(f, "m.csv:4").message(), Catch::Contains("longitude"));
  f.lon_deg = 20;
  f.lat_deg = -91;
  CHECK_THAT(CheckFix(f, "m.csv:4").message(), Catch::Contains("latitude"));
  f.lat_deg = 10;
  f.accuracy_m = 0;
  CHECK_FALSE(CheckFix(f, "a").ok());
  f.accuracy_m = 3;
  f.alt_m = INFINITY;
  CHECK_FALSE(CheckFix(f, "a").ok());
  f.alt_m = 12;
  CHECK(CheckFix(f, "a").ok());
}
