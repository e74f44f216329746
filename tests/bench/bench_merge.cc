// Merge benchmark: synthetic shards of one build (as `mapbuild --shard K/N` writes them) merged
// by the mapmerge tool, which streams them (MergeMapFiles), and optionally by the in-memory
// path the tool used before (every shard read whole, MergeMaps, WriteRouteMap). For each
// shard count it prints the merge's wall time, its peak RSS (ru_maxrss of the child process
// that ran it, from wait4), its user + system CPU time, the file sizes, and what holding the
// largest shard in memory takes (peak RSS of a child of this benchmark that reads it whole with
// ReadRouteMap, as a merge that loads its inputs must hold each of them).
//
// Shards: `frames` frames in all, one traversal cut into N equal shards (so the merge joins
// them back into one segment); frame ids "f0000123", image names as a survey would record them
// ("/surveys/city/day1/color/0000123.png"), timestamps, a GNSS fix every frame on a serpentine
// route 1.5 m per frame through a 10 km square (UTM zone 32N), grid cells of 15 m. Channels:
// "ldb" = ldb/color only (522 random bytes per frame, the size mapbuild stores at 320x240),
// "mix" = gist/color (1152 random floats) + ldb/color.
//   bench_merge [frames=1000000] [shard counts=2,8,32] [channels=ldb|mix] [--in-memory] [--keep]
//               [DIR]
// DIR (default $TMPDIR or /tmp) receives the shards and outputs; they are deleted afterwards
// unless --keep is given (then the shards stay, e.g. to profile mapmerge on them by hand, and
// their folder is printed).
#include <fcntl.h>
#include <spawn.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <random>
#include <string>
#include <vector>

#include "bench_util.h"
#include "mpr/map/core/geodesy.h"
#include "mpr/map/ops/map_ops.h"
#include "mpr/map/reader/map_reader.h"
#include "mpr/map/writer/map_writer.h"

extern char** environ;

