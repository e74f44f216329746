// Long-run memory benchmark: one Matcher takes a stream of 100 000
// queries through PushDescriptors and the process RSS (VmRSS of /proc/self/status) is printed
// every 10 000 queries. The map is synthetic: 10 000 frames in 4 segments, positioned every 2 m,
// with a 64-float L2 channel (gist/color), a 32-byte Hamming channel (ldb/color) and a BoW
// channel over 10 000 words (about 40 words per frame). Queries walk the route back and forth at
// varying speed with noisy descriptors; every second query has a GNSS fix, every 5000th query
// starts a new walk (Reset). Flat RSS after the first block = no growth per query.
//   bench_stream_memory [queries=100000] [frames=10000]
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <map>
#include <random>
#include <string>
#include <vector>

#include "bench_util.h"
#include "mpr/map/core/geodesy.h"
#include "mpr/match/matcher/map_view.h"
#include "mpr/match/matcher/matcher.h"

namespace {

using mpr::match::Descriptor;

constexpr int kDim = 64;
constexpr int kBytes = 32;
constexpr int kWords = 10000;

mpr::map::RouteMap SyntheticMap(int64_t n, std::mt19937_64& rng) {
  mpr::map::RouteMap m;
  const mpr::map::GnssFix origin{63.4305, 10.3951, mpr::map::kNaN, mpr::map::kNaN};
  m.utm_zone = mpr::map::UtmZoneFor(origin.lat_deg, origin.lon_deg);
  m.utm_north = true;
  const int segments = 4;
  for (int s = 0; s < segments; ++s) {
    mpr::map::Segment seg;
    seg.name = "walk" + std::to_string(s);
    seg.first_frame = s * (n / segments);
    seg.frame_count = (s == segments - 1) ? n - seg.first_frame : n / segments;
    m.segments.push_back(seg);
  }
  for (int64_t j = 0; j < n; ++j) {
    mpr::map::MapFrame f;
    f.id = "f" + std::to_string(j);
    f.segment = static_cast<int32_t>(std::min<int64_t>(segments - 1, j / (n / segments)));
    f.fix = mpr::map::OffsetByMetres(origin, 0.0, 2.0 * j);
    auto p = mpr::map::ToUtm(f.fix.lat_deg, f.fix.lon_deg, m.utm_zone, m.utm_north);
    if (!p.ok()) {
      std::fprintf(stderr, "error: %s\n", p.status().ToString().c_str());
      std::exit(1);
    }
    f.easting_m = p->easting_m;
    f.northing_m = p->northing_m;
    m.frames.push_back(f);
  }
  std::normal_distribution<float> g(0.0f, 1.0f);
  std::uniform_int_distribution<int> byte(0, 255), word(0, kWords - 1);
  mpr::map::Channel l2 =
      mpr::test::ChannelHeader("gist", "color", "l2", mpr::map::ElementType::kFloat32, kDim);
  l2.f32.resize(static_cast<size_t>(n) * kDim);
  for (float& x : l2.f32) x = g(rng);
  mpr::map::Channel ham =
      mpr::test::ChannelHeader("ldb", "color", "hamming", mpr::map::ElementType::kUint8, kBytes);
  ham.u8.resize(static_cast<size_t>(n) * kBytes);
  for (uint8_t& x : ham.u8) x = static_cast<uint8_t>(byte(rng));
  mpr::map::Channel bow =
      mpr::test::ChannelHeader("bow", "color", "bow_l1", mpr::map::ElementType::kFloat32, kWords);
  bow.bow_indptr.push_back(0);
  for (int64_t j = 0; j < n; ++j) {
    std::vector<uint32_t> words;
    for (int e = 0; e < 40; ++e) words.push_back(static_cast<uint32_t>(word(rng)));
    std::sort(words.begin(), words.end());
    words.erase(std::unique(words.begin(), words.end()), words.end());
    for (uint32_t w : words) {
      bow.bow_word.push_back(w);
      bow.bow_weight.push_back(1.0f / static_cast<float>(words.size()));
    }
    bow.bow_indptr.push_back(static_cast<int64_t>(bow.bow_word.size()));
  }
  m.channels = {std::move(l2), std::move(ham), std::move(bow)};
  m.matcher.weights = {{"gist/color", 1.0}, {"ldb/color", 0.5}, {"bow/color", 0.8}};
  return m;
}

}  // namespace

