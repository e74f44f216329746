#include "mpr/map/import/import.h"

#include <cmath>
#include <filesystem>
#include <map>
#include <unordered_map>

#include <algorithm>

#include "csv.h"
#include "import_common.h"
#include "mpr/map/core/geodesy.h"
#include "mpr/map/core/text_format.h"
#include "mpr/map/import/exif.h"

namespace fs = std::filesystem;

namespace mpr::map {
namespace {

std::string Where(const std::string& list, const internal::ListEntry& e) {
  return e.line > 0 ? list + ":" + std::to_string(e.line) : list + "/" + e.as_listed;
}

// Reads the GNSS CSV into t's frames. `listed` are the color entries.
Status ApplyGnssCsv(const std::string& csv, const std::vector<internal::ListEntry>& listed,
                    Traversal* t) {
  MPR_ASSIGN_OR_RETURN(std::vector<internal::CsvRecord> records, internal::ReadCsvFile(csv));
  if (records.empty()) return Status::ParseError(csv + ": empty GNSS file (no header)");
  enum { kFile, kLat, kLon, kAlt, kAcc, kTime, kN };
  static const char* kNames[kN] = {"frame_file", "lat_deg",    "lon_deg",
                                   "alt_m",      "accuracy_m", "timestamp_s"};
  int col[kN] = {-1, -1, -1, -1, -1, -1};
  const internal::CsvRecord& header = records[0];
  const std::string hw = csv + ":" + std::to_string(header.line);
  for (size_t i = 0; i < header.fields.size(); ++i) {
    std::string h = header.fields[i];
    if (h == "timestamp" || h == "utc_unix_s") h = "timestamp_s";  // Accepted aliases.
    int c = 0;
    while (c < kN && h != kNames[c]) ++c;
    if (c == kN) {
      return Status::ParseError(hw + ": unknown GNSS column '" + header.fields[i] +
                                "' (known: frame_file,lat_deg,lon_deg,alt_m,accuracy_m,"
                                "timestamp_s)");
    }
    if (col[c] >= 0) return Status::ParseError(hw + ": column '" + h + "' appears twice");
    col[c] = static_cast<int>(i);
  }
  for (int req : {kFile, kLat, kLon}) {
    if (col[req] < 0) {
      return Status::ParseError(hw + ": missing GNSS column '" + kNames[req] +
                                "' (need frame_file,lat_deg,lon_deg)");
    }
  }
  // Lookup tables: as listed, absolute path, file name (-1 = ambiguous).
  std::unordered_map<std::string, int64_t> by_listed, by_abs, by_name;
  for (size_t k = 0; k < listed.size(); ++k) {
    by_listed.emplace(fs::path(listed[k].as_listed).lexically_normal().string(), k);
    by_abs.emplace(listed[k].path, k);
    auto [it, inserted] = by_name.emplace(internal::BaseName(listed[k].path), k);
    if (!inserted) it->second = -1;
  }
  const std::string csv_dir = internal::ParentDir(csv);
  const bool has_time = col[kTime] >= 0;
  if (has_time) {
    for (TraversalFrame& f : t->frames) f.timestamp_s = kNaN;
  }
  std::vector<int> row_of(listed.size(), 0);
  for (size_t r = 1; r < records.size(); ++r) {
    const internal::CsvRecord& rec = records[r];
    const std::string w = csv + ":" + std::to_string(rec.line);
    MPR_RETURN_IF_ERROR(internal::CheckFieldCount(csv, rec, header));
    const std::string& file = rec.fields[col[kFile]];
    if (file.empty()) return Status::ParseError(w + ": empty frame_file");
    int64_t k = -1;
    auto it = by_listed.find(fs::path(file).lexically_normal().string());
    if (it != by_listed.end()) k = it->second;
    if (k < 0) {
      auto a = by_abs.find(internal::AbsolutePath(file, csv_dir));
      if (a != by_abs.end()) k = a->second;
    }
    // By file name only for a bare name: a row with a folder ("winter/x.png") that matches
    // nothing is an error, never silently paired with another folder's "x.png".
    if (k < 0 && file.find('/') == std::string::npos) {
      auto n = by_name.find(file);
      if (n != by_name.end()) {
        if (n->second < 0) {
          return Status::InvalidArgument(w + ": frame_file '" + file +
                                         "' matches several images by file name; give its path "
                                         "as in the image list");
        }
        k = n->second;
      }
    }
    if (k < 0) {
      return Status::InvalidArgument(w + ": frame_file '" + file +
                                     "' names no image of the traversal");
    }
    if (row_of[k] != 0) {
      return Status::InvalidArgument(w + ": second GNSS row for '" + file + "' (first at line " +
                                     std::to_string(row_of[k]) + ")");
    }
    row_of[k] = rec.line;
    auto number = [&](int c, double* out) -> Status {
      *out = kNaN;
      if (col[c] < 0) return Status::Ok();
      const std::string& s = rec.fields[col[c]];
      if (s.empty() && c != kLat && c != kLon) return Status::Ok();
      if (!internal::ParseDouble(s, out)) {
        return Status::ParseError(w + ": " + kNames[c] + " '" + s + "' is not a finite number");
      }
      return Status::Ok();
    };
    GnssFix fix;
    MPR_RETURN_IF_ERROR(number(kLat, &fix.lat_deg));
    MPR_RETURN_IF_ERROR(number(kLon, &fix.lon_deg));
    MPR_RETURN_IF_ERROR(number(kAlt, &fix.alt_m));
    MPR_RETURN_IF_ERROR(number(kAcc, &fix.accuracy_m));
    MPR_RETURN_IF_ERROR(CheckFix(fix, w));
    t->frames[k].fix = fix;
    if (has_time) MPR_RETURN_IF_ERROR(number(kTime, &t->frames[k].timestamp_s));
  }
  return Status::Ok();
}

}  // namespace

Status ImageImportOptions::Validate() const {
  if (images.empty()) return Status::InvalidArgument("images: no image list or folder given");
  if (!(std::isfinite(frame_interval_s) && frame_interval_s > 0)) {
    return Status::InvalidArgument("frame_interval_s: must be finite and > 0");
  }
  if ((!gnss_csv.empty()) + gnss_from_exif + (!gnss_log.empty()) > 1) {
    return Status::InvalidArgument(
        "gnss: give at most one of a GNSS CSV, EXIF geotags and a GNSS log");
  }
  if (!std::isfinite(time_offset_s)) return Status::InvalidArgument("time_offset_s: not finite");
  if (!gnss_log.empty()) {
    Status s = log.Validate();
    if (!s.ok()) return s.WithContext("log");
    MPR_RETURN_IF_ERROR(interpolation.Validate());
  }
  return load.Validate();
}

namespace {

// Fixes and capture times from EXIF (and a log), then frames in capture-time order.
Status ApplyExif(const ImageImportOptions& options, const std::vector<std::string>& where,
                 Traversal* t) {
  GnssLog log;
  if (!options.gnss_log.empty()) {
    MPR_ASSIGN_OR_RETURN(log, ReadGnssLog(options.gnss_log, options.log));
    for (const std::string& w : log.warnings) t->warnings.push_back(w);
  }
  std::vector<size_t> untimed;
  int64_t by_gps = 0, by_clock = 0, by_clock_without_zone = 0;
  for (size_t k = 0; k < t->frames.size(); ++k) {
    TraversalFrame& f = t->frames[k];
    Result<PhotoGeotag> g = ReadPhotoGeotag(f.color_path);
    if (!g.ok()) return g.status().WithContext(where[k]);
    // The offset corrects the camera's clock; a GPS time stamp is satellite time already.
    const bool gps_time = g->time_source == "gps";
    if (std::isfinite(g->capture_utc_s)) {
      by_gps += gps_time ? 1 : 0;
      by_clock += gps_time ? 0 : 1;
      by_clock_without_zone += g->time_source == "original (camera clock taken as UTC)" ? 1 : 0;
    }
    f.timestamp_s = std::isfinite(g->capture_utc_s)
                        ? g->capture_utc_s + (gps_time ? 0.0 : options.time_offset_s)
                        : kNaN;
    if (!std::isfinite(f.timestamp_s)) untimed.push_back(k);
    if (options.gnss_from_exif) {
      f.fix = g->fix;
    } else {
      f.fix = InterpolateFix(log, f.timestamp_s, options.interpolation);
    }
  }
  for (size_t i = 0; i < untimed.size() && i < 5; ++i) {
    t->warnings.push_back(where[untimed[i]] + ": photo has no EXIF capture time" +
                          (options.gnss_log.empty() ? "" : " (no fix from the log)") +
                          "; placed after the timed photos");
  }
  if (untimed.size() > 5) {
    t->warnings.push_back(std::to_string(untimed.size() - 5) +
                          " more photos without an EXIF capture time");
  }
  if (by_clock_without_zone > 0) {
    t->warnings.push_back(
        std::to_string(by_clock_without_zone) +
        " photo(s) timed by the camera clock without a time zone (EXIF DateTimeOriginal, no "
        "OffsetTimeOriginal), taken as UTC" +
        (options.time_offset_s != 0.0 ? " + the time offset (" + Num(options.time_offset_s) + " s)"
                                      : "; set a time offset if the camera was not on UTC"));
  }
  if (options.time_offset_s != 0.0 && by_gps > 0 && by_clock == 0) {
    t->warnings.push_back("the time offset (" + Num(options.time_offset_s) +
                          " s) was not applied: every timed photo has a GPS time stamp "
                          "(satellite time)");
  }
  if (by_gps > 0 && by_clock > 0) {
    t->warnings.push_back("mixed capture times: " + std::to_string(by_gps) +
                          " photo(s) by their GPS time stamp (not shifted by the time offset), " +
                          std::to_string(by_clock) + " by the camera clock");
  }
  std::stable_sort(
      t->frames.begin(), t->frames.end(), [](const TraversalFrame& a, const TraversalFrame& b) {
        const bool ta = std::isfinite(a.timestamp_s), tb = std::isfinite(b.timestamp_s);
        if (ta != tb) return ta;
        return ta && a.timestamp_s < b.timestamp_s;
      });
  if (!options.gnss_log.empty() && t->NumFixes() == 0) {
    return Status::InvalidArgument(
        "no photo of " + options.images + " got a fix from the GNSS log " + options.gnss_log +
        " (" + FormatIso8601Utc(log.start_s()) + " .. " + FormatIso8601Utc(log.end_s()) +
        "); check the photos' capture times and the time offset");
  }
  return Status::Ok();
}

}  // namespace

Result<Traversal> ImportImages(const ImageImportOptions& options) {
  MPR_RETURN_IF_ERROR(options.Validate());
  MPR_ASSIGN_OR_RETURN(std::vector<internal::ListEntry> color,
                       internal::ReadImageListOrFolder(options.images));
  std::vector<internal::ListEntry> depth, infrared;
  if (!options.depth.empty()) {
    MPR_ASSIGN_OR_RETURN(depth, internal::ReadImageListOrFolder(options.depth));
    if (depth.size() != color.size()) {
      return Status::Mismatch(options.depth + ": " + std::to_string(depth.size()) +
                              " depth images, but " + options.images + " has " +
                              std::to_string(color.size()) + " color images (they pair by order)");
    }
  }
  if (!options.infrared.empty()) {
    MPR_ASSIGN_OR_RETURN(infrared, internal::ReadImageListOrFolder(options.infrared));
    if (infrared.size() != color.size()) {
      return Status::Mismatch(options.infrared + ": " + std::to_string(infrared.size()) +
                              " infrared images, but " + options.images + " has " +
                              std::to_string(color.size()) + " color images (they pair by order)");
    }
  }
  Traversal t;
  t.name = options.name;
  const std::string src = internal::AbsolutePath(options.images, ".");
  if (t.name.empty()) {
    std::error_code ec;
    t.name = fs::is_directory(src, ec) ? internal::BaseName(src) : internal::FileStem(src);
  }
  t.source = src;
  std::vector<std::string> where;
  for (size_t k = 0; k < color.size(); ++k) {
    TraversalFrame f;
    f.id = fs::path(color[k].as_listed).lexically_normal().string();
    f.timestamp_s = static_cast<double>(k) * options.frame_interval_s;
    f.color_path = color[k].path;
    if (!depth.empty()) f.depth_path = depth[k].path;
    if (!infrared.empty()) f.infrared_path = infrared[k].path;
    t.frames.push_back(std::move(f));
    where.push_back(Where(options.images, color[k]));
  }
  {
    // Duplicates and empty ids first, so GNSS rows are matched against distinct frames.
    Traversal probe;
    probe.frames = t.frames;
    MPR_RETURN_IF_ERROR(internal::CheckFramesAndWarn(options.images, where, &probe));
  }
  if (!options.gnss_csv.empty()) {
    MPR_RETURN_IF_ERROR(ApplyGnssCsv(options.gnss_csv, color, &t));
  }
  MPR_RETURN_IF_ERROR(internal::CheckFramesAndWarn(options.images, where, &t));
  // Depth/infrared images are named by their own lists in errors.
  for (size_t k = 0; k < t.frames.size(); ++k) {
    MPR_RETURN_IF_ERROR(
        internal::CheckImage(t.frames[k].color_path, "color", where[k], options.load));
    if (!depth.empty()) {
      MPR_RETURN_IF_ERROR(internal::CheckImage(t.frames[k].depth_path, "depth",
                                               Where(options.depth, depth[k]), options.load));
    }
    if (!infrared.empty()) {
      MPR_RETURN_IF_ERROR(internal::CheckImage(t.frames[k].infrared_path, "infrared",
                                               Where(options.infrared, infrared[k]), options.load));
    }
  }
  if (options.gnss_from_exif || !options.gnss_log.empty()) {
    MPR_RETURN_IF_ERROR(ApplyExif(options, where, &t));
  }
  return t;
}

}  // namespace mpr::map
