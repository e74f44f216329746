// Ungated-search graphs: FindBestApprox against the exhaustive FindBest (synthetic random walks
// and real datasets), the stored graph round trip, refusal of corrupt graphs, the matcher's
// search paths (gated queries unchanged, auto / exact / ann).
#include "mpr/match/ann/hnsw_index.h"

#include <algorithm>
#include <catch2/catch.hpp>
#include <cmath>
#include <cstdio>
#include <random>
#include <string>

#include "common/test_channels.h"
#include "common/test_support.h"
#include "mpr/map/core/channel_storage.h"
#include "mpr/map/core/geodesy.h"
#include "mpr/map/reader/map_reader.h"
#include "mpr/map/writer/map_writer.h"
#include "mpr/match/build/map_builder.h"
#include "mpr/match/matcher/map_view.h"
#include "mpr/match/matcher/matcher.h"

using namespace mpr::match;
namespace map = mpr::map;
using Catch::Contains;

namespace {

// A route of n frames with two dense channels whose rows walk (AR(1) floats, bit flips), so
// that consecutive frames are neighbours as on a real route; positions 2 m apart when
// `positioned`.
map::RouteMap WalkMap(int64_t n, uint32_t seed, bool positioned) {
  std::mt19937 rng(seed);
  map::RouteMap m;
  m.segments.push_back({"walk", 0, n, ""});
  m.frames.resize(static_cast<size_t>(n));
  if (positioned) m.utm_zone = 32;
  for (int64_t j = 0; j < n; ++j) {
    map::MapFrame& f = m.frames[static_cast<size_t>(j)];
    f.id = std::to_string(j);
    if (positioned) {
      f.easting_m = 500000.0 + 2.0 * static_cast<double>(j);
      f.northing_m = 6600000.0;
      auto g = map::FromUtm(f.easting_m, f.northing_m, 32, true);
      REQUIRE(g.ok());
      f.fix = *g;
    }
  }
  map::Channel g = mpr::test::ChannelHeader("gist", "color", "l2", map::ElementType::kFloat32, 48);
  std::normal_distribution<float> gauss(0.0f, 1.0f);
  g.f32.resize(static_cast<size_t>(n * g.dimension));
  for (int64_t j = 0; j < n; ++j) {
    for (int64_t d = 0; d < g.dimension; ++d) {
      const size_t at = static_cast<size_t>(j * g.dimension + d);
      g.f32[at] = j == 0 ? gauss(rng) : 0.9f * g.f32[at - g.dimension] + 0.44f * gauss(rng);
    }
  }
  map::Channel b =
      mpr::test::ChannelHeader("ldb", "color", "hamming", map::ElementType::kUint8, 32);
  b.u8.resize(static_cast<size_t>(n * b.dimension));
  for (int64_t d = 0; d < b.dimension; ++d) b.u8[d] = static_cast<uint8_t>(rng());
  for (int64_t j = 1; j < n; ++j) {
    for (int64_t d = 0; d < b.dimension; ++d) {
      const size_t at = static_cast<size_t>(j * b.dimension + d);
      uint8_t flip = 0;
      for (int bit = 0; bit < 8; ++bit) flip |= static_cast<uint8_t>((rng() % 20 == 0) << bit);
      b.u8[at] = b.u8[at - b.dimension] ^ flip;
    }
  }
  m.channels = {std::move(g), std::move(b)};
  m.matcher.weights = {{"gist/color", 1.0}, {"ldb/color", 1.0}};
  return m;
}

Descriptor NoisyRow(const map::Channel& c, int64_t j, std::mt19937* rng) {
  Descriptor d;
  const size_t at = static_cast<size_t>(j * c.dimension), dim = static_cast<size_t>(c.dimension);
  if (c.metric == "l2") {
    std::normal_distribution<float> gauss(0.0f, 0.4f);
    d.f32.assign(c.f32.begin() + at, c.f32.begin() + at + dim);
    for (float& x : d.f32) x += gauss(*rng);
  } else {
    d.u8.assign(c.u8.begin() + at, c.u8.begin() + at + dim);
    for (uint8_t& x : d.u8) x ^= static_cast<uint8_t>((*rng)() & (*rng)() & (*rng)());
  }
  return d;
}

std::shared_ptr<const MapView> IndexedView(map::RouteMap m, int threads = 1) {
  HnswBuildOptions o;
  o.threads = threads;
  REQUIRE(AddAnnIndices(&m, {}, o).ok());
  REQUIRE(m.ann.size() == 2);
  auto v = MapView::FromRouteMap(std::move(m));
  INFO(v.status().ToString());
  REQUIRE(v.ok());
  return *v;
}

}  // namespace

