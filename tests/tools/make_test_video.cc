// Test helper (not installed): makes a DERIVED video from real still frames, for the
// video-import tests and benchmark. Each listed image is shown for --hold consecutive frames at
// --fps, optionally resized (upscaled) to --size; written with OpenCV's VideoWriter (FFmpeg).
// Deterministic: the same inputs give the same frames (no randomness; the caller chooses the
// frames and, with a seed, where the GNSS track starts).
#include <cstdio>
#include <fstream>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

int main(int argc, char** argv) {
  CLI::App app{"Make a derived test video from still images (one path per line in LIST)."};
  std::string list, out, size, fourcc = "mp4v";
  double fps = 10;
  int hold = 1, limit = 0;
  app.add_option("--list", list, "Image list (absolute paths or relative to the list)")->required();
  app.add_option("-o,--output", out, "Video file (.mp4, .avi, .mkv)")->required();
  app.add_option("--fps", fps, "Frames per second")->check(CLI::PositiveNumber);
  app.add_option("--hold", hold, "Video frames per image")->check(CLI::PositiveNumber);
  app.add_option("--size", size, "WxH to resize to (default: the first image's size)");
  app.add_option("--fourcc", fourcc, "Codec FOURCC (mp4v, MJPG, avc1, ...)");
  app.add_option("--limit", limit, "Use only the first N images (0 = all)");
  CLI11_PARSE(app, argc, argv);
  std::ifstream in(list);
  if (!in) {
    std::fprintf(stderr, "error: %s: cannot be read\n", list.c_str());
    return 1;
  }
  const std::string dir = list.find('/') == std::string::npos ? "." : list.substr(0, list.rfind('/'));
  std::vector<std::string> paths;
  for (std::string line; std::getline(in, line);) {
    if (line.empty() || line[0] == '#') continue;
    paths.push_back(line[0] == '/' ? line : dir + "/" + line);
    if (limit > 0 && static_cast<int>(paths.size()) == limit) break;
  }
  if (paths.empty() || fourcc.size() != 4) {
    std::fprintf(stderr, "error: no images, or a FOURCC that is not 4 characters\n");
    return 1;
  }
  cv::Size frame_size;
  if (!size.empty() && std::sscanf(size.c_str(), "%dx%d", &frame_size.width, &frame_size.height) != 2) {
    std::fprintf(stderr, "error: --size %s is not WxH\n", size.c_str());
    return 1;
  }
  cv::VideoWriter writer;
  cv::Mat img, resized;
  for (const std::string& p : paths) {
    img = cv::imread(p, cv::IMREAD_COLOR);
    if (img.empty()) {
      std::fprintf(stderr, "error: %s: cannot be read\n", p.c_str());
      return 1;
    }
    if (frame_size.width == 0) frame_size = img.size();
    if (img.size() != frame_size) {
      cv::resize(img, resized, frame_size, 0, 0, cv::INTER_CUBIC);
    } else {
      resized = img;
    }
    if (!writer.isOpened() &&
        !writer.open(out, cv::CAP_FFMPEG,
                     cv::VideoWriter::fourcc(fourcc[0], fourcc[1], fourcc[2], fourcc[3]), fps,
                     frame_size)) {
      std::fprintf(stderr, "error: %s: cannot open a %s video writer\n", out.c_str(), fourcc.c_str());
      return 1;
    }
    for (int k = 0; k < hold; ++k) writer.write(resized);
  }
  writer.release();
  std::printf("%s: %zu images x %d = %zu frames at %g fps, %dx%d, %s\n", out.c_str(), paths.size(),
              hold, paths.size() * hold, fps, frame_size.width, frame_size.height, fourcc.c_str());
  return 0;
}