namespace {

using mpr::bench::Die;
namespace map = mpr::map;

constexpr int kLdbBytes = 522;
constexpr int kGistDim = 1152;
constexpr double kCellM = 15.0;

struct Child {
  double wall_s = 0;
  double cpu_s = 0;  // user + system CPU of the child
  long max_rss_kib = 0;
  int status = 0;
};

// Waits for `pid` and returns its wall time since `t0`, peak RSS and exit status.
Child Reap(pid_t pid, std::chrono::steady_clock::time_point t0) {
  Child c;
  struct rusage ru {};
  if (wait4(pid, &c.status, 0, &ru) != pid) Die("wait4 failed");
  c.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  c.max_rss_kib = ru.ru_maxrss;
  c.cpu_s = static_cast<double>(ru.ru_utime.tv_sec + ru.ru_stime.tv_sec) +
            1e-6 * static_cast<double>(ru.ru_utime.tv_usec + ru.ru_stime.tv_usec);
  return c;
}

// Runs `fn` in a forked child (exit status = its return value).
template <typename Fn>
Child InChild(Fn fn) {
  std::fflush(stdout);
  const auto t0 = std::chrono::steady_clock::now();
  const pid_t pid = fork();
  if (pid < 0) Die("fork failed");
  if (pid == 0) _exit(fn());
  return Reap(pid, t0);
}

// Position of global frame i on the serpentine route (UTM zone 32N, easting/northing).
void RoutePosition(int64_t i, double* e, double* n) {
  const double step = 1.5, side = 10000.0, lane = 20.0;
  const double along = static_cast<double>(i) * step;
  const int64_t lane_index = static_cast<int64_t>(along / side);
  const double t = std::fmod(along, side);
  *e = 560000.0 + (lane_index % 2 == 0 ? t : side - t);
  *n = 7030000.0 + lane * static_cast<double>(lane_index % 500);
}

// Shard k of n (0-based) of the synthetic build, written to `path`.
int WriteShard(int64_t total, int k, int n, bool mix, const std::string& path) {
  const int64_t first = total * k / n, end = total * (k + 1) / n;
  const int64_t count = end - first;
  map::RouteMap m;
  m.utm_zone = 32;
  m.utm_north = true;
  map::Segment seg;
  seg.name = "day1";
  seg.source = "/surveys/city/day1/manifest.csv";
  seg.first_frame = 0;
  seg.frame_count = count;
  m.segments.push_back(seg);
  m.frames.reserve(count);
  for (int64_t i = first; i < end; ++i) {
    map::MapFrame f;
    char id[32];
    std::snprintf(id, sizeof id, "%07lld", static_cast<long long>(i));
    f.id = std::string("f") + id;
    f.color_source = std::string("/surveys/city/day1/color/") + id + ".png";
    f.timestamp_s = 1.7e9 + 0.5 * static_cast<double>(i);
    RoutePosition(i, &f.easting_m, &f.northing_m);
    auto ll = map::FromUtm(f.easting_m, f.northing_m, 32, true);
    if (!ll.ok()) Die(ll.status().ToString());
    f.fix.lat_deg = ll->lat_deg;
    f.fix.lon_deg = ll->lon_deg;
    f.fix.accuracy_m = 3.0;
    auto p = map::ToUtm(f.fix.lat_deg, f.fix.lon_deg, 32, true);  // exact round trip
    f.easting_m = p->easting_m;
    f.northing_m = p->northing_m;
    m.frames.push_back(std::move(f));
  }
  std::mt19937_64 rng(1000 + static_cast<uint64_t>(k));
  if (mix) {
    map::Channel g =
        mpr::test::ChannelHeader("gist", "color", "l2", map::ElementType::kFloat32, kGistDim);
    g.params = {{"scales", 3}, {"orientations", 8}, {"grid", 4}};
    g.f32.resize(static_cast<size_t>(count) * kGistDim);
    std::uniform_real_distribution<float> u(0.0f, 1.0f);
    for (float& v : g.f32) v = u(rng);
    m.channels.push_back(std::move(g));
    m.matcher.weights["gist/color"] = 1.5;
  }
  map::Channel l =
      mpr::test::ChannelHeader("ldb", "color", "hamming", map::ElementType::kUint8, kLdbBytes);
  l.params = {{"planes", 3}};
  l.u8.resize(static_cast<size_t>(count) * kLdbBytes);
  for (size_t i = 0; i < l.u8.size(); i += 8) {
    const uint64_t r = rng();
    for (size_t b = 0; b < 8 && i + b < l.u8.size(); ++b) l.u8[i + b] = (r >> (8 * b)) & 0xff;
  }
  m.channels.push_back(std::move(l));
  m.matcher.weights["ldb/color"] = 0.5;
  std::vector<double> e, nn;
  for (const map::MapFrame& f : m.frames) {
    e.push_back(f.easting_m);
    nn.push_back(f.northing_m);
  }
  auto grid = map::GridIndex::Build(e, nn, kCellM);
  if (!grid.ok()) Die(grid.status().ToString());
  m.grid = std::move(grid).value();
  map::Provenance p;
  p.tool = "mapbuild";
  p.tool_version = "bench";
  p.created_utc = "2026-12-17T00:00:00Z";
  p.config = {{"traversals", {seg.source}},
              {"shard",
               {{"index", k},
                {"count", n},
                {"first_frame", first},
                {"end_frame", end},
                {"total_frames", total}}}};
  m.provenance.push_back(p);
  const map::Status st = map::WriteRouteMap(m, path);
  if (!st.ok()) {
    std::fprintf(stderr, "%s\n", st.ToString().c_str());
    return 1;
  }
  return 0;
}

int64_t FileBytes(const std::string& path) {
  std::error_code ec;
  const auto s = std::filesystem::file_size(path, ec);
  return ec ? -1 : static_cast<int64_t>(s);
}

double MiB(double bytes) { return bytes / (1024.0 * 1024.0); }

}  // namespace

