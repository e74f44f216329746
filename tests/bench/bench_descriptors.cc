// Descriptor extraction benchmark: per-channel extraction time at the
// working size 320x240, single-threaded, median over many calls on real images, and the total
// of the eight non-CNN channels for one color + depth + infrared frame; then cnn/color with the
// shipped network on one OpenCV thread, and every color channel plus CNN for one frame.
//
// Frames: the 12 registered color/depth pairs of the 7-Scenes "stairs" fixture
// (sevenscenes_stairs_mini, 640x480, preprocessed to 320x240). No dataset here has infrared:
// infrared is DERIVED as the grey of the color image (cv::COLOR_BGR2GRAY). The BoW channels use
// a small vocabulary trained in this program (TrainVocabulary, k = 10, L = 5, seed 0) from the
// ORB features of the same 12 frames plus 20 Gardens Point day_left frames.
//
// Usage: bench_descriptors [rounds]   (default 30 rounds over the 12 frames per channel)
// Datasets: env MPR_DATASETS_DIR, else the build's MPR_DATASETS_DIR.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "bench_util.h"
#include "mpr/match/cnn/cnn.h"
#include "mpr/match/descriptors/descriptor.h"
#include "mpr/match/descriptors/orb_bow.h"
#include "mpr/match/descriptors/preprocess.h"
#include "mpr/match/descriptors/vocabulary.h"

namespace {

using mpr::bench::Die;
using mpr::bench::Median;
using mpr::match::Modality;

cv::Mat Load(const std::string& path, Modality m) {
  auto img = mpr::match::LoadImage(path, m);
  if (!img.ok()) Die(img.status().ToString());
  auto pre = mpr::match::Preprocess(*img, m, 320, 240);
  if (!pre.ok()) Die(pre.status().ToString());
  return pre->clone();
}

struct Frame {
  cv::Mat color, depth, infrared;
  const cv::Mat& Of(Modality m) const {
    return m == Modality::kColor ? color : (m == Modality::kDepth ? depth : infrared);
  }
};

}  // namespace

