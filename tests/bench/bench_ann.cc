// Ungated search benchmark: the HNSW graph path (ChannelView::FindBestApprox and the whole
// Matcher::PushDescriptors with search = ann) against the exhaustive one, on a SYNTHETIC map of
// one dense channel, and the agreement of the two per channel.
//   bench_ann [--frames N] [--channel ldb|gist] [--storage float32|q8|q4] [--m M]
//             [--ef-construction E] [--ef-search E1,E2,...] [--queries Q] [--exact-queries QE]
//             [--build-threads T]
// --storage (gist only): the rows are quantised (map/core/channel_storage.h) after the queries
// are drawn from the float rows, so the graph is built and searched on the codes and the
// exhaustive reference is the exact compact search (float query against the codes).
// Rows are a random walk along a route so that neighbours exist, as on a real route: gist/color
// (1152 floats) an AR(1) walk x_j = 0.95 x_{j-1} + 0.31 e_j (stationary N(0, 1) per element);
// ldb/color (522 bytes, three planes) flips each bit with probability 2% from one frame to the
// next. Queries are noisy copies of a frame that walks the route (0.8..1.2 frames per query):
// gist + N(0, 0.3) per element, ldb with ~12% of its bits flipped. How often the graph's best
// match equals the exhaustive one on REAL data is measured by the real-data part of
// tests/match/ann (Gardens Point, Corridor, Nordland), not here: synthetic agreement says only
// that the graph works.
// Times: the graph build is wall time on --build-threads threads (the machine is shared, see
// docs/benchmarks.md); query times are thread CPU times (one core). Memory: the graph's arrays
// and VmRSS.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <map>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "bench_util.h"
#include "mpr/map/core/channel_storage.h"
#include "mpr/match/ann/hnsw_index.h"
#include "mpr/match/matcher/map_view.h"
#include "mpr/match/matcher/matcher.h"

namespace {

using mpr::bench::Die;
using mpr::match::Descriptor;

constexpr int kGistDim = 1152;
constexpr int kLdbBytes = 522;

struct Args {
  int64_t frames = 1000000;
  std::string channel = "ldb";
  std::string storage = "float32";
  int m = 16, ef_construction = 80, build_threads = 2;
  std::vector<int> ef_search = {32, 64, 96, 160};
  int queries = 1000, exact_queries = 100;
  int calibration_queries = 100;  // Pseudo-queries of the null sample each matcher draws.
};

Args Parse(int argc, char** argv) {
  Args a;
  for (int i = 1; i < argc; ++i) {
    const std::string k = argv[i];
    auto next = [&]() -> std::string {
      if (i + 1 >= argc) Die(k + ": missing value");
      return argv[++i];
    };
    if (k == "--frames") {
      a.frames = std::stoll(next());
    } else if (k == "--channel") {
      a.channel = next();
    } else if (k == "--storage") {
      a.storage = next();
    } else if (k == "--m") {
      a.m = std::stoi(next());
    } else if (k == "--ef-construction") {
      a.ef_construction = std::stoi(next());
    } else if (k == "--build-threads") {
      a.build_threads = std::stoi(next());
    } else if (k == "--ef-search") {
      a.ef_search.clear();
      std::stringstream ss(next());
      std::string e;
      while (std::getline(ss, e, ',')) a.ef_search.push_back(std::stoi(e));
    } else if (k == "--queries") {
      a.queries = std::stoi(next());
    } else if (k == "--calibration-queries") {
      a.calibration_queries = std::stoi(next());
    } else if (k == "--exact-queries") {
      a.exact_queries = std::stoi(next());
    } else {
      Die("unknown argument " + k);
    }
  }
  if (a.channel != "ldb" && a.channel != "gist") Die("--channel: ldb or gist");
  if (a.storage != "float32" && a.storage != "q8" && a.storage != "q4") {
    Die("--storage: float32, q8 or q4");
  }
  if (a.storage != "float32" && a.channel != "gist") Die("--storage q8/q4 needs --channel gist");
  return a;
}

mpr::map::RouteMap SyntheticMap(const Args& a, std::mt19937_64& rng) {
  const int64_t n = a.frames;
  mpr::map::RouteMap m;
  m.segments.push_back({"synthetic", 0, n, "synthetic"});
  m.frames.resize(static_cast<size_t>(n));
  for (int64_t j = 0; j < n; ++j) m.frames[static_cast<size_t>(j)].id = std::to_string(j);
  if (a.channel == "gist") {
    mpr::map::Channel c =
        mpr::test::ChannelHeader("gist", "color", "l2", mpr::map::ElementType::kFloat32, kGistDim);
    c.f32.resize(static_cast<size_t>(n) * kGistDim);
    std::normal_distribution<float> gauss(0.0f, 1.0f);
    const float rho = 0.95f, s = std::sqrt(1.0f - rho * rho);
    for (int d = 0; d < kGistDim; ++d) c.f32[d] = gauss(rng);
    for (int64_t j = 1; j < n; ++j) {
      const float* prev = c.f32.data() + (j - 1) * kGistDim;
      float* row = c.f32.data() + j * kGistDim;
      for (int d = 0; d < kGistDim; ++d) row[d] = rho * prev[d] + s * gauss(rng);
    }
    m.channels.push_back(std::move(c));
    m.matcher.weights["gist/color"] = 1.579;
  } else {
    mpr::map::Channel c = mpr::test::ChannelHeader("ldb", "color", "hamming",
                                                   mpr::map::ElementType::kUint8, kLdbBytes);
    c.u8.resize(static_cast<size_t>(n) * kLdbBytes);
    for (int b = 0; b < kLdbBytes; ++b) c.u8[b] = static_cast<uint8_t>(rng());
    // 2% of the bits: a binomial count of flips per row at uniform positions.
    std::binomial_distribution<int> flips(kLdbBytes * 8, 0.02);
    std::uniform_int_distribution<int> bit(0, kLdbBytes * 8 - 1);
    for (int64_t j = 1; j < n; ++j) {
      uint8_t* row = c.u8.data() + j * kLdbBytes;
      std::memcpy(row, row - kLdbBytes, kLdbBytes);
      for (int k = flips(rng); k > 0; --k) {
        const int b = bit(rng);
        row[b / 8] ^= static_cast<uint8_t>(1u << (b % 8));
      }
    }
    m.channels.push_back(std::move(c));
    m.matcher.weights["ldb/color"] = 0.526;
  }
  return m;
}

Descriptor QueryOf(const mpr::map::Channel& c, int64_t j, std::mt19937_64& rng) {
  Descriptor d;
  if (c.kind == "gist") {
    d.f32.assign(c.f32.begin() + j * c.dimension, c.f32.begin() + (j + 1) * c.dimension);
    std::normal_distribution<float> gauss(0.0f, 0.3f);
    for (float& x : d.f32) x += gauss(rng);
  } else {
    d.u8.assign(c.u8.begin() + j * c.dimension, c.u8.begin() + (j + 1) * c.dimension);
    for (auto& b : d.u8) b ^= static_cast<uint8_t>(rng() & rng() & rng());  // ~12% of bits.
  }
  return d;
}

std::vector<int64_t> Walk(int64_t n, int queries, std::mt19937_64& rng) {
  std::uniform_real_distribution<double> speed(0.8, 1.2), start(0, static_cast<double>(n) * 0.9);
  std::vector<int64_t> out;
  double pos = start(rng);
  for (int q = 0; q < queries; ++q) {
    pos = std::min(pos + speed(rng), static_cast<double>(n - 1));
    out.push_back(static_cast<int64_t>(pos));
  }
  return out;
}

double Pct(std::vector<double> v, double p) {
  v = mpr::bench::Sorted(std::move(v));
  return v[std::min(v.size() - 1, static_cast<size_t>(p * static_cast<double>(v.size())))];
}

}  // namespace

