// Video import with frames chosen at keyframes (VideoImportOptions::at_keyframes) against brute
// force: an import keeping every frame gives each frame's image, time and fix; the keyframes
// come from OpenCV's demuxer-only mode. The video is synthetic (made here with OpenCV's
// VideoWriter, H.264): stills that change every half second (scene cuts, so keyframes) around
// a slow pan of five seconds (no scene cut, so marks without a keyframe near them).
#include "mpr/map/import/video_import.h"

#include <cmath>
#include <cstdio>
#include <ctime>
#include <filesystem>
#include <map>
#include <random>
#include <set>
#include <string>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "common/test_support.h"
#include "mpr/map/core/file_util.h"

namespace fs = std::filesystem;
using namespace mpr::map;
using namespace mpr::test;  // TempDir, WriteText

namespace {

constexpr double kFps = 30;
constexpr int kFrames = 360;  // 12 s
constexpr double kStartUtc = 1700000000;

// Blocks of random colour (seeded): one "still".
cv::Mat Still(uint32_t seed) {
  std::mt19937 rng(seed);
  cv::Mat small(6, 8, CV_8UC3);
  for (int y = 0; y < small.rows; ++y)
    for (int x = 0; x < small.cols; ++x)
      small.at<cv::Vec3b>(y, x) = cv::Vec3b(rng() % 256, rng() % 256, rng() % 256);
  cv::Mat big;
  cv::resize(small, big, cv::Size(480, 240), 0, 0, cv::INTER_LINEAR);
  return big;
}

// 0-4 s and 9-12 s: a new still every 0.5 s; 4-9 s: one still panned by 1 px per frame.
void MakeVideo(const std::string& path) {
  cv::VideoWriter w;
  REQUIRE(w.open(path, cv::CAP_FFMPEG, cv::VideoWriter::fourcc('a', 'v', 'c', '1'), kFps,
                 cv::Size(320, 240)));
  const cv::Mat pan = Still(1000);
  for (int i = 0; i < kFrames; ++i) {
    const double t = i / kFps;
    cv::Mat frame;
    if (t >= 4 && t < 9) {
      frame = pan(cv::Rect(i - 120, 0, 320, 240)).clone();
    } else {
      frame = Still(static_cast<uint32_t>(t * 2))(cv::Rect(0, 0, 320, 240)).clone();
    }
    w.write(frame);
  }
}

// A straight walk north-east at about 1.4 m/s, one point per second, covering the video.
void MakeGpx(const std::string& path) {
  std::string s =
      "<?xml version=\"1.0\"?>\n<gpx version=\"1.1\" creator=\"test\" "
      "xmlns=\"http://www.topografix.com/GPX/1/1\"><trk><trkseg>\n";
  for (int k = -2; k <= 16; ++k) {
    const time_t t = static_cast<time_t>(kStartUtc) + k;
    char when[32];
    std::strftime(when, sizeof(when), "%Y-%m-%dT%H:%M:%SZ", std::gmtime(&t));
    char line[160];
    std::snprintf(line, sizeof(line), "<trkpt lat=\"%.7f\" lon=\"%.7f\"><time>%s</time></trkpt>\n",
                  59.9 + 1e-5 * k, 10.7 + 1.7e-5 * k, when);
    s += line;
  }
  s += "</trkseg></trk></gpx>\n";
  WriteText(path, s);
}

// Key packet indices in decode order (OpenCV demuxer-only mode).
std::vector<int> KeyPackets(const std::string& video) {
  cv::VideoCapture raw;
  REQUIRE(raw.open(video, cv::CAP_FFMPEG, {cv::CAP_PROP_FORMAT, -1}));
  std::vector<int> keys;
  for (int n = 0; raw.grab(); ++n) {
    if (raw.get(cv::CAP_PROP_LRF_HAS_KEY_FRAME) != 0) keys.push_back(n);
  }
  return keys;
}

VideoImportOptions Options(const std::string& video, const std::string& gpx,
                           const std::string& frames_dir, double every_s) {
  VideoImportOptions o;
  o.video = video;
  o.gnss_log = gpx;
  o.video_start_utc_s = kStartUtc;
  o.every_s = every_s;
  o.frames_dir = frames_dir;
  return o;
}

std::string Bytes(const std::string& path) {
  Result<std::string> s = ReadFileToString(path);
  REQUIRE(s.ok());
  return *s;
}

std::string Name(int frame) {
  char name[64];
  std::snprintf(name, sizeof(name), "v_%09lld.jpg",
                static_cast<long long>(std::llround(frame / kFps * 1000)));
  return name;
}

struct Fixture {
  TempDir dir;
  std::string video = dir.File("v.mp4"), gpx = dir.File("walk.gpx");
  Traversal all;  // every frame, exact
  std::map<std::string, const TraversalFrame*> by_name;
  Fixture() {
    MakeVideo(video);
    MakeGpx(gpx);
    Result<Traversal> t = ImportVideo(Options(video, gpx, dir.File("all"), 1 / kFps));
    REQUIRE(t.ok());
    all = std::move(*t);
    REQUIRE(all.frames.size() == static_cast<size_t>(kFrames));
    for (const TraversalFrame& f : all.frames) by_name[f.id] = &f;
  }
};

// The expected choice for every mark (brute force over all keyframes): the nearest keyframe
// within tol not taken by the mark before (ties: the earlier), else the first frame at or
// after the mark. Frame indices.
std::vector<int> ExpectedFrames(const std::vector<int>& keys, double every_s, double tol) {
  std::vector<int> out;
  int last_key = -1;
  for (int k = 0; k * every_s <= (kFrames - 1 + 0.5) / kFps; ++k) {
    const double m = k * every_s;
    int best = -1;
    double best_d = 0;
    for (int key : keys) {
      const double d = std::abs(key / kFps - m);
      if (d <= tol + 1e-9 && key != last_key && (best < 0 || d < best_d - 1e-9)) {
        best = key;
        best_d = d;
      }
    }
    if (best >= 0) {
      out.push_back(best);
      last_key = best;
    } else {
      out.push_back(static_cast<int>(std::ceil(m * kFps - 0.5)));
    }
  }
  return out;
}

}  // namespace

