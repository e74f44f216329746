#include "mpr/map/core/grid_index.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <string>
#include <utility>

#include "mpr/map/core/text_format.h"

namespace mpr::map {
namespace {

// Cell coordinates must stay exactly representable and far from int64 overflow, also after
// adding the query radius; 2^52 cells of >= 1 mm is far beyond any Earth coordinate.
constexpr double kMaxCellCoord = 4503599627370496.0;  // 2^52

bool CellOf(double v, double cell_size_m, int64_t* cell) {
  const double c = std::floor(v / cell_size_m);
  if (!(std::abs(c) <= kMaxCellCoord)) return false;
  *cell = static_cast<int64_t>(c);
  return true;
}

// Frame `frame`'s cell: false in *indexed for a frame without a fix (both NaN), an error naming
// the frame for a half or non-finite position or one too large for the cell size.
Status PositionCell(int64_t frame, double e, double n, double cell_size_m, bool* indexed,
                    int64_t* cx, int64_t* cy) {
  *indexed = !(std::isnan(e) && std::isnan(n));
  if (!*indexed) return Status::Ok();
  if (!std::isfinite(e) || !std::isfinite(n)) {
    return Status::InvalidArgument("grid index: frame " + std::to_string(frame) +
                                   " has position (" + Num(e, 17) + ", " + Num(n, 17) +
                                   "); expected both finite or both NaN (no fix)");
  }
  if (!CellOf(e, cell_size_m, cx) || !CellOf(n, cell_size_m, cy)) {
    return Status::InvalidArgument("grid index: frame " + std::to_string(frame) + " position (" +
                                   Num(e, 17) + ", " + Num(n, 17) +
                                   ") is too large for cell size " + Num(cell_size_m, 17) + " m");
  }
  return Status::Ok();
}

// The first cell of g in [lo, hi) not less than (cx, cy) in the cells' (x, y) order, or hi.
size_t FirstCellNotLess(const GridIndex& g, size_t lo, size_t hi, int64_t cx, int64_t cy) {
  while (lo < hi) {
    const size_t mid = lo + (hi - lo) / 2;
    if (g.cell_x[mid] < cx || (g.cell_x[mid] == cx && g.cell_y[mid] < cy)) {
      lo = mid + 1;
    } else {
      hi = mid;
    }
  }
  return lo;
}

// The single distance predicate shared by the index and any brute-force reference:
// squared Euclidean distance <= squared radius.
inline bool Within(double e, double n, double qe, double qn, double r2) {
  const double dx = e - qe, dy = n - qn;
  return dx * dx + dy * dy <= r2;
}

Status CheckCellSize(double cell_size_m) {
  if (std::isfinite(cell_size_m) && cell_size_m > 0) return Status::Ok();
  return Status::InvalidArgument("grid index: cell_size_m = " + Num(cell_size_m, 17) +
                                 " must be finite and > 0");
}

}  // namespace

Result<GridIndex> GridIndex::Build(const std::vector<double>& easting_m,
                                   const std::vector<double>& northing_m, double cell_size_m) {
  MPR_RETURN_IF_ERROR(CheckCellSize(cell_size_m));
  if (easting_m.size() != northing_m.size()) {
    return Status::InvalidArgument("grid index: " + std::to_string(easting_m.size()) +
                                   " eastings but " + std::to_string(northing_m.size()) +
                                   " northings");
  }
  // The frames with a fix, sorted in place by (cell x, cell y, frame): the cells are
  // recomputed in the comparisons rather than stored, so building needs no memory beyond the
  // index itself (8 bytes per frame with a fix).
  GridIndex g;
  g.cell_size_m = cell_size_m;
  std::vector<int64_t>& order = g.frame_index;
  order.reserve(easting_m.size());
  for (size_t i = 0; i < easting_m.size(); ++i) {
    bool indexed = false;
    int64_t cx = 0, cy = 0;
    MPR_RETURN_IF_ERROR(PositionCell(static_cast<int64_t>(i), easting_m[i], northing_m[i],
                                     cell_size_m, &indexed, &cx, &cy));
    if (indexed) order.push_back(static_cast<int64_t>(i));
  }
  order.shrink_to_fit();
  auto cell = [&](int64_t f) {
    int64_t cx = 0, cy = 0;
    CellOf(easting_m[static_cast<size_t>(f)], cell_size_m, &cx);
    CellOf(northing_m[static_cast<size_t>(f)], cell_size_m, &cy);
    return std::make_pair(cx, cy);
  };
  std::sort(order.begin(), order.end(), [&](int64_t a, int64_t b) {
    const auto ca = cell(a), cb = cell(b);
    if (ca != cb) return ca < cb;
    return a < b;
  });
  std::pair<int64_t, int64_t> previous;
  for (size_t k = 0; k < order.size(); ++k) {
    const auto c = cell(order[k]);
    if (k == 0 || c != previous) {
      g.cell_offset.push_back(static_cast<int64_t>(k));
      g.cell_x.push_back(c.first);
      g.cell_y.push_back(c.second);
      previous = c;
    }
  }
  if (order.empty()) {
    g.cell_offset.push_back(0);
  } else {
    g.cell_offset.push_back(static_cast<int64_t>(order.size()));
  }
  return g;
}

Result<GridIndex> GridIndex::BuildStreamed(int64_t num_frames, double cell_size_m,
                                           int64_t block_frames, int64_t max_entries,
                                           const PositionReader& read, const EntryWriter& write) {
  MPR_RETURN_IF_ERROR(CheckCellSize(cell_size_m));
  if (num_frames < 0 || block_frames < 1 || max_entries < 1) {
    return Status::InvalidArgument("grid index: " + std::to_string(num_frames) +
                                   " frames, blocks of " + std::to_string(block_frames) +
                                   ", runs of " + std::to_string(max_entries) + " entries");
  }
  std::vector<double> east, north;
  // Every positioned frame of the positions, in frame order: fn(frame, cx, cy).
  auto each = [&](auto&& fn) -> Status {
    for (int64_t b = 0; b < num_frames; b += block_frames) {
      const int64_t n = std::min(block_frames, num_frames - b);
      MPR_RETURN_IF_ERROR(read(b, n, &east, &north));
      if (static_cast<int64_t>(east.size()) != n || static_cast<int64_t>(north.size()) != n) {
        return Status::Internal("grid index: the reader gave " + std::to_string(east.size()) +
                                " positions for " + std::to_string(n) + " frames");
      }
      for (int64_t i = 0; i < n; ++i) {
        bool indexed = false;
        int64_t cx = 0, cy = 0;
        MPR_RETURN_IF_ERROR(PositionCell(b + i, east[static_cast<size_t>(i)],
                                         north[static_cast<size_t>(i)], cell_size_m, &indexed, &cx,
                                         &cy));
        if (!indexed) continue;  // No fix.
        fn(b + i, cx, cy);
      }
    }
    return Status::Ok();
  };
  GridIndex g;
  g.cell_size_m = cell_size_m;
  {
    // Cells and their counts as sorted (cx, cy, count) records, 24 bytes per cell: each block's
    // cells are appended, sorted and merged into the counted ones (inplace_merge's buffer: at
    // most twice the cells held).
    struct CellCount {
      int64_t cx, cy, count;
      bool operator<(const CellCount& o) const { return cx < o.cx || (cx == o.cx && cy < o.cy); }
    };
    std::vector<CellCount> total_cells;
    size_t counted = 0;  // total_cells[0, counted) sorted with distinct cells
    auto fold = [&] {
      std::sort(total_cells.begin() + static_cast<std::ptrdiff_t>(counted), total_cells.end());
      std::inplace_merge(total_cells.begin(),
                         total_cells.begin() + static_cast<std::ptrdiff_t>(counted),
                         total_cells.end());
      size_t w = 0;  // equal neighbours summed in place
      for (size_t i = 0; i < total_cells.size(); ++i) {
        if (w > 0 && !(total_cells[w - 1] < total_cells[i])) {
          total_cells[w - 1].count += total_cells[i].count;
        } else {
          total_cells[w++] = total_cells[i];
        }
      }
      total_cells.resize(w);
      counted = w;
    };
    MPR_RETURN_IF_ERROR(each([&](int64_t, int64_t cx, int64_t cy) {
      total_cells.push_back({cx, cy, 1});
      if (static_cast<int64_t>(total_cells.size() - counted) >= block_frames) fold();
    }));
    fold();
    total_cells.shrink_to_fit();
    g.cell_x.reserve(total_cells.size());
    g.cell_y.reserve(total_cells.size());
    g.cell_offset.reserve(total_cells.size() + 1);
    int64_t at = 0;
    for (const CellCount& c : total_cells) {
      g.cell_offset.push_back(at);
      g.cell_x.push_back(c.cx);
      g.cell_y.push_back(c.cy);
      at += c.count;
    }
    g.cell_offset.push_back(at);
  }
  const int64_t total = g.cell_offset.back();
  const size_t cells = g.num_cells();
  std::vector<int64_t> run, fill;
  for (size_t c0 = 0; c0 < cells;) {
    size_t c1 = c0 + 1;  // the run: cells [c0, c1)
    while (c1 < cells && g.cell_offset[c1 + 1] - g.cell_offset[c0] <= max_entries) ++c1;
    const int64_t base = g.cell_offset[c0];
    run.assign(static_cast<size_t>(g.cell_offset[c1] - base), -1);
    fill.assign(c1 - c0, 0);
    bool changed = false;  // the reader gave other positions than in the first pass
    MPR_RETURN_IF_ERROR(each([&](int64_t frame, int64_t cx, int64_t cy) {
      const size_t lo = FirstCellNotLess(g, c0, c1, cx, cy);
      if (lo == c1 || g.cell_x[lo] != cx || g.cell_y[lo] != cy) return;  // not in the run
      int64_t& k = fill[lo - c0];
      if (g.cell_offset[lo] + k >= g.cell_offset[lo + 1]) {
        changed = true;
        return;
      }
      run[static_cast<size_t>(g.cell_offset[lo] - base + k++)] = frame;
    }));
    for (size_t c = c0; c < c1 && !changed; ++c) {
      changed = fill[c - c0] != g.cell_offset[c + 1] - g.cell_offset[c];
    }
    if (changed) {
      return Status::Internal("grid index: the positions changed between passes");
    }
    MPR_RETURN_IF_ERROR(write(base, total, run));
    c0 = c1;
  }
  return g;
}

std::vector<int64_t> GridIndex::FramesWithin(const std::vector<double>& frame_easting_m,
                                             const std::vector<double>& frame_northing_m,
                                             double easting_m, double northing_m,
                                             double radius_m) const {
  std::vector<int64_t> out;
  if (!std::isfinite(easting_m) || !std::isfinite(northing_m) || !(radius_m >= 0) ||
      std::isnan(radius_m) || num_cells() == 0) {
    return out;
  }
  const double r2 = radius_m * radius_m;
  const size_t num_frames = std::min(frame_easting_m.size(), frame_northing_m.size());
  auto test_cell = [&](size_t c) {
    for (int64_t k = cell_offset[c]; k < cell_offset[c + 1]; ++k) {
      const int64_t f = frame_index[k];
      if (f < 0 || static_cast<size_t>(f) >= num_frames) continue;
      if (Within(frame_easting_m[f], frame_northing_m[f], easting_m, northing_m, r2)) {
        out.push_back(f);
      }
    }
  };
  // Cell range of the query square, widened by a rounding margin so that every point the
  // predicate accepts lies in a visited cell (dx*dx + dy*dy <= r*r only implies |dx| <= r up to
  // a few ulps of the coordinates).
  const double margin = 1e-9 * std::max({1.0, std::abs(easting_m), std::abs(northing_m), radius_m});
  const double lo_x = std::floor((easting_m - radius_m - margin) / cell_size_m);
  const double hi_x = std::floor((easting_m + radius_m + margin) / cell_size_m);
  const double lo_y = std::floor((northing_m - radius_m - margin) / cell_size_m);
  const double hi_y = std::floor((northing_m + radius_m + margin) / cell_size_m);
  const double columns = hi_x - lo_x + 1;
  if (!(columns <= static_cast<double>(num_cells())) || !(std::abs(lo_x) <= kMaxCellCoord) ||
      !(std::abs(hi_x) <= kMaxCellCoord) || !(std::abs(lo_y) <= kMaxCellCoord) ||
      !(std::abs(hi_y) <= kMaxCellCoord)) {
    // The query covers more columns than there are cells (or is beyond any cell): scanning
    // every cell is cheaper and needs no cell arithmetic.
    for (size_t c = 0; c < num_cells(); ++c) test_cell(c);
  } else {
    const int64_t x0 = static_cast<int64_t>(lo_x), x1 = static_cast<int64_t>(hi_x);
    const int64_t y0 = static_cast<int64_t>(lo_y), y1 = static_cast<int64_t>(hi_y);
    // Cells are sorted by (x, y): find the first cell >= (x0, y0), then walk.
    size_t lo = 0;
    for (int64_t x = x0; x <= x1; ++x) {
      lo = FirstCellNotLess(*this, lo, num_cells(), x, y0);
      if (lo == num_cells()) break;
      if (cell_x[lo] > x) {
        x = cell_x[lo] - 1;  // Skip empty columns (the loop increments).
        continue;
      }
      size_t c = lo;
      for (; c < num_cells() && cell_x[c] == x && cell_y[c] <= y1; ++c) test_cell(c);
      lo = c;
    }
  }
  std::sort(out.begin(), out.end());
  return out;
}

Status GridIndex::Validate(const std::vector<double>& easting_m,
                           const std::vector<double>& northing_m) const {
  auto fail = [](const std::string& m) { return Status::Corrupt("grid index: " + m); };
  if (!(std::isfinite(cell_size_m) && cell_size_m > 0)) {
    return fail("cell_size_m = " + Num(cell_size_m, 17) + " must be finite and > 0");
  }
  if (easting_m.size() != northing_m.size()) {
    return fail(std::to_string(easting_m.size()) + " eastings but " +
                std::to_string(northing_m.size()) + " northings");
  }
  if (cell_y.size() != cell_x.size()) {
    return fail("cell_x has " + std::to_string(cell_x.size()) + " entries but cell_y has " +
                std::to_string(cell_y.size()));
  }
  const size_t cells = cell_x.size();
  if (cells == 0) {
    if (!(cell_offset.empty() || (cell_offset.size() == 1 && cell_offset[0] == 0))) {
      return fail("no cells, but cell_offset has " + std::to_string(cell_offset.size()) +
                  " entries (expected none or a single 0)");
    }
    if (!frame_index.empty()) {
      return fail("no cells, but frame_index has " + std::to_string(frame_index.size()) +
                  " entries");
    }
  } else {
    if (cell_offset.size() != cells + 1) {
      return fail("cell_offset has " + std::to_string(cell_offset.size()) + " entries, expected " +
                  std::to_string(cells + 1) + " (cells + 1)");
    }
    if (cell_offset[0] != 0) {
      return fail("cell_offset[0] = " + std::to_string(cell_offset[0]) + ", expected 0");
    }
    for (size_t c = 0; c < cells; ++c) {
      if (cell_offset[c + 1] <= cell_offset[c]) {
        return fail("cell " + std::to_string(c) + " is empty or has decreasing offsets (" +
                    std::to_string(cell_offset[c]) + ", " + std::to_string(cell_offset[c + 1]) +
                    ")");
      }
    }
    if (cell_offset[cells] != static_cast<int64_t>(frame_index.size())) {
      return fail("cell_offset[last] = " + std::to_string(cell_offset[cells]) +
                  " but frame_index has " + std::to_string(frame_index.size()) + " entries");
    }
    for (size_t c = 1; c < cells; ++c) {
      if (!(cell_x[c - 1] < cell_x[c] ||
            (cell_x[c - 1] == cell_x[c] && cell_y[c - 1] < cell_y[c]))) {
        return fail("cells " + std::to_string(c - 1) + " and " + std::to_string(c) +
                    " are not strictly sorted by (x, y): (" + std::to_string(cell_x[c - 1]) + ", " +
                    std::to_string(cell_y[c - 1]) + ") then (" + std::to_string(cell_x[c]) + ", " +
                    std::to_string(cell_y[c]) + ")");
      }
    }
  }
  const size_t num_frames = easting_m.size();
  std::vector<char> seen(num_frames, 0);
  for (size_t c = 0; c < cells; ++c) {
    for (int64_t k = cell_offset[c]; k < cell_offset[c + 1]; ++k) {
      const int64_t f = frame_index[k];
      const std::string where = "frame_index[" + std::to_string(k) + "] = " + std::to_string(f);
      if (f < 0 || static_cast<size_t>(f) >= num_frames) {
        return fail(where + " is outside [0, " + std::to_string(num_frames) + ")");
      }
      if (k > cell_offset[c] && frame_index[k - 1] >= f) {
        return fail(where + " is not greater than the previous index in cell " + std::to_string(c));
      }
      if (seen[f]) return fail(where + ": frame listed more than once");
      seen[f] = 1;
      const double e = easting_m[f], n = northing_m[f];
      if (!std::isfinite(e) || !std::isfinite(n)) {
        return fail(where + ": frame has no finite position but is in cell " + std::to_string(c));
      }
      int64_t cx = 0, cy = 0;
      if (!CellOf(e, cell_size_m, &cx) || !CellOf(n, cell_size_m, &cy) || cx != cell_x[c] ||
          cy != cell_y[c]) {
        return fail(where + ": position (" + Num(e, 17) + ", " + Num(n, 17) + ") falls in cell (" +
                    std::to_string(cx) + ", " + std::to_string(cy) + "), not in cell " +
                    std::to_string(c) + " (" + std::to_string(cell_x[c]) + ", " +
                    std::to_string(cell_y[c]) + ")");
      }
    }
  }
  for (size_t f = 0; f < num_frames; ++f) {
    const bool has_fix = !(std::isnan(easting_m[f]) && std::isnan(northing_m[f]));
    if (has_fix && !seen[f]) {
      if (!std::isfinite(easting_m[f]) || !std::isfinite(northing_m[f])) {
        return fail("frame " + std::to_string(f) + " has a partial or infinite position (" +
                    Num(easting_m[f], 17) + ", " + Num(northing_m[f], 17) + ")");
      }
      return fail("frame " + std::to_string(f) + " has a position but is in no cell");
    }
  }
  return Status::Ok();
}

}  // namespace mpr::map
