#include "mpr/match/build/map_builder.h"

#include "mpr/match/matcher/calibration.h"

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <functional>
#include <map>
#include <memory>
#include <set>

#include "mpr/map/core/channel_storage.h"
#include "mpr/map/core/file_util.h"
#include "mpr/map/core/geodesy.h"
#include "mpr/map/core/text_format.h"
#include "mpr/map/import/import.h"
#include "mpr/map/reader/map_reader.h"
#include "mpr/map/writer/map_writer.h"
#include "mpr/match/descriptors/parallel.h"
#include "mpr/match/descriptors/preprocess.h"

namespace mpr::match {
namespace {

using map::RouteMap;
using map::Traversal;
using map::TraversalFrame;

double NowSeconds() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

const std::string& PathFor(const TraversalFrame& f, Modality m) {
  switch (m) {
    case Modality::kColor:
      return f.color_path;
    case Modality::kDepth:
      return f.depth_path;
    case Modality::kInfrared:
      return f.infrared_path;
  }
  return f.color_path;
}

struct InputFrame {
  const Traversal* traversal = nullptr;
  size_t traversal_index = 0;  // which input
  const TraversalFrame* frame = nullptr;
};

struct FrameOutput {
  bool ok = false;
  std::string error;
  std::vector<Descriptor> descriptors;    // per channel, in channel order
  std::vector<std::string> image_sha256;  // per modality used
};

// Loads and preprocesses one modality image of a frame; hashes the file for provenance.
Result<cv::Mat> LoadModality(const TraversalFrame& frame, Modality m, int width, int height,
                             std::string* sha256) {
  const std::string& path = PathFor(frame, m);
  if (path.empty()) {
    return Status::NotFound(std::string("frame has no ") + ModalityName(m) + " image");
  }
  auto hash = map::Sha256File(path);
  if (!hash.ok()) return hash.status();
  *sha256 = *hash;
  auto image = LoadImage(path, m);
  if (!image.ok()) return image.status();
  auto pre = Preprocess(*image, m, width, height);
  if (!pre.ok()) return pre.status().WithContext(path);
  return pre;
}

// How many frames of `t` lack an image of `m` (depth or infrared), and the first of them (its
// index in the traversal and its id).
struct MissingModality {
  int64_t frames = 0;
  std::string first;
};
MissingModality FramesWithout(const Traversal& t, Modality m) {
  MissingModality out;
  for (size_t i = 0; i < t.frames.size(); ++i) {
    const TraversalFrame& f = t.frames[i];
    const std::string& path = m == Modality::kDepth ? f.depth_path : f.infrared_path;
    if (!path.empty()) continue;
    if (out.frames++ == 0) out.first = "frame " + std::to_string(i) + " (" + map::Quote(f.id) + ")";
  }
  return out;
}

// Names what a vocabulary was trained on, for its errors ("no descriptors in any image" at a
// working size too small for ORB keypoints).
std::string OrbInputText(size_t frames, int width, int height) {
  return "ORB features of " + std::to_string(frames) + " frames at the working size " +
         std::to_string(width) + "x" + std::to_string(height) +
         " px (too small for keypoints? a larger --image-size)";
}

Status CheckChannelsAgainstInputs(const std::vector<ChannelName>& channels,
                                  const std::vector<Traversal>& traversals) {
  for (const ChannelName& c : channels) {
    if (c.modality != Modality::kDepth && c.modality != Modality::kInfrared) continue;
    for (const Traversal& t : traversals) {
      const MissingModality missing = FramesWithout(t, c.modality);
      if (missing.frames == 0) continue;
      return Status::InvalidArgument(
          "channel " + c.ToString() + " needs " + ModalityName(c.modality) +
          " images but traversal " + t.source + " has none for " + std::to_string(missing.frames) +
          " of its " + std::to_string(t.frames.size()) + " frames, the first " + missing.first);
    }
  }
  return Status::Ok();
}

// Hash of a traversal's defining file (manifest or list); folders are described by the digest
// of their images instead.
std::string SourceFileSha(const std::string& path) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) return "";
  auto h = map::Sha256File(path);
  return h.ok() ? *h : "";
}

// With skip_bad_frames the importers do not look at the images at all: a missing or unreadable
// image must reach the per-frame extraction, which skips it and records it in the provenance,
// instead of stopping the whole load.
Result<std::vector<Traversal>> LoadTraversals(const std::vector<std::string>& paths,
                                              bool check_images, bool skip_bad_frames = false) {
  std::vector<Traversal> out;
  map::LoadOptions load;
  load.check_images = check_images && !skip_bad_frames;
  load.check_exists = !skip_bad_frames;
  for (const std::string& p : paths) {
    auto t = map::LoadTraversal(p, load);
    if (!t.ok()) return t.status();
    out.push_back(std::move(t).value());
  }
  return out;
}

// ORB descriptors of the given frames and modalities, in (frame, modality) order; with
// skip_bad_frames the images that cannot be read are left out.
Result<std::vector<cv::Mat>> OrbForVocabulary(const std::vector<const TraversalFrame*>& frames,
                                              const std::vector<Modality>& modalities, int width,
                                              int height, const OrbOptions& orb, int threads,
                                              const BuildProgress& progress,
                                              bool skip_bad_frames = false) {
  const size_t n = frames.size() * modalities.size();
  std::vector<cv::Mat> out(n);
  std::vector<char> skipped(n, 0);
  ParallelForOptions each;
  each.threads = threads;
  each.progress = progress;
  MPR_RETURN_IF_ERROR(ParallelFor(n, each, [&](size_t k, int) {
    const TraversalFrame& f = *frames[k / modalities.size()];
    const Modality m = modalities[k % modalities.size()];
    auto failed = [&](const Status& s) {
      return Status::InvalidArgument("vocabulary training: frame " + f.id + " (" + PathFor(f, m) +
                                     "): " + s.message());
    };
    std::string sha;
    auto img = LoadModality(f, m, width, height, &sha);
    // A bad frame is left out of the training (the map build skips and records it when it
    // extracts the frame's channels): it is no image of the map, so it must not count in the
    // words' inverse document frequencies. (A good frame without keypoints does count.)
    if (!img.ok() && skip_bad_frames) {
      skipped[k] = 1;
      return Status::Ok();
    }
    if (!img.ok()) return failed(img.status());
    auto d = ExtractOrbDescriptors(*img, orb);
    if (!d.ok()) return failed(d.status());
    out[k] = std::move(d).value();
    return Status::Ok();
  }));
  size_t kept = 0;
  for (size_t k = 0; k < n; ++k) {
    if (!skipped[k]) out[kept++] = std::move(out[k]);
  }
  out.resize(kept);
  return out;
}

}  // namespace

