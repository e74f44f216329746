// Where the time of a video import goes, on one video (run it under `taskset -c 0` for one
// core): OpenCV/FFmpeg decoding of every frame, decoding keyframes only (the decoder's
// skip_frame = nonkey through OPENCV_FFMPEG_CAPTURE_OPTIONS "avdiscard;nonkey"), the
// demuxing-only pass that lists the keyframes, a seek to frames between keyframes, and per
// kept frame the BGR conversion and the image encodings. CPU time of the process.
//   bench_video_costs VIDEO
#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <string>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/videoio.hpp>

namespace {

double CpuS() {
  timespec t;
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
  return static_cast<double>(t.tv_sec) + 1e-9 * static_cast<double>(t.tv_nsec);
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: bench_video_costs VIDEO\n");
    return 2;
  }
  const std::string video = argv[1];
  if (std::getenv("OPENCV_FFMPEG_CAPTURE_OPTIONS") != nullptr) {
    std::fprintf(stderr, "error: unset OPENCV_FFMPEG_CAPTURE_OPTIONS first\n");
    return 1;
  }
  // Every frame; one in 30 converted and encoded.
  cv::VideoCapture all(video, cv::CAP_FFMPEG);
  if (!all.isOpened()) {
    std::fprintf(stderr, "error: %s: cannot be opened\n", video.c_str());
    return 1;
  }
  int frames = 0, kept = 0;
  double grab_s = 0, bgr_s = 0, jpg95_s = 0, jpg90_s = 0, png_s = 0;
  size_t jpg95_b = 0, jpg90_b = 0, png_b = 0;
  int pngs = 0;
  cv::Mat frame;
  std::vector<unsigned char> buf;
  for (;;) {
    double a = CpuS();
    const bool ok = all.grab();
    grab_s += CpuS() - a;
    if (!ok) break;
    if (frames++ % 30 != 0) continue;
    a = CpuS();
    all.retrieve(frame);
    bgr_s += CpuS() - a;
    a = CpuS();
    cv::imencode(".jpg", frame, buf, {cv::IMWRITE_JPEG_QUALITY, 95});
    jpg95_s += CpuS() - a;
    jpg95_b += buf.size();
    a = CpuS();
    cv::imencode(".jpg", frame, buf, {cv::IMWRITE_JPEG_QUALITY, 90});
    jpg90_s += CpuS() - a;
    jpg90_b += buf.size();
    if (pngs < 5) {
      a = CpuS();
      cv::imencode(".png", frame, buf);
      png_s += CpuS() - a;
      png_b += buf.size();
      ++pngs;
    }
    ++kept;
  }
  if (frames == 0 || kept == 0) {
    std::fprintf(stderr, "error: %s: no frame decoded\n", video.c_str());
    return 1;
  }
  std::printf("%s: %d frames of %dx%d\n", video.c_str(), frames, frame.cols, frame.rows);
  std::printf("decode every frame: %.2f s, %.2f ms per frame\n", grab_s, 1e3 * grab_s / frames);
  std::printf(
      "per kept frame (%d): BGR %.2f ms, JPEG q95 %.2f ms (%zu KB), JPEG q90 %.2f ms (%zu KB), "
      "PNG %.1f ms (%zu KB, %d frames)\n",
      kept, 1e3 * bgr_s / kept, 1e3 * jpg95_s / kept, jpg95_b / kept / 1024, 1e3 * jpg90_s / kept,
      jpg90_b / kept / 1024, 1e3 * png_s / pngs, png_b / pngs / 1024, pngs);

  // Demuxing only: packets and keyframes.
  double a = CpuS();
  cv::VideoCapture raw;
  int packets = 0, keys = 0;
  if (raw.open(video, cv::CAP_FFMPEG, {cv::CAP_PROP_FORMAT, -1})) {
    while (raw.grab()) {
      keys += raw.get(cv::CAP_PROP_LRF_HAS_KEY_FRAME) != 0;
      ++packets;
    }
  }
  std::printf("demux only: %.3f s for %d packets, %d keyframes\n", CpuS() - a, packets, keys);

  // Keyframes only.
  setenv("OPENCV_FFMPEG_CAPTURE_OPTIONS", "avdiscard;nonkey", 1);
  a = CpuS();
  cv::VideoCapture key(video, cv::CAP_FFMPEG);
  unsetenv("OPENCV_FFMPEG_CAPTURE_OPTIONS");
  int decoded = 0;
  while (key.isOpened() && key.grab()) ++decoded;
  const double key_s = CpuS() - a;
  std::printf("decode keyframes only: %d frames out, %.2f s, %.2f ms per keyframe\n", decoded,
              key_s, decoded > 0 ? 1e3 * key_s / decoded : 0.0);

  // Seeks to frames between keyframes: 10 frames spread over the video (each at k * n / 10 +
  // 15), a fresh capture, grab + BGR.
  cv::VideoCapture seeker(video, cv::CAP_FFMPEG);
  seeker.grab();
  double seek_s = 0, seek_max = 0;
  for (int k = 0; k < 10; ++k) {
    const int target = k * frames / 10 + 15;
    if (target >= frames) break;
    a = CpuS();
    seeker.set(cv::CAP_PROP_POS_FRAMES, target);
    seeker.grab();
    seeker.retrieve(frame);
    const double s = CpuS() - a;
    seek_s += s;
    seek_max = std::max(seek_max, s);
  }
  std::printf("seek + decode + BGR of a frame: %.0f ms on average, %.0f ms at most (10 seeks)\n",
              1e3 * seek_s / 10, 1e3 * seek_max);
  return 0;
}
