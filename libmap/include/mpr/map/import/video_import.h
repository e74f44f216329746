// Video + GNSS log -> a traversal: frames decoded with OpenCV's video I/O (FFmpeg on Debian),
// chosen every S seconds of video or every M metres walked, written to a folder as images, and
// given a fix interpolated in time from the log (gnss_log.h). Layout facts:
// schemas/traversal_manifest.md, "Video + GNSS log".
//
// Stateless and thread-safe (one call decodes one video; OpenCV may use its own threads),
// except that at_keyframes sets an environment variable for the moment of one open (see there).
// Nothing is printed. Frame files are written under temporary names and renamed into place
// together when the import succeeds (AtomicOutputBatch); when it fails the folder is as it was,
// an earlier import's frames of the same names included, and the manifest is written by the
// caller (RunImportJob) only on success.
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
  /// With every_s: take the frames at keyframes instead of decoding every frame. The marks
  /// are k * every_s seconds from the first frame (k = 0, 1, ..., up to the last frame, half a
  /// frame late counting); each mark gets the keyframe nearest to it (ties: the earlier) when
  /// one lies within keyframe_tolerance_s of it, else its exact frame (the first frame at or
  /// after it, as without this option) decoded from a second capture that seeks there. A
  /// keyframe serves one mark: when the mark before took the nearest one, the other keyframe
  /// around the mark is used if it is within the tolerance, else the exact frame. Only
  /// keyframes and the frames up to such exact frames are decoded (FFmpeg's decoder with
  /// skip_frame = nonkey, which OpenCV 4.6 takes from the "avdiscard" key of the
  /// OPENCV_FFMPEG_CAPTURE_OPTIONS environment variable: ImportVideo sets it for one open and
  /// restores it, so other threads must not read or write the environment meanwhile). Frame
  /// times stay the frames' own presentation times; the fixes are interpolated at them. A
  /// demuxing pass (no decoding) first lists the keyframe packets: when the marks without a
  /// keyframe within the tolerance would cost more seeks than decoding every frame saves, or
  /// the video does not start with a keyframe, or the keyframe decoder misbehaves, every frame
  /// is decoded as without this option (a warning says why). Truncation is then detected from
  /// the packet count instead of the decoded frames. Not with every_m.
  bool at_keyframes = false;
  /// With at_keyframes: the farthest a keyframe may be from its mark, seconds, in (0,
  /// every_s / 2]; NaN = every_s / 2.
  double keyframe_tolerance_s = kNaN;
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
  /// Frame count from the container (0 = unknown): stated by AVI and by MP4/MOV without movie
  /// fragments (container_frames_exact); otherwise FFmpeg's estimate, duration x fps, where the
  /// duration is the container's and may include audio beyond the last video frame.
  int64_t container_frames = 0;
  bool container_frames_exact = false;
  int64_t video_frames = 0;  ///< Frames in the video as read (decoded, or demuxed).
  int64_t decoded = 0;       ///< Frames decoded (grabbed; a seek decodes more inside).
  /// "every frame" or "keyframes" (at_keyframes used; a fallback leaves "every frame").
  std::string frame_choice;
  int64_t keyframes = 0;    ///< Keyframes in the video (at_keyframes only).
  int64_t exact_marks = 0;  ///< Marks without a keyframe near them (at_keyframes).
  int64_t kept = 0;         ///< Frames written and listed.
  int64_t with_fix = 0;     ///< Kept frames with a fix.
  int64_t outside_log = 0;  ///< Kept frames outside the log's time range (no fix).
  int64_t in_gap = 0;       ///< Kept frames inside a gap > max_gap_s (no fix).
  bool truncated = false;   ///< Decoding stopped early (only with skip_bad_frames).
  std::string log_format;   ///< GnssLog::format.
  int64_t log_points = 0;   ///< Usable points of the log.
  std::string log_details;  ///< GnssLog::details.

  /// One line: "1800 video frames decoded (1920x1080, 30 fps), 60 kept, 58 with a fix (2
  /// outside the log, 0 in gaps); ..."; at keyframes "1800 video frames with 61 keyframes
  /// (...), 83 decoded (keyframes, and the frames up to 2 marks without a keyframe near), 60
  /// kept, ...".
  std::string ToString() const;
};

/// Progress: frames decoded (at_keyframes: passed over) so far and the container's frame count
/// (0 = unknown).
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

/// Whether the video file's container states its frame count, so that OpenCV's
/// CAP_PROP_FRAME_COUNT (FFmpeg's nb_frames when set, else round(duration x fps)) is a count and
/// not an estimate: AVI, and MP4/MOV without movie fragments. False for Matroska/WebM, MPEG-TS,
/// FLV, fragmented MP4 and unreadable files, whose count is the container's duration x fps; that
/// duration may include audio past the last video frame, so a shorter read is no proof of a cut
/// file. Reads the file's box headers only.
bool VideoContainerCountsFrames(const std::string& path);

}  // namespace mpr::map
