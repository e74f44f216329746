// mapindex MAP [-o OUT.h5] [--channels C,...] [--m N] [--ef-construction N] [--threads N]
//          [--seed N] [--remove] [--json]
// Adds (or replaces, or with --remove drops) the ungated-search graphs (HNSW) of a map's dense
// channels, writing the map atomically: the way to index a merged, trimmed or older map, whose
// frame set the graphs must match. Thin shell over mpr::match::IndexMapFile (map_builder.h).
#include <cstdio>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "mpr/map/core/text_format.h"
#include "mpr/match/build/map_builder.h"
#include "sign_key_option.h"
#include "tool_common.h"

int main(int argc, char** argv) {
  std::string input, output;
  bool json = false;
  mpr::match::IndexMapOptions options;
  CLI::App app{
      "mapindex: build the ungated-search graphs (HNSW over the stored rows) of a route map's "
      "dense channels, so that queries without a GNSS fix need not scan every frame "
      "(mapmatch --search). Reads any supported schema version and writes the current one, in "
      "place unless -o is given (the file is replaced only when the new one is complete)."};
  app.add_option("map", input, "Route map (.h5)")->required();
  app.add_option("-o,--output", output, "Output map (default: replace the input)");
  app.add_option("--channels", options.channels,
                 "Comma-separated dense channels to index (default: every dense channel)")
      ->delimiter(',');
  app.add_option("--m", options.hnsw.m, "Links per frame (2*m on the base layer), 2..256")
      ->capture_default_str();
  app.add_option("--ef-construction", options.hnsw.ef_construction, "Build beam width, 1..4096")
      ->capture_default_str();
  app.add_option("--threads", options.hnsw.threads,
                 "Build threads (0 = all cores; 1 = reproducible graph)")
      ->capture_default_str();
  app.add_option("--seed", options.hnsw.seed, "Seed of the layer draws and insertion order")
      ->capture_default_str();
  app.add_flag("--remove", options.remove, "Drop every graph instead of building");
  app.add_flag("--json", json, "Print the summary as JSON on stdout");
  return mpr::tools::RunTool(app, argc, argv, [&]() -> int {
    auto sum = mpr::match::IndexMapFile(input, output, options);
    if (!sum.ok()) return mpr::tools::Fail(sum.status());
    const std::string out = output.empty() ? input : output;
    if (mpr::map::Status s = mpr::tools::RemoveStaleSignature(out); !s.ok()) {
      return mpr::tools::Fail(s);
    }
    if (json) {
      nlohmann::json ch = nlohmann::json::array();
      for (size_t i = 0; i < sum->channels.size(); ++i) {
        ch.push_back({{"channel", sum->channels[i]},
                      {"seconds", sum->channel_seconds[i]},
                      {"bytes", sum->channel_bytes[i]}});
      }
      nlohmann::json j = {{"map", out},
                          {"frames", sum->frames},
                          {"indexed", ch},
                          {"removed", sum->removed},
                          {"schema_before", std::to_string(sum->schema_major_before) + "." +
                                                std::to_string(sum->schema_minor_before)},
                          {"seconds", sum->seconds}};
      std::printf("%s\n", mpr::map::JsonText(j).c_str());
    } else {
      std::printf("mapindex: wrote %s (%lld frames, schema %d.%d before)", out.c_str(),
                  static_cast<long long>(sum->frames), sum->schema_major_before,
                  sum->schema_minor_before);
      if (options.remove) std::printf(": %d graph(s) removed", sum->removed);
      std::printf("\n");
      for (size_t i = 0; i < sum->channels.size(); ++i) {
        std::printf("  %s: hnsw graph, %.1f MiB, built in %.2f s\n", sum->channels[i].c_str(),
                    static_cast<double>(sum->channel_bytes[i]) / (1024.0 * 1024.0),
                    sum->channel_seconds[i]);
      }
    }
    return 0;
  });
}
