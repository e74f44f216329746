#include "mpr/map/core/grid_index.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <random>

#include "common/test_support.h"
#include "mpr/map/core/geodesy.h"

using namespace mpr::map;

namespace {

// The linear scan the index must equal (same predicate: squared distance <= squared radius).
std::vector<int64_t> BruteForce(const std::vector<double>& e, const std::vector<double>& n,
                                double qe, double qn, double r) {
  std::vector<int64_t> out;
  if (!(r >= 0)) return out;
  for (size_t i = 0; i < e.size(); ++i) {
    if (!std::isfinite(e[i]) || !std::isfinite(n[i])) continue;
    const double dx = e[i] - qe, dy = n[i] - qn;
    if (dx * dx + dy * dy <= r * r) out.push_back(static_cast<int64_t>(i));
  }
  return out;
}

// A random walk of `n` frames starting at (e0, n0), step up to `step` metres, with a fraction
// of frames lacking a fix.
void RandomRoute(std::mt19937_64& rng, size_t n, double e0, double n0, double step, double missing,
                 std::vector<double>* e, std::vector<double>* nn) {
  std::uniform_real_distribution<double> u(-1, 1), p(0, 1);
  double x = e0, y = n0;
  e->clear();
  nn->clear();
  for (size_t i = 0; i < n; ++i) {
    x += step * u(rng);
    y += step * u(rng);
    const bool fix = p(rng) >= missing;
    e->push_back(fix ? x : kNaN);
    nn->push_back(fix ? y : kNaN);
  }
}

void CheckAgainstBruteForce(std::mt19937_64& rng, const std::vector<double>& e,
                            const std::vector<double>& n, double cell, int queries,
                            double max_radius) {
  Result<GridIndex> g = GridIndex::Build(e, n, cell);
  REQUIRE(g.ok());
  REQUIRE(g->Validate(e, n).ok());
  std::uniform_int_distribution<size_t> pick(0, e.size() - 1);
  std::uniform_real_distribution<double> u(-1, 1), r(0, max_radius);
  for (int q = 0; q < queries; ++q) {
    size_t i = pick(rng);
    while (!std::isfinite(e[i])) i = pick(rng);
    // Queries near frames, on cell borders, at frames exactly, and with radius 0.
    double qe = e[i] + 2 * max_radius * u(rng), qn = n[i] + 2 * max_radius * u(rng);
    if (q % 7 == 0) qe = std::floor(qe / cell) * cell;  // exactly on a cell border
    if (q % 11 == 0) qn = std::floor(qn / cell) * cell;
    double radius = r(rng);
    if (q % 5 == 0) radius = cell * std::round(radius / cell);  // radius a multiple of cell
    if (q % 13 == 0) {
      qe = e[i];
      qn = n[i];
      radius = 0;
    }
    const std::vector<int64_t> got = g->FramesWithin(e, n, qe, qn, radius);
    const std::vector<int64_t> want = BruteForce(e, n, qe, qn, radius);
    REQUIRE(got == want);
    if (q % 13 == 0) REQUIRE(!got.empty());
  }
}

}  // namespace

TEST_CASE("GridIndex equals brute force on random routes", "[grid]") {
  std::mt19937_64 rng(42);
  std::vector<double> e, n;
  for (double cell : {15.0, 1.0, 7.3, 250.0}) {
    RandomRoute(rng, 3000, 500000, 5000000, 4.0, 0.2, &e, &n);
    CheckAgainstBruteForce(rng, e, n, cell, 2000, 60.0);
  }
}