TEST_CASE("options are validated, naming the field", "[ann]") {
  HnswBuildOptions o;
  CHECK(o.Validate().ok());
  o.m = 1;
  CHECK_THAT(o.Validate().message(), Contains("m = 1"));
  o = {};
  o.ef_construction = 0;
  CHECK_THAT(o.Validate().message(), Contains("ef_construction = 0"));
  o = {};
  o.threads = -1;
  CHECK_THAT(o.Validate().message(), Contains("threads"));
  map::RouteMap m = WalkMap(50, 1, false);
  map::Channel bow;
  bow.name = "bow/color";
  bow.kind = "bow";
  bow.metric = "bow_l1";
  auto r = BuildHnswIndex(bow);
  REQUIRE_FALSE(r.ok());
  CHECK_THAT(r.status().message(), Contains("bow/color"));
  Status s = AddAnnIndices(&m, {"bow/color"}, {});
  CHECK(s.code() == mpr::map::StatusCode::kNotFound);
}

TEST_CASE("graph best match equals the exhaustive one on random walks", "[ann]") {
  const map::RouteMap m = WalkMap(3000, 7, false);
  auto view = IndexedView(m);
  HnswScratch scratch(view->num_frames());
  std::mt19937 rng(11);
  for (const ChannelView& cv : view->channels()) {
    INFO(cv.name());
    REQUIRE(cv.ann() != nullptr);
    CHECK(cv.ann()->num_frames() == 3000);
    CHECK(cv.ann()->m() == 16);
    CHECK(cv.ann()->memory_bytes() > 3000 * 32 * 4);
    int agree = 0;
    const int queries = 300;
    std::vector<int64_t> cand;
    for (int q = 0; q < queries; ++q) {
      const int64_t j = static_cast<int64_t>(rng() % 3000);
      const Descriptor d = NoisyRow(cv.channel(), j, &rng);
      auto exact = cv.FindBest(d, nullptr);
      auto approx = cv.FindBestApprox(d, 64, &scratch, &cand);
      REQUIRE(exact.ok());
      REQUIRE(approx.ok());
      CHECK(cand.size() == 64);
      CHECK(std::is_sorted(cand.begin(), cand.end()));
      agree += approx->frame == exact->frame;
      // The reported distance is the exact one of the frame returned.
      const std::vector<int64_t> only = {approx->frame};
      auto same = cv.FindBest(d, &only);
      REQUIRE(same.ok());
      CHECK(approx->distance == same->distance);
    }
    CHECK(agree >= queries * 99 / 100);
  }
}