std::vector<std::string> DefaultChannels(bool has_depth, bool has_infrared, bool has_cnn_model) {
  std::vector<std::string> out;
  for (const std::string& name : PaperChannels()) {
    auto c = ParseChannelName(name);
    if (!c.ok()) continue;
    if (c->kind == "cnn" && !has_cnn_model) continue;
    if (c->modality == Modality::kDepth && !has_depth) continue;
    if (c->modality == Modality::kInfrared && !has_infrared) continue;
    out.push_back(name);
  }
  return out;
}

namespace {

// The map must not replace a file the build reads: a survey image (lost for good, while the
// map keeps its hash), the network, the vocabulary. Checked once the traversals are read and
// before any descriptor is computed; an output that does not exist yet is none of them.
Status CheckOutputIsNoInput(const BuildOptions& options, const std::vector<Traversal>& traversals) {
  std::error_code ec;
  if (options.output.empty() || !std::filesystem::exists(options.output, ec)) return Status::Ok();
  auto same = [&options](const std::string& path) {
    return !path.empty() && map::SameFile(path, options.output);
  };
  auto refuse = [&options](const std::string& what) {
    return Status::InvalidArgument("output " + options.output + " is " + what +
                                   "; it would be replaced (choose another map name)");
  };
  for (const auto& [what, path] :
       {std::pair<const char*, const std::string&>{"the CNN model", options.cnn.model_path},
        {"the CNN config", options.cnn.config_path},
        {"the vocabulary", options.vocabulary_path}}) {
    if (same(path)) return refuse(std::string(what) + " " + path + " of this build");
  }
  for (const Traversal& t : traversals) {
    for (size_t i = 0; i < t.frames.size(); ++i) {
      const map::TraversalFrame& f = t.frames[i];
      for (const std::string* p : {&f.color_path, &f.depth_path, &f.infrared_path}) {
        if (same(*p)) {
          return refuse("an image of traversal " + t.source + " (frame " + std::to_string(i) +
                        ", '" + f.id + "': " + *p + ")");
        }
      }
    }
  }
  return Status::Ok();
}

// threads in [0, kMaxBuildThreads] (0 = every core).
Status CheckThreads(int threads) {
  if (threads >= 0 && threads <= kMaxBuildThreads) return Status::Ok();
  return Status::InvalidArgument("threads: " + std::to_string(threads) + " is outside [0, " +
                                 std::to_string(kMaxBuildThreads) + "] (0 = every core)");
}

}  // namespace

