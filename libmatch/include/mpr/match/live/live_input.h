// Live input for the on-device matcher: frames from a video file or a camera (OpenCV video
// I/O), GNSS fixes from an NMEA 0183 stream or from gpsd (libgps), and the loop that matches
// each processed frame with the newest fresh fix.
//
// Frame policy. A video file is a recording: every frame is read in order and every kept frame
// is processed (kept: one per `every_s` seconds of video time, or all), however slow the
// matcher. A live source (a camera, or a file with `realtime`, paced at its frame rate) runs
// on its own reader thread that keeps only the newest frame: when a frame arrives before the
// matcher took the previous one, the previous one is dropped and counted, so nothing queues and
// the answer is always about the newest picture.
//
// Fix policy. A fix source keeps the newest fix and the steady-clock time it arrived. A frame
// is gated by that fix only when it arrived at most `max_fix_age_s` before the frame is matched
// (default 2 s: a 1 Hz receiver's fix is then at most one missed epoch old; walking at 1.4 m/s
// that is under 3 m of travel, well inside the 15 m gate). Older fixes, no fix yet, and a source
// that failed or went away: the frame is matched ungated and the result says why. Age is
// measured on this machine's clock at arrival, not from the fix's UTC time, so a device clock
// that is off does not matter.
//
// Threads: a live frame source and each fix source own one reader thread, stopped by their
// destructor; their public methods are thread-safe. A video file read as a recording
// (`realtime` false) has no thread: it decodes on the caller's thread inside Next(), and is
// used from one thread. RunLiveMatching runs on the caller's thread. No function here
// prints: notices (a source failing, gpsd going away and back) go to a callback.
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "mpr/map/core/status.h"
#include "mpr/map/core/traversal.h"
#include "mpr/match/matcher/matcher.h"

namespace mpr::match {

/// Where frames come from. Exactly one of video_path / camera_index.
struct FrameSourceOptions {
  std::string video_path;  ///< A video file OpenCV (FFmpeg) reads.
  int camera_index = -1;   ///< A camera (V4L2 /dev/videoN), >= 0; -1 = none.
  /// Process one frame per every_s seconds of video time (file) or of arrival time (camera);
  /// 0 = every frame. Finite, >= 0.
  double every_s = 0.0;
  /// Treat the video file as a live source, each frame due at its presentation time (reader
  /// thread, newest frame only, drops counted): how a camera faster than the matcher behaves.
  /// Required for a video_path that is not a regular file (a pipe, device or network stream):
  /// read in order without it, a stalled writer would block the caller for good.
  bool realtime = false;
  /// A live source that delivers no frame for this long is an error (never hang), seconds, in
  /// (0, kMaxStallTimeoutS]. Destroying a live source waits at most this long for its reader
  /// thread (none after a stall was reported): a reader stuck in the driver is left to finish
  /// on its own.
  double stall_timeout_s = 5.0;
  /// The longest stall_timeout_s (a week; longer waits overflow the clocks' nanosecond counts).
  static constexpr double kMaxStallTimeoutS = 7 * 24 * 3600.0;

