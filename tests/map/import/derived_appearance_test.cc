// Derived night appearance: deterministic per seed, darker and noisier than the day image,
// files written atomically and labelled as derived, bad input refused with nothing left behind.
#include "mpr/map/import/derived_appearance.h"

#include <filesystem>
#include <iterator>
#include <vector>

#include <opencv2/imgcodecs.hpp>

#include "common/test_support.h"
#include "mpr/map/core/file_util.h"
#include "mpr/map/import/import.h"

namespace fs = std::filesystem;
using namespace mpr::map;
using namespace mpr::test;  // DatasetPath, HaveDataset, TempDir, WriteText

namespace {

TEST_CASE("DeriveNightImage is seeded, darker and noisy", "[night]") {
  // A grey ramp with a bright band: the auto gain cannot bring it back to the day level.
  cv::Mat day(60, 80, CV_8UC3);
  for (int r = 0; r < day.rows; ++r) {
    for (int c = 0; c < day.cols; ++c) {
      const uint8_t v = static_cast<uint8_t>(c * 3 + (r < 10 ? 0 : 10));
      day.at<cv::Vec3b>(r, c) = cv::Vec3b(v, v, v);
    }
  }
  DerivedNightOptions o;
  Result<cv::Mat> a = DeriveNightImage(day, o, 7);
  Result<cv::Mat> b = DeriveNightImage(day, o, 7);
  Result<cv::Mat> c = DeriveNightImage(day, o, 8);
  REQUIRE(a.ok());
  REQUIRE(b.ok());
  REQUIRE(c.ok());
  CHECK(a->size() == day.size());
  CHECK(a->type() == CV_8UC3);
  CHECK(cv::norm(*a, *b, cv::NORM_L1) == 0);  // same seed, same image
  CHECK(cv::norm(*a, *c, cv::NORM_L1) > 0);   // another seed, other noise
  const cv::Scalar day_mean = cv::mean(day), night_mean = cv::mean(*a);
  // Exposure 0.06 with gain <= 8: about half the day light, in linear units.
  CHECK(night_mean[1] < day_mean[1]);
  // The light's cast: less blue than red (the day image is grey).
  CHECK(night_mean[0] < night_mean[2]);
  // Noise: a flat day row is no longer flat at night.
  cv::Scalar m, sd;
  cv::meanStdDev(a->row(30).reshape(1), m, sd);
  CHECK(sd[0] > 0);

  cv::Mat grey(20, 20, CV_8UC1, cv::Scalar(128));
  Result<cv::Mat> g = DeriveNightImage(grey, o, 1);
  REQUIRE(g.ok());
  CHECK(g->type() == CV_8UC1);
  CHECK(cv::mean(*g)[0] < 128);

  CHECK_FALSE(DeriveNightImage(cv::Mat(4, 4, CV_16UC1), o, 1).ok());
  o.exposure = 0;
  CHECK_THAT(DeriveNightImage(day, o, 1).status().message(), Catch::Contains("night.exposure"));
  o = {};
  o.max_gain = 100;
  CHECK_THAT(o.Validate().message(), Catch::Contains("night.max_gain"));
}

TEST_CASE("DeriveNightTraversal writes labelled night frames on real images", "[night][real]") {
  if (!HaveDataset("gardens_point/day_right.txt")) return;
  TempDir dir;
  Result<Traversal> t = LoadTraversal(DatasetPath("gardens_point/day_right.txt"));
  REQUIRE(t.ok());
  t->frames.resize(3);
  const std::string first_day = t->frames[0].color_path;
  DerivedNightOptions o;
  o.frames_dir = dir.File("night");
  o.seed = 5;
  REQUIRE(DeriveNightTraversal(o, &*t).ok());
  CHECK_THAT(t->source, Catch::Contains("; derived: night appearance (exposure 0.06"));
  CHECK_THAT(t->source, Catch::Contains("seed 5"));
  for (size_t i = 0; i < t->frames.size(); ++i) {
    INFO(t->frames[i].color_path);
    CHECK(t->frames[i].color_path.rfind(dir.File("night/") + std::to_string(i) + "_", 0) == 0);
    CHECK(fs::exists(t->frames[i].color_path));
  }
  const cv::Mat day = cv::imread(first_day), night = cv::imread(t->frames[0].color_path);
  REQUIRE(!night.empty());
  Result<cv::Mat> again = DeriveNightImage(day, o, o.seed + 0);
  REQUIRE(again.ok());
  CHECK(cv::norm(*again, night, cv::NORM_L1) == 0);  // PNG is lossless: the model's output

  // An unreadable image stops the derivation and leaves no derived file behind.
  Result<Traversal> u = LoadTraversal(DatasetPath("gardens_point/day_right.txt"));
  REQUIRE(u.ok());
  u->frames.resize(3);
  WriteText(dir.File("broken.jpg"), "not an image");
  u->frames[2].color_path = dir.File("broken.jpg");
  o.frames_dir = dir.File("night2");
  Status s = DeriveNightTraversal(o, &*u);
  REQUIRE_FALSE(s.ok());
  CHECK_THAT(s.message(), Catch::Contains("broken.jpg"));
  CHECK(fs::is_empty(dir.File("night2")));

  // Re-run into the first run's folder: the failure leaves its images as they were.
  std::vector<std::string> before;
  for (const TraversalFrame& f : t->frames) before.push_back(*ReadFileToString(f.color_path));
  o.frames_dir = dir.File("night");
  o.seed = 6;  // different images under the same names
  REQUIRE_FALSE(DeriveNightTraversal(o, &*u).ok());
  for (size_t i = 0; i < t->frames.size(); ++i) {
    CHECK(*ReadFileToString(t->frames[i].color_path) == before[i]);
  }
  CHECK(std::distance(fs::directory_iterator(dir.File("night")), fs::directory_iterator()) == 3);
}

}  // namespace
