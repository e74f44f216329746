#include "mpr/map/import/video_import.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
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

// Removes the listed files unless released (a failed import leaves no frames behind).
class WrittenFiles {
 public:
  ~WrittenFiles() {
    if (released_) return;
    std::error_code ec;
    for (const std::string& f : files_) fs::remove(f, ec);
  }
  void Add(const std::string& f) { files_.push_back(f); }
  void Release() { released_ = true; }

 private:
  std::vector<std::string> files_;
  bool released_ = false;
};

std::string Range(double a, double b) {
  return FormatIso8601Utc(a) + " .. " + FormatIso8601Utc(b);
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
    unsigned char h[16];
    in.seekg(static_cast<std::streamoff>(pos));
    if (!in.read(reinterpret_cast<char*>(h), 8)) break;
    uint64_t box = BigEndian(h, 4);
    const std::string type(reinterpret_cast<char*>(h + 4), 4);
    uint64_t header = 8;
    if (box == 1) {
      if (!in.read(reinterpret_cast<char*>(h + 8), 8)) break;
      box = BigEndian(h + 8, 8);
      header = 16;
    } else if (box == 0) {
      box = end - pos;
    }
    if (box < header || pos + box > end) {
      return Status::Corrupt(path + ": MP4 box '" + type + "' at byte " + std::to_string(pos) +
                             " has a bad size");
    }
    if (!in_moov && pos == 0 && type != "ftyp" && type != "moov" && type != "mdat" &&
        type != "free" && type != "wide" && type != "skip") {
      return Status::InvalidArgument(path + ": not an MP4/MOV file (no ISO base media boxes), "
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
    return Status::InvalidArgument("image_format: " + Quote(image_format) +
                                   " is not jpg or png");
  }
  if (jpeg_quality < 1 || jpeg_quality > 100) {
    return Status::InvalidArgument("jpeg_quality: " + std::to_string(jpeg_quality) +
                                   " is outside [1, 100]");
  }
  return Status::Ok();
}

std::string VideoImportSummary::ToString() const {
  char fps_text[32];
  std::snprintf(fps_text, sizeof(fps_text), "%.6g", fps);
  std::string s = std::to_string(decoded) + " video frames decoded (" + std::to_string(width) +
                  "x" + std::to_string(height) + ", " + fps_text + " fps" +
                  (truncated ? ", truncated" : "") + "), " + std::to_string(kept) + " kept, " +
                  std::to_string(with_fix) + " with a GNSS fix (" +
                  std::to_string(outside_log) + " outside the log, " + std::to_string(in_gap) +
                  " in gaps); start " + FormatIso8601Utc(video_start_utc_s) + " from " +
                  start_from + "; log " + log_format + ": " + std::to_string(log_points) +
                  " points";
  if (!log_details.empty()) s += " (" + log_details + ")";
  return s;
}

Result<Traversal> ImportVideo(const VideoImportOptions& options, VideoImportSummary* summary,
                              const VideoProgress& progress) {
  MPR_RETURN_IF_ERROR(options.Validate());
  VideoImportSummary sum;
  MPR_ASSIGN_OR_RETURN(GnssLog log, ReadGnssLog(options.gnss_log, options.log));
  sum.log_format = log.format;
  sum.log_points = static_cast<int64_t>(log.points.size());
  sum.log_details = log.details;

  if (!fs::exists(options.video)) return Status::NotFound(options.video + ": no such file");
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

  cv::VideoCapture cap;
  if (!cap.open(options.video, cv::CAP_FFMPEG) || !cap.isOpened()) {
    return Status::InvalidArgument(options.video +
                                   ": cannot be opened as a video (OpenCV/FFmpeg found no "
                                   "readable video stream)");
  }
  sum.fps = cap.get(cv::CAP_PROP_FPS);
  const double count = cap.get(cv::CAP_PROP_FRAME_COUNT);
  sum.container_frames = count > 0 && std::isfinite(count) ? static_cast<int64_t>(count) : 0;
  const double t0 = start + options.time_offset_s;
  if (sum.container_frames > 0 && sum.fps > 0) {
    const double duration = static_cast<double>(sum.container_frames) / sum.fps;
    if (t0 + duration < log.start_s() || t0 > log.end_s()) {
      return Status::InvalidArgument(
          "the GNSS log " + options.gnss_log + " (" + Range(log.start_s(), log.end_s()) +
          ") does not overlap the video " + options.video + " (" + Range(t0, t0 + duration) +
          ", start from " + sum.start_from + ", offset " + Num(options.time_offset_s) +
          " s); check the start time and the time offset");
    }
  }

  std::error_code ec;
  fs::create_directories(options.frames_dir, ec);
  if (!fs::is_directory(options.frames_dir)) {
    return Status::IoError(options.frames_dir + ": cannot create the frames folder" +
                           (ec ? ": " + ec.message() : ""));
  }
  const std::string frames_dir = internal::AbsolutePath(options.frames_dir, ".");
  const std::string stem = internal::FileStem(options.video);

  Traversal t;
  t.name = options.name.empty() ? stem : options.name;
  t.source = internal::AbsolutePath(options.video, ".") + " + gnss log " + log.source + " (" +
             log.format + ")";
  if (!options.derived_note.empty()) t.source += "; derived: " + options.derived_note;
  WrittenFiles written;
  const bool by_time = !std::isnan(options.every_s);
  std::vector<int> encode_params;
  if (options.image_format == "jpg") encode_params = {cv::IMWRITE_JPEG_QUALITY, options.jpeg_quality};

  cv::Mat frame;
  std::vector<unsigned char> encoded;
  double first_pts = kNaN, prev_pts = kNaN;
  double next_time_keep = 0;          // every_s: next multiple (video seconds)
  double last_kept_pts = kNaN;        // every_m fallback
  double walked_m = 0;                // every_m: path since the last kept frame
  GnssFix prev_fix;                   // previous decoded frame's fix
  bool prev_had_fix = false;
  const double frame_period = sum.fps > 0 ? 1.0 / sum.fps : 0.0;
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
    ++sum.decoded;
    if (progress && sum.decoded % 100 == 0) progress(sum.decoded, sum.container_frames);
    const double utc = t0 + rel;
    const GnssFix fix = InterpolateFix(log, utc, options.interpolation);
    bool keep = false;
    if (by_time) {
      // Keep the first frame at or after each multiple of every_s (half a frame early counts,
      // so 30 fps at every_s 1 keeps frames 0, 30, 60, ... despite rounding in the times).
      if (rel >= next_time_keep - 0.5 * frame_period) {
        keep = true;
        while (next_time_keep - 0.5 * frame_period <= rel) next_time_keep += options.every_s;
      }
    } else {
      if (fix.valid() && prev_had_fix) {
        walked_m += GeodesicDistanceM(prev_fix.lat_deg, prev_fix.lon_deg, fix.lat_deg, fix.lon_deg);
      }
      if (std::isnan(last_kept_pts)) {
        keep = true;  // the first frame
      } else if (fix.valid()) {
        keep = !prev_had_fix || walked_m >= options.every_m;
      } else {
        keep = rel - (last_kept_pts - first_pts) >= options.fallback_every_s - 0.5 * frame_period;
      }
      prev_fix = fix;
      prev_had_fix = fix.valid();
    }
    if (!keep) continue;
    last_kept_pts = pts;
    walked_m = 0;
    if (!cap.retrieve(frame) || frame.empty()) {
      if (!options.skip_bad_frames) {
        return Status::Corrupt(options.video + ": frame " + std::to_string(sum.decoded - 1) +
                               " (at " + Num(rel, 6) + " s) cannot be decoded");
      }
      t.warnings.push_back(options.video + ": frame " + std::to_string(sum.decoded - 1) + " (at " +
                           Num(rel, 6) + " s) cannot be decoded; skipped");
      continue;
    }
    if (sum.width == 0) {
      sum.width = frame.cols;
      sum.height = frame.rows;
    }
    char name[64];
    std::snprintf(name, sizeof(name), "_%09lld.", static_cast<long long>(std::llround(rel * 1000)));
    const std::string file = stem + name + options.image_format;
    const std::string out_path = frames_dir + "/" + file;
    if (!cv::imencode("." + options.image_format, frame, encoded, encode_params)) {
      return Status::Internal("encoding frame " + file + " failed");
    }
    MPR_RETURN_IF_ERROR(WriteFileAtomically(
        out_path, std::string(reinterpret_cast<const char*>(encoded.data()), encoded.size())));
    written.Add(out_path);
    TraversalFrame f;
    f.id = file;
    f.timestamp_s = utc;
    f.color_path = out_path;
    f.fix = fix;
    if (fix.valid()) {
      ++sum.with_fix;
    } else if (utc < log.start_s() || utc > log.end_s()) {
      ++sum.outside_log;
    } else {
      ++sum.in_gap;
    }
    t.frames.push_back(std::move(f));
  }
  if (progress) progress(sum.decoded, sum.container_frames);
  if (sum.decoded == 0) {
    return Status::Corrupt(options.video + ": no frame could be decoded");
  }
  // The container's count may be an estimate (duration * fps); one frame of slack.
  if (sum.container_frames > 0 && sum.decoded + 1 < sum.container_frames) {
    const std::string what = options.video + ": truncated or damaged: decoding stopped after " +
                             std::to_string(sum.decoded) + " of the " +
                             std::to_string(sum.container_frames) +
                             " frames the container lists (at " + Num(prev_pts - first_pts, 6) +
                             " s)";
    if (!options.skip_bad_frames) {
      return Status::Corrupt(what + "; use --skip-bad-frames to keep the frames before it");
    }
    sum.truncated = true;
    t.warnings.push_back(what + "; the frames before it are kept");
  }
  if (sum.with_fix == 0) {
    return Status::InvalidArgument(
        "no kept frame of the video " + options.video + " (" +
        Range(t0, t0 + (prev_pts - first_pts)) + ") got a fix from the GNSS log " +
        options.gnss_log + " (" + Range(log.start_s(), log.end_s()) + "; gap limit " +
        Num(options.interpolation.max_gap_s) + " s); check the start time and the time offset");
  }
  sum.kept = static_cast<int64_t>(t.frames.size());
  for (const std::string& w : log.warnings) t.warnings.push_back(w);
  written.Release();
  if (summary) *summary = sum;
  return t;
}

}  // namespace mpr::map