TEST_CASE("frames at keyframes are the nearest keyframes, exact frames elsewhere", "[video]") {
  Fixture fx;
  const std::vector<int> keys = KeyPackets(fx.video);
  INFO("keyframes " << keys.size());
  REQUIRE(keys.size() >= 4);
  REQUIRE(keys[0] == 0);
  for (double every_s : {1.0, 2.0}) {
    const double tol = 0.5 * every_s;
    VideoImportOptions o =
        Options(fx.video, fx.gpx, fx.dir.File("k" + std::to_string(every_s)), every_s);
    o.at_keyframes = true;
    VideoImportSummary sum;
    Result<Traversal> t = ImportVideo(o, &sum);
    REQUIRE(t.ok());
    CHECK(sum.frame_choice == "keyframes");
    CHECK(sum.video_frames == kFrames);
    CHECK(sum.keyframes == static_cast<int64_t>(keys.size()));
    CHECK(sum.decoded < kFrames / 2);
    const std::vector<int> want = ExpectedFrames(keys, every_s, tol);
    REQUIRE(t->frames.size() == want.size());
    int exact = 0;
    std::set<int> key_set(keys.begin(), keys.end());
    for (size_t i = 0; i < want.size(); ++i) {
      const TraversalFrame& f = t->frames[i];
      INFO("every_s " << every_s << " mark " << i << " frame " << f.id);
      CHECK(f.id == Name(want[i]));
      exact += key_set.count(want[i]) == 0;
      // Same time, fix and image as the frame in the import of every frame.
      auto it = fx.by_name.find(f.id);
      REQUIRE(it != fx.by_name.end());
      CHECK(f.timestamp_s == it->second->timestamp_s);
      CHECK(f.fix.lat_deg == it->second->fix.lat_deg);
      CHECK(f.fix.lon_deg == it->second->fix.lon_deg);
      CHECK(Bytes(f.color_path) == Bytes(it->second->color_path));
    }
    // The pan has no keyframe: its marks take exact frames (after a seek).
    CHECK(exact > 0);
    CHECK(sum.exact_marks == exact);
  }
}

TEST_CASE("frames at keyframes fall back to decoding every frame when keyframes are sparse",
          "[video]") {
  Fixture fx;
  VideoImportOptions o = Options(fx.video, fx.gpx, fx.dir.File("sparse"), 0.5);
  o.at_keyframes = true;
  o.keyframe_tolerance_s = 0.01;  // almost every mark would need a seek
  VideoImportSummary sum;
  Result<Traversal> t = ImportVideo(o, &sum);
  REQUIRE(t.ok());
  CHECK(sum.frame_choice == "every frame");
  CHECK(sum.decoded == kFrames);
  CHECK(sum.exact_marks == 0);
  bool warned = false;
  for (const std::string& w : t->warnings)
    warned |= w.find("every frame decoded") != std::string::npos;
  CHECK(warned);
  // As without at_keyframes: frames 0, 15, 30, ...
  REQUIRE(t->frames.size() == 24);
  for (size_t i = 0; i < t->frames.size(); ++i) {
    CHECK(t->frames[i].id == Name(static_cast<int>(15 * i)));
    CHECK(Bytes(t->frames[i].color_path) == Bytes(fx.by_name.at(t->frames[i].id)->color_path));
  }
  // Only the fallback's files are written.
  CHECK(std::distance(fs::directory_iterator(fx.dir.File("sparse")), fs::directory_iterator()) ==
        24);
}

