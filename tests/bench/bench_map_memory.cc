// Map memory benchmark: file size, load time and peak resident memory of MapView::Open for a
// SYNTHETIC map of N frames (default 1M) with gist/color (1152 floats) + ldb/color (522 bytes),
// gist/color stored as float32, q8 or q4 (map/core/channel_storage.h). Frames carry realistic
// metadata: an id "walk/0000123", a colour source "walk/images/frame_0000123.jpg", a timestamp,
// a fix every 1 m along a serpentine path (rows of 10 km, 100 m apart, UTM 32N) and one
// segment; the grid index has 15 m cells. Rows are random (uniform codes, Gaussian floats, random
// bits): incompressible, so file sizes are upper bounds (real rows deflate somewhat).
// Each map is written with WriteRouteMap, then loaded by a fresh child process (this program in
// --load mode) that reports VmHWM (peak RSS) before and after MapView::Open, the wall and CPU
// time of the open, and what the loaded view holds: descriptor bytes, and the frame metadata
// (the view's compact frame table, MapView::frame_table_bytes), and times an ungated gist/color
// FindBest over all frames (float kernel vs q8/q4 codes).
// --ann-ef-construction E (> 0) adds an ungated-search graph (HNSW, m 16, built with 2 threads)
// over each of the two channels before writing (on the q8/q4 codes for compact gist), so the
// loaded view's memory includes them; a graph's size depends on m and its level draws only,
// not on the rows or E, so a small E (e.g. 16) measures the memory at a fraction of the
// build time of the default 80 (graph quality is not measured here: bench_ann).
//   bench_map_memory [--frames N] [--storage float32,q8,q4] [--ann-ef-construction E]
//                    [--dir DIR] [--keep]
//   bench_map_memory --load MAP   (child mode)
#include <sys/resource.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <filesystem>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "bench_util.h"
#include "mpr/map/core/channel_storage.h"
#include "mpr/map/core/geodesy.h"
#include "mpr/map/writer/map_writer.h"
#include "mpr/match/ann/hnsw_index.h"
#include "mpr/match/matcher/map_view.h"

namespace fs = std::filesystem;
using mpr::bench::Die;