TEST_CASE("GridIndex::BuildStreamed equals Build, in any block and run sizes", "[grid]") {
  std::mt19937_64 rng(8);
  std::vector<double> e, n;
  for (int trial = 0; trial < 12; ++trial) {
    const size_t frames = trial == 0 ? 0 : (trial % 4 == 1 ? 1 + rng() % 400 : 1 + rng() % 4000);
    RandomRoute(rng, frames, 500000, 5000000, 6.0, trial % 3 == 0 ? 1.0 : 0.3, &e, &n);
    const double cell = trial % 2 == 0 ? 15.0 : 2.5;
    const Result<GridIndex> want = GridIndex::Build(e, n, cell);
    REQUIRE(want.ok());
    for (const auto& [block, run] :
         std::vector<std::pair<int64_t, int64_t>>{{1, 1}, {7, 5}, {64, 100}, {100000, 100000}}) {
      if (run == 1 && frames > 500) continue;  // one pass per cell: kept to small routes
      INFO("trial " << trial << ": " << frames << " frames, blocks " << block << ", runs " << run);
      int reads = 0;
      auto read = [&](int64_t first, int64_t count, std::vector<double>* ee,
                      std::vector<double>* nn) {
        REQUIRE(count <= block);
        ++reads;
        ee->assign(e.begin() + first, e.begin() + first + count);
        nn->assign(n.begin() + first, n.begin() + first + count);
        return Status::Ok();
      };
      std::vector<int64_t> index;
      int64_t writes = 0;
      auto write = [&](int64_t first, int64_t total, const std::vector<int64_t>& entries) {
        ++writes;
        REQUIRE(first == static_cast<int64_t>(index.size()));
        REQUIRE(total == static_cast<int64_t>(want->frame_index.size()));
        // A run holds whole cells, at most `run` entries unless one cell is larger.
        const auto at = std::find(want->cell_offset.begin(), want->cell_offset.end(), first);
        REQUIRE(at != want->cell_offset.end());
        if (static_cast<int64_t>(entries.size()) > run) {
          REQUIRE(*(at + 1) == first + static_cast<int64_t>(entries.size()));
        }
        index.insert(index.end(), entries.begin(), entries.end());
        return Status::Ok();
      };
      const Result<GridIndex> got =
          GridIndex::BuildStreamed(static_cast<int64_t>(frames), cell, block, run, read, write);
      REQUIRE(got.ok());
      CHECK(got->frame_index.empty());
      CHECK(got->cell_size_m == want->cell_size_m);
      CHECK(got->cell_x == want->cell_x);
      CHECK(got->cell_y == want->cell_y);
      CHECK(got->cell_offset == want->cell_offset);
      CHECK(index == want->frame_index);
      // One pass for the cells, then one per run (one write each).
      const int64_t blocks = (static_cast<int64_t>(frames) + block - 1) / block;
      CHECK(reads == blocks * (1 + writes));
    }
  }
  // Errors: Build's, naming the frame; the reader's; arguments.
  e = {1.0, kNaN, 3.0};
  n = {1.0, 2.0, 3.0};
  auto read = [&](int64_t first, int64_t count, std::vector<double>* ee, std::vector<double>* nn) {
    ee->assign(e.begin() + first, e.begin() + first + count);
    nn->assign(n.begin() + first, n.begin() + first + count);
    return Status::Ok();
  };
  auto write = [](int64_t, int64_t, const std::vector<int64_t>&) { return Status::Ok(); };
  Result<GridIndex> bad = GridIndex::BuildStreamed(3, 15.0, 2, 10, read, write);
  REQUIRE(!bad.ok());
  CHECK(bad.status().message().find("frame 1") != std::string::npos);
  auto failing = [](int64_t, int64_t, std::vector<double>*, std::vector<double>*) {
    return Status::IoError("disk gone");
  };
  CHECK(GridIndex::BuildStreamed(3, 15.0, 2, 10, failing, write).status().code() ==
        StatusCode::kIoError);
  CHECK(GridIndex::BuildStreamed(3, 0.0, 2, 10, read, write).status().code() ==
        StatusCode::kInvalidArgument);
  CHECK(GridIndex::BuildStreamed(3, 15.0, 0, 10, read, write).status().code() ==
        StatusCode::kInvalidArgument);
}

TEST_CASE("GridIndex: negative coordinates (southern points in a northern projection)", "[grid]") {
  std::mt19937_64 rng(3);
  std::vector<double> e, n;
  RandomRoute(rng, 2000, 300, -50, 5.0, 0.1, &e, &n);  // straddles 0 in both axes
  CheckAgainstBruteForce(rng, e, n, 15.0, 2000, 40.0);
  // Real southern-hemisphere fixes forced into the northern hemisphere's projection.
  std::vector<GnssFix> fixes;
  GnssFix f;
  f.lat_deg = 0.01;
  f.lon_deg = 33.0;
  for (int k = 0; k < 400; ++k) {
    fixes.push_back(f);
    f = OffsetByMetres(f, 0.5, -7.0);  // walks south across the equator
  }
  REQUIRE(fixes.back().lat_deg < 0);
  REQUIRE(ProjectFixes(fixes, 36, true, &e, &n).ok());
  CHECK(n.back() < 0);
  CheckAgainstBruteForce(rng, e, n, 15.0, 1000, 30.0);
}

