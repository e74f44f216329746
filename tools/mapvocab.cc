// mapvocab: train one ORB bag-of-words vocabulary from several traversals, so that every route
// of a campus shares it and their maps can be merged. Thin shell over
// mpr::match::TrainVocabularyFromTraversals.
#include <cstdio>
#include <sstream>

#include "mpr/map/core/file_util.h"
#include "mpr/map/reader/map_reader.h"
#include "mpr/map/writer/map_writer.h"
#include "mpr/match/build/map_builder.h"
#include "tool_common.h"

int main(int argc, char** argv) {
  mpr::match::VocabularyBuildOptions o;
  std::string image_size = "320x240";
  bool quiet = false;
  CLI::App app{
      "mapvocab: train an ORB bag-of-words vocabulary (hierarchical k-majority tree, "
      "TF-IDF) from traversals"};
  app.set_config("--config", "", "Read options from a TOML/INI config file");
  // A misspelt key in the config file is an error, not an option silently left at its default.
  app.allow_config_extras(false);
  app.add_option("--traversal", o.traversals, "Training traversal (repeatable)")->required();
  app.add_option("-o,--output", o.output, "Output vocabulary file (.h5), written atomically")
      ->required();
  app.add_option("--modalities", o.modalities,
                 "Modalities to take ORB features from "
                 "(color, infrared)")
      ->delimiter(',')
      ->capture_default_str();
  app.add_option("--image-size", image_size,
                 "Working image size WxH, pixels (use the size of "
                 "the maps that will use this vocabulary)")
      ->capture_default_str();
  app.add_option("--branching", o.vocabulary.branching, "Branching factor k")
      ->capture_default_str();
  app.add_option("--depth", o.vocabulary.depth, "Tree depth (levels below the root)")
      ->capture_default_str();
  app.add_option("--iterations", o.vocabulary.max_iterations,
                 "k-majority iterations per node (max)")
      ->capture_default_str();
  app.add_option("--seed", o.vocabulary.seed, "Seed of initialisation and subsampling")
      ->capture_default_str();
  app.add_option("--max-descriptors", o.vocabulary.max_descriptors,
                 "Descriptors used for clustering (0 = all)")
      ->capture_default_str();
  app.add_option("--frame-stride", o.frame_stride, "Use every n-th frame")->capture_default_str();
  app.add_option("--orb-features", o.orb.num_features, "ORB keypoints per image (max)")
      ->capture_default_str();
  app.add_option("--threads", o.threads, "Worker threads (0 = all cores)")
      ->check(CLI::Range(0, mpr::match::kMaxBuildThreads))
      ->capture_default_str();
  app.add_flag("-q,--quiet", quiet, "No progress or summary on stderr");
  return mpr::tools::RunTool(app, argc, argv, [&]() -> int {
    if (mpr::map::Status s = mpr::tools::CheckOutputs({{"-o", o.output}}, o.traversals); !s.ok()) {
      return mpr::tools::Fail(s);
    }
    char x = 0;
    std::istringstream in(image_size);
    if (!(in >> o.image_width >> x >> o.image_height) || x != 'x') {
      return mpr::tools::Fail("--image-size: expected WxH such as 320x240, got '" + image_size +
                              "'");
    }
    mpr::tools::Progress bar("mapvocab ORB", 0, quiet);
    auto v = mpr::match::TrainVocabularyFromTraversals(
        o, [&](size_t done, size_t total) { bar.Update(done, total); });
    bar.Finish();
    if (!v.ok()) return mpr::tools::Fail(v.status());
    mpr::map::Status s = mpr::map::WriteVocabularyFile(*v, o.output);
    if (!s.ok()) return mpr::tools::Fail(s);
    if (!quiet) {
      std::fprintf(stderr, "mapvocab: wrote %s: %lld words, %lld nodes, fingerprint %s\n",
                   o.output.c_str(), static_cast<long long>(v->num_words()),
                   static_cast<long long>(v->num_nodes()), v->fingerprint.c_str());
    }
    return mpr::tools::kExitOk;
  });
}
