// Matcher evaluation on real data: GNSS gating on Nordland (the train's real GPS, seeded noise
// on the winter side) removes far-away false matches, a query without a fix is matched ungated,
// and the evaluation table has GNSS-gated Nordland rows. The Nordland recipe is the one
// `mapeval matcher` runs (tools/eval_datasets.json, read with ReadEvalDatasets).
#include "mpr/match/eval/matcher_eval.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <memory>

#include <catch2/catch.hpp>

#include "common/test_support.h"
#include "mpr/map/core/geodesy.h"
#include "mpr/map/import/import.h"
#include "mpr/map/import/import_job.h"
#include "mpr/match/build/map_builder.h"
#include "mpr/match/descriptors/preprocess.h"
#include "mpr/match/eval/eval_datasets.h"
#include "mpr/match/matcher/map_view.h"
#include "mpr/match/matcher/matcher.h"

namespace mpr::match {
namespace {

constexpr int64_t kFrames = 300;    // First 300 frames of each season (~75 km of track).
constexpr double kRadiusM = 500.0;  // Train gate.

// The recipes of `mapeval matcher`.
Result<std::vector<MatcherEvalDataset>> ToolDatasets(const EvalDatasetsOptions& options) {
  return ReadEvalDatasets(mpr::test::SourcePath("tools/eval_datasets.json"), options);
}

// The "nordland" recipe of `mapeval matcher`, its first kFrames frames.
MatcherEvalDataset NordlandDataset() {
  EvalDatasetsOptions so;
  so.datasets_dir = mpr::test::DatasetsDir();
  so.only = {"nordland"};
  so.max_frames = kFrames;
  auto sets = ToolDatasets(so);
  REQUIRE(sets.ok());
  REQUIRE(sets->size() == 1);
  return sets->front();
}

RouteMapBuildFn Builder() {
  return [](const BuildOptions& o) { return BuildRouteMap(o, nullptr); };
}

// The Nordland dataset of tools/eval_datasets.json, its map and the winter queries' descriptors.
struct NordlandFixture {
  std::shared_ptr<const MapView> view;
  map::Traversal winter;
  std::vector<std::map<std::string, Descriptor>> descriptors;
};

const NordlandFixture* Nordland(const mpr::test::TempDir& dir) {
  static std::unique_ptr<NordlandFixture> keep;
  if (keep) return keep.get();
  const MatcherEvalDataset ds = NordlandDataset();
  REQUIRE(ds.gnss_radius_m == kRadiusM);
  auto fx = std::make_unique<NordlandFixture>();

  map::ImportJobOptions db = ds.database;
  db.output = dir.File("summer.csv");
  auto summer = map::RunImportJob(db);
  REQUIRE(summer.ok());
  summer->frames.resize(kFrames);
  REQUIRE(map::WriteManifest(*summer, db.output).ok());
  auto winter = map::RunImportJob(ds.query);
  REQUIRE(winter.ok());
  winter->frames.resize(kFrames);
  fx->winter = *winter;

  BuildOptions bo;
  bo.traversals = {db.output};
  bo.channels = {"gist/color"};
  bo.image_width = ds.image_width;
  bo.image_height = ds.image_height;
  bo.gist = ds.gist;
  bo.matcher.gnss_radius_m = kRadiusM;
  auto m = BuildRouteMap(bo, nullptr);
  REQUIRE(m.ok());
  auto view = MapView::FromRouteMap(std::move(*m));
  REQUIRE(view.ok());
  fx->view = *view;
  auto extractor = Matcher::Create(fx->view);
  REQUIRE(extractor.ok());
  for (const auto& f : fx->winter.frames) {
    auto img = LoadImage(f.color_path, Modality::kColor);
    REQUIRE(img.ok());
    QueryFrame q;
    q.color = *img;
    std::map<std::string, Descriptor> d;
    REQUIRE(extractor->ComputeDescriptors(q, &d).ok());
    fx->descriptors.push_back(std::move(d));
  }
  keep = std::move(fx);
  return keep.get();
}

// Planar UTM distance (map zone) between frame j and the fix, metres.
double DistanceM(const MapView& v, int64_t j, const map::GnssFix& fix) {
  auto p = map::ToUtm(fix.lat_deg, fix.lon_deg, v.utm_zone(), v.utm_north());
  REQUIRE(p.ok());
  return std::hypot(v.easting_m()[j] - p->easting_m, v.northing_m()[j] - p->northing_m);
}

TEST_CASE("GNSS gating removes far-away false matches (Nordland, real GPS + noise)",
          "[matcher_eval][data]") {
  if (!mpr::test::HaveDataset("nordland_64x32/summer.txt")) return;
  mpr::test::TempDir dir;
  const NordlandFixture* fx = Nordland(dir);
  MatcherOptions ungated;
  ungated.decision = DecisionRule::kPaper;
  ungated.n_q = 1;  // Single frame: the reported frame is the channel's best visual match.
  ungated.threshold = 0.0;
  ungated.gnss_gating = false;
  ungated.create_extractors = false;
  MatcherOptions gated = ungated;
  gated.gnss_gating = true;
  gated.gnss_radius_m = kRadiusM;
  auto mu = Matcher::Create(fx->view, ungated);
  auto mg = Matcher::Create(fx->view, gated);
  REQUIRE(mu.ok());
  REQUIRE(mg.ok());
  int far_visual = 0, corrected = 0, abstained = 0, wrong_ungated = 0, wrong_gated = 0;
  for (size_t i = 0; i < fx->descriptors.size(); ++i) {
    const map::GnssFix& fix = fx->winter.frames[i].fix;
    MatchResult u = mu->PushDescriptors(fx->descriptors[i], fix);
    MatchResult g = mg->PushDescriptors(fx->descriptors[i], fix);
    REQUIRE(u.status != MatchStatus::kError);
    REQUIRE(g.status != MatchStatus::kError);
    const bool u_wrong = u.matched() && std::llabs(u.frame_index - static_cast<int64_t>(i)) > 5;
    const bool g_wrong = g.matched() && std::llabs(g.frame_index - static_cast<int64_t>(i)) > 5;
    if (!fix.valid()) continue;  // (Ungated either way; see the next test case.)
    wrong_ungated += u_wrong;
    wrong_gated += g_wrong;
    if (!u.matched()) continue;
    REQUIRE(g.gated);
    // The best visual match is positioned and far from the query's (noisy) fix.
    if (!fx->view->frame(u.frame_index).gnss_valid()) continue;
    if (DistanceM(*fx->view, u.frame_index, fix) <= 2 * kRadiusM) continue;
    ++far_visual;
    // Under gating the query is corrected (a frame within the gate) or abstains.
    if (g.matched()) {
      CHECK(DistanceM(*fx->view, g.frame_index, fix) <= kRadiusM + 1e-3);
      corrected += std::llabs(g.frame_index - static_cast<int64_t>(i)) <= 5;
    } else {
      CHECK((g.status == MatchStatus::kNoCandidates || g.status == MatchStatus::kNotInMap));
      ++abstained;
    }
  }
  INFO("far visual matches " << far_visual << ", corrected " << corrected << ", abstained "
                             << abstained << "; wrong ungated " << wrong_ungated << ", wrong gated "
                             << wrong_gated);
  REQUIRE(far_visual >= 20);  // Seasonal change: many far-away visual matches.
  CHECK(corrected + abstained >= far_visual * 9 / 10);  // Almost all now right or silent.
  CHECK(wrong_gated * 3 < wrong_ungated);               // Far fewer false matches overall.
}

TEST_CASE("a query without a GNSS fix is matched ungated", "[matcher_eval][data]") {
  if (!mpr::test::HaveDataset("nordland_64x32/summer.txt")) return;
  mpr::test::TempDir dir;
  const NordlandFixture* fx = Nordland(dir);
  // Nordland's GPS starts at images-00210: the first 20 winter frames have no fix.
  REQUIRE_FALSE(fx->winter.frames[0].fix.valid());
  MatcherOptions gated;
  gated.decision = DecisionRule::kPaper;
  gated.n_q = 1;
  gated.gnss_radius_m = kRadiusM;
  gated.create_extractors = false;
  MatcherOptions ungated = gated;
  ungated.gnss_gating = false;
  auto mg = Matcher::Create(fx->view, gated);
  auto mu = Matcher::Create(fx->view, ungated);
  REQUIRE(mg.ok());
  REQUIRE(mu.ok());
  int no_fix = 0;
  for (size_t i = 0; i < fx->descriptors.size(); ++i) {
    const map::GnssFix& fix = fx->winter.frames[i].fix;
    MatchResult g = mg->PushDescriptors(fx->descriptors[i], fix);
    MatchResult u = mu->PushDescriptors(fx->descriptors[i], fix);
    if (fix.valid()) continue;
    ++no_fix;
    CHECK_FALSE(g.has_fix);
    CHECK_FALSE(g.gated);
    CHECK(g.num_candidates == fx->view->num_frames());
    CHECK(g.status == u.status);
    CHECK(g.best_frame == u.best_frame);
    CHECK(g.score == u.score);
    CHECK(g.channels[0].frame == u.channels[0].frame);
  }
  CHECK(no_fix >= 20);
}

TEST_CASE("the evaluation table has GNSS-gated rows for Nordland", "[matcher_eval][data]") {
  if (!mpr::test::HaveDataset("nordland_64x32/summer.txt")) return;
  MatcherEvalOptions o;
  o.datasets = {NordlandDataset()};
  auto r = EvaluateMatchers(o, Builder());
  REQUIRE(r.ok());
  REQUIRE(r->datasets.size() == 1);
  CHECK(r->datasets[0].query_frames == kFrames);
  CHECK(r->datasets[0].query_source.find("derived: gnss noise") != std::string::npos);
  const MatcherEvalRow* fused_gated = nullptr;
  const MatcherEvalRow* fused = nullptr;
  const MatcherEvalRow* sad_gated = nullptr;
  for (const auto& row : r->rows) {
    CHECK(row.dataset == "nordland");
    CHECK(row.evaluation.num_queries == kFrames);
    if (row.method == "fused" && row.n_q == 10) (row.gated ? fused_gated : fused) = &row;
    if (row.method == "sad" && row.gated && row.n_q == 10) sad_gated = &row;
  }
  REQUIRE(fused_gated != nullptr);
  REQUIRE(fused != nullptr);
  REQUIRE(sad_gated != nullptr);
  CHECK(fused_gated->gnss_radius_m == 500.0);
  // Exactly the queries with a (noisy) fix are gated: 174 of the first 300 (no GPS for the
  // first 20 frames and in gaps).
  CHECK(fused_gated->gated_queries == r->datasets[0].query_fixes);
  CHECK(r->datasets[0].query_fixes > 100);
  CHECK(r->datasets[0].query_fixes < kFrames);
  CHECK(fused_gated->evaluation.precision > fused->evaluation.precision);
  CHECK(fused_gated->evaluation.f1 > fused->evaluation.f1);
  // The table prints the gated rows with their radius.
  const std::string table = r->ToTable();
  CHECK(table.find("nordland") != std::string::npos);
  CHECK(table.find("    500") != std::string::npos);
}

TEST_CASE("matcher evaluation options name the bad field", "[matcher_eval]") {
  MatcherEvalOptions o;
  CHECK(o.Validate().message().find("datasets") != std::string::npos);
  MatcherEvalDataset d;
  d.name = "x";
  d.ground_truth = "gt.csv";
  d.channels = {"gist/colour"};
  o.datasets = {d};
  CHECK_FALSE(o.Validate().ok());
  d.channels = {"gist/color"};
  d.tolerance = -1;
  o.datasets = {d};
  CHECK(o.Validate().message().find("tolerance") != std::string::npos);
  EvalDatasetsOptions so;
  CHECK(so.Validate().message().find("datasets_dir") != std::string::npos);
  so.datasets_dir = "/nonexistent";
  so.only = {"kitti"};
  auto unknown = ToolDatasets(so);
  REQUIRE_FALSE(unknown.ok());
  CHECK(unknown.status().message().find("kitti") != std::string::npos);
  auto none = EvaluateMatchers(o, {});
  CHECK_FALSE(none.ok());
}

}  // namespace
}  // namespace mpr::match
