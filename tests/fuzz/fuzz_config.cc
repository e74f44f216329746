// Fuzz target: the configuration parsers.
//  - First byte even: the matcher parameter file (JSON, mpr::match::ReadMatcherParamsFile, the
//    file maptune writes and mapmatch --params reads).
//  - First byte odd: a mapbuild config file (TOML/INI) parsed by a CLI11 App declaring options
//    of the same names and types as tools/mapbuild.cc (strings, repeatable strings, ints,
//    doubles, flags). CLI11 reports bad input as CLI::Error exceptions; those are the expected
//    outcome (the tools turn them into usage errors), anything else is a finding.
#include <cstddef>
#include <cstdint>
#include <sstream>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "fuzz_util.h"
#include "mpr/match/tune/params_file.h"

namespace {

void ParseMapbuildConfig(const std::string& text) {
  CLI::App app{"mapbuild config (fuzz)"};
  std::vector<std::string> traversals, cnn_layers;
  std::string output, channels, image_size, vocabulary, shard, cnn_model;
  int threads = 0, n_q = 10, gist_w = 0, gist_scales = 0, orb_features = 0, branching = 0;
  double cell = 0, radius = 0, v_min = 0, v_max = 0, threshold = 0, alpha = 0, scale = 0;
  uint64_t seed = 0;
  bool skip = false, quiet = false;
  app.add_option("--traversal", traversals);
  app.add_option("-o,--output", output);
  app.add_option("--channels", channels);
  app.add_option("--image-size", image_size);
  app.add_option("--vocabulary", vocabulary);
  app.add_option("--threads", threads);
  app.add_option("--shard", shard);
  app.add_flag("--skip-bad-frames", skip);
  app.add_flag("-q,--quiet", quiet);
  app.add_option("--cell-size-m", cell);
  app.add_option("--gnss-radius-m", radius);
  app.add_option("--n-q", n_q);
  app.add_option("--v-min", v_min);
  app.add_option("--v-max", v_max);
  app.add_option("--threshold", threshold);
  app.add_option("--gist-internal-width", gist_w);
  app.add_option("--gist-scales", gist_scales);
  app.add_option("--ldb-alpha", alpha);
  app.add_option("--orb-features", orb_features);
  app.add_option("--orb-scale-factor", scale);
  app.add_option("--vocab-branching", branching);
  app.add_option("--vocab-seed", seed);
  app.add_option("--cnn-model", cnn_model);
  app.add_option("--cnn-layers", cnn_layers);
  std::istringstream in(text);
  try {
    app.parse_from_stream(in);
  } catch (const CLI::Error&) {
    // A malformed config: a usage error in the tool.
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size == 0) return 0;
  if (data[0] % 2 == 0) {
    const std::string path = mpr::fuzz::WriteScratchFile("params.json", data + 1, size - 1);
    (void)mpr::match::ReadMatcherParamsFile(path);
  } else {
    ParseMapbuildConfig(std::string(reinterpret_cast<const char*>(data + 1), size - 1));
  }
  return 0;
}
