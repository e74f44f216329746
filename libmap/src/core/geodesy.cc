#include "mpr/map/core/geodesy.h"

#include <GeographicLib/Geodesic.hpp>
#include <GeographicLib/GeodesicLine.hpp>
#include <GeographicLib/UTMUPS.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <exception>
#include <sstream>

#include "mpr/map/core/text_format.h"

namespace mpr::map {
namespace {

constexpr double kFalseNorthingSouth = 10000000.0;  // UTM false northing, southern hemisphere.

bool LatLonInRange(double lat_deg, double lon_deg) {
  return std::isfinite(lat_deg) && std::isfinite(lon_deg) && std::abs(lat_deg) <= 90.0 &&
         lon_deg >= -180.0 && lon_deg <= 180.0;
}

// `lon` unwrapped to within 180 degrees of `ref_lon` (the first fix: antimeridian crossings).
double UnwrappedAround(double lon, double ref_lon) {
  while (lon - ref_lon > 180.0) lon -= 360.0;
  while (lon - ref_lon < -180.0) lon += 360.0;
  return lon;
}

// The zone and hemisphere of the median position (its longitude wrapped back to [-180, 180)).
Result<std::pair<int, bool>> ZoneOfMedian(double lat, double lon) {
  while (lon >= 180.0) lon -= 360.0;
  while (lon < -180.0) lon += 360.0;
  const int zone = UtmZoneFor(lat, lon);
  if (zone == 0) return Status::Internal("median position has no UTM zone");
  return std::make_pair(zone, lat >= 0);
}

double Median(std::vector<double> v) {
  const size_t mid = v.size() / 2;
  std::nth_element(v.begin(), v.begin() + mid, v.end());
  double m = v[mid];
  if (v.size() % 2 == 0) {
    const double lower = *std::max_element(v.begin(), v.begin() + mid);
    m = 0.5 * (m + lower);
  }
  return m;
}

}  // namespace

double NmeaToDegrees(double ddmm) {
  if (!std::isfinite(ddmm)) return kNaN;
  const double v = std::abs(ddmm);
  const double deg = std::floor(v / 100.0);
  const double dd = deg + (v - 100.0 * deg) / 60.0;
  return ddmm < 0 ? -dd : dd;
}

double DegreesToNmea(double deg) {
  if (!std::isfinite(deg)) return kNaN;
  const double v = std::abs(deg);
  double whole = std::floor(v);
  double minutes = (v - whole) * 60.0;
  if (minutes >= 60.0) {  // Rounding just below a whole degree.
    whole += 1.0;
    minutes -= 60.0;
  }
  const double ddmm = whole * 100.0 + minutes;
  return deg < 0 ? -ddmm : ddmm;
}

Result<double> ParseNmeaCoordinate(double ddmm, double max_abs_deg, const std::string& what) {
  if (!std::isfinite(ddmm)) return Status::ParseError(what + ": NMEA value is not a number");
  const double v = std::abs(ddmm);
  const double minutes = v - 100.0 * std::floor(v / 100.0);
  if (minutes >= 60.0) {
    return Status::ParseError(what + ": NMEA value " + Num(ddmm) + " has minutes " + Num(minutes) +
                              " >= 60 (expected [d]ddmm.mmmm)");
  }
  const double deg = NmeaToDegrees(ddmm);
  if (std::abs(deg) > max_abs_deg) {
    return Status::ParseError(what + ": NMEA value " + Num(ddmm) + " is " + Num(deg) +
                              " degrees, outside [-" + Num(max_abs_deg) + ", " + Num(max_abs_deg) +
                              "]");
  }
  return deg;
}

int UtmZoneFor(double lat_deg, double lon_deg) {
  if (!LatLonInRange(lat_deg, lon_deg)) return 0;
  try {
    return GeographicLib::UTMUPS::StandardZone(lat_deg, lon_deg, GeographicLib::UTMUPS::UTM);
  } catch (const std::exception&) {
    return 0;
  }
}

Result<UtmPoint> ToUtm(double lat_deg, double lon_deg, int zone, bool north) {
  if (!LatLonInRange(lat_deg, lon_deg)) {
    return Status::InvalidArgument("position (" + Num(lat_deg) + ", " + Num(lon_deg) +
                                   ") is not a valid WGS84 latitude/longitude");
  }
  if (zone < 1 || zone > 60) {
    return Status::InvalidArgument("UTM zone " + std::to_string(zone) + " is outside 1..60");
  }
  int out_zone = 0;
  bool out_north = true;
  double x = 0, y = 0;
  try {
    GeographicLib::UTMUPS::Forward(lat_deg, lon_deg, out_zone, out_north, x, y, zone);
  } catch (const std::exception& e) {
    return Status::InvalidArgument("position (" + Num(lat_deg) + ", " + Num(lon_deg) +
                                   ") cannot be projected onto UTM zone " + std::to_string(zone) +
                                   ": " + e.what());
  }
  // GeographicLib picks the hemisphere from the latitude; shift onto the requested one.
  if (out_north && !north) y += kFalseNorthingSouth;
  if (!out_north && north) y -= kFalseNorthingSouth;
  UtmPoint p;
  p.easting_m = x;
  p.northing_m = y;
  p.zone = zone;
  p.north = north;
  return p;
}

Result<UtmPoint> ToUtm(double lat_deg, double lon_deg) {
  const int zone = UtmZoneFor(lat_deg, lon_deg);
  if (zone == 0) {
    return Status::InvalidArgument("position (" + Num(lat_deg) + ", " + Num(lon_deg) +
                                   ") is not a valid WGS84 latitude/longitude");
  }
  return ToUtm(lat_deg, lon_deg, zone, lat_deg >= 0);
}

Result<GnssFix> FromUtm(double easting_m, double northing_m, int zone, bool north) {
  if (!std::isfinite(easting_m) || !std::isfinite(northing_m)) {
    return Status::InvalidArgument("UTM coordinates (" + Num(easting_m) + ", " + Num(northing_m) +
                                   ") are not finite");
  }
  if (zone < 1 || zone > 60) {
    return Status::InvalidArgument("UTM zone " + std::to_string(zone) + " is outside 1..60");
  }
  // A forced hemisphere may put a point of the other one at a negative northing (north) or
  // beyond the false northing (south); hand GeographicLib the point's own hemisphere.
  double y = northing_m;
  bool northp = north;
  if (north && y < 0) {
    northp = false;
    y += kFalseNorthingSouth;
  } else if (!north && y >= kFalseNorthingSouth) {
    northp = true;
    y -= kFalseNorthingSouth;
  }
  GnssFix fix;
  try {
    GeographicLib::UTMUPS::Reverse(zone, northp, easting_m, y, fix.lat_deg, fix.lon_deg);
  } catch (const std::exception& e) {
    return Status::InvalidArgument("UTM coordinates (" + Num(easting_m) + ", " + Num(northing_m) +
                                   ") in zone " + std::to_string(zone) + (north ? "N" : "S") +
                                   " are outside the projection's range: " + e.what());
  }
  if (fix.lon_deg >= 180.0) fix.lon_deg -= 360.0;
  return fix;
}

Result<std::pair<int, bool>> ChooseMapZone(const std::vector<GnssFix>& fixes) {
  std::vector<double> lats, lons;
  for (const GnssFix& f : fixes) {
    if (!f.valid()) continue;
    lats.push_back(f.lat_deg);
    lons.push_back(f.lon_deg);
  }
  return ChooseMapZoneFromCoordinates(std::move(lats), std::move(lons));
}

Result<std::pair<int, bool>> ChooseMapZoneFromCoordinates(std::vector<double> lats,
                                                          std::vector<double> lons) {
  if (lats.size() != lons.size()) {
    return Status::InvalidArgument("ChooseMapZoneFromCoordinates: " + std::to_string(lats.size()) +
                                   " latitudes for " + std::to_string(lons.size()) + " longitudes");
  }
  size_t kept = 0;
  double ref_lon = kNaN;
  for (size_t i = 0; i < lats.size(); ++i) {
    if (!LatLonInRange(lats[i], lons[i])) continue;
    if (std::isnan(ref_lon)) ref_lon = lons[i];
    lats[kept] = lats[i];
    lons[kept] = UnwrappedAround(lons[i], ref_lon);
    ++kept;
  }
  lats.resize(kept);
  lons.resize(kept);
  if (lats.empty()) return Status::NotFound("no valid GNSS fix to choose a UTM zone from");
  const double lat = Median(std::move(lats));
  return ZoneOfMedian(lat, Median(std::move(lons)));
}

namespace {

// Order-preserving key of a finite double (a < b => Key(a) < Key(b); -0 just below +0).
uint64_t Key(double v) {
  uint64_t u = 0;
  std::memcpy(&u, &v, sizeof u);
  return (u >> 63) != 0 ? ~u : u | (uint64_t{1} << 63);
}
double FromKey(uint64_t k) {
  const uint64_t u = (k >> 63) != 0 ? k & ~(uint64_t{1} << 63) : ~k;
  double v = 0;
  std::memcpy(&v, &u, sizeof v);
  return v;
}

// The value of 0-based rank `rank` among a stream of keys, found 16 bits at a time.
struct RadixSelection {
  int64_t rank = 0;     // still to skip within the prefix
  uint64_t prefix = 0;  // the key's bits found so far (the top `bits`)
  int bits = 0;
  std::vector<int64_t> histogram = std::vector<int64_t>(65536, 0);