int main(int argc, char** argv) {
  const int rounds = argc > 1 ? std::atoi(argv[1]) : 30;
  if (rounds < 1) Die("rounds must be >= 1");
  const std::string root = mpr::bench::DatasetsDir(MPR_DEFAULT_DATASETS_DIR);

  std::vector<Frame> frames;
  for (const char* seq : {"seq-01", "seq-02", "seq-03", "seq-04"}) {
    for (int i = 0; i < 3; ++i) {
      char stem[128];
      std::snprintf(stem, sizeof(stem), "%s/sevenscenes_stairs_mini/%s/frame-%06d", root.c_str(),
                    seq, i);
      Frame f;
      f.color = Load(std::string(stem) + ".color.jpg", Modality::kColor);
      f.depth = Load(std::string(stem) + ".depth.png", Modality::kDepth);
      f.infrared = mpr::match::ToGrey(f.color).clone();  // Derived infrared.
      frames.push_back(f);
    }
  }

  // A small vocabulary for the BoW channels, from real images.
  mpr::match::OrbOptions orb;
  std::vector<cv::Mat> training;
  for (const Frame& f : frames) {
    auto d = mpr::match::ExtractOrbDescriptors(f.color, orb);
    if (!d.ok()) Die(d.status().ToString());
    training.push_back(*d);
  }
  for (int i = 0; i < 200; i += 10) {
    char path[256];
    std::snprintf(path, sizeof(path), "%s/gardens_point/day_left/Image%03d.jpg", root.c_str(), i);
    auto d = mpr::match::ExtractOrbDescriptors(Load(path, Modality::kColor), orb);
    if (!d.ok()) Die(d.status().ToString());
    training.push_back(*d);
  }
  mpr::match::VocabularyOptions vo;
  vo.branching = 10;
  vo.depth = 5;
  vo.seed = 0;
  auto vocab = mpr::match::TrainVocabulary(training, vo);
  if (!vocab.ok()) Die(vocab.status().ToString());

  mpr::match::ExtractorContext ctx;
  ctx.vocabulary = &*vocab;
  const std::vector<std::string> channels = {"gist/color", "gist/depth",  "gist/infrared",
                                             "ldb/color",  "ldb/depth",   "ldb/infrared",
                                             "bow/color",  "bow/infrared"};
  std::vector<std::unique_ptr<mpr::match::Extractor>> extractors;
  for (const std::string& c : channels) {
    auto x = mpr::match::CreateExtractor(c, {}, ctx);
    if (!x.ok()) Die(x.status().ToString());
    extractors.push_back(std::move(x).value());
  }

  std::printf("bench_descriptors: 320x240, one thread, %d rounds x %zu frames per channel\n",
              rounds, frames.size());
  std::printf(
      "frames: 7-Scenes stairs color+depth (12 frames); infrared derived as grey of "
      "color\n");
  std::printf("vocabulary: %lld words (k=10, L=5) trained from %zu real images\n",
              static_cast<long long>(vocab->num_words()), training.size());
  std::printf("%-14s %12s %12s %10s\n", "channel", "median_ms", "p90_ms", "dimension");
  mpr::match::Descriptor out;
  // Warm-up: first-touch allocations (per-thread scratch, lookup tables).
  for (const auto& x : extractors) {
    for (const Frame& f : frames) {
      if (!x->Extract(f.Of(x->modality()), &out).ok()) Die("extraction failed: " + x->channel());
    }
  }
  double sum_medians = 0.0;
  for (const auto& x : extractors) {
    std::vector<double> ms;
    for (int r = 0; r < rounds; ++r) {
      for (const Frame& f : frames) {
        mpr::map::Status s;
        ms.push_back(mpr::bench::ThreadCpuUsOf([&] { s = x->Extract(f.Of(x->modality()), &out); }) *
                     1e-3);
        if (!s.ok()) Die(s.ToString());
      }
    }
    const double med = Median(ms);
    ms = mpr::bench::Sorted(ms);
    sum_medians += med;
    std::printf("%-14s %12.3f %12.3f %10lld\n", x->channel().c_str(), med,
                ms[static_cast<size_t>(0.9 * (ms.size() - 1))],
                static_cast<long long>(x->dimension()));
  }
  // The whole frame: all eight channels back to back.
  std::vector<double> total;
  for (int r = 0; r < rounds; ++r) {
    for (const Frame& f : frames) {
      total.push_back(mpr::bench::ThreadCpuUsOf([&] {
                        for (const auto& x : extractors) {
                          if (!x->Extract(f.Of(x->modality()), &out).ok()) Die("extraction failed");
                        }
                      }) *
                      1e-3);
    }
  }
  std::printf("%-14s %12.3f   (sum of per-channel medians %.3f)\n", "eight channels", Median(total),
              sum_medians);
  std::printf(
      "times are thread CPU time (CLOCK_THREAD_CPUTIME_ID) of Extract() on "
      "preprocessed images\n");

  // cnn/color with the shipped network and options (ShippedCnnOptions), OpenCV limited to one
  // thread (cv::setNumThreads(1)) so that thread CPU time is the whole cost; wall time too.
  cv::setNumThreads(1);
  mpr::match::RegisterCnnExtractor();
  ctx.image_width = 320;
  ctx.image_height = 240;
  auto cnn = mpr::match::CreateExtractor("cnn/color", mpr::match::ShippedCnnOptions().ToJson(), ctx);
  if (!cnn.ok()) Die(cnn.status().ToString());
  for (const Frame& f : frames) {
    if (!(*cnn)->Extract(f.color, &out).ok()) Die("extraction failed: cnn/color");
  }
  std::vector<double> cpu, wall, color_total;
  for (int r = 0; r < rounds; ++r) {
    for (const Frame& f : frames) {
      const auto w0 = std::chrono::steady_clock::now();
      const double t0 = (mpr::bench::ThreadCpuUs() / 1000.0);
      if (!(*cnn)->Extract(f.color, &out).ok()) Die("extraction failed: cnn/color");
      cpu.push_back((mpr::bench::ThreadCpuUs() / 1000.0) - t0);
      wall.push_back(
          std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - w0).count());
    }
  }
  // Every color channel plus CNN for one frame (the on-device budget with a color camera).
  for (int r = 0; r < rounds; ++r) {
    for (const Frame& f : frames) {
      const double t0 = (mpr::bench::ThreadCpuUs() / 1000.0);
      for (const auto& x : extractors) {
        if (x->modality() != Modality::kColor) continue;
        if (!x->Extract(f.color, &out).ok()) Die("extraction failed");
      }
      if (!(*cnn)->Extract(f.color, &out).ok()) Die("extraction failed: cnn/color");
      color_total.push_back((mpr::bench::ThreadCpuUs() / 1000.0) - t0);
    }
  }
  const nlohmann::json p = (*cnn)->params();
  std::printf("cnn/color: %s, layer %s, %dx%d input, pooling %s, OpenCV threads 1\n",
              p["model_path"].get<std::string>().c_str(), p["layers"][0].get<std::string>().c_str(),
              p["input_width"].get<int>(), p["input_height"].get<int>(),
              p["pooling"].get<std::string>().c_str());
  std::sort(cpu.begin(), cpu.end());
  std::printf("%-14s %12.3f %12.3f %10lld   (wall median %.3f ms)\n", "cnn/color", Median(cpu),
              cpu[static_cast<size_t>(0.9 * (cpu.size() - 1))],
              static_cast<long long>((*cnn)->dimension()), Median(wall));
  std::printf("%-14s %12.3f   (gist, ldb, bow on color + cnn/color, thread CPU)\n",
              "color + cnn", Median(color_total));
  return 0;
}
