// GIST on real images: dimensions, determinism, the decimated evaluation against the
// full-resolution reference, prefilter invariance to brightness, JPEG robustness, params
// round trip, errors, thread safety.
#include "mpr/match/descriptors/gist.h"

#include <algorithm>
#include <thread>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "common/test_support.h"
#include "match/descriptors/image_test_util.h"
#include "mpr/match/descriptors/distance.h"
#include "mpr/match/descriptors/preprocess.h"

namespace mpr::match {
namespace {

using test::Gardens;

std::vector<float> Describe(const Extractor& x, const cv::Mat& img) {
  Descriptor d;
  Status s = x.Extract(img, &d);
  INFO(s.ToString());
  REQUIRE(s.ok());
  return d.f32;
}

float Dist(const std::vector<float>& a, const std::vector<float>& b) {
  REQUIRE(a.size() == b.size());
  return L2Distance(a.data(), b.data(), a.size());
}

// Places used as "different places": far apart along the 200-frame route.
const std::vector<int> kPlaces = {0, 40, 80, 120, 160, 199};

TEST_CASE("gist dimensions and determinism", "[gist]") {
  const cv::Mat img = Gardens(10);
  if (img.empty()) return;
  auto color = CreateExtractor("gist/color", {}, ExtractorContext{});
  auto ir = CreateExtractor("gist/ir", {}, ExtractorContext{});
  REQUIRE(color.ok());
  REQUIRE(ir.ok());
  CHECK((*color)->dimension() == 1152);
  CHECK((*ir)->dimension() == 384);
  const auto a = Describe(**color, img), b = Describe(**color, img);
  CHECK(a.size() == 1152);
  CHECK(a == b);
  auto color2 = CreateExtractor("gist/color", {}, ExtractorContext{});
  CHECK(Describe(**color2, img) == a);
  const cv::Mat grey = ToGrey(img);
  const auto g = Describe(**ir, grey);
  CHECK(g.size() == 384);
  for (float v : a) REQUIRE(std::isfinite(v));
  CHECK(*std::max_element(a.begin(), a.end()) > 0.0f);
}

TEST_CASE("decimated gist approximates the full-resolution reference", "[gist]") {
  GistOptions reference;
  reference.decimate = false;
  reference.support_threshold = 0.0;  // Every spectrum bin, every pixel: the plain definition.
  auto fast = Gist::Create(GistOptions{});
  auto full = Gist::Create(reference);
  REQUIRE(fast.ok());
  REQUIRE(full.ok());
  std::vector<float> sum_between;
  double worst = 0.0;
  std::vector<std::vector<float>> refs;
  for (int i : kPlaces) {
    const cv::Mat img = Gardens(i);
    if (img.empty()) return;
    const cv::Mat grey = ToGrey(img);
    std::vector<float> a, b;
    REQUIRE((*fast)->Compute(grey, &a).ok());
    REQUIRE((*full)->Compute(grey, &b).ok());
    const double rel =
        Dist(a, b) / L2Distance(b.data(), std::vector<float>(b.size()).data(), b.size());
    worst = std::max(worst, rel);
    refs.push_back(b);
  }
  // The lattice only changes how cell means are sampled: within a few percent of the norm,
  // and far below the distance between places.
  float min_between = 1e30f;
  for (size_t i = 0; i < refs.size(); ++i) {
    for (size_t j = i + 1; j < refs.size(); ++j)
      min_between = std::min(min_between, Dist(refs[i], refs[j]));
  }
  const float norm0 = L2Distance(refs[0].data(), std::vector<float>(384).data(), 384);
  INFO("worst relative error " << worst << ", closest places " << min_between / norm0);
  CHECK(worst < 0.02);  // Measured 0.4% on Gardens Point (midpoint-sampled lattice).
  CHECK(worst * norm0 < 0.1 * min_between);
}

TEST_CASE("gist prefilter: a brightness-scaled image stays close", "[gist]") {
  auto x = CreateExtractor("gist/color", {}, ExtractorContext{});
  REQUIRE(x.ok());
  std::vector<std::vector<float>> d;
  for (int i : kPlaces) {
    const cv::Mat img = Gardens(i);
    if (img.empty()) return;
    d.push_back(Describe(**x, img));
  }
  float min_between = 1e30f;
  for (size_t i = 0; i < d.size(); ++i) {
    for (size_t j = i + 1; j < d.size(); ++j) min_between = std::min(min_between, Dist(d[i], d[j]));
  }
  for (size_t k = 0; k < kPlaces.size(); ++k) {
    cv::Mat dark;
    Gardens(kPlaces[k]).convertTo(dark, CV_8UC3, 0.6);
    const float self = Dist(Describe(**x, dark), d[k]);
    INFO("place " << kPlaces[k] << ": x0.6 distance " << self << ", closest other place "
                  << min_between);
    CHECK(self < 0.25f * min_between);
  }
}

TEST_CASE("gist: two JPEG qualities of one image are closer than different places", "[gist]") {
  for (const char* channel : {"gist/color", "gist/infrared"}) {
    test::CheckJpegQualitiesCloserThanPlaces(
        channel, kPlaces,
        [](const Descriptor& a, const Descriptor& b) { return Dist(a.f32, b.f32); });
  }
}

TEST_CASE("gist params round-trip to an identical extractor", "[gist]") {
  const cv::Mat img = Gardens(77);
  if (img.empty()) return;
  nlohmann::json custom = {{"internal_width", 96},
                           {"internal_height", 64},
                           {"padding", 8},
                           {"num_orientations", 6},
                           {"oversampling", 2.0}};
  for (const char* channel : {"gist/color", "gist/depth"}) {
    for (const nlohmann::json& p : {nlohmann::json::object(), custom}) {
      auto a = CreateExtractor(channel, p, ExtractorContext{});
      REQUIRE(a.ok());
      const nlohmann::json params = (*a)->params();
      CHECK(params.contains("depth_conversion") == (std::string(channel) == "gist/depth"));
      auto b = CreateExtractor(channel, params, ExtractorContext{});
      REQUIRE(b.ok());
      CHECK((*b)->params() == params);
      CHECK((*b)->dimension() == (*a)->dimension());
      const cv::Mat input = (*a)->modality() == Modality::kColor ? img : ToGrey(img);
      CHECK(Describe(**a, input) == Describe(**b, input));
    }
  }
  auto custom_x = CreateExtractor("gist/infrared", custom, ExtractorContext{});
  REQUIRE(custom_x.ok());
  CHECK((*custom_x)->dimension() == 3 * 6 * 16);
}

TEST_CASE("gist refuses wrong images and bad options with error values", "[gist]") {
  auto color = CreateExtractor("gist/color", {}, ExtractorContext{});
  auto ir = CreateExtractor("gist/ir", {}, ExtractorContext{});
  REQUIRE(color.ok());
  REQUIRE(ir.ok());
  Descriptor d;
  Status grey_as_color = (*color)->Extract(cv::Mat(240, 320, CV_8UC1, cv::Scalar(9)), &d);
  CHECK_FALSE(grey_as_color.ok());
  CHECK_THAT(grey_as_color.message(), Catch::Contains("gist/color"));
  Status wrong_size = (*ir)->Extract(cv::Mat(120, 160, CV_8UC1, cv::Scalar(9)), &d);
  CHECK_FALSE(wrong_size.ok());
  CHECK_THAT(wrong_size.message(), Catch::Contains("160x120"));
  CHECK_FALSE((*ir)->Extract(cv::Mat(240, 320, CV_32FC1), &d).ok());
  CHECK_FALSE((*ir)->Extract(cv::Mat(), &d).ok());

  for (const auto& [key, value] :
       std::vector<std::pair<std::string, nlohmann::json>>{{"num_scales", 0},
                                                           {"grid", 40},
                                                           {"max_frequency", 0.7},
                                                           {"padding", -1},
                                                           {"scale_ratio", 1.0},
                                                           {"decimate", "yes"},
                                                           {"internal_width", 10.5}}) {
    auto bad = CreateExtractor("gist/color", {{key, value}}, ExtractorContext{});
    INFO(key);
    REQUIRE_FALSE(bad.ok());
    CHECK_THAT(bad.status().message(), Catch::Contains(key));
  }
}

TEST_CASE("gist on 7-Scenes depth", "[gist]") {
  if (!mpr::test::HaveDataset("sevenscenes_stairs_mini/seq-01/frame-000000.depth.png")) return;
  auto x = CreateExtractor("gist/depth", {}, ExtractorContext{});
  REQUIRE(x.ok());
  std::vector<std::vector<float>> d;
  for (const char* f : {"seq-01/frame-000000", "seq-03/frame-000000", "seq-02/frame-000002"}) {
    auto depth = LoadImage(
        mpr::test::DatasetPath(std::string("sevenscenes_stairs_mini/") + f + ".depth.png"),
        Modality::kDepth);
    REQUIRE(depth.ok());
    auto pre = Preprocess(*depth, Modality::kDepth, 320, 240);
    REQUIRE(pre.ok());
    d.push_back(Describe(**x, *pre));
    REQUIRE(d.back().size() == 384);
  }
  // seq-01 and seq-03 start 0.22 m apart; descriptors are finite and not all equal.
  for (const auto& v : d) {
    for (float f : v) REQUIRE(std::isfinite(f));
  }
  CHECK(Dist(d[0], d[1]) > 0.0f);
}

TEST_CASE("gist is thread-safe: concurrent extraction gives identical descriptors", "[gist]") {
  const cv::Mat a = Gardens(3), b = Gardens(150);
  if (a.empty() || b.empty()) return;
  auto x = CreateExtractor("gist/color", {}, ExtractorContext{});
  REQUIRE(x.ok());
  const auto ra = Describe(**x, a), rb = Describe(**x, b);
  std::vector<int> mismatches(2, 0);
  std::vector<std::thread> threads;
  for (int t = 0; t < 2; ++t) {
    threads.emplace_back([&, t] {
      for (int i = 0; i < 20; ++i) {
        Descriptor d;
        const cv::Mat& img = (i + t) % 2 ? a : b;
        if (!(*x)->Extract(img, &d).ok() || d.f32 != ((i + t) % 2 ? ra : rb)) ++mismatches[t];
      }
    });
  }
  for (auto& t : threads) t.join();
  CHECK(mismatches[0] == 0);
  CHECK(mismatches[1] == 0);
}

}  // namespace
}  // namespace mpr::match