TEST_CASE("single-thread builds are reproducible and the stored graph round-trips", "[ann]") {
  map::RouteMap m = WalkMap(400, 3, false);
  HnswBuildOptions o;
  o.threads = 1;
  o.m = 8;
  auto a = BuildHnswIndex(m.channels[1], o);
  auto b = BuildHnswIndex(m.channels[1], o);
  REQUIRE(a.ok());
  REQUIRE(b.ok());
  CHECK(a->neighbors == b->neighbors);
  CHECK(a->levels == b->levels);
  CHECK(map::ValidateAnnIndex(*a, m.channels[1], 400).ok());
  REQUIRE(AddAnnIndices(&m, {}, o).ok());
  mpr::test::TempDir dir;
  const std::string path = dir.File("indexed.h5");
  const mpr::map::Status written = map::WriteRouteMap(m, path);
  INFO(written.ToString());
  REQUIRE(written.ok());
  auto back = map::ReadRouteMap(path);
  REQUIRE(back.ok());
  REQUIRE(back->ann.size() == 2);
  for (size_t i = 0; i < 2; ++i) {
    CHECK(back->ann[i].neighbors == m.ann[i].neighbors);
    CHECK(back->ann[i].offsets == m.ann[i].offsets);
    CHECK(back->ann[i].entry_point == m.ann[i].entry_point);
  }
  // The graph read back searches exactly as the one built.
  auto v1 = MapView::FromRouteMap(m);
  auto v2 = MapView::Open(path);
  REQUIRE(v1.ok());
  REQUIRE(v2.ok());
  CHECK((*v2)->route_map().ann.empty());  // Moved into the channels' indices.
  HnswScratch s1(400), s2(400);
  std::mt19937 rng(5);
  std::vector<int64_t> c1, c2;
  for (int q = 0; q < 50; ++q) {
    const Descriptor d = NoisyRow(m.channels[0], static_cast<int64_t>(rng() % 400), &rng);
    REQUIRE((*v1)->channels()[0].FindBestApprox(d, 16, &s1, &c1).ok());
    REQUIRE((*v2)->channels()[0].FindBestApprox(d, 16, &s2, &c2).ok());
    CHECK(c1 == c2);
  }
}

TEST_CASE("corrupt graphs are refused with the field named", "[ann]") {
  map::RouteMap m = WalkMap(200, 4, false);
  HnswBuildOptions o;
  o.threads = 1;
  auto g = BuildHnswIndex(m.channels[0], o);
  REQUIRE(g.ok());
  auto refused = [&](auto change, const std::string& part) {
    map::AnnIndexData bad = *g;
    change(bad);
    auto idx = HnswIndex::Create(m.channels[0], bad);
    REQUIRE_FALSE(idx.ok());
    CHECK_THAT(idx.status().message(), Contains(part));
    map::RouteMap with = m;
    with.ann = {bad};
    auto view = MapView::FromRouteMap(with, {}, "crafted.h5");
    REQUIRE_FALSE(view.ok());
    CHECK_THAT(view.status().message(), Contains("crafted.h5"));
  };
  refused([](map::AnnIndexData& a) { a.neighbors[5] = 200; }, "neighbors[5] = 200");
  refused([](map::AnnIndexData& a) { a.neighbors[7] = -2; }, "neighbors[7] = -2");
  refused([](map::AnnIndexData& a) { a.offsets[3] += 1; }, "offsets[3] - offsets[2]");
  refused([](map::AnnIndexData& a) { a.levels[0] = 65; }, "levels[0] = 65");
  refused([](map::AnnIndexData& a) { a.entry_point = 500; }, "entry_point = 500");
  refused([](map::AnnIndexData& a) { a.max_level = 7; }, "max_level = 7");
  refused([](map::AnnIndexData& a) { a.neighbors.resize(10); }, "neighbors has 10 slots");
  // A graph over another frame count.
  map::RouteMap shorter = WalkMap(150, 4, false);
  auto idx = HnswIndex::Create(shorter.channels[0], *g);
  REQUIRE_FALSE(idx.ok());
  CHECK_THAT(idx.status().message(), Contains("levels has 200 entries for 150 frames"));
}

