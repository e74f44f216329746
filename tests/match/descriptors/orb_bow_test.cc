#include "mpr/match/descriptors/orb_bow.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <random>
#include <string>
#include <vector>

#include <catch2/catch.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "common/test_support.h"
#include "match/descriptors/bow_test_util.h"
#include "match/descriptors/image_test_util.h"
#include "mpr/match/descriptors/bow_index.h"
#include "mpr/match/descriptors/preprocess.h"
#include "mpr/match/descriptors/vocabulary.h"

namespace mpr::match {
namespace {

BowVector RandomBow(std::mt19937_64& rng, int vocab, int max_words) {
  return test::RandomBow(rng, vocab, max_words, /*min_weight=*/0.01);
}

// 1 - 0.5 * ||a - b||_1 over the union of words, the literal definition.
double LiteralL1Score(const BowVector& a, const BowVector& b) {
  if (a.empty() || b.empty()) return 0.0;
  double l1 = 0;
  size_t i = 0, j = 0;
  while (i < a.size() || j < b.size()) {
    if (j == b.size() || (i < a.size() && a[i].first < b[j].first)) {
      l1 += a[i++].second;
    } else if (i == a.size() || b[j].first < a[i].first) {
      l1 += b[j++].second;
    } else {
      l1 += std::fabs(static_cast<double>(a[i++].second) - b[j++].second);
    }
  }
  return 1.0 - 0.5 * l1;
}

TEST_CASE("BowSimilarity: self 1, in [0,1], symmetric, the DBoW L1 score", "[bow]") {
  std::mt19937_64 rng(5);
  for (int t = 0; t < 500; ++t) {
    const BowVector a = RandomBow(rng, 300, 60);
    const BowVector b = RandomBow(rng, 300, 60);
    const double s = BowSimilarity(a, b);
    CHECK(s >= 0.0);
    CHECK(s <= 1.0);
    CHECK(s == BowSimilarity(b, a));
    CHECK(s == Approx(LiteralL1Score(a, b)).margin(1e-6));
    if (!a.empty()) CHECK(BowSimilarity(a, a) == Approx(1.0).margin(1e-6));
  }
  const BowVector x = {{1, 0.5f}, {4, 0.5f}};
  const BowVector y = {{2, 0.5f}, {7, 0.5f}};
  CHECK(BowSimilarity(x, x) == 1.0);
  CHECK(BowSimilarity(x, y) == 0.0);  // Disjoint.
  CHECK(BowSimilarity(x, {{1, 1.0f}}) == 0.5);
  CHECK(BowSimilarity({}, {}) == 0.0);  // No keypoints matches nothing.
  CHECK(BowSimilarity(x, {}) == 0.0);
}

TEST_CASE("OrbOptions JSON round trip and validation", "[bow]") {
  OrbOptions o;
  o.num_features = 500;
  o.scale_factor = 1.5f;
  o.fast_threshold = 7;
  auto back = OrbOptions::FromJson(o.ToJson());
  REQUIRE(back.ok());
  CHECK(back->num_features == 500);
  CHECK(back->scale_factor == 1.5f);
  CHECK(back->fast_threshold == 7);
  CHECK(back->ToJson() == o.ToJson());
  CHECK(OrbOptions::FromJson(nlohmann::json::object())->num_features == 1000);

  auto unknown = OrbOptions::FromJson({{"nfeatures", 3}});
  REQUIRE(!unknown.ok());
  CHECK_THAT(unknown.status().message(), Catch::Contains("nfeatures"));
  auto type = OrbOptions::FromJson({{"num_levels", "eight"}});
  REQUIRE(!type.ok());
  CHECK_THAT(type.status().message(), Catch::Contains("num_levels"));
  auto range = OrbOptions::FromJson({{"scale_factor", 1.0}});
  REQUIRE(!range.ok());
  CHECK_THAT(range.status().message(), Catch::Contains("scale_factor"));
  o = {};
  o.fast_threshold = 0;
  CHECK_THAT(o.Validate().message(), Catch::Contains("fast_threshold"));
}

TEST_CASE("ORB refuses bad images without throwing", "[bow]") {
  OrbOptions o;
  CHECK(!ExtractOrbDescriptors(cv::Mat(), o).ok());
  CHECK(!ExtractOrbDescriptors(cv::Mat(240, 320, CV_16UC1, cv::Scalar(0)), o).ok());
  CHECK(!ExtractOrbDescriptors(cv::Mat(240, 320, CV_8UC4, cv::Scalar(0)), o).ok());
  // A blank image has no keypoints: 0 x 32, not an error.
  auto blank = ExtractOrbDescriptors(cv::Mat(240, 320, CV_8UC1, cv::Scalar(90)), o);
  REQUIRE(blank.ok());
  CHECK(blank->rows == 0);
  CHECK(blank->cols == 32);
  o.num_levels = 0;
  CHECK(!ExtractOrbDescriptors(cv::Mat(240, 320, CV_8UC1, cv::Scalar(90)), o).ok());
}

std::vector<std::string> GardensList(const std::string& traversal) {
  std::vector<std::string> out;
  std::ifstream in(mpr::test::DatasetPath("gardens_point/" + traversal + ".txt"));
  for (std::string line; std::getline(in, line);) {
    if (!line.empty()) out.push_back(mpr::test::DatasetPath("gardens_point/" + line));
  }
  return out;
}

using test::Jpeg;
using test::LoadWorking;

// One vocabulary from day_left for all real-image tests (trained once).
const map::VocabularyData& GardensVocabulary() {
  static const map::VocabularyData v = [] {
    const std::vector<std::string> list = GardensList("day_left");
    std::vector<cv::Mat> descriptors;
    for (size_t i = 0; i < list.size(); i += 8) {
      auto d = ExtractOrbDescriptors(LoadWorking(list[i]), OrbOptions());
      REQUIRE(d.ok());
      descriptors.push_back(*d);
    }
    VocabularyOptions o;
    o.branching = 10;
    o.depth = 4;
    o.seed = 1;
    o.threads = 2;
    auto r = TrainVocabulary(descriptors, o);
    REQUIRE(r.ok());
    return *r;
  }();
  return v;
}

// The context of BoW extractors over `vocabulary` (borrowed).
ExtractorContext ContextWith(const map::VocabularyData& vocabulary) {
  ExtractorContext ctx;
  ctx.vocabulary = &vocabulary;
  return ctx;
}

TEST_CASE("ORB on real Gardens Point frames gives about 1000 keypoints", "[bow][dataset]") {
  if (!mpr::test::HaveDataset("gardens_point/day_left.txt")) return;
  const std::vector<std::string> list = GardensList("day_left");
  REQUIRE(list.size() == 200);
  std::vector<int> counts;
  for (size_t i = 0; i < list.size(); i += 20) {
    const cv::Mat img = LoadWorking(list[i]);
    auto d = ExtractOrbDescriptors(img, OrbOptions());
    REQUIRE(d.ok());
    CHECK(d->cols == 32);
    CHECK(d->type() == CV_8UC1);
    CHECK(d->rows <= 1000);
    counts.push_back(d->rows);
    // Deterministic, and grey input gives the same as color.
    auto again = ExtractOrbDescriptors(img, OrbOptions());
    cv::Mat grey;
    cv::cvtColor(img, grey, cv::COLOR_BGR2GRAY);
    auto from_grey = ExtractOrbDescriptors(grey, OrbOptions());
    REQUIRE(again.ok());
    REQUIRE(from_grey.ok());
    CHECK(cv::norm(*d, *again, cv::NORM_HAMMING) == 0);
    CHECK(cv::norm(*d, *from_grey, cv::NORM_HAMMING) == 0);
  }
  std::sort(counts.begin(), counts.end());
  INFO("keypoint counts (sorted): " << nlohmann::json(counts).dump());
  CHECK(counts[counts.size() / 2] >= 950);
  CHECK(counts.front() >= 850);
}

TEST_CASE("BoW of one place at two JPEG qualities is closer than different places",
          "[bow][dataset]") {
  if (!mpr::test::HaveDataset("gardens_point/day_right.txt")) return;
  const map::VocabularyData& vocab = GardensVocabulary();
  const ExtractorContext ctx = ContextWith(vocab);
  auto ex = CreateExtractor("bow/color", nlohmann::json::object(), ctx);
  REQUIRE(ex.ok());
  const std::vector<std::string> list = GardensList("day_right");
  const std::vector<size_t> frames = {10, 60, 110, 160};
  std::vector<BowVector> q90, q40;
  for (size_t f : frames) {
    const cv::Mat img = LoadWorking(list[f]);
    Descriptor a, b;
    REQUIRE((*ex)->Extract(Jpeg(img, 90), &a).ok());
    REQUIRE((*ex)->Extract(Jpeg(img, 40), &b).ok());
    REQUIRE(!a.bow.empty());
    q90.push_back(a.bow);
    q40.push_back(b.bow);
  }
  for (size_t i = 0; i < frames.size(); ++i) {
    const double same = BowSimilarity(q90[i], q40[i]);
    for (size_t j = 0; j < frames.size(); ++j) {
      if (i == j) continue;
      const double other = BowSimilarity(q90[i], q40[j]);
      INFO("frame " << frames[i] << " vs " << frames[j] << ": same place " << same << ", different "
                    << other);
      CHECK(same > other);
    }
    CHECK(BowSimilarity(q90[i], q90[i]) == Approx(1.0).margin(1e-6));
  }
}

TEST_CASE("the bow extractor rebuilds from its params and refuses another vocabulary",
          "[bow][dataset]") {
  if (!mpr::test::HaveDataset("gardens_point/day_left.txt")) return;
  const map::VocabularyData& vocab = GardensVocabulary();
  const ExtractorContext ctx = ContextWith(vocab);
  auto ex = CreateExtractor("bow/color", {{"num_features", 800}}, ctx);
  REQUIRE(ex.ok());
  CHECK((*ex)->channel() == "bow/color");
  CHECK((*ex)->modality() == Modality::kColor);
  CHECK(std::string((*ex)->facts().kind) == "bow");
  CHECK((*ex)->dimension() == vocab.num_words());
  const nlohmann::json params = (*ex)->params();
  CHECK(params["num_features"] == 800);
  CHECK(params["vocabulary_fingerprint"] == vocab.fingerprint);
  CHECK(params.contains("scale_factor"));
  CHECK(params.contains("fast_threshold"));

  const cv::Mat img = LoadWorking(GardensList("day_left")[33]);
  auto rebuilt = CreateExtractor("bow/color", params, ctx);
  REQUIRE(rebuilt.ok());
  CHECK((*rebuilt)->params() == params);
  Descriptor a, b;
  REQUIRE((*ex)->Extract(img, &a).ok());
  REQUIRE((*rebuilt)->Extract(img, &b).ok());
  CHECK(a.bow == b.bow);
  CHECK(!a.bow.empty());
  for (const auto& [w, x] : a.bow) CHECK(w < vocab.num_words());

  SECTION("vocabulary fingerprint mismatch is refused") {
    map::VocabularyData other = vocab;
    other.word_idf[0] += 0.5f;
    other.fingerprint = VocabularyFingerprint(other);
    const ExtractorContext ctx2 = ContextWith(other);
    auto refused = CreateExtractor("bow/color", params, ctx2);
    REQUIRE(!refused.ok());
    CHECK(refused.status().code() == map::StatusCode::kMismatch);
    CHECK_THAT(refused.status().message(), Catch::Contains(vocab.fingerprint));
    CHECK_THAT(refused.status().message(), Catch::Contains(other.fingerprint));
    // A stale stored fingerprint (content edited without updating it) is corrupt.
    other.fingerprint = vocab.fingerprint;
    auto stale = CreateExtractor("bow/color", nlohmann::json::object(), ctx2);
    REQUIRE(!stale.ok());
    CHECK(stale.status().code() == map::StatusCode::kCorrupt);
  }
  SECTION("infrared works on grey images; depth and missing vocabulary are refused") {
    auto ir = CreateExtractor("bow/ir", nlohmann::json::object(), ctx);
    REQUIRE(ir.ok());
    CHECK((*ir)->channel() == "bow/infrared");
    cv::Mat grey;
    cv::cvtColor(img, grey, cv::COLOR_BGR2GRAY);
    Descriptor d;
    REQUIRE((*ir)->Extract(grey, &d).ok());
    CHECK(!d.bow.empty());
    CHECK(!(*ir)->Extract(img, &d).ok());  // Color given to an infrared channel.

    CHECK(!CreateExtractor("bow/depth", nlohmann::json::object(), ctx).ok());
    auto no_vocab = CreateExtractor("bow/color", nlohmann::json::object(), ExtractorContext());
    REQUIRE(!no_vocab.ok());
    CHECK_THAT(no_vocab.status().message(), Catch::Contains("vocabulary"));
    auto unknown = CreateExtractor("bow/color", {{"levels", 3}}, ctx);
    REQUIRE(!unknown.ok());
    CHECK_THAT(unknown.status().message(), Catch::Contains("levels"));
  }
  SECTION("wrong image size or type is an error") {
    Descriptor d;
    cv::Mat small;
    cv::resize(img, small, cv::Size(160, 120));
    auto s = (*ex)->Extract(small, &d);
    REQUIRE(!s.ok());
    CHECK_THAT(s.message(), Catch::Contains("320x240"));
    CHECK(!(*ex)->Extract(cv::Mat(240, 320, CV_16UC1, cv::Scalar(0)), &d).ok());
    CHECK(!(*ex)->Extract(img, nullptr).ok());
  }
}

TEST_CASE("BoW place recognition on Gardens Point day_left -> day_right", "[bow][dataset]") {
  if (!mpr::test::HaveDataset("gardens_point/day_right.txt")) return;
  // The vocabulary is trained on every 8th map frame (GardensVocabulary); the map holds all 200
  // day_left frames; every day_right frame is a query (ground truth: same index, +-5 frames).
  const map::VocabularyData& vocab = GardensVocabulary();
  const ExtractorContext ctx = ContextWith(vocab);
  auto ex = CreateExtractor("bow/color", nlohmann::json::object(), ctx);
  REQUIRE(ex.ok());
  map::Channel channel = MakeChannelHeader(**ex);
  channel.bow_indptr.push_back(0);
  for (const std::string& path : GardensList("day_left")) {
    Descriptor d;
    REQUIRE((*ex)->Extract(LoadWorking(path), &d).ok());
    for (const auto& [w, x] : d.bow) {
      channel.bow_word.push_back(w);
      channel.bow_weight.push_back(x);
    }
    channel.bow_indptr.push_back(static_cast<int64_t>(channel.bow_word.size()));
  }
  auto index = BowInvertedIndex::Build(channel, vocab.num_words());
  REQUIRE(index.ok());
  const std::vector<std::string> queries = GardensList("day_right");
  int correct = 0;
  for (size_t i = 0; i < queries.size(); ++i) {
    Descriptor q;
    REQUIRE((*ex)->Extract(LoadWorking(queries[i]), &q).ok());
    const auto best = index->Best(q.bow, nullptr);
    if (std::abs(best.first - static_cast<int64_t>(i)) <= 5) ++correct;
  }
  const double recall = static_cast<double>(correct) / queries.size();
  INFO("recall@1 (tolerance 5) = " << recall);
  // Measured 0.73 with this vocabulary (k 10, 4 levels, 25 frames, seed 1; 0.80 from every 4th
  // frame, 0.79 from all 200); a broken quantiser, weighting or index falls to chance (~0.05).
  CHECK(recall >= 0.65);
}

}  // namespace
}  // namespace mpr::match
