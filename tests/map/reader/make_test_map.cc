// Test-only program: writes a synthetic, valid route map with the library writer (for the
// mapinfo tool tests until real maps come from mapbuild). Not installed.
//   make_test_map OUT.h5 [--seed N] [--segments N] [--no-fixes] [--start 0..3]
#include <cstdio>

#include <CLI/CLI.hpp>

#include "map/reader/map_test_util.h"
#include "mpr/map/reader/map_reader.h"
#include "mpr/map/writer/map_writer.h"

int main(int argc, char** argv) {
  CLI::App app{"Write a synthetic route map (tests only)."};
  std::string out;
  uint32_t seed = 1;
  bool no_fixes = false;
  mpr::test::RandomMapOptions options;
  app.add_option("OUT", out, "Output map file")->required();
  app.add_option("--seed", seed, "Random seed");
  app.add_option("--segments", options.segments, "Number of segments");
  app.add_option("--start", options.start,
                 "Start position 0..3 (Oslo, Sydney, zone edge, equator)");
  app.add_flag("--no-fixes", no_fixes, "No GNSS fixes at all");
  CLI11_PARSE(app, argc, argv);
  if (no_fixes) options.fix_fraction = 0.0;
  const mpr::map::RouteMap map = mpr::test::MakeRandomMap(seed, options);
  const mpr::map::Status st = mpr::map::WriteRouteMap(map, out);
  if (!st.ok()) {
    std::fprintf(stderr, "error: %s\n", st.message().c_str());
    return 1;
  }
  return 0;
}
