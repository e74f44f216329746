// Video file and camera sources (live_input.h: the frame policy).
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <memory>
#include <mutex>
#include <thread>

#include <sys/stat.h>

#include <opencv2/videoio.hpp>

#include "mpr/map/core/text_format.h"
#include "mpr/map/import/video_import.h"
#include "mpr/match/live/live_input.h"

namespace mpr::match {

double SteadySeconds() {
  using namespace std::chrono;
  return duration<double>(steady_clock::now().time_since_epoch()).count();
}

Status FrameSourceOptions::Validate() const {
  if (video_path.empty() == (camera_index < 0)) {
    return Status::InvalidArgument("frame source: give exactly one of a video file or a camera");
  }
  if (!std::isfinite(every_s) || every_s < 0) {
    return Status::InvalidArgument("every_s = " + std::to_string(every_s) + " is not finite >= 0");
  }
  if (realtime && video_path.empty()) {
    return Status::InvalidArgument("realtime applies to a video file (a camera is live anyway)");
  }
  if (!(stall_timeout_s > 0 && stall_timeout_s <= kMaxStallTimeoutS)) {
    return Status::InvalidArgument("stall_timeout_s = " + map::Num(stall_timeout_s) +
                                   " is outside (0, " + map::Num(kMaxStallTimeoutS) + "] s");
  }
  return Status::Ok();
}

namespace {

// The frame count the file's container states (CAP_PROP_FRAME_COUNT where the container counts
// its frames, map::VideoContainerCountsFrames), else -1: a Matroska duration may include longer
// audio, so only a stated count proves a cut file.
int64_t StatedFrameCount(const cv::VideoCapture& capture, const std::string& path) {
  const double n = capture.get(cv::CAP_PROP_FRAME_COUNT);
  return n > 0 && std::isfinite(n) && map::VideoContainerCountsFrames(path)
             ? static_cast<int64_t>(n)
             : -1;
}

// A file read in order: every kept frame is processed.
class VideoFileSource : public FrameSource {
 public:
  VideoFileSource(cv::VideoCapture capture, const FrameSourceOptions& o)
      : capture_(std::move(capture)), options_(o) {
    fps_ = capture_.get(cv::CAP_PROP_FPS);
    expected_ = StatedFrameCount(capture_, o.video_path);
  }
  Result<std::optional<LiveFrame>> Next() override {
    try {
      return NextFrame();
    } catch (const std::exception& e) {  // OpenCV's backends throw cv::Exception on some faults
      return Status::IoError(options_.video_path + ": reading a frame failed: " + e.what());
    }
  }
  bool live() const override { return false; }
  int64_t dropped() const override { return 0; }
  int64_t skipped() const override { return skipped_; }
  std::string name() const override { return options_.video_path; }

 private:
  Result<std::optional<LiveFrame>> NextFrame() {
    cv::Mat image;
    while (capture_.read(image)) {
      const int64_t index = read_++;
      double t = capture_.get(cv::CAP_PROP_POS_MSEC) / 1000.0;
      if (!(t > 0) && fps_ > 0) t = static_cast<double>(index) / fps_;
      if (options_.every_s > 0 && t + 1e-9 < next_s_) {
        ++skipped_;
        continue;
      }
      next_s_ = t + options_.every_s;
      return std::optional<LiveFrame>(LiveFrame{image, t, index});
    }
    // One frame of slack, as the importer allows.
    if (expected_ > 0 && read_ + 1 < expected_) {
      return Status::IoError(options_.video_path + ": video ended after " + std::to_string(read_) +
                             " of " + std::to_string(expected_) + " frames (truncated or corrupt)");
    }
    if (read_ == 0) return Status::IoError(options_.video_path + ": no frame could be decoded");
    return std::optional<LiveFrame>();
  }

