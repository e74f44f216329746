// Map building: database traversals -> a complete route map (what `mapbuild` runs), and
// vocabulary training from traversals (`mapvocab`).
//
// Pipeline of BuildMap():
//  1. Load every traversal (manifest, OpenMPR folder, image folder/list; import.h). Several
//     traversals become several segments, in the order given. Map frame ids are the traversal
//     frame ids when there is one traversal, "<traversal name>/<frame id>" when there are more.
//  2. Sharding: the frames of all traversals, concatenated, are cut into `shard_count` equal
//     contiguous ranges ([floor(k*T/N), floor((k+1)*T/N)) for 0-based k = shard_index); only
//     range k is built. provenance.config["shard"] = {"index": k (0-based), "count": N,
//     "first_frame": first global frame, "end_frame": one past the last, "total_frames": T}
//     so that mapmerge can join the shards' segments: merging all shards in order gives the
//     same content as one build. Shards must share a vocabulary (`vocabulary_path`).
//  3. Vocabulary (only if a "bow" channel is enabled): read from `vocabulary_path`, or trained
//     from the ORB descriptors of the input frames (color and infrared as enabled, every
//     `vocabulary_frame_stride`-th frame) with `vocabulary` options.
//  4. Extraction on `threads` workers; each frame is written to its own row, so the output is
//     byte-identical whatever the thread count.
//  5. Positions: one UTM zone for the whole map (ChooseMapZone over the fixes), the grid index
//     with `cell_size_m`, default matcher parameters (paper weights for enabled channels),
//     provenance (inputs with SHA-256: traversal files, a digest over the frame images in
//     order, vocabulary and model files; the effective options; skipped frames).
//  5a. Storage: l2 channels named by `storage` are quantised (codes trained on their rows),
//     before the calibration's null sample is drawn from them.
//  6. The map is written atomically (WriteRouteMap): an interrupted build leaves no file under
//     the output name.
// Bad frames (missing/unreadable image, wrong type, extractor failure) stop the build with an
// error naming the frame and file, or are skipped and recorded with skip_bad_frames.
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "mpr/map/core/channel_storage.h"
#include "mpr/map/core/route_map.h"
#include "mpr/map/core/status.h"
#include "mpr/match/ann/hnsw_index.h"
#include "mpr/match/cnn/cnn.h"
#include "mpr/match/descriptors/gist.h"
#include "mpr/match/descriptors/ldb.h"
#include "mpr/match/descriptors/orb_bow.h"
#include "mpr/match/descriptors/vocabulary.h"
#include "mpr/match/matcher/calibration.h"

namespace mpr::match {

/// The most worker threads a build or a vocabulary training takes (the vocabulary trainer's
/// own limit); more are refused before any work, not left to fail in the thread library.
inline constexpr int kMaxBuildThreads = 256;

/// The channels built when none are named: the paper's eight non-CNN channels whose modality
/// every input traversal has (cnn/color is added when a CNN model is given).
std::vector<std::string> DefaultChannels(bool has_depth, bool has_infrared, bool has_cnn_model);

struct BuildOptions {
  std::vector<std::string> traversals;  ///< Input traversal paths, >= 1, in segment order.
  std::string output;                   ///< Output map path (.h5). Required.
  std::vector<std::string> channels;    ///< Channel names ("gist/color", "ldb/ir", ...); empty
                                        ///< = DefaultChannels for the inputs.
  int image_width = 320;                ///< Working image width, px, in [16, 4096].
  int image_height = 240;               ///< Working image height, px, in [16, 4096].
  GistOptions gist;                     ///< GIST parameters (all gist channels).
  LdbOptions ldb;                       ///< LDB parameters (all ldb channels).
  OrbOptions orb;                       ///< ORB parameters (all bow channels).
  CnnOptions cnn;                       ///< CNN model and layers (cnn/color); model_path "" = none.
  std::string vocabulary_path;          ///< Reuse this vocabulary file; "" = train from inputs.
  /// Store the calibrated decision's null sample in the map (not for shards). Costs about
  /// 2 x calibration.max_pseudo_queries searches per channel after extraction.
  bool calibrate = true;
  CalibrationOptions calibration;  ///< How the null sample is drawn.
  /// Store an ungated-search graph (hnsw_index.h) of every dense channel (refused for shards:
  /// a merge renumbers frames; mapindex adds graphs to a merged map). Costs about
  /// ann.ef_construction * log(frames) distance computations per frame.
  bool ann_index = false;
  HnswBuildOptions ann;             ///< How the graphs are built (threads 0 = `threads`).
  VocabularyOptions vocabulary;     ///< Training options when vocabulary_path is "".
  int vocabulary_frame_stride = 1;  ///< Train on every n-th frame, >= 1.
  double cell_size_m = 0.0;         ///< Grid cell edge, metres, >= 0; 0 = gnss radius.
  map::MatcherParams matcher;       ///< Default matcher parameters stored in the map;
                                    ///< empty weights = paper weights of the channels.
  int threads = 0;                  ///< Worker threads, 0 .. kMaxBuildThreads; 0 = all cores.
  int shard_index = 0;              ///< 0-based shard to build, in [0, shard_count).
  int shard_count = 1;              ///< Number of shards, >= 1.
  bool skip_bad_frames = false;     ///< Skip (and record) bad frames instead of failing.
  bool check_images = true;         ///< Importers open every image header while loading.
  /// Storage of the l2 (float) channels: float32 (default) or per-dimension 8/4-bit codes
  /// trained on the built rows (map/core/channel_storage.h); names must be built l2 channels.
  /// Not with shard_count > 1 (each shard would train its own quantisation).
  map::StorageSpec storage;