  void Count(uint64_t key) {
    if (bits > 0 && (key >> (64 - bits)) != (prefix >> (64 - bits))) return;
    ++histogram[(key >> (48 - bits)) & 0xFFFF];
  }
  void Settle() {  // after a pass: the next 16 bits
    int64_t below = 0;
    for (uint64_t d = 0; d < 65536; ++d) {
      const int64_t c = histogram[d];
      if (rank < below + c) {
        rank -= below;
        prefix |= d << (48 - bits);
        break;
      }
      below += c;
    }
    bits += 16;
    std::fill(histogram.begin(), histogram.end(), 0);
  }
};

}  // namespace

Result<std::pair<int, bool>> ChooseMapZoneStreamed(int64_t count, int64_t block,
                                                   const CoordinateReader& read) {
  if (count < 0 || block < 1) {
    return Status::InvalidArgument("ChooseMapZoneStreamed: " + std::to_string(count) +
                                   " coordinates in blocks of " + std::to_string(block));
  }
  std::vector<double> lats, lons;
  double ref_lon = kNaN;
  // Every kept coordinate, longitudes unwrapped around the first kept fix, as
  // ChooseMapZoneFromCoordinates keeps and unwraps them.
  auto each = [&](auto&& fn) -> Status {
    for (int64_t b = 0; b < count; b += block) {
      const int64_t n = std::min(block, count - b);
      MPR_RETURN_IF_ERROR(read(b, n, &lats, &lons));
      if (static_cast<int64_t>(lats.size()) != n || static_cast<int64_t>(lons.size()) != n) {
        return Status::Internal("ChooseMapZoneStreamed: the reader gave " +
                                std::to_string(lats.size()) + " latitudes and " +
                                std::to_string(lons.size()) + " longitudes for " +
                                std::to_string(n));
      }
      for (size_t i = 0; i < lats.size(); ++i) {
        if (!LatLonInRange(lats[i], lons[i])) continue;
        if (std::isnan(ref_lon)) ref_lon = lons[i];
        fn(lats[i], UnwrappedAround(lons[i], ref_lon));
      }
    }
    return Status::Ok();
  };
  int64_t kept = 0;
  MPR_RETURN_IF_ERROR(each([&](double, double) { ++kept; }));
  if (kept == 0) return Status::NotFound("no valid GNSS fix to choose a UTM zone from");
  // Median as Median() takes it: rank mid, and for an even count the mean with rank mid - 1.
  const int64_t mid = kept / 2;
  const bool even = kept % 2 == 0;
  std::array<RadixSelection, 4> sel;  // lat@mid, lon@mid, lat@mid-1, lon@mid-1
  sel[0].rank = sel[1].rank = mid;
  sel[2].rank = sel[3].rank = even ? mid - 1 : mid;
  for (int pass = 0; pass < 4; ++pass) {
    MPR_RETURN_IF_ERROR(each([&](double lat, double lon) {
      const uint64_t kl = Key(lat), ko = Key(lon);
      sel[0].Count(kl);
      sel[1].Count(ko);
      if (even) {
        sel[2].Count(kl);
        sel[3].Count(ko);
      }
    }));
    for (RadixSelection& r : sel) r.Settle();
  }
  double lat = FromKey(sel[0].prefix);
  double lon = FromKey(sel[1].prefix);
  if (even) {
    lat = 0.5 * (lat + FromKey(sel[2].prefix));
    lon = 0.5 * (lon + FromKey(sel[3].prefix));
  }
  return ZoneOfMedian(lat, lon);
}

Status ProjectFixes(const std::vector<GnssFix>& fixes, int zone, bool north,
                    std::vector<double>* easting_m, std::vector<double>* northing_m) {
  easting_m->assign(fixes.size(), kNaN);
  northing_m->assign(fixes.size(), kNaN);
  for (size_t i = 0; i < fixes.size(); ++i) {
    if (!fixes[i].valid()) continue;
    Result<UtmPoint> p = ToUtm(fixes[i].lat_deg, fixes[i].lon_deg, zone, north);
    if (!p.ok()) return p.status().WithContext("frame " + std::to_string(i));
    (*easting_m)[i] = p->easting_m;
    (*northing_m)[i] = p->northing_m;
  }
  return Status::Ok();
}

double GeodesicDistanceM(double lat1_deg, double lon1_deg, double lat2_deg, double lon2_deg) {
  if (!std::isfinite(lat1_deg) || !std::isfinite(lon1_deg) || !std::isfinite(lat2_deg) ||
      !std::isfinite(lon2_deg)) {
    return kNaN;
  }
  double s12 = 0;
  GeographicLib::Geodesic::WGS84().Inverse(lat1_deg, lon1_deg, lat2_deg, lon2_deg, s12);
  return s12;
}

GnssFix GeodesicInterpolate(const GnssFix& a, const GnssFix& b, double t) {
  if (!a.valid() || !b.valid() || !std::isfinite(t)) return GnssFix{};
  GnssFix out;
  const GeographicLib::GeodesicLine line =
      GeographicLib::Geodesic::WGS84().InverseLine(a.lat_deg, a.lon_deg, b.lat_deg, b.lon_deg);
  line.Position(t * line.Distance(), out.lat_deg, out.lon_deg);
  if (out.lon_deg >= 180.0) out.lon_deg -= 360.0;
  out.alt_m = a.alt_m + t * (b.alt_m - a.alt_m);  // NaN if either is NaN.
  return out;
}

GnssFix OffsetByMetres(const GnssFix& fix, double east_m, double north_m) {
  if (!fix.valid() || !std::isfinite(east_m) || !std::isfinite(north_m)) return fix;
  const double dist = std::hypot(east_m, north_m);
  if (dist == 0) return fix;
  const double azi_deg = std::atan2(east_m, north_m) * 180.0 / M_PI;
  GnssFix out = fix;
  GeographicLib::Geodesic::WGS84().Direct(fix.lat_deg, fix.lon_deg, azi_deg, dist, out.lat_deg,
                                          out.lon_deg);
  if (out.lon_deg >= 180.0) out.lon_deg -= 360.0;
  return out;
}

Status CheckFix(const GnssFix& fix, const std::string& where) {
  const bool lat_nan = std::isnan(fix.lat_deg), lon_nan = std::isnan(fix.lon_deg);
  if (lat_nan != lon_nan) {
    return Status::InvalidArgument(where +
                                   ": latitude and longitude must both be given or both "
                                   "be empty");
  }
  if (!lat_nan) {
    if (!std::isfinite(fix.lat_deg) || std::abs(fix.lat_deg) > 90.0) {
      return Status::InvalidArgument(where + ": latitude " + Num(fix.lat_deg) +
                                     " is outside [-90, 90]");
    }
    if (!std::isfinite(fix.lon_deg) || fix.lon_deg < -180.0 || fix.lon_deg > 180.0) {
      return Status::InvalidArgument(where + ": longitude " + Num(fix.lon_deg) +
                                     " is outside [-180, 180]");
    }
  }
  if (std::isinf(fix.alt_m)) {
    return Status::InvalidArgument(where + ": altitude " + Num(fix.alt_m) + " is not finite");
  }
  if (!std::isnan(fix.accuracy_m) && !(std::isfinite(fix.accuracy_m) && fix.accuracy_m > 0)) {
    return Status::InvalidArgument(where + ": accuracy " + Num(fix.accuracy_m) +
                                   " m must be finite and > 0");
  }
  return Status::Ok();
}

}  // namespace mpr::map