  cv::VideoCapture capture_;
  FrameSourceOptions options_;
  double fps_ = 0;
  int64_t expected_ = -1, read_ = 0, skipped_ = 0;
  double next_s_ = 0;
};

// A live source: a reader thread keeps only the newest frame. The thread shares the capture and
// the frame slot with the source (State), so that a source destroyed while the reader is stuck
// inside the driver (a stalled or unplugged camera never returns from read) does not wait for
// it: the destructor waits at most stall_timeout_s (not at all once Next() reported the stall),
// then leaves the thread to finish on its own (it owns its share of the state and touches
// nothing else).
class LiveSource : public FrameSource {
 public:
  LiveSource(cv::VideoCapture capture, const FrameSourceOptions& o, std::string name)
      : s_(std::make_shared<State>()), options_(o), name_(std::move(name)) {
    s_->capture = std::move(capture);
    const double fps = s_->capture.get(cv::CAP_PROP_FPS);
    s_->pace_s = options_.realtime && fps > 0 ? 1.0 / fps : 0.0;
    // A file played as a camera.
    expected_ = options_.realtime ? StatedFrameCount(s_->capture, options_.video_path) : -1;
    s_->start_s = SteadySeconds();
    reader_ = std::thread([state = s_] { Read(*state); });
  }
  ~LiveSource() override {
    std::unique_lock<std::mutex> lock(s_->mu);
    s_->stop = true;
    s_->cv.notify_all();
    const auto timeout = std::chrono::duration<double>(stalled_ ? 0.0 : options_.stall_timeout_s);
    const bool finished = s_->cv.wait_for(lock, timeout, [this] { return s_->finished; });
    lock.unlock();
    if (finished) {
      reader_.join();
    } else {
      reader_.detach();  // stuck in the driver; it releases the capture when read returns
    }
  }
  Result<std::optional<LiveFrame>> Next() override {
    State& s = *s_;
    std::unique_lock<std::mutex> lock(s.mu);
    const auto timeout = std::chrono::duration<double>(options_.stall_timeout_s);
    while (true) {
      if (!s.cv.wait_for(lock, timeout, [&s] { return s.has_frame || s.ended; })) {
        stalled_ = true;
        return Status::IoError(name_ + ": no frame for " + map::Num(options_.stall_timeout_s) +
                               " s (camera stalled or unplugged)");
      }
      if (!s.has_frame) {
        if (!s.error.empty())
          return Status::IoError(name_ + ": reading a frame failed: " + s.error);
        if (s.frames == 0) return Status::IoError(name_ + ": no frame could be read");
        if (!options_.realtime)
          return Status::IoError(name_ + ": the camera stopped delivering frames");
        // The paced file ended: early, as VideoFileSource checks (one frame of slack).
        if (expected_ > 0 && s.frames + 1 < expected_) {
          return Status::IoError(name_ + ": video ended after " + std::to_string(s.frames) +
                                 " of " + std::to_string(expected_) +
                                 " frames (truncated or corrupt)");
        }
        return std::optional<LiveFrame>();
      }
      LiveFrame f = std::move(s.newest);
      s.has_frame = false;
      if (options_.every_s > 0 && f.time_s + 1e-9 < next_s_) {
        ++s.skipped;
        continue;
      }
      next_s_ = f.time_s + options_.every_s;
      return std::optional<LiveFrame>(std::move(f));
    }
  }
  bool live() const override { return true; }
  int64_t dropped() const override {
    std::lock_guard<std::mutex> lock(s_->mu);
    return s_->dropped;
  }
  int64_t skipped() const override {
    std::lock_guard<std::mutex> lock(s_->mu);
    return s_->skipped;
  }
  std::string name() const override { return name_; }

 private:
  // What the reader thread and the source share; mu guards everything below it.
  struct State {
    cv::VideoCapture capture;  // read by the reader thread only, once it started
    double pace_s = 0, start_s = 0;
    std::mutex mu;
    std::condition_variable cv;
    LiveFrame newest;
    bool has_frame = false, ended = false, stop = false, finished = false;
    std::string error;  // what the reader caught (it ended there)
    int64_t dropped = 0, skipped = 0, frames = 0;
  };