TEST_CASE("GridIndex: a route crossing a UTM zone boundary in a forced zone", "[grid]") {
  std::mt19937_64 rng(5);
  std::vector<GnssFix> fixes;
  GnssFix f;
  f.lat_deg = 50.0;
  f.lon_deg = 11.98;
  std::uniform_real_distribution<double> u(-3, 3);
  for (int k = 0; k < 1500; ++k) {
    fixes.push_back(k % 9 == 0 ? GnssFix{} : f);  // some frames without a fix
    f = OffsetByMetres(f, 2.0 + u(rng), u(rng));
  }
  REQUIRE(fixes.back().lon_deg > 12.0);
  Result<std::pair<int, bool>> zone = ChooseMapZone(fixes);
  REQUIRE(zone.ok());
  std::vector<double> e, n;
  REQUIRE(ProjectFixes(fixes, zone->first, zone->second, &e, &n).ok());
  CheckAgainstBruteForce(rng, e, n, 15.0, 2000, 30.0);
  // Neighbours on either side of 12 E are found together.
  size_t cross = 1;
  while (!(fixes[cross].valid() && fixes[cross].lon_deg > 12.0)) ++cross;
  Result<GridIndex> g = GridIndex::Build(e, n, 15.0);
  REQUIRE(g.ok());
  const std::vector<int64_t> near = g->FramesWithin(e, n, e[cross], n[cross], 15.0);
  bool west = false;
  for (int64_t i : near) west |= fixes[i].lon_deg < 12.0;
  CHECK(west);
}

TEST_CASE("GridIndex: huge coordinates and extreme radii", "[grid]") {
  std::mt19937_64 rng(9);
  std::vector<double> e, n;
  RandomRoute(rng, 1000, 1e12, -3e11, 10.0, 0.1, &e, &n);
  CheckAgainstBruteForce(rng, e, n, 15.0, 500, 50.0);
  Result<GridIndex> g = GridIndex::Build(e, n, 15.0);
  REQUIRE(g.ok());
  // An infinite or enormous radius returns every frame with a fix; negative/NaN nothing.
  const std::vector<int64_t> all = BruteForce(e, n, 1e12, -3e11, 1e300);
  CHECK(g->FramesWithin(e, n, 1e12, -3e11, 1e300) == all);
  CHECK(g->FramesWithin(e, n, 1e12, -3e11, INFINITY) == BruteForce(e, n, 1e12, -3e11, INFINITY));
  CHECK(g->FramesWithin(e, n, 1e12, -3e11, -1).empty());
  CHECK(g->FramesWithin(e, n, 1e12, -3e11, std::nan("")).empty());
  CHECK(g->FramesWithin(e, n, std::nan(""), 0, 10).empty());
  CHECK(g->FramesWithin(e, n, -1e300, 1e300, 10).empty());
  // Coordinates too large for the cell arithmetic are refused at build time.
  std::vector<double> big_e{1e300}, big_n{0};
  CHECK_FALSE(GridIndex::Build(big_e, big_n, 15.0).ok());
}

TEST_CASE("GridIndex::Build: structure and errors", "[grid]") {
  std::vector<double> e{5, 20, kNaN, 16, -1}, n{5, 5, kNaN, 14, -0.5};
  Result<GridIndex> g = GridIndex::Build(e, n, 15.0);
  REQUIRE(g.ok());
  // Cells sorted by (x, y): (-1,-1):{4}, (0,0):{0}, (1,0):{1,3}.
  CHECK(g->cell_x == std::vector<int64_t>{-1, 0, 1});
  CHECK(g->cell_y == std::vector<int64_t>{-1, 0, 0});
  CHECK(g->cell_offset == std::vector<int64_t>{0, 1, 2, 4});
  CHECK(g->frame_index == std::vector<int64_t>{4, 0, 1, 3});
  // Empty input and all-NaN input give an empty, valid index.
  std::vector<double> none{kNaN, kNaN};
  Result<GridIndex> empty = GridIndex::Build(none, none, 15.0);
  REQUIRE(empty.ok());
  CHECK(empty->num_cells() == 0);
  CHECK(empty->Validate(none, none).ok());
  CHECK(empty->FramesWithin(none, none, 0, 0, 100).empty());
  // Errors.
  CHECK_FALSE(GridIndex::Build(e, n, 0).ok());
  CHECK_FALSE(GridIndex::Build(e, n, -1).ok());
  CHECK_FALSE(GridIndex::Build(e, n, std::nan("")).ok());
  CHECK_FALSE(GridIndex::Build(e, {1, 2}, 15).ok());
  std::vector<double> partial_e{1, kNaN}, partial_n{1, 2};
  Status s = GridIndex::Build(partial_e, partial_n, 15).status();
  CHECK_THAT(s.message(), Catch::Contains("frame 1"));
  std::vector<double> inf_e{1, INFINITY}, inf_n{1, 2};
  CHECK_FALSE(GridIndex::Build(inf_e, inf_n, 15).ok());
}

