// mapinfo MAP [--json] [--validate] [--geojson FILE]
// Prints a summary of a route map; --validate checks every schema invariant (exit 1 naming the
// first violation); --geojson writes the route for QGIS / web maps. Thin shell over
// mpr::map::RunMapInfo.
#include <cstdio>
#include <string>

#include "mpr/map/core/text_format.h"
#include "mpr/map/ops/map_info.h"
#include "tool_common.h"

int main(int argc, char** argv) {
  CLI::App app{
      "Summarise a route map (frames, route length, bounding box, UTM zone, segments, channels, "
      "vocabulary, matcher parameters, provenance, file size)."};
  mpr::map::MapInfoOptions options;
  bool json = false;
  app.add_option("MAP", options.map_path, "Route map file (.h5)")->required();
  app.add_flag("--json", json, "Print one JSON object instead of the readable summary");
  app.add_flag(
      "--validate", options.validate,
      "Check every invariant of the schema (shapes, indices, UTM, grid index, "
      "checksums) and that a signature MAP.sig beside it verifies with the key it names; exit "
      "1 naming the first violation");
  app.add_option("--geojson", options.geojson_path,
                 "Write the route as GeoJSON (LineString per segment, Point per frame)");
  return mpr::tools::RunTool(app, argc, argv, [&]() -> int {
    mpr::map::Result<mpr::map::MapInfoResult> result = mpr::map::RunMapInfo(options);
    if (!result.ok()) return mpr::tools::Fail(result.status());
    if (json) {
      nlohmann::json j = result->summary.ToJson();
      if (result->validated) {
        j["valid"] = result->validation.ok();
        j["validation_error"] = result->validation.ok()
                                    ? nlohmann::json(nullptr)
                                    : nlohmann::json(result->validation.message());
      }
      std::printf("%s\n", mpr::map::JsonText(j, 2).c_str());
    } else {
      std::fputs(result->summary.ToText().c_str(), stdout);
      if (result->validated && result->validation.ok()) std::printf("validation:     ok\n");
    }
    std::fflush(stdout);
    if (!result->validation.ok()) return mpr::tools::Fail(result->validation);
    if (result->geojson_written) {
      std::fprintf(stderr, "wrote %s\n", options.geojson_path.c_str());
    }
    return mpr::tools::kExitOk;
  });
}
