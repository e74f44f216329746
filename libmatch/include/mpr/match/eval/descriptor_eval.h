// Single-frame retrieval quality of descriptor channels (the check that every descriptor beats a
// trivial baseline): every query
// frame is matched to the database frame with the best descriptor distance (no GNSS gate, no
// sequence), and recall@1 counts queries whose best match is within `tolerance` frames of the
// ground truth (algorithm.md section 4). A trivial baseline runs in the same evaluation:
// SeqSLAM-style down-sampled, patch-normalised images compared by the sum of absolute
// differences (Milford & Wyeth, "SeqSLAM: visual route-based navigation for sunny summer days
// and stormy winter nights", ICRA 2012).
//
// Stateless; the evaluation uses `threads` worker threads internally and never prints.
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

#include "mpr/map/core/status.h"
#include "mpr/match/descriptors/descriptor.h"
#include "mpr/match/descriptors/vocabulary.h"

namespace mpr::match {

/// The SeqSLAM-style baseline image: grey, area-resampled to width x height, then each
/// non-overlapping patch x patch block normalised to zero mean and unit standard deviation
/// (a flat block becomes all zeros). Blocks at the right/bottom border may be smaller.
struct SadBaselineOptions {
  int width = 64;   ///< Down-sampled width, px, in [4, 1024].
  int height = 32;  ///< Down-sampled height, px, in [4, 1024].
  int patch = 8;    ///< Patch-normalisation block side, px, in [1, min(width, height)]; 0 = off.

  Status Validate() const;
  nlohmann::json ToJson() const;
};

/// The baseline image (CV_32FC1, height x width) of an 8-bit grey or BGR image.
/// Precondition: options.Validate().ok() and a non-empty image (the evaluations check both
/// before they call it; OpenCV throws otherwise).
cv::Mat SadBaselineImage(const cv::Mat& image, const SadBaselineOptions& options);

/// Mean absolute difference of two baseline images of equal size.
float SadDistance(const cv::Mat& a, const cv::Mat& b);

struct DescriptorEvalOptions {
  std::string database;      ///< Database traversal (any layout LoadTraversal reads).
  std::string query;         ///< Query traversal.
  std::string ground_truth;  ///< Ground-truth file (ReadGroundTruth: CSV or of.txt).
  int tolerance = 5;         ///< Accepted distance from a listed ground-truth index, frames, >= 0.
  /// Channels to evaluate ("<kind>/<modality>", e.g. gist/color); each modality must be
  /// present in both traversals. The baseline "sad" is always evaluated as well.
  std::vector<std::string> channels = {"gist/color", "ldb/color", "bow/color"};
  /// Per-channel extractor params by canonical channel name; absent = defaults.
  nlohmann::json channel_params = nlohmann::json::object();
  int image_width = 320;   ///< Working image size every frame is preprocessed to, px.
  int image_height = 240;  ///< (Both in [8, 8192].)
  SadBaselineOptions sad;  ///< The baseline.
  /// BoW channels: a vocabulary is trained from the database traversal's images (ORB options of
  /// the channel's params, these training options); it never sees the query traversal.
  VocabularyOptions vocabulary;
  /// Derive infrared as the grey of the color image (for traversals without infrared, e.g.
  /// every shared dataset); the result notes say so. Off: infrared channels need IR images.
  bool infrared_from_color = false;
  int threads = 0;  ///< Worker threads, 0 = hardware concurrency; results do not depend on it.

  /// Names the bad field (empty paths, tolerance < 0, unknown channel, bad sizes...).
  Status Validate() const;
};

/// One channel's result.
struct ChannelRetrieval {
  std::string channel;              ///< Canonical name, or "sad" for the baseline.
  int64_t queries = 0;              ///< Queries with a non-empty ground-truth set.
  int64_t correct = 0;              ///< Of those, best match within tolerance.
  double recall_at_1 = 0;           ///< correct / queries (0 when queries == 0).
  double mean_error_frames = 0;     ///< Mean |best - nearest listed index| over those queries.
  double extract_ms_per_frame = 0;  ///< Mean thread CPU time of one Extract call, ms.
  nlohmann::json params;            ///< Extractor params (baseline options for "sad").
};

struct DescriptorEvalResult {
  std::string database_source, query_source, ground_truth;
  int64_t database_frames = 0, query_frames = 0;
  int tolerance = 0;
  std::vector<ChannelRetrieval> channels;  ///< In the order requested, then "sad".
  std::vector<std::string> notes;          ///< e.g. how a BoW vocabulary was trained.

  nlohmann::json ToJson() const;
  /// A fixed-width text table (channel, recall@1, correct/queries, mean error, ms/frame).
  std::string ToTable() const;
};

/// Progress: (stage text, done, total); may be empty.
using EvalProgress = std::function<void(const std::string& stage, size_t done, size_t total)>;

/// Runs the evaluation. Errors name the traversal, frame image or channel at fault (a frame
/// whose image cannot be read fails the whole run: no silent skipping).
Result<DescriptorEvalResult> EvaluateDescriptors(const DescriptorEvalOptions& options,
                                                 const EvalProgress& progress = {});

}  // namespace mpr::match
