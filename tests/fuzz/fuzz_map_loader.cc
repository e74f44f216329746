// Fuzz target: the route-map loader on untrusted bytes. The input is written to a temporary
// .h5 file and read with mpr::map::ReadRouteMap (checksums verified); a map that loads is then
// validated (ValidateRouteMap) and opened as a matcher view (MapView::FromRouteMap, which builds
// the grid and BoW inverted indices, and takes the ungated-search graphs), and one query of every
// channel's first row (decoded from q8/q4 codes for quantised channels) is matched, ungated
// through the graphs when the map has any, so every index the matcher would follow is
// exercised. A map with embedded networks
// (/networks) also has every cnn channel whose model_sha256 names one of them rebuilt with an
// empty allow-list: that must be refused before any byte reaches OpenCV's model parser (a
// success is a finding: the target traps). Any other result is fine; a crash, a sanitizer
// report or a hang is a finding.
#include <cstddef>
#include <cstdint>
#include <map>
#include <string>

#include "fuzz_util.h"
#include "mpr/map/reader/map_reader.h"
#include "mpr/match/cnn/cnn.h"
#include "mpr/match/matcher/map_view.h"
#include "mpr/match/matcher/matcher.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string path = mpr::fuzz::WriteScratchFile("map.h5", data, size);
  auto map = mpr::map::ReadRouteMap(path);
  if (!map.ok()) return 0;
  (void)mpr::map::ValidateRouteMap(*map);
  if (!map->networks.empty()) {
    mpr::match::RegisterCnnExtractor();
    mpr::match::ExtractorContext ctx;
    ctx.image_width = map->image_width > 0 && map->image_width <= 4096 ? map->image_width : 64;
    ctx.image_height = map->image_height > 0 && map->image_height <= 4096 ? map->image_height : 48;
    ctx.networks = &map->networks;
    for (const mpr::map::Channel& c : map->channels) {
      if (c.kind != "cnn" || !c.params.is_object()) continue;
      const auto sha = c.params.find("model_sha256");
      if (sha == c.params.end() || !sha->is_string()) continue;
      const auto model = c.params.find("model_path");
      if (model != c.params.end() && model->is_string() &&
          model->get<std::string>().rfind("builtin:", 0) == 0) {
        continue;  // A shipped network: trusted, and not from the map's bytes.
      }
      bool embedded = false;
      for (const mpr::map::EmbeddedNetwork& n : map->networks) {
        embedded = embedded || n.sha256 == sha->get<std::string>();
      }
      if (!embedded || mpr::match::IsTrustedNetwork(sha->get<std::string>(), {})) continue;
      if (mpr::match::CreateExtractor(c.name, c.params, ctx).ok()) __builtin_trap();
    }
  }
  auto view = mpr::match::MapView::FromRouteMap(*map, {}, path);
  if (!view.ok()) return 0;
  mpr::match::MatcherOptions options;
  options.create_extractors = false;
  options.ann_min_frames = 0;  // A map with graphs is searched through them, whatever its size.
  auto matcher = mpr::match::Matcher::Create(*view, options);
  if (!matcher.ok()) return 0;
  // Every channel's first row as the query (decoded for quantised channels), and its
  // distances to the first and last rows through the storage's own kernel.
  std::map<std::string, mpr::match::Descriptor> query;
  for (const mpr::match::ChannelView& c : (*view)->channels()) {
    query[c.name()] = c.Row(0);
    (void)c.Distances(query[c.name()], {0, c.num_rows() - 1});
  }
  for (int i = 0; i < 3; ++i) (void)matcher->PushDescriptors(query);
  return 0;
}
