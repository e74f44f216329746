// mapcalibrate MAP [-o OUT.h5] [--walk-length N] [--exclusion-frames N]
//              [--rival-radius-frames N] [--max-pseudo-queries N] [--same-place-radius-m M]
//              [--json]
// Stores the calibrated "not in map" decision's null sample in a map (drawn from its own
// descriptors), writing it atomically; the upgrade path of maps written before schema 1.1 and
// of merged or trimmed maps. Thin shell over mpr::match::CalibrateMapFile (map_builder.h).
#include <cstdio>
#include <string>

#include <nlohmann/json.hpp>

#include "mpr/map/core/text_format.h"
#include "mpr/match/build/map_builder.h"
#include "sign_key_option.h"
#include "tool_common.h"

int main(int argc, char** argv) {
  std::string input, output;
  bool json = false;
  mpr::match::CalibrationOptions options;
  CLI::App app{
      "mapcalibrate: store the null sample of the calibrated not-in-map decision in a route "
      "map (docs/decision.md). Reads any supported schema version and writes the current one, "
      "in place unless -o is given (the file is replaced only when the new one is complete)."};
  app.add_option("map", input, "Route map (.h5)")->required();
  app.add_option("-o,--output", output, "Output map (default: replace the input)");
  app.add_option("--walk-length", options.walk_length, "Frames per pseudo walk (>= 1)");
  app.add_option("--exclusion-frames", options.exclusion_radius_frames,
                 "Frames removed on each side of each pseudo-query (>= 0)");
  app.add_option("--rival-radius-frames", options.rival_radius_frames,
                 "Neighbourhood of a best match without rivals, frames (>= 0)");
  app.add_option("--max-pseudo-queries", options.max_pseudo_queries,
                 "Sampling budget: pseudo-queries at most (>= 1)");
  app.add_option("--same-place-radius-m", options.same_place_radius_m,
                 "Frames of two segments within this many metres (plus half a frame step) "
                 "show one place: excluded with a pseudo-query's place, no rival of a match "
                 "there (>= 0; 0 = by frames alone)");
  app.add_flag("--json", json, "Print the summary as JSON on stdout");
  return mpr::tools::RunTool(app, argc, argv, [&]() -> int {
    auto sum = mpr::match::CalibrateMapFile(input, output, options);
    if (!sum.ok()) return mpr::tools::Fail(sum.status());
    const std::string out = output.empty() ? input : output;
    if (mpr::map::Status s = mpr::tools::RemoveStaleSignature(out); !s.ok()) {
      return mpr::tools::Fail(s);
    }
    if (json) {
      nlohmann::json j = {{"map", out},
                          {"frames", sum->frames},
                          {"pseudo_queries", sum->pseudo_queries},
                          {"channels", sum->channels},
                          {"schema_before", std::to_string(sum->schema_major_before) + "." +
                                                std::to_string(sum->schema_minor_before)},
                          {"replaced_calibration", sum->had_calibration},
                          {"seconds", sum->seconds}};
      std::printf("%s\n", mpr::map::JsonText(j).c_str());
    } else {
      std::printf(
          "mapcalibrate: wrote %s: %lld pseudo-queries over %d channel(s) of %lld frames "
          "(schema %d.%d before%s), %.1f s\n",
          out.c_str(), static_cast<long long>(sum->pseudo_queries), sum->channels,
          static_cast<long long>(sum->frames), sum->schema_major_before, sum->schema_minor_before,
          sum->had_calibration ? ", calibration replaced" : "", sum->seconds);
    }
    return 0;
  });
}
