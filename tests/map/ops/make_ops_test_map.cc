// Test-only program (not installed): writes a route map for the mapmerge / maptrim tool tests,
// built by ops_test_maps.h (random descriptors, real Nordland GPS fixes), optionally one shard
// of it as `mapbuild --shard K/N` would write it.
#include <cstdio>
#include <exception>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "map/ops/ops_test_maps.h"
#include "mpr/map/reader/map_reader.h"
#include "mpr/map/writer/map_writer.h"

int main(int argc, char** argv) {
  mpr::test::TestMapSpec spec;
  std::string output, gps, shard;
  int gist_scales = 3;
  CLI::App app{"make_ops_test_map: write a test route map (random descriptors, real GPS)"};
  app.add_option("OUT", output, "Output map (.h5)")->required();
  app.add_option("--gps", gps, "GNSS CSV frame_file,lat_deg,lon_deg (e.g. Nordland gps_summer)")
      ->required()
      ->check(CLI::ExistingFile);
  app.add_option("--frames", spec.frames, "Frames")->capture_default_str();
  app.add_option("--segments", spec.segment_frames, "Frames per segment (sum = --frames)");
  app.add_option("--channels", spec.channels, "Channels")->delimiter(',');
  app.add_option("--seed", spec.seed, "Descriptor seed")->capture_default_str();
  app.add_option("--vocabulary-seed", spec.vocabulary_seed, "Vocabulary seed")
      ->capture_default_str();
  app.add_option("--gist-scales", gist_scales, "gist params 'scales' value")->capture_default_str();
  app.add_option("--id-prefix", spec.id_prefix, "Frame id prefix")->capture_default_str();
  app.add_option("--source", spec.source, "Segment source")->capture_default_str();
  app.add_option("--track-offset", spec.track_offset, "First GPS row")->capture_default_str();
  app.add_option("--track-stride", spec.track_stride, "GPS rows per frame")->capture_default_str();
  app.add_option("--shard", shard, "Write only shard K/N (1-based K) of the map");
  CLI11_PARSE(app, argc, argv);
  try {
    auto track = mpr::test::ReadGpsCsv(gps);
    if (!track.ok()) {
      std::fprintf(stderr, "error: %s\n", track.status().message().c_str());
      return 1;
    }
    spec.track = *track;
    spec.gist_params["scales"] = gist_scales;
    mpr::map::RouteMap map = mpr::test::MakeTestMap(spec);
    if (!shard.empty()) {
      int k = 0, n = 0;
      if (std::sscanf(shard.c_str(), "%d/%d", &k, &n) != 2 || k < 1 || k > n) {
        std::fprintf(stderr, "error: --shard '%s': expected K/N\n", shard.c_str());
        return 2;
      }
      map = mpr::test::MakeShard(map, k - 1, n);
    }
    mpr::map::Status st = mpr::map::WriteRouteMap(map, output);
    if (!st.ok()) {
      std::fprintf(stderr, "error: %s\n", st.message().c_str());
      return 1;
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return 1;
  }
  return 0;
}
