// Geotags of photos: GPS position and capture time from EXIF, read with libexiv2 (a private
// dependency). Stateless and thread-safe (each call opens its own Exiv2 image).
#pragma once

#include <string>

#include "mpr/map/core/status.h"
#include "mpr/map/core/traversal.h"

namespace mpr::map {

/// What a photo's EXIF says about where and when it was taken.
struct PhotoGeotag {
  /// From Exif.GPSInfo.GPSLatitude/Ref, GPSLongitude/Ref (degrees, minutes, seconds
  /// rationals) and GPSAltitude/Ref (metres; Ref 1 = below sea level). Invalid (no fix) when
  /// the photo has no GPS position, when GPSStatus is "V" (the receiver had no fix: void) or
  /// when the position is exactly (0, 0) (what cameras write without a fix). alt_m is the GPS
  /// altitude as EXIF defines it (above sea level); accuracy_m is Exif.GPSInfo.GPSHPositioningError
  /// when present, else NaN.
  GnssFix fix;
  /// Capture time, UTC Unix seconds; NaN when the photo has none. Taken from, in order:
  /// GPSDateStamp + GPSTimeStamp (UTC by definition); DateTimeOriginal + OffsetTimeOriginal
  /// (+ SubSecTimeOriginal); DateTimeOriginal alone, which is the camera's local clock and is
  /// taken as UTC (correct it with a time offset).
  double capture_utc_s = kNaN;
  /// "gps", "original+offset", "original (camera clock taken as UTC)" or "" (no time).
  std::string time_source;
};

/// Reads the geotag of one image file. Missing tags are not errors (NaN / invalid fix).
/// Errors: the file cannot be opened or its metadata cannot be parsed, libexiv2 fails in any
/// way (message names the file), malformed GPS values (e.g. a latitude beyond 90 degrees).
Result<PhotoGeotag> ReadPhotoGeotag(const std::string& path);

}  // namespace mpr::map
