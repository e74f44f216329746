// Benchmark of mapbuild: frames/s on this machine for a color-only and a
// color+depth+infrared configuration, and stored map bytes per frame per channel.
//
// Data: color-only = Gardens Point day_left (200 real 960x540 JPEGs). Color+depth+infrared =
// the 12 real RGB-D frames of the 7-Scenes fixture (640x480 JPEG + 16-bit depth PNG), repeated
// 10 times (120 frames), with infrared DERIVED as the grey of the color image (no dataset here
// has infrared), written once as PNGs to a temporary folder.
//
// Usage: bench_mapbuild [threads=2]   (env MPR_DATASETS_DIR overrides the datasets folder)
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>

#include <unistd.h>

#include <opencv2/imgcodecs.hpp>

#include "bench_util.h"
#include "mpr/map/import/import.h"
#include "mpr/map/reader/map_reader.h"
#include "mpr/map/writer/map_writer.h"
#include "mpr/match/build/map_builder.h"

namespace fs = std::filesystem;
using namespace mpr;

namespace {

double Now() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

int64_t FileSize(const std::string& p) { return static_cast<int64_t>(fs::file_size(p)); }

// Builds, writes, and prints frames/s and per-channel stored bytes per frame.
int Run(const std::string& label, match::BuildOptions o, const std::string& dir) {
  o.output = dir + "/" + label + ".h5";
  match::BuildSummary s;
  const double t0 = Now();
  auto m = match::BuildRouteMap(o, &s);
  if (!m.ok()) {
    std::fprintf(stderr, "error: %s\n", m.status().message().c_str());
    return 1;
  }
  const double build_s = Now() - t0;
  if (auto st = map::WriteRouteMap(*m, o.output); !st.ok()) {
    std::fprintf(stderr, "error: %s\n", st.message().c_str());
    return 1;
  }
  const int64_t total = FileSize(o.output);
  std::printf("%s: %lld frames, %zu channels, threads %d\n", label.c_str(),
              static_cast<long long>(s.frames), s.channels.size(), o.threads);
  std::printf(
      "  extraction %.2f s = %.1f frames/s; whole build (incl. vocabulary) %.2f s = "
      "%.1f frames/s\n",
      s.extraction_seconds, s.frames_per_second, build_s, s.frames / build_s);
  std::printf("  map file %lld bytes = %.0f bytes/frame\n", static_cast<long long>(total),
              static_cast<double>(total) / s.frames);
  std::printf("  %-16s %12s %14s\n", "channel", "stored B/frm", "in-memory B/frm");
  for (size_t c = 0; c < m->channels.size(); ++c) {
    map::RouteMap without = *m;
    without.channels.erase(without.channels.begin() + c);
    without.matcher.weights.erase(m->channels[c].name);
    if (m->channels[c].sparse()) {
      bool other_bow = false;
      for (const auto& ch : without.channels) other_bow = other_bow || ch.sparse();
      if (!other_bow) without.vocabulary = map::VocabularyData();
    }
    const std::string p = dir + "/without.h5";
    if (auto st = map::WriteRouteMap(without, p); !st.ok()) {
      std::fprintf(stderr, "error: %s\n", st.message().c_str());
      return 1;
    }
    const map::Channel& ch = m->channels[c];
    const double mem =
        static_cast<double>(ch.f32.size() * 4 + ch.u8.size() + ch.bow_indptr.size() * 8 +
                            ch.bow_word.size() * 4 + ch.bow_weight.size() * 4) /
        s.frames;
    std::printf("  %-16s %12.0f %14.0f%s\n", ch.name.c_str(),
                static_cast<double>(total - FileSize(p)) / s.frames, mem,
                ch.sparse() ? "  (stored includes the vocabulary if it is the last BoW)" : "");
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  const int threads = argc > 1 ? std::atoi(argv[1]) : 2;
  const std::string data = bench::DatasetsDir(MPR_DEFAULT_DATASETS_DIR);
  if (!fs::exists(data + "/gardens_point/day_left.txt")) {
    std::fprintf(stderr, "error: datasets not found at %s (set MPR_DATASETS_DIR)\n", data.c_str());
    return 1;
  }
  const fs::path dir =
      fs::temp_directory_path() / ("mpr-bench-mapbuild-" + std::to_string(getpid()));
  fs::create_directories(dir);
  int rc = 0;
  {
    match::BuildOptions o;
    o.traversals = {data + "/gardens_point/day_left.txt"};
    o.channels = {"gist/color", "ldb/color", "bow/color"};
    o.threads = threads;
    rc |= Run("color-only", o, dir.string());
  }
  {
    // Color + depth + derived infrared manifest.
    map::Traversal t;
    t.name = "rgbd";
    int k = 0;
    for (int rep = 0; rep < 10; ++rep) {
      for (const char* seq : {"seq-01", "seq-02", "seq-03", "seq-04"}) {
        for (int f = 0; f < 3; ++f, ++k) {
          const std::string base =
              data + "/sevenscenes_stairs_mini/" + seq + "/frame-00000" + std::to_string(f);
          const std::string ir =
              (dir / ("ir-" + std::string(seq) + std::to_string(f) + ".png")).string();
          if (rep == 0) cv::imwrite(ir, cv::imread(base + ".color.jpg", cv::IMREAD_GRAYSCALE));
          map::TraversalFrame fr;
          fr.id = std::to_string(k);
          fr.timestamp_s = k;
          fr.color_path = base + ".color.jpg";
          fr.depth_path = base + ".depth.png";
          fr.infrared_path = ir;
          t.frames.push_back(fr);
        }
      }
    }
    const std::string manifest = (dir / "rgbd.csv").string();
    if (auto st = map::WriteManifest(t, manifest); !st.ok()) {
      std::fprintf(stderr, "error: %s\n", st.message().c_str());
      return 1;
    }
    match::BuildOptions o;
    o.traversals = {manifest};
    o.threads = threads;  // default channels: the eight non-CNN channels
    rc |= Run("color+depth+infrared", o, dir.string());
  }
  std::error_code ec;
  fs::remove_all(dir, ec);
  return rc;
}