namespace {

constexpr int kGistDim = 1152;
constexpr int kLdbBytes = 522;

double CpuMs() {
  timespec ts{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) * 1e3 + static_cast<double>(ts.tv_nsec) * 1e-6;
}

// Heap bytes of a string beyond the std::string object (0 while it fits the SSO buffer).

std::string Padded(int64_t j) {
  char buf[24];
  std::snprintf(buf, sizeof buf, "%07lld", static_cast<long long>(j));
  return buf;
}

mpr::map::RouteMap SyntheticMap(int64_t n, mpr::map::Quantization storage) {
  std::mt19937_64 rng(11);
  mpr::map::RouteMap m;
  const mpr::map::GnssFix origin{59.9139, 10.7522, 0.0, 3.0};  // Oslo, UTM 32N.
  m.utm_zone = mpr::map::UtmZoneFor(origin.lat_deg, origin.lon_deg);
  m.utm_north = true;
  mpr::map::Segment seg;
  seg.name = "walk";
  seg.first_frame = 0;
  seg.frame_count = n;
  seg.source = "walk/manifest.csv";
  m.segments.push_back(seg);
  m.frames.reserve(static_cast<size_t>(n));
  std::vector<double> east, north;
  east.reserve(n);
  north.reserve(n);
  for (int64_t j = 0; j < n; ++j) {
    mpr::map::MapFrame f;
    f.id = "walk/" + Padded(j);
    f.color_source = "walk/images/frame_" + Padded(j) + ".jpg";
    f.timestamp_s = 1.7e9 + 0.5 * static_cast<double>(j);
    const int64_t row = j / 10000, along = j % 10000;
    const double e_off = row % 2 == 0 ? static_cast<double>(along) : 9999.0 - along;
    f.fix = mpr::map::OffsetByMetres(origin, e_off, 100.0 * static_cast<double>(row));
    f.fix.alt_m = 0.0;
    f.fix.accuracy_m = 3.0;
    auto p = mpr::map::ToUtm(f.fix.lat_deg, f.fix.lon_deg, m.utm_zone, m.utm_north);
    if (!p.ok()) Die(p.status().ToString());
    f.easting_m = p->easting_m;
    f.northing_m = p->northing_m;
    east.push_back(f.easting_m);
    north.push_back(f.northing_m);
    m.frames.push_back(std::move(f));
  }
  auto grid = mpr::map::GridIndex::Build(east, north, 15.0);
  if (!grid.ok()) Die(grid.status().ToString());
  m.grid = std::move(grid).value();

  mpr::map::Channel gist =
      mpr::test::ChannelHeader("gist", "color", "l2", mpr::map::ElementType::kFloat32, kGistDim);
  if (storage == mpr::map::Quantization::kNone) {
    std::normal_distribution<float> g(0.0f, 1.0f);
    gist.f32.resize(static_cast<size_t>(n) * kGistDim);
    for (float& x : gist.f32) x = g(rng);
  } else {
    // Codes drawn directly (no float rows in memory); parameters as a trained map has them.
    gist.element_type = mpr::map::ElementType::kUint8;
    gist.quantization = storage;
    gist.quant_offset.assign(kGistDim, -4.0f);
    gist.quant_scale.assign(kGistDim,
                            storage == mpr::map::Quantization::kQ8 ? 8.0f / 255 : 8.0f / 15);
    const int64_t row = mpr::map::CodeBytes(kGistDim, storage);
    gist.u8.resize(static_cast<size_t>(n * row));
    for (size_t k = 0; k < gist.u8.size(); k += 8) {
      const uint64_t r = rng();
      std::memcpy(gist.u8.data() + k, &r, std::min<size_t>(8, gist.u8.size() - k));
    }
  }
  m.channels.push_back(std::move(gist));
  mpr::map::Channel ldb =
      mpr::test::ChannelHeader("ldb", "color", "hamming", mpr::map::ElementType::kUint8, kLdbBytes);
  ldb.u8.resize(static_cast<size_t>(n) * kLdbBytes);
  for (size_t k = 0; k < ldb.u8.size(); k += 8) {
    const uint64_t r = rng();
    std::memcpy(ldb.u8.data() + k, &r, std::min<size_t>(8, ldb.u8.size() - k));
  }
  m.channels.push_back(std::move(ldb));
  m.matcher.weights = {{"gist/color", 1.579}, {"ldb/color", 0.526}};
  return m;
}

// Child: open the map, print "wall_ms cpu_ms hwm_before_kib hwm_after_kib descriptor_bytes
// frame_bytes".
int LoadChild(const std::string& path) {
  const long before = mpr::bench::ProcStatusKiB("VmHWM:");
  const auto t0 = std::chrono::steady_clock::now();
  const double c0 = CpuMs();
  auto view = mpr::match::MapView::Open(path);
  const double cpu_ms = CpuMs() - c0;
  const double wall_ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  if (!view.ok()) Die(view.status().ToString());
  const long after = mpr::bench::ProcStatusKiB("VmHWM:");
  const long resident = mpr::bench::ProcStatusKiB("VmRSS:");  // what stays once opened
  size_t descriptors = 0, frames = 0;
  for (const mpr::map::Channel& c : (*view)->route_map().channels) {
    descriptors += c.f32.capacity() * sizeof(float) + c.u8.capacity() +
                   (c.quant_offset.capacity() + c.quant_scale.capacity()) * sizeof(float);
  }
  frames = static_cast<size_t>((*view)->frame_table_bytes());
  // Ungated gist/color search over every frame (FindBest), thread CPU time, median of 5
  // queries (rows of the map with noise).
  const mpr::match::ChannelView* gist = (*view)->FindChannel("gist/color");
  std::mt19937_64 rng(3);
  std::normal_distribution<float> noise(0.0f, 0.1f);
  std::vector<double> us;
  for (int k = 0; k < 5; ++k) {
    mpr::match::Descriptor q = gist->Row(static_cast<int64_t>(rng() % gist->num_rows()));
    for (float& x : q.f32) x += noise(rng);
    us.push_back(mpr::bench::ThreadCpuUsOf([&] {
      if (!gist->FindBest(q, nullptr).ok()) Die("FindBest failed");
    }));
  }
  int64_t graphs = 0;
  for (const mpr::match::ChannelView& cv : (*view)->channels()) {
    if (cv.ann() != nullptr) graphs += cv.ann()->memory_bytes();
  }
  std::printf("%.1f %.1f %ld %ld %zu %zu %.1f %lld %ld\n", wall_ms, cpu_ms, before, after,
              descriptors, frames, mpr::bench::Median(us), static_cast<long long>(graphs),
              resident);
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc == 3 && std::string(argv[1]) == "--load") return LoadChild(argv[2]);
  int64_t n = 1000000;
  std::vector<std::string> storages = {"float32", "q8", "q4"};
  fs::path dir = fs::temp_directory_path() / ("mpr_bench_map_memory_" + std::to_string(getpid()));
  bool keep = false;
  int ann_ef_construction = 0;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--frames" && i + 1 < argc) {
      n = std::stoll(argv[++i]);
    } else if (a == "--storage" && i + 1 < argc) {
      storages.clear();
      std::stringstream ss(argv[++i]);
      std::string s;
      while (std::getline(ss, s, ',')) storages.push_back(s);
    } else if (a == "--dir" && i + 1 < argc) {
      dir = argv[++i];
    } else if (a == "--keep") {
      keep = true;
    } else if (a == "--ann-ef-construction" && i + 1 < argc) {
      ann_ef_construction = std::stoi(argv[++i]);
    } else {
      Die("usage: bench_map_memory [--frames N] [--storage float32,q8,q4] "
          "[--ann-ef-construction E] [--dir DIR] [--keep]");
    }
  }
  if (n < 1) Die("--frames must be >= 1");
  fs::create_directories(dir);
  std::printf("bench_map_memory: %lld frames, gist/color (%d floats) + ldb/color (%d bytes)\n",
              static_cast<long long>(n), kGistDim, kLdbBytes);
  std::printf("%-8s %10s %10s %10s %10s %12s %12s %12s %12s\n", "storage", "gist_B/fr", "file_MiB",
              "write_s", "open_s", "open_cpu_s", "VmHWM_MiB", "descr_MiB", "frames_MiB");
  for (const std::string& s : storages) {
    auto q = mpr::map::ParseStorage(s);
    if (!q.ok()) Die(q.status().ToString());
    const std::string path = (dir / ("map_" + s + ".h5")).string();
    const auto t0 = std::chrono::steady_clock::now();
    {
      mpr::map::RouteMap m = SyntheticMap(n, *q);
      if (ann_ef_construction > 0) {
        mpr::match::HnswBuildOptions ho;
        ho.ef_construction = ann_ef_construction;
        ho.threads = 2;
        for (const mpr::map::Channel& c : m.channels) {
          const auto tb = std::chrono::steady_clock::now();
          auto g = mpr::match::BuildHnswIndex(c, ho);
          if (!g.ok()) Die(g.status().ToString());
          std::printf("(graph of %s built in %.0f s wall, ef_construction %d)\n", c.name.c_str(),
                      std::chrono::duration<double>(std::chrono::steady_clock::now() - tb).count(),
                      ann_ef_construction);
          std::fflush(stdout);
          m.ann.push_back(std::move(g).value());
        }
      }
      const mpr::map::Status st = mpr::map::WriteRouteMap(m, path);
      if (!st.ok()) Die(st.ToString());
    }
    const double write_s =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    const double file_mib = static_cast<double>(fs::file_size(path)) / (1024.0 * 1024.0);
    const std::string cmd = std::string(argv[0]) + " --load " + path;
    FILE* p = popen(cmd.c_str(), "r");
    if (!p) Die("popen failed");
    double wall = 0, cpu = 0;
    long before = 0, after = 0;
    size_t descriptors = 0, frames = 0;
    double scan_us = 0;
    long long graph_bytes = 0;
    long resident = 0;
    const int got = std::fscanf(p, "%lf %lf %ld %ld %zu %zu %lf %lld %ld", &wall, &cpu, &before,
                                &after, &descriptors, &frames, &scan_us, &graph_bytes, &resident);
    if (pclose(p) != 0 || got != 9) Die("child failed: " + cmd);
    const double gist_bytes = *q == mpr::map::Quantization::kNone
                                  ? 4.0 * kGistDim
                                  : static_cast<double>(mpr::map::CodeBytes(kGistDim, *q));
    std::printf("%-8s %10.0f %10.1f %10.1f %10.2f %12.2f %12.1f %12.1f %12.1f\n", s.c_str(),
                gist_bytes, file_mib, write_s, wall / 1e3, cpu / 1e3, after / 1024.0,
                descriptors / (1024.0 * 1024.0), frames / (1024.0 * 1024.0));
    std::printf(
        "%-8s (VmHWM before open: %.1f MiB; VmRSS once opened: %.1f MiB; graphs in the view: %.1f "
        "MiB; ungated gist/color FindBest over all frames: %.1f ms thread CPU, median of 5)\n",
        "", before / 1024.0, resident / 1024.0,
        static_cast<double>(graph_bytes) / (1024.0 * 1024.0), scan_us / 1e3);
    std::fflush(stdout);
    if (!keep) fs::remove(path);
  }
  if (!keep) fs::remove_all(dir);
  return 0;
}
