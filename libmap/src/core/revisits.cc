#include "mpr/map/core/revisits.h"

#include <algorithm>
#include <cmath>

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

int64_t SegmentRevisits::num_partners() const {
  int64_t count = 0;
  for (size_t k = 0; k < run_first.size(); ++k) count += run_last[k] - run_first[k] + 1;
  return count;
}

void SegmentRevisits::AppendPartners(int64_t j, std::vector<int64_t>* out) const {
  if (j < 0 || static_cast<size_t>(j) + 1 >= offset.size()) return;
  const size_t u = static_cast<size_t>(j);
  for (int64_t k = offset[u]; k < offset[u + 1]; ++k) {
    const size_t r = static_cast<size_t>(k);
    for (int64_t g = run_first[r]; g <= run_last[r]; ++g) out->push_back(g);
  }
}

namespace {

// Bounding boxes of the positioned frames (and the largest place size h among them) over a
// binary tree of frame ranges. Searches skip every subtree whose box lies wholly inside (or
// wholly outside) the disc in question, so runs of frames at one spot cost a few nodes.
class BoxTree {
 public:
  BoxTree(const std::vector<double>& e, const std::vector<double>& n,
          const std::vector<double>& h) {
    while (size_ < e.size()) size_ *= 2;
    box_.assign(2 * size_, Box{});
    for (size_t j = 0; j < e.size(); ++j) {
      if (std::isfinite(e[j]) && std::isfinite(n[j]))
        box_[size_ + j] = {e[j], e[j], n[j], n[j], h[j]};
    }
    for (size_t k = size_ - 1; k >= 1; --k) box_[k] = Box::Union(box_[2 * k], box_[2 * k + 1]);
  }
  // The first (first = true) or last positioned frame k in [lo, hi] with |p(k) - (x, y)| > d;
  // -1 when none.
  int64_t Far(double x, double y, double d, int64_t lo, int64_t hi, bool first) const {
    return FindFar(1, 0, static_cast<int64_t>(size_) - 1, x, y, d, lo, hi, first);
  }
  // Calls visit(k), increasing k, for every positioned frame k in [lo, hi] that may lie
  // within radius + max(hf, h(k)) of (x, y) (the boxes prune; the caller checks exactly).
  template <typename Visit>
  void Near(double x, double y, double radius, double hf, int64_t lo, int64_t hi,
            const Visit& visit) const {
    NearIn(1, 0, static_cast<int64_t>(size_) - 1, x, y, radius, hf, lo, hi, visit);
  }

 private:
  struct Box {
    double x0 = 1, x1 = 0, y0 = 1, y1 = 0;  // Empty while x0 > x1.
    double h = 0;                           // The largest place size of its frames.
    bool empty() const { return x0 > x1; }
    static Box Union(const Box& a, const Box& b) {
      if (a.empty()) return b;
      if (b.empty()) return a;
      return {std::min(a.x0, b.x0), std::max(a.x1, b.x1), std::min(a.y0, b.y0),
              std::max(a.y1, b.y1), std::max(a.h, b.h)};
    }
    double Farthest(double x, double y) const {
      return std::hypot(std::max(std::fabs(x - x0), std::fabs(x - x1)),
                        std::max(std::fabs(y - y0), std::fabs(y - y1)));
    }
    double Nearest(double x, double y) const {
      return std::hypot(std::max({x0 - x, 0.0, x - x1}), std::max({y0 - y, 0.0, y - y1}));
    }
  };
  int64_t FindFar(size_t node, int64_t a, int64_t b, double x, double y, double d, int64_t lo,
                  int64_t hi, bool first) const {
    if (b < lo || a > hi || lo > hi) return -1;
    const Box& box = box_[node];
    if (box.empty() || box.Farthest(x, y) <= d) return -1;
    if (a == b) return a;
    const int64_t mid = a + (b - a) / 2;
    const size_t l = 2 * node, r = 2 * node + 1;
    const int64_t found = first ? FindFar(l, a, mid, x, y, d, lo, hi, true)
                                : FindFar(r, mid + 1, b, x, y, d, lo, hi, false);
    if (found >= 0) return found;
    return first ? FindFar(r, mid + 1, b, x, y, d, lo, hi, true)
                 : FindFar(l, a, mid, x, y, d, lo, hi, false);
  }
  template <typename Visit>
  void NearIn(size_t node, int64_t a, int64_t b, double x, double y, double radius, double hf,
              int64_t lo, int64_t hi, const Visit& visit) const {
    if (b < lo || a > hi || lo > hi) return;
    const Box& box = box_[node];
    if (box.empty() || box.Nearest(x, y) > radius + std::max(hf, box.h)) return;
    if (a == b) {
      visit(a);
      return;
    }
    const int64_t mid = a + (b - a) / 2;
    NearIn(2 * node, a, mid, x, y, radius, hf, lo, hi, visit);
    NearIn(2 * node + 1, mid + 1, b, x, y, radius, hf, lo, hi, visit);
  }