TEST_CASE("matcher: gated queries stay exact, ungated ones take the chosen path", "[ann]") {
  const map::RouteMap plain = WalkMap(600, 9, true);
  auto indexed = IndexedView(plain);
  auto unindexed = MapView::FromRouteMap(plain);
  REQUIRE(unindexed.ok());
  MatcherOptions o;
  o.create_extractors = false;
  o.gnss_radius_m = 30.0;
  MatcherOptions ann = o;
  ann.search = SearchMode::kAnn;
  auto m_ann = Matcher::Create(indexed, ann);
  INFO(m_ann.status().ToString());
  REQUIRE(m_ann.ok());
  auto m_auto = Matcher::Create(indexed, o);  // 600 frames < ann_min_frames: exact.
  auto m_exact = Matcher::Create(*unindexed, o);
  REQUIRE(m_auto.ok());
  REQUIRE(m_exact.ok());
  MatcherOptions low = o;
  low.ann_min_frames = 100;
  auto m_auto_low = Matcher::Create(indexed, low);
  REQUIRE(m_auto_low.ok());
  // search = ann on a map without graphs fails at creation, naming the channel.
  auto no_graph = Matcher::Create(*unindexed, ann);
  REQUIRE_FALSE(no_graph.ok());
  CHECK_THAT(no_graph.status().message(), Contains("has no ungated-search index"));
  MatcherOptions bad = ann;
  bad.ann_ef_search = 0;
  CHECK_THAT(Matcher::Create(indexed, bad).status().message(), Contains("ann_ef_search = 0"));

  std::mt19937 rng(21);
  int agree = 0, total = 0;
  for (int q = 0; q < 120; ++q) {
    const int64_t j = 100 + q * 3;
    std::map<std::string, Descriptor> d;
    for (const map::Channel& c : plain.channels) d[c.name] = NoisyRow(c, j, &rng);
    map::GnssFix fix = plain.frames[static_cast<size_t>(j)].fix;
    const bool gated = q % 2 == 0;
    if (!gated) fix = map::GnssFix();
    MatchResult a = m_ann->PushDescriptors(d, fix);
    MatchResult e = m_exact->PushDescriptors(d, fix);
    MatchResult u = m_auto->PushDescriptors(d, fix);
    MatchResult l = m_auto_low->PushDescriptors(d, fix);
    REQUIRE(a.status != MatchStatus::kError);
    REQUIRE(e.status != MatchStatus::kError);
    CHECK(a.search == (gated ? SearchPath::kGated : SearchPath::kAnn));
    CHECK(l.search == (gated ? SearchPath::kGated : SearchPath::kAnn));
    CHECK(e.search == (gated ? SearchPath::kGated : SearchPath::kExact));
    CHECK(u.search == e.search);
    CHECK(MatchResultToJson(a)["search"] == SearchPathName(a.search));
    // The auto matcher below its threshold is the exact matcher, bit for bit.
    CHECK(u.frame_index == e.frame_index);
    CHECK(u.score == e.score);
    for (size_t c = 0; c < e.channels.size(); ++c) {
      CHECK(u.channels[c].frame == e.channels[c].frame);
      CHECK(u.channels[c].distance == e.channels[c].distance);
      if (gated) {
        // Gated queries never touch the graph: identical per-channel answers.
        CHECK(a.channels[c].frame == e.channels[c].frame);
        CHECK(a.channels[c].distance == e.channels[c].distance);
        CHECK(a.channels[c].ratio == e.channels[c].ratio);
      } else {
        agree += a.channels[c].frame == e.channels[c].frame;
        ++total;
      }
    }
  }
  CHECK(agree >= total * 99 / 100);
}