Status BuildOptions::Validate() const {
  if (traversals.empty()) return Status::InvalidArgument("traversals: at least one is required");
  // The map records its inputs' paths (provenance) as UTF-8: a path in another encoding is
  // refused here, not when the finished map is written.
  std::vector<std::pair<std::string, std::string>> paths = {{"vocabulary_path", vocabulary_path},
                                                            {"cnn.model_path", cnn.model_path},
                                                            {"cnn.config_path", cnn.config_path}};
  for (size_t i = 0; i < traversals.size(); ++i) {
    paths.emplace_back("traversals[" + std::to_string(i) + "] " + traversals[i], traversals[i]);
  }
  for (const auto& [field, path] : paths) {
    if (!map::IsValidUtf8(path)) {
      return Status::InvalidArgument(field +
                                     ": the path is not UTF-8 text (a name in another "
                                     "encoding, e.g. Latin-1?): the map records its inputs' "
                                     "paths as UTF-8; rename it, e.g. convmv -f latin1 -t utf8");
    }
  }
  if (image_width < 16 || image_width > 4096) {
    return Status::InvalidArgument("image_width: " + std::to_string(image_width) +
                                   " px is outside [16, 4096]");
  }
  if (image_height < 16 || image_height > 4096) {
    return Status::InvalidArgument("image_height: " + std::to_string(image_height) +
                                   " px is outside [16, 4096]");
  }
  if (!(cell_size_m >= 0.0) || !std::isfinite(cell_size_m)) {
    return Status::InvalidArgument("cell_size_m: must be finite and >= 0");
  }
  MPR_RETURN_IF_ERROR(CheckThreads(threads));
  if (shard_count < 1) return Status::InvalidArgument("shard_count: must be >= 1");
  if (shard_index < 0 || shard_index >= shard_count) {
    return Status::InvalidArgument("shard_index: " + std::to_string(shard_index) +
                                   " is outside [0, " + std::to_string(shard_count) + ")");
  }
  if (vocabulary_frame_stride < 1) {
    return Status::InvalidArgument("vocabulary_frame_stride: must be >= 1");
  }
  if (shard_count > 1 && !storage.empty()) {
    // Each shard would train its own quantisation, and mapmerge only joins identical ones.
    return Status::InvalidArgument(
        "storage: not with shards (each would train its own quantisation); build float32 "
        "shards, merge them, and convert the merged map (maptrim --storage)");
  }
  if (shard_count > 1 && ann_index) {
    // A graph links the frames of one map: a shard's would not survive the merge.
    return Status::InvalidArgument(
        "ann_index: not with shards (a graph of one shard's frames does not survive the merge); "
        "build the shards without it, merge them, and index the merged map (mapindex)");
  }
  for (const auto& [name, q] : storage.per_channel) {
    auto parsed = ParseChannelName(name);
    if (!parsed.ok()) return parsed.status().WithContext("storage");
    MPR_ASSIGN_OR_RETURN(const KindFacts* facts, FindKind(parsed->kind));
    if (facts->metric != Metric::kL2) {
      return Status::InvalidArgument("storage: " + name +
                                     " is not an l2 (float) channel; only those can be quantised");
    }
  }
  for (const std::string& c : channels) {
    auto parsed = ParseChannelName(c);
    if (!parsed.ok()) return parsed.status().WithContext("channels");
  }
  MPR_RETURN_IF_ERROR(gist.Validate().WithContext("gist"));
  MPR_RETURN_IF_ERROR(ann.Validate().WithContext("ann"));
  MPR_RETURN_IF_ERROR(ldb.Validate().WithContext("ldb"));
  MPR_RETURN_IF_ERROR(orb.Validate().WithContext("orb"));
  MPR_RETURN_IF_ERROR(vocabulary.Validate().WithContext("vocabulary"));
  // As the writer's check of the finished map (ValidateRouteMap) will, before hours of work.
  const map::MatcherParams& m = matcher;
  if (m.n_q < 1 || m.n_q > map::kMaxWindowQueries) {
    return Status::InvalidArgument("matcher.n_q: " + std::to_string(m.n_q) + " is outside [1, " +
                                   std::to_string(map::kMaxWindowQueries) + "]");
  }
  if (!(m.v_min > 0.0) || !std::isfinite(m.v_min)) {
    return Status::InvalidArgument("matcher.v_min: must be finite and > 0");
  }
  if (!(m.v_max >= m.v_min) || !std::isfinite(m.v_max)) {
    return Status::InvalidArgument("matcher.v_max: must be finite and >= v_min");
  }
  if (!(m.threshold >= 0.0 && m.threshold < 1.0)) {
    return Status::InvalidArgument("matcher.threshold: must be in [0, 1)");
  }
  if (!(m.gnss_radius_m > 0.0) || !std::isfinite(m.gnss_radius_m)) {
    return Status::InvalidArgument("matcher.gnss_radius_m: must be finite and > 0");
  }
  for (const auto& [name, w] : m.weights) {
    if (!(w >= 0.0) || !std::isfinite(w)) {
      return Status::InvalidArgument("matcher.weights: " + name + " must be finite and >= 0");
    }
  }
  if (Status c = calibration.Validate(); !c.ok()) return c;
  return Status::Ok();
}

nlohmann::json BuildOptions::ToJson() const {
  nlohmann::json m = {{"n_q", matcher.n_q},
                      {"v_min", matcher.v_min},
                      {"v_max", matcher.v_max},
                      {"threshold", matcher.threshold},
                      {"gnss_radius_m", matcher.gnss_radius_m},
                      {"weights", matcher.weights}};
  nlohmann::json j = {{"traversals", traversals},
                      {"channels", channels},
                      {"image_width", image_width},
                      {"image_height", image_height},
                      {"gist", gist.ToJson()},
                      {"ldb", ldb.ToJson()},
                      {"orb", orb.ToJson()},
                      {"vocabulary_path", vocabulary_path},
                      {"vocabulary", vocabulary.ToJson()},
                      {"vocabulary_frame_stride", vocabulary_frame_stride},
                      {"cell_size_m", cell_size_m},
                      {"matcher", m},
                      {"threads", threads},
                      {"shard_index", shard_index},
                      {"shard_count", shard_count},
                      {"skip_bad_frames", skip_bad_frames}};
  if (!cnn.model_path.empty()) j["cnn"] = cnn.ToJson();
  if (!storage.empty()) j["storage"] = storage.ToJson();
  if (ann_index) {
    j["ann"] = {{"method", "hnsw"},
                {"m", ann.m},
                {"ef_construction", ann.ef_construction},
                {"seed", ann.seed}};
  }
  return j;
}

