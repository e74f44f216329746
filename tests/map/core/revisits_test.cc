#include "mpr/map/core/revisits.h"

#include <algorithm>
#include <cmath>
#include <random>
#include <set>
#include <utility>

#include "common/test_support.h"
#include "mpr/map/core/route_map.h"

using namespace mpr::map;

namespace {

struct Walk {
  std::vector<double> e, n;
  std::vector<int32_t> seg;
  void Add(double x, double y, int32_t s) {
    e.push_back(x);
    n.push_back(y);
    seg.push_back(s);
  }
};

// The rule of revisits.h, pair by pair over whole segments (no grid, no precomputed scans).
std::set<std::pair<int64_t, int64_t>> Brute(const Walk& w, double radius) {
  const int64_t n = static_cast<int64_t>(w.seg.size());
  auto ok = [&](int64_t j) { return std::isfinite(w.e[j]) && std::isfinite(w.n[j]); };
  auto d = [&](int64_t a, int64_t b) { return std::hypot(w.e[a] - w.e[b], w.n[a] - w.n[b]); };
  std::vector<double> h(static_cast<size_t>(n), 0.0);
  for (int64_t j = 0; j < n; ++j) {
    if (!ok(j)) continue;
    double step = 0;
    for (int64_t k : {j - 1, j + 1})
      if (k >= 0 && k < n && w.seg[k] == w.seg[j] && ok(k)) step = std::max(step, d(j, k));
    h[j] = std::min(0.5 * step, 10 * radius);
  }
  std::set<std::pair<int64_t, int64_t>> out;
  for (int64_t f = 0; f < n; ++f) {
    for (int64_t g = f + 1; g < n; ++g) {
      if (!ok(f) || !ok(g) || w.seg[f] != w.seg[g]) continue;
      if (d(f, g) > radius + std::max(h[f], h[g])) continue;
      bool left_f = false, left_g = false;
      for (int64_t k = f + 1; k < g; ++k) {
        if (!ok(k)) continue;
        left_f = left_f || d(f, k) > 2 * (radius + h[f]);
        left_g = left_g || d(g, k) > 2 * (radius + h[g]);
      }
      if (left_f && left_g) {
        out.insert({f, g});
        out.insert({g, f});
      }
    }
  }
  return out;
}

std::set<std::pair<int64_t, int64_t>> Pairs(const SegmentRevisits& r) {
  std::set<std::pair<int64_t, int64_t>> out;
  for (size_t j = 0; j + 1 < r.offset.size(); ++j) {
    std::vector<int64_t> p;
    r.AppendPartners(static_cast<int64_t>(j), &p);
    CHECK(std::is_sorted(p.begin(), p.end()));
    for (int64_t g : p) out.insert({static_cast<int64_t>(j), g});
  }
  return out;
}

}  // namespace

TEST_CASE("revisits within a segment equal the rule applied pair by pair", "[revisits]") {
  std::mt19937_64 rng(7);
  std::normal_distribution<double> noise(0.0, 3.0);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  for (int trial = 0; trial < 12; ++trial) {
    // Random walks of a few segments: runs of steps in random directions (some routes come
    // back on themselves), a stretch standing still, fixes missing now and then.
    Walk w;
    for (int32_t s = 0; s < 3; ++s) {
      double x = 40.0 * u(rng), y = 40.0 * u(rng), heading = 6.28 * u(rng);
      const int frames = 40 + static_cast<int>(80 * u(rng));
      for (int k = 0; k < frames; ++k) {
        if (k % 15 == 0) heading += 3.14 * (u(rng) - 0.5) * 2;
        const bool still = k > 20 && k < 30 && s == 1;
        const double step = still ? 0.0 : 2.0 + 3.0 * u(rng);
        x += step * std::cos(heading);
        y += step * std::sin(heading);
        if (u(rng) < 0.05) {
          w.Add(kNaN, kNaN, s);
        } else {
          w.Add(x + noise(rng), y + noise(rng), s);
        }
      }
    }
    for (double radius : {5.0, 20.0}) {
      INFO("trial " << trial << " radius " << radius);
      const SegmentRevisits r = FindSegmentRevisits(w.e, w.n, w.seg, radius);
      const auto want = Brute(w, radius);
      CHECK(Pairs(r) == want);
      CHECK(r.empty() == want.empty());
    }
  }
}

TEST_CASE("a loop and an out-and-back walk revisit, standing still and a straight walk do not",
          "[revisits]") {
  std::mt19937_64 rng(11);
  std::normal_distribution<double> noise(0.0, 5.0);
  // A circuit of a 100 m x 60 m block, 2 m steps, walked twice: every place of the first lap is
  // shown again by the second.
  Walk loop;
  auto lap = [&](Walk* w) {
    for (int k = 0; k < 50; ++k) w->Add(2.0 * k, 0.0, 0);
    for (int k = 0; k < 30; ++k) w->Add(100.0, 2.0 * k, 0);
    for (int k = 0; k < 50; ++k) w->Add(100.0 - 2.0 * k, 60.0, 0);
    for (int k = 0; k < 30; ++k) w->Add(0.0, 60.0 - 2.0 * k, 0);
  };
  lap(&loop);
  lap(&loop);
  const SegmentRevisits r = FindSegmentRevisits(loop.e, loop.n, loop.seg, 20.0);
  CHECK(r.num_revisited_frames() == 320);
  std::vector<int64_t> p;
  r.AppendPartners(10, &p);
  CHECK(std::find(p.begin(), p.end(), 170) != p.end());  // Frame 10's place, one lap later.
  CHECK(std::find(p.begin(), p.end(), 12) == p.end());   // Its own neighbours are no revisit.
  // Out and back along one street: the way back shows the way out's places.
  Walk oab;
  for (int k = 0; k < 100; ++k) oab.Add(3.0 * k, 0.0, 0);
  for (int k = 0; k < 100; ++k) oab.Add(297.0 - 3.0 * k, 2.0, 0);
  const SegmentRevisits r2 = FindSegmentRevisits(oab.e, oab.n, oab.seg, 20.0);
  p.clear();
  r2.AppendPartners(5, &p);
  CHECK(std::find(p.begin(), p.end(), 194) != p.end());
  // The turning point itself: the walk never left it between the two passes.
  p.clear();
  r2.AppendPartners(99, &p);
  CHECK(p.empty());
  // A surveyor standing still for 300 fixes of 5 m noise, then walking straight on.
  Walk still;
  for (int k = 0; k < 300; ++k) still.Add(noise(rng), noise(rng), 0);
  for (int k = 0; k < 100; ++k) still.Add(3.0 * k, 0.0, 0);
  CHECK(FindSegmentRevisits(still.e, still.n, still.seg, 20.0).empty());
  // Two segments over one street: not a revisit within a segment (SamePlaceFrames in libmatch
  // joins those).
  Walk two;
  for (int32_t s = 0; s < 2; ++s)
    for (int k = 0; k < 100; ++k) two.Add(3.0 * k, 0.0, s);
  CHECK(FindSegmentRevisits(two.e, two.n, two.seg, 20.0).empty());
  CHECK(FindSegmentRevisits(loop.e, loop.n, loop.seg, 0.0).empty());  // Radius 0: none.
  CHECK(HalfStepM(loop.e, loop.n, loop.seg, 0, 100.0) == Approx(1.0));
  CHECK(HalfStepM(loop.e, loop.n, loop.seg, -1, 100.0) == 0.0);
}
