// Descriptor retrieval evaluation: the SAD baseline, option checks, and EvaluateDescriptors
// against a brute-force recomputation on a small real Gardens Point subset.
#include "mpr/match/eval/descriptor_eval.h"

#include <fstream>
#include <random>

#include <opencv2/imgproc.hpp>

#include "common/test_support.h"
#include "mpr/match/descriptors/distance.h"
#include "mpr/match/descriptors/preprocess.h"

namespace mpr::match {
namespace {

TEST_CASE("SAD baseline image: size, patch normalisation, distance", "[descriptor_eval]") {
  cv::Mat img(240, 320, CV_8UC3);
  cv::theRNG().state = 77;
  cv::randu(img, 0, 256);
  SadBaselineOptions o;
  const cv::Mat a = SadBaselineImage(img, o);
  REQUIRE(a.type() == CV_32FC1);
  REQUIRE(a.size() == cv::Size(64, 32));
  for (int y = 0; y < 32; y += 8) {
    for (int x = 0; x < 64; x += 8) {
      cv::Scalar mean, sd;
      cv::meanStdDev(a(cv::Rect(x, y, 8, 8)), mean, sd);
      CHECK(mean[0] == Approx(0.0).margin(1e-4));
      CHECK(sd[0] == Approx(1.0).epsilon(1e-4));
    }
  }
  // Brightness and contrast changes vanish after patch normalisation.
  cv::Mat brighter;
  img.convertTo(brighter, CV_8UC3, 0.5, 20);
  const cv::Mat b = SadBaselineImage(brighter, o);
  cv::Mat other(240, 320, CV_8UC3);
  cv::randu(other, 0, 256);
  const cv::Mat c = SadBaselineImage(other, o);
  CHECK(SadDistance(a, a) == 0.0f);
  CHECK(SadDistance(a, b) < 0.2f * SadDistance(a, c));
  // Mean absolute difference, by hand.
  double sum = 0.0;
  for (int i = 0; i < 64 * 32; ++i)
    sum += std::abs(a.at<float>(i / 64, i % 64) - c.at<float>(i / 64, i % 64));
  CHECK(SadDistance(a, c) == Approx(sum / (64 * 32)).epsilon(1e-5));
  // A flat image becomes zeros.
  const cv::Mat flat = SadBaselineImage(cv::Mat(240, 320, CV_8UC1, cv::Scalar(90)), o);
  CHECK(cv::countNonZero(flat) == 0);
  SadBaselineOptions bad;
  bad.patch = 100;
  CHECK_FALSE(bad.Validate().ok());
  CHECK_THAT(bad.Validate().message(), Catch::Contains("patch"));
}

TEST_CASE("descriptor evaluation options name the bad field", "[descriptor_eval]") {
  DescriptorEvalOptions o;
  o.database = "a", o.query = "b", o.ground_truth = "c";
  CHECK(o.Validate().ok());
  DescriptorEvalOptions e = o;
  e.tolerance = -1;
  CHECK_THAT(e.Validate().message(), Catch::Contains("tolerance"));
  e = o;
  e.channels = {"gist/colour"};
  CHECK_THAT(e.Validate().message(), Catch::Contains("colour"));
  e = o;
  e.channel_params = {{"ldb/depth", {{"alpha", 0.3}}}};
  CHECK_THAT(e.Validate().message(), Catch::Contains("ldb/depth"));
  e = o;
  e.database.clear();
  CHECK_THAT(e.Validate().message(), Catch::Contains("database"));
}

TEST_CASE("EvaluateDescriptors equals a brute-force recomputation on real frames",
          "[descriptor_eval]") {
  if (!mpr::test::HaveDataset("gardens_point/day_right/Image039.jpg")) return;
  mpr::test::TempDir dir;
  // 40 frames of each traversal; ground truth: same index.
  std::ofstream db(dir.File("db.txt")), q(dir.File("q.txt")), gt(dir.File("gt.csv"));
  char name[64];
  for (int i = 0; i < 40; ++i) {
    std::snprintf(name, sizeof(name), "Image%03d.jpg", i);
    db << mpr::test::DatasetPath(std::string("gardens_point/day_left/") + name) << "\n";
    q << mpr::test::DatasetPath(std::string("gardens_point/day_right/") + name) << "\n";
    gt << i << "," << i << "\n";
  }
  db.close(), q.close(), gt.close();
  DescriptorEvalOptions o;
  o.database = dir.File("db.txt");
  o.query = dir.File("q.txt");
  o.ground_truth = dir.File("gt.csv");
  o.tolerance = 2;
  o.channels = {"gist/color", "ldb/ir"};
  o.infrared_from_color = true;
  o.threads = 2;
  size_t progress_calls = 0;
  auto r = EvaluateDescriptors(o, [&](const std::string&, size_t, size_t) { ++progress_calls; });
  INFO(r.status().ToString());
  REQUIRE(r.ok());
  CHECK(progress_calls > 0);
  REQUIRE(r->channels.size() == 3);
  CHECK(r->channels[0].channel == "gist/color");
  CHECK(r->channels[1].channel == "ldb/infrared");
  CHECK(r->channels[2].channel == "sad");
  CHECK(r->database_frames == 40);

  // Brute force: extract, scan, count.
  auto gist = CreateExtractor("gist/color", {}, ExtractorContext{});
  auto ldb = CreateExtractor("ldb/ir", {}, ExtractorContext{});
  REQUIRE(gist.ok());
  REQUIRE(ldb.ok());
  std::vector<Descriptor> gd(40), gq(40), ld(40), lq(40);
  std::vector<cv::Mat> sd(40), sq(40);
  for (int i = 0; i < 40; ++i) {
    std::snprintf(name, sizeof(name), "Image%03d.jpg", i);
    for (int side = 0; side < 2; ++side) {
      const std::string path = mpr::test::DatasetPath(
          std::string(side ? "gardens_point/day_right/" : "gardens_point/day_left/") + name);
      cv::Mat color = *Preprocess(*LoadImage(path, Modality::kColor), Modality::kColor, 320, 240);
      cv::Mat ir =
          *Preprocess(*LoadImage(path, Modality::kInfrared), Modality::kInfrared, 320, 240);
      REQUIRE((*gist)->Extract(color, side ? &gq[i] : &gd[i]).ok());
      REQUIRE((*ldb)->Extract(ir, side ? &lq[i] : &ld[i]).ok());
      (side ? sq : sd)[i] = SadBaselineImage(color, SadBaselineOptions{});
    }
  }
  int correct[3] = {0, 0, 0};
  for (int qi = 0; qi < 40; ++qi) {
    int best[3] = {-1, -1, -1};
    double bv[3] = {0, 0, 0};
    for (int d = 0; d < 40; ++d) {
      const double v[3] = {
          L2Distance(gq[qi].f32.data(), gd[d].f32.data(), 1152),
          double(HammingDistance(lq[qi].u8.data(), ld[d].u8.data(), lq[qi].u8.size())),
          SadDistance(sq[qi], sd[d])};
      for (int c = 0; c < 3; ++c) {
        if (best[c] < 0 || v[c] < bv[c]) best[c] = d, bv[c] = v[c];
      }
    }
    for (int c = 0; c < 3; ++c) correct[c] += std::abs(best[c] - qi) <= 2;
  }
  for (int c = 0; c < 3; ++c) {
    INFO(r->channels[c].channel);
    CHECK(r->channels[c].queries == 40);
    CHECK(r->channels[c].correct == correct[c]);
    CHECK(r->channels[c].recall_at_1 == Approx(correct[c] / 40.0));
  }
  // Results do not depend on the thread count.
  o.threads = 1;
  auto r1 = EvaluateDescriptors(o);
  REQUIRE(r1.ok());
  for (int c = 0; c < 3; ++c) CHECK(r1->channels[c].correct == r->channels[c].correct);

  // A missing image fails the whole run, naming the file.
  std::ofstream(dir.File("bad.txt")) << dir.File("missing.jpg") << "\n";
  o.database = dir.File("bad.txt");
  auto bad = EvaluateDescriptors(o);
  REQUIRE_FALSE(bad.ok());
  CHECK_THAT(bad.status().message(), Catch::Contains("missing.jpg"));
}

}  // namespace
}  // namespace mpr::match