// Every query of a real dataset: the graph's per-channel best match against the exhaustive
// one, on the dense channels mapbuild makes by default for colour (gist/color, ldb/color).
namespace {

struct RealCase {
  const char* name;
  const char* database;
  const char* query;
};

// Agreement rate over both channels for each beam of `efs`.
// `storage` (e.g. "q4") is applied to the database map's float channels; the queries stay
// float, as a device computes them. With compact storage the chosen frame must also be the one
// the codes' exact distances (ChannelView::Distances) rank first among the graph's candidates.
std::vector<double> RealAgreement(const RealCase& rc, const std::vector<int>& efs,
                                  std::string* report, const std::string& storage = "") {
  BuildOptions bo;
  bo.traversals = {mpr::test::DatasetPath(rc.database)};
  bo.channels = {"gist/color", "ldb/color"};
  bo.threads = 2;
  if (!storage.empty()) {
    auto spec = map::ParseStorageSpec({storage});
    REQUIRE(spec.ok());
    bo.storage = *spec;
  }
  auto db = BuildRouteMap(bo, nullptr);
  INFO(db.status().ToString());
  REQUIRE(db.ok());
  bo.traversals = {mpr::test::DatasetPath(rc.query)};
  bo.storage = {};
  auto qm = BuildRouteMap(bo, nullptr);
  REQUIRE(qm.ok());
  HnswBuildOptions ho;
  ho.threads = 1;
  map::RouteMap dbm = std::move(db).value();
  REQUIRE(AddAnnIndices(&dbm, {}, ho).ok());
  auto view = MapView::FromRouteMap(std::move(dbm));
  REQUIRE(view.ok());
  HnswScratch scratch((*view)->num_frames());
  std::vector<double> rates;
  std::vector<int64_t> cand;
  for (int ef : efs) {
    int agree = 0, total = 0;
    for (const ChannelView& cv : (*view)->channels()) {
      const map::Channel* qc = qm->FindChannel(cv.name());
      REQUIRE(qc != nullptr);
      int ch_agree = 0;
      for (int64_t i = 0; i < qc->num_rows(); ++i) {
        Descriptor d;
        const size_t at = static_cast<size_t>(i * qc->dimension);
        if (cv.metric() == Metric::kL2) {
          d.f32.assign(qc->f32.begin() + at, qc->f32.begin() + at + qc->dimension);
        } else {
          d.u8.assign(qc->u8.begin() + at, qc->u8.begin() + at + qc->dimension);
        }
        auto e = cv.FindBest(d, nullptr);
        auto a = cv.FindBestApprox(d, ef, &scratch, &cand);
        REQUIRE(e.ok());
        REQUIRE(a.ok());
        ch_agree += a->frame == e->frame;
        if (cv.channel().quantized()) {
          auto dist = cv.Distances(d, cand);
          REQUIRE(dist.ok());
          const size_t first =
              static_cast<size_t>(std::min_element(dist->begin(), dist->end()) - dist->begin());
          CHECK(a->frame == cand[first]);
          CHECK(a->distance == Approx((*dist)[first]).epsilon(1e-6));
        }
      }
      agree += ch_agree;
      total += static_cast<int>(qc->num_rows());
      char line[160];
      std::snprintf(line, sizeof line, "%s %s%s%s ef=%d: %d/%lld equal; ", rc.name,
                    cv.name().c_str(), cv.channel().quantized() ? " " : "",
                    cv.channel().quantized() ? storage.c_str() : "", ef, ch_agree,
                    static_cast<long long>(qc->num_rows()));
      *report += line;
    }
    rates.push_back(static_cast<double>(agree) / total);
  }
  return rates;
}

}  // namespace

TEST_CASE("real data: graph best match equals the exhaustive one for >= 99% of queries",
          "[ann][real]") {
  const RealCase cases[] = {
      {"gardens_point", "gardens_point/day_left.txt", "gardens_point/day_right.txt"},
      {"corridor", "corridor/ref.txt", "corridor/query.txt"},
      {"nordland", "nordland_64x32/summer.txt", "nordland_64x32/winter.txt"},
  };
  for (const RealCase& rc : cases) {
    if (!mpr::test::HaveDataset(rc.database)) continue;
    std::string report;
    // The goal holds at the matcher's default beam (it covers half of Gardens Point but only 5%
    // of Nordland); smaller beams are reported (docs/benchmarks.md), not checked.
    const std::vector<double> rates =
        RealAgreement(rc, {16, 32, MatcherOptions().ann_ef_search}, &report);
    WARN(report);
    CHECK(rates.back() >= 0.99);
  }
}

