// Cost of finding the places a walk shows twice within one segment (map::FindSegmentRevisits,
// the calibrated decision's revisit table, made when a matcher first needs it): wall time and
// the table's size on synthetic positions (UTM metres, seeded 3 m GNSS noise), four walks:
//   a route that never comes back (1e6 frames, 10 segments, 10 m steps);
//   a 32 000-frame stop, then walking on;
//   20 laps of a 2 km circuit at 1 m steps (40 000 frames);
//   a drive passing every street of a 20 km grid about 25 times (1e6 frames, 10 m steps).
// Peak memory of the whole run: /usr/bin/time -v.
//   bench_revisits
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <random>
#include <vector>

#include "mpr/map/core/revisits.h"

namespace {

struct Walk {
  std::vector<double> e, n;
  std::vector<int32_t> segment;
};

void Run(const char* name, const Walk& w) {
  const auto t0 = std::chrono::steady_clock::now();
  const mpr::map::SegmentRevisits r =
      mpr::map::FindSegmentRevisits(w.e, w.n, w.segment, mpr::map::kSamePlaceRadiusM);
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::printf("%-44s %8zu frames  %8lld revisited  %10lld partners  %7zu runs  %6.2f s\n", name,
              w.e.size(), static_cast<long long>(r.num_revisited_frames()),
              static_cast<long long>(r.num_partners()), r.run_first.size(), s);
}

}  // namespace

int main() {
  std::mt19937_64 rng(20261224);
  std::normal_distribution<double> noise(0.0, 3.0);
  {
    Walk w;
    double x = 0, y = 0, heading = 0;
    for (int k = 0; k < 1000000; ++k) {
      if (k % 50 == 0)
        heading = std::clamp(heading + (static_cast<int>(rng() % 3) - 1) * 0.5, -1.0, 1.0);
      x += 10 * std::cos(heading) + 10;  // At least 15 m east per step: never back.
      y += 10 * std::sin(heading);
      w.e.push_back(x + noise(rng));
      w.n.push_back(y + noise(rng));
      w.segment.push_back(k / 100000);
    }
    Run("route that never comes back", w);
  }
  {
    Walk w;
    for (int k = 0; k < 32000; ++k) {
      w.e.push_back(noise(rng));
      w.n.push_back(noise(rng));
    }
    for (int k = 0; k < 1000; ++k) {
      w.e.push_back(2.0 * k);
      w.n.push_back(0.0);
    }
    w.segment.assign(w.e.size(), 0);
    Run("32k-frame stop, then a walk", w);
  }
  {
    Walk w;
    const double r = 2000.0 / (2 * M_PI);
    for (int k = 0; k < 40000; ++k) {
      const double a = 2 * M_PI * (k % 2000) / 2000.0;
      w.e.push_back(r * std::cos(a) + noise(rng));
      w.n.push_back(r * std::sin(a) + noise(rng));
    }
    w.segment.assign(w.e.size(), 0);
    Run("20 laps of a 2 km circuit, 1 m steps", w);
  }
  {
    Walk w;
    double x = 0, y = 0;
    int dir = 0;
    for (int k = 0; k < 1000000; ++k) {
      if (k % 100 == 0) dir = static_cast<int>(rng() % 4);
      x = std::fmod(x + (dir == 0 ? 10 : dir == 1 ? -10 : 0) + 2e4, 2e4);
      y = std::fmod(y + (dir == 2 ? 10 : dir == 3 ? -10 : 0) + 2e4, 2e4);
      w.e.push_back(x + noise(rng));
      w.n.push_back(y + noise(rng));
    }
    w.segment.assign(w.e.size(), 0);
    Run("every street of a 20 km grid ~25 times", w);
  }
  return 0;
}
