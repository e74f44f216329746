// Traversal import: manifests (schemas/traversal_manifest.md), the OpenMPR dataset layout and
// image lists/folders with an optional GNSS CSV, plus one autodetecting loader every tool uses.
//
// All functions are stateless and thread-safe; they read files and never print. Bad input is a
// Status naming the file and (1-based) line; non-fatal findings (e.g. non-monotonic timestamps)
// go into Traversal::warnings as "<file>:<line>: <text>". Image paths in a returned Traversal
// are absolute. Images are opened through OpenCV imgcodecs (a private dependency).
#pragma once

#include <string>

#include "mpr/map/core/status.h"
#include "mpr/map/core/traversal.h"
#include "mpr/map/import/gnss_log.h"

namespace mpr::map {

/// Options shared by every importer.
struct LoadOptions {
  /// Check that every image (color, depth, infrared) exists and that OpenCV has a decoder for
  /// its content (cv::haveImageReader reads the file's signature); off = only check that the
  /// files exist (faster on huge traversals).
  bool check_images = true;
  /// Also decode every image fully (slow; catches truncated files and, for depth, checks that
  /// it is one channel of 8 or 16 bits). Implies check_images.
  bool decode_images = false;
  /// Check that every image exists (and is a regular file). Off only together with
  /// check_images and decode_images off: the paths are taken as written, and whoever reads the
  /// images deals with a missing one (mapbuild --skip-bad-frames skips and records it).
  bool check_exists = true;

  /// InvalidArgument when check_exists is off but check_images or decode_images is on.
  Status Validate() const {
    if (!check_exists && (check_images || decode_images)) {
      return Status::InvalidArgument(
          "LoadOptions: checking or decoding images needs check_exists (they must exist)");
    }
    return Status::Ok();
  }
};

/// Reads a traversal manifest (CSV, schemas/traversal_manifest.md). Relative image paths are
/// made absolute relative to the manifest's directory. `# derived: ...` comment lines are
/// appended to Traversal::source ("<path>; derived: ..."), so derived GNSS stays labelled.
/// Errors: unreadable file, malformed CSV, missing/unknown/duplicate columns, bad values, empty
/// traversal, duplicate frame id, missing or unreadable image (with check_images) — each
/// naming file:line.
Result<Traversal> ReadManifest(const std::string& path, const LoadOptions& options = {});

/// Writes `t` as a manifest, atomically (temporary file + rename). Paths under the manifest's
/// directory are written relative to it, others absolute. Derived-data notes in t.source
/// ("; derived: ...") become `# derived: ...` comment lines. Optional columns that no frame
/// uses are omitted. Numbers are written with round-trip precision. Error: empty traversal,
/// invalid frames (empty id/color path, duplicate id, bad fix), or I/O failure.
Status WriteManifest(const Traversal& t, const std::string& path);

/// Imports an OpenMPR dataset folder (`<prefix>color.png`, `<prefix>depth.png`,
/// `<prefix>rightIR.png`, tab-separated `of.txt`; layout in schemas/traversal_manifest.md,
/// section "OpenMPR layout"). Frames are paired by numeric prefix, sorted numerically; row k of
/// of.txt gives frame k's NMEA lat/lon. The ground-truth / key-position column is not part of
/// a Traversal (read it with ReadGroundTruth). Timestamps are frame index * 1 s (the paper
/// records one frame per second). Errors: no of.txt, a prefix missing one of its three images,
/// row count != frame count, malformed of.txt rows (file:line), unreadable images.
Result<Traversal> ImportOpenMpr(const std::string& dir, const LoadOptions& options = {});

/// Where an image traversal comes from.
struct ImageImportOptions {
  /// Color images: a list file (one path per line, relative to the list's folder, `#`
  /// comments and blank lines skipped) or a folder (every file with an image extension,
  /// .png/.jpg/.jpeg/.bmp/.tif/.tiff/.ppm/.pgm/.pnm/.webp/.jp2/.exr/.hdr, sorted by natural
  /// order: digit runs compare numerically). Required.
  std::string images;
  /// Optional GNSS CSV with a header naming frame_file, lat_deg, lon_deg and optionally alt_m,
  /// accuracy_m, timestamp_s. frame_file is matched against the image path as listed, then
  /// relative to the CSV's folder, then, if it is a bare file name without a folder, by file
  /// name (must then be unique). Frames without a row have no fix (and, when the CSV has a
  /// timestamp column, no timestamp). Empty = no GNSS.
  std::string gnss_csv;
  /// Optional depth images, list file or folder; paired with color by order, equal count.
  std::string depth;
  /// Optional near-infrared images, list file or folder; paired by order, equal count.
  std::string infrared;
  /// Seconds between frames, > 0, used for timestamps (frame index * interval) when the GNSS
  /// CSV gives none.
  double frame_interval_s = 1.0;
  /// Traversal name; empty = stem of the list file or folder name.
  std::string name;
  /// Image checking (see LoadOptions).
  LoadOptions load;
  /// Geotagged photos: each image's fix and capture time come from its EXIF (ReadPhotoGeotag,
  /// exif.h); a photo without GPS gets no fix. Excludes gnss_csv.
  bool gnss_from_exif = false;
  /// Photos matched to a GNSS log by EXIF capture time (+ time_offset_s): the fix is
  /// interpolated in the log (InterpolateFix, with `interpolation`). Excludes gnss_csv and
  /// gnss_from_exif. Empty = none.
  std::string gnss_log;
  GnssLogOptions log;                     ///< How to read gnss_log.
  FixInterpolationOptions interpolation;  ///< Gap limit for gnss_log.
  /// Seconds added to the capture times that come from the camera's clock (EXIF
  /// DateTimeOriginal, with or without OffsetTimeOriginal), finite: e.g. -7200 for a camera on
  /// UTC+2 without an offset tag, or a clock found to run 40 s late. A GPS time stamp
  /// (GPSDateStamp + GPSTimeStamp) is satellite time and is not shifted. The traversal's
  /// warnings count photos timed by a clock without a time zone (taken as UTC) and a set that
  /// mixes GPS and camera-clock times.
  double time_offset_s = 0.0;