  /// OK, or an invalid-argument error naming the bad field.
  Status Validate() const;
  /// The effective options (stored in the provenance).
  nlohmann::json ToJson() const;
};

/// What a build did.
struct BuildSummary {
  int64_t frames = 0;                       ///< Frames in the map.
  int64_t skipped = 0;                      ///< Bad frames skipped.
  std::vector<std::string> skipped_frames;  ///< "<traversal>:<frame id>: <reason>".
  double seconds = 0.0;                     ///< Wall time of the whole build.
  double extraction_seconds = 0.0;          ///< Wall time of descriptor extraction.
  double frames_per_second = 0.0;           ///< Frames extracted per second of wall time.
  int64_t file_bytes = 0;                   ///< Size of the written map.
  std::vector<std::string> channels;        ///< Channels built.
  std::vector<std::string> warnings;        ///< Importer warnings (e.g. timestamps).
  bool vocabulary_trained = false;
};

/// Called from the calling thread with (frames done, frames total) while extracting.
using BuildProgress = std::function<void(size_t done, size_t total)>;

/// Builds the map described by `options` and writes it to options.output. See the file
/// comment. Never throws.
Result<BuildSummary> BuildMap(const BuildOptions& options, const BuildProgress& progress = {});

/// Builds the map in memory only (no output written; options.output is ignored).
Result<map::RouteMap> BuildRouteMap(const BuildOptions& options, BuildSummary* summary,
                                    const BuildProgress& progress = {});

struct VocabularyBuildOptions {
  std::vector<std::string> traversals;              ///< Input traversal paths, >= 1.
  std::string output;                               ///< Vocabulary file to write (.h5).
  std::vector<std::string> modalities = {"color"};  ///< Modalities whose ORB features train it
                                                    ///< ("color", "infrared").
  int image_width = 320;  ///< Working image size, px (as the maps that use it).
  int image_height = 240;
  OrbOptions orb;                ///< ORB parameters.
  VocabularyOptions vocabulary;  ///< Tree shape, iterations, seed, subsample.
  int frame_stride = 1;          ///< Use every n-th frame, >= 1.
  int threads = 0;  ///< Worker threads for ORB extraction, 0 .. kMaxBuildThreads; 0 = all cores.

  Status Validate() const;
};

/// Trains a vocabulary from traversals (ORB on every frame_stride-th frame of each) and
/// returns it (params record ORB options, image size, sources).
Result<map::VocabularyData> TrainVocabularyFromTraversals(const VocabularyBuildOptions& options,
                                                          const BuildProgress& progress = {});

/// Builds the ungated-search graph of each of `channels` of `map` (canonical or stored names;
/// empty = every dense channel), replacing any graph those channels had. A BoW channel named
/// explicitly is an error (its inverted index already serves ungated queries).
/// `built` and `seconds` (optional) receive the names of the channels indexed and each graph's
/// build wall time, seconds, in build order.
Status AddAnnIndices(map::RouteMap* map, const std::vector<std::string>& channels,
                     const HnswBuildOptions& options, std::vector<std::string>* built = nullptr,
                     std::vector<double>* seconds = nullptr);

/// What IndexMapFile does.
struct IndexMapOptions {
  std::vector<std::string> channels;  ///< Channels to index; empty = every dense channel.
  HnswBuildOptions hnsw;              ///< Graph parameters.
  bool remove = false;                ///< Drop every graph instead (channels must be empty).

  Status Validate() const;
};

/// What IndexMapFile did.
struct IndexSummary {
  int64_t frames = 0;
  std::vector<std::string> channels;    ///< Channels indexed (none when removing).
  std::vector<double> channel_seconds;  ///< Build wall time of each, seconds.
  std::vector<int64_t> channel_bytes;   ///< In-memory size of each graph, bytes.
  int removed = 0;                      ///< Graphs the input had that are gone or replaced.
  int schema_major_before = 0, schema_minor_before = 0;  ///< The input's schema version.
  double seconds = 0.0;                                  ///< Whole run, wall time.
};

/// Reads the map at `input` (any supported schema version), builds (or removes) its
/// ungated-search graphs and writes it atomically to `output` ("" or the input's path = in
/// place, once the new file is complete). The way to index a merged, trimmed or older map.
Result<IndexSummary> IndexMapFile(const std::string& input, const std::string& output,
                                  const IndexMapOptions& options = {});

/// What CalibrateMapFile did.
struct CalibrateSummary {
  int64_t frames = 0;
  int64_t pseudo_queries = 0;
  int channels = 0;
  int schema_major_before = 0, schema_minor_before = 0;  ///< The input's schema version.
  bool had_calibration = false;                          ///< The input carried one (replaced).
  double seconds = 0.0;
};

/// Reads the map at `input` (any supported schema version: older ones are upgraded), draws
/// the calibrated decision's null sample of every channel from its stored descriptors and
/// writes the map with it atomically to `output` ("" or the input's path = in place, only
/// once the new file is complete). This is the upgrade path of maps older than schema 1.1,
/// and of merged maps and trimmed maps whose frames or rows changed (which carry no sample).
Result<CalibrateSummary> CalibrateMapFile(const std::string& input, const std::string& output,
                                          const CalibrationOptions& options = {});

}  // namespace mpr::match