int main(int argc, char** argv) {
  int64_t frames = 1000000;
  std::vector<int> counts = {2, 8, 32};
  bool mix = false, in_memory = false, keep = false;
  const char* tmp = std::getenv("TMPDIR");
  std::string dir = tmp && *tmp ? tmp : "/tmp";
  int positional = 0;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--in-memory") {
      in_memory = true;
    } else if (a == "--keep") {
      keep = true;
    } else if (positional == 0) {
      frames = std::atoll(a.c_str());
      ++positional;
    } else if (positional == 1) {
      counts.clear();
      for (size_t p = 0; p < a.size();) {
        const size_t q = a.find(',', p);
        counts.push_back(std::atoi(a.substr(p, q - p).c_str()));
        p = q == std::string::npos ? a.size() : q + 1;
      }
      ++positional;
    } else if (positional == 2) {
      if (a != "ldb" && a != "mix") Die("channels must be ldb or mix");
      mix = a == "mix";
      ++positional;
    } else {
      dir = a;
    }
  }
  if (frames < 2) Die("frames must be >= 2");
  dir += "/mpr-bench-merge-" + std::to_string(getpid());
  std::filesystem::create_directories(dir);
  std::printf("merge benchmark: %lld frames, channels %s, mapmerge %s\n",
              static_cast<long long>(frames), mix ? "gist/color + ldb/color" : "ldb/color",
              MPR_MAPMERGE);
  std::printf("%7s %10s %12s %12s %12s %9s %9s %11s %9s %10s %9s %8s\n", "shards", "frames/sh",
              "largest MiB", "inputs MiB", "output MiB", "wall s", "CPU s", "peak RSS MiB",
              "RSS/shard", "CPU s/M fr", "held MiB", "RSS/held");
  for (int n : counts) {
    if (n < 2) Die("shard counts must be >= 2");
    std::vector<std::string> paths;
    int64_t largest = 0, inputs = 0;
    for (int k = 0; k < n; ++k) {
      paths.push_back(dir + "/shard-" + std::to_string(k + 1) + "-of-" + std::to_string(n) + ".h5");
      // Written by a child, so this process stays small.
      const Child w = InChild([&] { return WriteShard(frames, k, n, mix, paths.back()); });
      if (w.status != 0) Die("writing " + paths.back() + " failed");
      largest = std::max(largest, FileBytes(paths.back()));
      inputs += FileBytes(paths.back());
    }
    // What holding the largest shard in memory takes (what a merge that loads its inputs
    // needs per input): the peak RSS of a child that reads it whole.
    size_t largest_k = 0;
    for (size_t k = 0; k < paths.size(); ++k) {
      if (FileBytes(paths[k]) == largest) largest_k = k;
    }
    const Child held = InChild([&] { return map::ReadRouteMap(paths[largest_k]).ok() ? 0 : 1; });
    if (held.status != 0) Die("reading " + paths[largest_k] + " failed");
    const double held_rss = static_cast<double>(held.max_rss_kib) * 1024.0;
    const std::string out = dir + "/merged-" + std::to_string(n) + ".h5";
    // The tool, as users run it (streaming).
    std::vector<std::string> args = {MPR_MAPMERGE};
    for (const std::string& p : paths) args.push_back(p);
    args.push_back("-o");
    args.push_back(out);
    std::vector<char*> cargs;
    for (std::string& a : args) cargs.push_back(a.data());
    cargs.push_back(nullptr);
    std::fflush(stdout);
    posix_spawn_file_actions_t actions;
    posix_spawn_file_actions_init(&actions);
    posix_spawn_file_actions_addopen(&actions, 1, "/dev/null", O_WRONLY, 0);
    pid_t pid = 0;
    const auto t0 = std::chrono::steady_clock::now();
    if (posix_spawn(&pid, cargs[0], &actions, nullptr, cargs.data(), environ) != 0) {
      Die("cannot run " + args[0]);
    }
    posix_spawn_file_actions_destroy(&actions);
    const Child c = Reap(pid, t0);
    if (c.status != 0) Die("mapmerge failed");
    const int64_t out_bytes = FileBytes(out);
    const double rss = static_cast<double>(c.max_rss_kib) * 1024.0;
    std::printf(
        "%7d %10lld %12.1f %12.1f %12.1f %9.2f %9.2f %11.1f %9.2f %10.2f %9.1f %8.2f  streamed "
        "(mapmerge)\n",
        n, static_cast<long long>(frames / n), MiB(largest), MiB(inputs), MiB(out_bytes), c.wall_s,
        c.cpu_s, MiB(rss), rss / static_cast<double>(largest),
        c.cpu_s * 1e6 / static_cast<double>(frames), MiB(held_rss), rss / held_rss);
    std::filesystem::remove(out);
    if (in_memory) {
      const Child m = InChild([&] {
        std::vector<map::RouteMap> maps;
        for (const std::string& p : paths) {
          auto r = map::ReadRouteMap(p);
          if (!r.ok()) return 1;
          maps.push_back(std::move(r).value());
        }
        std::vector<const map::RouteMap*> ptrs;
        for (const map::RouteMap& mm : maps) ptrs.push_back(&mm);
        map::MergeOptions o;
        o.input_names = paths;
        auto merged = map::MergeMaps(ptrs, o);
        if (!merged.ok()) return 1;
        maps.clear();
        return map::WriteRouteMap(*merged, out).ok() ? 0 : 1;
      });
      if (m.status != 0) Die("in-memory merge failed");
      const double mrss = static_cast<double>(m.max_rss_kib) * 1024.0;
      std::printf(
          "%7d %10lld %12.1f %12.1f %12.1f %9.2f %9.2f %11.1f %9.2f %10.2f  in memory (before)\n",
          n, static_cast<long long>(frames / n), MiB(largest), MiB(inputs), MiB(FileBytes(out)),
          m.wall_s, m.cpu_s, MiB(mrss), mrss / static_cast<double>(largest),
          m.cpu_s * 1e6 / static_cast<double>(frames));
      std::filesystem::remove(out);
    }
    if (!keep) {
      for (const std::string& p : paths) std::filesystem::remove(p);
    }
  }
  if (keep) {
    std::printf("shards kept in %s\n", dir.c_str());
  } else {
    std::filesystem::remove_all(dir);
  }
  return 0;
}
