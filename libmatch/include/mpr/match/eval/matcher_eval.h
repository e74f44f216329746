// The matcher evaluation of issue 5 ("Demo and datasets"): database and query traversals of
// real datasets go through the library (import / derived GNSS, BuildRouteMap, MapView, Matcher)
// and every configuration of one table is scored against the ground truth (evaluation.h):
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

#include "mpr/map/import/import_job.h"
#include "mpr/map/core/route_map.h"
#include "mpr/map/core/status.h"
#include "mpr/match/eval/descriptor_eval.h"
#include "mpr/match/eval/evaluation.h"
#include "mpr/match/build/map_builder.h"

namespace mpr::match {

/// Builds an in-memory route map (pass BuildRouteMap; see the file comment).
using RouteMapBuildFn = std::function<Result<map::RouteMap>(const BuildOptions& options)>;

/// One dataset of the table: how to get its two traversals, its ground truth, its channels.
struct MatcherEvalDataset {
  std::string name;  ///< Label in the table, e.g. "gardens_point". Non-empty.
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

/// Where the standard table's inputs come from.
struct StandardEvalOptions {
  std::string datasets_dir;  ///< The shared datasets folder (README.md there). Required.
  /// Which datasets: any of "gardens_point", "corridor", "nordland"; empty = all three.
  std::vector<std::string> only;
  int tolerance = 5;       ///< Ground-truth tolerance on every dataset, frames, >= 0.
  int64_t max_frames = 0;  ///< MatcherEvalDataset::max_frames for every dataset.
  /// Real track laid along both Gardens Point traversals (same positions for frame i), relative
  /// to datasets_dir. Noise per side sized from this log's median cross-pass distance in
  /// gnss_tracks/summary.json (SigmaFromCrossPassMedian).
  std::string gardens_track = "gnss_tracks/fit_garmin_fenix2_run_lake_loops/track.csv";
  double gardens_speed_mps = 1.4;         ///< Assumed walking speed, m/s, > 0.
  double gardens_frame_interval_s = 2.0;  ///< Assumed seconds between frames, > 0.
  double gardens_gnss_radius_m = 15.0;    ///< The paper's walking gate, metres, > 0.
  /// summary.json entry whose median cross-pass distance sizes the Nordland query noise; ""
  /// = the largest median in summary.json (the worst receiver: a conservative choice).
  std::string nordland_noise_log;
  double nordland_frame_interval_s = 10.0;  ///< Nordland frames are ~10 s apart, > 0.
  double nordland_gnss_radius_m = 500.0;    ///< Train gate (frames ~250 m apart), metres, > 0.
  uint64_t seed = 1;                        ///< Base seed of the derived start point and noise.
  /// Channels added to every dataset's own list (e.g. "cnn/color", built with the shipped
  /// network); each must be valid for the dataset's images. Empty = the lists above only.
  std::vector<std::string> extra_channels;

  Status Validate() const;
};

/// The three datasets of issue 5 with their channels, derived GNSS and notes: Gardens Point
/// day_left -> day_right (gist/ldb/bow color; a real track laid along both, independent noise
/// per side, gate 15 m), Corridor ref -> query (no GNSS), Nordland summer -> winter (working
/// size 128x64 with GIST internal 128x64; gist/color and ldb/color with the grey transform;
/// the real train GPS with seeded noise on the winter side only; gate 500 m). Errors name the
/// missing file.
Result<std::vector<MatcherEvalDataset>> StandardEvalDatasets(const StandardEvalOptions& options);

}  // namespace mpr::match