TEST_CASE("frames at keyframes: option checks", "[video]") {
  VideoImportOptions o;
  o.video = "v.mp4";
  o.gnss_log = "g.gpx";
  o.frames_dir = "f";
  o.every_m = 5;
  o.at_keyframes = true;
  CHECK(o.Validate().message().find("at_keyframes: needs every_s") != std::string::npos);
  o.every_m = kNaN;
  o.every_s = 2;
  CHECK(o.Validate().ok());
  o.keyframe_tolerance_s = 1.0;
  CHECK(o.Validate().ok());
  o.keyframe_tolerance_s = 1.01;
  CHECK(o.Validate().message().find("keyframe_tolerance_s: 1.01 is outside (0, every_s / 2") !=
        std::string::npos);
  o.keyframe_tolerance_s = 0;
  CHECK(!o.Validate().ok());
  o.keyframe_tolerance_s = 0.5;
  o.at_keyframes = false;
  CHECK(o.Validate().message().find("keyframe_tolerance_s: needs at_keyframes") !=
        std::string::npos);
}

TEST_CASE("a failed import into a folder leaves an earlier import's frames as they were",
          "[video]") {
  Fixture fx;
  std::map<std::string, std::string> before;
  for (const auto& e : fs::directory_iterator(fx.dir.File("all")))
    before[e.path().string()] = Bytes(e.path().string());
  REQUIRE(before.size() == static_cast<size_t>(kFrames));
  // A log that spans the video but with one 200 s gap over it: every frame is decoded and
  // encoded under the earlier import's names, then the import fails (no frame has a fix).
  const std::string gap_gpx = fx.dir.File("gap.gpx");
  WriteText(gap_gpx,
            "<?xml version=\"1.0\"?>\n<gpx version=\"1.1\" creator=\"test\" "
            "xmlns=\"http://www.topografix.com/GPX/1/1\"><trk><trkseg>\n"
            "<trkpt lat=\"59.9\" lon=\"10.7\"><time>2023-11-14T22:11:20Z</time></trkpt>\n"
            "<trkpt lat=\"59.9001\" lon=\"10.7001\"><time>2023-11-14T22:14:40Z</time></trkpt>\n"
            "</trkseg></trk></gpx>\n");
  VideoImportOptions o = Options(fx.video, gap_gpx, fx.dir.File("all"), 1 / kFps);
  o.jpeg_quality = 50;  // so that a frame written under an earlier name would differ
  Result<Traversal> t = ImportVideo(o);
  REQUIRE_FALSE(t.ok());
  CHECK_THAT(t.status().message(), Catch::Contains("got a fix"));
  std::map<std::string, std::string> after;
  for (const auto& e : fs::directory_iterator(fx.dir.File("all")))
    after[e.path().string()] = Bytes(e.path().string());
  CHECK(after == before);  // same names, same bytes, no temporary file left
}

namespace {

// The bytes of an ISO base media box: 32-bit size (or 1 and a 64-bit size after the type).
std::string Box(const std::string& type, const std::string& payload, uint64_t large_size = 0) {
  std::string b;
  auto be = [&](uint64_t v, int bytes) {
    for (int i = bytes - 1; i >= 0; --i) b.push_back(static_cast<char>((v >> (8 * i)) & 0xff));
  };
  if (large_size != 0) {
    be(1, 4);
    b += type;
    be(large_size, 8);
  } else {
    be(8 + payload.size(), 4);
    b += type;
  }
  return b + payload;
}

}  // namespace

TEST_CASE("the MP4 creation time: read from moov/mvhd, damaged sizes refused", "[video]") {
  mpr::test::TempDir dir;
  // mvhd version 0: version+flags (4), creation (4) = 2024-05-01T09:30:00Z in MP4 seconds
  // (from 1904-01-01: 2082844800 s before 1970), modification (4).
  const uint64_t created = 1714555800ULL + 2082844800ULL;
  std::string mvhd(12, '\0');
  for (int i = 0; i < 4; ++i) mvhd[4 + i] = static_cast<char>((created >> (8 * (3 - i))) & 0xff);
  const std::string good = Box("ftyp", "isom") + Box("moov", Box("mvhd", mvhd));
  mpr::map::Status w = mpr::map::WriteFileAtomically(dir.File("good.mp4"), good);
  REQUIRE(w.ok());
  auto t = mpr::map::ReadMp4CreationTime(dir.File("good.mp4"));
  INFO(t.status().ToString());
  REQUIRE(t.ok());
  CHECK(*t == 1714555800.0);
  // A 64-bit box size near 2^64 (pos + size wraps): refused as a bad size, not walked into.
  const std::string wrap = Box("ftyp", "isom") + Box("free", "", ~uint64_t{0} - 4) + good;
  REQUIRE(mpr::map::WriteFileAtomically(dir.File("wrap.mp4"), wrap).ok());
  auto bad = mpr::map::ReadMp4CreationTime(dir.File("wrap.mp4"));
  REQUIRE_FALSE(bad.ok());
  CHECK_THAT(bad.status().message(), Catch::Contains("MP4 box 'free' at byte 12 has a bad size"));
}
