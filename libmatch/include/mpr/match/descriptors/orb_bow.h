// ORB keypoints + rBRIEF descriptors and the "bow" descriptor kind (algorithm.md section 2):
// an image becomes a sparse TF-IDF bag-of-words vector over a hierarchical binary vocabulary
// (vocabulary.h), compared with the DBoW L1 score (Galvez-Lopez & Tardos, "Bags of binary
// words for fast place recognition in image sequences", IEEE T-RO 28(5), 2012).
//
// Keypoints and descriptors come from OpenCV's ORB (Rublee et al., ICCV 2011), a system library;
// every one of its parameters is recorded in OrbOptions so that a map rebuilds the identical
// extractor.
#pragma once

#include <memory>

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

#include "mpr/map/core/route_map.h"
#include "mpr/map/core/status.h"
#include "mpr/match/descriptors/descriptor.h"

namespace mpr::match {

/// Parameters of the ORB detector/descriptor (OpenCV's cv::ORB, first level 0, WTA_K = 2,
/// Harris ranking). Defaults differ from OpenCV's in edge_threshold (31) and fast_threshold (20):
/// at the paper's 320x240 those give a median of 826 keypoints on Gardens Point frames (measured
/// on 10 frames, min 659), because the upper pyramid levels are mostly border; 19 and 12 give
/// a median of 990 (min 933), the paper's "about 1000".
struct OrbOptions {
  int num_features = 1000;    ///< Maximum keypoints kept per image, >= 1.
  float scale_factor = 1.2f;  ///< Pyramid decimation ratio between levels, in (1, 4].
  int num_levels = 8;         ///< Pyramid levels, in [1, 32].
  int edge_threshold = 19;    ///< Border (px, at each level) where no keypoint is detected, >= 0.
  int patch_size = 31;        ///< Side of the oriented BRIEF patch, px, >= 2.
  int fast_threshold = 12;    ///< FAST intensity difference threshold, grey levels, in [1, 255].

  /// OK, or an invalid-argument error naming the bad field.
  Status Validate() const;
  /// {"num_features":..., "scale_factor":..., ...}: all fields.
  nlohmann::json ToJson() const;
  /// Missing keys take defaults; unknown keys, wrong types and invalid values are errors
  /// naming the key.
  static Result<OrbOptions> FromJson(const nlohmann::json& json);
};

/// ORB keypoints + rBRIEF descriptors of a preprocessed 8-bit image (CV_8UC1, or CV_8UC3 BGR,
/// converted to grey inside). Returns an N x 32 CV_8U matrix, one 256-bit descriptor per row
/// (N may be 0 for a featureless image). Deterministic. Thread-safe (no shared state). Fails
/// (never throws) on an empty image, another depth/channel count, or invalid options.
Result<cv::Mat> ExtractOrbDescriptors(const cv::Mat& image, const OrbOptions& options);

/// Creator of the "bow" kind (registered in descriptor.cc's facts table; modalities color and
/// infrared). Requires context.vocabulary (borrowed: it must outlive the extractor).
/// `params`: the OrbOptions keys plus "vocabulary_fingerprint" (string): the fingerprint of the
/// vocabulary the channel was made with. If present and different from
/// VocabularyFingerprint(*context.vocabulary), creation fails with a kMismatch error naming
/// both; if absent, the context vocabulary's fingerprint is recorded. Unknown keys are errors.
/// The extractor's dimension() is the number of vocabulary words; params() returns the ORB
/// options and the fingerprint; Extract() fills Descriptor::bow (empty if no keypoints).
Result<std::unique_ptr<Extractor>> CreateBowExtractor(const ChannelName& channel,
                                                      const nlohmann::json& params,
                                                      const ExtractorContext& context);

/// DBoW L1 score s(a, b) = 1 - 0.5 * ||a - b||_1 for L1-normalised vectors, in [0, 1], 1 for
/// identical vectors, symmetric. Computed as the equal sum over shared words of
/// min(a_w, b_w) (in increasing word order, in double), clamped to [0, 1], so that
/// BowInvertedIndex (bow_index.h) returns bit-identical values. 0 if either vector is empty
/// (an image without keypoints matches nothing). Inputs must have increasing word ids.
double BowSimilarity(const BowVector& a, const BowVector& b);

}  // namespace mpr::match
