// Fuzz target: the route-map loader on untrusted bytes. The input is written to a temporary
// .h5 file and read with mpr::map::ReadRouteMap (checksums verified); a map that loads is then
// validated (ValidateRouteMap) and opened as a matcher view (MapView::FromRouteMap, which builds
// the grid and BoW inverted indices), and one query of every channel's first row is matched, so
// every index the matcher would follow is exercised. Any result is fine; a crash, a sanitizer
// report or a hang is a finding.
#include <cstddef>
#include <cstdint>
#include <map>
#include <string>

#include "fuzz_util.h"
#include "mpr/map/reader/map_reader.h"
#include "mpr/match/matcher/map_view.h"
#include "mpr/match/matcher/matcher.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string path = mpr::fuzz::WriteScratchFile("map.h5", data, size);
  auto map = mpr::map::ReadRouteMap(path);
  if (!map.ok()) return 0;
  (void)mpr::map::ValidateRouteMap(*map);
  auto view = mpr::match::MapView::FromRouteMap(*map, {}, path);
  if (!view.ok()) return 0;
  mpr::match::MatcherOptions options;
  options.create_extractors = false;
  auto matcher = mpr::match::Matcher::Create(*view, options);
  if (!matcher.ok()) return 0;
  std::map<std::string, mpr::match::Descriptor> query;
  for (const mpr::map::Channel& c : map->channels) {
    mpr::match::Descriptor d;
    if (!c.f32.empty() && c.dimension > 0 && static_cast<int64_t>(c.f32.size()) >= c.dimension &&
        c.bow_indptr.empty()) {
      d.f32.assign(c.f32.begin(), c.f32.begin() + c.dimension);
    } else if (!c.u8.empty() && c.dimension > 0 &&
               static_cast<int64_t>(c.u8.size()) >= c.dimension) {
      d.u8.assign(c.u8.begin(), c.u8.begin() + c.dimension);
    } else if (c.bow_indptr.size() >= 2) {
      for (int64_t e = c.bow_indptr[0]; e < c.bow_indptr[1]; ++e) {
        d.bow.emplace_back(c.bow_word[e], c.bow_weight[e]);
      }
    }
    query[c.name] = d;
  }
  for (int i = 0; i < 3; ++i) (void)matcher->PushDescriptors(query);
  return 0;
}