  size_t size_ = 1;
  std::vector<Box> box_;
};

}  // namespace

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
  for (int64_t j = 0; j < n; ++j) {
    if (positioned(j))
      h[static_cast<size_t>(j)] = HalfStepM(easting_m, northing_m, segment, j, cap);
  }
  const BoxTree tree(easting_m, northing_m, h);
  // The first and last frame of each frame's segment (frames are stored segment by segment).
  std::vector<int64_t> seg_first(static_cast<size_t>(n), 0),
      seg_last(static_cast<size_t>(n), n - 1);
  for (int64_t j = 1; j < n; ++j) {
    const size_t u = static_cast<size_t>(j);
    seg_first[u] = segment[u] == segment[u - 1] ? seg_first[u - 1] : j;
  }
  for (int64_t j = n - 2; j >= 0; --j) {
    const size_t u = static_cast<size_t>(j);
    seg_last[u] = segment[u] == segment[u + 1] ? seg_last[u + 1] : j;
  }
  // next_far[f]: the first frame after f in its segment farther than D(f) = 2 (radius + h(f))
  // from f (n when the walk never gets that far); prev_far[f]: the last such frame before f
  // (-1 when none).
  std::vector<int64_t> next_far(static_cast<size_t>(n), n), prev_far(static_cast<size_t>(n), -1);
  for (int64_t f = 0; f < n; ++f) {
    const size_t u = static_cast<size_t>(f);
    if (!positioned(f)) continue;
    const double leave = 2.0 * (radius_m + h[u]);
    const int64_t next = tree.Far(easting_m[u], northing_m[u], leave, f + 1, seg_last[u], true);
    next_far[u] = next < 0 ? n : next;
    prev_far[u] = tree.Far(easting_m[u], northing_m[u], leave, seg_first[u], f - 1, false);
  }
  // Partners of f: frames g of its segment beyond where the walk left f (before prev_far[f] or
  // after next_far[f]), from which the walk left too on the way back to f, within
  // radius + max(h(f), h(g)). Each frame's list is complete, so the relation is symmetric
  // without mirroring; consecutive partners become one run.
  out.offset.assign(static_cast<size_t>(n) + 1, 0);
  for (int64_t f = 0; f < n; ++f) {
    const size_t u = static_cast<size_t>(f);
    out.offset[u + 1] = out.offset[u];
    if (!positioned(f)) continue;
    auto visit = [&](int64_t g) {
      const size_t v = static_cast<size_t>(g);
      const bool left_back = g > f ? prev_far[v] > f : next_far[v] < f;
      if (!left_back || dist(f, g) > radius_m + std::max(h[u], h[v])) return;
      if (out.offset[u + 1] > out.offset[u] && out.run_last.back() == g - 1) {
        out.run_last.back() = g;
      } else {
        out.run_first.push_back(g);
        out.run_last.push_back(g);
        ++out.offset[u + 1];
      }
    };
    if (prev_far[u] >= 0) {
      tree.Near(easting_m[u], northing_m[u], radius_m, h[u], seg_first[u], prev_far[u] - 1, visit);
    }
    if (next_far[u] < n) {
      tree.Near(easting_m[u], northing_m[u], radius_m, h[u], next_far[u] + 1, seg_last[u], visit);
    }
  }
  if (out.run_first.empty()) out.offset.clear();
  return out;
}

}  // namespace mpr::map