  static void Read(State& s) {
    int64_t index = 0;
    while (true) {
      {
        std::lock_guard<std::mutex> lock(s.mu);
        if (s.stop) break;
      }
      cv::Mat image;
      bool ok = false;
      std::string error;
      try {  // An exception must not leave the thread (std::terminate): it ends the source.
        ok = s.capture.read(image);
      } catch (const std::exception& e) {
        error = e.what();
      } catch (...) {
        error = "unknown exception";
      }
      if (!ok) {
        std::lock_guard<std::mutex> lock(s.mu);
        s.ended = true;
        s.error = error;
        break;
      }
      double t = SteadySeconds() - s.start_s;
      if (s.pace_s > 0) {
        // A file played as a camera: each frame is due at its presentation time (a variable
        // frame rate, common in phone videos, keeps its timing; FFmpeg gives none for the first
        // frame); k / fps where the container gives no time.
        const double pts_s = s.capture.get(cv::CAP_PROP_POS_MSEC) / 1000.0;
        t = index > 0 && pts_s > 0 && std::isfinite(pts_s) ? pts_s
                                                           : static_cast<double>(index) * s.pace_s;
        const double wait = s.start_s + t - SteadySeconds();
        if (wait > 0) std::this_thread::sleep_for(std::chrono::duration<double>(wait));
      }
      std::lock_guard<std::mutex> lock(s.mu);
      if (s.has_frame) ++s.dropped;  // the matcher did not take the previous one in time
      s.newest = LiveFrame{image, t, index++};
      s.has_frame = true;
      ++s.frames;
      s.cv.notify_all();
    }
    std::lock_guard<std::mutex> lock(s.mu);
    s.finished = true;
    s.cv.notify_all();
  }

  std::shared_ptr<State> s_;
  FrameSourceOptions options_;
  std::string name_;
  double next_s_ = 0;
  bool stalled_ = false;   // Next() found no frame for stall_timeout_s
  int64_t expected_ = -1;  // Frames a realtime file's container lists; -1 = unknown/camera.
  std::thread reader_;
};

}  // namespace

Result<std::unique_ptr<FrameSource>> FrameSource::Open(const FrameSourceOptions& options) {
  MPR_RETURN_IF_ERROR(options.Validate());
  cv::VideoCapture capture;
  if (options.camera_index >= 0) {
    const std::string name = "camera " + std::to_string(options.camera_index);
    if (!capture.open(options.camera_index) || !capture.isOpened()) {
      return Status::NotFound(name + " cannot be opened (no such device, or it is busy)");
    }
    return std::unique_ptr<FrameSource>(new LiveSource(std::move(capture), options, name));
  }
  if (!options.realtime) {
    // Read in order on the caller's thread, a pipe, device or network stream whose writer
    // stalls would block it for good (no stall timeout, no stop between frames): such input
    // is live, read by the reader thread with its stall timeout.
    struct stat st;
    const bool exists = stat(options.video_path.c_str(), &st) == 0;
    if ((exists && !S_ISREG(st.st_mode)) ||
        (!exists && options.video_path.find("://") != std::string::npos)) {
      return Status::InvalidArgument(
          options.video_path +
          ": not a regular file (a pipe, device or network stream): it is live input; read it "
          "with realtime (newest frame, stall timeout; mapmatch --realtime)");
    }
  }
  if (!capture.open(options.video_path) || !capture.isOpened()) {
    return Status::NotFound(options.video_path + ": cannot be opened as a video");
  }
  if (options.realtime) {
    return std::unique_ptr<FrameSource>(
        new LiveSource(std::move(capture), options, options.video_path));
  }
  return std::unique_ptr<FrameSource>(new VideoFileSource(std::move(capture), options));
}

}  // namespace mpr::match