  /// With gnss_from_exif or gnss_log, frames are ordered by capture time (stable; photos
  /// without one keep their list order after all timed photos, with a warning) and
  /// timestamp_s is the UTC capture time (NaN without one).

  /// Names the bad field: empty images, frame_interval_s not finite and > 0, conflicting GNSS
  /// sources.
  Status Validate() const;
};

/// Imports an image list/folder with optional GNSS, depth and infrared (see the options).
/// Frame ids are the color image paths as listed (lexically normalised) for a list, the file
/// names for a folder. Traversal::source is the absolute list/folder path.
/// Errors name the file and line: missing/unreadable image, duplicate frame, depth/infrared
/// count mismatch, GNSS row naming an unknown image or repeating one, missing GNSS columns,
/// lat/lon out of range or NaN, empty traversal. Non-monotonic GNSS timestamps are a warning.
Result<Traversal> ImportImages(const ImageImportOptions& options);

/// Loads a traversal from any supported layout, autodetected:
///  - a folder containing of.txt (or the of.txt file itself) -> ImportOpenMpr;
///  - another folder -> ImportImages on the folder (no GNSS);
///  - a file whose first non-comment line is a CSV header with frame_id and color ->
///    ReadManifest;
///  - another .csv file -> error (e.g. a GNSS CSV, which goes with an image list);
///  - any other file -> an image list -> ImportImages (no GNSS).
/// When nothing fits, the error lists the layouts tried and why each was rejected.
Result<Traversal> LoadTraversal(const std::string& path, const LoadOptions& options = {});

}  // namespace mpr::map
