#include "mpr/map/import/derived_gnss.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>

#include "csv.h"
#include "import_common.h"
#include "mpr/map/core/geodesy.h"
#include "mpr/map/core/text_format.h"

namespace mpr::map {
namespace {

// Uniform in [0, 1) from the top 53 bits (the standard fixes mt19937_64's output sequence;
// std::uniform_real_distribution's algorithm is implementation-defined, so we do not use it).
double Uniform01(std::mt19937_64& rng) { return static_cast<double>(rng() >> 11) * 0x1.0p-53; }

// Standard normal by Box-Muller (one value per call; simple and reproducible).
double Normal(std::mt19937_64& rng) {
  const double u1 = 1.0 - Uniform01(rng);  // (0, 1]
  const double u2 = Uniform01(rng);
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * M_PI * u2);
}

}  // namespace

Result<GnssTrack> ReadGnssTrack(const std::string& path) {
  MPR_ASSIGN_OR_RETURN(std::vector<internal::CsvRecord> records, internal::ReadCsvFile(path));
  if (records.empty()) return Status::ParseError(path + ": empty track file (no header)");
  int lat_c = -1, lon_c = -1, t_c = -1, alt_c = -1;
  const internal::CsvRecord& h = records[0];
  for (size_t i = 0; i < h.fields.size(); ++i) {
    const std::string& f = h.fields[i];
    if (f == "lat" || f == "lat_deg") lat_c = static_cast<int>(i);
    if (f == "lon" || f == "lon_deg") lon_c = static_cast<int>(i);
    if (f == "utc_unix_s" || f == "timestamp_s") t_c = static_cast<int>(i);
    if (f == "alt_m") alt_c = static_cast<int>(i);
  }
  if (lat_c < 0 || lon_c < 0) {
    return Status::ParseError(path + ":" + std::to_string(h.line) +
                              ": header lacks lat/lat_deg and lon/lon_deg columns");
  }
  GnssTrack track;
  track.source = internal::AbsolutePath(path, ".");
  for (size_t r = 1; r < records.size(); ++r) {
    const internal::CsvRecord& rec = records[r];
    const std::string w = path + ":" + std::to_string(rec.line);
    MPR_RETURN_IF_ERROR(internal::CheckFieldCount(path, rec, h));
    if (rec.fields[lat_c].empty() && rec.fields[lon_c].empty()) continue;
    GnssFix fix;
    if (!internal::ParseDouble(rec.fields[lat_c], &fix.lat_deg) ||
        !internal::ParseDouble(rec.fields[lon_c], &fix.lon_deg)) {
      return Status::ParseError(w + ": latitude/longitude is not a finite number");
    }
    if (alt_c >= 0 && !rec.fields[alt_c].empty() &&
        !internal::ParseDouble(rec.fields[alt_c], &fix.alt_m)) {
      return Status::ParseError(w + ": alt_m '" + rec.fields[alt_c] + "' is not a number");
    }
    MPR_RETURN_IF_ERROR(CheckFix(fix, w));
    double t = kNaN;
    if (t_c >= 0 && !rec.fields[t_c].empty() && !internal::ParseDouble(rec.fields[t_c], &t)) {
      return Status::ParseError(w + ": time '" + rec.fields[t_c] + "' is not a number");
    }
    const double step = track.fixes.empty() ? 0.0
                                            : GeodesicDistanceM(track.fixes.back().lat_deg,
                                                                track.fixes.back().lon_deg,
                                                                fix.lat_deg, fix.lon_deg);
    track.arc_length_m.push_back(track.arc_length_m.empty() ? 0.0
                                                            : track.arc_length_m.back() + step);
    track.fixes.push_back(fix);
    track.utc_unix_s.push_back(t);
  }
  if (track.fixes.size() < 2) {
    return Status::InvalidArgument(path + ": track has " + std::to_string(track.fixes.size()) +
                                   " samples; at least 2 are needed");
  }
  if (!(track.length_m() > 0)) return Status::InvalidArgument(path + ": track has zero length");
  return track;
}

Status DeriveTrackOptions::Validate() const {
  if (!(std::isfinite(speed_mps) && speed_mps > 0)) {
    return Status::InvalidArgument("speed_mps: must be finite and > 0");
  }
  if (!(std::isfinite(frame_interval_s) && frame_interval_s > 0)) {
    return Status::InvalidArgument("frame_interval_s: must be finite and > 0");
  }
  return Status::Ok();
}