Result<map::RouteMap> BuildRouteMap(const BuildOptions& options, BuildSummary* summary,
                                    const BuildProgress& progress) {
  const double t0 = NowSeconds();
  MPR_RETURN_IF_ERROR(options.Validate());
  BuildSummary local_summary;
  BuildSummary& sum = summary ? *summary : local_summary;
  sum = BuildSummary();

  MPR_ASSIGN_OR_RETURN(
      std::vector<Traversal> traversals,
      LoadTraversals(options.traversals, options.check_images, options.skip_bad_frames));
  for (const Traversal& t : traversals) {
    for (const std::string& w : t.warnings) sum.warnings.push_back(t.source + ": " + w);
  }
  MPR_RETURN_IF_ERROR(CheckOutputIsNoInput(options, traversals));

  // Channels.
  bool all_depth = true, all_ir = true;
  for (const Traversal& t : traversals) {
    all_depth = all_depth && t.HasDepth();
    all_ir = all_ir && t.HasInfrared();
  }
  std::vector<std::string> channel_names =
      options.channels.empty() ? DefaultChannels(all_depth, all_ir, !options.cnn.model_path.empty())
                               : options.channels;
  if (options.channels.empty()) {
    // A modality some frames have and others lack is left out of the default channels: said,
    // so that one missing depth file does not drop every depth channel unnoticed.
    for (Modality m : {Modality::kDepth, Modality::kInfrared}) {
      int64_t with = 0;
      std::string first;
      for (const Traversal& t : traversals) {
        const MissingModality missing = FramesWithout(t, m);
        with += static_cast<int64_t>(t.frames.size()) - missing.frames;
        if (first.empty() && missing.frames > 0) first = t.source + " " + missing.first;
      }
      if (with > 0 && !first.empty()) {
        sum.warnings.push_back(std::string("no ") + ModalityName(m) +
                               " channels: " + std::to_string(with) + " frames have " +
                               ModalityName(m) + " images but not all (" + first +
                               " has none); name the channels to build them, or fix "
                               "the traversal");
      }
    }
  }
  std::vector<ChannelName> channels;
  for (const std::string& n : channel_names) {
    MPR_ASSIGN_OR_RETURN(ChannelName c, ParseChannelName(n));
    for (const ChannelName& prev : channels) {
      if (prev.ToString() == c.ToString()) {
        return Status::InvalidArgument("channels: " + c.ToString() + " is listed twice");
      }
    }
    channels.push_back(c);
  }
  if (channels.empty()) return Status::InvalidArgument("channels: none to build");
  MPR_RETURN_IF_ERROR(CheckChannelsAgainstInputs(channels, traversals));

  // Global frame list and this shard's range.
  std::vector<InputFrame> all;
  for (size_t ti = 0; ti < traversals.size(); ++ti) {
    for (const TraversalFrame& f : traversals[ti].frames) all.push_back({&traversals[ti], ti, &f});
  }
  const size_t total = all.size();
  const size_t first = total * static_cast<size_t>(options.shard_index) / options.shard_count;
  const size_t end = total * static_cast<size_t>(options.shard_index + 1) / options.shard_count;
  if (first >= end) {
    return Status::InvalidArgument("shard " + std::to_string(options.shard_index + 1) + "/" +
                                   std::to_string(options.shard_count) + " is empty (" +
                                   std::to_string(total) + " frames in all)");
  }

  RouteMap out;
  out.image_width = options.image_width;
  out.image_height = options.image_height;
  map::Provenance prov;
  prov.tool = "mapbuild";
  prov.tool_version = MPR_VERSION;
  prov.created_utc = map::UtcNowIso8601();
  prov.config = options.ToJson();
  prov.config["channels"] = channel_names;
  prov.config["shard"] = {{"index", options.shard_index},
                          {"count", options.shard_count},
                          {"first_frame", first},
                          {"end_frame", end},
                          {"total_frames", total}};

  // Vocabulary.
  bool need_bow = std::any_of(channels.begin(), channels.end(),
                              [](const ChannelName& c) { return c.kind == "bow"; });
  const int threads = ResolveThreadCount(options.threads);
  if (need_bow) {
    if (!options.vocabulary_path.empty()) {
      MPR_ASSIGN_OR_RETURN(out.vocabulary, map::ReadVocabularyFile(options.vocabulary_path));
      prov.inputs.push_back(
          {"vocabulary", options.vocabulary_path, SourceFileSha(options.vocabulary_path)});
    } else {
      if (options.shard_count > 1) {
        return Status::InvalidArgument(
            "vocabulary_path: shards with a BoW channel must share a vocabulary (train one with "
            "mapvocab and pass --vocabulary)");
      }
      std::vector<Modality> modalities;
      for (const ChannelName& c : channels) {
        if (c.kind == "bow" &&
            std::find(modalities.begin(), modalities.end(), c.modality) == modalities.end()) {
          modalities.push_back(c.modality);
        }
      }
      std::vector<const TraversalFrame*> frames;
      for (size_t i = 0; i < total; i += options.vocabulary_frame_stride) {
        frames.push_back(all[i].frame);
      }
      MPR_ASSIGN_OR_RETURN(
          std::vector<cv::Mat> orb,
          OrbForVocabulary(frames, modalities, options.image_width, options.image_height,
                           options.orb, threads, {}, options.skip_bad_frames));
      VocabularyOptions vo = options.vocabulary;
      vo.threads = threads;
      auto trained = TrainVocabulary(orb, vo);
      if (!trained.ok()) {
        return trained.status().WithContext(
            OrbInputText(frames.size(), options.image_width, options.image_height));
      }
      out.vocabulary = std::move(trained).value();
      out.vocabulary.params["orb"] = options.orb.ToJson();
      out.vocabulary.params["image_width"] = options.image_width;
      out.vocabulary.params["image_height"] = options.image_height;
      out.vocabulary.params["trained_by"] = "mapbuild";
      sum.vocabulary_trained = true;
    }
  }

  // Extractors, from the options; their params() go into the map.
  ExtractorContext ctx;
  ctx.image_width = options.image_width;
  ctx.image_height = options.image_height;
  ctx.vocabulary = need_bow ? &out.vocabulary : nullptr;
  std::vector<std::unique_ptr<Extractor>> extractors;
  for (const ChannelName& c : channels) {
    nlohmann::json params;
    if (c.kind == "gist") params = options.gist.ToJson();
    if (c.kind == "ldb") params = options.ldb.ToJson();
    if (c.kind == "bow") params = options.orb.ToJson();
    if (c.kind == "cnn") {
      // No model given: the network shipped in mpr::match_cnn, with its measured options.
      RegisterCnnExtractor();
      params = options.cnn.model_path.empty() ? ShippedCnnOptions().ToJson() : options.cnn.ToJson();
    }
    MPR_ASSIGN_OR_RETURN(auto e, CreateExtractor(c.ToString(), params, ctx));
    if (c.kind == "cnn") {
      // The network travels in the map (a shipped one is in every build and is not copied).
      const nlohmann::json used = e->params();
      MPR_ASSIGN_OR_RETURN(std::vector<map::EmbeddedNetwork> files, NetworkFilesToEmbed(used));
      for (map::EmbeddedNetwork& f : files) {
        // The files come model first, then a Caffe prototxt: each under its own role and path.
        const bool config = !used.value("config_path", std::string()).empty() &&
                            used.value("config_sha256", std::string()) == f.sha256;
        prov.inputs.push_back({config ? "model_config" : "model",
                               used.value(config ? "config_path" : "model_path", std::string()),
                               f.sha256});
        const bool known =
            std::any_of(out.networks.begin(), out.networks.end(),
                        [&f](const map::EmbeddedNetwork& x) { return x.sha256 == f.sha256; });
        if (!known) out.networks.push_back(std::move(f));
      }
      if (files.empty()) {
        prov.inputs.push_back({"model", used.value("model_path", std::string()),
                               used.value("model_sha256", std::string())});
      }
      std::sort(out.networks.begin(), out.networks.end(),
                [](const map::EmbeddedNetwork& a, const map::EmbeddedNetwork& b) {
                  return a.sha256 < b.sha256;
                });
    }
    extractors.push_back(std::move(e));
  }
  std::vector<Modality> modalities;
  for (const ChannelName& c : channels) {
    if (std::find(modalities.begin(), modalities.end(), c.modality) == modalities.end()) {
      modalities.push_back(c.modality);
    }
  }

  // Extraction: one output slot per frame.
  const size_t n = end - first;
  std::vector<FrameOutput> results(n);
  const double t_extract = NowSeconds();
  ParallelForOptions each;
  each.threads = threads;
  each.progress = progress;
  // Frame errors are recorded per frame (--skip-bad-frames decides later), so the body never
  // fails and every frame is attempted.
  MPR_RETURN_IF_ERROR(ParallelFor(n, each, [&](size_t k, int) {
    const InputFrame& in = all[first + k];
    FrameOutput& r = results[k];
    std::map<Modality, cv::Mat> images;
    r.image_sha256.resize(modalities.size());
    for (size_t mi = 0; mi < modalities.size(); ++mi) {
      auto img = LoadModality(*in.frame, modalities[mi], options.image_width, options.image_height,
                              &r.image_sha256[mi]);
      if (!img.ok()) {
        r.error = "frame " + in.frame->id + " (" + PathFor(*in.frame, modalities[mi]) +
                  "): " + img.status().message();
        return Status::Ok();
      }
      images[modalities[mi]] = std::move(img).value();
    }
    r.descriptors.resize(extractors.size());
    for (size_t c = 0; c < extractors.size(); ++c) {
      const Modality m = extractors[c]->modality();
      Status s = extractors[c]->Extract(images[m], &r.descriptors[c]);
      if (!s.ok()) {
        r.error = "frame " + in.frame->id + " (" + PathFor(*in.frame, m) + "): channel " +
                  extractors[c]->channel() + ": " + s.message();
        return Status::Ok();
      }
    }
    r.ok = true;
    return Status::Ok();
  }));
  sum.extraction_seconds = NowSeconds() - t_extract;

  // Bad frames.
  for (size_t k = 0; k < n; ++k) {
    if (results[k].ok) continue;
    const InputFrame& in = all[first + k];
    const std::string msg = in.traversal->source + ": " + results[k].error;
    if (!options.skip_bad_frames) {
      return Status::InvalidArgument(msg + " (use --skip-bad-frames to skip bad frames)");
    }
    sum.skipped_frames.push_back(msg);
  }
  sum.skipped = static_cast<int64_t>(sum.skipped_frames.size());
  prov.skipped_frames = sum.skipped_frames;

  // Frames and segments. Each traversal's segment name is its name, made unique: traversals
  // of one name (manifests of one file name in two folders) get "_2", "_3", .. in input
  // order, so their frame ids stay apart (they used to clash).
  const bool prefix_ids = traversals.size() > 1;
  std::vector<std::string> segment_name(traversals.size());
  {
    std::set<std::string> used;
    for (size_t t = 0; t < traversals.size(); ++t) {
      std::string name = traversals[t].name;
      for (int k = 2; used.count(name) > 0; ++k)
        name = traversals[t].name + "_" + std::to_string(k);
      used.insert(name);
      segment_name[t] = name;
    }
  }
  std::vector<std::string> image_digest_input(traversals.size());
  std::vector<map::GnssFix> fixes;
  for (size_t k = 0; k < n; ++k) {
    if (!results[k].ok) continue;
    const InputFrame& in = all[first + k];
    const TraversalFrame& f = *in.frame;
    for (const std::string& h : results[k].image_sha256)
      image_digest_input[in.traversal_index] += h;
    map::MapFrame mf;
    const std::string& seg_name = segment_name[in.traversal_index];
    mf.id = prefix_ids ? seg_name + "/" + f.id : f.id;
    mf.timestamp_s = f.timestamp_s;
    mf.color_source = f.color_path;
    mf.depth_source = f.depth_path;
    mf.infrared_source = f.infrared_path;
    mf.fix = f.fix;
    if (out.segments.empty() || out.segments.back().source != in.traversal->source ||
        static_cast<size_t>(out.segments.back().first_frame) +
                static_cast<size_t>(out.segments.back().frame_count) !=
            out.frames.size() ||
        out.segments.back().name != seg_name) {
      out.segments.push_back(
          {seg_name, static_cast<int64_t>(out.frames.size()), 0, in.traversal->source});
    }
    out.segments.back().frame_count++;
    mf.segment = static_cast<int32_t>(out.segments.size()) - 1;
    fixes.push_back(f.fix);
    out.frames.push_back(std::move(mf));
  }
  if (out.frames.empty()) return Status::InvalidArgument("every frame was skipped: empty map");
  for (size_t ti = 0; ti < traversals.size(); ++ti) {
    prov.inputs.push_back(
        {"traversal", traversals[ti].source, SourceFileSha(options.traversals[ti])});
    if (!image_digest_input[ti].empty()) {
      prov.inputs.push_back(
          {"images", traversals[ti].source,
           map::Sha256Hex(image_digest_input[ti].data(), image_digest_input[ti].size())});
    }
  }

  // Positions: one zone for the map, grid index.
  std::vector<double> easting(out.frames.size(), map::kNaN), northing(out.frames.size(), map::kNaN);
  const bool any_fix =
      std::any_of(fixes.begin(), fixes.end(), [](const map::GnssFix& f) { return f.valid(); });
  if (any_fix) {
    MPR_ASSIGN_OR_RETURN(auto zone, map::ChooseMapZone(fixes));
    out.utm_zone = zone.first;
    out.utm_north = zone.second;
    if (Status s = map::ProjectFixes(fixes, zone.first, zone.second, &easting, &northing);
        !s.ok()) {
      // Name the frame as the surveyor knows it: its id and the traversal file it came from.
      for (size_t i = 0; i < fixes.size(); ++i) {
        if (!fixes[i].valid()) continue;
        if (map::ToUtm(fixes[i].lat_deg, fixes[i].lon_deg, zone.first, zone.second).ok()) continue;
        const map::Segment& seg = out.segments[static_cast<size_t>(out.frames[i].segment)];
        return map::ToUtm(fixes[i].lat_deg, fixes[i].lon_deg, zone.first, zone.second)
            .status()
            .WithContext(seg.source + ": frame '" + out.frames[i].id + "' (lat " +
                         map::Num(fixes[i].lat_deg) + ", lon " + map::Num(fixes[i].lon_deg) +
                         ") in the map's UTM zone " + std::to_string(zone.first) +
                         (zone.second ? "N" : "S"));
      }
      return s;
    }
  }
  for (size_t i = 0; i < out.frames.size(); ++i) {
    out.frames[i].easting_m = easting[i];
    out.frames[i].northing_m = northing[i];
  }
  out.matcher = options.matcher;
  const double cell = options.cell_size_m > 0 ? options.cell_size_m : out.matcher.gnss_radius_m;
  MPR_ASSIGN_OR_RETURN(out.grid, map::GridIndex::Build(easting, northing, cell));

  // Channels.
  for (size_t c = 0; c < extractors.size(); ++c) {
    map::Channel ch = MakeChannelHeader(*extractors[c]);
    const int64_t dim = ch.dimension;
    if (ch.sparse()) {
      ch.bow_indptr.push_back(0);
    } else if (ch.element_type == map::ElementType::kFloat32) {
      ch.f32.reserve(out.frames.size() * dim);
    } else {
      ch.u8.reserve(out.frames.size() * dim);
    }
    for (size_t k = 0; k < n; ++k) {
      if (!results[k].ok) continue;
      Descriptor& d = results[k].descriptors[c];
      if (ch.sparse()) {
        for (const auto& [w, v] : d.bow) {
          ch.bow_word.push_back(w);
          ch.bow_weight.push_back(v);
        }
        ch.bow_indptr.push_back(static_cast<int64_t>(ch.bow_word.size()));
      } else if (ch.element_type == map::ElementType::kFloat32) {
        if (static_cast<int64_t>(d.f32.size()) != dim) {
          return Status::Internal(ch.name + ": descriptor size differs from the dimension");
        }
        ch.f32.insert(ch.f32.end(), d.f32.begin(), d.f32.end());
      } else {
        if (static_cast<int64_t>(d.u8.size()) != dim) {
          return Status::Internal(ch.name + ": descriptor size differs from the dimension");
        }
        ch.u8.insert(ch.u8.end(), d.u8.begin(), d.u8.end());
      }
      d = Descriptor();  // free as we go
    }
    if (out.matcher.weights.find(ch.name) == out.matcher.weights.end()) {
      out.matcher.weights[ch.name] = PaperWeight(ch.name) > 0 ? PaperWeight(ch.name) : 1.0;
    }
    sum.channels.push_back(ch.name);
    out.channels.push_back(std::move(ch));
  }
  // Compact storage of the float channels, trained on the rows just built (before the
  // calibration is drawn, so that it measures the rows the device will match against).
  MPR_RETURN_IF_ERROR(map::ApplyStorage(options.storage, &out));
  // Weights only for built channels.
  for (auto it = out.matcher.weights.begin(); it != out.matcher.weights.end();) {
    it = out.FindChannel(it->first) ? std::next(it) : out.matcher.weights.erase(it);
  }
  out.provenance.push_back(std::move(prov));

  sum.frames = static_cast<int64_t>(out.frames.size());
  sum.seconds = NowSeconds() - t0;
  sum.frames_per_second = sum.extraction_seconds > 0 ? n / sum.extraction_seconds : 0.0;
  return out;
}

