// LDB: local difference binary of X. Yang and K.-T. Cheng, "Local difference binary for
// ultrafast and distinctive feature description", IEEE TPAMI 36(1), 2014, used as a
// whole-image descriptor (algorithm.md section 2, channels ldb/color, ldb/depth, ldb/ir).
//
// The image (working size, no further resampling) is partitioned into g x g cells for each g
// in `grids` (default 2, 3, 4, 5); cell (r, c) covers columns [floor(c*W/g), floor((c+1)*W/g))
// and rows [floor(r*H/g), floor((r+1)*H/g)). Per cell, from one integral image:
//   intensity = mean value of the cell;
//   dx = mean of the right half minus mean of the left half (halves split at the middle
//        column, floor(width/2); for a 1-px-wide cell dx = 0);
//   dy = mean of the bottom half minus mean of the top half.
// For every pair of cells (i < j, cells numbered row-major) of a grid, and for each quantity q
// in the order intensity, dx, dy: bit = 1 if q(i) > q(j), else 0 (ties give 0).
// Bit order: grids in the given order, then pairs (i, j) in lexicographic order, then the
// three quantities; bit k is stored in byte k / 8 at bit position k % 8 (least significant bit
// first). Default 3*(6+36+120+300) = 1386 bits in 174 bytes; the 6 padding bits are zero.
//
// Input per modality: infrared CV_8UC1 as is; depth via DepthTo8Bit (preprocess.h); color via
// the illumination-invariant transform (Ratnasingam & Collins; as in the OpenMPR paper)
//   I = 0.5 + log(G) - alpha*log(B) - (1-alpha)*log(R),
// channel values scaled to (0, 1] as max(v, 1)/255 (a zero pixel is treated as 1/255, the
// darkest representable value, so the logarithm stays finite).
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

#include "mpr/match/descriptor.h"
#include "mpr/match/preprocess.h"

namespace mpr::match {

struct LdbOptions {
  std::vector<int> grids = {2, 3, 4, 5};  ///< Grid sizes, each in [1, 32], no repeats.
  /// Color input (ldb/color only): "illumination_invariant" (the paper's transform, default)
  /// or "grey" (cv::COLOR_BGR2GRAY). See docs/descriptors.md: on same-day viewpoint change
  /// (Gardens Point) the invariant image retrieves worse than grey.
  std::string color_transform = "illumination_invariant";
  double alpha = 0.47;  ///< Illumination-invariant transform weight (color only), in [0, 1].
  DepthConversion depth_conversion;  ///< Used by ldb/depth only.

  /// Names the bad field.
  Status Validate() const;
  nlohmann::json ToJson() const;
  /// Missing keys take defaults; unknown keys, wrong types and invalid values are errors
  /// naming the key.
  static Result<LdbOptions> FromJson(const nlohmann::json& j);
  /// 3 * sum over grids of C(g*g, 2).
  int NumBits() const;
  /// ceil(NumBits() / 8).
  int NumBytes() const { return (NumBits() + 7) / 8; }
};

/// The illumination-invariant image of a CV_8UC3 BGR image (CV_32FC1), see the file comment.
cv::Mat IlluminationInvariant(const cv::Mat& bgr, double alpha);

/// LDB bits of a single-channel image (CV_8UC1 or CV_32FC1, at least max(grids) px per side)
/// into `out` (resized to options.NumBytes()). Errors name the bad type or size.
Status ComputeLdb(const cv::Mat& image, const LdbOptions& options, std::vector<uint8_t>* out);

/// The "ldb" extractor of a channel (174 bytes by default). params() is LdbOptions::ToJson(),
/// "color_transform" and "alpha" only on color channels (alpha only with the invariant
/// transform) and "depth_conversion" only on depth channels.
Result<std::unique_ptr<Extractor>> CreateLdbExtractor(const ChannelName& channel,
                                                      const nlohmann::json& params,
                                                      const ExtractorContext& context);

}  // namespace mpr::match
