// mapbuild: database traversals -> one route map (HDF5). A thin shell over mpr::match::BuildMap.
#include <cstdio>
#include <sstream>

#include "mpr/map/core/channel_storage.h"
#include "mpr/map/core/file_util.h"
#include "mpr/match/build/map_builder.h"
#include "mpr/match/cnn/cnn.h"
#include "sign_key_option.h"
#include "tool_common.h"

namespace {

// "320x240" -> (320, 240).
bool ParseSize(const std::string& s, int* w, int* h) {
  char x = 0;
  std::istringstream in(s);
  return static_cast<bool>(in >> *w >> x >> *h) && x == 'x' && in.peek() == EOF;
}

// "K/N" (1-based K) -> 0-based index and count.
bool ParseShard(const std::string& s, int* index, int* count) {
  char slash = 0;
  int k = 0;
  std::istringstream in(s);
  if (!(in >> k >> slash >> *count) || slash != '/' || in.peek() != EOF) return false;
  if (*count < 1 || k < 1 || k > *count) return false;
  *index = k - 1;
  return true;
}

}  // namespace

int main(int argc, char** argv) {
  mpr::match::BuildOptions o;
  std::string channels, image_size = "320x240", shard = "1/1";
  bool quiet = false;
  std::vector<std::string> cnn_layers;

  CLI::App app{
      "mapbuild: turn database traversals (multimodal images + GNSS) into one route map.\n"
      "Each traversal (manifest CSV, OpenMPR folder, image folder or list) becomes a segment."};
  auto* config = app.set_config("--config", "",
                                "Read options from a TOML/INI config file (same names as the "
                                "long options, e.g. image-size = \"320x240\")");
  // A misspelt key in the config file is an error, not an option silently left at its default.
  app.allow_config_extras(false);
  app.add_option("--traversal", o.traversals, "Database traversal (repeatable)")->required();
  app.add_option("-o,--output", o.output, "Output map file (.h5), written atomically")->required();
  app.add_option("--channels", channels,
                 "Comma-separated channels, e.g. gist/color,ldb/ir,bow/color (default: the "
                 "paper's channels the inputs' modalities allow)");
  app.add_option("--image-size", image_size, "Working image size WxH, pixels")
      ->capture_default_str();
  std::vector<CLI::Option*> vocab_training;  // options of a vocabulary trained here
  auto* vocabulary_opt =
      app.add_option("--vocabulary", o.vocabulary_path,
                     "Reuse this vocabulary file (from mapvocab); default: train from the inputs");
  app.add_option("--threads", o.threads, "Worker threads (0 = all cores)")
      ->check(CLI::Range(0, mpr::match::kMaxBuildThreads))
      ->capture_default_str();
  app.add_option("--shard", shard,
                 "Build the K-th (1-based) of N equal frame ranges, K/N; merge the shards with "
                 "mapmerge (needs --vocabulary for BoW channels)")
      ->capture_default_str();
  app.add_flag("--skip-bad-frames", o.skip_bad_frames,
               "Skip unreadable/bad frames (counted and recorded in the provenance) instead of "
               "stopping with an error");
  std::vector<std::string> storage;
  app.add_option("--storage", storage,
                 "Storage of the float (l2) channels: float32 (default), q8 or q4 (per-dimension "
                 "8/4-bit codes trained on the map's rows: 4x/8x smaller, matched without "
                 "decoding); CHANNEL=STORAGE for one channel, e.g. q8 or gist/color=q4")
      ->delimiter(',');
  app.add_flag("-q,--quiet", quiet, "No progress or summary on stderr");
  bool no_calibration = false;
  app.add_flag("--no-calibration", no_calibration,
               "Do not store the calibrated decision's null sample (the matcher then draws it "
               "at start-up; shards never store one)");
  std::string ann = "none";
  app.add_option("--ann", ann,
                 "Ungated-search graph of every dense channel: hnsw or none (a 1M-frame graph "
                 "is too slow to build on a device; refused with --shard: index the merged map "
                 "with mapindex)")
      ->capture_default_str();
  app.add_option("--ann-m", o.ann.m, "HNSW links per frame (2*m on the base layer), 2..256")
      ->capture_default_str();
  app.add_option("--ann-ef-construction", o.ann.ef_construction, "HNSW build beam width, 1..4096")
      ->capture_default_str();
  // Grid and matcher defaults.
  app.add_option("--cell-size-m", o.cell_size_m,
                 "GNSS grid index cell edge, metres (0 = the GNSS gating radius)")
      ->capture_default_str();
  app.add_option("--gnss-radius-m", o.matcher.gnss_radius_m,
                 "Default GNSS gating radius stored in the map, metres")
      ->capture_default_str();
  app.add_option("--n-q", o.matcher.n_q, "Default sequence window length, frames")
      ->capture_default_str();
  app.add_option("--v-min", o.matcher.v_min, "Default minimum velocity ratio (query/database)")
      ->capture_default_str();
  app.add_option("--v-max", o.matcher.v_max, "Default maximum velocity ratio")
      ->capture_default_str();
  app.add_option("--threshold", o.matcher.threshold, "Default fused-score threshold, [0, 1)")
      ->capture_default_str();
  // Descriptor parameters.
  app.add_option("--gist-internal-width", o.gist.internal_width,
                 "GIST internal image width, pixels")
      ->capture_default_str();
  app.add_option("--gist-internal-height", o.gist.internal_height,
                 "GIST internal image height, pixels")
      ->capture_default_str();
  app.add_option("--gist-scales", o.gist.num_scales, "GIST Gabor scales")->capture_default_str();
  app.add_option("--gist-orientations", o.gist.num_orientations, "GIST orientations per scale")
      ->capture_default_str();
  app.add_option("--gist-grid", o.gist.grid, "GIST averaging grid cells per side")
      ->capture_default_str();
  app.add_option("--ldb-alpha", o.ldb.alpha, "LDB illumination-invariant alpha (color)")
      ->capture_default_str();
  std::vector<std::string> ldb_planes;
  app.add_option("--ldb-planes", ldb_planes,
                 "LDB planes of every ldb channel, from intensity,gradient,invariant (default: "
                 "all three on color, intensity,gradient on depth and infrared)")
      ->delimiter(',');
  app.add_option("--depth-min-mm", o.gist.depth_conversion.min_mm,
                 "Depth near clamp for GIST/LDB depth channels, millimetres")
      ->capture_default_str();
  app.add_option("--depth-max-mm", o.gist.depth_conversion.max_mm,
                 "Depth far clamp for GIST/LDB depth channels, millimetres")
      ->capture_default_str();
  app.add_option("--orb-features", o.orb.num_features, "ORB keypoints per image (max)")
      ->capture_default_str();
  app.add_option("--orb-scale-factor", o.orb.scale_factor, "ORB pyramid scale factor")
      ->capture_default_str();
  app.add_option("--orb-levels", o.orb.num_levels, "ORB pyramid levels")->capture_default_str();
  app.add_option("--orb-fast-threshold", o.orb.fast_threshold, "ORB FAST threshold, grey levels")
      ->capture_default_str();
  vocab_training.push_back(app.add_option("--vocab-branching", o.vocabulary.branching,
                                          "Vocabulary branching factor (when training)")
                               ->capture_default_str());
  vocab_training.push_back(
      app.add_option("--vocab-depth", o.vocabulary.depth, "Vocabulary depth (levels)")
          ->capture_default_str());
  vocab_training.push_back(
      app.add_option("--vocab-seed", o.vocabulary.seed, "Vocabulary training seed")
          ->capture_default_str());
  vocab_training.push_back(app.add_option("--vocab-max-descriptors", o.vocabulary.max_descriptors,
                                          "Descriptors used for clustering (0 = all)")
                               ->capture_default_str());
  vocab_training.push_back(app.add_option("--vocab-frame-stride", o.vocabulary_frame_stride,
                                          "Train the vocabulary on every n-th frame")
                               ->capture_default_str());
  for (CLI::Option* v : vocab_training) v->excludes(vocabulary_opt);
  auto* cnn_model_opt =
      app.add_option("--cnn-model", o.cnn.model_path,
                     "Your own CNN model (.onnx, or .caffemodel with --cnn-config) for cnn/color; "
                     "default: the shipped MobileNetV1-0.5 trunk. The file is stored in the map");
  app.add_option("--cnn-config", o.cnn.config_path, "Caffe prototxt for --cnn-model")
      ->needs(cnn_model_opt);
  app.add_option("--cnn-layers", cnn_layers, "CNN layer names whose outputs are used")
      ->delimiter(',');
  std::optional<int> cnn_input_size;
  app.add_option("--cnn-input-size", cnn_input_size, "CNN input width and height, pixels");
  std::string cnn_options;
  app.add_option(
      "--cnn-options", cnn_options,
      "JSON object of cnn/color params (input_layout nchw|nhwc, swap_rb, mean, scale, "
      "input_width, input_height, layers, pooling flatten|average|gem, gem_p, pool_grid, "
      "l2_normalize, subsample, or subsample_count N with subsample_seed S for N "
      "randomly drawn values) over the shipped network's options, or over the "
      "plain defaults with --cnn-model");

  std::string sign_key;
  mpr::tools::AddSignKeyOption(app, &sign_key);

  return mpr::tools::RunTool(app, argc, argv, [&]() -> int {
    if (mpr::map::Status key = mpr::tools::CheckSignKeyOption(sign_key); !key.ok()) {
      return mpr::tools::Fail(key);
    }
    {
      // The map must not replace a traversal, the vocabulary it is built from, the network,
      // the config file or the key (the traversals' images: checked by BuildMap once read).
      std::vector<std::string> inputs = o.traversals;
      inputs.push_back(o.vocabulary_path);
      inputs.push_back(o.cnn.model_path);
      inputs.push_back(o.cnn.config_path);
      inputs.push_back(sign_key);
      for (const std::string& c : config->results()) inputs.push_back(c);
      if (mpr::map::Status s = mpr::tools::CheckOutputs({{"-o", o.output}}, inputs); !s.ok()) {
        return mpr::tools::Fail(s);
      }
    }
    o.calibrate = !no_calibration;
    if (ann != "none" && ann != "hnsw") {
      return mpr::tools::Fail("--ann: expected hnsw or none, got '" + ann + "'");
    }
    o.ann_index = ann == "hnsw";
    if (!ParseSize(image_size, &o.image_width, &o.image_height)) {
      return mpr::tools::Fail("--image-size: expected WxH such as 320x240, got '" + image_size +
                              "'");
    }
    if (!ParseShard(shard, &o.shard_index, &o.shard_count)) {
      return mpr::tools::Fail("--shard: expected K/N with 1 <= K <= N, got '" + shard + "'");
    }
    o.channels = mpr::tools::SplitList(channels);
    if (!storage.empty()) {
      auto spec = mpr::map::ParseStorageSpec(storage);
      if (!spec.ok()) return mpr::tools::Fail(spec.status().WithContext("--storage"));
      o.storage = std::move(spec).value();
    }
    o.ldb.depth_conversion = o.gist.depth_conversion;
    if (!ldb_planes.empty()) {
      auto parsed = mpr::match::LdbOptions::FromJson({{"planes", ldb_planes}});
      if (!parsed.ok()) return mpr::tools::Fail("--ldb-planes: " + parsed.status().message());
      o.ldb.planes = parsed->planes;
    }
    if (!o.cnn.model_path.empty() || !cnn_options.empty() || !cnn_layers.empty() ||
        cnn_input_size) {
      // Options over the shipped network's (no --cnn-model) or over the plain defaults.
      mpr::match::CnnOptions base;
      if (o.cnn.model_path.empty()) {
        base = mpr::match::ShippedCnnOptions();
      } else {
        base.model_path = o.cnn.model_path;
        base.config_path = o.cnn.config_path;
      }
      nlohmann::json extra = nlohmann::json::object();
      if (!cnn_options.empty()) {
        extra = nlohmann::json::parse(cnn_options, nullptr, false);
        if (!extra.is_object()) {
          return mpr::tools::Fail("--cnn-options: not a JSON object: " + cnn_options);
        }
      }
      if (!cnn_layers.empty()) extra["layers"] = cnn_layers;
      if (cnn_input_size) extra["input_width"] = extra["input_height"] = *cnn_input_size;
      auto parsed = mpr::match::ApplyCnnOverrides(base, extra);
      if (!parsed.ok()) return mpr::tools::Fail("--cnn-options: " + parsed.status().message());
      o.cnn = std::move(parsed).value();
    }
    mpr::match::RegisterCnnExtractor();
    mpr::tools::Progress bar("mapbuild", 0, quiet);
    auto summary =
        mpr::match::BuildMap(o, [&](size_t done, size_t total) { bar.Update(done, total); });
    bar.Finish();
    if (!summary.ok()) return mpr::tools::Fail(summary.status());
    // A rebuilt map is signed anew, or a signature of the map it replaced is removed (devices
    // that trust the key would refuse the new map under the old signature).
    auto signed_by = mpr::tools::SignOutput(o.output, sign_key);
    if (!signed_by.ok()) return mpr::tools::Fail(signed_by.status());
    for (const std::string& w : summary->warnings) mpr::tools::Warn(w);
    for (const std::string& s : summary->skipped_frames) mpr::tools::Warn("skipped " + s);
    if (!quiet) {
      std::fprintf(stderr,
                   "mapbuild: wrote %s: %lld frames, %lld skipped, %zu channels, %.1f s "
                   "(%.1f frames/s), %lld bytes\n",
                   o.output.c_str(), static_cast<long long>(summary->frames),
                   static_cast<long long>(summary->skipped), summary->channels.size(),
                   summary->seconds, summary->frames_per_second,
                   static_cast<long long>(summary->file_bytes));
      if (!signed_by->empty()) {
        std::fprintf(stderr, "mapbuild: signed %s with key %s\n",
                     mpr::map::SignaturePath(o.output).c_str(), signed_by->c_str());
      }
    }
    return mpr::tools::kExitOk;
  });
}