int main(int argc, char** argv) {
  const Args a = Parse(argc, argv);
  std::mt19937_64 rng(2026);
  std::printf("bench_ann: %lld frames, %s/color, m=%d ef_construction=%d\n",
              static_cast<long long>(a.frames), a.channel.c_str(), a.m, a.ef_construction);
  mpr::map::RouteMap m = SyntheticMap(a, rng);
  // Queries from the float rows (a device computes float descriptors), then the storage.
  const std::vector<int64_t> walk = Walk(a.frames, a.queries, rng);
  std::vector<Descriptor> q;
  for (int64_t j : walk) q.push_back(QueryOf(m.channels[0], j, rng));
  if (a.storage != "float32") {
    const auto st = mpr::map::ConvertChannelStorage(
        &m.channels[0],
        a.storage == "q8" ? mpr::map::Quantization::kQ8 : mpr::map::Quantization::kQ4);
    if (!st.ok()) Die(st.ToString());
    std::printf("gist/color stored as %s (%lld code bytes per row)\n", a.storage.c_str(),
                static_cast<long long>(mpr::map::RowBytes(m.channels[0])));
  }
  const long rss_rows = mpr::bench::ProcStatusKiB("VmRSS:");

  mpr::match::HnswBuildOptions bo;
  bo.m = a.m;
  bo.ef_construction = a.ef_construction;
  bo.threads = a.build_threads;
  const auto t0 = std::chrono::steady_clock::now();
  timespec c0{}, c1{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &c0);
  auto graph = mpr::match::BuildHnswIndex(m.channels[0], bo);
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &c1);
  const double build_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const double build_cpu_s = static_cast<double>(c1.tv_sec - c0.tv_sec) +
                             1e-9 * static_cast<double>(c1.tv_nsec - c0.tv_nsec);
  if (!graph.ok()) Die(graph.status().ToString());
  const int64_t graph_bytes = static_cast<int64_t>(
      graph->levels.size() * 4 + graph->offsets.size() * 8 + graph->neighbors.size() * 4);
  std::printf(
      "graph build: %.1f s wall on %d threads, %.1f s CPU (%.1f CPU-us per frame), %d "
      "layers, %.1f MiB (%.1f bytes per frame)\n",
      build_s, a.build_threads, build_cpu_s, build_cpu_s * 1e6 / static_cast<double>(a.frames),
      graph->max_level + 1, static_cast<double>(graph_bytes) / (1 << 20),
      static_cast<double>(graph_bytes) / static_cast<double>(a.frames));
  std::fflush(stdout);
  m.ann.push_back(std::move(graph).value());
  auto view = mpr::match::MapView::FromRouteMap(std::move(m), {}, "synthetic");
  if (!view.ok()) Die(view.status().ToString());
  const mpr::match::ChannelView& cv = (*view)->channels()[0];
  std::printf("memory: VmRSS %ld MiB with the rows, %ld MiB with rows + graph + view\n",
              rss_rows / 1024, mpr::bench::ProcStatusKiB("VmRSS:") / 1024);

  // The queries' exact answers (the exhaustive search is slow: a subset).
  const int ne = std::min(a.exact_queries, a.queries);
  std::vector<mpr::match::BestMatch> exact(static_cast<size_t>(ne));
  std::vector<double> exact_us;
  for (int i = 0; i < ne; ++i) {
    exact_us.push_back(mpr::bench::ThreadCpuUsOf([&] {
      auto b = cv.FindBest(q[static_cast<size_t>(i)], nullptr);
      if (!b.ok()) Die(b.status().ToString());
      exact[static_cast<size_t>(i)] = *b;
    }));
  }
  std::printf("exhaustive FindBest: %d queries, p50 %.0f us, p99 %.0f us (thread CPU)\n", ne,
              Pct(exact_us, 0.5), Pct(exact_us, 0.99));
  std::printf("%8s %8s %12s %12s %14s %12s %12s\n", "ef", "queries", "find_p50_us", "find_p99_us",
              "agree_exact", "push_p50_us", "push_p99_us");
  mpr::match::HnswScratch scratch(a.frames);
  for (int ef : a.ef_search) {
    std::vector<double> us;
    int agree = 0;
    std::vector<int64_t> cand;
    for (int i = 0; i < a.queries; ++i) {
      mpr::match::BestMatch b;
      us.push_back(mpr::bench::ThreadCpuUsOf([&] {
        auto r = cv.FindBestApprox(q[static_cast<size_t>(i)], ef, &scratch, &cand);
        if (!r.ok()) Die(r.status().ToString());
        b = *r;
      }));
      if (i < ne) agree += b.frame == exact[static_cast<size_t>(i)].frame;
    }
    // The whole matcher on the graph path: search, exact re-rank, calibrated rival among the
    // candidates, cone and decision. The null sample is drawn from 100 pseudo-queries (a
    // map from mapbuild stores it; its size does not change the per-query cost).
    mpr::match::MatcherOptions o;
    o.create_extractors = false;
    o.search = mpr::match::SearchMode::kAnn;
    o.ann_ef_search = ef;
    o.calibration.max_pseudo_queries = a.calibration_queries;
    auto matcher = mpr::match::Matcher::Create(*view, o);
    if (!matcher.ok()) Die(matcher.status().ToString());
    std::vector<double> push_us;
    for (int i = 0; i < a.queries; ++i) {
      std::map<std::string, Descriptor> d = {{cv.name(), q[static_cast<size_t>(i)]}};
      mpr::match::MatchResult r;
      push_us.push_back(mpr::bench::ThreadCpuUsOf([&] { r = matcher->PushDescriptors(d); }));
      if (r.status == mpr::match::MatchStatus::kError) Die(r.error.ToString());
      if (r.search != mpr::match::SearchPath::kAnn) Die("the matcher did not take the ann path");
    }
    std::printf("%8d %8d %12.0f %12.0f %9d/%-4d %12.0f %12.0f\n", ef, a.queries, Pct(us, 0.5),
                Pct(us, 0.99), agree, ne, Pct(push_us, 0.5), Pct(push_us, 0.99));
    std::fflush(stdout);
  }
  // The exhaustive matcher for comparison (the same decision, rival over every frame).
  {
    mpr::match::MatcherOptions o;
    o.create_extractors = false;
    o.search = mpr::match::SearchMode::kExact;
    o.calibration.max_pseudo_queries = a.calibration_queries;
    auto matcher = mpr::match::Matcher::Create(*view, o);
    if (!matcher.ok()) Die(matcher.status().ToString());
    std::vector<double> push_us;
    const int nq = std::min(ne, 30);
    for (int i = 0; i < nq; ++i) {
      std::map<std::string, Descriptor> d = {{cv.name(), q[static_cast<size_t>(i)]}};
      mpr::match::MatchResult r;
      push_us.push_back(mpr::bench::ThreadCpuUsOf([&] { r = matcher->PushDescriptors(d); }));
      if (r.search != mpr::match::SearchPath::kExact) Die("the matcher did not search exactly");
    }
    std::printf("exhaustive matcher (search = exact): %d queries, push p50 %.0f us, p99 %.0f us\n",
                nq, Pct(push_us, 0.5), Pct(push_us, 0.99));
  }
  std::printf("VmHWM %ld MiB\n", mpr::bench::ProcStatusKiB("VmHWM:") / 1024);
  return 0;
}