  Status Validate() const;  ///< Names the bad field.
};

/// One frame to process.
struct LiveFrame {
  cv::Mat image;        ///< 8-bit BGR, as the source delivered it.
  double time_s = 0.0;  ///< Video time (file), or seconds since the source opened (camera).
  int64_t index = 0;    ///< 0-based index of the frame in the stream (drops and skips count).
};

/// A video file or camera. Create with Open.
class FrameSource {
 public:
  /// Opens the source; errors: "FILE: cannot be opened as a video", "camera N cannot be opened",
  /// "FILE: not a regular file ..." (a pipe or stream without realtime).
  static Result<std::unique_ptr<FrameSource>> Open(const FrameSourceOptions& options);
  virtual ~FrameSource() = default;
  /// The next frame to process; std::nullopt at the end of a file. Errors: a file that ends
  /// before the frame count its header states ("ended after K of N frames"; AVI and
  /// unfragmented MP4/MOV only, map::VideoContainerCountsFrames), a live source that stopped
  /// delivering for stall_timeout_s, a decoder that threw. Never throws.
  virtual Result<std::optional<LiveFrame>> Next() = 0;
  virtual bool live() const = 0;
  /// Frames a live source replaced by a newer one before they were processed.
  virtual int64_t dropped() const = 0;
  /// Frames not processed because of every_s.
  virtual int64_t skipped() const = 0;
  virtual std::string name() const = 0;  ///< "video.avi", "camera 0".
};

/// A fix as it arrived.
struct ArrivedFix {
  map::GnssFix fix;
  double utc_unix_s = map::kNaN;  ///< The receiver's time, NaN if unknown.
  double arrival_s = 0.0;         ///< SteadySeconds() when it arrived.
};

/// Seconds of the monotonic clock the sources and RunLiveMatching share.
double SteadySeconds();

/// A source of GNSS fixes on its own thread.
class FixSource {
 public:
  virtual ~FixSource() = default;
  /// The newest fix so far, if any. Thread-safe.
  virtual std::optional<ArrivedFix> Newest() const = 0;
  /// Notices since the last call (source lost / back, garbage lines...). Thread-safe.
  virtual std::vector<std::string> TakeNotices() = 0;
  virtual std::string name() const = 0;
};

/// An NMEA 0183 stream read with the importer's parser (map::NmeaParser, gnss_log.h): a
/// serial device, a pipe or FIFO, "-" (standard input), or a recorded log. A regular file is
/// replayed in real time by its UTC times, from its first dated epoch (void epochs of a
/// receiver before its first lock included; it arrives when the source opens), so a log
/// recorded with a video played in real time plays along with it (with the importer's rules).
/// A device or pipe is read as it comes, as a live receiver (NmeaParserOptions::live: a fix
/// whose UTC time steps back is kept, with a notice; until an RMC sentence gives the date,
/// epochs are dated by this machine's clock, so a GGA-only receiver gives fixes too); it is
/// opened without waiting for a writer or a carrier, and when it ends (a FIFO's writer
/// closes, a receiver is unplugged) it is reopened every second, with one notice when it goes
/// and one when it is back. Lines the parser skips (bad checksum, garbage) are counted; the
/// first few are reported as notices. The end of standard input or of a log is a notice
/// (fixes then age out). Errors: a missing path, one that cannot be opened, a directory or
/// another file type that is neither a file nor a stream.
/// Fixes arrive in real time: frames read faster than real time (a video file not played as
/// a camera) do not meet them; match a recorded walk by time through its manifest instead.
Result<std::unique_ptr<FixSource>> OpenNmeaFixSource(const std::string& path);

/// gpsd (host:port, e.g. "127.0.0.1:2947", "[::1]:2947") through libgps, watched in JSON
/// mode. Only position reports (TPV with a 2D/3D fix, a time later than the last one's) are
/// fixes: the satellite reports gpsd goes on sending after the receiver loses its position
/// refresh nothing, so the last fix ages out. When gpsd is not running or goes away, the
/// source reports it once, keeps retrying every retry_s seconds and reports when it is back;
/// a port that accepts the connection but sends nothing gpsd would within 5 s is reported
/// once as not gpsd. Meanwhile it has no fresh fix. Never blocks the caller: destroying the
/// source waits at most 2 s for its connection thread, which a connection attempt to a host
/// that drops the handshake keeps in the system for minutes (that thread then ends on its
/// own, holding only its own state).
/// Errors: a malformed "HOST:PORT".
Result<std::unique_ptr<FixSource>> OpenGpsdFixSource(const std::string& host_port,
                                                     double retry_s = 1.0);

/// How RunLiveMatching gates frames.
struct LiveMatchOptions {
  /// Newest fix older than this (seconds since it arrived) is not used, > 0, finite.
  double max_fix_age_s = 2.0;
  /// When set, RunLiveMatching stops cleanly (returns OK, as at the end of the frames) once
  /// this reads true: checked before each frame is taken and before it is matched, so a stop
  /// takes effect within one frame (at most the source's stall timeout when no frame comes).
  /// A signal handler may set it (lock-free). Not owned; must outlive the call.
  const std::atomic<bool>* stop = nullptr;
  Status Validate() const;
};

/// One processed frame.
struct LiveResult {
  MatchResult result;
  double frame_time_s = 0.0;
  /// The frame's index in the video or camera stream (result.frame_index is the map frame).
  int64_t video_frame_index = 0;
  int64_t dropped_frames = 0;  ///< Total so far (FrameSource::dropped).
  /// "fresh" (gated by the fix), "stale" (newest fix too old), "none" (no fix yet, or no fix
  /// source).
  std::string fix_state = "none";
  double fix_age_s = map::kNaN;  ///< Age of the newest fix when matched, NaN if none.
};

/// Reads `frames` to its end (or until `on_result` returns false, or `options.stop` is set),
/// matching each with
/// `matcher` (fixes from `fixes`, may be null), and calls `on_result` per processed frame and
/// `on_notice` for the sources' notices. A frame the matcher refuses is a result with status
/// kError (the walk goes on). Returns the frame source's error, if it failed. Frames are
/// color images: a matcher weighing a depth or infrared channel is refused before the first
/// frame (kInvalidArgument naming those channels).
Status RunLiveMatching(Matcher& matcher, FrameSource& frames, FixSource* fixes,
                       const LiveMatchOptions& options,
                       const std::function<bool(const LiveResult&)>& on_result,
                       const std::function<void(const std::string&)>& on_notice);

/// The JSON line of a live result: MatchResultToJson (whose frame_index is the map frame)
/// plus frame_time_s, video_frame_index, dropped_frames, fix ("fresh", "stale", "none") and
/// fix_age_s (null if none).
nlohmann::json LiveResultToJson(const LiveResult& result);

}  // namespace mpr::match