Result<BuildSummary> BuildMap(const BuildOptions& options, const BuildProgress& progress) {
  try {
    if (options.output.empty()) return Status::InvalidArgument("output: a map path is required");
    for (const std::string& t : options.traversals) {
      if (map::SameFile(t, options.output)) {
        return Status::InvalidArgument("output " + options.output + " is also an input");
      }
    }
    const double t0 = NowSeconds();
    BuildSummary sum;
    MPR_ASSIGN_OR_RETURN(RouteMap route, BuildRouteMap(options, &sum, progress));
    if (options.calibrate && options.shard_count == 1 && !route.frames.empty()) {
      // The null sample of the calibrated decision, from the map's own descriptors, so the
      // device does not draw it at start-up. Shards get none: it spans the whole map, and a
      // merge renumbers frames (mapcalibrate adds it to a merged map).
      MPR_ASSIGN_OR_RETURN(map::CalibrationData cal, CalibrateRouteMap(route, options.calibration));
      route.calibration = std::move(cal);
    }
    if (options.ann_index && options.shard_count == 1 && !route.frames.empty()) {
      HnswBuildOptions ann = options.ann;
      if (ann.threads == 0) ann.threads = options.threads;
      MPR_RETURN_IF_ERROR(AddAnnIndices(&route, {}, ann));
    }
    MPR_RETURN_IF_ERROR(map::WriteRouteMap(route, options.output));
    std::error_code ec;
    sum.file_bytes = static_cast<int64_t>(std::filesystem::file_size(options.output, ec));
    sum.seconds = NowSeconds() - t0;
    return sum;
  } catch (const std::exception& e) {
    return Status::Internal(std::string("map build failed: ") + e.what());
  }
}

