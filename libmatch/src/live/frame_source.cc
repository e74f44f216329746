// Video file and camera sources (live_input.h: the frame policy).
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <mutex>
#include <thread>

#include <opencv2/videoio.hpp>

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
  if (!(stall_timeout_s > 0) || !std::isfinite(stall_timeout_s)) {
    return Status::InvalidArgument("stall_timeout_s must be finite > 0");
  }
  return Status::Ok();
}

namespace {

// A file read in order: every kept frame is processed.
class VideoFileSource : public FrameSource {
 public:
  VideoFileSource(cv::VideoCapture capture, const FrameSourceOptions& o)
      : capture_(std::move(capture)), options_(o) {
    fps_ = capture_.get(cv::CAP_PROP_FPS);
    const double n = capture_.get(cv::CAP_PROP_FRAME_COUNT);
    expected_ = n > 0 && std::isfinite(n) ? static_cast<int64_t>(n) : -1;
  }
  Result<std::optional<LiveFrame>> Next() override {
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
    // FFmpeg estimates the count from the duration for some containers: allow one frame.
    if (expected_ > 0 && read_ + 1 < expected_) {
      return Status::IoError(options_.video_path + ": video ended after " + std::to_string(read_) +
                             " of " + std::to_string(expected_) + " frames (truncated or corrupt)");
    }
    if (read_ == 0) return Status::IoError(options_.video_path + ": no frame could be decoded");
    return std::optional<LiveFrame>();
  }
  bool live() const override { return false; }
  int64_t dropped() const override { return 0; }
  int64_t skipped() const override { return skipped_; }
  std::string name() const override { return options_.video_path; }

 private:
  cv::VideoCapture capture_;
  FrameSourceOptions options_;
  double fps_ = 0;
  int64_t expected_ = -1, read_ = 0, skipped_ = 0;
  double next_s_ = 0;
};

// A live source: a reader thread keeps only the newest frame.
class LiveSource : public FrameSource {
 public:
  LiveSource(cv::VideoCapture capture, const FrameSourceOptions& o, std::string name)
      : capture_(std::move(capture)), options_(o), name_(std::move(name)) {
    const double fps = capture_.get(cv::CAP_PROP_FPS);
    pace_s_ = options_.realtime && fps > 0 ? 1.0 / fps : 0.0;
    const double n = capture_.get(cv::CAP_PROP_FRAME_COUNT);  // A file played as a camera.
    expected_ = options_.realtime && n > 0 && std::isfinite(n) ? static_cast<int64_t>(n) : -1;
    start_s_ = SteadySeconds();
    reader_ = std::thread([this] { Read(); });
  }
  ~LiveSource() override {
    {
      std::lock_guard<std::mutex> lock(mu_);
      stop_ = true;
    }
    cv_.notify_all();
    reader_.join();
  }
  Result<std::optional<LiveFrame>> Next() override {
    std::unique_lock<std::mutex> lock(mu_);
    const auto timeout = std::chrono::duration<double>(options_.stall_timeout_s);
    while (true) {
      if (!cv_.wait_for(lock, timeout, [this] { return has_frame_ || ended_; })) {
        return Status::IoError(name_ + ": no frame for " +
                               std::to_string(options_.stall_timeout_s) +
                               " s (camera stalled or unplugged)");
      }
      if (!has_frame_) {
        if (frames_ == 0) return Status::IoError(name_ + ": no frame could be read");
        if (!options_.realtime)
          return Status::IoError(name_ + ": the camera stopped delivering frames");
        // The paced file ended: early, as VideoFileSource checks (one frame of slack).
        if (expected_ > 0 && frames_ + 1 < expected_) {
          return Status::IoError(name_ + ": video ended after " + std::to_string(frames_) + " of " +
                                 std::to_string(expected_) + " frames (truncated or corrupt)");
        }
        return std::optional<LiveFrame>();
      }
      LiveFrame f = std::move(newest_);
      has_frame_ = false;
      if (options_.every_s > 0 && f.time_s + 1e-9 < next_s_) {
        ++skipped_;
        continue;
      }
      next_s_ = f.time_s + options_.every_s;
      return std::optional<LiveFrame>(std::move(f));
    }
  }
  bool live() const override { return true; }
  int64_t dropped() const override {
    std::lock_guard<std::mutex> lock(mu_);
    return dropped_;
  }
  int64_t skipped() const override {
    std::lock_guard<std::mutex> lock(mu_);
    return skipped_;
  }
  std::string name() const override { return name_; }

 private:
  void Read() {
    int64_t index = 0;
    while (true) {
      {
        std::lock_guard<std::mutex> lock(mu_);
        if (stop_) return;
      }
      cv::Mat image;
      if (!capture_.read(image)) break;
      double t = SteadySeconds() - start_s_;
      if (pace_s_ > 0) {  // a file played as a camera: frame k is due at k / fps
        t = static_cast<double>(index) * pace_s_;
        const double wait = start_s_ + t - SteadySeconds();
        if (wait > 0) std::this_thread::sleep_for(std::chrono::duration<double>(wait));
      }
      std::lock_guard<std::mutex> lock(mu_);
      if (has_frame_) ++dropped_;  // the matcher did not take the previous one in time
      newest_ = LiveFrame{image, t, index++};
      has_frame_ = true;
      ++frames_;
      cv_.notify_all();
    }
    std::lock_guard<std::mutex> lock(mu_);
    ended_ = true;
    cv_.notify_all();
  }

  cv::VideoCapture capture_;
  FrameSourceOptions options_;
  std::string name_;
  double pace_s_ = 0, start_s_ = 0, next_s_ = 0;
  mutable std::mutex mu_;
  std::condition_variable cv_;
  LiveFrame newest_;
  bool has_frame_ = false, ended_ = false, stop_ = false;
  int64_t dropped_ = 0, skipped_ = 0, frames_ = 0;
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
