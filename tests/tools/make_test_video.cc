// Test helper: writes the images of a list (one path a line, relative to the list's folder) as
// a Motion-JPEG AVI at FPS frames per second, each frame resized to WIDTH x HEIGHT. The video
// is derived data (real frames re-encoded), used by the video-input tests and benchmarks.
// Usage: make_test_video OUT.avi FPS LIST WIDTH HEIGHT [REPEAT]
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <string>
#include <vector>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

int main(int argc, char** argv) {
  if (argc < 6 || argc > 7) {
    std::fprintf(stderr, "usage: make_test_video OUT.avi FPS LIST WIDTH HEIGHT [REPEAT]\n");
    return 2;
  }
  const std::string out = argv[1], list = argv[3];
  const double fps = std::atof(argv[2]);
  const int w = std::atoi(argv[4]), h = std::atoi(argv[5]);
  const int repeat = argc == 7 ? std::atoi(argv[6]) : 1;
  const size_t slash = list.find_last_of('/');
  const std::string dir = slash == std::string::npos ? "." : list.substr(0, slash);
  std::ifstream in(list);
  if (!in) {
    std::fprintf(stderr, "error: %s: cannot be read\n", list.c_str());
    return 1;
  }
  std::vector<std::string> paths;
  for (std::string line; std::getline(in, line);) {
    if (line.empty() || line[0] == '#') continue;
    paths.push_back(line[0] == '/' ? line : dir + "/" + line);
  }
  cv::VideoWriter writer(out, cv::VideoWriter::fourcc('M', 'J', 'P', 'G'), fps, cv::Size(w, h));
  if (!writer.isOpened()) {
    std::fprintf(stderr, "error: %s: cannot open a video writer\n", out.c_str());
    return 1;
  }
  cv::Mat resized;
  for (int r = 0; r < repeat; ++r) {
    for (const std::string& p : paths) {
      const cv::Mat img = cv::imread(p, cv::IMREAD_COLOR);
      if (img.empty()) {
        std::fprintf(stderr, "error: %s: cannot be read as an image\n", p.c_str());
        return 1;
      }
      cv::resize(img, resized, cv::Size(w, h), 0, 0, cv::INTER_LINEAR);
      writer.write(resized);
    }
  }
  return 0;
}
