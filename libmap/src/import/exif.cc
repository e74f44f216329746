#include "mpr/map/import/exif.h"

#include <cmath>
#include <cstdio>
#include <exception>

#include <exiv2/exiv2.hpp>

#include "gnss_log_internal.h"
#include "mpr/map/core/geodesy.h"
#include "mpr/map/core/text_format.h"
#include "mpr/map/import/gnss_log.h"

namespace mpr::map {
namespace {

// Degrees from a (deg, min, sec) rational triple; NaN when malformed.
double Dms(const Exiv2::ExifData& d, const char* key) {
  const auto it = d.findKey(Exiv2::ExifKey(key));
  if (it == d.end() || it->count() < 1) return kNaN;
  double v = 0, scale = 1;
  for (long i = 0; i < it->count() && i < 3; ++i) {
    const Exiv2::Rational r = it->toRational(i);
    if (r.second == 0) return i == 0 ? kNaN : v;  // 0/0 minutes/seconds: unset
    v += static_cast<double>(r.first) / r.second / scale;
    scale *= 60;
  }
  return v;
}

std::string Text(const Exiv2::ExifData& d, const char* key) {
  const auto it = d.findKey(Exiv2::ExifKey(key));
  return it == d.end() ? "" : it->toString();
}

double Rational(const Exiv2::ExifData& d, const char* key) {
  const auto it = d.findKey(Exiv2::ExifKey(key));
  if (it == d.end() || it->count() < 1) return kNaN;
  const Exiv2::Rational r = it->toRational(0);
  return r.second == 0 ? kNaN : static_cast<double>(r.first) / r.second;
}

// "YYYY:MM:DD HH:MM:SS" -> Unix seconds as if UTC.
bool ParseExifDateTime(const std::string& s, double* t) {
  if (s.size() < 19 || s[4] != ':' || s[7] != ':') return false;
  std::string iso = s.substr(0, 19);
  iso[4] = '-';
  iso[7] = '-';
  iso[10] = 'T';
  return ParseIso8601Utc(iso, t);
}

}  // namespace

Result<PhotoGeotag> ReadPhotoGeotag(const std::string& path) {
  PhotoGeotag g;
  try {
    Exiv2::Image::AutoPtr image = Exiv2::ImageFactory::open(path);
    if (image.get() == nullptr) return Status::IoError(path + ": cannot be opened by libexiv2");
    image->readMetadata();
    const Exiv2::ExifData& d = image->exifData();
    if (d.empty()) return g;
    // Position.
    const double lat = Dms(d, "Exif.GPSInfo.GPSLatitude");
    const double lon = Dms(d, "Exif.GPSInfo.GPSLongitude");
    // "V" (void): the receiver had no fix when the photo was taken, whatever the position
    // tags hold; exactly (0, 0) is the placeholder cameras write then (no route lies there).
    const bool void_fix = Text(d, "Exif.GPSInfo.GPSStatus").rfind('V', 0) == 0;
    if (std::isfinite(lat) && std::isfinite(lon) && !void_fix && !(lat == 0.0 && lon == 0.0)) {
      const std::string lat_ref = Text(d, "Exif.GPSInfo.GPSLatitudeRef");
      const std::string lon_ref = Text(d, "Exif.GPSInfo.GPSLongitudeRef");
      g.fix.lat_deg = lat_ref == "S" ? -lat : lat;
      g.fix.lon_deg = lon_ref == "W" ? -lon : lon;
      const double alt = Rational(d, "Exif.GPSInfo.GPSAltitude");
      if (std::isfinite(alt)) {
        const auto ref = d.findKey(Exiv2::ExifKey("Exif.GPSInfo.GPSAltitudeRef"));
        g.fix.alt_m = ref != d.end() && ref->toLong() == 1 ? -alt : alt;
      }
      const double err = Rational(d, "Exif.GPSInfo.GPSHPositioningError");
      if (std::isfinite(err) && err > 0) g.fix.accuracy_m = err;
      MPR_RETURN_IF_ERROR(CheckFix(g.fix, path + ": EXIF GPS"));
    }
    // Time: GPS (UTC) first.
    const std::string gps_date = Text(d, "Exif.GPSInfo.GPSDateStamp");
    const auto gps_time = d.findKey(Exiv2::ExifKey("Exif.GPSInfo.GPSTimeStamp"));
    double day = 0;
    if (gps_date.size() >= 10 && gps_time != d.end() && gps_time->count() == 3 &&
        ParseExifDateTime(gps_date.substr(0, 10) + " 00:00:00", &day)) {
      double tod = 0, scale = 3600;
      bool ok = true;
      for (long i = 0; i < 3; ++i) {
        const Exiv2::Rational r = gps_time->toRational(i);
        if (r.second == 0) {
          ok = false;
          break;
        }
        tod += static_cast<double>(r.first) / r.second * scale;
        scale /= 60;
      }
      if (ok) {
        g.capture_utc_s = day + tod;
        g.time_source = "gps";
        return g;
      }
    }
    double local = 0;
    if (ParseExifDateTime(Text(d, "Exif.Photo.DateTimeOriginal"), &local)) {
      const std::string sub = Text(d, "Exif.Photo.SubSecTimeOriginal");
      if (!sub.empty() && sub.find_first_not_of("0123456789 ") == std::string::npos) {
        local += StrtodC(("0." + sub).c_str(), nullptr);
      }
      const std::string off = Text(d, "Exif.Photo.OffsetTimeOriginal");  // "+02:00"
      int oh = 0, om = 0;
      char sign = 0;
      if (off.size() == 6 && std::sscanf(off.c_str(), "%c%2d:%2d", &sign, &oh, &om) == 3 &&
          (sign == '+' || sign == '-')) {
        g.capture_utc_s = local - (sign == '+' ? 1 : -1) * (oh * 3600.0 + om * 60.0);
        g.time_source = "original+offset";
      } else {
        g.capture_utc_s = local;
        g.time_source = "original (camera clock taken as UTC)";
      }
    }
    return g;
  } catch (const Exiv2::AnyError& e) {
    return Status::ParseError(path + ": EXIF cannot be read: " + e.what());
  } catch (const std::exception& e) {  // libexiv2's own range checks throw standard ones too.
    return Status::ParseError(path + ": EXIF cannot be read: " + e.what());
  }
}

}  // namespace mpr::map