TEST_CASE("GridIndex::Validate catches every structural violation", "[grid]") {
  const std::vector<double> e{5, 20, kNaN, 16, -1}, n{5, 5, kNaN, 14, -0.5};
  Result<GridIndex> built = GridIndex::Build(e, n, 15.0);
  REQUIRE(built.ok());
  const GridIndex good = *built;
  REQUIRE(good.Validate(e, n).ok());
  struct Case {
    const char* name;
    std::function<void(GridIndex&)> mutate;
    const char* expect;
  };
  const std::vector<Case> cases = {
      {"cell size zero", [](GridIndex& g) { g.cell_size_m = 0; }, "cell_size_m"},
      {"cell size changed", [](GridIndex& g) { g.cell_size_m = 10; }, "falls in cell"},
      {"cell_y length", [](GridIndex& g) { g.cell_y.pop_back(); }, "cell_y"},
      {"offset length", [](GridIndex& g) { g.cell_offset.pop_back(); }, "cell_offset has"},
      {"offset start", [](GridIndex& g) { g.cell_offset[0] = 1; }, "cell_offset[0]"},
      {"empty cell", [](GridIndex& g) { g.cell_offset[2] = g.cell_offset[1]; }, "empty"},
      {"decreasing offsets",
       [](GridIndex& g) {
         g.cell_offset[1] = 3;
         g.cell_offset[2] = 2;
       },
       "decreasing"},
      {"offset end", [](GridIndex& g) { g.frame_index.push_back(2); }, "cell_offset[last]"},
      {"unsorted cells",
       [](GridIndex& g) {
         std::swap(g.cell_x[0], g.cell_x[1]);
         std::swap(g.cell_y[0], g.cell_y[1]);
       },
       "not strictly sorted"},
      {"duplicate cell",
       [](GridIndex& g) {
         g.cell_x[1] = g.cell_x[2];
         g.cell_y[1] = g.cell_y[2];
       },
       "not strictly sorted"},
      {"index out of range", [](GridIndex& g) { g.frame_index[0] = 7; }, "outside [0, 5)"},
      {"negative index", [](GridIndex& g) { g.frame_index[0] = -1; }, "outside"},
      {"unsorted in cell", [](GridIndex& g) { std::swap(g.frame_index[2], g.frame_index[3]); },
       "not greater"},
      {"frame twice",
       [](GridIndex& g) {
         g.frame_index[3] = 4;  // frame 4 also in cell 2 (after 1): listed twice
       },
       "more than once"},
      {"frame in wrong cell", [](GridIndex& g) { std::swap(g.frame_index[0], g.frame_index[1]); },
       "falls in cell"},
      {"frame without fix",
       [](GridIndex& g) {
         g.frame_index[0] = 2;  // frame 2 has no position
       },
       "no finite position"},
      {"frame with fix missing",
       [](GridIndex& g) {
         g.cell_x.pop_back();
         g.cell_y.pop_back();
         g.cell_offset.pop_back();
         g.frame_index.resize(2);
       },
       "in no cell"},
      {"cells but no offsets",
       [](GridIndex& g) {
         g.cell_x.clear();
         g.cell_y.clear();
       },
       "no cells"},
  };
  for (const Case& c : cases) {
    SECTION(c.name) {
      GridIndex g = good;
      c.mutate(g);
      Status s = g.Validate(e, n);
      INFO(c.name << ": " << s.message());
      REQUIRE_FALSE(s.ok());
      CHECK(s.code() == StatusCode::kCorrupt);
      CHECK_THAT(s.message(), Catch::Contains(c.expect));
    }
  }
  SECTION("positions changed after building") {
    std::vector<double> moved = e;
    moved[0] = 100;
    CHECK_THAT(good.Validate(moved, n).message(), Catch::Contains("falls in cell"));
    std::vector<double> fixed = e, fixed_n = n;
    fixed[2] = 1;
    fixed_n[2] = 1;  // frame 2 gained a fix the index lacks
    CHECK_THAT(good.Validate(fixed, fixed_n).message(), Catch::Contains("in no cell"));
    CHECK_THAT(good.Validate(e, {1, 2}).message(), Catch::Contains("northings"));
  }
}

TEST_CASE("GridIndex: points exactly on the circle and on cell borders", "[grid]") {
  // An integer lattice: with integer centres and radii many points lie exactly at distance r
  // (3-4-5 triangles) and exactly on cell borders (multiples of the cell size).
  std::vector<double> e, n;
  for (int x = -30; x <= 30; ++x) {
    for (int y = -30; y <= 30; ++y) {
      e.push_back(x);
      n.push_back(y);
    }
  }
  for (double cell : {5.0, 1.0, 15.0, 0.5}) {
    Result<GridIndex> g = GridIndex::Build(e, n, cell);
    REQUIRE(g.ok());
    REQUIRE(g->Validate(e, n).ok());
    for (int qx = -25; qx <= 25; qx += 5) {
      for (int qy = -25; qy <= 25; qy += 5) {
        for (double r : {0.0, 1.0, 5.0, 10.0, 13.0, 25.0}) {
          REQUIRE(g->FramesWithin(e, n, qx, qy, r) == BruteForce(e, n, qx, qy, r));
        }
      }
    }
  }
}