Status DeriveGnssFromTrack(const GnssTrack& track, const DeriveTrackOptions& options,
                           Traversal* t) {
  MPR_RETURN_IF_ERROR(options.Validate());
  if (t->frames.empty()) return Status::InvalidArgument("derive gnss: traversal has no frames");
  if (track.fixes.size() < 2 || track.arc_length_m.size() != track.fixes.size() ||
      !(track.length_m() > 0)) {
    return Status::InvalidArgument("derive gnss: track " + track.source +
                                   " has fewer than 2 samples or zero length");
  }
  const size_t n = t->frames.size();
  const double length = track.length_m();
  const double spacing = options.fit_to_track ? (n > 1 ? length / static_cast<double>(n - 1) : 0.0)
                                              : options.speed_mps * options.frame_interval_s;
  const double span = spacing * static_cast<double>(n - 1);
  if (span > length * (1 + 1e-12)) {
    return Status::InvalidArgument(
        "derive gnss: the traversal spans " + Num(span, 6) + " m (" + std::to_string(n) +
        " frames x " + Num(spacing, 6) + " m), longer than track " + track.source + " (" +
        Num(length, 6) + " m); lower the speed or fit the traversal to the track");
  }
  std::mt19937_64 rng(options.seed);
  const double start = options.seed == 0 ? 0.0 : Uniform01(rng) * std::max(0.0, length - span);
  size_t seg = 0;
  for (size_t k = 0; k < n; ++k) {
    const double s = std::min(start + spacing * static_cast<double>(k), length);
    while (seg + 2 < track.fixes.size() && track.arc_length_m[seg + 1] < s) ++seg;
    // Skip zero-length segments (repeated fixes while standing still) forward.
    const double a = track.arc_length_m[seg], b = track.arc_length_m[seg + 1];
    const double frac = b > a ? std::clamp((s - a) / (b - a), 0.0, 1.0) : 0.0;
    GnssFix fix = GeodesicInterpolate(track.fixes[seg], track.fixes[seg + 1], frac);
    fix.accuracy_m = kNaN;
    t->frames[k].fix = fix;
  }
  t->source += "; derived: gnss laid along track " + track.source + " (start " + Num(start, 6) +
               " m, spacing " + Num(spacing, 6) + " m, " +
               (options.fit_to_track ? std::string("fit to track")
                                     : "speed " + Num(options.speed_mps, 6) + " m/s x " +
                                           Num(options.frame_interval_s, 6) + " s") +
               ", seed " + std::to_string(options.seed) + ")";
  return Status::Ok();
}

Status GnssNoiseOptions::Validate() const {
  if (!(std::isfinite(sigma_m) && sigma_m >= 0)) {
    return Status::InvalidArgument("sigma_m: must be finite and >= 0");
  }
  if (!(std::isfinite(correlation_time_s) && correlation_time_s > 0)) {
    return Status::InvalidArgument("correlation_time_s: must be finite and > 0");
  }
  if (!(std::isfinite(frame_interval_s) && frame_interval_s > 0)) {
    return Status::InvalidArgument("frame_interval_s: must be finite and > 0");
  }
  return Status::Ok();
}

double SigmaFromCrossPassMedian(double median_cross_pass_dist_m) {
  // Median of a Rayleigh variable with per-axis sigma s is s * sqrt(2 ln 2); the difference of
  // two independent passes has per-axis sigma sqrt(2) * sigma.
  return median_cross_pass_dist_m / (std::sqrt(2.0) * std::sqrt(2.0 * std::log(2.0)));
}

Status AddGnssNoise(const GnssNoiseOptions& options, Traversal* t) {
  MPR_RETURN_IF_ERROR(options.Validate());
  if (t->NumFixes() == 0) {
    return Status::InvalidArgument("gnss noise: traversal " + t->source + " has no GNSS fix");
  }
  const size_t n = t->frames.size();
  bool use_time = true;
  for (size_t k = 0; k < n && use_time; ++k) {
    use_time = std::isfinite(t->frames[k].timestamp_s) &&
               (k == 0 || t->frames[k].timestamp_s > t->frames[k - 1].timestamp_s);
  }
  std::mt19937_64 rng(options.seed);
  double x = 0, y = 0;
  for (size_t k = 0; k < n; ++k) {
    const double ne = Normal(rng), nn = Normal(rng);
    if (k == 0) {
      x = options.sigma_m * ne;
      y = options.sigma_m * nn;
    } else {
      const double dt = use_time ? t->frames[k].timestamp_s - t->frames[k - 1].timestamp_s
                                 : options.frame_interval_s;
      const double phi = std::exp(-dt / options.correlation_time_s);
      const double innov = std::sqrt(std::max(0.0, 1.0 - phi * phi)) * options.sigma_m;
      x = phi * x + innov * ne;
      y = phi * y + innov * nn;
    }
    TraversalFrame& f = t->frames[k];
    if (!f.fix.valid()) continue;
    f.fix = OffsetByMetres(f.fix, x, y);
    if (options.set_accuracy && options.sigma_m > 0) f.fix.accuracy_m = options.sigma_m * M_SQRT2;
  }
  t->source += "; derived: gnss noise (Gauss-Markov per axis, sigma " + Num(options.sigma_m, 6) +
               " m, correlation " + Num(options.correlation_time_s, 6) + " s, dt from " +
               (use_time ? std::string("timestamps")
                         : "frame interval " + Num(options.frame_interval_s, 6) + " s") +
               ", seed " + std::to_string(options.seed) + ")";
  return Status::Ok();
}

std::vector<std::string> DerivedNotes(const Traversal& t) {
  std::vector<std::string> notes;
  size_t pos = 0;
  while ((pos = t.source.find("; derived:", pos)) != std::string::npos) {
    const size_t begin = pos + 2;
    size_t end = t.source.find("; derived:", begin);
    notes.push_back(
        t.source.substr(begin, end == std::string::npos ? std::string::npos : end - begin));
    pos = begin;
  }
  return notes;
}

}  // namespace mpr::map