Status VocabularyBuildOptions::Validate() const {
  if (traversals.empty()) return Status::InvalidArgument("traversals: at least one is required");
  if (modalities.empty()) return Status::InvalidArgument("modalities: at least one is required");
  for (const std::string& m : modalities) {
    auto parsed = ParseModality(m == "ir" ? "infrared" : m);
    if (!parsed.ok()) return parsed.status().WithContext("modalities");
    if (*parsed == Modality::kDepth) {
      return Status::InvalidArgument("modalities: ORB bag of words is not computed on depth");
    }
  }
  if (image_width < 16 || image_height < 16) {
    return Status::InvalidArgument("image_width/image_height: must be >= 16 px");
  }
  if (frame_stride < 1) return Status::InvalidArgument("frame_stride: must be >= 1");
  MPR_RETURN_IF_ERROR(CheckThreads(threads));
  MPR_RETURN_IF_ERROR(orb.Validate().WithContext("orb"));
  return vocabulary.Validate().WithContext("vocabulary");
}

Result<map::VocabularyData> TrainVocabularyFromTraversals(const VocabularyBuildOptions& options,
                                                          const BuildProgress& progress) {
  try {
    MPR_RETURN_IF_ERROR(options.Validate());
    MPR_ASSIGN_OR_RETURN(std::vector<Traversal> traversals,
                         LoadTraversals(options.traversals, true));
    std::vector<Modality> modalities;
    for (const std::string& m : options.modalities) {
      MPR_ASSIGN_OR_RETURN(Modality mod, ParseModality(m == "ir" ? "infrared" : m));
      for (const Traversal& t : traversals) {
        if (mod == Modality::kInfrared && !t.HasInfrared()) {
          return Status::InvalidArgument("modalities: traversal " + t.source +
                                         " has no infrared images");
        }
      }
      modalities.push_back(mod);
    }
    std::vector<const TraversalFrame*> frames;
    nlohmann::json sources = nlohmann::json::array();
    for (const Traversal& t : traversals) {
      for (size_t i = 0; i < t.frames.size(); i += options.frame_stride) {
        frames.push_back(&t.frames[i]);
      }
      sources.push_back({{"path", t.source}, {"sha256", SourceFileSha(t.source)}});
    }
    const int threads = ResolveThreadCount(options.threads);
    MPR_ASSIGN_OR_RETURN(std::vector<cv::Mat> orb,
                         OrbForVocabulary(frames, modalities, options.image_width,
                                          options.image_height, options.orb, threads, progress));
    VocabularyOptions vo = options.vocabulary;
    vo.threads = threads;
    auto trained = TrainVocabulary(orb, vo);
    if (!trained.ok()) {
      return trained.status().WithContext(
          OrbInputText(frames.size(), options.image_width, options.image_height));
    }
    map::VocabularyData v = std::move(trained).value();
    v.params["orb"] = options.orb.ToJson();
    v.params["image_width"] = options.image_width;
    v.params["image_height"] = options.image_height;
    v.params["modalities"] = options.modalities;
    v.params["frame_stride"] = options.frame_stride;
    v.params["sources"] = sources;
    v.params["trained_by"] = "mapvocab";
    v.params["created_utc"] = map::UtcNowIso8601();
    return v;
  } catch (const std::exception& e) {
    return Status::Internal(std::string("vocabulary training failed: ") + e.what());
  }
}

