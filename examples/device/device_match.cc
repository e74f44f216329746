// Embedding the on-device matcher (mpr::match_matcher): open a route map, read a video file or
// a camera with OpenCV, print the place on the route for every processed frame.
//   device_match MAP.h5 VIDEO|CAMERA_INDEX [EVERY_S]
// One line per processed frame: time_s status frame_index frame_id lat_deg lon_deg score.
// EVERY_S > 0 matches one frame per EVERY_S seconds of video time (default: every frame).
// No GNSS here: every frame is matched ungated (mapmatch --gpsd / --gnss-nmea gate).
#include <cstdio>
#include <cstdlib>
#include <string>

#include <opencv2/videoio.hpp>

#include <mpr/match/matcher/map_view.h>
#include <mpr/match/matcher/matcher.h>

namespace {
int Fail(const std::string& message) {
  std::fprintf(stderr, "error: %s\n", message.c_str());
  return 1;
}
}  // namespace

int main(int argc, char** argv) {
  if (argc < 3 || argc > 4) {
    std::fprintf(stderr, "usage: device_match MAP.h5 VIDEO|CAMERA_INDEX [EVERY_S]\n");
    return 2;
  }
  const std::string map_path = argv[1], source = argv[2];
  const double every_s = argc == 4 ? std::atof(argv[3]) : 0.0;

  // The map is read and checked once; the view is immutable and shareable between threads.
  auto view = mpr::match::MapView::Open(map_path);
  if (!view.ok()) return Fail(view.status().message());
  auto matcher = mpr::match::Matcher::Create(*view);  // the map's stored parameters
  if (!matcher.ok()) return Fail(matcher.status().message());

  const bool camera =
      !source.empty() && source.find_first_not_of("0123456789") == std::string::npos;
  cv::VideoCapture capture;
  if (camera) {
    capture.open(std::atoi(source.c_str()));
  } else {
    capture.open(source);
  }
  if (!capture.isOpened()) {
    return Fail(camera ? "camera " + source + " cannot be opened"
                       : source + ": cannot be opened as a video");
  }
  const double fps = capture.get(cv::CAP_PROP_FPS);

  cv::Mat image;
  double next_s = 0.0;
  long long read = 0, processed = 0;
  while (capture.read(image)) {
    // Video time: the stream's own timestamp, else frame count / fps.
    double t_s = capture.get(cv::CAP_PROP_POS_MSEC) / 1000.0;
    if (!(t_s > 0.0) && fps > 0.0) t_s = static_cast<double>(read) / fps;
    ++read;
    if (every_s > 0.0 && t_s + 1e-9 < next_s) continue;
    next_s = t_s + every_s;

    mpr::match::QueryFrame query;
    query.id = "frame" + std::to_string(read - 1);
    query.color = image;  // 8-bit BGR, any size: the matcher resizes to the map's size
    const mpr::match::MatchResult r = matcher->Push(query);
    if (r.status == mpr::match::MatchStatus::kError) return Fail(r.error.message());
    ++processed;
    std::printf("%.3f %s %lld %s %.7f %.7f %.4f\n", t_s, mpr::match::MatchStatusName(r.status),
                static_cast<long long>(r.frame_index), r.matched() ? r.frame_id.c_str() : "-",
                r.lat_deg, r.lon_deg, r.score);
    std::fflush(stdout);
  }
  if (read == 0) return Fail(source + ": no frame could be read");
  std::fprintf(stderr, "%lld frames read, %lld processed against %lld map frames\n", read,
               processed, static_cast<long long>((*view)->num_frames()));
  return 0;
}
