// Helpers shared by the benchmark programs (tests/bench/*): thread CPU time of a call, medians,
// fields of /proc/self/status, the datasets folder, a fatal error; and the tests' channel
// headers (mpr::test::ChannelHeader) for synthetic maps. Header-only; each benchmark is one
// program.
#pragma once

#include <time.h>

#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <string>
#include <vector>

#include "../common/test_channels.h"
#include "mpr/map/core/route_map.h"

namespace mpr::bench {

/// Prints "error: <what>" on stderr and exits with 1.
[[noreturn]] inline void Die(const std::string& what) {
  std::fprintf(stderr, "error: %s\n", what.c_str());
  std::exit(1);
}

/// CPU time of the calling thread, microseconds (CLOCK_THREAD_CPUTIME_ID).
inline double ThreadCpuUs() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) * 1e6 + static_cast<double>(ts.tv_nsec) * 1e-3;
}

/// Thread CPU time of one call `fn()`, microseconds: the timing step of every benchmark loop.
template <typename Fn>
double ThreadCpuUsOf(Fn&& fn) {
  const double t0 = ThreadCpuUs();
  fn();
  return ThreadCpuUs() - t0;
}

/// `v` sorted ascending.
inline std::vector<double> Sorted(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v;
}

/// The median; the mean of the two middle values for an even count. `v` non-empty.
inline double Median(std::vector<double> v) {
  v = Sorted(std::move(v));
  const size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

/// A KiB field of /proc/self/status ("VmRSS:", "VmHWM:"), or -1 when it is absent.
inline long ProcStatusKiB(const char* key) {
  std::ifstream in("/proc/self/status");
  std::string line;
  const size_t n = std::strlen(key);
  while (std::getline(in, line)) {
    if (line.compare(0, n, key) == 0) return std::strtol(line.c_str() + n, nullptr, 10);
  }
  return -1;
}

/// The datasets folder: env MPR_DATASETS_DIR, else `default_dir` (the CMake cache entry the
/// benchmark was built with).
inline std::string DatasetsDir(const char* default_dir) {
  const char* env = std::getenv("MPR_DATASETS_DIR");
  return env && *env ? env : default_dir;
}

}  // namespace mpr::bench