TEST_CASE("real data, compact channels: graph best match equals the exhaustive compact one",
          "[ann][real][quantized]") {
  const RealCase cases[] = {
      {"gardens_point", "gardens_point/day_left.txt", "gardens_point/day_right.txt"},
      {"corridor", "corridor/ref.txt", "corridor/query.txt"},
  };
  bool any = false;
  for (const RealCase& rc : cases) {
    if (!mpr::test::HaveDataset(rc.database)) continue;
    any = true;
    for (const char* storage : {"q8", "q4"}) {
      std::string report;
      const std::vector<double> rates =
          RealAgreement(rc, {16, 32, MatcherOptions().ann_ef_search}, &report, storage);
      WARN(report);
      CHECK(rates.back() >= 0.99);
    }
  }
  if (!any) WARN("no Gardens Point or Corridor data: compact real-data agreement not checked");
}

TEST_CASE("compact channels: graphs over q8/q4 codes agree with the exhaustive compact search",
          "[ann][quantized]") {
  for (const map::Quantization q : {map::Quantization::kQ8, map::Quantization::kQ4}) {
    INFO(map::QuantizationName(q));
    map::RouteMap m = WalkMap(3000, 17, false);
    const map::RouteMap plain = m;
    REQUIRE(map::ConvertChannelStorage(&m.channels[0], q).ok());
    REQUIRE(m.channels[0].quantized());
    auto view = IndexedView(m);
    const ChannelView& cv = view->channels()[0];
    REQUIRE(cv.ann() != nullptr);
    HnswScratch scratch(view->num_frames());
    std::mt19937 rng(23);
    int agree = 0;
    const int queries = 300;
    std::vector<int64_t> cand;
    for (int k = 0; k < queries; ++k) {
      const int64_t j = static_cast<int64_t>(rng() % 3000);
      const Descriptor d = NoisyRow(plain.channels[0], j, &rng);  // a float query
      auto exact = cv.FindBest(d, nullptr);
      auto approx = cv.FindBestApprox(d, 64, &scratch, &cand);
      REQUIRE(exact.ok());
      REQUIRE(approx.ok());
      CHECK(cand.size() == 64);
      agree += approx->frame == exact->frame;
      // Re-ranked on the codes: the first of the candidates by the exact compact distance.
      auto dist = cv.Distances(d, cand);
      REQUIRE(dist.ok());
      const size_t first =
          static_cast<size_t>(std::min_element(dist->begin(), dist->end()) - dist->begin());
      CHECK(approx->frame == cand[first]);
    }
    CHECK(agree >= queries * 99 / 100);
    // The stored graph of a coded channel round-trips and validates like any other.
    map::RouteMap indexed = m;
    HnswBuildOptions o;
    o.threads = 1;
    REQUIRE(AddAnnIndices(&indexed, {"gist/color"}, o).ok());
    REQUIRE(indexed.ann.size() == 1);
    CHECK(map::ValidateAnnIndex(indexed.ann[0], indexed.channels[0], 3000).ok());
    mpr::test::TempDir dir;
    REQUIRE(map::WriteRouteMap(indexed, dir.File("q.h5")).ok());
    auto back = map::ReadRouteMap(dir.File("q.h5"));
    REQUIRE(back.ok());
    REQUIRE(back->ann.size() == 1);
    CHECK(back->ann[0].neighbors == indexed.ann[0].neighbors);
    CHECK(back->channels[0].quantization == q);
    auto reopened = MapView::FromRouteMap(std::move(back).value());
    REQUIRE(reopened.ok());
    REQUIRE((*reopened)->channels()[0].ann() != nullptr);
  }
}
