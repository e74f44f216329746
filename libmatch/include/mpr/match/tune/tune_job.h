// The whole `maptune` job as one library call (tools stay thin): load the map and the training
// traversals with their ground truth, compute the per-channel best matches once, tune
// (tuning.h), write the parameters (into the map or a parameter file), write the report, and
// optionally evaluate paper defaults vs the tuned parameters on held-apart traversals.
#pragma once

#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "mpr/map/core/status.h"
#include "mpr/match/matcher/matcher.h"
#include "mpr/match/tune/tuning.h"

namespace mpr::match {

/// A query traversal (any layout LoadTraversal accepts) and its ground-truth file.
struct QuerySpec {
  std::string traversal;     ///< Path of the traversal.
  std::string ground_truth;  ///< Path of the ground truth (schemas/ground_truth.md).
};

struct TuneJobOptions {
  std::string map_path;             ///< The map to tune (and to write with write_map).
  std::vector<QuerySpec> training;  ///< Training walks (>= 1 unless load_matches is set).
  /// Channels, GNSS and calibration settings of the matcher (fusion fields and the decision are
  /// ignored: they are tuned, under tune.decision).
  MatcherOptions matcher;
  /// The search; tune.threads is the job's thread count. With tune.decision kCalibrated the
  /// walks are recorded with vote weights, the map's null sample scores every candidate, the
  /// confidence threshold is chosen and written (MatcherParams::confidence_threshold), and the
  /// stored fused-score threshold is kept; with kPaper the reverse.
  TuneOptions tune;
  bool write_map = false;    ///< Write the result into map_path (atomically).
  std::string params_out;    ///< Write a parameter file here ("" = no).
  std::string report_dir;    ///< summary.json and the PNG pictures here ("" = none).
  std::string save_matches;  ///< Save the training best matches here ("" = no).
  std::string load_matches;  ///< Use saved best matches instead of `training`.
  /// Held-apart walks: paper defaults (paper rule), the map's stored parameters and the tuned
  /// ones (both under tune.decision) are scored on them side by side. Empty = no evaluation.
  std::vector<QuerySpec> evaluation;
  std::string evaluation_map;  ///< Map of the evaluation walks ("" = map_path).
  /// Ground-truth tolerance on the evaluation walks, frames (-1 = tune.tolerance_frames). A
  /// ground truth that already lists every accepted frame (e.g. same index +-2) wants 0.
  int evaluation_tolerance_frames = -1;
  /// Skip tuning and evaluate this parameter file instead of a tuned result: on `evaluation`,
  /// or, if that is empty, on the walks saved in load_matches (computed on the evaluation map).
  std::string evaluate_params;
  bool check_images = false;  ///< LoadOptions::check_images for the traversals.

  /// Names the bad field (no map, no training input, write_map with params_out, ...).
  Status Validate() const;
};

/// Runs the job; the returned JSON is the summary (also written as report_dir/summary.json):
/// "map", "training", "result" (TuneResultToJson), "params" (as written), "evaluation" (array
/// of EvaluationToJson per parameter set and walk set), "warnings" (what a surveyor must not
/// miss: tuned parameters worse or less safe than the stored ones on the held-apart walks, a
/// threshold too few off-route training queries support), "outputs". `progress` as in Tune.
Result<nlohmann::json> RunTuneJob(const TuneJobOptions& options, const TuneProgress& progress = {});

}  // namespace mpr::match
