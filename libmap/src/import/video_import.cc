#include "mpr/map/import/video_import.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <limits>
#include <memory>
#include <mutex>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/videoio.hpp>

#include "import_common.h"
#include "mpr/map/core/file_util.h"
#include "mpr/map/core/geodesy.h"
#include "mpr/map/core/text_format.h"

namespace fs = std::filesystem;

namespace mpr::map {
namespace {

// Seconds from 1904-01-01 (the ISO base media file epoch) to 1970-01-01.
constexpr double kMp4EpochToUnixS = 2082844800.0;

uint64_t BigEndian(const unsigned char* p, int bytes) {
  uint64_t v = 0;
  for (int i = 0; i < bytes; ++i) v = (v << 8) | p[i];
  return v;
}

std::string Range(double a, double b) { return FormatIso8601Utc(a) + " .. " + FormatIso8601Utc(b); }

// An ISO base media (MP4/MOV) box header.
struct BoxHeader {
  std::string type;
  uint64_t size = 0;    // the whole box, bytes (a size of 0 = to `end`, resolved)
  uint64_t header = 8;  // 8, or 16 with a 64-bit size
};

// Reads the box header at `pos` of a box that lies within `end`; false when it cannot be read.
// The size is not checked against `end` (the callers say what a bad one means).
bool ReadBoxHeader(std::ifstream& in, uint64_t pos, uint64_t end, BoxHeader* b) {
  unsigned char h[16];
  in.seekg(static_cast<std::streamoff>(pos));
  if (!in.read(reinterpret_cast<char*>(h), 8)) return false;
  b->size = BigEndian(h, 4);
  b->type.assign(reinterpret_cast<char*>(h + 4), 4);
  b->header = 8;
  if (b->size == 1) {
    if (!in.read(reinterpret_cast<char*>(h + 8), 8)) return false;
    b->size = BigEndian(h + 8, 8);
    b->header = 16;
  } else if (b->size == 0) {
    b->size = end - pos;
  }
  return true;
}

// Whether a file's first box can start an ISO base media file.
bool IsFirstIsoBox(const std::string& type) {
  return type == "ftyp" || type == "moov" || type == "mdat" || type == "free" || type == "wide" ||
         type == "skip";
}

}  // namespace

Result<double> ReadMp4CreationTime(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return Status::NotFound(path + ": cannot be opened");
  in.seekg(0, std::ios::end);
  const uint64_t size = static_cast<uint64_t>(in.tellg());
  // Walk the boxes: top level until moov, then moov's children until mvhd.
  uint64_t pos = 0, end = size;
  bool in_moov = false;
  while (pos + 8 <= end) {
    BoxHeader b;
    if (!ReadBoxHeader(in, pos, end, &b)) break;
    const std::string& type = b.type;
    const uint64_t box = b.size, header = b.header;
    if (box < header || box > end - pos) {  // (pos + box could wrap for a 64-bit size.)
      return Status::Corrupt(path + ": MP4 box '" + type + "' at byte " + std::to_string(pos) +
                             " has a bad size");
    }
    if (!in_moov && pos == 0 && !IsFirstIsoBox(type)) {
      return Status::InvalidArgument(path +
                                     ": not an MP4/MOV file (no ISO base media boxes), "
                                     "so it has no creation time to read");
    }
    if (!in_moov && type == "moov") {
      in_moov = true;
      end = pos + box;
      pos += header;
      continue;
    }
    if (in_moov && type == "mvhd") {
      unsigned char b[12];
      if (!in.read(reinterpret_cast<char*>(b), 12)) break;
      const uint64_t created = b[0] == 1 ? BigEndian(b + 4, 8) : BigEndian(b + 4, 4);
      if (created == 0) {
        return Status::NotFound(path + ": the MP4 'mvhd' creation time is not set (0)");
      }
      return static_cast<double>(created) - kMp4EpochToUnixS;
    }
    pos += box;
  }
  return Status::NotFound(path + ": no MP4/MOV 'moov/mvhd' box, so no creation time");
}

// AVI counts its frames in its headers, ISO BMFF (MP4/MOV) lists every frame in its sample
// tables unless it is fragmented ('mvex' in moov, 'moof' at the top level).
bool VideoContainerCountsFrames(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  unsigned char h[16];
  if (!in || !in.read(reinterpret_cast<char*>(h), 12)) return false;
  if (std::string(reinterpret_cast<char*>(h), 4) == "RIFF" &&
      std::string(reinterpret_cast<char*>(h + 8), 4) == "AVI ") {
    return true;
  }
  in.seekg(0, std::ios::end);
  const uint64_t size = static_cast<uint64_t>(in.tellg());
  uint64_t pos = 0, end = size;
  bool in_moov = false, iso = false, moov_seen = false;
  while (pos + 8 <= end) {
    BoxHeader b;
    if (!ReadBoxHeader(in, pos, end, &b)) return false;
    const std::string& type = b.type;
    const uint64_t box = b.size, header = b.header;
    if (box < header || box > end - pos) return false;
    if (pos == 0 && !in_moov) {
      iso = IsFirstIsoBox(type);
      if (!iso) return false;
    }
    if (type == "moof" || (in_moov && type == "mvex")) return false;
    if (!in_moov && type == "moov") {
      in_moov = moov_seen = true;
      end = pos + box;
      pos += header;
      continue;
    }
    pos += box;
    if (in_moov && pos >= end) {  // Back to the top level after moov's last child.
      in_moov = false;
      pos = end;
      end = size;
    }
  }
  return iso && moov_seen;
}

Status VideoImportOptions::Validate() const {
  if (video.empty()) return Status::InvalidArgument("video: empty");
  if (gnss_log.empty()) return Status::InvalidArgument("gnss_log: empty");
  {
    Status s = log.Validate();
    if (!s.ok()) return s.WithContext("log");
  }
  if (!(std::isnan(video_start_utc_s) || std::isfinite(video_start_utc_s))) {
    return Status::InvalidArgument("video_start_utc_s: not finite");
  }
  if (!std::isfinite(time_offset_s)) return Status::InvalidArgument("time_offset_s: not finite");
  const bool by_time = !std::isnan(every_s), by_distance = !std::isnan(every_m);
  if (by_time == by_distance) {
    return Status::InvalidArgument("every_s / every_m: give exactly one of them");
  }
  if (by_time && !(std::isfinite(every_s) && every_s > 0)) {
    return Status::InvalidArgument("every_s: " + Num(every_s) + " must be finite and > 0");
  }
  if (by_distance && !(std::isfinite(every_m) && every_m > 0)) {
    return Status::InvalidArgument("every_m: " + Num(every_m) + " must be finite and > 0");
  }
  if (!(std::isfinite(fallback_every_s) && fallback_every_s > 0)) {
    return Status::InvalidArgument("fallback_every_s: " + Num(fallback_every_s) +
                                   " must be finite and > 0");
  }
  {
    Status s = interpolation.Validate();
    if (!s.ok()) return s.WithContext("interpolation");
  }
  if (frames_dir.empty()) return Status::InvalidArgument("frames_dir: empty");
  if (derived_note.find_first_of("\r\n") != std::string::npos) {
    return Status::InvalidArgument("derived_note: must be one line");
  }
  if (image_format != "jpg" && image_format != "png") {
    return Status::InvalidArgument("image_format: " + Quote(image_format) + " is not jpg or png");
  }
  if (at_keyframes && !by_time) {
    return Status::InvalidArgument("at_keyframes: needs every_s (frames chosen by time)");
  }
  if (!std::isnan(keyframe_tolerance_s)) {
    if (!at_keyframes) return Status::InvalidArgument("keyframe_tolerance_s: needs at_keyframes");
    if (!(keyframe_tolerance_s > 0 && keyframe_tolerance_s <= 0.5 * every_s)) {
      return Status::InvalidArgument("keyframe_tolerance_s: " + Num(keyframe_tolerance_s) +
                                     " is outside (0, every_s / 2 = " + Num(0.5 * every_s) + "]");
    }
  }
  if (jpeg_quality < 1 || jpeg_quality > 100) {
    return Status::InvalidArgument("jpeg_quality: " + std::to_string(jpeg_quality) +
                                   " is outside [1, 100]");
  }
  return Status::Ok();
}

std::string VideoImportSummary::ToString() const {
  const std::string fps_text = Num(fps, 6);
  const std::string size_fps = std::to_string(width) + "x" + std::to_string(height) + ", " +
                               fps_text + " fps" + (truncated ? ", truncated" : "");
  std::string s = frame_choice == "keyframes"
                      ? std::to_string(video_frames) + " video frames with " +
                            std::to_string(keyframes) + " keyframes (" + size_fps + "), " +
                            std::to_string(decoded) + " decoded (keyframes, and the frames up to " +
                            std::to_string(exact_marks) + " marks without a keyframe near)"
                      : std::to_string(decoded) + " video frames decoded (" + size_fps + ")";
  s += ", " + std::to_string(kept) + " kept, " + std::to_string(with_fix) + " with a GNSS fix (" +
       std::to_string(outside_log) + " outside the log, " + std::to_string(in_gap) +
       " in gaps); start " + FormatIso8601Utc(video_start_utc_s) + " from " + start_from +
       "; log " + log_format + ": " + std::to_string(log_points) + " points";
  if (!log_details.empty()) s += " (" + log_details + ")";
  return s;
}

namespace {

// What the exact and the keyframe pass share.
struct ImportContext {
  const VideoImportOptions* options = nullptr;
  const GnssLog* log = nullptr;
  double t0 = 0;                        // UTC of the first frame (start + offset)
  bool container_frames_exact = false;  // VideoImportSummary::container_frames_exact
  std::string frames_dir;               // absolute
  std::string stem;                     // the video's file stem
  std::vector<int> encode_params;
};

// One pass's output: the kept frames, their files and the counts of the summary.
struct PassOutput {
  std::vector<TraversalFrame> frames;
  std::vector<std::string> warnings;
  // The frames, under temporary names until the import succeeds: a failed import (or a
  // keyframe pass given up for the exact one) leaves the folder as it was, an earlier
  // import's frames of the same names included.
  AtomicOutputBatch staged;
  std::vector<unsigned char> encoded;  // reused encoding buffer
  int64_t decoded = 0, with_fix = 0, outside_log = 0, in_gap = 0;
  int width = 0, height = 0;
  double last_rel = 0;       // time of the last frame read, seconds from the first
  int64_t video_frames = 0;  // frames read: decoded, or packets demuxed by the keyframe pass
  bool truncated = false;
};

// Encodes and writes the frame at `rel` seconds from the first frame and appends it.
Status KeepFrame(const ImportContext& c, double rel, const cv::Mat& image, PassOutput* out) {
  const VideoImportOptions& o = *c.options;
  if (out->width == 0) {
    out->width = image.cols;
    out->height = image.rows;
  }
  char name[64];
  std::snprintf(name, sizeof(name), "_%09lld.", static_cast<long long>(std::llround(rel * 1000)));
  const std::string file = c.stem + name + o.image_format;
  const std::string out_path = c.frames_dir + "/" + file;
  if (!cv::imencode("." + o.image_format, image, out->encoded, c.encode_params)) {
    return Status::Internal("encoding frame " + file + " failed");
  }
  MPR_RETURN_IF_ERROR(out->staged.Write(out_path, out->encoded.data(), out->encoded.size()));
  const double utc = c.t0 + rel;
  TraversalFrame f;
  f.id = file;
  f.timestamp_s = utc;
  f.color_path = out_path;
  f.fix = InterpolateFix(*c.log, utc, o.interpolation);
  if (f.fix.valid()) {
    ++out->with_fix;
  } else if (utc < c.log->start_s() || utc > c.log->end_s()) {
    ++out->outside_log;
  } else {
    ++out->in_gap;
  }
  out->frames.push_back(std::move(f));
  return Status::Ok();
}

// The container's frame count against the frames read: more than one short = truncated or
// damaged (an error unless skip_bad_frames; then a warning). A count that is only the
// container's duration x fps (exact = false) cannot tell a cut file from audio that runs past
// the last video frame: a warning, and the frames read are kept.
Status CheckComplete(const VideoImportOptions& o, int64_t read, int64_t container_frames,
                     bool exact, double fps, double last_rel, const char* what_read,
                     PassOutput* out) {
  if (container_frames <= 0 || read + 1 >= container_frames) return Status::Ok();
  if (!exact) {
    out->warnings.push_back(
        o.video + ": " + what_read + " ended at " + Num(last_rel, 6) + " s, after " +
        std::to_string(read) + " frames; the container lists no frame count, and its duration (" +
        (fps > 0 ? Num(static_cast<double>(container_frames) / fps, 6) + " s, " : "") + "about " +
        std::to_string(container_frames) +
        " frames) runs longer: the file is truncated, or another stream (audio) runs past the "
        "video; the frames read are kept");
    return Status::Ok();
  }
  const std::string what = o.video + ": truncated or damaged: " + what_read + " stopped after " +
                           std::to_string(read) + " of the " + std::to_string(container_frames) +
                           " frames the container lists (at " + Num(last_rel, 6) + " s)";
  if (!o.skip_bad_frames) {
    return Status::Corrupt(what + "; use --skip-bad-frames to keep the frames before it");
  }
  out->truncated = true;
  out->warnings.push_back(what + "; the frames before it are kept");
  return Status::Ok();
}

// Decodes every frame and keeps frames by time (every_s) or by distance (every_m).
Status ExactPass(const ImportContext& c, int64_t container_frames, double fps,
                 const VideoProgress& progress, PassOutput* out) {
  const VideoImportOptions& o = *c.options;
  cv::VideoCapture cap;
  if (!cap.open(o.video, cv::CAP_FFMPEG) || !cap.isOpened()) {
    return Status::InvalidArgument(o.video +
                                   ": cannot be opened as a video (OpenCV/FFmpeg found no "
                                   "readable video stream)");
  }
  const bool by_time = !std::isnan(o.every_s);
  cv::Mat frame;
  double first_pts = kNaN, prev_pts = kNaN;
  double next_time_keep = 0;    // every_s: next multiple (video seconds)
  double last_kept_pts = kNaN;  // every_m fallback
  double walked_m = 0;          // every_m: path since the last kept frame
  GnssFix prev_fix;             // previous decoded frame's fix
  bool prev_had_fix = false;
  const double frame_period = fps > 0 ? 1.0 / fps : 0.0;
  for (;;) {
    if (!cap.grab()) break;
    // Presentation time of this frame; fall back to index / fps when the container has none
    // or it does not increase.
    double pts = cap.get(cv::CAP_PROP_POS_MSEC) / 1000.0;
    if (!std::isfinite(pts) || (std::isfinite(prev_pts) && !(pts > prev_pts))) {
      pts = std::isfinite(prev_pts) ? prev_pts + (frame_period > 0 ? frame_period : 1e-3) : 0.0;
    }
    if (std::isnan(first_pts)) first_pts = pts;
    prev_pts = pts;
    const double rel = pts - first_pts;  // seconds since the first frame
    ++out->decoded;
    if (progress && out->decoded % 100 == 0) progress(out->decoded, container_frames);
    bool keep = false;
    if (by_time) {
      // Keep the first frame at or after each multiple of every_s (half a frame early counts,
      // so 30 fps at every_s 1 keeps frames 0, 30, 60, ... despite rounding in the times).
      if (rel >= next_time_keep - 0.5 * frame_period) {
        keep = true;
        while (next_time_keep - 0.5 * frame_period <= rel) next_time_keep += o.every_s;
      }
    } else {
      const GnssFix fix = InterpolateFix(*c.log, c.t0 + rel, o.interpolation);
      if (fix.valid() && prev_had_fix) {
        walked_m += GeodesicDistanceM(prev_fix.lat_deg, prev_fix.lon_deg, fix.lat_deg, fix.lon_deg);
      }
      if (std::isnan(last_kept_pts)) {
        keep = true;  // the first frame
      } else if (fix.valid()) {
        keep = !prev_had_fix || walked_m >= o.every_m;
      } else {
        keep = rel - (last_kept_pts - first_pts) >= o.fallback_every_s - 0.5 * frame_period;
      }
      prev_fix = fix;
      prev_had_fix = fix.valid();
    }
    if (!keep) continue;
    last_kept_pts = pts;
    walked_m = 0;
    if (!cap.retrieve(frame) || frame.empty()) {
      if (!o.skip_bad_frames) {
        return Status::Corrupt(o.video + ": frame " + std::to_string(out->decoded - 1) + " (at " +
                               Num(rel, 6) + " s) cannot be decoded");
      }
      out->warnings.push_back(o.video + ": frame " + std::to_string(out->decoded - 1) + " (at " +
                              Num(rel, 6) + " s) cannot be decoded; skipped");
      continue;
    }
    MPR_RETURN_IF_ERROR(KeepFrame(c, rel, frame, out));
  }
  if (progress) progress(out->decoded, container_frames);
  if (out->decoded == 0) return Status::Corrupt(o.video + ": no frame could be decoded");
  out->last_rel = prev_pts - first_pts;
  out->video_frames = out->decoded;
  return CheckComplete(o, out->decoded, container_frames, c.container_frames_exact, fps,
                       prev_pts - first_pts, "decoding", out);
}

// The packets of the video stream, read without decoding (OpenCV's demuxer-only mode).
struct PacketScan {
  int64_t packets = 0;
  std::vector<int64_t> keys;  // indices (decode order) of the keyframe packets
};

bool ScanPackets(const std::string& video, PacketScan* scan) {
  cv::VideoCapture raw;
  if (!raw.open(video, cv::CAP_FFMPEG, {cv::CAP_PROP_FORMAT, -1}) || !raw.isOpened()) return false;
  while (raw.grab()) {
    if (raw.get(cv::CAP_PROP_LRF_HAS_KEY_FRAME) != 0) scan->keys.push_back(scan->packets);
    ++scan->packets;
  }
  return scan->packets > 0;
}

// OpenCV 4.6 passes FFmpeg's decoder `skip_frame` setting only through the "avdiscard" key
// of the OPENCV_FFMPEG_CAPTURE_OPTIONS environment variable, read when a capture is opened.
// This sets it (after the caller's own options, if any) for one open and restores it; the
// mutex serialises this library's opens, not other code touching the environment.
bool OpenKeyframesOnly(const std::string& video, cv::VideoCapture* cap) {
  static std::mutex env_mutex;
  std::lock_guard<std::mutex> lock(env_mutex);
  constexpr const char* kVar = "OPENCV_FFMPEG_CAPTURE_OPTIONS";
  const char* old = std::getenv(kVar);
  const bool had = old != nullptr;
  const std::string saved = had ? old : "";
  const std::string value = (saved.empty() ? "" : saved + "|") + "avdiscard;nonkey";
  setenv(kVar, value.c_str(), 1);
  const bool ok = cap->open(video, cv::CAP_FFMPEG) && cap->isOpened();
  if (had) {
    setenv(kVar, saved.c_str(), 1);
  } else {
    unsetenv(kVar);
  }
  return ok;
}

// Cost model for choosing the keyframe pass, in P-frame decodes (measured on 1080p H.264 with
// FFmpeg's decoder on one core: a keyframe ~15 ms, another frame ~5 ms, a seek plus the
// decoding from the keyframe before the target to it 150-350 ms).
constexpr double kKeyframeCost = 3, kSeekCost = 48;
constexpr double kTimeSlack = 1e-6;  // seconds

// every_s with keyframes: each mark k * every_s gets the keyframe nearest to it within the
// tolerance (ties: the earlier), else the exact frame (the first at or after the mark) from a
// second, fully decoding capture that seeks there. Only keyframes are decoded otherwise. A
// non-empty *fallback says why this pass gave up (the caller then decodes every frame);
// errors are write failures and a truncated video without skip_bad_frames.
Status KeyframePass(const ImportContext& c, int64_t container_frames, double fps,
                    const VideoProgress& progress, PassOutput* out, int64_t* keyframes,
                    int64_t* exact_marks, std::string* fallback) {
  const VideoImportOptions& o = *c.options;
  if (!(fps > 0 && std::isfinite(fps))) {
    *fallback = "the container states no frame rate";
    return Status::Ok();
  }
  const double period = 1.0 / fps, half = 0.5 * period;
  const double tol = std::isnan(o.keyframe_tolerance_s) ? 0.5 * o.every_s : o.keyframe_tolerance_s;
  PacketScan scan;
  if (!ScanPackets(o.video, &scan)) {
    *fallback = "its packets cannot be read without decoding";
    return Status::Ok();
  }
  if (scan.keys.empty() || scan.keys[0] != 0) {
    *fallback = "the first frame is not a keyframe";
    return Status::Ok();
  }
  *keyframes = static_cast<int64_t>(scan.keys.size());
  // The last frame's time, from the packet count (exact for a constant frame rate).
  const double t_end = static_cast<double>(scan.packets - 1) * period;
  out->last_rel = t_end;
  out->video_frames = scan.packets;
  MPR_RETURN_IF_ERROR(CheckComplete(o, scan.packets, container_frames, c.container_frames_exact,
                                    fps, t_end, "reading", out));
  // Marks k * every_s up to the last frame (half a frame late counts, as in the exact pass).
  const int64_t marks = static_cast<int64_t>(std::floor((t_end + half) / o.every_s)) + 1;
  {
    // Predicted cost from the keyframes' packet positions (their times for a constant frame
    // rate and closed groups of pictures): marks without a keyframe within the tolerance
    // each cost a seek.
    int64_t uncovered = 0;
    size_t j = 0;
    for (int64_t k = 0; k < marks; ++k) {
      const double m = static_cast<double>(k) * o.every_s;
      while (j + 1 < scan.keys.size() && static_cast<double>(scan.keys[j + 1]) * period <= m) ++j;
      double d = std::abs(m - static_cast<double>(scan.keys[j]) * period);
      if (j + 1 < scan.keys.size()) {
        d = std::min(d, static_cast<double>(scan.keys[j + 1]) * period - m);
      }
      if (d > tol) ++uncovered;
    }
    const double cost = kKeyframeCost * static_cast<double>(scan.keys.size()) +
                        kSeekCost * static_cast<double>(uncovered);
    if (cost >= static_cast<double>(scan.packets)) {
      *fallback = std::to_string(uncovered) + " of " + std::to_string(marks) +
                  " marks have no keyframe within " + Num(tol) + " s (" +
                  std::to_string(scan.keys.size()) + " keyframes in " +
                  std::to_string(scan.packets) + " frames), so decoding every frame is cheaper";
      return Status::Ok();
    }
  }

  cv::VideoCapture keys;
  if (!OpenKeyframesOnly(o.video, &keys)) {
    *fallback = "it cannot be opened to decode keyframes only";
    return Status::Ok();
  }
  cv::VideoCapture full;   // opened for the first mark without a keyframe near it
  double full_rel = kNaN;  // time of the frame `full` decoded last
  cv::Mat full_image;

  struct Keyframe {
    int64_t ordinal = -1;  // -1 = none
    double rel = kNaN;
    cv::Mat image;
    bool retrieved = false;
  };
  Keyframe prev, cur;
  int64_t last_kept_ordinal = -1;
  double last_kept_rel = -std::numeric_limits<double>::infinity();
  int64_t k = 0;  // next mark without a frame

  auto keep = [&](double rel, const cv::Mat& image) -> Status {
    if (!(rel > last_kept_rel)) {
      *fallback = "the frames chosen near marks are not in time order";
      return Status::Ok();
    }
    last_kept_rel = rel;
    return KeepFrame(c, rel, image, out);
  };
  // Only the keyframe just grabbed can be retrieved; the one before was retrieved while it was
  // current if a mark could choose it.
  auto retrieve = [&](Keyframe* f) {
    if (!f->retrieved && f == &cur) f->retrieved = keys.retrieve(f->image) && !f->image.empty();
    if (!f->retrieved) *fallback = "keyframe " + std::to_string(f->ordinal) + " cannot be decoded";
    return f->retrieved;
  };
  // The exact frame for mark m: the first at or after it (half a frame early counts).
  auto exact_frame = [&](double m) -> Status {
    if (!full.isOpened() && !(full.open(o.video, cv::CAP_FFMPEG) && full.isOpened())) {
      *fallback = "it cannot be opened a second time for the frames between keyframes";
      return Status::Ok();
    }
    ++*exact_marks;
    const bool seek = !(std::isfinite(full_rel) && full_rel < m - half && m - full_rel <= 1.0);
    double target = 0;
    if (seek) {
      // The index of the first frame at or after m - half (for a constant frame rate; the
      // loop below checks the times); OpenCV seeks to the keyframe at or before 16 frames
      // earlier (a mark without a keyframe within the tolerance is that far from it for
      // tolerances of half a second and more at 30 fps) and decodes from there.
      target = std::max(0.0, std::ceil(m * fps - 0.5 - kTimeSlack));
      if (!full.set(cv::CAP_PROP_POS_FRAMES, target)) {
        *fallback = "seeking to " + Num(m, 6) + " s failed";
        return Status::Ok();
      }
      full_rel = kNaN;
    }
    for (bool first = true;; first = false) {
      if (!full.grab()) {
        *fallback = "decoding stopped before the frame at " + Num(m, 6) + " s";
        return Status::Ok();
      }
      ++out->decoded;
      double rel = full.get(cv::CAP_PROP_POS_MSEC) / 1000.0;
      // A time that does not increase (the frames the decoder flushes at the end have none)
      // is the previous frame's plus the frame period, as in the exact pass.
      if (std::isfinite(full_rel) && !(rel > full_rel)) rel = full_rel + period;
      // After a seek: no time (0), or landed after the target.
      if (!std::isfinite(rel) ||
          (first && seek && ((target > 0 && !(rel > 0)) || rel > (target + 0.5) * period))) {
        *fallback = "the decoder gives no usable time near " + Num(m, 6) + " s";
        return Status::Ok();
      }
      full_rel = rel;
      if (rel >= m - half) break;
    }
    if (!full.retrieve(full_image) || full_image.empty()) {
      *fallback = "the frame at " + Num(full_rel, 6) + " s cannot be decoded";
      return Status::Ok();
    }
    return keep(full_rel, full_image);
  };
  // Mark k's frame from the keyframes before (prev) and at or after (cur) it.
  auto resolve = [&](bool have_cur) -> Status {
    const double m = static_cast<double>(k) * o.every_s;
    constexpr double kInf = std::numeric_limits<double>::infinity();
    const double dp = prev.ordinal >= 0 ? m - prev.rel : kInf;
    const double dc = have_cur ? cur.rel - m : kInf;
    ++k;
    // The nearer keyframe (ties: the earlier), unless the mark before took it: a keyframe
    // serves one mark.
    // (Comparisons allow kTimeSlack for the rounding of the container's times.)
    const bool prev_ok = dp <= tol + kTimeSlack && prev.ordinal != last_kept_ordinal;
    const bool cur_ok = dc <= tol + kTimeSlack && cur.ordinal != last_kept_ordinal;
    if (!prev_ok && !cur_ok) return exact_frame(m);
    Keyframe* f = prev_ok && (!cur_ok || dp <= dc + kTimeSlack) ? &prev : &cur;
    if (!retrieve(f)) return Status::Ok();
    last_kept_ordinal = f->ordinal;
    return keep(f->rel, f->image);
  };

  int64_t ordinal = 0;
  for (; keys.grab(); ++ordinal) {
    ++out->decoded;
    if (ordinal >= static_cast<int64_t>(scan.keys.size())) {
      *fallback = "more keyframes decode than the container marks";
      return Status::Ok();
    }
    // OpenCV reports the frame's own presentation time except where FFmpeg's is 0 (it then
    // gives the packet's decoding time, which is later for a delayed frame) or when the
    // decoder flushes the last frames (no time): the first keyframe is the first frame, and a
    // time that does not increase is the previous keyframe's plus the frames between their
    // packets (exact for a constant frame rate and closed groups of pictures).
    std::swap(prev, cur);  // cur reuses the buffers of the keyframe before prev
    double rel = 0;
    if (ordinal > 0) {
      rel = keys.get(cv::CAP_PROP_POS_MSEC) / 1000.0;
      if (!std::isfinite(rel) || !(rel > prev.rel)) {
        rel = prev.rel + static_cast<double>(scan.keys[ordinal] - scan.keys[ordinal - 1]) * period;
      }
    }
    cur.ordinal = ordinal;
    cur.rel = rel;
    cur.retrieved = false;
    if (progress) progress(scan.keys[ordinal], container_frames);
    while (k < marks && static_cast<double>(k) * o.every_s <= rel) {
      MPR_RETURN_IF_ERROR(resolve(true));
      if (!fallback->empty()) return Status::Ok();
    }
    // Keep the image while it may be the nearest keyframe of the next mark.
    if (k < marks && static_cast<double>(k) * o.every_s - rel <= tol + kTimeSlack &&
        !retrieve(&cur)) {
      return Status::Ok();
    }
    if (k >= marks) break;  // every mark has its frame; the remaining keyframes are not needed
  }
  if (k < marks && ordinal < static_cast<int64_t>(scan.keys.size())) {
    *fallback = "decoded " + std::to_string(ordinal) + " of " + std::to_string(scan.keys.size()) +
                " keyframes";
    return Status::Ok();
  }
  std::swap(prev, cur);
  cur = Keyframe();
  while (k < marks) {
    MPR_RETURN_IF_ERROR(resolve(false));
    if (!fallback->empty()) return Status::Ok();
  }
  if (progress) progress(scan.packets, container_frames);
  return Status::Ok();
}

}  // namespace

Result<Traversal> ImportVideo(const VideoImportOptions& options, VideoImportSummary* summary,
                              const VideoProgress& progress) {
  MPR_RETURN_IF_ERROR(options.Validate());
  VideoImportSummary sum;
  MPR_ASSIGN_OR_RETURN(GnssLog log, ReadGnssLog(options.gnss_log, options.log));
  sum.log_format = log.format;
  sum.log_points = static_cast<int64_t>(log.points.size());
  sum.log_details = log.details;

  std::error_code exists_ec;  // (The throwing form would escape on EACCES or a long name.)
  if (!fs::exists(options.video, exists_ec)) {
    return Status::NotFound(options.video + ": no such file" +
                            (exists_ec ? " (" + exists_ec.message() + ")" : ""));
  }
  double start = options.video_start_utc_s;
  sum.start_from = "option";
  if (std::isnan(start)) {
    Result<double> created = ReadMp4CreationTime(options.video);
    if (!created.ok()) {
      return Status::InvalidArgument(created.status().message() +
                                     "; give the UTC time of the first frame (video_start_utc)");
    }
    start = *created;
    sum.start_from = "container creation time";
  }
  sum.video_start_utc_s = start;

  {
    cv::VideoCapture cap;
    if (!cap.open(options.video, cv::CAP_FFMPEG) || !cap.isOpened()) {
      return Status::InvalidArgument(options.video +
                                     ": cannot be opened as a video (OpenCV/FFmpeg found no "
                                     "readable video stream)");
    }
    sum.fps = cap.get(cv::CAP_PROP_FPS);
    const double count = cap.get(cv::CAP_PROP_FRAME_COUNT);
    sum.container_frames = count > 0 && std::isfinite(count) ? static_cast<int64_t>(count) : 0;
  }
  sum.container_frames_exact =
      sum.container_frames > 0 && VideoContainerCountsFrames(options.video);
  ImportContext c;
  c.options = &options;
  c.log = &log;
  c.t0 = start + options.time_offset_s;
  c.container_frames_exact = sum.container_frames_exact;
  if (sum.container_frames > 0 && sum.fps > 0) {
    const double duration = static_cast<double>(sum.container_frames) / sum.fps;
    if (c.t0 + duration < log.start_s() || c.t0 > log.end_s()) {
      return Status::InvalidArgument(
          "the GNSS log " + options.gnss_log + " (" + Range(log.start_s(), log.end_s()) +
          ") does not overlap the video " + options.video + " (" + Range(c.t0, c.t0 + duration) +
          ", start from " + sum.start_from + ", offset " + Num(options.time_offset_s) +
          " s); check the start time and the time offset");
    }
  }

  std::error_code ec;
  fs::create_directories(options.frames_dir, ec);
  std::error_code dir_ec;
  if (!fs::is_directory(options.frames_dir, dir_ec)) {
    return Status::IoError(options.frames_dir + ": cannot create the frames folder" +
                           (ec ? ": " + ec.message() : ""));
  }
  c.frames_dir = internal::AbsolutePath(options.frames_dir, ".");
  c.stem = internal::FileStem(options.video);
  if (options.image_format == "jpg")
    c.encode_params = {cv::IMWRITE_JPEG_QUALITY, options.jpeg_quality};

  std::unique_ptr<PassOutput> out;
  sum.frame_choice = "every frame";
  std::vector<std::string> notes;
  if (options.at_keyframes) {
    out = std::make_unique<PassOutput>();
    std::string fallback;
    MPR_RETURN_IF_ERROR(KeyframePass(c, sum.container_frames, sum.fps, progress, out.get(),
                                     &sum.keyframes, &sum.exact_marks, &fallback));
    if (fallback.empty()) {
      sum.frame_choice = "keyframes";
    } else {
      out.reset();  // removes the frames it staged
      sum.exact_marks = 0;
      notes.push_back(options.video + ": frames at keyframes not used (" + fallback +
                      "); every frame decoded");
    }
  }
  if (!out) {
    out = std::make_unique<PassOutput>();
    MPR_RETURN_IF_ERROR(ExactPass(c, sum.container_frames, sum.fps, progress, out.get()));
  }
  sum.decoded = out->decoded;
  sum.width = out->width;
  sum.height = out->height;
  sum.with_fix = out->with_fix;
  sum.outside_log = out->outside_log;
  sum.in_gap = out->in_gap;
  sum.truncated = out->truncated;
  sum.video_frames = out->video_frames;
  if (sum.with_fix == 0) {
    return Status::InvalidArgument(
        "no kept frame of the video " + options.video + " (" + Range(c.t0, c.t0 + out->last_rel) +
        ") got a fix from the GNSS log " + options.gnss_log + " (" +
        Range(log.start_s(), log.end_s()) + "; gap limit " + Num(options.interpolation.max_gap_s) +
        " s); check the start time and the time offset");
  }

  Traversal t;
  t.name = options.name.empty() ? c.stem : options.name;
  t.source = internal::AbsolutePath(options.video, ".") + " + gnss log " + log.source + " (" +
             log.format + ")";
  if (!options.derived_note.empty()) t.source += "; derived: " + options.derived_note;
  t.frames = std::move(out->frames);
  t.warnings = std::move(notes);
  for (std::string& w : out->warnings) t.warnings.push_back(std::move(w));
  sum.kept = static_cast<int64_t>(t.frames.size());
  for (const std::string& w : log.warnings) t.warnings.push_back(w);
  MPR_RETURN_IF_ERROR(out->staged.Commit());
  if (summary) *summary = sum;
  return t;
}

}  // namespace mpr::map
