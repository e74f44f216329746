// Test helper for mapmatch_test.sh: builds a small route map with real descriptors straight
// from the extractors (independent of mapbuild) and writes it with WriteRouteMap.
// Usage: make_match_test_map OUT.h5 IMAGES GNSS_CSV|- WIDTH HEIGHT GNSS_RADIUS_M CHANNEL...
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "mpr/map/core/geodesy.h"
#include "mpr/map/import/import.h"
#include "mpr/map/reader/map_reader.h"
#include "mpr/map/writer/map_writer.h"
#include "mpr/match/descriptors/descriptor.h"
#include "mpr/match/descriptors/preprocess.h"

namespace {
int Fail(const std::string& m) {
  std::fprintf(stderr, "error: %s\n", m.c_str());
  return 1;
}
}  // namespace

int main(int argc, char** argv) {
  using namespace mpr;
  if (argc < 8) {
    return Fail("usage: make_match_test_map OUT.h5 IMAGES GNSS_CSV|- W H GNSS_RADIUS_M CHANNEL...");
  }
  const std::string out = argv[1];
  map::ImageImportOptions io;
  io.images = argv[2];
  if (std::string(argv[3]) != "-") io.gnss_csv = argv[3];
  const int w = std::atoi(argv[4]), h = std::atoi(argv[5]);
  const double radius = std::atof(argv[6]);
  auto t = map::ImportImages(io);
  if (!t.ok()) return Fail(t.status().message());
  map::RouteMap m;
  m.image_width = w;
  m.image_height = h;
  m.matcher.gnss_radius_m = radius;
  match::ExtractorContext ctx;
  ctx.image_width = w;
  ctx.image_height = h;
  std::vector<std::unique_ptr<match::Extractor>> ex;
  for (int a = 7; a < argc; ++a) {
    auto e = match::CreateExtractor(argv[a], nlohmann::json::object(), ctx);
    if (!e.ok()) return Fail(e.status().message());
    m.channels.push_back(match::MakeChannelHeader(**e));
    m.matcher.weights[(*e)->channel()] = match::PaperWeight((*e)->channel());
    ex.push_back(std::move(e).value());
  }
  map::Segment seg;
  seg.name = t->name;
  seg.source = t->source;
  seg.frame_count = static_cast<int64_t>(t->frames.size());
  m.segments = {seg};
  std::vector<map::GnssFix> fixes;
  for (const map::TraversalFrame& f : t->frames) {
    for (size_t c = 0; c < ex.size(); ++c) {
      // An infrared channel reads the color image as infrared (grey): a derived stand-in for
      // tests that need a map with a channel on another modality.
      const match::Modality modality = ex[c]->modality();
      auto img = match::LoadImage(f.color_path, modality);
      if (!img.ok()) return Fail(img.status().message());
      auto pre = match::Preprocess(*img, modality, w, h);
      if (!pre.ok()) return Fail(pre.status().message());
      match::Descriptor d;
      auto s = ex[c]->Extract(*pre, &d);
      if (!s.ok()) return Fail(s.message());
      m.channels[c].f32.insert(m.channels[c].f32.end(), d.f32.begin(), d.f32.end());
      m.channels[c].u8.insert(m.channels[c].u8.end(), d.u8.begin(), d.u8.end());
    }
    map::MapFrame mf;
    mf.id = f.id;
    mf.timestamp_s = f.timestamp_s;
    mf.color_source = f.color_path;
    mf.fix = f.fix;
    m.frames.push_back(mf);
    fixes.push_back(f.fix);
  }
  std::vector<double> e(fixes.size(), map::kNaN), n(fixes.size(), map::kNaN);
  auto zone = map::ChooseMapZone(fixes);
  if (zone.ok()) {
    m.utm_zone = zone->first;
    m.utm_north = zone->second;
    auto s = map::ProjectFixes(fixes, m.utm_zone, m.utm_north, &e, &n);
    if (!s.ok()) return Fail(s.message());
    for (size_t j = 0; j < fixes.size(); ++j) {
      m.frames[j].easting_m = e[j];
      m.frames[j].northing_m = n[j];
    }
  }
  auto grid = map::GridIndex::Build(e, n, radius);
  if (!grid.ok()) return Fail(grid.status().message());
  m.grid = std::move(grid).value();
  auto s = map::WriteRouteMap(m, out);
  if (!s.ok()) return Fail(s.message());
  return 0;
}
