// Dataset descriptions for the matcher evaluation: a JSON file that says, per dataset, where its
// database and query traversals are, how their GNSS is derived or noised, its ground truth and
// channels, and which notes go with its rows. The library knows no particular dataset; the
// descriptions of the datasets `mapeval matcher` runs are in tools/eval_datasets.json.
//
// File format ("mpr_eval_datasets", version 1). Every path is relative to
// EvalDatasetsOptions::datasets_dir. "comment" keys are allowed in every object and ignored;
// any other unknown key is an error (so that a typo does not silently fall back to a default).
//   {"format": "mpr_eval_datasets", "version": 1,
//    "receiver_summary": "gnss_tracks/summary.json",   // needed only when a side has "noise"
//    "datasets": [ <dataset>, ... ]}                   // >= 1, names unique
// <dataset>:
//   "name"                      label in the table, non-empty (required)
//   "channels"                  ["<kind>/<modality>", ...], >= 1 (required)
//   "ground_truth"              ReadGroundTruth file (required)
//   "ground_truth_listed_within" frames around the same index that the ground truth already
//                               lists (for the {listed_within} / {accepted_within} notes), >= 0,
//                               default 0
//   "image_width", "image_height"  working size, px (default 320 x 240)
//   "gist", "ldb", "orb"        extractor parameters (GistOptions::FromJson, ...), default {}
//   "gnss_radius_m"             gate radius of the gated rows, metres, >= 0 (default 0 = none)
//   "database", "query"         <side> (required)
//   "notes"                     [template, ...]: copied into the result, placeholders filled
// <side>:
//   "images"                    image list or folder (ImageImportOptions::images; required)
//   "gnss_csv"                  GNSS CSV (optional)
//   "frame_interval_s"          seconds between frames, > 0 (default 1)
//   "derive_track"              lay a real track along the side (DeriveGnssFromTrack):
//                               {"track": CSV, "speed_mps", "frame_interval_s",
//                                "seed_multiplier", "seed_offset"}
//   "noise"                     add seeded Gauss-Markov noise (AddGnssNoise):
//                               {"receiver": summary entry, "frame_interval_s",
//                                "correlation_time_s", "seed_multiplier", "seed_offset"};
//                               sigma = SigmaFromCrossPassMedian(median_cross_pass_dist_m of the
//                               named receiver in receiver_summary; without "receiver", of the
//                               entry with the largest median: the worst receiver)
//   A seed is seed_multiplier * EvalDatasetsOptions::seed + seed_offset (defaults 1 and 0).
// Note placeholders: {tolerance}, {listed_within}, {accepted_within} (tolerance +
// listed_within), {gnss_radius_m} (%.0f); from the first side (database, then query) that
// derives a track: {track} (as written), {speed_mps} and {frame_interval_s} (%.1f); from the
// first side with noise: {sigma_m}, {median_m} (%.2f) and {receiver} (the summary entry used).
//
// Pure functions of their inputs and the files they read; thread-safe; never print.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "mpr/map/core/status.h"
#include "mpr/match/eval/matcher_eval.h"

namespace mpr::match {

/// What the caller adds to a description file.
struct EvalDatasetsOptions {
  std::string datasets_dir;  ///< Folder every path of the file is relative to. Required.
  /// Datasets to return, by name, in file order; empty = every dataset of the file. A name the
  /// file does not have is an error.
  std::vector<std::string> only;
  int tolerance = 5;       ///< MatcherEvalDataset::tolerance of every dataset, frames, >= 0.
  int64_t max_frames = 0;  ///< MatcherEvalDataset::max_frames of every dataset, >= 0.
  uint64_t seed = 1;       ///< Base seed of every derived track and noise (see the file comment).

  /// Names the bad field.
  Status Validate() const;
};

/// Turns a parsed description into evaluation datasets. `source` names the description in
/// errors (its path). Errors name `source`, the key (e.g. "datasets[2].query.noise.receiver")
/// and what is wrong; a referenced input that does not exist is NotFound naming its path.
Result<std::vector<MatcherEvalDataset>> ParseEvalDatasets(const nlohmann::json& description,
                                                          const std::string& source,
                                                          const EvalDatasetsOptions& options);

/// Reads the description file at `path` (JSON) and calls ParseEvalDatasets.
Result<std::vector<MatcherEvalDataset>> ReadEvalDatasets(const std::string& path,
                                                         const EvalDatasetsOptions& options);

}  // namespace mpr::match