Status AddAnnIndices(map::RouteMap* map, const std::vector<std::string>& channels,
                     const HnswBuildOptions& options, std::vector<std::string>* built,
                     std::vector<double>* seconds) {
  MPR_RETURN_IF_ERROR(options.Validate().WithContext("ann"));
  std::vector<const map::Channel*> chosen;
  for (const std::string& name : channels) {
    auto canon = CanonicalChannelName(name);
    const map::Channel* found = nullptr;
    for (const map::Channel& c : map->channels) {
      auto cc = CanonicalChannelName(c.name);
      if (c.name == name || (canon.ok() && cc.ok() && *cc == *canon)) found = &c;
    }
    if (found == nullptr) return Status::NotFound("ann: the map has no channel '" + name + "'");
    if (found->sparse()) {
      return Status::InvalidArgument("ann: channel '" + found->name +
                                     "' is a BoW channel (its inverted index serves ungated "
                                     "queries already)");
    }
    if (std::find(chosen.begin(), chosen.end(), found) == chosen.end()) chosen.push_back(found);
  }
  if (channels.empty()) {
    for (const map::Channel& c : map->channels) {
      if (!c.sparse()) chosen.push_back(&c);
    }
  }
  if (seconds) seconds->clear();
  if (built) built->clear();
  for (const map::Channel* c : chosen) {
    const double t0 = NowSeconds();
    MPR_ASSIGN_OR_RETURN(map::AnnIndexData a, BuildHnswIndex(*c, options));
    const double t = NowSeconds() - t0;
    bool replaced = false;
    for (map::AnnIndexData& old : map->ann) {
      if (old.channel == c->name) {
        old = std::move(a);
        replaced = true;
      }
    }
    if (!replaced) map->ann.push_back(std::move(a));
    if (seconds) seconds->push_back(t);
    if (built) built->push_back(c->name);
  }
  return Status::Ok();
}

