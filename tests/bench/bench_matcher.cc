// Matcher benchmark, speed and memory:
//  1. Per-query matching time (descriptors given, PushDescriptors) against SYNTHETIC maps of 1k,
//     10k, 100k and 1M frames, with and without GNSS gating (gate 15 m). Descriptors are random
//     with realistic sizes: gist/color 1152 floats, ldb/color 522 bytes (three planes), bow/color
//     ~300 words of a 100 000-word vocabulary. At 1M frames only ldb/color is kept (gist alone
//     would be 4.6 GB and bow ~5 GB with its inverted index, too much for the shared 23 GB
//     machine). Frames lie 1 m apart along a serpentine path (rows of 10 km, 100 m apart) in UTM
//     zone 32N; queries walk the route at 0.8..1.2 frames per query with noisy descriptors and a
//     fix 3 m off.
//  2. Map load time (MapView::Open, i.e. ReadRouteMap + view) and peak resident memory (VmHWM of
//     a fresh child process per map and channel set) for 10k- and 100k-frame map files with
//     gist/color + ldb/color (no bow: a file needs a trained vocabulary), loading one channel
//     vs all.
//  3. End to end per query frame (Matcher::Push: preprocessing + extraction + matching) on the
//     12 real color + depth frames of the 7-Scenes fixture at 320x240 with infrared DERIVED as
//     the grey of the color image, the eight non-CNN channels, against a map built from them.
// Times are thread CPU times (CLOCK_THREAD_CPUTIME_ID; the machine is shared) unless noted.
//   bench_matcher [--quick]          (--quick: 1k and 10k only)
//   bench_matcher --load MAP CHANNELS  (child mode: CHANNELS "all" or comma-separated)
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <map>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "bench_util.h"
#include "mpr/map/core/geodesy.h"
#include "mpr/map/import/import.h"
#include "mpr/map/reader/map_reader.h"
#include "mpr/map/writer/map_writer.h"
#include "mpr/match/build/map_builder.h"
#include "mpr/match/descriptors/preprocess.h"
#include "mpr/match/matcher/map_view.h"
#include "mpr/match/matcher/matcher.h"

