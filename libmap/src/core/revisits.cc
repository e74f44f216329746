#include "mpr/map/core/revisits.h"

#include <algorithm>
#include <cmath>

#include "mpr/map/core/grid_index.h"

namespace mpr::map {

double HalfStepM(const std::vector<double>& easting_m, const std::vector<double>& northing_m,
                 const std::vector<int32_t>& segment, int64_t j, double cap_m) {
  const int64_t n = static_cast<int64_t>(segment.size());
  if (j < 0 || j >= n) return 0.0;
  const size_t u = static_cast<size_t>(j);
  double step = 0.0;
  for (int64_t k : {j - 1, j + 1}) {
    if (k < 0 || k >= n || segment[static_cast<size_t>(k)] != segment[u]) continue;
    const size_t v = static_cast<size_t>(k);
    const double d = std::hypot(easting_m[v] - easting_m[u], northing_m[v] - northing_m[u]);
    if (std::isfinite(d)) step = std::max(step, d);
  }
  return std::min(0.5 * step, cap_m);
}

int64_t SegmentRevisits::num_revisited_frames() const {
  int64_t count = 0;
  for (size_t j = 0; j + 1 < offset.size(); ++j) count += offset[j + 1] > offset[j] ? 1 : 0;
  return count;
}

void SegmentRevisits::AppendPartners(int64_t j, std::vector<int64_t>* out) const {
  if (j < 0 || static_cast<size_t>(j) + 1 >= offset.size()) return;
  const size_t u = static_cast<size_t>(j);
  out->insert(out->end(), partner.begin() + offset[u], partner.begin() + offset[u + 1]);
}

SegmentRevisits FindSegmentRevisits(const std::vector<double>& easting_m,
                                    const std::vector<double>& northing_m,
                                    const std::vector<int32_t>& segment, double radius_m) {
  SegmentRevisits out;
  const int64_t n = static_cast<int64_t>(segment.size());
  if (!(std::isfinite(radius_m) && radius_m > 0) || n < 3 || easting_m.size() != segment.size() ||
      northing_m.size() != segment.size()) {
    return out;
  }
  auto positioned = [&](int64_t j) {
    const size_t u = static_cast<size_t>(j);
    return std::isfinite(easting_m[u]) && std::isfinite(northing_m[u]);
  };
  auto dist = [&](int64_t a, int64_t b) {
    const size_t u = static_cast<size_t>(a), v = static_cast<size_t>(b);
    return std::hypot(easting_m[u] - easting_m[v], northing_m[u] - northing_m[v]);
  };
  const double cap = 10.0 * radius_m;
  std::vector<double> h(static_cast<size_t>(n), 0.0);
  double reach = 0.0;
  for (int64_t j = 0; j < n; ++j) {
    if (!positioned(j)) continue;
    h[static_cast<size_t>(j)] = HalfStepM(easting_m, northing_m, segment, j, cap);
    reach = std::max(reach, h[static_cast<size_t>(j)]);
  }
  // next_far[f]: the first frame after f in its segment farther than D(f) from f (n when the
  // walk never gets that far); prev_far[f]: the last such frame before f (-1 when none).
  std::vector<int64_t> next_far(static_cast<size_t>(n), n), prev_far(static_cast<size_t>(n), -1);
  for (int64_t f = 0; f < n; ++f) {
    if (!positioned(f)) continue;
    const double leave = 2.0 * (radius_m + h[static_cast<size_t>(f)]);
    for (int64_t k = f + 1;
         k < n && segment[static_cast<size_t>(k)] == segment[static_cast<size_t>(f)]; ++k) {
      if (positioned(k) && dist(f, k) > leave) {
        next_far[static_cast<size_t>(f)] = k;
        break;
      }
    }
    for (int64_t k = f - 1;
         k >= 0 && segment[static_cast<size_t>(k)] == segment[static_cast<size_t>(f)]; --k) {
      if (positioned(k) && dist(f, k) > leave) {
        prev_far[static_cast<size_t>(f)] = k;
        break;
      }
    }
  }
  auto grid = GridIndex::Build(easting_m, northing_m, radius_m + reach);
  if (!grid.ok()) return out;
  std::vector<std::pair<int64_t, int64_t>> pairs;  // (f, g), f < g.
  for (int64_t f = 0; f < n; ++f) {
    if (!positioned(f) || next_far[static_cast<size_t>(f)] >= n) continue;
    const size_t u = static_cast<size_t>(f);
    for (int64_t g : grid->FramesWithin(easting_m, northing_m, easting_m[u], northing_m[u],
                                        radius_m + std::max(h[u], reach))) {
      const size_t v = static_cast<size_t>(g);
      if (g <= next_far[u] || segment[v] != segment[u] || prev_far[v] <= f) continue;
      if (dist(f, g) <= radius_m + std::max(h[u], h[v])) pairs.emplace_back(f, g);
    }
  }
  if (pairs.empty()) return out;
  std::vector<std::pair<int64_t, int64_t>> both;
  both.reserve(2 * pairs.size());
  for (const auto& [f, g] : pairs) {
    both.emplace_back(f, g);
    both.emplace_back(g, f);
  }
  std::sort(both.begin(), both.end());
  out.offset.assign(static_cast<size_t>(n) + 1, 0);
  out.partner.reserve(both.size());
  for (const auto& [f, g] : both) {
    ++out.offset[static_cast<size_t>(f) + 1];
    out.partner.push_back(g);
  }
  for (size_t j = 1; j < out.offset.size(); ++j) out.offset[j] += out.offset[j - 1];
  return out;
}

}  // namespace mpr::map