namespace {

// What mapindex and mapcalibrate share: reads the map at `input` whole (its schema version into
// *sum), refuses one without frames, lets `change` add its part, records it in the provenance
// (`tool`, `config`, the input map's file name and SHA-256) and writes the
// map atomically to `output` ("" = back to `input`). *sum also gets the frame count and the
// wall time.
template <typename Summary>
Status RewriteMapFile(const std::string& input, const std::string& output, Summary* sum,
                      const std::string& tool, nlohmann::json config,
                      const std::function<Status(RouteMap*)>& change,
                      const map::ReadOptions& read = {}) {
  const double t0 = NowSeconds();
  MPR_ASSIGN_OR_RETURN(auto version, map::ReadMapSchemaVersion(input));
  sum->schema_major_before = version.first;
  sum->schema_minor_before = version.second;
  MPR_ASSIGN_OR_RETURN(const std::string input_sha256, map::Sha256File(input));
  MPR_ASSIGN_OR_RETURN(RouteMap route, map::ReadRouteMap(input, read));
  if (route.frames.empty()) return Status::InvalidArgument(input + ": the map has no frames");
  sum->frames = static_cast<int64_t>(route.frames.size());
  MPR_RETURN_IF_ERROR(change(&route));
  map::Provenance prov;
  prov.tool = tool;
  prov.tool_version = MPR_VERSION;
  prov.created_utc = map::UtcNowIso8601();
  prov.config = std::move(config);
  // The file name only: a map stripped for shipping (maptrim --drop-sources) and then indexed
  // or calibrated must not get the survey machine's folders back; the digest identifies it.
  prov.inputs.push_back({"map", std::filesystem::path(input).filename().string(), input_sha256});
  route.provenance.push_back(std::move(prov));
  MPR_RETURN_IF_ERROR(map::WriteRouteMap(route, output.empty() ? input : output));
  sum->seconds = NowSeconds() - t0;
  return Status::Ok();
}

}  // namespace

Status IndexMapOptions::Validate() const {
  if (remove && !channels.empty()) {
    return Status::InvalidArgument("remove: drops every graph; do not name channels with it");
  }
  return hnsw.Validate().WithContext("ann");
}

Result<IndexSummary> IndexMapFile(const std::string& input, const std::string& output,
                                  const IndexMapOptions& options) {
  try {
    MPR_RETURN_IF_ERROR(options.Validate());
    IndexSummary sum;
    const nlohmann::json config = {{"channels", options.channels},
                                   {"remove", options.remove},
                                   {"m", options.hnsw.m},
                                   {"ef_construction", options.hnsw.ef_construction}};
    // The graphs about to be rebuilt or removed are neither read nor checked, so that a map
    // whose graphs the reader refuses (built over other rows) can be mended; the others are
    // kept as they are.
    MPR_ASSIGN_OR_RETURN(map::DerivedParts parts, map::ReadDerivedParts(input));
    const std::vector<std::string> old_channels = parts.ann_channels;
    map::ReadOptions read;
    if (options.remove || options.channels.empty()) {
      read.skip_ann = old_channels;
    } else {
      for (const std::string& c : options.channels) {
        auto canon = CanonicalChannelName(c);
        read.skip_ann.push_back(canon.ok() ? *canon : c);
      }
    }
    MPR_RETURN_IF_ERROR(RewriteMapFile(
        input, output, &sum, "mapindex", config,
        [&](RouteMap* route) -> Status {
          // The graphs are built over the rows as stored, and the rows' digests are written
          // afresh from them: a channel whose rows changed behind its stored digest (mapinfo
          // --validate says so) is indexed as it now is, and its graph is bound to it.
          for (map::Channel& c : route->channels) c.rows_sha256.clear();
          if (options.remove) {
            sum.removed = static_cast<int>(old_channels.size());
            route->ann.clear();
            return Status::Ok();
          }
          auto added = AddAnnIndices(route, options.channels, options.hnsw, &sum.channels,
                                     &sum.channel_seconds);
          if (!added.ok()) return added.WithContext(input);
          for (const std::string& c : sum.channels) {
            const map::AnnIndexData* a = route->FindAnn(c);
            sum.channel_bytes.push_back(
                a == nullptr ? 0
                             : static_cast<int64_t>(a->levels.size() * sizeof(int32_t) +
                                                    a->offsets.size() * sizeof(int64_t) +
                                                    a->neighbors.size() * sizeof(int32_t)));
            if (std::find(old_channels.begin(), old_channels.end(), c) != old_channels.end()) {
              ++sum.removed;
            }
          }
          return Status::Ok();
        },
        read));
    return sum;
  } catch (const std::exception& e) {
    return Status::Internal(std::string("indexing failed: ") + e.what());
  }
}

Result<CalibrateSummary> CalibrateMapFile(const std::string& input, const std::string& output,
                                          const CalibrationOptions& options) {
  try {
    CalibrateSummary sum;
    const nlohmann::json config = {{"walk_length", options.walk_length},
                                   {"exclusion_radius_frames", options.exclusion_radius_frames},
                                   {"rival_radius_frames", options.rival_radius_frames},
                                   {"max_pseudo_queries", options.max_pseudo_queries},
                                   {"gate_band_frames", options.gate_band_frames},
                                   {"max_gate_frames", options.max_gate_frames},
                                   {"same_place_radius_m", options.same_place_radius_m}};
    MPR_RETURN_IF_ERROR(
        RewriteMapFile(input, output, &sum, "mapcalibrate", config, [&](RouteMap* route) -> Status {
          sum.had_calibration = !route->calibration.empty();
          auto cal = CalibrateRouteMap(*route, options);
          if (!cal.ok()) return cal.status().WithContext(input);
          route->calibration = std::move(cal).value();
          sum.pseudo_queries = static_cast<int64_t>(route->calibration.frame.size());
          sum.channels = static_cast<int>(route->calibration.channels.size());
          return Status::Ok();
        }));
    return sum;
  } catch (const std::exception& e) {
    return Status::Internal(std::string("calibration failed: ") + e.what());
  }
}

}  // namespace mpr::match
