// LDB: bits against a brute-force reference, layout, planes, determinism, the
// illumination-invariant transform, JPEG robustness on real images, params round trip (also of
// maps written before planes existed), errors.
#include "mpr/match/descriptors/ldb.h"

#include <algorithm>
#include <cmath>
#include <random>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "common/test_support.h"
#include "match/descriptors/image_test_util.h"
#include "mpr/match/descriptors/distance.h"
#include "mpr/match/descriptors/preprocess.h"

namespace mpr::match {
namespace {

using test::Gardens;

// Mean of image over columns [x0, x1) and rows [y0, y1), by direct summation.
double Mean(const cv::Mat& img, int x0, int y0, int x1, int y1) {
  double s = 0.0;
  for (int y = y0; y < y1; ++y) {
    for (int x = x0; x < x1; ++x) {
      s += img.type() == CV_8UC1 ? img.at<uint8_t>(y, x) : img.at<float>(y, x);
    }
  }
  return s / ((x1 - x0) * (y1 - y0));
}

// LDB as the header defines it, with no integral image.
std::vector<uint8_t> BruteForceLdb(const cv::Mat& img, const LdbOptions& o) {
  std::vector<bool> bits;
  for (int g : o.grids) {
    std::vector<double> q[3];
    for (int r = 0; r < g; ++r) {
      for (int c = 0; c < g; ++c) {
        const int x0 = c * img.cols / g, x1 = (c + 1) * img.cols / g;
        const int y0 = r * img.rows / g, y1 = (r + 1) * img.rows / g;
        const int xm = x0 + (x1 - x0) / 2, ym = y0 + (y1 - y0) / 2;
        q[0].push_back(Mean(img, x0, y0, x1, y1));
        q[1].push_back(xm > x0 ? Mean(img, xm, y0, x1, y1) - Mean(img, x0, y0, xm, y1) : 0.0);
        q[2].push_back(ym > y0 ? Mean(img, x0, ym, x1, y1) - Mean(img, x0, y0, x1, ym) : 0.0);
      }
    }
    for (int i = 0; i < g * g; ++i) {
      for (int j = i + 1; j < g * g; ++j) {
        for (int t = 0; t < 3; ++t) bits.push_back(q[t][i] > q[t][j]);
      }
    }
  }
  std::vector<uint8_t> out((bits.size() + 7) / 8, 0);
  for (size_t k = 0; k < bits.size(); ++k) {
    if (bits[k]) out[k / 8] |= static_cast<uint8_t>(1u << (k % 8));
  }
  return out;
}

TEST_CASE("ldb layout: 1386 bits in 174 bytes per plane, padding zero", "[ldb]") {
  LdbOptions o;
  CHECK(o.NumBits() == 1386);
  CHECK(o.NumBytes() == 174);
  CHECK(o.DescriptorBytes(Modality::kColor) == 3 * 174);
  CHECK(o.DescriptorBytes(Modality::kInfrared) == 2 * 174);
  CHECK(o.DescriptorBytes(Modality::kDepth) == 2 * 174);
  o.planes = {LdbPlane::kInvariant};
  CHECK(o.DescriptorBytes(Modality::kColor) == 174);
  std::mt19937 rng(3);
  cv::Mat img(240, 320, CV_8UC1);
  cv::randu(img, 0, 256);
  std::vector<uint8_t> d;
  REQUIRE(ComputeLdb(img, o, &d).ok());
  REQUIRE(d.size() == 174);
  CHECK((d[173] >> 2) == 0);  // Bits 1386..1391 are padding.
}

TEST_CASE("ldb equals a brute-force reference on random and real images", "[ldb]") {
  std::mt19937 rng(11);
  for (int trial = 0; trial < 6; ++trial) {
    const int w = 20 + static_cast<int>(rng() % 300), h = 12 + static_cast<int>(rng() % 200);
    cv::Mat img(h, w, CV_8UC1);
    cv::theRNG().state = 1000 + trial;
    cv::randu(img, 0, 256);
    cv::GaussianBlur(img, img, cv::Size(0, 0), 1 + trial);  // Structure, not only noise.
    LdbOptions o;
    if (trial == 5) o.grids = {1, 7, 3};
    std::vector<uint8_t> d;
    REQUIRE(ComputeLdb(img, o, &d).ok());
    INFO("trial " << trial << " size " << w << "x" << h);
    CHECK(d == BruteForceLdb(img, o));
  }
  const cv::Mat real = Gardens(42);
  if (real.empty()) return;
  LdbOptions o;
  std::vector<uint8_t> d;
  const cv::Mat grey = ToGrey(real);
  REQUIRE(ComputeLdb(grey, o, &d).ok());
  CHECK(d == BruteForceLdb(grey, o));
  // Float input (the color transform): compare where no two compared values are near-equal,
  // which the random test above covers; here require near-identity (<= 2 bits of 1386).
  const cv::Mat inv = IlluminationInvariant(real, 0.47);
  REQUIRE(ComputeLdb(inv, o, &d).ok());
  const auto ref = BruteForceLdb(inv, o);
  CHECK(HammingDistance(d.data(), ref.data(), d.size()) <= 2);
}

TEST_CASE("illumination-invariant transform: finite at zero pixels, invariant to scaling",
          "[ldb]") {
  cv::Mat bgr(2, 2, CV_8UC3, cv::Scalar(0, 0, 0));
  bgr.at<cv::Vec3b>(0, 1) = cv::Vec3b(255, 255, 255);
  bgr.at<cv::Vec3b>(1, 0) = cv::Vec3b(10, 200, 30);
  const cv::Mat t = IlluminationInvariant(bgr, 0.47);
  REQUIRE(t.type() == CV_32FC1);
  for (int i = 0; i < 4; ++i) CHECK(std::isfinite(t.at<float>(i / 2, i % 2)));
  CHECK(t.at<float>(0, 1) == 0.5f);  // Grey pixels: the log terms cancel exactly.
  CHECK(t.at<float>(0, 0) == 0.5f);
  const double expect =
      0.5 + std::log(200 / 255.0) - 0.47 * std::log(10 / 255.0) - 0.53 * std::log(30 / 255.0);
  CHECK(t.at<float>(1, 0) == Approx(expect).epsilon(1e-5));

  const cv::Mat real = Gardens(90);
  if (real.empty()) return;
  auto x = CreateExtractor("ldb/color", {}, ExtractorContext{});
  REQUIRE(x.ok());
  cv::Mat dark;
  real.convertTo(dark, CV_8UC3, 0.6);
  Descriptor a, b, c;
  REQUIRE((*x)->Extract(real, &a).ok());
  REQUIRE((*x)->Extract(dark, &b).ok());
  REQUIRE((*x)->Extract(Gardens(10), &c).ok());
  // The invariant plane (the last 174 bytes) is what the scaling must not move.
  const uint8_t* ia = a.u8.data() + 2 * 174;
  const int self = HammingDistance(ia, b.u8.data() + 2 * 174, 174);
  const int other = HammingDistance(ia, c.u8.data() + 2 * 174, 174);
  INFO("x0.6: " << self << " bits, other place: " << other << " bits");
  CHECK(self < other / 4);

  // Every grey pixel maps to exactly 0.5: on a grey image every comparison of the invariant
  // plane ties, its bits are all zero and it adds no distance between grey images.
  const cv::Mat grey3 = [&] {
    cv::Mat g, g3;
    cv::cvtColor(real, g, cv::COLOR_BGR2GRAY);
    cv::cvtColor(g, g3, cv::COLOR_GRAY2BGR);
    return g3;
  }();
  Descriptor dg;
  REQUIRE((*x)->Extract(grey3, &dg).ok());
  CHECK(std::all_of(dg.u8.begin() + 2 * 174, dg.u8.end(), [](uint8_t v) { return v == 0; }));
}

TEST_CASE("ldb planes: the descriptor is the planes' LDBs in order", "[ldb]") {
  // Gradient plane: the Sobel magnitude of a ramp f = 3x is 8 * 3 inside the image.
  cv::Mat ramp(20, 30, CV_8UC1);
  for (int y = 0; y < ramp.rows; ++y) {
    for (int x = 0; x < ramp.cols; ++x) ramp.at<uint8_t>(y, x) = static_cast<uint8_t>(3 * x);
  }
  const cv::Mat mag = GradientMagnitude(ramp);
  REQUIRE(mag.type() == CV_32FC1);
  CHECK(mag.at<float>(10, 15) == Approx(24.0));
  CHECK(mag.at<float>(0, 15) == Approx(24.0));  // Reflected border: rows add nothing.

  const cv::Mat img = Gardens(77);
  if (img.empty()) return;
  const LdbOptions o;
  std::vector<uint8_t> grey_bits, grad_bits, inv_bits;
  REQUIRE(ComputeLdb(ToGrey(img), o, &grey_bits).ok());
  REQUIRE(ComputeLdb(GradientMagnitude(ToGrey(img)), o, &grad_bits).ok());
  REQUIRE(ComputeLdb(IlluminationInvariant(img, 0.47), o, &inv_bits).ok());
  auto concat = [](std::initializer_list<const std::vector<uint8_t>*> parts) {
    std::vector<uint8_t> all;
    for (const auto* p : parts) all.insert(all.end(), p->begin(), p->end());
    return all;
  };
  struct Case {
    nlohmann::json params;
    std::vector<uint8_t> expect;
  };
  for (const Case& c :
       {Case{nlohmann::json::object(), concat({&grey_bits, &grad_bits, &inv_bits})},
        Case{{{"planes", {"invariant", "intensity"}}}, concat({&inv_bits, &grey_bits})},
        Case{{{"planes", {"gradient"}}}, grad_bits}}) {
    auto x = CreateExtractor("ldb/color", c.params, ExtractorContext{});
    REQUIRE(x.ok());
    Descriptor d;
    REQUIRE((*x)->Extract(img, &d).ok());
    INFO(c.params.dump());
    CHECK(d.u8 == c.expect);
    CHECK((*x)->dimension() == static_cast<int64_t>(c.expect.size()));
  }
  auto ir = CreateExtractor("ldb/infrared", {}, ExtractorContext{});
  REQUIRE(ir.ok());
  Descriptor d;
  REQUIRE((*ir)->Extract(ToGrey(img), &d).ok());
  CHECK(d.u8 == concat({&grey_bits, &grad_bits}));
  CHECK((*ir)->params()["planes"] == nlohmann::json{"intensity", "gradient"});
}

TEST_CASE("ldb: two JPEG qualities of one image are closer than different places", "[ldb]") {
  const std::vector<int> places = {0, 40, 80, 120, 160, 199};
  for (const char* channel : {"ldb/color", "ldb/infrared"}) {
    test::CheckJpegQualitiesCloserThanPlaces(
        channel, places, [](const Descriptor& a, const Descriptor& b) {
          REQUIRE(a.u8.size() == b.u8.size());
          return HammingDistance(a.u8.data(), b.u8.data(), a.u8.size());
        });
  }
}

TEST_CASE("ldb determinism, params round trip and depth", "[ldb]") {
  const cv::Mat img = Gardens(5);
  if (img.empty()) return;
  for (const char* channel : {"ldb/color", "ldb/infrared"}) {
    for (const nlohmann::json& p :
         {nlohmann::json::object(), nlohmann::json{{"grids", {3, 6}}, {"alpha", 0.3}}}) {
      if (std::string(channel) == "ldb/infrared" && p.contains("alpha")) continue;
      auto a = CreateExtractor(channel, p, ExtractorContext{});
      REQUIRE(a.ok());
      auto b = CreateExtractor(channel, (*a)->params(), ExtractorContext{});
      REQUIRE(b.ok());
      CHECK((*b)->params() == (*a)->params());
      const cv::Mat input = (*a)->modality() == Modality::kColor ? img : ToGrey(img);
      Descriptor da, db, da2;
      REQUIRE((*a)->Extract(input, &da).ok());
      REQUIRE((*a)->Extract(input, &da2).ok());
      REQUIRE((*b)->Extract(input, &db).ok());
      CHECK(da.u8 == da2.u8);
      CHECK(da.u8 == db.u8);
      CHECK(static_cast<int64_t>(da.u8.size()) == (*a)->dimension());
    }
  }
  CHECK((*CreateExtractor("ldb/color", {}, ExtractorContext{}))->params().contains("alpha"));
  {
    // Maps written before planes existed name the one plane by "color_transform".
    auto grey = CreateExtractor("ldb/color", {{"color_transform", "grey"}}, ExtractorContext{});
    REQUIRE(grey.ok());
    CHECK_FALSE((*grey)->params().contains("alpha"));
    CHECK((*grey)->params()["planes"] == nlohmann::json{"intensity"});
    auto again = CreateExtractor("ldb/color", (*grey)->params(), ExtractorContext{});
    REQUIRE(again.ok());
    Descriptor dg;
    REQUIRE((*again)->Extract(img, &dg).ok());
    std::vector<uint8_t> direct;
    REQUIRE(ComputeLdb(ToGrey(img), LdbOptions{}, &direct).ok());
    CHECK(dg.u8 == direct);
    auto paper = CreateExtractor("ldb/color",
                                 {{"color_transform", "illumination_invariant"}, {"alpha", 0.4}},
                                 ExtractorContext{});
    REQUIRE(paper.ok());
    CHECK((*paper)->params()["planes"] == nlohmann::json{"invariant"});
    CHECK((*paper)->params()["alpha"] == 0.4);
    REQUIRE((*paper)->Extract(img, &dg).ok());
    REQUIRE(ComputeLdb(IlluminationInvariant(img, 0.4), LdbOptions{}, &direct).ok());
    CHECK(dg.u8 == direct);
  }
  CHECK_FALSE(
      (*CreateExtractor("ldb/infrared", {}, ExtractorContext{}))->params().contains("alpha"));

  if (!mpr::test::HaveDataset("sevenscenes_stairs_mini/seq-01/frame-000000.depth.png")) return;
  auto x = CreateExtractor("ldb/depth", {{"depth_conversion", {{"scale", "inverse"}}}},
                           ExtractorContext{});
  REQUIRE(x.ok());
  CHECK((*x)->params()["depth_conversion"]["scale"] == "inverse");
  auto depth =
      LoadImage(mpr::test::DatasetPath("sevenscenes_stairs_mini/seq-01/frame-000000.depth.png"),
                Modality::kDepth);
  REQUIRE(depth.ok());
  auto pre = Preprocess(*depth, Modality::kDepth, 320, 240);
  REQUIRE(pre.ok());
  Descriptor d;
  REQUIRE((*x)->Extract(*pre, &d).ok());
  CHECK(d.u8.size() == 2 * 174);
  const cv::Mat d8 = DepthTo8Bit(*pre, DepthConversion::FromJson({{"scale", "inverse"}}).value());
  std::vector<uint8_t> direct, grad;
  REQUIRE(ComputeLdb(d8, LdbOptions{}, &direct).ok());
  REQUIRE(ComputeLdb(GradientMagnitude(d8), LdbOptions{}, &grad).ok());
  direct.insert(direct.end(), grad.begin(), grad.end());
  CHECK(direct == d.u8);
}

TEST_CASE("ldb refuses wrong images and bad options", "[ldb]") {
  auto x = CreateExtractor("ldb/color", {}, ExtractorContext{});
  REQUIRE(x.ok());
  Descriptor d;
  Status s = (*x)->Extract(cv::Mat(240, 320, CV_8UC1), &d);
  CHECK_FALSE(s.ok());
  CHECK_THAT(s.message(), Catch::Contains("ldb/color"));
  CHECK_FALSE((*x)->Extract(cv::Mat(100, 100, CV_8UC3), &d).ok());
  std::vector<uint8_t> out;
  CHECK_FALSE(ComputeLdb(cv::Mat(3, 3, CV_8UC1), LdbOptions{}, &out).ok());
  CHECK_FALSE(ComputeLdb(cv::Mat(30, 30, CV_16UC1), LdbOptions{}, &out).ok());
  for (const nlohmann::json& p :
       {nlohmann::json{{"grids", {2, 2}}}, nlohmann::json{{"grids", {}}},
        nlohmann::json{{"alpha", 2}}, nlohmann::json{{"bits", 3}},
        nlohmann::json{{"color_transform", "hsv"}}, nlohmann::json{{"planes", {"hsv"}}},
        nlohmann::json{{"planes", nlohmann::json::array()}},
        nlohmann::json{{"planes", {"gradient", "gradient"}}},
        nlohmann::json{{"planes", "intensity"}},
        nlohmann::json{{"color_transform", "grey"}, {"planes", {"intensity"}}}}) {
    auto bad = CreateExtractor("ldb/color", p, ExtractorContext{});
    INFO(p.dump());
    REQUIRE_FALSE(bad.ok());
    CHECK_THAT(bad.status().message(), Catch::Contains(p.begin().key()));
  }
  auto ir =
      CreateExtractor("ldb/infrared", {{"planes", {"intensity", "invariant"}}}, ExtractorContext{});
  REQUIRE_FALSE(ir.ok());
  CHECK_THAT(ir.status().message(), Catch::Contains("invariant") && Catch::Contains("infrared"));
}

}  // namespace
}  // namespace mpr::match