namespace {

namespace fs = std::filesystem;
using mpr::bench::Die;
using mpr::bench::ThreadCpuUs;
using mpr::match::Descriptor;

constexpr int kGistDim = 1152;
constexpr int kLdbBytes = 522;  // ldb/color with its default three planes (ldb.h).
constexpr int kWords = 100000;
constexpr int kWordsPerFrame = 300;
constexpr int kZone = 32;
constexpr double kE0 = 500000.0, kN0 = 7000000.0;

void Position(int64_t j, double* e, double* n) {
  const int64_t row = j / 10000, col = j % 10000;
  *e = kE0 + static_cast<double>(row % 2 == 0 ? col : 9999 - col);
  *n = kN0 + 100.0 * static_cast<double>(row);
}

struct Synthetic {
  bool gist = true, ldb = true, bow = true;
};

mpr::map::RouteMap SyntheticMap(int64_t n, const Synthetic& s, std::mt19937_64& rng) {
  mpr::map::RouteMap m;
  m.utm_zone = kZone;
  m.utm_north = true;
  m.segments.push_back({"synthetic", 0, n, "synthetic"});
  m.frames.resize(static_cast<size_t>(n));
  for (int64_t j = 0; j < n; ++j) {
    mpr::map::MapFrame& f = m.frames[static_cast<size_t>(j)];
    f.id = std::to_string(j);
    Position(j, &f.easting_m, &f.northing_m);
    auto g = mpr::map::FromUtm(f.easting_m, f.northing_m, kZone, true);
    if (!g.ok()) Die(g.status().ToString());
    f.fix = *g;
  }
  std::normal_distribution<float> gauss(0.0f, 1.0f);
  if (s.gist) {
    mpr::map::Channel c =
        mpr::test::ChannelHeader("gist", "color", "l2", mpr::map::ElementType::kFloat32, kGistDim);
    c.f32.resize(static_cast<size_t>(n) * kGistDim);
    for (float& x : c.f32) x = gauss(rng);
    m.channels.push_back(std::move(c));
    m.matcher.weights["gist/color"] = 1.579;
  }
  if (s.ldb) {
    mpr::map::Channel c = mpr::test::ChannelHeader("ldb", "color", "hamming",
                                                   mpr::map::ElementType::kUint8, kLdbBytes);
    c.u8.resize(static_cast<size_t>(n) * kLdbBytes);
    for (size_t i = 0; i < c.u8.size(); i += 8) {
      const uint64_t r = rng();
      for (size_t b = 0; b < 8 && i + b < c.u8.size(); ++b) c.u8[i + b] = (r >> (8 * b)) & 0xff;
    }
    m.channels.push_back(std::move(c));
    m.matcher.weights["ldb/color"] = 0.526;
  }
  if (s.bow) {
    mpr::map::Channel c =
        mpr::test::ChannelHeader("bow", "color", "bow_l1", mpr::map::ElementType::kFloat32, kWords);
    c.bow_indptr.reserve(static_cast<size_t>(n) + 1);
    c.bow_indptr.push_back(0);
    std::uniform_int_distribution<uint32_t> word(0, kWords - 1);
    std::vector<uint32_t> w;
    for (int64_t j = 0; j < n; ++j) {
      w.clear();
      for (int e = 0; e < kWordsPerFrame; ++e) w.push_back(word(rng));
      std::sort(w.begin(), w.end());
      w.erase(std::unique(w.begin(), w.end()), w.end());
      for (uint32_t x : w) {
        c.bow_word.push_back(x);
        c.bow_weight.push_back(1.0f / static_cast<float>(w.size()));
      }
      c.bow_indptr.push_back(static_cast<int64_t>(c.bow_word.size()));
    }
    m.channels.push_back(std::move(c));
    m.matcher.weights["bow/color"] = 1.245;
  }
  return m;
}

// A noisy copy of frame j's descriptors.
std::map<std::string, Descriptor> QueryOf(const mpr::map::RouteMap& m, int64_t j,
                                          std::mt19937_64& rng) {
  std::map<std::string, Descriptor> out;
  std::normal_distribution<float> gauss(0.0f, 0.5f);
  for (const auto& c : m.channels) {
    Descriptor d;
    if (c.kind == "gist") {
      d.f32.assign(c.f32.begin() + j * c.dimension, c.f32.begin() + (j + 1) * c.dimension);
      for (float& x : d.f32) x += gauss(rng);
    } else if (c.kind == "ldb") {
      d.u8.assign(c.u8.begin() + j * c.dimension, c.u8.begin() + (j + 1) * c.dimension);
      for (auto& b : d.u8) b ^= static_cast<uint8_t>(rng() & rng() & rng());  // ~12% of bits.
    } else {
      float sum = 0;
      for (int64_t k = c.bow_indptr[j]; k < c.bow_indptr[j + 1]; k += 2) {  // Half the words.
        d.bow.emplace_back(c.bow_word[k], c.bow_weight[k]);
        sum += c.bow_weight[k];
      }
      for (auto& e : d.bow) e.second /= sum;
    }
    out[c.name] = std::move(d);
  }
  return out;
}

struct Timing {
  double median_us = 0, p90_us = 0, mean_us = 0;
  double matched_frac = 0;
};

Timing TimeQueries(mpr::match::Matcher& matcher, const mpr::match::MapView& view, int queries,
                   bool with_fix, std::mt19937_64& rng) {
  const mpr::map::RouteMap& m = view.route_map();  // its channels (the frames are in the view)
  const int64_t n = view.num_frames();
  std::uniform_real_distribution<double> speed(0.8, 1.2), start(0, static_cast<double>(n) * 0.9);
  std::normal_distribution<double> off(0.0, 3.0);
  double pos = start(rng);
  std::vector<double> us;
  int matched = 0;
  matcher.Reset();
  for (int q = 0; q < queries; ++q) {
    pos = std::min(pos + speed(rng), static_cast<double>(n - 1));
    const int64_t j = static_cast<int64_t>(pos);
    auto desc = QueryOf(m, j, rng);
    mpr::map::GnssFix fix;
    if (with_fix) {
      auto g = mpr::map::FromUtm(view.easting_m()[j] + off(rng), view.northing_m()[j] + off(rng),
                                 kZone, true);
      if (!g.ok()) Die(g.status().ToString());
      fix = *g;
    }
    mpr::match::MatchResult r;
    us.push_back(mpr::bench::ThreadCpuUsOf([&] { r = matcher.PushDescriptors(desc, fix); }));
    if (r.status == mpr::match::MatchStatus::kError) Die(r.error.ToString());
    matched += r.matched() && std::llabs(r.frame_index - j) <= 5;
  }
  Timing t;
  const std::vector<double> s = mpr::bench::Sorted(us);
  t.median_us = s[s.size() / 2];
  t.p90_us = s[s.size() * 9 / 10];
  for (double v : s) t.mean_us += v / static_cast<double>(s.size());
  t.matched_frac = static_cast<double>(matched) / queries;
  return t;
}

void PerQuery(bool quick) {
  std::printf("\n== 1. per-query matching (PushDescriptors), synthetic maps, thread CPU time ==\n");
  std::printf("%9s %-30s %-8s %7s %11s %11s %11s %8s\n", "frames", "channels", "gating", "queries",
              "median_us", "p90_us", "mean_us", "correct");
  std::mt19937_64 rng(2026);
  std::vector<int64_t> sizes = {1000, 10000, 100000, 1000000};
  if (quick) sizes.resize(2);
  for (int64_t n : sizes) {
    Synthetic s;
    if (n >= 1000000) s.gist = s.bow = false;
    auto view = mpr::match::MapView::FromRouteMap(SyntheticMap(n, s, rng), {}, "synthetic");
    if (!view.ok()) Die(view.status().ToString());
    std::string names;
    for (const auto& c : (*view)->ChannelNames()) names += (names.empty() ? "" : "+") + c;
    for (bool gated : {false, true}) {
      mpr::match::MatcherOptions o;
      o.create_extractors = false;
      o.gnss_gating = gated;
      o.gnss_radius_m = 15.0;
      auto matcher = mpr::match::Matcher::Create(*view, o);
      if (!matcher.ok()) Die(matcher.status().ToString());
      const int queries = gated ? 2000 : (n >= 100000 ? 60 : (n >= 10000 ? 300 : 2000));
      Timing t = TimeQueries(*matcher, **view, queries, gated, rng);
      std::printf("%9lld %-30s %-8s %7d %11.1f %11.1f %11.1f %8.3f\n", static_cast<long long>(n),
                  names.c_str(), gated ? "15 m" : "none", queries, t.median_us, t.p90_us, t.mean_us,
                  t.matched_frac);
      std::fflush(stdout);
    }
    std::printf("%9s rss after this map: %ld MiB (VmHWM so far %ld MiB)\n", "",
                mpr::bench::ProcStatusKiB("VmRSS:") / 1024,
                mpr::bench::ProcStatusKiB("VmHWM:") / 1024);
  }
}

void LoadChild(const std::string& path, const std::string& channels) {
  mpr::match::MapViewOptions o;
  if (channels != "all") {
    std::stringstream ss(channels);
    std::string c;
    while (std::getline(ss, c, ',')) o.channels.push_back(c);
  }
  const long before = mpr::bench::ProcStatusKiB("VmHWM:");
  const auto t0 = std::chrono::steady_clock::now();
  const double c0 = ThreadCpuUs();
  auto v = mpr::match::MapView::Open(path, o);
  const double cpu_ms = (ThreadCpuUs() - c0) * 1e-3;
  const double wall_ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  if (!v.ok()) Die(v.status().ToString());
  std::printf("%.1f %.1f %ld %ld\n", wall_ms, cpu_ms, mpr::bench::ProcStatusKiB("VmHWM:"), before);
}

void Load(const char* self) {
  std::printf(
      "\n== 2. map load (MapView::Open, checksums on) and peak RSS of a fresh process ==\n");
  std::printf("%9s %-22s %10s %10s %10s %12s %12s\n", "frames", "channels loaded", "file_MiB",
              "wall_ms", "cpu_ms", "VmHWM_MiB", "base_MiB");
  const fs::path dir =
      fs::temp_directory_path() / ("mpr_bench_matcher_" + std::to_string(getpid()));
  fs::create_directories(dir);
  std::mt19937_64 rng(7);
  for (int64_t n : {10000, 100000}) {
    Synthetic s;
    s.bow = false;
    mpr::map::RouteMap m = SyntheticMap(n, s, rng);
    m.matcher.gnss_radius_m = 15.0;
    std::vector<double> e, no;
    for (const auto& f : m.frames) {
      e.push_back(f.easting_m);
      no.push_back(f.northing_m);
    }
    auto g = mpr::map::GridIndex::Build(e, no, 15.0);
    if (!g.ok()) Die(g.status().ToString());
    m.grid = *g;
    const std::string path = (dir / ("map_" + std::to_string(n) + ".h5")).string();
    mpr::map::Status st = mpr::map::WriteRouteMap(m, path);
    if (!st.ok()) Die(st.ToString());
    const double mib = static_cast<double>(fs::file_size(path)) / (1024.0 * 1024.0);
    for (const std::string ch : {"ldb/color", "gist/color", "all"}) {
      std::string cmd = std::string(self) + " --load " + path + " " + ch;
      FILE* p = popen(cmd.c_str(), "r");
      if (!p) Die("popen failed");
      double wall = 0, cpu = 0;
      long hwm = 0, base = 0;
      const int got = std::fscanf(p, "%lf %lf %ld %ld", &wall, &cpu, &hwm, &base);
      if (pclose(p) != 0 || got != 4) Die("child failed: " + cmd);
      std::printf("%9lld %-22s %10.1f %10.1f %10.1f %12.1f %12.1f\n", static_cast<long long>(n),
                  ch == "all" ? "all (gist+ldb)" : ch.c_str(), mib, wall, cpu, hwm / 1024.0,
                  base / 1024.0);
      std::fflush(stdout);
    }
  }
  fs::remove_all(dir);
}

void EndToEnd() {
  std::printf(
      "\n== 3. end to end per query frame (Matcher::Push: preprocess + extract + match) ==\n");
  const std::string root =
      mpr::bench::DatasetsDir(MPR_DEFAULT_DATASETS_DIR) + "/sevenscenes_stairs_mini";
  if (!fs::exists(root)) {
    std::printf("skipped: %s not found\n", root.c_str());
    return;
  }
  const fs::path dir = fs::temp_directory_path() / ("mpr_bench_e2e_" + std::to_string(getpid()));
  fs::create_directories(dir);
  mpr::map::Traversal t;
  t.name = "stairs";
  t.source = root + "; derived: infrared = grey of color (no dataset has infrared)";
  std::vector<mpr::match::QueryFrame> frames;
  for (const char* seq : {"seq-01", "seq-02", "seq-03", "seq-04"}) {
    for (int k = 0; k < 3; ++k) {
      char stem[64];
      std::snprintf(stem, sizeof(stem), "%s/frame-%06d", seq, k);
      mpr::map::TraversalFrame f;
      f.id = stem;
      f.color_path = root + "/" + stem + ".color.jpg";
      f.depth_path = root + "/" + stem + ".depth.png";
      cv::Mat color = cv::imread(f.color_path, cv::IMREAD_COLOR);
      if (color.empty()) Die(f.color_path + ": cannot read");
      cv::Mat grey;
      cv::cvtColor(color, grey, cv::COLOR_BGR2GRAY);
      f.infrared_path = (dir / (std::string(seq) + "_" + std::to_string(k) + "_ir.png")).string();
      cv::imwrite(f.infrared_path, grey);
      t.frames.push_back(f);
      mpr::match::QueryFrame q;
      q.id = stem;
      q.color = color;
      q.depth = cv::imread(f.depth_path, cv::IMREAD_UNCHANGED);
      q.infrared = grey;
      frames.push_back(q);
    }
  }
  const std::string manifest = (dir / "stairs.csv").string();
  mpr::map::Status st = mpr::map::WriteManifest(t, manifest);
  if (!st.ok()) Die(st.ToString());
  mpr::match::BuildOptions bo;
  bo.traversals = {manifest};
  bo.threads = 1;
  auto m = mpr::match::BuildRouteMap(bo, nullptr);
  if (!m.ok()) Die(m.status().ToString());
  auto view = mpr::match::MapView::FromRouteMap(std::move(*m));
  if (!view.ok()) Die(view.status().ToString());
  auto matcher = mpr::match::Matcher::Create(*view);
  if (!matcher.ok()) Die(matcher.status().ToString());
  std::string names;
  for (const auto& c : (*view)->ChannelNames()) names += " " + c;
  std::printf("map: %lld frames, channels%s, vocabulary %lld words\n",
              static_cast<long long>((*view)->num_frames()), names.c_str(),
              static_cast<long long>((*view)->vocabulary().num_words()));
  std::vector<double> total, extract, match;
  for (int round = 0; round < 10; ++round) {
    matcher->Reset();
    for (const auto& q : frames) {
      mpr::match::MatchResult r;
      total.push_back(mpr::bench::ThreadCpuUsOf([&] { r = matcher->Push(q); }) * 1e-3);
      if (r.status == mpr::match::MatchStatus::kError) Die(r.error.ToString());
      extract.push_back(r.extraction_us * 1e-3);
      match.push_back(r.matching_us * 1e-3);
    }
  }
  // The upper median (the value at rank n/2), as in the per-query table.
  auto median = [](const std::vector<double>& v) { return mpr::bench::Sorted(v)[v.size() / 2]; };
  std::printf(
      "frames: 12 real 640x480 color + 16-bit depth (7-Scenes stairs), infrared derived, "
      "working size 320x240; %zu pushes\n",
      total.size());
  std::printf(
      "per frame: total %.2f ms thread CPU (median); extraction %.2f ms, matching %.3f ms "
      "(MatchResult wall-clock medians)\n",
      median(total), median(extract), median(match));
  fs::remove_all(dir);
}

}  // namespace

int main(int argc, char** argv) {
  if (argc == 4 && std::string(argv[1]) == "--load") {
    LoadChild(argv[2], argv[3]);
    return 0;
  }
  const bool quick = argc > 1 && std::string(argv[1]) == "--quick";
  std::printf("bench_matcher%s\n", quick ? " --quick" : "");
  PerQuery(quick);
  Load(argv[0]);
  EndToEnd();
  return 0;
}
