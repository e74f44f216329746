// Video + GNSS log -> a traversal: frames decoded with OpenCV's video I/O (FFmpeg on Debian),
// chosen every S seconds of video or every M metres walked, written to a folder as images, and
// given a fix interpolated in time from the log (gnss_log.h). Layout facts:
// schemas/traversal_manifest.md, "Video + GNSS log".
//
// Stateless and thread-safe (one call decodes one video; OpenCV may use its own threads).
// Nothing is printed. Frame files are each written atomically (temporary file + rename); when
// the import fails, the frame files it wrote are removed again, and the manifest is written by
// the caller (RunImportJob) only on success.
#pragma once

#include <cstdint>
#include <functional>
#include <string>

#include "mpr/map/core/status.h"
#include "mpr/map/core/traversal.h"
#include "mpr/map/import/gnss_log.h"

namespace mpr::map {

struct VideoImportOptions {
  std::string video;     ///< Video file (any container/codec the FFmpeg build reads). Required.
  std::string gnss_log;  ///< GNSS log (ReadGnssLog). Required.
  GnssLogOptions log;    ///< How to read the log.
  /// UTC time of the first frame, Unix seconds; NaN = the container's creation time (MP4 /
  /// MOV `mvhd` box, seconds since 1904-01-01 UTC; an error for other containers or when it
  /// is zero). Frame k's UTC time = video_start_utc_s + its presentation time (from the
  /// first frame) + time_offset_s.
  double video_start_utc_s = kNaN;
  /// Seconds added to every frame time, finite, e.g. the camera clock's error against GNSS
  /// time (a camera clock running 2 s ahead needs -2). Default 0.
  double time_offset_s = 0.0;
  /// Keep one frame per every_s seconds of video, > 0 (the first frame, then the first frame
  /// at or after each multiple). NaN = not this mode. Exactly one of every_s / every_m.
  double every_s = kNaN;
  /// Keep one frame per every_m metres walked, > 0: the path length along the fixes of all
  /// decoded frames since the last kept frame. Frames without a fix fall back to time: one per
  /// fallback_every_s; the first frame with a fix after frames without one is kept.
  double every_m = kNaN;
  double fallback_every_s = 1.0;  ///< > 0, see every_m.
  FixInterpolationOptions interpolation;  ///< The log's gap limit.
  /// Folder for the frame images, created if missing. Required. Files are named
  /// "<video stem>_<milliseconds from the first frame, 9 digits>.<image_format>".
  std::string frames_dir;
  std::string image_format = "jpg";  ///< "jpg" or "png".
  int jpeg_quality = 95;             ///< [1, 100], for jpg.
  /// A truncated or damaged video (the decoder stops before the container's frame count) is
  /// an error unless this is set; then the frames before the damage are kept (and a warning
  /// says where decoding stopped).
  bool skip_bad_frames = false;
  std::string name;  ///< Traversal name; empty = the video's file stem.
  /// Non-empty: the video (or its pairing with the log) is derived, not recorded; appended to
  /// Traversal::source as "; derived: <note>" (a `# derived:` line in the manifest).
  std::string derived_note;

  /// Names the bad field.
  Status Validate() const;
};

/// What an import found, for the summary line.
struct VideoImportSummary {
  double video_start_utc_s = kNaN;  ///< UTC of the first frame (before time_offset_s).
  std::string start_from;           ///< "option" or "container creation time".
  double fps = kNaN;                ///< Container frame rate.
  int width = 0, height = 0;        ///< Frame size, px.
  int64_t container_frames = 0;     ///< Frame count the container states (0 = unknown).
  int64_t decoded = 0;              ///< Frames decoded.
  int64_t kept = 0;                 ///< Frames written and listed.
  int64_t with_fix = 0;             ///< Kept frames with a fix.
  int64_t outside_log = 0;          ///< Kept frames outside the log's time range (no fix).
  int64_t in_gap = 0;               ///< Kept frames inside a gap > max_gap_s (no fix).
  bool truncated = false;           ///< Decoding stopped early (only with skip_bad_frames).
  std::string log_format;           ///< GnssLog::format.
  int64_t log_points = 0;           ///< Usable points of the log.
  std::string log_details;          ///< GnssLog::details.

  /// One line: "1800 frames decoded (1920x1080, 30 fps), 60 kept, 58 with a fix (2 outside
  /// the log, 0 in gaps > 10 s); log nmea: 3413 points".
  std::string ToString() const;
};

/// Progress: frames decoded so far and the container's frame count (0 = unknown).
using VideoProgress = std::function<void(int64_t decoded, int64_t total)>;

/// Imports the video (see the options). The traversal's frames are the kept frames in video
/// order: id = file name, timestamp_s = UTC Unix seconds, color = absolute image path, fix
/// interpolated (none outside the log or in long gaps). source = "<video> + <log>".
/// Errors: invalid options; log errors (ReadGnssLog); a video that cannot be opened, has no
/// creation time when one is needed, or whose first frame cannot be decoded; a log whose time
/// range does not overlap the video's (the message gives both ranges as UTC); a truncated
/// video without skip_bad_frames (frames decoded vs container count); frame write failures.
Result<Traversal> ImportVideo(const VideoImportOptions& options,
                              VideoImportSummary* summary = nullptr,
                              const VideoProgress& progress = {});

/// The creation time of an MP4 / MOV / 3GP file (`moov/mvhd`), UTC Unix seconds. Errors: not
/// an ISO base media file, no `mvhd`, or a zero creation time (the muxer did not set one).
Result<double> ReadMp4CreationTime(const std::string& path);

}  // namespace mpr::map
