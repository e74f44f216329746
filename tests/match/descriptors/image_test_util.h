// Shared by the descriptor tests on real images: Gardens Point frames at the working size, JPEG
// round trips, and the JPEG-robustness check of the dense kinds.
#pragma once

#include <cstdint>
#include <cstdio>
#include <functional>
#include <string>
#include <vector>

#include <catch2/catch.hpp>
#include <opencv2/imgcodecs.hpp>

#include "common/test_support.h"
#include "mpr/match/descriptors/descriptor.h"
#include "mpr/match/descriptors/preprocess.h"

namespace mpr::match::test {

// The color image at `path`, preprocessed to the working size 320x240.
inline cv::Mat LoadWorking(const std::string& path) {
  auto img = LoadImage(path, Modality::kColor);
  REQUIRE(img.ok());
  auto pre = Preprocess(*img, Modality::kColor, 320, 240);
  REQUIRE(pre.ok());
  return *pre;
}

// Gardens Point frame `index` of traversal `side` at the working size, or an empty Mat if the
// dataset is missing (HaveDataset reports the skip).
inline cv::Mat Gardens(int index, const char* side = "day_left") {
  char name[64];
  std::snprintf(name, sizeof(name), "gardens_point/%s/Image%03d.jpg", side, index);
  if (!mpr::test::HaveDataset(name)) return cv::Mat();
  return LoadWorking(mpr::test::DatasetPath(name));
}

// `image` encoded as JPEG at `quality` (0..100) and decoded again (color).
inline cv::Mat Jpeg(const cv::Mat& image, int quality) {
  std::vector<uint8_t> buf;
  REQUIRE(cv::imencode(".jpg", image, buf, {cv::IMWRITE_JPEG_QUALITY, quality}));
  return cv::imdecode(buf, cv::IMREAD_COLOR);
}

// `channel` (default parameters) describes each of the Gardens Point frames `places` at JPEG
// qualities 95 and 40 (infrared channels: their grey images). By `distance`, each place's two
// descriptors are closer than its quality-95 one is to any other place's quality-40 one.
// Returns without checking when the dataset is missing.
inline void CheckJpegQualitiesCloserThanPlaces(
    const std::string& channel, const std::vector<int>& places,
    const std::function<double(const Descriptor&, const Descriptor&)>& distance) {
  auto x = CreateExtractor(channel, {}, ExtractorContext{});
  REQUIRE(x.ok());
  const bool grey = (*x)->modality() == Modality::kInfrared;
  std::vector<Descriptor> q95, q40;
  for (int i : places) {
    const cv::Mat img = Gardens(i);
    if (img.empty()) return;
    cv::Mat a = Jpeg(img, 95), b = Jpeg(img, 40);
    if (grey) a = ToGrey(a), b = ToGrey(b);
    Descriptor da, db;
    REQUIRE((*x)->Extract(a, &da).ok());
    REQUIRE((*x)->Extract(b, &db).ok());
    q95.push_back(std::move(da));
    q40.push_back(std::move(db));
  }
  for (size_t i = 0; i < q95.size(); ++i) {
    const double same = distance(q95[i], q40[i]);
    for (size_t j = 0; j < q40.size(); ++j) {
      if (j == i) continue;
      INFO(channel << " place " << places[i] << " vs " << places[j]);
      CHECK(same < distance(q95[i], q40[j]));
    }
  }
}

}  // namespace mpr::match::test