int main(int argc, char** argv) {
  const int64_t queries = argc > 1 ? std::atoll(argv[1]) : 100000;
  const int64_t frames = argc > 2 ? std::atoll(argv[2]) : 10000;
  std::mt19937_64 rng(2026);
  std::printf(
      "bench_stream_memory: %lld queries, synthetic map of %lld frames "
      "(gist/color 64 floats, ldb/color 32 bytes, bow/color 10000 words)\n",
      static_cast<long long>(queries), static_cast<long long>(frames));
  std::printf("rss before map: %ld KiB\n", mpr::bench::ProcStatusKiB("VmRSS:"));
  auto view = mpr::match::MapView::FromRouteMap(SyntheticMap(frames, rng), {}, "synthetic");
  if (!view.ok()) {
    std::fprintf(stderr, "error: %s\n", view.status().ToString().c_str());
    return 1;
  }
  const mpr::map::RouteMap& m = (*view)->route_map();
  mpr::match::MatcherOptions options;
  options.create_extractors = false;
  auto matcher = mpr::match::Matcher::Create(*view, options);
  if (!matcher.ok()) {
    std::fprintf(stderr, "error: %s\n", matcher.status().ToString().c_str());
    return 1;
  }
  std::printf("rss after map and matcher: %ld KiB\n", mpr::bench::ProcStatusKiB("VmRSS:"));
  std::printf("%10s %12s %10s %12s\n", "queries", "rss_KiB", "matched", "us_per_query");
  std::normal_distribution<float> noise(0.0f, 0.3f);
  std::uniform_real_distribution<double> speed_dist(0.5, 2.0);
  double pos = 0.0, speed = 1.0;
  int64_t matched = 0;
  auto block_start = std::chrono::steady_clock::now();
  for (int64_t i = 1; i <= queries; ++i) {
    if (i % 5000 == 1) {
      (*matcher).Reset();
      speed = speed_dist(rng);
      pos = std::uniform_real_distribution<double>(0, static_cast<double>(frames - 1))(rng);
    }
    pos += speed;
    if (pos >= frames - 1) pos = 0;
    const int64_t j = static_cast<int64_t>(pos);
    std::map<std::string, Descriptor> d;
    for (const mpr::map::Channel& c : m.channels) {
      Descriptor x;
      if (c.metric == "l2") {
        x.f32.assign(c.f32.begin() + j * c.dimension, c.f32.begin() + (j + 1) * c.dimension);
        for (float& v : x.f32) v += noise(rng);
      } else if (c.metric == "hamming") {
        x.u8.assign(c.u8.begin() + j * c.dimension, c.u8.begin() + (j + 1) * c.dimension);
      } else {
        for (int64_t e = c.bow_indptr[j]; e < c.bow_indptr[j + 1]; ++e) {
          x.bow.emplace_back(c.bow_word[e], c.bow_weight[e]);
        }
      }
      d[c.name] = std::move(x);
    }
    mpr::map::GnssFix fix;
    if (i % 2 == 0) {
      const mpr::match::ViewFrame f = (*view)->frame(j);
      mpr::map::GnssFix at;
      at.lat_deg = f.lat_deg;
      at.lon_deg = f.lon_deg;
      fix = mpr::map::OffsetByMetres(at, 1.5, -1.0);
    }
    const mpr::match::MatchResult r = matcher->PushDescriptors(d, fix);
    if (r.status == mpr::match::MatchStatus::kError) {
      std::fprintf(stderr, "error at query %lld: %s\n", static_cast<long long>(i),
                   r.error.ToString().c_str());
      return 1;
    }
    matched += r.matched();
    if (i % 10000 == 0) {
      const auto now = std::chrono::steady_clock::now();
      const double us = std::chrono::duration<double, std::micro>(now - block_start).count();
      std::printf("%10lld %12ld %10lld %12.1f\n", static_cast<long long>(i),
                  mpr::bench::ProcStatusKiB("VmRSS:"), static_cast<long long>(matched),
                  us / 10000.0);
      std::fflush(stdout);
      block_start = now;
    }
  }
  return 0;
}
