// Geodesy: NMEA ddmm.mmmm <-> degrees, WGS84 <-> UTM in a chosen zone, geodesic distances.
//
// Everything here is WGS84. UTM projections and geodesics are computed with GeographicLib
// (Karney's transverse Mercator and geodesic algorithms, accurate to nanometres); GeographicLib
// is a private dependency and none of its types appear here. All functions are pure and
// thread-safe. Angles are degrees, lengths metres.
#pragma once

#include <functional>
#include <utility>
#include <vector>

#include "mpr/map/core/status.h"
#include "mpr/map/core/traversal.h"

namespace mpr::map {

/// Converts an NMEA `[d]ddmm.mmmm` value (degrees * 100 + minutes) to decimal degrees, as
/// algorithm.md section 1: deg = floor(|v| / 100), result = deg + (|v| - 100 * deg) / 60.
/// Negative values (south / west written with a sign instead of an N/S/E/W letter) are
/// handled symmetrically: NmeaToDegrees(-v) == -NmeaToDegrees(v). Non-finite input gives NaN.
/// The minutes part of a well-formed value is in [0, 60); this function does not check that
/// (ParseNmeaCoordinate does).
double NmeaToDegrees(double ddmm);

/// Inverse of NmeaToDegrees: degrees -> `dddmm.mmmm` (sign kept). NaN stays NaN.
double DegreesToNmea(double deg);

/// Like NmeaToDegrees, but refuses malformed values: non-finite, minutes >= 60, or a result
/// outside [-max_abs_deg, max_abs_deg] (90 for latitude, 180 for longitude). The error names
/// `what` (e.g. "of.txt:12: latitude").
Result<double> ParseNmeaCoordinate(double ddmm, double max_abs_deg, const std::string& what);

/// The standard UTM zone (1..60) of a position, including the Norway (32V) and Svalbard
/// (31X/33X/35X/37X) exceptions, as GeographicLib's UTMUPS::StandardZone does. Latitudes
/// outside UTM's band [-80, 84) still get the zone of their longitude (a map near the poles
/// is projected with that zone; UPS is not used). Returns 0 for a non-finite or out-of-range
/// position (|lat| > 90 or lon outside [-180, 180]).
int UtmZoneFor(double lat_deg, double lon_deg);

/// A position projected onto UTM.
struct UtmPoint {
  double easting_m = 0;   ///< Metres, false easting 500 km applied.
  double northing_m = 0;  ///< Metres, false northing 10000 km applied when !north.
  int zone = 0;           ///< 1..60.
  bool north = true;      ///< Hemisphere of the projection (not necessarily of the point).
};

/// Projects (lat, lon) onto UTM zone `zone` (1..60) of hemisphere `north`, even when the point
/// lies outside that zone (a forced zone, so a route crossing a zone boundary or the equator
/// stays one continuous plane; a southern point in a northern projection gets a negative
/// northing). Errors: non-finite or out-of-range lat/lon, zone outside 1..60, or a point too far
/// from the zone's central meridian (GeographicLib refuses eastings outside [0, 1000] km, about
/// +-4.5 degrees of longitude at the equator, more at high latitudes).
Result<UtmPoint> ToUtm(double lat_deg, double lon_deg, int zone, bool north);

/// Projects onto the position's own standard zone and hemisphere.
Result<UtmPoint> ToUtm(double lat_deg, double lon_deg);

/// Inverse of ToUtm: easting/northing in `zone` / `north` back to WGS84. The returned fix has
/// lat_deg and lon_deg set (lon in [-180, 180)) and alt_m / accuracy_m NaN. Errors: non-finite
/// input, bad zone, coordinates outside GeographicLib's UTM limits (see ToUtm).
Result<GnssFix> FromUtm(double easting_m, double northing_m, int zone, bool north);

/// One UTM zone for a whole map: the standard zone (UtmZoneFor, with the Norway/Svalbard
/// exceptions) of the point (median latitude, median longitude) of the valid fixes, and the
/// hemisphere of that median latitude (north if >= 0). Medians are robust to a few outlying
/// fixes. For a route crossing a zone boundary this is the zone of the route's middle; every fix
/// then projects continuously with the forced zone (ToUtm) as long as the route stays within
/// GeographicLib's range of it (see ToUtm). Longitudes are unwrapped around the first fix
/// before taking the median, so a route crossing the antimeridian works. Invalid fixes
/// (valid() false) are ignored. Error (kNotFound) when no fix is valid.
Result<std::pair<int, bool>> ChooseMapZone(const std::vector<GnssFix>& fixes);
/// The same choice from the coordinates of the valid fixes alone, in fix order (for callers
/// that do not keep whole fixes, e.g. the streaming merge: 16 bytes per fix). Entries outside
/// [-90, 90] x [-180, 180] are ignored as ChooseMapZone ignores them. Takes the vectors by
/// value (they are reordered).
Result<std::pair<int, bool>> ChooseMapZoneFromCoordinates(std::vector<double> lat_deg,
                                                          std::vector<double> lon_deg);

/// Reads coordinates [first, first + count) into the two vectors (resized to count).
using CoordinateReader = std::function<Status(
    int64_t first, int64_t count, std::vector<double>* lat_deg, std::vector<double>* lon_deg)>;
/// The choice ChooseMapZoneFromCoordinates makes for `count` coordinates, read through `read`
/// `block` (>= 1) at a time and never held together: the same medians, found exactly by
/// radix selection on the values' bit patterns (five passes over the coordinates, memory
/// independent of `count`). For the streaming merge of many shards. Errors as
/// ChooseMapZoneFromCoordinates', and whatever `read` returns.
Result<std::pair<int, bool>> ChooseMapZoneStreamed(int64_t count, int64_t block,
                                                   const CoordinateReader& read);

/// Projects every fix onto (zone, north). Frames whose fix is not valid() get NaN easting and
/// northing. The error names the index of the first fix that cannot be projected.
Status ProjectFixes(const std::vector<GnssFix>& fixes, int zone, bool north,
                    std::vector<double>* easting_m, std::vector<double>* northing_m);

/// Geodesic (ellipsoidal, WGS84) distance between two positions, metres, >= 0. NaN when any
/// input is non-finite. Accurate to nanometres for any pair of points (Karney 2013).
double GeodesicDistanceM(double lat1_deg, double lon1_deg, double lat2_deg, double lon2_deg);

/// Same as GeodesicDistanceM (the name used in the project brief). Not a haversine: always the
/// ellipsoidal geodesic.
inline double HaversineOrGeodesicDistanceM(double lat1_deg, double lon1_deg, double lat2_deg,
                                           double lon2_deg) {
  return GeodesicDistanceM(lat1_deg, lon1_deg, lat2_deg, lon2_deg);
}

/// The point a fraction `t` (in [0, 1]) of the way along the geodesic from `a` to `b`; altitude
/// is interpolated linearly (NaN if either is NaN), accuracy is NaN. Requires a.valid() and
/// b.valid() (otherwise returns an invalid fix).
GnssFix GeodesicInterpolate(const GnssFix& a, const GnssFix& b, double t);

/// `fix` moved `east_m` metres east and `north_m` metres north (along the geodesic with azimuth
/// atan2(east, north) and length hypot(east, north)); alt_m and accuracy_m are kept. Requires
/// fix.valid() (otherwise returns it unchanged).
GnssFix OffsetByMetres(const GnssFix& fix, double east_m, double north_m);

/// Checks a fix read from a file: lat/lon both NaN (no fix) or both finite with lat in
/// [-90, 90] and lon in [-180, 180]; alt_m finite or NaN; accuracy_m NaN or finite and > 0.
/// The error message starts with `where` (e.g. "traversal.csv:7").
Status CheckFix(const GnssFix& fix, const std::string& where);

}  // namespace mpr::map
