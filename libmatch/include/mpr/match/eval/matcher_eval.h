// The matcher evaluation: database and query traversals go through the library (import /
// derived GNSS, BuildRouteMap, MapView, Matcher) and every configuration of one table is scored
// against the ground truth (evaluation.h):
//  - "fused": every built channel, the map's stored (paper) parameters (algorithm.md section 3:
//    n_q 10, v_min 0.4, v_max 2.5, t 0.16, Table 3 weights);
//  - each channel alone, same parameters;
//  - the same channels without sequence search (n_q = 1);
//  - "sad": a SeqSLAM-style baseline (Milford & Wyeth, ICRA 2012; descriptor_eval.h's
//    SadBaselineImage / SadDistance: grey, down-sampled, patch-normalised, mean absolute
//    difference): per query the smallest-SAD database frame (among the gated candidates when
//    gated) is the one "channel" best match, fused by the very same online cone (cone.h) and
//    threshold as the matcher;
//  - with GNSS (datasets with a gate radius): the fused matcher, each channel and the baseline
//    gated by the query fix (queries without a fix are ungated, as the matcher does).
// Query descriptors are computed once per frame (Matcher::ComputeDescriptors) and replayed with
// PushDescriptors for every configuration, so rows differ only in their matcher options.
// Which datasets, and how their traversals and GNSS are made, is the caller's: a
// MatcherEvalDataset per database/query pair, written by hand or read from a description file
// (eval_datasets.h; `mapeval matcher` reads tools/eval_datasets.json).
//
// The map builder lives in mpr::match_build, which links the DNN module and the map writer; so
// that this evaluation library (linked by mapmatch) does not, the caller passes the builder:
// `[](const BuildOptions& o) { return BuildRouteMap(o, nullptr); }`.
//
// Nothing is cached: traversal manifests (with derived GNSS) are written to a work directory
// (a fresh temporary directory, removed afterwards, unless one is given). Never prints;
// progress goes to the optional callback. Not reentrant per options object; thread-safe
// otherwise (no global state).
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "mpr/map/core/route_map.h"
#include "mpr/map/core/status.h"
#include "mpr/map/import/import_job.h"
#include "mpr/match/build/map_builder.h"
#include "mpr/match/eval/descriptor_eval.h"
#include "mpr/match/eval/evaluation.h"

namespace mpr::match {

/// Builds an in-memory route map (pass BuildRouteMap; see the file comment).
using RouteMapBuildFn = std::function<Result<map::RouteMap>(const BuildOptions& options)>;

/// One dataset of the table: how to get its two traversals, its ground truth, its channels.
struct MatcherEvalDataset {
  std::string name;  ///< Label in the table. Non-empty.
  /// How the database / query traversals are imported (and GNSS derived or noised); `output`
  /// is ignored (the evaluation writes the manifests into its work directory).
  map::ImportJobOptions database;
  map::ImportJobOptions query;
  std::string ground_truth;  ///< Ground-truth file (ReadGroundTruth). Required.
  /// Accepted distance from a listed ground-truth index, frames, >= 0 (paper 5). It is applied
  /// around every listed index: a file listing i-2..i+2 with tolerance 5 accepts i-7..i+7.
  int tolerance = 5;
  /// Channels built into the map and evaluated ("<kind>/<modality>"), >= 1.
  std::vector<std::string> channels;
  int image_width = 320;         ///< Working image size, px, in [16, 4096].
  int image_height = 240;        ///< (The map's; queries are preprocessed to it.)
  GistOptions gist;              ///< GIST parameters (gist channels).
  LdbOptions ldb;                ///< LDB parameters (ldb channels).
  OrbOptions orb;                ///< ORB parameters (bow channels).
  CnnOptions cnn;  ///< CNN parameters (cnn channels); model_path "" = the shipped network.
  VocabularyOptions vocabulary;  ///< BoW vocabulary, trained from the database images only.
  SadBaselineOptions sad;        ///< The baseline's image.
  /// GNSS gate radius for the gated rows, metres; 0 = no gated rows (no GNSS). > 0 requires
  /// database fixes. Stored in the map as its gnss_radius_m.
  double gnss_radius_m = 0.0;
  /// 0 = every frame; otherwise only the first max_frames frames of both traversals (and the
  /// ground truth restricted to them: queries >= max_frames dropped, listed indices
  /// >= max_frames removed). For quick runs and tests.
  int64_t max_frames = 0;
  std::vector<std::string> notes;  ///< Copied into the result (what was derived and why).

  /// Names the bad field.
  Status Validate() const;
};

struct MatcherEvalOptions {
  std::vector<MatcherEvalDataset> datasets;  ///< >= 1, evaluated in order.
  /// Work directory for manifests; "" = a fresh temporary directory, removed at the end.
  std::string work_dir;
  int threads = 0;  ///< Worker threads (build, extraction, baseline), >= 0; 0 = all cores.

  Status Validate() const;
};

/// One row of the table.
struct MatcherEvalRow {
  std::string dataset;
  std::string method;                 ///< "fused", a channel name, or "sad".
  std::vector<std::string> channels;  ///< Channels fused (empty for "sad").
  int n_q = 10;
  bool gated = false;                  ///< Queries with a fix were GNSS-gated.
  double gnss_radius_m = 0.0;          ///< Gate radius when gated.
  int64_t gated_queries = 0;           ///< Queries actually gated (had a fix).
  int64_t no_candidates = 0;           ///< Gated queries whose gate was empty.
  Evaluation evaluation;               ///< Against the ground truth at the dataset's tolerance.
  double matching_us_per_query = 0.0;  ///< Mean MatchResult::matching_us (0 for "sad").
};

struct MatcherEvalDatasetInfo {
  std::string name;
  std::string database_source, query_source;  ///< Traversal sources (with "derived:" notes).
  int64_t database_frames = 0, query_frames = 0;
  int64_t database_fixes = 0, query_fixes = 0;
  int tolerance = 5;
  std::vector<std::string> channels;  ///< Channels in the map.
  double build_seconds = 0.0;         ///< Map build wall time.
  double query_extraction_ms = 0.0;   ///< Mean wall time per query frame (load + extract).
  map::MatcherParams params;          ///< The map's stored (default) parameters.
  std::vector<std::string> notes;
};

struct MatcherEvalResult {
  std::vector<MatcherEvalDatasetInfo> datasets;
  std::vector<MatcherEvalRow> rows;  ///< Grouped by dataset, in a fixed order (see file comment).

  /// Fixed-width text table: dataset, method, n_q, gnss, P, R, F1, mean error, R@1, AUC.
  std::string ToTable() const;
  nlohmann::json ToJson() const;
};

/// Progress: (stage text, done, total); may be empty.
using MatcherEvalProgress =
    std::function<void(const std::string& stage, size_t done, size_t total)>;

/// Runs the evaluation (see the file comment). Errors name the dataset and the file, frame or
/// option at fault; a frame image that cannot be read fails the run (no silent skipping).
Result<MatcherEvalResult> EvaluateMatchers(const MatcherEvalOptions& options,
                                           const RouteMapBuildFn& build,
                                           const MatcherEvalProgress& progress = {});

}  // namespace mpr::match
